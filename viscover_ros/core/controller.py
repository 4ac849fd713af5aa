"""The central coverage controller's state and logic, shared by the headless runner and the node.

It fuses every robot's observations into the team's map (and, for the uncoordinated strategy,
into each robot's own map), answers next-goal requests with the configured strategy, and keeps
what coordinated_plus needs: the views reserved by goals already handed out, discounted for the
other robots until the observation from that goal arrives.

Requests can be answered in batches (``next_goals``): the same answers as one by one in order
(each answer's reservation counts for the next), with the reward fields shared. In coordinated
every robot plans on the same gain, so one whole-map field serves every request of a batch; in
coordinated_plus consecutive robots' gains differ only on reserved views, so the whole-map field
is updated there (core.fields). Whether a whole-map field pays is decided per request from the
estimated costs and the number of requests still waiting.

It is built from a ControllerConfig, the parameters it reads, typed (its planner's in a
PlannerConfig); a live change reaches it through ``reconfigure``, which builds a new planner
for exactly the parameters the schema says reach the planner (core/schema.py, Param.applies).
"""

from dataclasses import dataclass, field, replace

import numpy as np

from viscover_ros.core import params as P
from viscover_ros.core.costs import energy_used
from viscover_ros.core.descriptor import describe
from viscover_ros.core.fusion import AREA, CoverageMap
from viscover_ros.core.metrics import above_terrain
from viscover_ros.core.navigation import SNAP_CELLS
from viscover_ros.core.params_peers import parse_roles
from viscover_ros.core.planner import NO_CANDIDATE, NoGoal, Planner, PlannerConfig
from viscover_ros.core.schema import Applies, with_changes
from viscover_ros.core.visibility import Occluder, voxels_in_view

STREAM_STARTS = 0  # seed-sequence spawn keys: one independent stream per purpose and robot
STREAM_NOISE = 1
STREAM_RANDOM = 2
STREAM_LOCALISATION = 3
STREAM_RADIO = 4  # a decentralised team's message losses (core.radio)
CHANGED_VIEWS = 3  # coordinated_plus: views whose reservations change between two robots


def generator(seed, stream, robot=0):
    """Return the numpy Generator of ``stream`` for ``robot`` under the run's ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(stream, robot)))


class UnknownRobot(KeyError):
    """A request or observation names a robot the controller does not know."""


class TeamFull(ValueError):
    """A robot cannot join: the team already has max_robots robots."""


# the components whose parameters reconfigure() takes (the schema's Param.applies)
LIVE = (Applies.PLANNER, Applies.CONTROLLER)


@dataclass(frozen=True)
class ControllerConfig:
    """What a CoverageController is built with, each field the parameter of its name.

    planner: its PlannerConfig; strategy: one of core.params.STRATEGIES; lim_cov: LimCov (eq.
    11); reservation_timeout: how long a coordinated_plus reservation holds [s]; max_travel:
    each robot's battery [m]; turn_energy [m/rad]; seed: of the robots' random streams; robots:
    the initial team (ids 0..robots-1); occlusion, occlusion_min_points: the occluder's;
    roles: each robot's role in turn (role_of).
    """

    planner: PlannerConfig
    strategy: str
    lim_cov: float
    reservation_timeout: float
    max_travel: float
    turn_energy: float
    seed: int
    robots: int
    occlusion: bool
    occlusion_min_points: int
    roles: tuple = (AREA,)

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters (those of the fields, the planner's and camera's)."""
        return cls(PlannerConfig.from_params(p), p['strategy'], float(p['lim_cov']),
                   float(p['reservation_timeout']), float(p['max_travel']),
                   float(p['turn_energy']), int(p['seed']), int(p['robots']),
                   bool(p['occlusion']), int(p['occlusion_min_points']),
                   parse_roles(p['roles']))

    def role_of(self, robot):
        """Return the role (core.fusion.AREA or QUALITY) of ``robot``."""
        return self.roles[int(robot) % len(self.roles)]

    @property
    def camera(self):
        """Return the camera (core.visibility.Camera) the planner weighs views with."""
        return self.planner.camera

    def changed(self, changes):
        """Return this configuration with live changes ({name: value}) applied, the planner's
        included."""
        return replace(with_changes(self, changes), planner=with_changes(self.planner, changes))


@dataclass
class GoalRequest:
    """One next-goal request: ``robot``, its pose (x, y, yaw) [m, rad], ``now`` [s]."""

    robot: int
    pose: tuple
    now: float = 0.0


@dataclass(eq=False)
class Reservation:
    """A goal handed to a robot: its cell, the voxels in view from it, and when it was given;
    cost: the relative cost of a reward-field change over its view, once estimated; goal: its
    pose (3,) (x, y, yaw) [m, rad], what a decentralised robot tells its peers."""

    cell: tuple
    voxels: np.ndarray
    stamp: float
    cost: float | None = None
    goal: np.ndarray | None = None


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
    """Team coverage state. scene: scene.model.Scene; config: ControllerConfig; robots: the
    initial team's size (None: config.robots); like: a CoverageController to share the planner,
    occluder and terrain of (None: its own)."""

    def __init__(self, scene, config, robots=None, like=None):
        self.scene = scene
        self.config = config
        self.camera = config.camera
        # like: a controller of the same scene and configuration whose planner, occluder and
        # terrain this one shares (they hold no robot's state: a decentralised team's robots,
        # core.peers, each keep a controller of their own in one process)
        self.planner = Planner(scene, config.planner) if like is None else like.planner
        self.grid = scene.grid
        n = int(config.robots if robots is None else robots)
        self.robot_ids = []  # in the order they joined: 0..n-1, then any that join later
        self.team = CoverageMap(self.grid.n_voxels)
        # each robot's own map exists only when the run starts uncoordinated (it must hold
        # every view of its robot from the first one on)
        self.own_maps = config.strategy == 'uncoordinated'
        self.own = {}
        self.records = {}
        self.reservations = {}
        self.positions = {}  # robot -> its cell when last heard of (coordinated_plus)
        self.rngs = {}
        # (V,) voxels a camera on the ground could see
        self.terrain = above_terrain(scene) if like is None else like.terrain
        # (map, version, reservations, role) of the planner's whole-map field
        self._field_basis = None
        for r in range(n):
            self.add_robot(r)
        self.occluder = None if like is None else like.occluder
        if config.occlusion and like is None:
            self.occluder = Occluder(self.grid, scene.point_voxels(), config.occlusion_min_points)

    @classmethod
    def from_params(cls, scene, params, robots=None):
        """Return a controller built from effective parameters (ControllerConfig.from_params)."""
        return cls(scene, ControllerConfig.from_params(params), robots)

    @property
    def strategy(self):
        """Return the strategy it decides with (core.params.STRATEGIES)."""
        return self.config.strategy

    @property
    def lim_cov(self):
        """Return LimCov, the coverage a new observation is expected to give (eq. 11)."""
        return self.config.lim_cov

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
        self.rngs[robot] = generator(self.config.seed, STREAM_RANDOM, robot)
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
        """Apply live parameter changes ({name: value}) in a running controller, from its next
        decision: a change the schema says reaches the planner (Applies.PLANNER) builds a new
        one, the others (Applies.CONTROLLER) are read at each decision. Raise ValueError for a
        parameter that does not reach the controller, or a change it cannot apply now."""
        others = sorted(k for k in changes if P.BY_NAME[k].applies not in LIVE)
        if others:
            raise ValueError(f'parameter {others[0]} does not change in a running controller')
        strategy = changes.get('strategy', self.strategy)
        if strategy == 'uncoordinated' and not self.own_maps:
            raise ValueError("strategy uncoordinated needs each robot's own map from the first "
                             'view: start the controller with it')
        self.config = self.config.changed(changes)
        if any(P.BY_NAME[k].applies is Applies.PLANNER for k in changes):
            self.planner = Planner(self.scene, self.config.planner, nav=self.planner.nav)
            self._field_basis = None  # the new planner's reward fields start empty

    def observe(self, robot, pose, points, now=0.0, distance_m=None, turning_rad=None):
        """Fuse the view of ``robot`` from pose (x, y, yaw): points (M, 3) [m]; return it.

        The return value is the Observation (eq. 8) that was fused. distance_m [m] and
        turning_rad [rad], the robot's odometer when it took the view, tell what is left of its
        battery for its next request (both engines pass them, so both decide alike).

        The descriptor uses the camera centre of the pose; the robot's reservation, if any, is
        released because the view it stood for has now arrived.
        """
        self.record(robot)
        obs = self.describe(pose, points)
        self.fuse(robot, pose, obs, now, distance_m, turning_rad)
        return obs

    def describe(self, pose, points):
        """Return the Observation (eq. 8) of points (M, 3) [m] seen from pose (x, y, yaw)."""
        return describe(self.camera.centre(pose), self.camera.axis(pose[2]), points, self.grid,
                        self.camera, self.occluder)

    def fuse(self, robot, pose, obs, now=0.0, distance_m=None, turning_rad=None, current=True):
        """Fuse ``robot``'s Observation ``obs``, taken from pose (x, y, yaw), as ``observe``
        does once it has described the view (a peer's view arrives as point ids, core.peers).
        current: the robot's newest view, which ends its reservation and says where it stands
        (False: an older view relayed late, fused into the maps only)."""
        rec = self.record(robot)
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
        if current:
            self.reservations.pop(robot, None)
            self.positions[robot] = tuple(int(v)
                                          for v in self.grid.cell_of(np.asarray(pose[:2])))

    def gain_for(self, robot, now=0.0):
        """Return the per-voxel gain (V,) the strategy plans with for ``robot``."""
        return self._planning_gain(robot, now)[0]

    def _reserved_for(self, robot, now):
        """Return the reservations discounted for ``robot`` (others', not timed out)."""
        return tuple(res for r, res in self.reservations.items() if r != robot
                     and now - res.stamp <= self.config.reservation_timeout)

    def _planning_gain(self, robot, now):
        """Return (gain (V,) float64, basis): the gain for ``robot`` and what it derives from
        (the team map, its version, the reservations discounted and the robot's role; None when
        not the team's)."""
        role = self.config.role_of(robot)
        if self.strategy == 'uncoordinated':
            return self.own[robot].gain(self.lim_cov, role), None
        gain = self.team.gain(self.lim_cov, role)
        if self.strategy != 'coordinated_plus':
            return gain, (self.team, self.team.version, (), role)
        others = self._reserved_for(robot, now)
        basis = (self.team, self.team.version, others, role)
        if not others:
            return gain, basis
        ids, k = np.unique(np.concatenate([res.voxels for res in others]), return_counts=True)
        # the gain once the reserved views arrive, each expected to give psi_hat (eq. 10-13
        # with k more observations): |psi_hat - psi| * n / (n + k) / (n + k + 1)
        n = self.team.n[ids].astype(np.float64)
        k = k.astype(np.float64)
        out = gain.copy()
        out[ids] = gain[ids] * (n + 1.0) * n / ((n + k) * (n + k + 1.0))
        return out, basis

    def _changes_from(self, basis):
        """Return the voxel ids where the gain of ``basis`` may differ from the gain of the
        planner's whole-map field, or None when that is not known."""
        old = self._field_basis
        if old is None or basis is None or old[0] is not basis[0] or old[3] != basis[3]:
            return None
        fused = basis[0].changed_since(old[1])
        if fused is None:
            return None
        was = {id(res): res for res in old[2]}
        now = {id(res): res for res in basis[2]}
        moved = [res.voxels for key, res in was.items() if key not in now]
        moved += [res.voxels for key, res in now.items() if key not in was]
        return np.concatenate([fused] + moved) if moved else fused

    def _whole_map_pays(self, robot, gain, basis, pose, remaining):
        """Return True when the whole-map field is the cheaper way to this request's rewards.

        remaining: requests of the batch still to answer, this one included. A field computed
        or updated now serves, in coordinated, every one of them (they plan on the same gain).
        In coordinated_plus each later request needs an update of its own (the reservations of
        about CHANGED_VIEWS views change between two robots), or its own window if that is
        cheaper; the estimate for it is taken from this robot's reserved view.
        """
        fields = self.planner.fields
        if basis is None or self.strategy in ('random', 'random_heading'):
            return False
        if self.planner.whole_map or fields.holds(gain):
            return True
        local = fields.window_cost(self.planner.window(np.asarray(pose, dtype=np.float64)))
        now = min(fields.update_cost(self._changes_from(basis)), fields.whole_cost())
        if self.strategy == 'coordinated':
            return now < local * remaining
        own = self.reservations.get(robot)
        if own is not None and own.cost is None:
            own.cost = fields.change_cost(own.voxels)
        later = local if own is None else min(local, CHANGED_VIEWS * own.cost)
        return now + (remaining - 1) * later < remaining * local

    def battery(self, robot):
        """Return the battery [m] ``robot`` has left after its last observation."""
        rec = self.record(robot)
        return self.config.max_travel - energy_used(rec.distance, rec.turning,
                                                    self.config.turn_energy)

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
        return self.next_goals([GoalRequest(robot, pose, now)])[0]

    def next_goals(self, requests, whole_map=None):
        """Answer requests [GoalRequest or (robot, pose, now)] in order; return their Decisions.

        The answers are those of ``next_goal`` called on each in turn (a Decision, or None when
        no candidate is left): a later request sees the reservations of the earlier ones.
        whole_map: True or False forces how the reward fields are had (a whole-map field
        cropped, or each window's own), None lets the cost estimates decide per request.
        """
        return list(self.iter_next_goals(requests, whole_map))

    def iter_next_goals(self, requests, whole_map=None):
        """next_goals, yielding each Decision (or None) as soon as it is made: a caller can
        send the first answer while the later ones are decided. The requests are checked
        before the first is answered (an unknown robot raises KeyError then)."""
        reqs = [r if isinstance(r, GoalRequest) else GoalRequest(*r) for r in requests]
        for req in reqs:
            self.record(req.robot)  # an unknown robot fails the batch before any answer
        return (self._answer(req, whole_map, len(reqs) - k) for k, req in enumerate(reqs))

    def _answer(self, req, whole_map, remaining):
        robot, pose, now = int(req.robot), req.pose, req.now
        rec = self.record(robot)
        rec.requests += 1
        rec.last_seen = now
        rec.lost = False
        pose = self.planning_pose(pose)
        if pose is None:
            rec.refusal = NoGoal(NO_CANDIDATE)
            return None
        if self.strategy == 'coordinated_plus':
            self.positions[robot] = tuple(int(v) for v in self.grid.cell_of(np.asarray(pose[:2])))
        excluded = self._excluded(robot)
        rng = self.rngs[robot] if self.strategy in ('random', 'random_heading') else None
        gain, basis = self._planning_gain(robot, now)
        use = whole_map if whole_map is not None else self._whole_map_pays(robot, gain, basis,
                                                                           pose, remaining)
        if use and basis is not None and rng is None:
            self.planner.fields.prepare(gain, self._changes_from(basis))
            self._field_basis = basis
        decision = self.planner.decide(gain, pose, tuple(excluded), rng, self.battery(robot))
        rec.refusal = decision if isinstance(decision, NoGoal) else None
        if rec.refusal is not None:
            return None
        if self.strategy == 'coordinated_plus':
            c = self.camera.centre(decision.goal)
            self.reservations[robot] = Reservation(
                decision.cell, voxels_in_view(self.camera, self.grid, c,
                                              self.camera.axis(decision.goal[2])), now,
                goal=np.asarray(decision.goal, dtype=np.float64))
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
        at pose (x, y, yaw), as its decision weighs them (the heat map of a decision: from the
        planning pose, affordable candidates only)."""
        pose = self.planning_pose(pose)
        if pose is None:
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
        return self.planner.utility_field(self.gain_for(robot, now), pose,
                                          tuple(self._excluded(robot)), self.battery(robot))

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
