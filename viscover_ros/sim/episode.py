"""The headless multi-robot episode (SPEC.md, An episode), event-driven in simulated time.

Robots start at seeded random free cells of the start area (``start_area``: the free cells
within start_area_radius of the centroid of the map's free cells, in its largest connected free
area; or, as before, around the map origin) with a battery of max_travel metres, spent by
driving and by turning (turn_energy metres per radian). Each robot loops: observe at its true
pose, send the observation (with its odometer), ask for the next goal from where it believes
it is (its localisation estimate), drive there (sim.motion.Body: closed loop on the estimate,
with odometry noise), observe again. Robots act asynchronously: the next event is always the
robot that arrives first (ties by id), so a decision sees exactly the observations that had
arrived by then. The controller weighs only goals the robot can afford; a robot stops when
none is left (or its battery is spent), when no candidate is left at all, or after max_steps
goals; the episode ends when all have stopped.

Two kinds of goal are given up and blacklisted for the robot (CoverageController.blacklist):
one whose route cannot be planned (MAX_ROUTE_RETRIES in a row stop the robot), and one the
robot is stuck on: moves that end short of it without getting closer (core.stuck, after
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
from viscover_ros.core.peers import PeerTeam
from viscover_ros.core.planner import NO_BATTERY, NO_GAIN
from viscover_ros.core.stuck import cells_near, ProgressMonitor
from viscover_ros.core.tally import RobotTally
from viscover_ros.core.visibility import HEADINGS, PointVisibility
from viscover_ros.sim.motion import Body
from viscover_ros.util.errors import SceneError

EMPTY_BATTERY = 1e-9  # [m]
MAX_ROUTE_RETRIES = 5  # unreachable goals blacklisted before a robot gives up

STOP_BATTERY = 'battery'
STOP_NO_CANDIDATE = 'no_candidate'
STOP_NO_GAIN = NO_GAIN  # no candidate worth its move (negative_utility: stop)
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
    """One robot's state during an episode. body: sim.motion.Body (true pose, estimate);
    max_travel and turn_energy: its battery [m] and what a radian costs [m/rad]; distance [m]
    and turning [rad]: its odometer; tally: what metrics.json says of it (core.tally)."""

    robot: int
    body: Body
    max_travel: float
    turn_energy: float
    distance: float = 0.0
    turning: float = 0.0
    bumps: int = 0
    stuck: int = 0
    unconverged: int = 0
    stopped: str = ''
    cheapest: float = float('nan')
    loc_error: list = field(default_factory=list)
    monitor: ProgressMonitor = field(default_factory=ProgressMonitor)
    reached: bool = True
    tally: RobotTally = field(init=False)

    def __post_init__(self):
        self.tally = RobotTally(self.robot)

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
        """Return the per_robot entry of metrics.json: the tally's, and what only the episode
        knows (collisions, stuck goals, localisation errors, why it stopped)."""
        err = np.asarray(self.loc_error, dtype=np.float64).reshape(-1, 2)
        return {**self.tally.entry(self.max_travel, self.turn_energy),
                'bumps': self.bumps, 'stuck': self.stuck, 'unconverged': self.unconverged,
                'stopped': self.stopped,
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
    the final CoverageController; peers: a decentralised team's core.peers.PeerTeam (each
    robot's own map) and peers_held the rows of peers.csv, its ``held`` (both None: a central
    team)."""

    metrics: dict
    observations: list
    trajectory: list
    curve: list
    decisions: list
    controller: object
    moves: list = field(default_factory=list)
    peers: object = None
    peers_held: list = None


def run_episode(scene, params, starts=None, progress=None, world=None):
    """Run one headless episode; return an EpisodeResult.

    scene: scene.model.Scene; params: effective parameters (validated); starts: (n, 3) start
    poses or None (from start_poses); progress: callable(event_count) or None; world: the
    OccupancyGrid the robots collide with (same shape as the scene's), or None for the scene's.
    """
    if starts is None:
        starts = start_poses(scene, int(params['robots']), params['start_area_radius'],
                             int(params['seed']), params['start_area'])
    episode = Episode(scene, params, starts, world)
    # (arrival time [s], robot, distance of the move that ended then [m]): the robot that
    # arrives first acts next, ties by id
    queue = [(0.0, rb.robot, 0.0) for rb in episode.robots]
    heapq.heapify(queue)
    events = 0
    while queue:
        t, r, arrived_distance = heapq.heappop(queue)
        rb = episode.robots[r]
        episode.observe(rb, t, arrived_distance)
        events += 1
        if progress is not None:
            progress(events)
        move = episode.act(rb, t)
        if move is not None:
            heapq.heappush(queue, (t + move.duration, r, move.distance))
    return episode.result()


class Episode:
    """A running episode: the controller, the robots and the rows of the run (see the module).

    ``observe`` and ``act`` are one event of one robot: its view at its true pose, then its
    next goal asked for from where it believes it is, and the move there.
    """

    def __init__(self, scene, params, starts, world=None):
        n, seed = int(params['robots']), int(params['seed'])
        self.scene, self.params = scene, params
        self.ctrl = CoverageController.from_params(scene, params, n)
        self.nav = self.ctrl.planner.nav
        world_nav = self.nav if world is None else Navigator(world)
        self.vis = PointVisibility(scene.points, self.ctrl.camera, self.ctrl.occluder)
        self.max_steps = int(params['max_steps'])
        self.stuck_radius = float(params['stuck_blacklist_radius']) / self.nav.res  # [cells]
        self.robots = [RobotRun(r, Body(world_nav, scene.occupancy, params,
                                        generator(seed, STREAM_NOISE, r),
                                        generator(seed, STREAM_LOCALISATION, r),
                                        np.asarray(starts[r], dtype=np.float64)),
                                float(params['max_travel']), float(params['turn_energy']),
                                monitor=ProgressMonitor.from_params(params)) for r in range(n)]
        self.observations, self.curve, self.decisions, self.moves = [], [], [], []
        self.trajectory = [(rb.robot, 0, 0.0, *rb.pose, 0.0, *rb.body.estimate, 0.0)
                           for rb in self.robots]
        self.team_distance = 0.0  # [m] of the moves driven so far
        # robot -> (start [s], times (K,) [s], poses (K, 3)) of its move under way (the radio)
        self.paths = {rb.robot: (0.0, np.zeros(1), rb.pose[None, :].copy())
                      for rb in self.robots}
        # decentralised: each robot decides on its own map (core.peers); self.ctrl then only
        # fuses every view, for the team's figures
        self.peers = None
        if params['team_mode'] == 'decentralised':
            self.peers = PeerTeam(scene, params, n, self.positions)
        self.decider = self.ctrl if self.peers is None else self.peers

    def positions(self, t):
        """Return {robot: (x, y) [m]}: where each robot truly is at time ``t`` [s]."""
        out = {}
        for r, (start, times, poses) in self.paths.items():
            k = max(int(np.searchsorted(start + times, t, side='right')) - 1, 0)
            out[r] = poses[k, :2]
        return out

    def observe(self, rb, t, arrived_distance):
        """Fuse robot ``rb``'s view at time ``t`` [s], once its move of ``arrived_distance``
        [m] is driven (a move's distance counts for the team once it is)."""
        self.team_distance += arrived_distance
        idx = self.vis.visible(rb.pose)
        if self.peers is None:
            self.ctrl.observe(rb.robot, rb.pose, self.scene.points[idx], t, rb.distance,
                              rb.turning)
        else:
            obs = self.peers.observe(rb.robot, rb.pose, idx, self.scene.points[idx], t,
                                     rb.distance, rb.turning)
            self.ctrl.fuse(rb.robot, rb.pose, obs, t, rb.distance, rb.turning)
        rb.tally.observed(rb.distance, rb.turning)
        self.observations.append((rb.robot, rb.tally.observations - 1, *rb.pose, rb.distance))
        observed, full, _ = self.ctrl.team.counts()
        self.curve.append((t, self.team_distance, observed, full,
                           self.ctrl.team.mean_coverage()))

    def act(self, rb, t):
        """Give robot ``rb`` its next goal at time ``t`` [s] and drive it there; return the
        sim.motion.MoveResult, or None when the robot stops (``rb.stopped`` says why)."""
        if rb.battery <= EMPTY_BATTERY:
            rb.stopped = STOP_BATTERY
            return None
        if rb.tally.moves >= self.max_steps:
            rb.stopped = STOP_MAX_STEPS
            return None
        est = rb.body.estimate  # the robot knows only this
        self._give_up_if_stuck(rb, est, t)
        decision, route = self._next_goal(rb, est, t)
        if decision is None or route is None:
            return None
        self.decisions.append((rb.robot, rb.tally.moves, t, *decision.goal, decision.utility,
                               decision.reward, decision.move_cost, decision.candidates))
        rb.monitor.goal(decision.cell, _distance_to_cell(self.nav, est, decision.cell), t)
        rb.tally.decided(est, decision, self.nav)
        return self._drive(rb, route, decision, t)

    def _give_up_if_stuck(self, rb, est, t):
        """Blacklist the goal ``rb`` is stuck on, with the cells around it (core.stuck)."""
        goal_cell = rb.monitor.cell
        if goal_cell is not None and rb.monitor.arrived(
                rb.reached, _distance_to_cell(self.nav, est, goal_cell), t):
            for cell in cells_near(goal_cell, self.stuck_radius, self.nav.free.shape):
                self.decider.blacklist(rb.robot, cell)  # stuck: give the goal and its area up
            rb.monitor.clear()
            rb.stuck += 1

    def _next_goal(self, rb, est, t):
        """Return (decision, route) for ``rb`` at its estimate ``est``; a goal whose route
        cannot be planned is blacklisted and another asked for (MAX_ROUTE_RETRIES). A None in
        either: the robot stops, and ``rb.stopped`` says why."""
        r = rb.robot
        route = decision = None
        for _ in range(MAX_ROUTE_RETRIES):
            decision = self.decider.next_goal(r, est, t)
            if decision is None:
                break
            route = rb.body.route_to(self.nav, decision.goal[:2])
            if route is not None:
                break
            self.decider.blacklist(r, decision.cell)
        if decision is None:
            refusal = self.decider.record(r).refusal
            if refusal is not None and refusal.reason == NO_BATTERY:
                rb.stopped, rb.cheapest = STOP_BATTERY, refusal.cheapest
            elif refusal is not None and refusal.reason == NO_GAIN:
                rb.stopped = STOP_NO_GAIN
            else:
                rb.stopped = STOP_NO_CANDIDATE
        elif route is None:
            rb.stopped = STOP_UNREACHABLE
        return decision, route

    def _drive(self, rb, route, decision, t):
        """Drive ``rb`` along ``route`` to ``decision``'s goal from time ``t`` [s]; note its
        trajectory and the move; return the MoveResult."""
        res = rb.body.move(route, decision.goal[2], rb.battery)
        self.paths[rb.robot] = (t, np.asarray(res.times), np.asarray(res.poses))
        step = rb.tally.moves + 1  # the move's number: its view is the robot's next
        for k in range(1, len(res.poses)):
            self.trajectory.append((rb.robot, step, t + res.times[k], *res.poses[k],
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
        self.moves.append((rb.robot, step, *decision.goal, *final, *fest, int(res.reached),
                           res.reason))
        return res

    def result(self):
        """Return the EpisodeResult of the episode so far."""
        per_robot = [rb.summary() for rb in self.robots]
        metrics = team_metrics(self.ctrl.team, per_robot, self.params,
                               {'sim_time_s': max(row[0] for row in self.curve),
                                'scene': self.scene.source,
                                'bumps': sum(rb.bumps for rb in self.robots),
                                'stuck': sum(rb.stuck for rb in self.robots)},
                               terrain=self.ctrl.terrain)
        if self.peers is not None:
            metrics['peers'] = self.peers.finish(metrics['sim_time_s'])
        return EpisodeResult(metrics, self.observations, self.trajectory, self.curve,
                             self.decisions, self.ctrl, self.moves, self.peers,
                             None if self.peers is None else self.peers.held)


def _distance_to_cell(nav, pose, cell):
    """Return the straight-line distance [m] from pose (x, y, ...) to the centre of cell."""
    centre = nav.cell_centre(np.asarray(cell))
    return float(np.hypot(pose[0] - centre[0], pose[1] - centre[1]))
