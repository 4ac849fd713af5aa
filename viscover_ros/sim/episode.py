"""The headless multi-robot episode (SPEC.md, An episode), event-driven in simulated time.

Robots start at seeded random free cells of the start area (``start_area``: the free cells
within start_area_radius of the centroid of the map's free cells, in its largest connected free
area; or, as before, around the map origin) with a battery of max_travel metres, spent by
driving and by turning (turn_energy metres per radian). Each robot loops: observe at its true
pose, send the observation (with its odometer), ask for the next goal from where it believes
it is (its localisation estimate), drive there (core.motion.Body: closed loop on the estimate,
with odometry noise), observe again. Robots act asynchronously: the next event is always the
robot that arrives first (ties by id), so a decision sees exactly the observations that had
arrived by then. The controller weighs only goals the robot can afford; a robot stops when
none is left (or its battery is spent), when no candidate is left at all, or after max_steps
goals; the episode ends when all have stopped.

Two kinds of goal are given up and blacklisted for the robot (CoverageController.blacklist):
one whose route cannot be planned (MAX_ROUTE_RETRIES in a row stop the robot), and one the
robot is stuck on: moves that end short of it without getting closer (core.progress, after
stuck_moves moves or progress_timeout seconds of simulated time; with it go the cells within
stuck_blacklist_radius). Routes are planned on the scene's map, all that the robots know;
``world`` may give the occupancy grid they really move in, with obstacles the map lacks (rubble
fallen since the reconstruction), which they bump into.
"""

from dataclasses import dataclass, field
import heapq

import numpy as np

from viscover_ros.core.controller import (
    CoverageController,
    generator,
    STREAM_LOCALISATION,
    STREAM_NOISE,
    STREAM_STARTS,
)
from viscover_ros.core.costs import energy_used, wrap
from viscover_ros.core.metrics import team_metrics
from viscover_ros.core.navigation import Navigator
from viscover_ros.core.planner import nearest_heading, NO_BATTERY
from viscover_ros.core.stuck import cells_near, ProgressMonitor
from viscover_ros.core.visibility import HEADINGS, PointVisibility
from viscover_ros.sim.motion import Body
from viscover_ros.util.errors import SceneError

EMPTY_BATTERY = 1e-9  # [m]
MAX_ROUTE_RETRIES = 5  # unreachable goals blacklisted before a robot gives up

STOP_BATTERY = 'battery'
STOP_NO_CANDIDATE = 'no_candidate'
STOP_MAX_STEPS = 'max_steps'
STOP_UNREACHABLE = 'unreachable'
CENTROID, ORIGIN = 'centroid', 'origin'


def free_centroid(scene):
    """Return the centroid (2,) [m] of the centres of the map's free cells."""
    nav = Navigator(scene.occupancy)
    cells = np.argwhere(nav.free)
    if len(cells) == 0:
        raise SceneError('the scene has no free cell to start from')
    return nav.cell_centre(cells).mean(axis=0)


def start_area(scene, n, radius, area=CENTROID):
    """Return (cells (K, 2) int, centre (2,) [m]): where n robots may start.

    centroid: the free cells within ``radius`` [m] of the centroid of the map's free cells
    that lie in the largest connected free area of the map (so every robot can reach every
    other's start); when fewer than n are that close, the n cells of that area nearest to the
    centroid. origin (the start before issue 8): the free cells within ``radius`` of (0, 0),
    the map origin that alignment puts at the cameras' centroid, in the largest connected area
    among them, the radius growing by half until n are found.
    """
    nav = Navigator(scene.occupancy)
    if nav.n_components == 0:
        raise SceneError('the scene has no free cell to start from')
    nx, ny = scene.occupancy.shape
    if area == CENTROID:
        centre = free_centroid(scene)
        counts = np.bincount(nav.labels[nav.free])
        counts[0] = 0
        comp = nav.labels == int(np.argmax(counts))
        cells = np.argwhere(comp)
        if len(cells) < n:
            raise SceneError(f'the scene has fewer than {n} connected free cells for the robots '
                             f'to start on (its largest connected free area has {len(cells)})')
        d = np.hypot(*(nav.cell_centre(cells) - centre).T)
        near = d <= float(radius)
        if near.sum() >= n:
            return cells[near], centre
        order = np.argsort(d, kind='stable')[:n]
        return cells[np.sort(order)], centre
    centre = np.zeros(2)
    cx, cy = scene.grid.cell_centre(np.arange(nx), np.arange(ny))
    dist = np.hypot(cx[:, None], cy[None, :])
    r = float(radius)
    while True:
        near = nav.free & (dist <= r)
        labels = nav.labels[near]
        if len(labels):
            best = np.bincount(labels).argmax()
            cells = np.argwhere(near & (nav.labels == best))
            if len(cells) >= n:
                return cells, centre
        if r > dist.max():
            raise SceneError(f'the scene has fewer than {n} connected free cells for the robots '
                             f'to start on')
        r *= 1.5


def start_poses(scene, n, radius, seed, area=CENTROID):
    """Return (n, 3) start poses (x, y, yaw): distinct cells of ``start_area``, random
    principal headings (the run's STREAM_STARTS generator)."""
    cells, _ = start_area(scene, n, radius, area)
    rng = generator(seed, STREAM_STARTS)
    pick = cells[rng.choice(len(cells), size=n, replace=False)]
    yaw = wrap(HEADINGS[rng.integers(len(HEADINGS), size=n)])
    x, y = scene.grid.cell_centre(pick[:, 0], pick[:, 1])
    return np.column_stack([x, y, yaw]).astype(np.float64)


@dataclass
class RobotRun:
    """One robot's state and tallies during an episode. body: core.motion.Body (true pose,
    estimate); max_travel and turn_energy: its battery [m] and what a radian costs [m/rad]."""

    robot: int
    body: Body
    max_travel: float
    turn_energy: float
    distance: float = 0.0
    turning: float = 0.0
    rotations: int = 0
    rotations_in_place: int = 0
    rotation_rad: float = 0.0
    moves: int = 0
    observations: int = 0
    bumps: int = 0
    stuck: int = 0
    unconverged: int = 0
    stopped: str = ''
    cheapest: float = float('nan')
    loc_error: list = field(default_factory=list)
    monitor: ProgressMonitor = field(default_factory=ProgressMonitor)
    reached: bool = True

    @property
    def pose(self):
        """Return the true pose (3,)."""
        return self.body.pose

    @property
    def energy(self):
        """Return the battery spent [m]."""
        return energy_used(self.distance, self.turning, self.turn_energy)

    @property
    def battery(self):
        """Return the battery left [m]."""
        return self.max_travel - self.energy

    def summary(self):
        """Return the per_robot entry of metrics.json."""
        err = np.asarray(self.loc_error, dtype=np.float64).reshape(-1, 2)
        return {'robot': self.robot, 'distance_m': self.distance, 'rotations': self.rotations,
                'rotations_in_place': self.rotations_in_place,
                'rotation_rad': self.rotation_rad, 'turning_rad': self.turning,
                'energy_m': self.energy,
                'moves': self.moves, 'observations': self.observations, 'bumps': self.bumps,
                'stuck': self.stuck, 'unconverged': self.unconverged,
                'battery_left_m': max(0.0, self.battery), 'stopped': self.stopped,
                'cheapest_goal_m': None if not np.isfinite(self.cheapest)
                else float(self.cheapest),
                'localisation_error_max_m': float(err[:, 0].max()) if len(err) else 0.0,
                'localisation_error_mean_m': float(err[:, 0].mean()) if len(err) else 0.0,
                'heading_error_max_rad': float(err[:, 1].max()) if len(err) else 0.0}


@dataclass
class EpisodeResult:
    """Everything a run folder holds. metrics: the metrics.json document; observations: rows
    (robot, step, x, y, yaw, distance_m) in fusion order; trajectory: rows (robot, step, t, x, y,
    yaw, distance_m, est_x, est_y, est_yaw, energy_m); curve: rows (t, team_distance_m,
    voxels_observed, voxels_full, mean_coverage); decisions: rows (robot, step, t, goal x, y,
    yaw, utility, reward, move_cost, candidates); moves: rows (robot, step, goal x, y, yaw,
    true x, y, yaw, estimate x, y, yaw, reached, reason) at the end of every move; controller:
    the final CoverageController."""

    metrics: dict
    observations: list
    trajectory: list
    curve: list
    decisions: list
    controller: object
    moves: list = field(default_factory=list)


def run_episode(scene, params, starts=None, progress=None, world=None):
    """Run one headless episode; return an EpisodeResult.

    scene: core.scene.Scene; params: effective parameters (validated); starts: (n, 3) start
    poses or None (from start_poses); progress: callable(event_count) or None; world: the
    OccupancyGrid the robots collide with (same shape as the scene's), or None for the scene's.
    """
    n = int(params['robots'])
    seed = int(params['seed'])
    if starts is None:
        starts = start_poses(scene, n, params['start_area_radius'], seed, params['start_area'])
    ctrl = CoverageController(scene, params, n)
    nav = ctrl.planner.nav
    world_nav = nav if world is None else Navigator(world)
    vis = PointVisibility(scene.points, ctrl.camera, ctrl.occluder)
    max_steps = int(params['max_steps'])
    stuck_radius = float(params['stuck_blacklist_radius']) / nav.res  # [cells]
    robots = [RobotRun(r, Body(world_nav, scene.occupancy, params,
                               generator(seed, STREAM_NOISE, r),
                               generator(seed, STREAM_LOCALISATION, r),
                               np.asarray(starts[r], dtype=np.float64)),
                       float(params['max_travel']), float(params['turn_energy']),
                       monitor=ProgressMonitor.from_params(params)) for r in range(n)]
    obs_rows, traj_rows, curve, decisions, move_rows = [], [], [], [], []
    for rb in robots:
        traj_rows.append((rb.robot, 0, 0.0, *rb.pose, 0.0, *rb.body.estimate, 0.0))
    queue = [(0.0, rb.robot, 0.0) for rb in robots]
    heapq.heapify(queue)
    team_distance = 0.0
    events = 0
    while queue:
        t, r, arrived_distance = heapq.heappop(queue)
        team_distance += arrived_distance  # a move's distance counts once it is driven
        rb = robots[r]
        idx = vis.visible(rb.pose)
        ctrl.observe(r, rb.pose, scene.points[idx], t, rb.distance, rb.turning)
        rb.observations += 1
        obs_rows.append((r, rb.observations - 1, *rb.pose, rb.distance))
        observed, full, _ = ctrl.team.counts()
        curve.append((t, team_distance, observed, full, ctrl.team.mean_coverage()))
        events += 1
        if progress is not None:
            progress(events)
        if rb.battery <= EMPTY_BATTERY:
            rb.stopped = STOP_BATTERY
            continue
        if rb.moves >= max_steps:
            rb.stopped = STOP_MAX_STEPS
            continue
        est = rb.body.estimate  # the robot knows only this
        goal_cell = rb.monitor.cell
        if goal_cell is not None and rb.monitor.arrived(
                rb.reached, _distance_to_cell(nav, est, goal_cell), t):
            for cell in cells_near(goal_cell, stuck_radius, nav.free.shape):
                ctrl.blacklist(r, cell)  # stuck: give the goal and its area up
            rb.monitor.clear()
            rb.stuck += 1
        route = decision = None
        for _ in range(MAX_ROUTE_RETRIES):
            decision = ctrl.next_goal(r, est, t)
            if decision is None:
                break
            route = rb.body.route_to(nav, decision.goal[:2])
            if route is not None:
                break
            ctrl.blacklist(r, decision.cell)
        if decision is None:
            refusal = ctrl.record(r).refusal
            if refusal is not None and refusal.reason == NO_BATTERY:
                rb.stopped, rb.cheapest = STOP_BATTERY, refusal.cheapest
            else:
                rb.stopped = STOP_NO_CANDIDATE
            continue
        if route is None:
            rb.stopped = STOP_UNREACHABLE
            continue
        decisions.append((r, rb.moves, t, *decision.goal, decision.utility, decision.reward,
                          decision.move_cost, decision.candidates))
        rb.monitor.goal(decision.cell, _distance_to_cell(nav, est, decision.cell), t)
        turned = nearest_heading(est[2]) != decision.heading
        rb.rotations += int(turned)
        rb.rotation_rad += abs(float(wrap(decision.goal[2] - est[2])))
        if turned and tuple(nav.cell_of(est[:2])) == decision.cell:
            rb.rotations_in_place += 1
        res = rb.body.move(route, decision.goal[2], rb.battery)
        rb.moves += 1
        for k in range(1, len(res.poses)):
            traj_rows.append((r, rb.moves, t + res.times[k], *res.poses[k],
                              rb.distance + res.travelled[k], *res.estimates[k],
                              energy_used(rb.distance + res.travelled[k],
                                          rb.turning + res.turned[k], rb.turn_energy)))
        rb.distance += res.distance
        rb.turning += res.turning
        rb.bumps += int(res.reason == 'bumped')
        rb.unconverged += int(res.reason == 'tolerance')
        rb.reached = bool(res.reached)
        final, fest = res.final, res.final_estimate
        rb.loc_error.append((float(np.hypot(*(final[:2] - fest[:2]))),
                             abs(float(wrap(final[2] - fest[2])))))
        move_rows.append((r, rb.moves, *decision.goal, *final, *fest, int(res.reached),
                          res.reason))
        heapq.heappush(queue, (t + res.duration, r, res.distance))
    per_robot = [rb.summary() for rb in robots]
    metrics = team_metrics(ctrl.team, per_robot, params,
                           {'sim_time_s': max(row[0] for row in curve),
                            'scene': scene.source,
                            'bumps': sum(rb.bumps for rb in robots),
                            'stuck': sum(rb.stuck for rb in robots)},
                           terrain=ctrl.terrain)
    return EpisodeResult(metrics, obs_rows, traj_rows, curve, decisions, ctrl, move_rows)


def _distance_to_cell(nav, pose, cell):
    """Return the straight-line distance [m] from pose (x, y, ...) to the centre of cell."""
    centre = nav.cell_centre(np.asarray(cell))
    return float(np.hypot(pose[0] - centre[0], pose[1] - centre[1]))
