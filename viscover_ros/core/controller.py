"""The central coverage controller's state and logic, shared by the headless runner and the node.

It fuses every robot's observations into the team's map (and, for the uncoordinated strategy,
into each robot's own map), answers next-goal requests with the configured strategy, and keeps
what coordinated_plus needs: the views reserved by goals already handed out, discounted for the
other robots until the observation from that goal arrives.
"""

from dataclasses import dataclass, field

import numpy as np

from viscover_ros.core.descriptor import describe
from viscover_ros.core.fusion import CoverageMap
from viscover_ros.core.planner import Planner
from viscover_ros.core.visibility import Camera, Occluder, voxels_in_view

STREAM_STARTS = 0  # seed-sequence spawn keys: one independent stream per purpose and robot
STREAM_NOISE = 1
STREAM_RANDOM = 2


def generator(seed, stream, robot=0):
    """Return the numpy Generator of ``stream`` for ``robot`` under the run's ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(stream, robot)))


class UnknownRobot(KeyError):
    """A request or observation names a robot the controller does not know."""


class TeamFull(ValueError):
    """A robot cannot join: the team already has max_robots robots."""


# what reconfigure() may change in a running controller (the planner's weights and candidates,
# the strategy, timeouts); the rest (scene, camera, seed, team layout) is fixed at start
PLANNER_PARAMS = ('alpha', 'local_grid_cells', 'candidates', 'move_cost', 'rotation_cost')


@dataclass
class Reservation:
    """A goal handed to a robot: its cell, the voxels in view from it, and when it was given."""

    cell: tuple
    voxels: np.ndarray
    stamp: float


@dataclass
class RobotRecord:
    """What the controller knows of one robot."""

    observations: int = 0
    requests: int = 0
    points: int = 0
    last_seen: float = 0.0
    lost: bool = False
    blacklist: set = field(default_factory=set)


class CoverageController:
    """Team coverage state. scene: core.scene.Scene; params: effective parameters."""

    def __init__(self, scene, params, robots=None):
        self.scene = scene
        self.params = dict(params)
        self.strategy = params['strategy']
        self.lim_cov = float(params['lim_cov'])
        self.camera = Camera.from_params(params)
        self.planner = Planner(scene, params)
        self.grid = scene.grid
        n = int(params['robots'] if robots is None else robots)
        self.robot_ids = []  # in the order they joined: 0..n-1, then any that join later
        self.team = CoverageMap(self.grid.n_voxels)
        # each robot's own map exists only when the run starts uncoordinated (it must hold
        # every view of its robot from the first one on)
        self.own_maps = self.strategy == 'uncoordinated'
        self.own = {}
        self.records = {}
        self.reservations = {}
        self.positions = {}  # robot -> its cell when last heard of (coordinated_plus)
        self.rngs = {}
        for r in range(n):
            self.add_robot(r)
        self.occluder = None
        if params['occlusion']:
            self.occluder = Occluder(self.grid, scene.point_voxels(),
                                     int(params['occlusion_min_points']))

    def add_robot(self, robot, limit=None):
        """Add ``robot`` (an id >= 0) to the team; return its RobotRecord.

        limit: the most robots allowed (None: no limit); TeamFull when the team has that many.
        A robot's random stream depends on its id only, so the team's order of arrival does not
        change any robot's draws.
        """
        robot = int(robot)
        if robot in self.records:
            return self.records[robot]
        if robot < 0:
            raise UnknownRobot(f'robot id {robot} is negative')
        if limit is not None and len(self.robot_ids) >= limit:
            raise TeamFull(f'robot {robot} cannot join: the team has its {limit} robots '
                           f'(max_robots)')
        self.robot_ids.append(robot)
        self.records[robot] = RobotRecord()
        self.rngs[robot] = generator(self.params['seed'], STREAM_RANDOM, robot)
        if self.own_maps:
            self.own[robot] = CoverageMap(self.grid.n_voxels)
        return self.records[robot]

    def record(self, robot):
        """Return the RobotRecord of ``robot``; raise UnknownRobot for an id not in the team."""
        try:
            return self.records[int(robot)]
        except (KeyError, ValueError, TypeError):
            team = ', '.join(map(str, sorted(self.robot_ids))) or 'empty'
            raise UnknownRobot(f'unknown robot id {robot!r} (the team is {team})') from None

    def reconfigure(self, changes):
        """Apply parameter changes in a running controller (PLANNER_PARAMS, strategy, lim_cov,
        reservation_timeout); raise ValueError for one it cannot apply now."""
        strategy = changes.get('strategy', self.strategy)
        if strategy == 'uncoordinated' and not self.own_maps:
            raise ValueError('strategy uncoordinated needs each robot\'s own map from the first '
                             'view: start the controller with it')
        self.params.update(changes)
        self.strategy = strategy
        self.lim_cov = float(self.params['lim_cov'])
        if any(k in changes for k in PLANNER_PARAMS):
            self.planner = Planner(self.scene, self.params, nav=self.planner.nav)

    def observe(self, robot, pose, points, now=0.0):
        """Fuse the view of ``robot`` from pose (x, y, yaw): points (M, 3) [m]; return it.

        The return value is the Observation (eq. 8) that was fused.

        The descriptor uses the camera centre of the pose; the robot's reservation, if any, is
        released because the view it stood for has now arrived.
        """
        rec = self.record(robot)
        c = self.camera.centre(pose)
        obs = describe(c, self.camera.axis(pose[2]), points, self.grid, self.camera,
                       self.occluder)
        self.team.fuse(obs)
        if robot in self.own:
            self.own[robot].fuse(obs)
        rec.observations += 1
        rec.points += obs.points
        rec.last_seen = now
        rec.lost = False
        self.reservations.pop(robot, None)
        self.positions[robot] = tuple(int(v) for v in self.grid.cell_of(np.asarray(pose[:2])))
        return obs

    def gain_for(self, robot, now=0.0):
        """Return the per-voxel gain (V,) the strategy plans with for ``robot``."""
        if self.strategy == 'uncoordinated':
            return self.own[robot].gain(self.lim_cov)
        gain = self.team.gain(self.lim_cov)
        if self.strategy != 'coordinated_plus':
            return gain
        others = [res for r, res in self.reservations.items() if r != robot
                  and now - res.stamp <= self.params['reservation_timeout']]
        if not others:
            return gain
        k = np.zeros(self.grid.n_voxels, dtype=np.float64)
        for res in others:
            k[res.voxels] += 1.0
        # the gain once the reserved views arrive, each expected to give psi_hat (eq. 10-13
        # with k more observations): |psi_hat - psi| * n / (n + k) / (n + k + 1)
        n = self.team.n.astype(np.float64)
        hit = k > 0
        out = gain.copy()
        out[hit] = gain[hit] * (n[hit] + 1.0) * n[hit] / ((n[hit] + k[hit])
                                                         * (n[hit] + k[hit] + 1.0))
        return out

    def next_goal(self, robot, pose, now=0.0):
        """Return the Decision for ``robot`` at pose (x, y, yaw), or None when none is left."""
        rec = self.record(robot)
        rec.requests += 1
        rec.last_seen = now
        rec.lost = False
        if self.strategy == 'coordinated_plus':
            self.positions[robot] = tuple(int(v) for v in self.grid.cell_of(np.asarray(pose[:2])))
        excluded = self._excluded(robot)
        rng = self.rngs[robot] if self.strategy == 'random' else None
        decision = self.planner.decide(self.gain_for(robot, now), pose, tuple(excluded), rng)
        if decision is not None and self.strategy == 'coordinated_plus':
            c = self.camera.centre(decision.goal)
            self.reservations[robot] = Reservation(
                decision.cell, voxels_in_view(self.camera, self.grid, c,
                                              self.camera.axis(decision.goal[2])), now)
        return decision

    def _excluded(self, robot):
        """Return the cells never to send ``robot`` to: its blacklist and, coordinated_plus,
        where another robot is going or stands (never two robots to one cell)."""
        excluded = set(self.record(robot).blacklist)
        if self.strategy == 'coordinated_plus':
            excluded |= {res.cell for r, res in self.reservations.items() if r != robot}
            excluded |= {cell for r, cell in self.positions.items() if r != robot}
        return excluded

    def heat_map(self, robot, pose, now=0.0):
        """Return (cells (K, 2), utility (K,)): each candidate cell's best utility for ``robot``
        at pose (x, y, yaw), as its decision weighs them (the heat map of a decision)."""
        return self.planner.utility_field(self.gain_for(robot, now), pose,
                                          tuple(self._excluded(robot)))

    def blacklist(self, robot, cell):
        """Never send ``robot`` to ``cell`` again (its goal there was unreachable or stuck)."""
        self.record(robot).blacklist.add((int(cell[0]), int(cell[1])))
        self.reservations.pop(robot, None)

    def retire(self, robot):
        """``robot`` stopped: drop its reservation (it will not take that view); it keeps its
        cell (it stands there, so coordinated_plus sends no other robot onto it)."""
        self.record(robot)
        self.reservations.pop(robot, None)

    def release(self, robot):
        """Mark ``robot`` lost and drop its reservation (it stopped answering)."""
        rec = self.record(robot)
        rec.lost = True
        self.reservations.pop(robot, None)
        self.positions.pop(robot, None)
