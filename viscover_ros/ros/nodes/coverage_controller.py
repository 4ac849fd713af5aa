"""coverage_controller: the central controller of the paper (one for the team).

Subscribes  observations             viscover_interfaces/Observation (reliable, transient local)
            robot_<i>/explorer_state viscover_interfaces/ExplorerState (transient local): each
                                     explorer's state, repeated as its heartbeat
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
            /storage_errors          viscover_interfaces/StorageError (reliable, transient
                                     local, signed): a run file or checkpoint that could not
                                     be written (ros/storage.py); the node keeps its map in
                                     memory and goes on answering
All names are relative: a namespace or a remapping rewires them. Frames: everything in map_frame
(a next_goal pose in another frame is transformed: /tf and /tf_static are followed from the first).

With signing on (the default) every view, request and state must be signed by the key of the
robot it names (ros/signing.py; the node holds the team key, key_file): what is not is dropped
before it can change the map, the team or a robot's state, and counted by stream and reason
(coverage/stats, metrics.json "untrusted"); the answers and acknowledgements are signed with
the robot's key; and the parameters cannot be changed through the parameter services (an
operator restarts the controller with the new values: its checkpoint keeps the run).

This module is the wiring; each job is done where its module says. The team (core/team.py):
robots 0..robots-1 from the start, others joining on their first view or request up to
max_robots (a request beyond that is answered with success false and the reason, a view is
dropped and counted), lost when their explorer goes silent or leaves the graph, back when it
talks again. The views (core/intake.py): checked (robot id, pose, cloud layout, finite values,
points inside the scene, duplicates by (robot, step), plausibility), a bad one dropped with a
counted warning; no callback raises. The requests (core/requests.py): a next_goal request waits,
without holding the executor, until its robot's latest view is processed, and the requests that
are ready together are answered in one CoverageController.next_goals call (the same answers as
one after the other); a pose in another frame is put in map_frame through TF at its stamp,
and one TF cannot put there (or with an empty frame_id) is refused with the reason
(ros/controller_requests.py). The fusion, the decisions and each robot's tally are those of the
headless runner (core/controller.py, core/tally.py). Checkpoints and the acknowledgements of
what is held are ros/controller_durability.py's; metrics.json, the CSV files, the stats and the
markers ros/controller_outputs.py's; where each next_goal's time goes, next_goal_timing.csv, is
ros/request_timing.py's. A live parameter change reaches the component the schema names for it
(core/schema.py, Param.applies), from its next use on.

A managed (lifecycle) node (ros/lifecycle.py): configure builds all of the above from the
parameters and resumes the checkpoint; while inactive a next_goal request is answered
`inactive: ...` (the explorer asks again), while the views and states sent to it are still
taken (a view held back until activation would be fused out of its order, or after the
decision it was to inform); cleanup writes the run files as at the end.
"""

import threading
import time

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.subscription_content_filter_options import ContentFilterOptions

from viscover_interfaces.msg import ExplorerState, Observation
from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController, LIVE, TeamFull, UnknownRobot
from viscover_ros.core.intake import Intake, Refused, View
from viscover_ros.core.peer_codec import view_for_peers
from viscover_ros.core.peers import check_strategy, PeerAgent
from viscover_ros.core.requests import RequestQueue
from viscover_ros.core.schema import Applies
from viscover_ros.core.team import Team
from viscover_ros.ros import convert, peer_link, signing
from viscover_ros.ros.controller_durability import Durability
from viscover_ros.ros.controller_outputs import Outputs, RunRecord
from viscover_ros.ros.controller_requests import GoalRequests
from viscover_ros.ros.lifecycle import ManagedNode
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.peer_link import PeerLink
from viscover_ros.ros.qos import LATCHED, OBSERVATIONS
from viscover_ros.ros.request_timing import RequestTimer
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.storage import StorageReport
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.scene.model import Scene
from viscover_ros.util import keys
from viscover_ros.util.cpus import format_cpus, parse_cpus, pin
from viscover_ros.util.errors import ConfigError

LIVENESS_PERIOD = 1.0  # [s] between two checks for lost robots
FINAL_ACK_TIMEOUT = 3.0  # [s] the last stats wait this long for every subscriber to have them
HOUSEKEEPING_PERIOD = 0.05  # [s] between two looks at expired waits and a checkpoint due
OBSERVATION_DRAIN = 32  # views fused in one turn of the executor at most (_set_up_topics)


class CoverageControllerNode(ManagedNode):
    """Wiring of core.controller.CoverageController to topics and the next_goal service."""

    def __init__(self, **kwargs):
        super().__init__('coverage_controller', **kwargs)
        self.params = declare_parameters(self, 'coverage_controller', check=self.check_parameters,
                                         apply=self.apply_parameters)
        self._pin_cpus()
        self.bring_up()

    def configure(self):
        """Build the controller from the parameters of now (the lifecycle's configure): the
        scene, the core, the outputs, the topics and services; the checkpoint resumed."""
        self._set_up_core()
        self._set_up_outputs()
        self._set_up_topics()
        self.outputs.publish_scene()
        p = self.params
        self.get_logger().info(
            f'scene {self.scene_dir}: {len(self.scene.points)} points, '
            f'{self.scene.grid.n_voxels} voxels; strategy {self.ctrl.strategy}, '
            f'{len(self.ctrl.robot_ids)} robots (up to {p["max_robots"]})'
            + (f'; restored {self.record.restored} observations from {p["checkpoint"]}'
               if self.record.restored else ''))

    def _pin_cpus(self):
        """Run on the CPUs of cpu_affinity: every thread, DDS's too (rclpy made them)."""
        cpus = parse_cpus(self.params['cpu_affinity'])
        if cpus:
            pin(0, cpus)
            self.get_logger().info(f'runs on CPUs {format_cpus(cpus)} (cpu_affinity)')

    def _set_up_core(self):
        """The scene, the core controller, and the rclpy-free parts around it."""
        p = self.params
        self.frame = p['map_frame']
        self.scene_dir = resolve_scene(p['scene'])
        self.scene = Scene.load(self.scene_dir)
        self.ctrl = CoverageController.from_params(self.scene, p)
        # decentralised: this node is robot robot_id's own (its map, its planner), and talks
        # to its peers' nodes through ros/peer_link.py
        self.peer_robot = None
        if p['team_mode'] == 'decentralised':
            check_strategy(p)
            self.peer_robot = int(p['robot_id'])
        self.link = None
        self.signing = signing.TeamSigning.from_params(p)
        self.lock = threading.RLock()  # the core and its parts are not thread-safe
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.clock = lambda: steady.now().nanoseconds * 1e-9  # [s] for timeouts and waits
        self.team = Team(self.ctrl, self.clock, p['max_robots'], p['robot_timeout'])
        # a request is answered once ready (ros/controller_requests.py, made in _set_up_outputs)
        self.queue = RequestQueue(self.clock, p['observation_wait'],
                                  lambda query, first: self.goals.ready(query, first))
        self.intake = Intake(self.scene, self.frame, p['max_travel'], self.wall(), self.clock)
        self.record = RunRecord()
        self.timing = RequestTimer()  # where each next_goal's time goes (next_goal_timing.csv)
        self.events = 0  # messages and requests handled (a stop drains until it settles)

    def _set_up_outputs(self):
        """The publishers and run files, the checkpoints, and the next_goal services."""
        # a write that fails (full, read-only or vanished run folder) is said, not fatal
        self.storage = StorageReport(self, self.signing, keys.TEAM)
        self.outputs = Outputs(self)
        self.durability = Durability(self)
        # views and requests in separate groups: a request may wait for a view
        self.obs_group = MutuallyExclusiveCallbackGroup()
        self.srv_group = ReentrantCallbackGroup()
        self.misc = MutuallyExclusiveCallbackGroup()
        self.goals = GoalRequests(self, self.srv_group)

    def _set_up_topics(self):
        """The team's robots (restored from the checkpoint too), the subscriptions, the
        services and the timers."""
        for r in list(self.ctrl.robot_ids):
            self.track(r)
        if self.peer_robot is not None:
            agent = PeerAgent(self.peer_robot, self.ctrl, self.scene,
                              self.ctrl.strategy == 'coordinated_plus',
                              described=peer_link.shared_descriptions(self.params))
            self.link = PeerLink(self, agent, self.peers_changed, callback_group=self.obs_group)
        self.durability.restore()
        obs_sub = self.create_subscription(Observation, 'observations',
                                           self.observation_callback, OBSERVATIONS,
                                           callback_group=self.obs_group,
                                           content_filter_options=self._own_views_only())
        # the views queued together are fused in one turn of the executor (LeanExecutor's
        # drain): a request taken with its robot's view queued behind others' would wait one
        # turn per view before it (see docs/performance.md)
        obs_sub.drain = OBSERVATION_DRAIN
        if self.peer_robot is not None and not obs_sub.is_cft_enabled:
            self.get_logger().info('the rmw has no content filters: every view of the team '
                                   "reaches this node, which drops its peers'")
        self.goals.serve()
        self.create_timer(HOUSEKEEPING_PERIOD, self.housekeeping_callback,
                          callback_group=self.misc)
        self.stats_timer = self.create_timer(self.params['stats_period'], self.stats_callback,
                                             callback_group=self.misc)
        self.create_timer(LIVENESS_PERIOD, self.liveness_callback, callback_group=self.misc)

    def _own_views_only(self):
        """Return the content filter of a decentralised robot's node on /observations (its own
        robot's views only, so DDS does not hand it, and rclpy does not deserialise, every view
        of the team: 64 nodes would take each view 64 times), or None for the central node.
        The callback checks the robot again (an rmw without content filters delivers all)."""
        if self.peer_robot is None:
            return None
        return ContentFilterOptions(filter_expression='robot_id = %0',
                                    expression_parameters=[str(int(self.peer_robot))])

    def wall(self):
        """Return the ROS clock's time [s] since the epoch."""
        return self.get_clock().now().nanoseconds * 1e-9

    def decision_time(self):
        """Return the time [s] a decision is stamped with (its reservation's): steady in the
        central controller, the ROS clock in a decentralised robot, whose peers compare it
        with theirs."""
        return time.monotonic() if self.peer_robot is None else self.wall()

    # -------------------------------------------------------------- the team

    def track(self, robot):
        """Follow robot ``robot`` of the team: its tallies, its explorer's state, its own
        next_goal service (once). A decentralised robot's node follows its peers' tallies
        only: their own nodes serve them."""
        if robot in self.record.tallies:
            return
        for part in (self.team, self.queue, self.intake, self.record):
            part.track(robot)
        if self.peer_robot is not None and robot != self.peer_robot:
            return
        state = ('explorer_state' if self.peer_robot is not None
                 else f'robot_{robot}/explorer_state')
        self.create_subscription(ExplorerState, state,
                                 lambda msg, r=robot: self.state_callback(r, msg), LATCHED,
                                 callback_group=self.misc)
        self.goals.serve_robot(robot)  # its own next_goal (ros/controller_requests.py)

    def peers_changed(self):
        """A peer's message changed the map: follow a robot it named first, show the map."""
        with self.lock:
            for r in list(self.ctrl.robot_ids):
                self.track(r)
            self.outputs.mark(voxels=True)

    def join(self, robot):
        """Make sure ``robot`` is in the team and return it; raise UnknownRobot or TeamFull
        with the reason when it cannot join (core.team)."""
        robot = int(robot)
        with self.lock:
            joined = self.team.join(robot)
            if joined:
                self.track(robot)
                self.outputs.mark(voxels=True, files=True)
        if joined:
            self.get_logger().info(f'robot {robot} joined the team')
        return robot

    def heard_from(self, robot):
        """Note a sign of life of ``robot``'s explorer (its heartbeat or a request)."""
        with self.lock:
            if self.team.heard_from(robot):
                self.outputs.mark(voxels=True, files=True)
                self.durability.save()
                self.get_logger().info(f'robot {robot} is back')

    def warn_untrusted(self, what, robot, why):
        """Warn of a message not signed by a key of the team (at most every 5 s)."""
        self.get_logger().warning(f'{what} naming robot {robot} dropped: {why} (signed team '
                                  f'traffic; counts in coverage/stats)',
                                  throttle_duration_sec=5.0)

    def state_callback(self, robot, msg):
        """explorer_state: the explorer's heartbeat, taken when signed by the robot."""
        self.events += 1
        why = self.signing.check(msg, signing.STATE, robot)
        if why is None and int(msg.robot_id) != robot:
            why = 'wrong_robot'
        if why is not None:
            return self.warn_untrusted('explorer_state', robot, why)
        self.take_state(robot, msg.state)

    def take_state(self, robot, text):
        """Take robot ``robot``'s state ``text``: 'stopped: ...' releases the robot."""
        with self.lock:
            changed, stopping = self.team.state(robot, text)
            self.outputs.mark(files=changed)
            if stopping:
                self.record.tallies[robot].cancel()
                self.outputs.mark(voxels=True, markers=True)
                self.durability.save()
        self.heard_from(robot)
        if stopping:
            self.get_logger().info(f'robot {robot} {text}')
            self.stats_callback()  # say so at once

    def liveness_callback(self):
        """Mark lost the robots whose explorer went silent or left the graph."""
        explorers = {ns for name, ns in self.get_node_names_and_namespaces()
                     if name == 'explorer'}
        with self.lock:
            lost = self.team.check(lambda r: f'/robot_{r}' in explorers)
            for r, why in lost:
                self.record.tallies[r].cancel()
                self.get_logger().warning(f'robot {r} lost ({why}): its goal and '
                                          f'reservation are released')
            if lost:
                self.outputs.mark(voxels=True, files=True, markers=True)
                self.durability.save()
        if lost:
            self.stats_callback()  # say so at once

    # -------------------------------------------------------------- parameters

    def check_parameters(self, changed, merged):
        """Refuse a live change the controller cannot apply (raise ConfigError): any through
        the parameter services when signing is on (ManagedNode: set_parameters_signed takes
        them)."""
        super().check_parameters(changed, merged)
        if not self.configured:
            return  # unconfigured: the next configure reads them
        if changed.get('strategy') == 'uncoordinated' and not self.ctrl.own_maps:
            raise ConfigError("parameter strategy: uncoordinated needs each robot's own map "
                              'from its first view: start the controller with it')

    def apply_parameters(self, changed):
        """Apply accepted live changes, each where the schema says it reaches (unconfigured:
        the next configure reads them)."""
        if not self.configured:
            return
        reach = {}
        for name, value in changed.items():
            reach.setdefault(P.BY_NAME[name].applies, {})[name] = value
        with self.lock:
            core = {k: v for applies in LIVE for k, v in reach.get(applies, {}).items()}
            if core:
                self.ctrl.reconfigure(core)
            self.team.configure(reach.get(Applies.TEAM, {}))
            self.queue.configure(reach.get(Applies.REQUESTS, {}))
            self.durability.configure(reach.get(Applies.CHECKPOINTS, {}))
            self.outputs.mark(files=True)  # metrics.json holds the parameters
        if 'stats_period' in reach.get(Applies.NODE, {}):
            self.stats_timer.cancel()
            self.destroy_timer(self.stats_timer)
            self.stats_timer = self.create_timer(changed['stats_period'], self.stats_callback,
                                                 callback_group=self.misc)

    # ------------------------------------------------------------------ observations

    def _drop(self, reason, detail):
        """Count a dropped view and warn (at most once a second per reason)."""
        if self.intake.drops.count(reason):
            self.get_logger().warning(f'observation dropped ({reason}): {detail} '
                                      f'[{self.intake.drops.counts[reason]} so far]')

    def observation_callback(self, msg):
        """Take one Observation: fuse it, or drop and count it (core.intake). Once fused or
        dropped it counts as processed for its robot's waiting next_goal request; a robot not
        in the team joins with its first view."""
        if self.peer_robot is not None and int(msg.robot_id) != self.peer_robot:
            return  # another robot's: its own node fuses it, and tells this one by radio
        self.events += 1
        start = time.monotonic()
        untrusted = self.signing.check(msg, signing.OBSERVATION, msg.robot_id)
        if untrusted is not None:  # before anything: it changes neither the team nor a wait
            return self._drop(untrusted, f'robot {msg.robot_id} step {msg.step} not signed '
                                         f'by its key')
        try:
            robot = self.join(msg.robot_id)
        except UnknownRobot as exc:
            return self._drop('unknown_robot', exc.args[0])
        except TeamFull as exc:
            return self._drop('team_full', str(exc))
        step = int(msg.step)
        with self.lock:
            if not self.intake.first_time(robot, step):
                # a sender resends what it was not told is held: tell it (again)
                self.durability.held(robot)
                return self._drop('duplicate', f'robot {robot} step {step} again')
        try:
            self._fuse(robot, msg)
        finally:
            self.timing.observation(robot, start, time.monotonic())
            with self.lock:
                self.queue.view_processed(robot)
                self.durability.held(robot)

    def _fuse(self, robot, msg):
        """Convert and check the view of ``robot`` in ``msg``; fuse it, or drop it."""
        try:
            view = View(robot, int(msg.step), convert.planar_pose(msg.camera_pose),
                        *convert.observation_points(msg.points),
                        {'x', 'y', 'z'} <= {f.name for f in msg.points.fields},
                        msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                        msg.header.frame_id, msg.points.header.frame_id,
                        float(msg.distance_m), float(msg.turning_rad))
            now = self.wall()
            points, n_bad = self.intake.check(view, now)
        except convert.MessageError as exc:
            return self._drop('malformed', f'robot {robot}: {exc}')
        except Refused as exc:
            return self._drop(exc.reason, exc.detail)
        with self.lock:
            self.intake.accept(view, n_bad)
            rec = self.ctrl.records[robot]
            lost = rec.lost
            if self.link is None:
                self.ctrl.observe(robot, view.pose, points, time.monotonic(), view.distance,
                                  view.turning)
            else:
                self._fuse_own(view, points, now)
            rec.lost = lost  # a view is the camera's doing: only the explorer says it lives
            self.record.fused(view)
            self.outputs.fused(now - view.stamp if view.stamp > 0 else None, len(points))
            self.durability.fused()

    def _fuse_own(self, view, points, now):
        """A decentralised robot's own view: fused, and broadcast to its peers
        (core.peer_codec.view_for_peers: as point ids or as its descriptor)."""
        obs = self.ctrl.describe(view.pose, points)
        self.link.own_view(view_for_peers(view.robot, view.step, view.pose, now, view.distance,
                                          view.turning, obs, view.index, len(points)), obs)

    # ---------------------------------------------------------------------- requests

    def housekeeping_callback(self):
        """Answer the requests that waited observation_wait in vain; take a checkpoint due."""
        with self.lock:
            self.queue.expire()
            self.durability.save_if_due()

    # ------------------------------------------------------------------ the end

    def stats_callback(self, final=False):
        """Publish coverage/stats (and the voxels, the markers) after saving the run files."""
        self.outputs.publish_stats(final)

    def activity(self):
        """Return how many messages and requests were handled: at a stop, the node spins
        until this settles, so that a last view or state already received is in the end."""
        return self.events

    def release(self):
        """Write the run files and the checkpoint one last time, then the last stats (the
        lifecycle's cleanup and shutdown, and the process's end).

        The stats go out after the last metrics.json, under the same lock, so the two agree;
        they wait (bounded) until every subscriber (the recorder, the launcher) has them.
        """
        with self.lock:
            self.outputs.mark(files=True)
            self.outputs.write_run()
            self.durability.save()
            self.outputs.mark(voxels=True, markers=True)
            self.outputs.publish_stats(final=True)
        self.durability.close()
        self.outputs.stats_pub.wait_for_all_acked(Duration(seconds=FINAL_ACK_TIMEOUT))


def main(args=None):
    """Run the coverage_controller node."""
    # one thread (rclpy_ext.make_executor's executor): it dispatches far more callbacks a
    # second than rclpy's MultiThreadedExecutor (see docs/performance.md)
    return spin_node(CoverageControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
