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
from viscover_ros.core.metrics import above_terrain
from viscover_ros.core.motion import energy_used
from viscover_ros.core.navigation import SNAP_CELLS
from viscover_ros.core.planner import NO_CANDIDATE, NoGoal, Planner
from viscover_ros.core.visibility import Camera, Occluder, voxels_in_view

STREAM_STARTS = 0  # seed-sequence spawn keys: one independent stream per purpose and robot
STREAM_NOISE = 1
STREAM_RANDOM = 2
STREAM_LOCALISATION = 3


def generator(seed, stream, robot=0):
    """Return the numpy Generator of ``stream`` for ``robot`` under the run's ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(stream, robot)))


class UnknownRobot(KeyError):
    """A request or observation names a robot the controller does not know."""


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
    distance: float = 0.0  # odometer [m] and turning [rad] at its last observation
    turning: float = 0.0
    refusal: NoGoal | None = None  # why its last request got no goal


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
        self.robot_ids = list(range(n))
        self.team = CoverageMap(self.grid.n_voxels)
        self.own = ({r: CoverageMap(self.grid.n_voxels) for r in self.robot_ids}
                    if self.strategy == 'uncoordinated' else {})
        self.records = {r: RobotRecord() for r in self.robot_ids}
        self.reservations = {}
        self.positions = {}  # robot -> its cell when last heard of (coordinated_plus)
        self.rngs = {r: generator(params['seed'], STREAM_RANDOM, r) for r in self.robot_ids}
        self.terrain = above_terrain(scene)  # (V,) voxels a camera on the ground could see
        self.occluder = None
        if params['occlusion']:
            self.occluder = Occluder(self.grid, scene.point_voxels(),
                                     int(params['occlusion_min_points']))

    def record(self, robot):
        """Return the RobotRecord of ``robot``; raise UnknownRobot for an id not in the team."""
        try:
            return self.records[int(robot)]
        except (KeyError, ValueError, TypeError):
            raise UnknownRobot(f'unknown robot id {robot!r} (the team is '
                               f'{self.robot_ids[0]}..{self.robot_ids[-1]})') from None

    def observe(self, robot, pose, points, now=0.0, distance_m=None, turning_rad=None):
        """Fuse the view of ``robot`` from pose (x, y, yaw): points (M, 3) [m]; return it.

        The return value is the Observation (eq. 8) that was fused. distance_m [m] and
        turning_rad [rad], the robot's odometer when it took the view, tell what is left of its
        battery for its next request (both engines pass them, so both decide alike).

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
        if distance_m is not None:
            rec.distance = max(rec.distance, float(distance_m))
        if turning_rad is not None:
            rec.turning = max(rec.turning, float(turning_rad))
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

    def battery(self, robot):
        """Return the battery [m] ``robot`` has left after its last observation."""
        rec = self.record(robot)
        return float(self.params['max_travel']) - energy_used(
            rec.distance, rec.turning, self.params['turn_energy'])

    def planning_pose(self, pose):
        """Return the pose (3,) to plan from for a robot that believes it is at ``pose``.

        A localisation estimate may stray a little off the free map (next to a wall): it is
        planned from the centre of the nearest free cell, within SNAP_CELLS cells (the true
        robot is on free space; its planner would clear the costmap around it). None when
        the estimate is farther than that from any free cell.
        """
        pose = np.asarray(pose, dtype=np.float64)
        nav = self.planner.nav
        if nav.is_free_xy(pose[:2]):
            return pose
        xy = nav.snap(pose[:2], SNAP_CELLS)
        return None if xy is None else np.array([xy[0], xy[1], pose[2]])

    def next_goal(self, robot, pose, now=0.0):
        """Return the Decision for ``robot`` at pose (x, y, yaw), or None when none is left.

        Only goals the robot can afford with what is left of its battery are weighed; when
        it gets None, ``record(robot).refusal`` says why (core.planner.NoGoal).
        """
        rec = self.record(robot)
        rec.requests += 1
        rec.last_seen = now
        rec.lost = False
        pose = self.planning_pose(pose)
        if pose is None:
            rec.refusal = NoGoal(NO_CANDIDATE)
            return None
        excluded = set(rec.blacklist)
        if self.strategy == 'coordinated_plus':
            # never send two robots to one cell: not where another is going, nor where it is
            self.positions[robot] = tuple(int(v) for v in self.grid.cell_of(np.asarray(pose[:2])))
            excluded |= {res.cell for r, res in self.reservations.items() if r != robot}
            excluded |= {cell for r, cell in self.positions.items() if r != robot}
        rng = self.rngs[robot] if self.strategy in ('random', 'random_heading') else None
        decision = self.planner.decide(self.gain_for(robot, now), pose, tuple(excluded), rng,
                                       self.battery(robot))
        rec.refusal = decision if isinstance(decision, NoGoal) else None
        if rec.refusal is not None:
            return None
        if self.strategy == 'coordinated_plus':
            c = self.camera.centre(decision.goal)
            self.reservations[robot] = Reservation(
                decision.cell, voxels_in_view(self.camera, self.grid, c,
                                              self.camera.axis(decision.goal[2])), now)
        return decision

    def blacklist(self, robot, cell):
        """Never send ``robot`` to ``cell`` again (its goal there was unreachable or stuck)."""
        self.record(robot).blacklist.add((int(cell[0]), int(cell[1])))
        self.reservations.pop(robot, None)

    def release(self, robot):
        """Mark ``robot`` lost and drop its reservation (it stopped answering)."""
        rec = self.record(robot)
        rec.lost = True
        self.reservations.pop(robot, None)
        self.positions.pop(robot, None)
