"""camera_sim: the robots' camera simulator (the paper's "ad-hoc procedures").

For each robot i it serves (camera_robots; empty: ids 0..robots-1 from the start, and any
robot_<i>/nav_status that appears in the graph later, up to max_robots) it
  subscribes  robot_<i>/nav_status   viscover_interfaces/NavStatus (the true pose and odometer,
                                     on every change and in the 1 s heartbeat; ground_truth at
                                     update_rate would cost a team of 32 robots 640 messages a
                                     second)
and, with camera_output observations (the default),
  serves      robot_<i>/observe      viscover_interfaces/srv/Observe: take a view now, once the
                                     robot is at rest, from its true pose; the answer gives the
                                     step, the pose and the odometer of the view, and the
                                     robot's localisation estimate (nav_status)
  publishes   observations           viscover_interfaces/Observation (reliable, transient local,
                                     depth observation_history): header (stamp, map_frame),
                                     robot_id, step, camera_pose, distance_m, turning_rad, points
                                     (x, y, z float32 in map_frame, index int32 into the scene),
                                     each kept until acknowledged on observations/ack and resent
                                     when missing (nodes/observation_sender.py)
              robot_<i>/observations_sent std_msgs/UInt32 (transient local): how many so far
or, with camera_output features, what a real camera and feature tracker would give an
observation_adapter instead:
  publishes   robot_<i>/features     sensor_msgs/PointCloud2 (x, y, z float32) of the features in
                                     view, in robot_<i>/camera_optical_frame, features_rate a
                                     second, stamped with the /tf time of the pose they were
                                     seen from
  subscribes  /tf, /tf_static        tf2_msgs/TFMessage (that pose: the truth, map ->
                                     robot_<i>/<truth_frame>, and the mounting, base_link ->
                                     optical frame; never the belief, map -> base_link)
A view is refused until the coverage controller's subscription is matched (so that the first
view of a robot is not published into the void). The visible features come from the core's
visibility model (FoV cone, focus and resolution ranges, occlusion when enabled) applied to the
scene from the robot's TRUE pose; the message carries that pose as camera_pose, as SPEC.md's
observations.csv does. observe_on_arrival also takes a view on every arrival nav_status reports
(for goals that no explorer sent).

The central graph runs one camera for the team, in the root namespace. A decentralised team's
launch gives each robot a camera of its own, /robot_<i>/camera_sim serving robot i
(camera_robots i), or each container one, /robot_<first>/camera_sim serving the container's
robots: no camera whose loss stops the team. A camera in a robot's namespace (/robot_3,
/fleet/robot_3) names the team's topics from that namespace's parent, so the topics above are
the same whichever camera serves a robot; one given camera_robots serves those robots only
and never looks for others (another camera serves them).

Step continuity, and no view lost. Every consumer knows a view as (robot, step): the robot's
coverage node drops a step it holds as a duplicate (a reused step would be a lost view), and
the peers' holdings are sets of steps per robot. A restarted camera (killed, respawned by the
launcher) must go on after the last step it may have sent, and send again the views it had sent
that were never acknowledged (its sender's buffer died with it). With step_dir set (the
decentralised launch: the run folder) it records, per robot, in
step_dir/robot_<i>/camera_step.json (runs/camera_steps.py: atomic, never over a file it did not
write) the next step and the views sent and not yet acknowledged, each as what rebuilds its
Observation exactly (ros/camera_views.py: a view is a deterministic function of the true pose,
the odometer, the stamp and the frame; the cloud's count and CRC-32 tell a camera whose scene
or parameters changed that its rebuilt view is another). It writes the record before it sends a
view, and again when acknowledgements take views off it, batched: at most once every
RECORD_PERIOD per robot (a record that still lists a view acknowledged meanwhile costs one
duplicate copy after a restart, not a loss). When it starts serving the robot it reads the
record, goes on from its next step, and hands the rebuilt views to its ObservationSender as
unacknowledged: sent again until acknowledged, and one the coverage node holds is dropped there
as a duplicate and acknowledged. Chosen over asking the robot's coverage node (its
acknowledgements, its checkpoint) because the camera alone knows what it has sent: a view sent
and not yet held by the coverage node (still in flight, or the node down or restarting too)
would be reused, or lost, by a camera that asked the node, and the file needs no other node to
be up. What it may still cost is a gap, never a reuse: a step recorded and not sent (killed
between the two), or a recorded view whose points differ now. A gap breaks nothing: the
coverage node counts it as observations_missed, its acknowledgements list it as missing (a
sender resends only what it holds), and the peers compare holdings as sets, so none waits for
it. Without step_dir (the central graph, which does not respawn its camera) the steps are kept
in memory only.

A managed (lifecycle) node (ros/lifecycle.py): configure builds it from the parameters;
while inactive an observe call is answered `inactive: ...` (the explorer asks again); a cleanup
keeps each robot's next step (and its record, rewritten with the acknowledgements so far).
"""

from concurrent.futures import ThreadPoolExecutor
import re
import threading

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from std_msgs.msg import UInt32

from viscover_interfaces.msg import NavStatus
from viscover_interfaces.srv import Observe
from viscover_ros.core import transforms as T
from viscover_ros.core.params import parse_robot_ids
from viscover_ros.core.visibility import Camera, Occluder, PointVisibility
from viscover_ros.ros import convert, signing
from viscover_ros.ros.answers import Answers, Waiter
from viscover_ros.ros.camera_views import pending_view, rebuild_view, take_view
from viscover_ros.ros.graph import matched_all
from viscover_ros.ros.lifecycle import INACTIVE, ManagedNode
from viscover_ros.ros.observation_sender import ObservationSender
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.qos import LATCHED, RELIABLE, STATUS
from viscover_ros.ros.rclpy_ext import DeferredService
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.tf import TfListener
from viscover_ros.runs import camera_steps
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.scene.model import Scene

REST_TIMEOUT = 3.0  # [s] observe waits this long for a driving robot to come to rest
ROOM_TIMEOUT = 1.0  # [s] observe waits this long for the controller to acknowledge views
DISCOVERY_PERIOD = 1.0  # [s] between two looks for robots that joined
RECORD_PERIOD = 1.0  # [s] at most this often, a step file rewritten for acknowledgements
_STATUS_TOPIC = re.compile(r'robot_(\d+)/nav_status$')
_ROBOT_NAMESPACE = re.compile(r'(.*/)robot_\d+/')


def team_namespace(namespace):
    """Return the namespace of the team's topics, ending in '/', for a camera in
    ``namespace``: the parent of a robot's namespace (/robot_3 gives /, /fleet/robot_3 gives
    /fleet/), else the namespace itself."""
    ns = namespace.rstrip('/') + '/'
    m = _ROBOT_NAMESPACE.fullmatch(ns)
    return m.group(1) if m else ns


class RobotView:
    """What the camera knows of one robot."""

    def __init__(self):
        self.pose = None  # latest true pose (x, y, yaw)
        self.estimate = None  # latest localisation estimate (x, y, yaw), what it plans from
        self.status = None  # latest NavStatus.status
        self.distance = 0.0
        self.turning = 0.0
        self.step = 0
        self.last_goal = -1
        self.pending = {}  # step -> camera_steps.PendingView: sent, not acknowledged (step_dir)


class CameraSimNode(ManagedNode):
    """Publishes what each robot's camera sees."""

    def __init__(self, **kwargs):
        super().__init__('camera_sim', **kwargs)
        self.params = declare_parameters(self, 'camera_sim', check=self.check_parameters,
                                         apply=self.apply_parameters)
        self.steps = {}  # robot -> its next view's step, kept across a cleanup (no step twice)
        self.bring_up()

    def configure(self):
        """Build the camera from the parameters of now (the lifecycle's configure)."""
        p = self.params
        self.frame = p['map_frame']
        scene = Scene.load(resolve_scene(p['scene']))
        self.points = scene.points
        camera = Camera.from_params(p)
        occluder = None
        if p['occlusion']:
            occluder = Occluder(scene.grid, scene.point_voxels(), p['occlusion_min_points'])
        self.vis = PointVisibility(scene.points, camera, occluder)
        self.features = p['camera_output'] == 'features'
        self.team_ns = team_namespace(self.get_namespace())
        self.served = parse_robot_ids(p['camera_robots'])  # (): the team, joiners too
        self.step_dir = p['step_dir']
        self.lock = threading.Lock()
        # a step file is written by the views thread (before a view) and by the record timer
        # (after acknowledgements): one at a time, each from the views recorded at that moment,
        # so that no write of an older list lands after a newer one
        self.record_lock = threading.Lock()
        self.dirty = set()  # robots whose views were acknowledged since their file's last write
        self.waiter = Waiter()
        self.robots = {}
        self.count_pubs = {}
        self.observe_srvs = {}
        self.answers = Answers(self)  # observe answers, sent again when DDS drops one
        self.feature_pubs = {}
        self.pub = None
        self.sender = None
        if not self.features:
            # kept until the controller acknowledges them, resent when missing
            self.sender = ObservationSender(
                self, f'{self.team_ns}observations', p['observation_window'],
                p['observation_resend'], p['observation_history'],
                callback_group=MutuallyExclusiveCallbackGroup(),
                signing=signing.TeamSigning.from_params(p),
                on_acknowledged=self.acknowledged if self.step_dir else None)
            self.pub = self.sender.pub
        self.status_group = ReentrantCallbackGroup()
        self.view_group = MutuallyExclusiveCallbackGroup()  # one view at a time, in order
        # the views asked for (observe, observe_on_arrival) are taken one at a time, in order,
        # by this thread: taking one waits for the robot at rest and for room in the
        # observation window, which the executor's thread (one, a LeanExecutor) keeps taking
        # nav_status and acknowledgements for meanwhile. rclpy's MultiThreadedExecutor did
        # the same with 3 threads at several times the cost per wake-up.
        self.views = ThreadPoolExecutor(max_workers=1, thread_name_prefix='views')
        if self.features:
            self.tf = TfListener(self, self.status_group)
            self.feature_timer = self.create_timer(1.0 / p['features_rate'],
                                                   self.features_callback,
                                                   callback_group=self.view_group)
        for r in self.served or range(p['robots']):
            self.add_robot(r)
        if not self.served:  # a camera of some robots leaves the others to theirs
            self.create_timer(DISCOVERY_PERIOD, self.discovery_callback,
                              callback_group=self.status_group)
        if self.step_dir and not self.features:
            self.record_timer = self.create_timer(RECORD_PERIOD, self.record_callback,
                                                  callback_group=self.status_group)

    def apply_parameters(self, changed):
        if not self.configured:
            return  # the next configure reads them
        if self.sender is not None:
            self.sender.reconfigure(changed)
        if 'features_rate' in changed and self.features:
            self.feature_timer.cancel()
            self.destroy_timer(self.feature_timer)
            self.feature_timer = self.create_timer(1.0 / changed['features_rate'],
                                                   self.features_callback,
                                                   callback_group=self.view_group)

    # ---------------------------------------------------------------- the team

    def add_robot(self, robot):
        """Serve robot ``robot`` (its nav_status, and its observe service or features); its
        first step is the one after the last it may have sent, and the views it had sent and
        not seen acknowledged are sent again (step_dir: kept across a restart, see the
        module)."""
        recorded, pending = 0, []
        if self.step_dir and not self.features:
            # StepFileError: not served
            recorded, pending = camera_steps.read_record(self.step_dir, robot)
        with self.lock:
            if robot in self.robots or len(self.robots) >= self.params['max_robots']:
                return
            self.robots[robot] = RobotView()
            self.robots[robot].step = max(self.steps.get(robot, 0), recorded)
        if recorded:
            self.get_logger().info(f'robot {robot}: views go on from step {recorded}')
        if pending:
            self.resend_recorded(robot, pending)
        ns = f'{self.team_ns}robot_{robot}'
        self.create_subscription(NavStatus, f'{ns}/nav_status',
                                 lambda msg, r=robot: self.status_callback(r, msg), STATUS,
                                 callback_group=self.status_group)
        if self.features:
            self.feature_pubs[robot] = self.create_publisher(convert.PointCloud2,
                                                             f'{ns}/features', RELIABLE)
            return
        self.count_pubs[robot] = self.create_publisher(UInt32, f'{ns}/observations_sent',
                                                       LATCHED)
        # answered by the views thread, without holding the executor meanwhile
        self.observe_srvs[robot] = DeferredService(
            self, Observe, f'{ns}/observe',
            lambda req, call, r=robot: self.observe_later(r, req, call), self.answers,
            callback_group=self.view_group)
        if robot >= self.params['robots']:
            self.get_logger().info(f'robot {robot} joined')

    def resend_recorded(self, robot, pending):
        """Rebuild the views of ``robot`` its step file lists as sent and not acknowledged
        (camera_steps.PendingView), and hand them to the sender as unacknowledged: sent again
        now and until the coverage node acknowledges them (one it holds already it drops as a
        duplicate, and acknowledges)."""
        msgs, changed = [], []
        for v in pending:
            msg = rebuild_view(self.vis, self.points, robot, v)
            if msg is None:
                changed.append(v.step)
            else:
                msgs.append((v, msg))
        if changed:
            self.get_logger().error(
                f'robot {robot}: views {changed} not sent again: the scene or the camera '
                f'parameters changed since they were sent (their points differ)')
        view = self.robots[robot]
        with self.lock:
            view.pending = {v.step: v for v, _ in msgs}
            if changed:
                self.dirty.add(robot)
        for _, msg in msgs:
            self.sender.send(msg)
        if msgs:
            self.get_logger().info(f'robot {robot}: views {[v.step for v, _ in msgs]} sent '
                                   f'again (not acknowledged before the restart)')

    def acknowledged(self, robot, steps):
        """The sender forgot ``robot``'s ``steps`` (the coverage node holds them): take them
        off the robot's record, rewritten by record_callback."""
        view = self.robots.get(robot)
        if view is None:
            return
        with self.lock:
            n = len(view.pending)
            for s in steps:
                view.pending.pop(int(s), None)
            if len(view.pending) != n:
                self.dirty.add(robot)

    def record_callback(self):
        """Rewrite the step files of the robots whose views were acknowledged since: at most
        once every RECORD_PERIOD, not once per acknowledgement."""
        with self.record_lock:
            with self.lock:
                due = [(r, self.robots[r].step, list(self.robots[r].pending.values()))
                       for r in sorted(self.dirty)]
                self.dirty.clear()
            for robot, step, pending in due:
                try:
                    camera_steps.write(self.step_dir, robot, step, pending)
                except OSError as exc:  # kept longer: sent again after a restart, not lost
                    self.get_logger().warning(f'robot {robot}: step file not rewritten: {exc}',
                                              throttle_duration_sec=10.0)
                    with self.lock:
                        self.dirty.add(robot)

    def discovery_callback(self):
        """Serve the robots whose nav_status appeared in the graph (robots that join)."""
        ns = self.team_ns
        for name, _ in self.get_topic_names_and_types():
            m = _STATUS_TOPIC.match(name[len(ns):]) if name.startswith(ns) else None
            if m is not None and int(m.group(1)) not in self.robots:
                if len(self.robots) >= self.params['max_robots']:
                    self.get_logger().warning(
                        f'robot {m.group(1)} not served: max_robots ({self.params["max_robots"]})'
                        f' reached', throttle_duration_sec=10.0)
                    continue
                try:
                    self.add_robot(int(m.group(1)))
                except camera_steps.StepFileError as exc:
                    self.get_logger().error(f'robot {m.group(1)} not served: {exc}',
                                            throttle_duration_sec=10.0)

    # ---------------------------------------------------------------- status and views

    def status_callback(self, robot, msg):
        """Keep the robot's true pose; observe on an arrival when observe_on_arrival is set."""
        try:
            pose = convert.planar_pose(msg.pose)
        except convert.MessageError as exc:
            self.get_logger().warning(f'robot {robot}: status ignored: {exc}')
            return
        try:  # what the robot believes (a status without an estimate: its true pose)
            estimate = convert.planar_pose(msg.estimate)
        except convert.MessageError:
            estimate = pose
        view = self.robots[robot]
        with self.lock:
            view.pose = pose
            view.estimate = estimate
            view.status = msg.status
            view.distance = msg.distance_m
            view.turning = msg.turning_rad
            arrived = msg.arrived and msg.goal_seq != view.last_goal
            if arrived:
                view.last_goal = msg.goal_seq
        self.waiter.notify()
        if arrived and self.params['observe_on_arrival'] and not self.features \
                and self.is_active and self.controller_listening():
            self.views.submit(self._guarded, self.observe, robot)

    def observe_later(self, robot, request, call):
        """An observe request: taken and answered by the views thread."""
        self.views.submit(self._guarded, self._answer_observe, robot, request, call)

    def _answer_observe(self, robot, request, call):
        try:
            response = self.observe_callback(robot, request, Observe.Response())
        except Exception as exc:
            self.get_logger().error(f'robot {robot}: observe failed: {exc!r}')
            response = Observe.Response(success=False, message=f'observe failed: {exc!r}')
        self.observe_srvs[robot].answer(response, call)  # again if DDS drops it

    def _guarded(self, work, *args):
        """Run ``work`` in the views thread: a failure is logged, the node goes on."""
        try:
            work(*args)
        except Exception as exc:
            self.get_logger().error(f'view failed: {exc!r}')

    def release(self):
        """Finish the view being taken; drop the ones asked for after it (cleanup, shutdown,
        the process's end); keep each robot's next step."""
        self.views.shutdown(wait=True, cancel_futures=True)
        with self.lock:
            self.steps.update({r: v.step for r, v in self.robots.items()})
        if self.step_dir and not self.features:
            self.record_callback()  # the next configure reads it

    def observe_callback(self, robot, request, response):
        """Observe: a view from the robot's true pose once it is at rest."""
        view = self.robots[robot]
        if not self.is_active:  # configured, not active (lifecycle): the explorer asks again
            response.success = False
            response.message = f'{INACTIVE}camera_sim is {self.lifecycle_label()}'
            return response
        if view.pose is None:
            response.success = False
            response.message = f'robot {robot}: no pose received yet'
            return response
        if not self.controller_listening():
            response.success = False
            response.message = 'the coverage controller is not subscribed to observations yet'
            return response
        # the explorer asks right after its navigation ended; the simulator's last status
        # (sent before the result) may still be on its way: wait for the robot at rest
        if not self.waiter.wait_for(lambda: view.status != NavStatus.ACTIVE, REST_TIMEOUT):
            self.get_logger().warning(f'robot {robot}: observed while still driving')
        taken = self.observe(robot)
        if taken is None:
            response.success = False
            response.message = (f'robot {robot}: {self.sender.pending(robot)} observations not '
                                f'acknowledged by the controller yet (observation_window)')
            return response
        step, n, pose, distance, turning, stamp = taken
        with self.lock:
            estimate = view.estimate
        response.success = True
        response.message = f'step {step}: {n} points'
        response.step = step
        response.observations_sent = step + 1
        response.camera_pose = convert.pose_stamped(*pose, self.frame, stamp)
        response.estimate = convert.pose_stamped(*estimate, self.frame, stamp)
        response.distance_m = float(distance)
        response.turning_rad = float(turning)
        response.points = n
        return response

    def controller_listening(self):
        """Return True once every subscriber of observations (the controller among them, and the
        recorder if any) is matched."""
        return matched_all(self, self.pub, 'coverage_controller')

    def observe(self, robot):
        """Publish the Observation of ``robot`` from its latest true pose.

        Returns (step, points, pose (x, y, yaw), distance [m], turning [rad], stamp), or None
        when observation_window views of the robot are still unacknowledged (back-pressure:
        none is taken).
        """
        if not self.sender.wait_for_room(robot, ROOM_TIMEOUT):
            return None
        with self.lock:
            view = self.robots[robot]
            pose = view.pose
            step = view.step
            distance, turning = view.distance, view.turning
        msg = take_view(self.vis, self.points, robot, step, pose, distance, turning,
                        self.get_clock().now().to_msg(), self.frame)
        if self.step_dir:
            # recorded before it is sent, with the views not yet acknowledged: a camera
            # restarted after this never sends the step as another view, and sends this one
            # and the others again until they are acknowledged
            entry = pending_view(msg, pose)
            with self.record_lock:
                with self.lock:
                    view.pending[step] = entry
                    view.step = step + 1  # before record_callback can write it
                    pending = list(view.pending.values())
                    self.dirty.discard(robot)  # this write holds every acknowledgement so far
                try:
                    camera_steps.write(self.step_dir, robot, step + 1, pending)
                except OSError:  # no view taken
                    with self.lock:
                        view.pending.pop(step, None)
                        view.step = step
                        self.dirty.add(robot)
                    raise
        else:
            with self.lock:
                view.step = step + 1
        self.sender.send(msg)
        self.count_pubs[robot].publish(UInt32(data=step + 1))
        return step, msg.points.width, pose, distance, turning, msg.header.stamp

    # ---------------------------------------------------------------- features mode

    def features_callback(self):
        """Publish each robot's features in its optical frame, from the pose /tf gives."""
        p = self.params
        for robot in list(self.robots):
            prefix = f'robot_{robot}/'
            optical, base = prefix + p['optical_frame'], prefix + p['base_frame']
            truth = prefix + p['truth_frame']
            try:
                with self.tf.lock:
                    tree = self.tf.tree
                    # the camera sees from the true pose (map -> truth_frame), not from the
                    # belief map -> base_link: the adapter puts the features in map with the
                    # belief at the same stamp, as a real robot's TF would
                    stamp = tree.newest(self.frame, truth)
                    t_map_base = tree.lookup(self.frame, truth, stamp)
                    t_map_optical = t_map_base @ tree.lookup(base, optical)
            except T.TransformError:
                continue  # this robot's frames are not up yet
            idx = self.vis.visible(np.asarray(T.planar_pose(t_map_base)))
            xyz = T.apply(T.inverse(t_map_optical), self.points[idx])
            ns = stamp if stamp is not None else self.get_clock().now().nanoseconds
            cloud = convert.xyz_cloud(xyz, optical, convert.time_msg(ns))
            self.feature_pubs[robot].publish(cloud)


def main(args=None):
    """Run the camera_sim node."""
    return spin_node(CameraSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
