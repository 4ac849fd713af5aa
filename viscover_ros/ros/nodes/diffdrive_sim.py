"""diffdrive_sim: one differential-drive robot, standing in for a robot running nav2.

Run one per robot in its namespace (/robot_<i>).
Serves      navigate_to_pose  nav2_msgs/action/NavigateToPose, as nav2's bt_navigator does: a
                              goal in any frame TF connects to map_frame is put in map_frame at
                              its stamp (0: the latest), then planned and driven; feedback
                              (current_pose, navigation_time, estimated_time_remaining,
                              distance_remaining) at update_rate; the result NONE when reached,
                              UNKNOWN with error_msg ("unreachable: ...", "battery: ...",
                              "bumped: ...") when aborted, TF_ERROR with error_msg naming the
                              frame and tf2's reason when the goal cannot be put in map_frame
                              within GOAL_TF_TIMEOUT (an empty frame_id included: tf2 refuses
                              it); current_pose is the robot's belief (as nav2's, map ->
                              base_link through TF); a cancel stops the robot where it is; a new
                              goal preempts (aborts) the current one. A goal that is not a pose
                              (non-finite, a non-unit quaternion) is rejected (not accepted).
Subscribes  goal_pose         geometry_msgs/PoseStamped (reliable, volatile): a goal without the
                              action, as RViz's "2D Goal Pose" tool sends to bt_navigator (put
                              in map_frame the same way; nav_status says why when it cannot be)
            /tf, /tf_static   tf2_msgs/TFMessage, only from the first goal in a frame other
                              than map_frame on (ros/tf.py PoseTransformer)
Publishes   odom              nav_msgs/Odometry, the odometry reading (<prefix>odom ->
                              <prefix>base_link), drifting from the truth by the odometry noise
            ground_truth      nav_msgs/Odometry, the true pose (map_frame -> <prefix>base_link)
            plan              nav_msgs/Path, the route of the current goal (transient local)
            nav_status        viscover_interfaces/NavStatus (reliable, transient local, depth 10;
                              repeated every second): the true pose and the odometer (what
                              camera_sim observes from), the localisation estimate (what the
                              explorer asks the controller from, through Observe)
            /tf               as nav2 publishes it (REP 105), at update_rate:
                              <prefix>odom -> <prefix>base_link, the odometry reading (what odom
                              publishes); map -> <prefix>odom, the localiser's correction
                              (estimate o reading^-1, amcl's map -> odom), which makes map ->
                              base_link the robot's belief (nav_status's estimate); and the
                              truth beside them, map -> <prefix>ground_truth/base_link
                              (truth_frame: what camera_sim's features are seen from, and what
                              RViz shows as the true pose)
            /tf_static        <prefix>base_link -> <prefix>camera_link (camera_height up) ->
                              <prefix>camera_optical_frame (REP 103), transient local
The prefix is frame_prefix, by default the namespace (robot_0/).

A goal is planned on the occupancy grid from the robot's estimate (straight when the segment is
free, else the shortened 8-connected grid path); one that is unreachable, or any goal once the
battery is spent, is aborted at once with the reason. The route is driven by
sim.motion.Body.move, the code the headless episode runs: closed loop on the localisation
estimate (sim.localisation, amcl-like) to within the goal tolerances, odometry noise per
control step, bumping instead of entering a non-free cell (the goal is then aborted where the
robot stopped), the battery spent by driving and by turning (turn_energy; a move stops where
the battery runs out). The result is played back in time (sim.playback) with trapezoidal
velocity profiles within the speed and acceleration limits, sim_rate times faster than real
time. A preempted or cancelled goal leaves the robot where it is, its localisation restarted
around the estimate it had there. In a container the simulators form a fleet (ros/fleet.py):
one timer, one /tf message, and navigation by direct calls for the explorers beside them.

A managed (lifecycle) node (ros/lifecycle.py): configure builds the robot from the parameters;
while inactive its goals are rejected (as nav2's servers do); deactivate stops the robot where
it is; a cleanup keeps its pose and odometer.
"""

import math
import threading

from geometry_msgs.msg import PoseStamped
from nav2_msgs.action import NavigateToPose
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.task import Future
from tf2_msgs.msg import TFMessage

from viscover_interfaces.msg import NavStatus
from viscover_ros.core import transforms as T
from viscover_ros.core.controller import generator, STREAM_LOCALISATION, STREAM_NOISE
from viscover_ros.core.costs import energy_used, wrap
from viscover_ros.core.navigation import Navigator, route_length
from viscover_ros.ros import convert
from viscover_ros.ros.fleet import (
    ABORTED,
    CANCELED,
    LocalGoalHandle,
    Navigation,
    settle,
    SUCCEEDED,
)
from viscover_ros.ros.graph import frame_prefix
from viscover_ros.ros.lifecycle import INACTIVE, ManagedNode
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.qos import LATCHED, RELIABLE, STATUS, TF, TF_STATIC
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.tf import PoseTransformer
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.scene.model import Scene
from viscover_ros.sim.motion import Body
from viscover_ros.sim.playback import Playback

EMPTY_BATTERY = 1e-9  # [m]
HEARTBEAT = 1.0  # [s] nav_status is repeated this often (liveness, the camera's pose)
# [s] a goal in another frame waits this long for TF to put it in map_frame: the listener is made
# by the first such goal, and its subscription is matched (and fills) within about a second
GOAL_TF_TIMEOUT = 2.0
TF_ERROR = NavigateToPose.Result.TF_ERROR


class DiffDriveSimNode(ManagedNode):
    """Kinematics, odometry, TF and navigation of one robot (alone, or in a Fleet).

    A cleanup keeps where the robot is, its odometry reading and its odometer (the world's
    state, not the node's): a configure builds the body there, from the parameters of then."""

    def __init__(self, fleet=None, **kwargs):
        super().__init__('diffdrive_sim', **kwargs)
        self.fleet = fleet
        self.params = declare_parameters(self, 'diffdrive_sim', check=self.check_parameters,
                                         apply=self.apply_parameters)
        self.world = None  # (pose, odom_pose, distance, turning) kept by a cleanup
        # tf2's topics are absolute (remap /tf:=tf to keep a robot's tree in its namespace);
        # made here, so that a fleet's one /tf message has its publisher whatever its members'
        # states
        self.tf_pub = self.create_publisher(TFMessage, '/tf', TF)
        self.tf_static_pub = self.create_publisher(TFMessage, '/tf_static', TF_STATIC)
        if fleet is not None:
            fleet.add(self)
        self.bring_up()

    def configure(self):
        """Build the robot from the parameters of now (the lifecycle's configure)."""
        p = self.params
        prefix = frame_prefix(self, p['frame_prefix'])
        self.map_frame = p['map_frame']
        self.odom_frame = prefix + p['odom_frame']
        self.base_frame = prefix + p['base_frame']
        self.camera_frame = prefix + p['camera_frame']
        self.optical_frame = prefix + p['optical_frame']
        self.truth_frame = prefix + p['truth_frame']
        scene = Scene.load(resolve_scene(p['scene']))
        self.nav = Navigator(scene.occupancy)
        self.lock = threading.RLock()  # the timer, the action callbacks and goal_pose share state
        self.rate = p['sim_rate']
        now = self.wall()
        self.clock_base = (now, now * self.rate)  # (wall, sim) at the last sim_rate change
        self.pose = np.array([p['start_x'], p['start_y'], float(wrap(p['start_yaw']))])
        self.odom_pose = np.zeros(3)  # the odom frame starts at the start pose
        self.distance = 0.0
        self.turning = 0.0
        if self.world is not None:
            pose, self.odom_pose, self.distance, self.turning = self.world
            self.pose = pose.copy()
        # the robot's body: the same core code and the same seeded streams as the headless
        # episode, so that the same seed gives the same motion and localisation
        self.body = Body(self.nav, scene.occupancy, p,
                         generator(p['seed'], STREAM_NOISE, p['robot_id']),
                         generator(p['seed'], STREAM_LOCALISATION, p['robot_id']), self.pose)
        self.estimate = self.body.estimate
        if not self.nav.is_free_xy(self.pose[:2]):
            self.get_logger().warning(f'start ({p["start_x"]}, {p["start_y"]}) is not on a free '
                                      f'cell: every goal will be aborted')
        self.goal_seq = 0  # goals received (action and goal_pose), accepted or not
        self.goal = None
        self.active = None  # the Navigation being driven
        self.last_v = (0.0, 0.0)
        self.status = None  # the last NavStatus published
        self.status_time = 0.0
        self.stalled = False
        self.odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE)
        self.truth_pub = self.create_publisher(Odometry, 'ground_truth', RELIABLE)
        self.plan_pub = self.create_publisher(convert.Path, 'plan', LATCHED)
        self.status_pub = self.create_publisher(NavStatus, 'nav_status', STATUS)
        group = ReentrantCallbackGroup()
        self.goals_tf = PoseTransformer(self, self.map_frame, GOAL_TF_TIMEOUT, group)
        self.create_subscription(PoseStamped, 'goal_pose', self.goal_pose_callback, RELIABLE,
                                 callback_group=group)
        self.action = ActionServer(self, NavigateToPose, 'navigate_to_pose',
                                   self.execute_callback, goal_callback=self.goal_callback,
                                   handle_accepted_callback=self.accepted_callback,
                                   cancel_callback=self.cancel_callback, callback_group=group)
        self.timer = (self.fleet.timer if self.fleet is not None
                      else self.create_timer(1.0 / p['update_rate'], self.timer_callback))

    def activate(self):
        """Publish the camera's mounting, the status and the state; goals are taken."""
        self.publish_static()
        self.publish_status(NavStatus.IDLE, 'waiting for a goal')
        self.publish_state()

    def deactivate(self):
        """Stop the robot where it is (its goal ends aborted); goals are refused."""
        with self.lock:
            self._preempt('diffdrive_sim deactivated (lifecycle)')

    # ------------------------------------------------------------------ clock, parameters

    def wall(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def sim_time(self):
        """Return the simulated time [s]: wall clock x sim_rate, continuous across changes."""
        wall0, sim0 = self.clock_base
        return sim0 + (self.wall() - wall0) * self.rate

    def apply_parameters(self, changed):
        """Apply live changes: the clock rate, the timer; the rest is read per goal (unconfigured:
        the next configure reads them)."""
        if not self.configured:
            return
        with self.lock:
            if 'sim_rate' in changed:
                self.clock_base = (self.wall(), self.sim_time())
                self.rate = changed['sim_rate']
            if 'update_rate' in changed and self.fleet is not None:
                self.fleet.set_rate(changed['update_rate'])
            elif 'update_rate' in changed:
                self.timer.cancel()
                self.destroy_timer(self.timer)
                self.timer = self.create_timer(1.0 / changed['update_rate'], self.timer_callback)

    # ------------------------------------------------------------------ goals

    def goal_callback(self, request):
        """Accept a goal that is a pose (fault injection may refuse one); its frame is seen to
        after acceptance, as nav2's bt_navigator does (a goal it cannot transform is aborted
        with TF_ERROR and the reason, which the client reads in the result)."""
        ok = self._acceptable(request.pose) is not None
        return GoalResponse.ACCEPT if ok else GoalResponse.REJECT

    def _acceptable(self, msg):
        """Count a new goal (PoseStamped ``msg``); return its sequence number if it is accepted,
        else None (logged)."""
        if not self.is_active:  # nav2's servers refuse goals while inactive
            self.get_logger().info(f'goal refused: {INACTIVE}diffdrive_sim is '
                                   f'{self.lifecycle_label()}', throttle_duration_sec=5.0)
            return None
        with self.lock:
            self.goal_seq += 1
            seq = self.goal_seq
        reason = self._goal_problem(msg)
        if reason is None and seq == self.params['fault_reject_goal']:
            reason = 'fault injection: fault_reject_goal'
        if reason is not None:
            self.get_logger().info(f'goal {seq} rejected: {reason}')
        return seq if reason is None else None

    def local_goal(self, msg, feedback_callback=None):
        """Take a goal (PoseStamped ``msg``) from an explorer in this process, as the action
        would take it (the same acceptance, preemption, driving, feedback and outcome), and
        return its LocalGoalHandle; see InProcessNavigation."""
        handle = LocalGoalHandle(feedback_callback)
        seq = self._acceptable(msg)
        if seq is None:
            return handle
        handle.accepted = True
        future = Future()
        future.add_done_callback(lambda f: handle.finish(*f.result()))  # at once: no executor
        with self.lock:
            self._preempt()
        self._put_in_map(seq, handle, future, msg)
        return handle

    def _goal_problem(self, msg):
        """Return why a PoseStamped cannot be a goal at all (not a pose), or None; its frame is
        seen to later (_put_in_map)."""
        try:
            convert.planar_pose(msg.pose)
        except convert.MessageError as exc:
            return f'bad goal: {exc}'
        return None

    def _put_in_map(self, seq, handle, future, msg):
        """Put goal ``seq`` (PoseStamped ``msg``) in map_frame through TF, then start it; at
        once for a goal in map_frame (the explorers'), later for one whose transforms are on
        their way."""
        self.goals_tf.transform(msg, lambda pose, why: self._begin(seq, handle, future, msg,
                                                                   pose, why))

    def _begin(self, seq, handle, future, msg, pose, why):
        """Start goal ``seq`` from ``pose`` (x, y, yaw) in map_frame, or end it with ``why`` it
        could not be put there (TF_ERROR); a goal preempted or cancelled meanwhile ends so."""
        with self.lock:
            if seq != self.goal_seq:
                return settle(future, ABORTED, 'preempted by a new goal')
            if why is not None:
                message = f'TF error: goal frame {msg.header.frame_id!r}: {why}'
                self.publish_status(NavStatus.REJECTED, message, seq)
                return settle(future, ABORTED, message, TF_ERROR)
            if handle is not None and handle.is_cancel_requested:
                return settle(future, CANCELED, 'cancelled before it started')
            if msg.header.frame_id.lstrip('/') != self.map_frame:
                msg = convert.pose_stamped(*pose, self.map_frame, msg.header.stamp)
            error = self.start(Navigation(seq, handle, future), msg)
        if error is not None:
            settle(future, ABORTED, error)

    def accepted_callback(self, handle):
        """A new goal preempts the current one (nav2's behaviour), then executes."""
        with self.lock:
            self._preempt()
        handle.execute()

    def cancel_callback(self, request):
        return CancelResponse.ACCEPT

    def _preempt(self, why='preempted by a new goal'):
        """Stop the current navigation where the robot is; its goal ends aborted (lock held)."""
        nav = self.active
        if nav is None:
            return
        self._stop_here(nav)
        self.publish_status(NavStatus.ABORTED, why, nav.seq, arrived=False)
        nav.settle(ABORTED, why)

    def _stop_here(self, nav):
        """End ``nav`` where the robot is now: the body stays there, believing the estimate it
        had at that point of the move (lock held)."""
        if nav.play is not None:
            if not self.stalled:
                self.advance(nav, self.sim_time())
            self.body.stop_at(self.pose, self.estimate)
            self.estimate = self.body.estimate
        self.active = None
        self.last_v = (0.0, 0.0)

    async def execute_callback(self, handle):
        """Drive to the goal; the timer settles the outcome (reached, bumped, cancelled).

        The simulator spins on one thread (main): rclpy's MultiThreadedExecutor hands every
        waiting coroutine to its pool at every turn, which made a process of driving robots
        spin its CPU; on one thread the LeanExecutor leaves this coroutine alone until its
        future is done (ros/executor.py)."""
        future = Future()
        self._put_in_map(self.goal_seq, handle, future, handle.request.pose)
        outcome, message, *code = await future
        result = NavigateToPose.Result()
        if outcome == SUCCEEDED:
            handle.succeed()
        elif outcome == CANCELED:
            handle.canceled()
        else:
            handle.abort()
            result.error_code = code[0] if code else NavigateToPose.Result.UNKNOWN
        result.error_msg = message
        return result

    def goal_pose_callback(self, msg):
        """A goal from the goal_pose topic: driven like an action goal, without a handle."""
        if not self.is_active:
            return
        with self.lock:
            self.goal_seq += 1
            seq = self.goal_seq
            self._preempt()
            problem = self._goal_problem(msg)
            if problem is not None:
                return self.publish_status(NavStatus.REJECTED, problem)
        self._put_in_map(seq, None, None, msg)

    def start(self, nav, msg):
        """Plan and start ``nav`` to PoseStamped msg; return an error text or None (lock held)."""
        self.goal = msg
        gx, gy, gyaw = convert.planar_pose(msg.pose)
        route = self.body.route_to(self.nav, (gx, gy))
        if route is None:
            message = f'unreachable: no free path to ({gx:.2f}, {gy:.2f})'
            self.publish_status(NavStatus.REJECTED, message, nav.seq)
            return message
        left = self.params['max_travel'] - energy_used(self.distance, self.turning,
                                                       self.params['turn_energy'])
        length = route_length(route)
        if left <= EMPTY_BATTERY:  # a move the battery cannot finish stops where it runs out
            message = f'battery: route {length:.2f} m, {max(left, 0.0):.2f} m left'
            self.publish_status(NavStatus.REJECTED, message, nav.seq)
            return message
        self.body.configure(self.params)  # live noise, limits and tolerances: from this goal on
        result = self.body.move(route, gyaw, left)
        nav.play = Playback(result, self.body.kin, self.odom_pose)
        nav.route_m = length
        nav.start = self.sim_time()
        nav.wall_start = self.wall()
        nav.base = (self.distance, self.turning)
        self.stalled = nav.seq == self.params['fault_stall_goal']  # fault injection
        self.active = nav
        self.plan_pub.publish(convert.path_msg(route, gyaw, self.map_frame,
                                               self.get_clock().now().to_msg()))
        self.publish_status(NavStatus.ACTIVE, f'driving {length:.2f} m', nav.seq)
        return None

    def advance(self, nav, now):
        """Move the robot along nav's playback to sim time ``now``; True when done."""
        t = now - nav.start
        true, odo, travelled, turned, v, w = nav.play.at(t)
        self.pose = np.array(true, dtype=np.float64)
        self.pose[2] = float(wrap(self.pose[2]))
        self.odom_pose = np.array(odo, dtype=np.float64)
        self.estimate = nav.play.estimate_at(t, self.odom_pose)
        self.distance = nav.base[0] + travelled
        self.turning = nav.base[1] + turned
        self.last_v = (v * self.rate, w * self.rate)
        return t >= nav.play.duration

    def timer_callback(self):
        """Advance the motion, settle goals, publish odometry, ground truth, TF, feedback."""
        transforms = self.step()
        self.tf_pub.publish(TFMessage(transforms=transforms))

    def step(self):
        """Advance the motion, settle goals, publish odometry, ground truth and feedback;
        return this robot's /tf transforms of now (its caller publishes them)."""
        with self.lock:
            nav = self.active
            if nav is not None and nav.handle is not None and nav.handle.is_cancel_requested:
                self._stop_here(nav)
                self.publish_status(NavStatus.ABORTED, 'cancelled', nav.seq, arrived=True)
                nav.settle(CANCELED, 'cancelled: stopped where it was')
            elif nav is not None and self.stalled:
                nav.start = self.sim_time()  # frozen: the motion never progresses
            elif nav is not None and self.advance(nav, self.sim_time()):
                self.finish(nav)
            transforms = self.publish_state(tf=False)
            if self.active is not None and self.active.handle is not None:
                self.publish_feedback(self.active)
            if self.status is not None and self.wall() - self.status_time >= HEARTBEAT:
                self.publish_status(self.status.status, self.status.message,
                                    self.status.goal_seq, self.status.arrived)
        return transforms

    def finish(self, nav):
        """The playback of ``nav`` is over: the robot reached the goal or stopped short."""
        result = nav.play.result
        self.pose = result.final.copy()
        self.estimate = result.final_estimate.copy()
        self.distance = nav.base[0] + result.distance
        self.turning = nav.base[1] + result.turning
        self.active = None
        self.last_v = (0.0, 0.0)
        self.publish_state()  # the final pose goes out (odom, /tf) before the result
        if result.reached:
            self.publish_status(NavStatus.SUCCEEDED, 'goal reached', nav.seq, arrived=True)
            nav.settle(SUCCEEDED, '')
        else:
            message = f'{result.reason}: stopped {self._left_to_goal():.2f} m short of the goal'
            self.publish_status(NavStatus.ABORTED, f'stopped: {message}', nav.seq, arrived=True)
            nav.settle(ABORTED, message)

    def _left_to_goal(self):
        g = self.goal.pose.position
        return math.hypot(g.x - self.pose[0], g.y - self.pose[1])

    # ------------------------------------------------------------------ publishing

    def publish_feedback(self, nav):
        fb = NavigateToPose.Feedback()
        now = self.get_clock().now()
        # what the robot believes: nav2's current_pose is TF's map -> base_link, which is this
        # estimate (publish_state), and the explorer plans from it
        fb.current_pose = convert.pose_stamped(*self.estimate, self.map_frame, now.to_msg())
        elapsed = self.wall() - nav.wall_start
        fb.navigation_time = convert.duration_msg(elapsed)
        left = max(nav.play.duration - (self.sim_time() - nav.start), 0.0) / self.rate
        fb.estimated_time_remaining = convert.duration_msg(left)
        fb.distance_remaining = float(max(nav.route_m - (self.distance - nav.base[0]), 0.0))
        nav.handle.publish_feedback(fb)

    def odometry(self, frame, pose, stamp):
        msg = Odometry()
        msg.header.frame_id = frame
        msg.header.stamp = stamp
        msg.child_frame_id = self.base_frame
        msg.pose.pose = convert.pose_msg(*pose)
        msg.twist.twist.linear.x = float(self.last_v[0])
        msg.twist.twist.angular.z = float(self.last_v[1])
        return msg

    def publish_state(self, tf=True):
        """Publish odom (the odometry reading), ground_truth (the true pose) and, with ``tf``,
        /tf; return the /tf transforms: map -> odom (the correction that makes map -> base_link
        the estimate), odom -> base_link (the reading) and map -> truth_frame (the truth)."""
        stamp = self.get_clock().now().to_msg()
        # streams (volatile): a message nobody follows is not built (a robot of a fleet ticks
        # at update_rate, and building it was the tick's largest cost)
        if self.odom_pub.get_subscription_count():
            self.odom_pub.publish(self.odometry(self.odom_frame, self.odom_pose, stamp))
        if self.truth_pub.get_subscription_count():
            self.truth_pub.publish(self.odometry(self.map_frame, self.pose, stamp))
        if not self.tf_pub.get_subscription_count():
            return []
        correction = T.planar_pose(T.map_to_odom(self.estimate, self.odom_pose))
        transforms = [
            convert.planar_transform_msg(*correction, self.map_frame, self.odom_frame, stamp),
            convert.planar_transform_msg(*self.odom_pose, self.odom_frame, self.base_frame,
                                         stamp),
            convert.planar_transform_msg(*self.pose, self.map_frame, self.truth_frame, stamp)]
        if tf:
            self.tf_pub.publish(TFMessage(transforms=transforms))
        return transforms

    def publish_static(self):
        """Publish the camera's mounting on /tf_static (latched, as tf2's static broadcaster)."""
        stamp = self.get_clock().now().to_msg()
        self.tf_static_pub.publish(TFMessage(transforms=[
            convert.transform_msg(T.camera_mount(self.params['camera_height']), self.base_frame,
                                  self.camera_frame, stamp),
            convert.transform_msg(T.optical_in_camera(), self.camera_frame, self.optical_frame,
                                  stamp)]))

    def publish_status(self, status, message, seq=None, arrived=False):
        """Publish nav_status with the true pose, the estimate and the odometer (repeated as a
        heartbeat)."""
        repeat = self.status is not None and (status, message, seq) == (
            self.status.status, self.status.message, self.status.goal_seq)
        msg = NavStatus()
        msg.header.frame_id = self.map_frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = status
        msg.message = message
        msg.arrived = arrived
        msg.goal_seq = self.goal_seq if seq is None else seq
        if self.goal is not None:
            msg.goal = self.goal
        msg.pose = convert.pose_msg(*self.pose)
        msg.estimate = convert.pose_msg(*self.estimate)
        msg.distance_m = float(self.distance)
        msg.turning_rad = float(self.turning)
        self.status_pub.publish(msg)
        self.status = msg
        self.status_time = self.wall()
        if status in (NavStatus.REJECTED, NavStatus.ABORTED) and not repeat:
            self.get_logger().info(f'goal {msg.goal_seq}: {message}')

    def request_stop(self, reason):
        """End the goal being driven (aborted, the robot stops) while the node still spins."""
        if self.configured:
            with self.lock:
                self._preempt(f'the simulator is stopping: {reason}')

    def release(self):
        """End the goal being driven (cleanup, shutdown, the process's end); keep where the
        robot is."""
        with self.lock:
            self._preempt('the simulator is shutting down')
            self.world = (self.pose.copy(), self.odom_pose.copy(), self.distance, self.turning)


def main(args=None):
    """Run the diffdrive_sim node."""
    return spin_node(DiffDriveSimNode, args)  # one thread (see execute_callback)


if __name__ == '__main__':
    raise SystemExit(main())
