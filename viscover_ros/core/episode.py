"""The headless multi-robot episode (SPEC.md, An episode), event-driven in simulated time.

Robots start at seeded random free cells of the central area with a battery of max_travel
metres. Each robot loops: observe at its pose, send the observation, ask for the next goal,
drive there (turn and go, with odometry noise), observe again. Robots act asynchronously: the
next event is always the robot that arrives first (ties by id), so a decision sees exactly the
observations that had arrived by then. A robot stops when its battery cannot cover the next move
(or is spent), when no candidate is left, or after max_steps goals; the episode ends when all
have stopped.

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

from viscover_ros.core.controller import (CoverageController, generator, STREAM_NOISE,
                                          STREAM_STARTS)
from viscover_ros.core.errors import SceneError
from viscover_ros.core.metrics import team_metrics
from viscover_ros.core.motion import drive, Kinematics, OdometryNoise, wrap
from viscover_ros.core.navigation import Navigator, route_length
from viscover_ros.core.planner import nearest_heading
from viscover_ros.core.progress import cells_near, ProgressMonitor
from viscover_ros.core.visibility import HEADINGS, PointVisibility

EMPTY_BATTERY = 1e-9  # [m]
MAX_ROUTE_RETRIES = 5  # unreachable goals blacklisted before a robot gives up

STOP_BATTERY = 'battery'
STOP_NO_CANDIDATE = 'no_candidate'
STOP_MAX_STEPS = 'max_steps'
STOP_UNREACHABLE = 'unreachable'


def start_poses(scene, n, radius, seed):
    """Return (n, 3) start poses (x, y, yaw): distinct free cells near the map origin.

    The cells are drawn from the free cells within ``radius`` [m] of (0, 0) that belong to the
    largest connected free area among them (so every robot can reach every other's start); the
    radius grows by half until n cells are found. Headings are random principal angles.
    """
    from viscover_ros.core.navigation import Navigator

    nav = Navigator(scene.occupancy)
    nx, ny = scene.occupancy.shape
    cx, cy = scene.grid.cell_centre(np.arange(nx), np.arange(ny))
    dist = np.hypot(cx[:, None], cy[None, :])
    if nav.n_components == 0:
        raise SceneError('the scene has no free cell to start from')
    r = float(radius)
    while True:
        near = nav.free & (dist <= r)
        labels = nav.labels[near]
        if len(labels):
            best = np.bincount(labels).argmax()
            cells = np.argwhere(near & (nav.labels == best))
            if len(cells) >= n:
                break
        if r > dist.max():
            raise SceneError(f'the scene has fewer than {n} connected free cells for the robots '
                             f'to start on')
        r *= 1.5
    rng = generator(seed, STREAM_STARTS)
    pick = cells[rng.choice(len(cells), size=n, replace=False)]
    yaw = wrap(HEADINGS[rng.integers(len(HEADINGS), size=n)])
    x, y = scene.grid.cell_centre(pick[:, 0], pick[:, 1])
    return np.column_stack([x, y, yaw]).astype(np.float64)


@dataclass
class RobotRun:
    """One robot's state and tallies during an episode."""

    robot: int
    pose: np.ndarray
    battery: float
    rng: np.random.Generator
    distance: float = 0.0
    turning: float = 0.0
    rotations: int = 0
    rotations_in_place: int = 0
    rotation_rad: float = 0.0
    moves: int = 0
    observations: int = 0
    bumps: int = 0
    stuck: int = 0
    stopped: str = ''
    goals: list = field(default_factory=list)
    monitor: ProgressMonitor = field(default_factory=ProgressMonitor)
    reached: bool = True

    def summary(self):
        """Return the per_robot entry of metrics.json."""
        return {'robot': self.robot, 'distance_m': self.distance, 'rotations': self.rotations,
                'rotations_in_place': self.rotations_in_place,
                'rotation_rad': self.rotation_rad, 'turning_rad': self.turning,
                'moves': self.moves, 'observations': self.observations, 'bumps': self.bumps,
                'stuck': self.stuck,
                'battery_left_m': max(0.0, self.battery), 'stopped': self.stopped}


@dataclass
class EpisodeResult:
    """Everything a run folder holds. metrics: the metrics.json document; observations: rows
    (robot, step, x, y, yaw, distance_m) in fusion order; trajectory: rows (robot, step, t, x, y,
    yaw, distance_m); curve: rows (t, team_distance_m, voxels_observed, voxels_full,
    mean_coverage); decisions: rows (robot, step, t, goal x, y, yaw, utility, reward, move_cost,
    candidates); controller: the final CoverageController."""

    metrics: dict
    observations: list
    trajectory: list
    curve: list
    decisions: list
    controller: object


def run_episode(scene, params, starts=None, progress=None, world=None):
    """Run one headless episode; return an EpisodeResult.

    scene: core.scene.Scene; params: effective parameters (validated); starts: (n, 3) start
    poses or None (from start_poses); progress: callable(event_count) or None; world: the
    OccupancyGrid the robots collide with (same shape as the scene's), or None for the scene's.
    """
    n = int(params['robots'])
    seed = int(params['seed'])
    if starts is None:
        starts = start_poses(scene, n, params['start_area_radius'], seed)
    ctrl = CoverageController(scene, params, n)
    nav = ctrl.planner.nav
    body = nav if world is None else Navigator(world)
    vis = PointVisibility(scene.points, ctrl.camera, ctrl.occluder)
    noise = OdometryNoise.from_params(params)
    kin = Kinematics.from_params(params)
    max_steps = int(params['max_steps'])
    stuck_radius = float(params['stuck_blacklist_radius']) / nav.res  # [cells]
    robots = [RobotRun(r, np.asarray(starts[r], dtype=np.float64), float(params['max_travel']),
                       generator(seed, STREAM_NOISE, r),
                       monitor=ProgressMonitor.from_params(params)) for r in range(n)]
    obs_rows, traj_rows, curve, decisions = [], [], [], []
    for rb in robots:
        traj_rows.append((rb.robot, 0, 0.0, *rb.pose, 0.0))
    queue = [(0.0, rb.robot, 0.0) for rb in robots]
    heapq.heapify(queue)
    team_distance = 0.0
    events = 0
    while queue:
        t, r, arrived_distance = heapq.heappop(queue)
        team_distance += arrived_distance  # a move's distance counts once it is driven
        rb = robots[r]
        idx = vis.visible(rb.pose)
        ctrl.observe(r, rb.pose, scene.points[idx], t)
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
        goal_cell = rb.monitor.cell
        if goal_cell is not None and rb.monitor.arrived(
                rb.reached, _distance_to_cell(nav, rb.pose, goal_cell), t):
            for cell in cells_near(goal_cell, stuck_radius, nav.free.shape):
                ctrl.blacklist(r, cell)  # stuck: give the goal and its area up
            rb.monitor.clear()
            rb.stuck += 1
        route = decision = None
        for _ in range(MAX_ROUTE_RETRIES):
            decision = ctrl.next_goal(r, rb.pose, t)
            if decision is None:
                break
            route = nav.route(rb.pose[:2], decision.goal[:2])
            if route is not None:
                break
            ctrl.blacklist(r, decision.cell)
        if decision is None:
            rb.stopped = STOP_NO_CANDIDATE
            continue
        if route is None:
            rb.stopped = STOP_UNREACHABLE
            continue
        if route_length(route) > rb.battery + EMPTY_BATTERY:
            rb.stopped = STOP_BATTERY
            continue
        decisions.append((r, rb.moves, t, *decision.goal, decision.utility, decision.reward,
                          decision.move_cost, decision.candidates))
        rb.monitor.goal(decision.cell, _distance_to_cell(nav, rb.pose, decision.cell), t)
        turned = nearest_heading(rb.pose[2]) != decision.heading
        rb.rotations += int(turned)
        rb.rotation_rad += abs(float(wrap(decision.goal[2] - rb.pose[2])))
        if turned and tuple(nav.cell_of(rb.pose[:2])) == decision.cell:
            rb.rotations_in_place += 1
        res = drive(body, route, rb.pose, decision.goal[2], noise, kin, rb.rng, rb.battery)
        rb.moves += 1
        for k in range(1, len(res.poses)):
            traj_rows.append((r, rb.moves, t + res.times[k], *res.poses[k],
                              rb.distance + res.travelled[k]))
        rb.pose = res.final.copy()
        rb.distance += res.distance
        rb.battery -= res.distance
        rb.turning += res.turning
        rb.bumps += int(res.reason == 'bumped')
        rb.reached = bool(res.reached)
        heapq.heappush(queue, (t + res.duration, r, res.distance))
    per_robot = [rb.summary() for rb in robots]
    metrics = team_metrics(ctrl.team, per_robot, params,
                           {'sim_time_s': max(row[0] for row in curve),
                            'scene': scene.source,
                            'bumps': sum(rb.bumps for rb in robots),
                            'stuck': sum(rb.stuck for rb in robots)})
    return EpisodeResult(metrics, obs_rows, traj_rows, curve, decisions, ctrl)


def _distance_to_cell(nav, pose, cell):
    """Return the straight-line distance [m] from pose (x, y, ...) to the centre of cell."""
    centre = nav.cell_centre(np.asarray(cell))
    return float(np.hypot(pose[0] - centre[0], pose[1] - centre[1]))
