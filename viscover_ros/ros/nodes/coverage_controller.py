"""coverage_controller: the central controller of the paper (one for the team).

Subscribes  observations             viscover_interfaces/Observation (reliable, transient local)
            robot_<i>/explorer_state std_msgs/String (transient local): each explorer's state,
                                     repeated as its heartbeat
Serves      coverage/next_goal       viscover_interfaces/NextGoal, for any robot (one that joins)
            robot_<i>/next_goal      viscover_interfaces/NextGoal, robot i's own (for every
                                     robot of the team): its answers go to robot i alone, where
                                     those of coverage/next_goal reach every client of it
Publishes   observations/ack         viscover_interfaces/ObservationAck (reliable): what is held
            map                      nav_msgs/OccupancyGrid (reliable, transient local)
            scene/points             sensor_msgs/PointCloud2, the scene (transient local)
            coverage/voxels          sensor_msgs/PointCloud2, full voxels coloured by coverage
                                     (x, y, z, rgb, coverage, observations; transient local)
            coverage/stats           viscover_interfaces/CoverageStats, every stats_period, at
                                     once when a robot stops or is lost, and a last time at
                                     shutdown, after the last metrics.json (so the two agree)
            coverage/markers         visualization_msgs/MarkerArray (transient local): each
                                     robot's goal, camera frustum and name, and the last
                                     decision's candidate utilities as a heat map
All names are relative: a namespace or a remapping rewires them. Frames: everything in map_frame.

The team: robots 0..robots-1 from the start; a robot with another id joins on its first view
or request, up to max_robots (a request beyond that is answered with success false and the
reason, a view is dropped and counted). A robot is lost when its explorer is silent for
robot_timeout (no heartbeat, no request) or leaves the graph without having said that it
stopped; it is back when its explorer talks again. A robot that stops is released from its
coordinated_plus reservation (it keeps its cell: it stands there); one that is lost from its
reservation and its cell. Observations are checked (robot id,
pose, cloud layout, finite values, points inside the scene, duplicates by (robot, step)) and
for plausibility (core.plausibility: both frames map_frame, the camera on the map, an odometer
that never runs backwards, a stamp from this run), and a bad one is dropped with a counted
warning; no callback raises. A next_goal request whose pose is not in map_frame is refused
(success false, the reason): the controller does not transform poses. Where each next_goal's
time goes (waiting for its view, the lock, the decision) is written to next_goal_timing.csv
(nodes/request_timing.py) with the run's other files. The fusion, the decisions and
the metrics are those of viscover_ros.core.controller, exactly as in the headless runner. With
a checkpoint file the whole state (the lost and stopped robots too) is saved after
checkpoint_every fusions (at most every checkpoint_period, in a background thread) and at once
at every change of a robot's state, and restored at start, so a killed controller comes back
where it was. Acknowledges on observations/ack (viscover_interfaces/ObservationAck, reliable)
the observations it holds for good (in a written checkpoint when it keeps one): the senders
(nodes/observation_sender.py) resend the rest. Requests are answered without a coroutine
waiting in the executor (rclpy_ext.DeferringExecutor): a request waits in a queue until its
robot's observation is processed, and the requests that are ready together are answered in one
CoverageController.next_goals call (the same answers as one after the other). Live parameter
changes (alpha, strategy, timeouts, ...) take effect at the next decision.
"""

from concurrent.futures import ThreadPoolExecutor
import math
from pathlib import Path
import threading
import time

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.duration import Duration
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from viscover_interfaces.msg import CoverageStats, Observation, ObservationAck, RobotStats
from viscover_interfaces.srv import NextGoal
from viscover_ros.core import params as P
from viscover_ros.core import plausibility
from viscover_ros.core.controller import CoverageController, LIVE, TeamFull, UnknownRobot
from viscover_ros.core.costs import energy_used, wrap
from viscover_ros.core.metrics import team_metrics
from viscover_ros.core.planner import nearest_heading
from viscover_ros.ros import convert
from viscover_ros.ros.answers import Answers
from viscover_ros.ros.graph import ViscoverNode
from viscover_ros.ros.observation_sender import ACK_QOS, ack_topic
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.qos import LATCHED, NEXT_GOAL, OBSERVATIONS, RELIABLE
from viscover_ros.ros.rclpy_ext import DeferredService
from viscover_ros.ros.request_timing import RequestTimer, TIMING_FILE, TIMING_HEADER
from viscover_ros.ros.spin import spin_node
from viscover_ros.runs import checkpoint
from viscover_ros.runs.files import csv_text, DECISIONS_HEADER, OBSERVATIONS_HEADER
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.scene.model import Scene
from viscover_ros.util import atomic
from viscover_ros.util.cpus import format_cpus, parse_cpus, pin
from viscover_ros.util.errors import ConfigError

POINT_MATCH_TOLERANCE = 1e-3  # [m] an indexed point must match the scene point (float32 cloud)
FUTURE_STAMP_TOLERANCE = 60.0  # [s] observations stamped further ahead are refused
WARN_PERIOD = 1.0  # [s] between two warnings of the same kind
LIVENESS_PERIOD = 1.0  # [s] between two checks for lost robots
FINAL_ACK_TIMEOUT = 3.0  # [s] the last stats wait this long for every subscriber to have them
HOUSEKEEPING_PERIOD = 0.05  # [s] between two looks at expired waits and a checkpoint due
OBSERVATION_DRAIN = 32  # views fused in one turn of the executor at most (see __init__)


class Pending:
    """A next_goal request not answered yet: waiting for its robot's observation, or ready."""

    def __init__(self, robot, request, header, pose, want, phases, deadline, service):
        self.robot = robot
        self.request = request
        self.header = header
        self.service = service  # answered through the service it came from
        self.pose = pose
        self.want = want
        self.phases = phases
        self.deadline = deadline  # [s, steady clock] answered without waiting further then
        self.waited = False
        self.note = ''


class RobotTally:
    """Per-robot figures for metrics.json, updated as observations arrive."""

    FIELDS = ('distance', 'turning', 'rotations', 'rotations_in_place', 'rotation_rad',
              'observations', 'pending', 'state', 'contacted', 'explorer_seen')

    def __init__(self):
        self.distance = 0.0
        self.turning = 0.0
        self.rotations = 0
        self.rotations_in_place = 0
        self.rotation_rad = 0.0
        self.observations = 0
        self.pending = None  # (turned, in_place, rotation) of the goal it is driving to
        self.state = ''  # the explorer's last explorer_state
        self.heard = time.monotonic()  # the explorer's last sign of life [s, steady clock]
        self.contacted = False  # its explorer was heard from at least once
        self.explorer_seen = False  # its explorer_state was received (the explorer exists)
        self.absent_checks = 0  # liveness checks in a row that did not see its explorer

    @property
    def finished(self):
        return self.state.startswith('stopped')

    def summary(self, robot, lost):
        """Return the per_robot entry of metrics.json."""
        return {'robot': robot, 'distance_m': self.distance, 'rotations': self.rotations,
                'rotations_in_place': self.rotations_in_place,
                'rotation_rad': self.rotation_rad, 'turning_rad': self.turning,
                'moves': max(0, self.observations - 1), 'observations': self.observations,
                'lost': lost, 'stopped': self.state[len('stopped: '):].split(';')[0]
                if self.finished else ''}

    def to_dict(self):
        return {k: getattr(self, k) for k in self.FIELDS}

    def load(self, d):
        for k, v in d.items():
            setattr(self, k, tuple(v) if k == 'pending' and v is not None else v)


class CoverageControllerNode(ViscoverNode):
    """Wiring of core.controller.CoverageController to topics and the next_goal service."""

    def __init__(self, **kwargs):
        super().__init__('coverage_controller', **kwargs)
        self.params = declare_parameters(self, 'coverage_controller', check=self.check_parameters,
                                         apply=self.apply_parameters)
        p = self.params
        cpus = parse_cpus(p['cpu_affinity'])
        if cpus:  # every thread, DDS's too (they exist already: rclpy made them)
            pin(0, cpus)
            self.get_logger().info(f'runs on CPUs {format_cpus(cpus)} (cpu_affinity)')
        self.frame = p['map_frame']
        self.scene_dir = resolve_scene(p['scene'])
        self.scene = Scene.load(self.scene_dir)
        self.ctrl = CoverageController.from_params(self.scene, p)
        self.lock = threading.RLock()  # the core controller is not thread-safe
        self.tally, self.processed, self.steps = {}, {}, {}
        self.own_services = {}  # robot -> its own next_goal service (robot_<i>/next_goal)
        self.last_pose = {}  # robot -> (x, y, yaw) of its last view
        self.last_goal = {}  # robot -> (x, y, yaw) of its last goal
        self.heat = None  # (cells (K, 2), utility (K,)) of the last decision
        self.waiting = []  # Pending requests waiting for their robot's observation
        self.ready = []  # Pending requests to answer, in the order they became ready
        self.rows = []  # observations.csv, in fusion order
        self.decisions = []  # decisions.csv
        # the run's tables go to append-only files beside the checkpoint (TableFiles)
        self.table_files = checkpoint.TableFiles(p['checkpoint']) if p['checkpoint'] else None
        # the same, packed for the checkpoint (robot, step and candidates are integers)
        self.row_table = checkpoint.Table(len(OBSERVATIONS_HEADER), ints=(0, 1))
        self.decision_table = checkpoint.Table(len(DECISIONS_HEADER),
                                               ints=(0, 1, len(DECISIONS_HEADER) - 1))
        self.timing = RequestTimer()  # where each next_goal's time goes (next_goal_timing.csv)
        self.answers = Answers(self)  # next_goal answers, sent again when DDS drops one
        self.dropped = {}
        self.warned = {}
        self.points_dropped = 0
        # implausible observations (core.plausibility): the run's start, the map, odometers
        self.run_started = self.get_clock().now().nanoseconds * 1e-9
        self.bounds = plausibility.map_bounds(self.scene.grid)
        self.odometers = plausibility.Odometers()
        self.rejected = 0
        self.requests = 0
        self.dirty = True
        self.files_dirty = False
        self.markers_dirty = True
        self.since_checkpoint = 0
        self.checkpoint_time = -math.inf  # [s, steady clock] of the last checkpoint taken
        self.unacked = set()  # robots whose senders have not been told what is held
        self.ack_lock = threading.Lock()  # unacked (the writer thread takes only this one)
        # the checkpoint is written in this thread, from a copy taken under the lock: the
        # fusions and decisions go on meanwhile; one thread keeps the writes in order
        self.writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix='checkpoint')
        self.written = {}  # run file -> rows already in it (the rest is appended)
        self.lag_max = 0.0
        self.points_window = (time.monotonic(), 0)
        self.run_dir = p['run_dir']
        self.restored = 0
        self.events = 0  # messages and requests handled (a stop drains until it settles)

        self.map_pub = self.create_publisher(convert.OccupancyGridMsg, 'map', LATCHED)
        self.scene_pub = self.create_publisher(convert.PointCloud2, 'scene/points', LATCHED)
        self.voxels_pub = self.create_publisher(convert.PointCloud2, 'coverage/voxels', LATCHED)
        self.stats_pub = self.create_publisher(CoverageStats, 'coverage/stats', RELIABLE)
        self.markers_pub = self.create_publisher(MarkerArray, 'coverage/markers', LATCHED)
        # observations and requests in separate groups: a request may wait for an observation
        self.obs_group = MutuallyExclusiveCallbackGroup()
        self.srv_group = ReentrantCallbackGroup()
        self.misc = MutuallyExclusiveCallbackGroup()
        for r in list(self.ctrl.robot_ids):
            self._track(r)
        if p['checkpoint']:
            self._restore()
        obs_sub = self.create_subscription(Observation, 'observations',
                                           self.observation_callback, OBSERVATIONS,
                                           callback_group=self.obs_group)
        # the views queued together are fused in one turn of the executor (LeanExecutor's
        # drain): a request taken with its robot's view queued behind others' waited one turn
        # per view before it (38-42 % of the 16-robot team's requests, benchmarks/load.py)
        obs_sub.drain = OBSERVATION_DRAIN
        self.ack_pub = self.create_publisher(ObservationAck, ack_topic(
            self.resolve_topic_name('observations')), ACK_QOS)
        # answered when ready (rclpy_ext.DeferredService): no coroutine waits in the executor
        self.next_goal_srv = DeferredService(self, NextGoal, 'coverage/next_goal',
                                             self.next_goal_callback, self.answers,
                                             qos_profile=NEXT_GOAL, callback_group=self.srv_group)
        # the requests that became ready are answered together (one next_goals call) once the
        # executor has taken what was ready with them
        self.answer_gc = self.create_guard_condition(self.answer_ready,
                                                     callback_group=self.srv_group)
        self.create_timer(HOUSEKEEPING_PERIOD, self.housekeeping_callback,
                          callback_group=self.misc)
        self.stats_timer = self.create_timer(p['stats_period'], self.stats_callback,
                                             callback_group=self.misc)
        self.create_timer(LIVENESS_PERIOD, self.liveness_callback, callback_group=self.misc)
        stamp = self.get_clock().now().to_msg()
        self.map_pub.publish(convert.occupancy_msg(self.scene.occupancy, self.frame, stamp))
        self.scene_pub.publish(convert.xyz_cloud(self.scene.points, self.frame, stamp))
        self.get_logger().info(
            f'scene {self.scene_dir}: {len(self.scene.points)} points, '
            f'{self.scene.grid.n_voxels} voxels; strategy {self.ctrl.strategy}, '
            f'{len(self.ctrl.robot_ids)} robots (up to {p["max_robots"]})'
            + (f'; restored {self.restored} observations from {p["checkpoint"]}'
               if self.restored else ''))

    # -------------------------------------------------------------- the team

    def _track(self, robot):
        """Start following robot ``robot``: its tallies and its explorer's state."""
        self.tally[robot] = RobotTally()
        self.processed[robot] = 0
        self.steps[robot] = set()
        self.create_subscription(String, f'robot_{robot}/explorer_state',
                                 lambda msg, r=robot: self.state_callback(r, msg), LATCHED,
                                 callback_group=self.misc)
        # the robot's own next_goal: DDS delivers a service's answers to every client of it (the
        # client drops those not its own), so with one service for the team each answer went to
        # all 64 robots' clients (benchmarks/load.py)
        own = DeferredService(self, NextGoal, f'robot_{robot}/next_goal',
                              lambda request, header, r=robot: self.next_goal_callback(
                                  request, header, r), self.answers,
                              qos_profile=NEXT_GOAL, callback_group=self.srv_group)
        self.own_services[robot] = own

    def join(self, robot):
        """Make sure ``robot`` is in the team (it joins up to max_robots robots); raise
        UnknownRobot or TeamFull with the reason otherwise."""
        robot = int(robot)
        with self.lock:
            if robot in self.ctrl.records:
                return robot
            active = [r for r in self.ctrl.robot_ids
                      if not self.ctrl.records[r].lost and not self.tally[r].finished]
            if len(active) >= self.params['max_robots']:
                raise TeamFull(f'robot {robot} cannot join: {len(active)} robots are active '
                               f'(max_robots {self.params["max_robots"]})')
            self.ctrl.add_robot(robot)
            self._track(robot)
            self.files_dirty = self.dirty = True
        self.get_logger().info(f'robot {robot} joined the team')
        return robot

    # -------------------------------------------------------------- parameters

    def check_parameters(self, changed, merged):
        """Refuse a live change the controller cannot apply (raise ConfigError)."""
        if changed.get('strategy') == 'uncoordinated' and not self.ctrl.own_maps:
            raise ConfigError("parameter strategy: uncoordinated needs each robot's own map "
                              'from its first view: start the controller with it')

    def apply_parameters(self, changed):
        """Apply accepted live changes: the planner, the strategy, the stats period."""
        with self.lock:
            self.ctrl.reconfigure({k: v for k, v in changed.items()
                                   if P.BY_NAME[k].applies in LIVE})
            self.files_dirty = True
        if 'stats_period' in changed:
            self.stats_timer.cancel()
            self.destroy_timer(self.stats_timer)
            self.stats_timer = self.create_timer(changed['stats_period'], self.stats_callback,
                                                 callback_group=self.misc)

    # -------------------------------------------------------------- checkpoint

    def identity(self):
        return {'scene': str(self.scene_dir), 'strategy': self.params['strategy'],
                'robots': int(self.params['robots']), 'voxels': self.scene.grid.n_voxels}

    def _restore(self):
        path = Path(self.params['checkpoint'])
        if not path.exists():
            return
        extra = checkpoint.load(path, self.ctrl, self.identity(), self.table_files)
        for r in self.ctrl.robot_ids:
            if r not in self.tally:
                self._track(r)  # a robot that had joined before the restart
        for r, d in extra['tally'].items():
            self.tally[int(r)].load(d)
        self.processed = {int(r): v for r, v in extra['processed'].items()}
        self.steps = {int(r): checkpoint.from_runs(v) for r, v in extra['steps'].items()}
        self.rows = self.row_table.rows(extra['rows'])
        self.decisions = self.decision_table.rows(extra['decisions'])
        self.dropped = extra['dropped']
        self.points_dropped = extra['points_dropped']
        self.restored = len(self.rows)
        for robot, *pose, _ in self.rows:
            self.last_pose[robot] = tuple(pose[1:4])
        self.run_started = extra.get('run_started', self.run_started)
        for robot, step, *_, distance in self.rows:
            self.odometers.add(robot, step, distance)

    def _save_checkpoint(self, wait=True):
        """Take the checkpoint (call with the lock held) and write it in the writer thread.

        wait: return once it is written (a robot that stops, is lost or is back: that record
        is never lost); else return at once (after fusions, at most every checkpoint_period).
        Once written, the senders are told which observations it holds (acknowledged).
        """
        if not self.params['checkpoint']:
            return
        steps = {str(r): checkpoint.runs(v) for r, v in self.steps.items()}
        extra = {'tally': {str(r): t.to_dict() for r, t in self.tally.items()},
                 'processed': {str(r): v for r, v in self.processed.items()},
                 'steps': steps, 'dropped': dict(self.dropped),
                 'points_dropped': self.points_dropped, 'run_started': self.run_started}
        snap = checkpoint.snapshot(self.ctrl, self.identity(), extra, {
            'rows': self.row_table.array(self.rows),
            'decisions': self.decision_table.array(self.decisions)})
        with self.ack_lock:
            acks = {r: self.steps[r].copy() for r in self.unacked}
            self.unacked = set()
        self.since_checkpoint = 0
        self.checkpoint_time = time.monotonic()
        job = self.writer.submit(self._write_checkpoint, snap, acks)
        if wait:
            job.result()

    def _write_checkpoint(self, snap, acks):
        """The writer thread: write a snapshot, then acknowledge what it holds."""
        try:
            checkpoint.write(self.params['checkpoint'], snap, self.table_files)
        except (OSError, checkpoint.CheckpointError) as exc:
            # not acknowledged: the senders keep those observations and send them again
            self.get_logger().error(f'checkpoint {self.params["checkpoint"]} not written: '
                                    f'{exc}', throttle_duration_sec=10.0)
            with self.ack_lock:
                self.unacked.update(acks)
            return
        for robot, steps in acks.items():
            self._acknowledge(robot, steps)

    def _acknowledge(self, robot, steps):
        """Tell the senders which observations of ``robot`` are held: ``steps`` (set)."""
        msg = ObservationAck()
        msg.header.frame_id = self.frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.robot_id = int(robot)
        n = 0
        while n in steps:
            n += 1
        top = max(steps) + 1 if steps else 0
        msg.next_step = n
        msg.received_until = top
        if top > n:
            msg.missing = [s for s in range(n, top) if s not in steps]
        self.ack_pub.publish(msg)

    def _held(self, robot):
        """``robot``'s observations are processed: acknowledge them now, or with the next
        checkpoint when there is one (lock held)."""
        if self.params['checkpoint']:
            with self.ack_lock:
                self.unacked.add(robot)
        else:
            self._acknowledge(robot, self.steps[robot])

    # ------------------------------------------------------------------ observations

    def _drop(self, reason, detail):
        """Count a dropped observation and warn (at most once a second per reason)."""
        self.dropped[reason] = self.dropped.get(reason, 0) + 1
        now = time.monotonic()
        if now - self.warned.get(reason, -math.inf) >= WARN_PERIOD:
            self.warned[reason] = now
            self.get_logger().warning(f'observation dropped ({reason}): {detail} '
                                      f'[{self.dropped[reason]} so far]')

    def observation_callback(self, msg):
        """Check, convert and fuse one Observation; drop and count a bad one.

        A well-formed cloud with no points (fields x, y, z declared, width 0) is a real view of
        empty space and is fused: its voxels in view become empty, as in the headless runner.
        A cloud that declares nothing is dropped as empty. Once an observation is fused or
        dropped it counts as processed for the robot's waiting next_goal request. A robot not
        in the team joins with its first view.
        """
        self.events += 1
        start = time.monotonic()
        try:
            robot = self.join(msg.robot_id)
        except UnknownRobot as exc:
            return self._drop('unknown_robot', exc.args[0])
        except TeamFull as exc:
            return self._drop('team_full', str(exc))
        step = int(msg.step)
        with self.lock:
            if step in self.steps[robot]:
                # a sender resends what it was not told is held: tell it (again)
                self._held(robot)
                return self._drop('duplicate', f'robot {robot} step {step} again')
            self.steps[robot].add(step)
        try:
            self._fuse(robot, msg)
        finally:
            self.timing.observation(robot, start, time.monotonic())
            with self.lock:
                self.processed[robot] += 1
                self._held(robot)
                self._wake(robot)

    def _fuse(self, robot, msg):
        try:
            pose = convert.planar_pose(msg.camera_pose)
            xyz, index = convert.observation_points(msg.points)
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            now = self.get_clock().now().nanoseconds * 1e-9
            if stamp > now + FUTURE_STAMP_TOLERANCE:
                raise convert.MessageError(f'stamped {stamp - now:.0f} s in the future')
            if not (math.isfinite(msg.distance_m) and math.isfinite(msg.turning_rad)):
                raise convert.MessageError('non-finite odometer')
        except convert.MessageError as exc:
            return self._drop('malformed', f'robot {robot}: {exc}')
        if len(xyz) == 0:
            if not {'x', 'y', 'z'} <= {f.name for f in msg.points.fields}:
                return self._drop('empty', f'robot {robot} sent an empty cloud with no fields')
            points, n_bad = xyz, 0
        else:
            points, n_bad = self._scene_points(xyz, index)
            if len(points) == 0:
                return self._drop('outside_scene', f'robot {robot}: no point lies in the scene')
        problem = plausibility.observation_problem(
            msg.header.frame_id, msg.points.header.frame_id, self.frame, pose[:2], stamp,
            self.run_started, float(msg.distance_m), float(msg.turning_rad),
            *self.odometers.neighbours(robot, int(msg.step)), self.bounds,
            self.params['max_travel'])
        if problem is not None:
            return self._drop(problem[0], f'robot {robot}: {problem[1]}')
        with self.lock:
            self.odometers.add(robot, int(msg.step), float(msg.distance_m))
            self.points_dropped += n_bad
            rec = self.ctrl.records[robot]
            lost = rec.lost
            self.ctrl.observe(robot, pose, points, time.monotonic(), float(msg.distance_m),
                             float(msg.turning_rad))
            rec.lost = lost  # a view is the camera's doing: only the explorer says it lives
            self.last_pose[robot] = pose
            t = self.tally[robot]
            if t.pending is not None:
                turned, in_place, rot = t.pending
                t.rotations += int(turned)
                t.rotations_in_place += int(in_place)
                t.rotation_rad += rot
                t.pending = None
            t.observations += 1
            t.distance = float(msg.distance_m)
            t.turning = float(msg.turning_rad)
            self.rows.append((robot, int(msg.step), *pose, float(msg.distance_m)))
            if stamp > 0:
                self.lag_max = max(self.lag_max, now - stamp)
            start, n = self.points_window
            self.points_window = (start, n + len(points))
            self.dirty = self.files_dirty = True
            self.since_checkpoint += 1
            self._checkpoint_if_due()

    def _checkpoint_if_due(self):
        """Take a checkpoint in the background when fusions made one due (lock held)."""
        p = self.params
        # due after checkpoint_every fusions, or when a sender waits for its acknowledgement
        due = self.since_checkpoint >= p['checkpoint_every'] or self.unacked
        if (due and p['checkpoint']
                and time.monotonic() - self.checkpoint_time >= p['checkpoint_period']):
            self._save_checkpoint(wait=False)

    def _scene_points(self, xyz, index):
        """Return (points (K, 3) [m] to fuse, count dropped): scene points by index when given.

        An indexed point must lie where the scene has it (a cloud from another scene is
        refused point by point); an unindexed point (a real robot) is used as sent, and points
        outside the voxel grid are dropped.
        """
        scene = self.scene.points
        idx_ok = (index >= 0) & (index < len(scene))
        use = xyz.copy()
        if idx_ok.any():
            ref = scene[index[idx_ok]]
            match = np.all(np.abs(ref - xyz[idx_ok]) <= POINT_MATCH_TOLERANCE
                           + 1e-6 * np.abs(ref), axis=1)
            sel = np.flatnonzero(idx_ok)
            use[sel[match]] = ref[match]  # the exact float64 scene point
            idx_ok[sel[~match]] = False
        bad_index = (index >= 0) & ~idx_ok
        # a box test (no voxel indices: the descriptor computes those once, and ignores the
        # rare point a rounding puts on the far boundary)
        lo = self.scene.grid.origin_array
        hi = lo + self.scene.grid.extent
        inside = np.all((use >= lo) & (use < hi), axis=1) & ~bad_index
        if inside.all():
            return use, 0
        return use[inside], int(len(use) - inside.sum())

    # ------------------------------------------------------------------ liveness

    def heard_from(self, robot):
        """Note a sign of life of ``robot``'s explorer (its heartbeat or a request)."""
        with self.lock:
            t, rec = self.tally[robot], self.ctrl.records[robot]
            t.heard = time.monotonic()
            t.contacted = True
            t.absent_checks = 0
            if rec.lost and not t.finished:
                rec.lost = False
                self.files_dirty = self.dirty = True
                self._save_checkpoint()
                self.get_logger().info(f'robot {robot} is back')

    def state_callback(self, robot, msg):
        """explorer_state: the explorer's heartbeat; 'stopped: ...' releases the robot."""
        self.events += 1
        with self.lock:
            t, rec = self.tally[robot], self.ctrl.records[robot]
            stopping = msg.data.startswith('stopped') and not t.finished
            t.explorer_seen = True
            if msg.data != t.state:
                t.state = msg.data
                self.files_dirty = True
            if stopping:
                rec.lost = False  # it said why it stopped: stopped, not lost
                self.ctrl.retire(robot)
                t.pending = None
                self.dirty = self.markers_dirty = True
                self._save_checkpoint()
        self.heard_from(robot)
        if stopping:
            self.get_logger().info(f'robot {robot} {msg.data}')
            self.stats_callback()  # say so at once

    def _running(self, robot, sent):
        """A request's count of views sent: the explorer's state between its heartbeats (it
        repeats explorer_state only when it has not asked for a goal within heartbeat_period)."""
        with self.lock:
            t = self.tally[robot]
            text = f'running; observations {sent}'
            if not t.finished and not t.state.startswith('stopped') and t.state != text:
                t.state = text
                self.files_dirty = True

    def _robot_stopped(self, robot, request, response):
        """A stopping explorer's last request: note why it stopped, checkpoint, answer."""
        state = String(data=f'stopped: {request.stopped}; observations '
                            f'{int(request.observations_sent)}')
        self.state_callback(robot, state)
        response.success = True
        response.message = f'robot {robot} stopped: {request.stopped}'
        return response

    def liveness_callback(self):
        """Mark lost the robots whose explorer went silent or left the graph."""
        now = time.monotonic()
        explorers = {ns for name, ns in self.get_node_names_and_namespaces()
                     if name == 'explorer'}
        changed = False
        with self.lock:
            for r in self.ctrl.robot_ids:
                t, rec = self.tally[r], self.ctrl.records[r]
                if rec.lost or t.finished or not t.contacted:
                    continue  # a robot that never showed up is not lost, just not started
                silent = now - t.heard > self.params['robot_timeout']
                # only an explorer that was seen can leave the graph (a client that only sends
                # requests is judged by its silence)
                absent = t.explorer_seen and f'/robot_{r}' not in explorers
                t.absent_checks = t.absent_checks + 1 if absent else 0
                # absent twice in a row: discovery churn, or a last explorer_state still on its
                # way from a robot that just finished, is not a lost robot
                gone = t.absent_checks >= 2
                if silent or gone:
                    self.ctrl.release(r)
                    t.pending = None
                    self.files_dirty = self.dirty = self.markers_dirty = True
                    why = (f'its explorer is silent for {now - t.heard:.0f} s' if silent
                           else 'its explorer left the graph')
                    self.get_logger().warning(f'robot {r} lost ({why}): its goal and '
                                              f'reservation are released')
                    changed = True
            if changed:
                self._save_checkpoint()
        if changed:
            self.stats_callback()  # say so at once

    # ---------------------------------------------------------------------- requests

    def _wake(self, robot):
        """Move the requests of ``robot`` waiting for what is processed now to the ready ones
        (lock held)."""
        keep, woke = [], False
        for item in self.waiting:
            if item.robot == robot and self.processed[robot] >= item.want:
                self._make_ready(item)
                woke = True
            else:
                keep.append(item)
        if woke:
            self.waiting = keep

    def _make_ready(self, item):
        """Queue ``item`` for the next batch of answers (lock held)."""
        item.phases.ready(item.waited)
        if not self.ready:
            self.answer_gc.trigger()
        self.ready.append(item)

    def housekeeping_callback(self):
        """Answer the requests that waited observation_wait in vain; take a checkpoint due."""
        now = time.monotonic()
        with self.lock:
            if self.waiting:
                keep = []
                for item in self.waiting:
                    if now >= item.deadline:
                        item.note = (f' (answered without waiting further for observation '
                                     f'{item.want}: {self.processed[item.robot]} processed)')
                        self._make_ready(item)
                    else:
                        keep.append(item)
                self.waiting = keep
            self._checkpoint_if_due()

    def _respond(self, item_or_header, response, service=None):
        header = getattr(item_or_header, 'header', item_or_header)
        service = getattr(item_or_header, 'service', service) or self.next_goal_srv
        try:
            service.answer(response, header)  # again if DDS drops it (Answers)
        except Exception as exc:
            self.get_logger().warning(f'next_goal answer not sent: {exc!r}',
                                      throttle_duration_sec=5.0)

    def next_goal_callback(self, request, header, own=None):
        """Take a NextGoal request (on coverage/next_goal, or on robot ``own``'s own service):
        answer at once a refusal or a stop; otherwise wait for the robot's latest observation
        (without holding the executor), then answer it with the others that are ready
        (answer_ready)."""
        self.requests += 1
        self.events += 1
        response = NextGoal.Response()
        service = self.next_goal_srv if own is None else self.own_services[own]
        try:
            if own is not None and int(request.robot_id) != own:
                raise convert.MessageError(f"robot_id {request.robot_id} on robot {own}'s "
                                           f'own next_goal service')
            robot = self.join(request.robot_id)
            pose = convert.planar_pose(request.pose.pose)
            problem = plausibility.goal_request_problem(request.pose.header.frame_id, self.frame)
            if problem is not None:
                raise convert.MessageError(f'robot {robot}: {problem}')
        except (UnknownRobot, TeamFull, convert.MessageError) as exc:
            self.rejected += 1
            response.success = False
            response.message = exc.args[0] if isinstance(exc, UnknownRobot) else str(exc)
            return self._respond(header, response, service)
        if request.stopped:
            return self._respond(header, self._robot_stopped(robot, request, response), service)
        self.heard_from(robot)
        want = int(request.observations_sent)
        self._running(robot, want)
        stamp = request.pose.header.stamp
        phases = self.timing.request(robot, 'team' if own is None else 'own',
                                     stamp.sec + stamp.nanosec * 1e-9,
                                     getattr(header, 'source_timestamp', 0) * 1e-9,
                                     getattr(header, 'received_timestamp', 0) * 1e-9)
        item = Pending(robot, request, header, pose, want, phases,
                       time.monotonic() + self.params['observation_wait'], service)
        with self.lock:
            if self.processed[robot] >= want:
                self._make_ready(item)
            else:
                item.waited = True
                self.waiting.append(item)

    def answer_ready(self):
        """Answer every ready request in one CoverageController.next_goals pass (the answers
        are those of answering them one after the other, in the order they became ready),
        each sent as soon as it is decided: the first of a batch of 16 no longer waits for
        the 15 decisions after it."""
        with self.lock:
            batch, self.ready = self.ready, []
            asked = []
            now = time.monotonic()
            for item in batch:
                item.phases.locked()
                request, robot, pose = item.request, item.robot, item.pose
                if request.previous_goal_failed:
                    g = request.failed_goal.pose.position
                    cell = self.scene.grid.cell_of(np.array([g.x, g.y]))
                    self.ctrl.blacklist(robot, tuple(int(v) for v in cell))
                    self.get_logger().info(f'robot {robot}: goal ({g.x:.1f}, {g.y:.1f}) '
                                           f'blacklisted ({request.previous_goal_failure})')
                if self.ctrl.planning_pose(pose) is None:
                    self.rejected += 1
                    response = NextGoal.Response()
                    response.success = False
                    response.message = (f'robot {robot}: pose ({pose[0]:.2f}, {pose[1]:.2f}) '
                                        f'is not on (or next to) a free cell of the map')
                    item.phases.done(False)
                    self._respond(item, response)
                    continue
                asked.append(item)
            decision = None
            if asked:
                stamp = self.get_clock().now().to_msg()
                wall = self.get_clock().now().nanoseconds * 1e-9
                decisions = self.ctrl.iter_next_goals([(i.robot, i.pose, now) for i in asked])
                for item, decision in zip(asked, decisions):
                    item.phases.decided()
                    self._respond(item, self._decided(item, decision, stamp, wall))
            if decision is not None and self.markers_pub.get_subscription_count():
                self.heat = self.ctrl.heat_map(asked[-1].robot, asked[-1].pose, now)

    def _decided(self, item, decision, stamp, wall):
        """Return the NextGoal response of ``decision`` for ``item`` and note it (lock held)."""
        robot, pose = item.robot, item.pose
        response = NextGoal.Response()
        if decision is None:
            why = self.ctrl.record(robot).refusal
            response.success = False
            response.message = (
                f'robot {robot}: battery: no affordable candidate ({why.battery:.2f} m '
                f'left, the cheapest costs {why.cheapest:.2f} m)'
                if why is not None and why.reason == 'battery'
                else f'robot {robot}: no reachable candidate left')
            item.phases.done(False)
            return response
        turned = nearest_heading(pose[2]) != decision.heading
        in_place = turned and tuple(self.ctrl.planner.nav.cell_of(pose[:2])) == decision.cell
        self.tally[robot].pending = (turned, in_place,
                                     abs(float(wrap(decision.goal[2] - pose[2]))))
        self.last_pose.setdefault(robot, pose)
        self.last_goal[robot] = decision.goal
        self.markers_dirty = True
        self.decisions.append((robot, self.tally[robot].observations, wall, *decision.goal,
                               decision.utility, decision.reward, decision.move_cost,
                               decision.candidates))
        self.files_dirty = True
        response.success = True
        response.message = 'ok' + item.note
        response.goal = convert.pose_stamped(*decision.goal, self.frame, stamp)
        response.utility = decision.utility
        response.reward = decision.reward
        response.move_cost = decision.move_cost
        response.travel_m = decision.travel
        response.candidates = decision.candidates
        item.phases.done(True)
        return response

    # ------------------------------------------------------------------ publishing

    def metrics(self):
        """Return the metrics.json document of the fused map (call with the lock held)."""
        per_robot = [self.tally[r].summary(r, self.ctrl.records[r].lost)
                     for r in self.ctrl.robot_ids]
        for entry in per_robot:  # the battery as the controller knows it (core: energy_used)
            entry['energy_m'] = energy_used(entry['distance_m'], entry['turning_rad'],
                                            self.params['turn_energy'])
            entry['battery_left_m'] = max(0.0, self.params['max_travel'] - entry['energy_m'])
        return team_metrics(self.ctrl.team, per_robot, self.params,
                            {'scene': str(self.scene_dir), 'engine': 'ros',
                             'observations_dropped': dict(sorted(self.dropped.items())),
                             'points_dropped': self.points_dropped,
                             'observations_missed': self.missed(),
                             'robots_lost': [r for r in self.ctrl.robot_ids
                                             if self.ctrl.records[r].lost],
                             'restored_observations': self.restored},
                            terrain=self.ctrl.terrain)

    def missed(self):
        """Return how many observations never arrived: gaps in each robot's step counter
        (steps are 0, 1, 2, ... per robot), under the lock."""
        return sum(max(steps) + 1 - len(steps) for steps in self.steps.values() if steps)

    def _write_run(self):
        """Bring metrics.json, observations.csv, decisions.csv and the timing file up to date
        (lock held): metrics.json is rewritten, the CSV files get their new rows appended
        (each is written whole, atomically, the first time in this process: after a restart
        from the checkpoint, a row a kill cut short is gone)."""
        if not self.run_dir or not self.files_dirty:
            return
        atomic.write_json(f'{self.run_dir}/metrics.json', self.metrics())
        for name, header, rows in (('observations.csv', OBSERVATIONS_HEADER, self.rows),
                                   ('decisions.csv', DECISIONS_HEADER, self.decisions),
                                   (TIMING_FILE, TIMING_HEADER, self.timing.rows)):
            path = Path(self.run_dir) / name
            done = self.written.get(name)
            n = len(rows)
            if done is None or not path.exists():
                atomic.write_text(path, csv_text(header, rows[:n]))
            elif n > done:
                with open(path, 'a') as f:
                    f.write(csv_text(None, rows[done:n]))
            self.written[name] = n
        self.files_dirty = False

    def stats_callback(self, final=False):
        """Publish coverage/stats (and coverage/voxels when the map changed); save the run.

        final: the last stats of this controller (at shutdown), marked so."""
        with self.lock:
            self._write_run()
            m = self.metrics()
            dirty, self.dirty = self.dirty, False
            if dirty:
                full = np.flatnonzero(self.ctrl.team.n)
                psi = self.ctrl.team.psi()[full]
                n = self.ctrl.team.n[full].astype(np.float32)
            lag, self.lag_max = self.lag_max, 0.0
            start, points = self.points_window
            now = time.monotonic()
            self.points_window = (now, 0)
            robots = [(r, self.tally[r], self.ctrl.records[r]) for r in self.ctrl.robot_ids]
            summary = [(r, t.finished, t.state, len(rec.blacklist), rec.requests)
                       for r, t, rec in robots]
            # built only for a subscriber (64 robots' frusta cost 20 % of the controller's CPU):
            # they stay due until one comes (the topic is latched)
            markers = None
            if self.markers_dirty and self.markers_pub.get_subscription_count():
                markers = self._markers()
                self.markers_dirty = False
        msg = CoverageStats()
        msg.header.frame_id = self.frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.strategy = self.ctrl.strategy
        msg.voxels_observed = m['voxels_observed']
        msg.voxels_full = m['voxels_full']
        msg.voxels_empty = m['voxels_empty']
        msg.distance_m = m['distance_m']
        nan = float('nan')
        msg.voxels_per_metre = nan if m['voxels_per_metre'] is None else m['voxels_per_metre']
        msg.mean_coverage = nan if m['mean_coverage'] is None else m['mean_coverage']
        msg.coverage_deviation = (nan if m['coverage_deviation'] is None
                                  else m['coverage_deviation'])
        msg.rotations = m['rotations']
        msg.voxels_above_terrain = m['voxels_above_terrain']
        msg.energy_m = m['energy_m']
        msg.voxels_per_energy = nan if m['voxels_per_energy'] is None else m['voxels_per_energy']
        msg.turning_rad = m['turning_rad']
        msg.observations_fused = m['observations']
        msg.observations_dropped = sum(m['observations_dropped'].values())
        msg.observations_missed = m['observations_missed']
        msg.points_dropped = self.points_dropped
        msg.requests = self.requests
        msg.requests_rejected = self.rejected
        msg.fusion_lag_max_s = float(lag)
        msg.fused_points_per_s = points / max(now - start, 1e-9)
        msg.restored_observations = self.restored
        msg.final = final
        for (r, finished, state, blacklisted, requests), entry in zip(summary, m['per_robot']):
            rs = RobotStats()
            rs.robot_id = r
            rs.lost = bool(entry['lost'])
            rs.finished = finished
            rs.distance_m = entry['distance_m']
            rs.observations = entry['observations']
            rs.requests = requests
            rs.rotations = entry['rotations']
            rs.blacklisted = blacklisted
            rs.state = state
            msg.robots.append(rs)
        self.stats_pub.publish(msg)
        if markers is not None:
            self.markers_pub.publish(markers)
        if dirty:
            centres = self.scene.grid.centres(full)
            self.voxels_pub.publish(convert.xyz_cloud(
                centres, self.frame, msg.header.stamp,
                {'rgb': convert.coverage_rgb(psi), 'coverage': psi, 'observations': n}))

    def _markers(self):
        """Return the MarkerArray of the robots and the last decision (lock held)."""
        camera = self.ctrl.camera
        robots = []
        for r in self.ctrl.robot_ids:
            pose = self.last_pose.get(r)
            if pose is None:
                continue
            rec, t = self.ctrl.records[r], self.tally[r]
            state = 'lost' if rec.lost else 'stopped' if t.finished else 'running'
            robots.append((r, pose, self.last_goal.get(r) if state == 'running' else None,
                           camera.frustum(pose), state))
        cells = utility = None
        if self.heat is not None:
            cells, utility = self.heat
            cells = np.column_stack(self.scene.grid.cell_centre(cells[:, 0], cells[:, 1]))
        return convert.coverage_markers(robots, cells, utility, self.scene.grid.size,
                                        camera.height, self.frame,
                                        self.get_clock().now().to_msg())

    def activity(self):
        """Return how many messages and requests were handled: at a stop, the node spins
        until this settles, so that a last view or state already received is in the end."""
        return self.events

    def close(self):
        """Write the run files and the checkpoint one last time, then the last stats.

        The stats go out after the last metrics.json, under the same lock, so the two agree;
        they wait (bounded) until every subscriber (the recorder, the launcher) has them.
        """
        with self.lock:
            self.files_dirty = True
            self._write_run()
            if self.since_checkpoint or self.params['checkpoint']:
                self._save_checkpoint()
            self.dirty = self.markers_dirty = True
            self.stats_callback(final=True)
        self.writer.shutdown(wait=True)
        self.stats_pub.wait_for_all_acked(Duration(seconds=FINAL_ACK_TIMEOUT))


def main(args=None):
    """Run the coverage_controller node."""
    # one thread (rclpy_ext.DeferringExecutor): rclpy's MultiThreadedExecutor dispatched 5-20
    # callbacks a second where this one does hundreds (benchmarks/executors.py)
    return spin_node(CoverageControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
