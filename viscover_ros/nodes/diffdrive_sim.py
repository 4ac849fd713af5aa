"""diffdrive_sim: one differential-drive robot, standing in for Stage + amcl + move_base.

Run one per robot in its namespace (/robot_<i>).
Subscribes  goal_pose     geometry_msgs/PoseStamped (map frame; reliable)
Publishes   odom          nav_msgs/Odometry, dead reckoning (odom_frame -> base_frame), drifting
                          from the truth by the odometry noise
            ground_truth  nav_msgs/Odometry, the true pose (map_frame -> base_frame)
            plan          nav_msgs/Path, the route of the current goal (transient local)
            nav_status    viscover_interfaces/NavStatus (reliable, transient local, depth 10):
                          the true pose and the localisation estimate (what the explorer
                          sends the controller), odometer, turning, battery energy

A goal is planned on the occupancy grid from the robot's estimate (straight when the segment is
free, else the shortened 8-connected grid path); an unreachable goal, or any goal once the
battery is spent, is REJECTED with a message. The route is driven by core.motion.Body.move,
the code the headless episode runs: closed loop on the localisation estimate (core.localisation,
amcl-like) to within the goal tolerances, odometry noise per control step, bumping instead of
entering a non-free cell, the battery spent by driving and by turning (turn_energy); the result
is played back in time with trapezoidal velocity profiles within the speed and acceleration
limits, sim_rate times faster than real time. A new goal preempts the current one where the
robot is (its localisation restarts around the estimate it had there).
"""

import math

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node

from geometry_msgs.msg import PoseStamped
from viscover_interfaces.msg import NavStatus

from viscover_ros import convert
from viscover_ros.resources import resolve_scene
from viscover_ros.core.controller import generator, STREAM_LOCALISATION, STREAM_NOISE
from viscover_ros.core.motion import Body, energy_used, Kinematics, profile_position, wrap
from viscover_ros.core.navigation import Navigator, route_length
from viscover_ros.core.scene import Scene
from viscover_ros.nodes.common import declare_parameters, LATCHED, RELIABLE, spin_node, STATUS

EMPTY_BATTERY = 1e-9  # [m]
HEARTBEAT = 1.0  # [s] nav_status is repeated this often while driving (liveness)


class Playback:
    """A MoveResult played back in time: pose, odometry and speeds at a time since the start."""

    def __init__(self, result, kin, odom_start):
        self.result = result
        self.kin = kin
        self.odom = [np.asarray(odom_start, dtype=np.float64)]
        for turn, forward in result.odometry:
            x, y, th = self.odom[-1]
            th = th + turn
            self.odom.append(np.array([x + forward * math.cos(th), y + forward * math.sin(th),
                                       th]))

    def estimate_at(self, t):
        """Return the localisation estimate (3,) after the keyframes reached by t [s]."""
        r = self.result
        k = int(np.searchsorted(r.times, t, side='right')) - 1
        return r.estimates[min(max(k, 0), len(r.times) - 1)]

    @property
    def duration(self):
        """Return the move's duration [s]."""
        return float(self.result.times[-1])

    def at(self, t):
        """Return (true pose (3,), odom pose (3,), travelled [m], turned [rad], v, w) at t [s]."""
        r = self.result
        k = int(np.searchsorted(r.times, t, side='right')) - 1
        if k >= len(r.times) - 1:
            return r.poses[-1], self.odom[-1], r.distance, r.turning, 0.0, 0.0
        a, b = r.poses[k], r.poses[k + 1]
        oa, ob = self.odom[k], self.odom[k + 1]
        dt = t - r.times[k]
        step = math.hypot(b[0] - a[0], b[1] - a[1])
        turned_before = float(r.turned[k])
        if step > 0:  # straight segment
            d = profile_position(dt, step, self.kin.v_max, self.kin.a_max)
            f = d / step
            true = a + f * (b - a)
            odo = oa + f * (ob - oa)
            v = (profile_position(dt + 1e-3, step, self.kin.v_max, self.kin.a_max) - d) / 1e-3
            return true, odo, r.travelled[k] + d, turned_before, v, 0.0
        cmd = r.odometry[k][0] or float(wrap(b[2] - a[2]))
        angle = math.copysign(float(r.turned[k + 1] - r.turned[k]), cmd)
        d = profile_position(dt, angle, self.kin.w_max, self.kin.alpha_max)
        f = d / abs(angle) if angle else 1.0
        true = np.array([a[0], a[1], a[2] + f * angle])
        odo = np.array([oa[0], oa[1], oa[2] + f * (ob[2] - oa[2])])
        w = math.copysign((profile_position(dt + 1e-3, angle, self.kin.w_max,
                                            self.kin.alpha_max) - d) / 1e-3, angle)
        return true, odo, r.travelled[k], turned_before + d, 0.0, w


class DiffDriveSimNode(Node):
    """Kinematics, odometry and navigation of one robot."""

    def __init__(self, **kwargs):
        super().__init__('diffdrive_sim', **kwargs)
        self.params = p = declare_parameters(self, 'diffdrive_sim')
        self.map_frame, self.odom_frame, self.base_frame = (p['map_frame'], p['odom_frame'],
                                                            p['base_frame'])
        scene = Scene.load(resolve_scene(p['scene']))
        self.nav = Navigator(scene.occupancy)
        self.kin = Kinematics.from_params(p)
        self.rate = p['sim_rate']
        self.pose = np.array([p['start_x'], p['start_y'], float(wrap(p['start_yaw']))])
        # the robot's body: the same core code and the same seeded streams as the headless
        # episode, so that the same seed gives the same motion and localisation
        self.body = Body(self.nav, scene.occupancy, p,
                         generator(p['seed'], STREAM_NOISE, p['robot_id']),
                         generator(p['seed'], STREAM_LOCALISATION, p['robot_id']), self.pose)
        self.estimate = self.body.estimate
        if not self.nav.is_free_xy(self.pose[:2]):
            self.get_logger().warning(f'start ({p["start_x"]}, {p["start_y"]}) is not on a free '
                                      f'cell: every goal will be rejected')
        self.odom_pose = np.zeros(3)  # the odom frame starts at the start pose
        self.distance = 0.0
        self.turning = 0.0
        self.goal_seq = 0
        self.goal = None
        self.play = None
        self.play_start = 0.0
        self.play_base = (0.0, 0.0)
        self.last_v = (0.0, 0.0)
        self.status = None  # the last NavStatus published
        self.stalled = False
        self.odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE)
        self.truth_pub = self.create_publisher(Odometry, 'ground_truth', RELIABLE)
        self.plan_pub = self.create_publisher(convert.Path, 'plan', LATCHED)
        self.status_pub = self.create_publisher(NavStatus, 'nav_status', STATUS)
        self.create_subscription(PoseStamped, 'goal_pose', self.goal_callback, RELIABLE)
        self.create_timer(1.0 / p['update_rate'], self.timer_callback)
        self.publish_status(NavStatus.IDLE, 'waiting for a goal')
        self.publish_state()

    def sim_time(self):
        """Return the simulated time [s] (wall clock x sim_rate)."""
        return self.get_clock().now().nanoseconds * 1e-9 * self.rate

    def goal_callback(self, msg):
        """Plan and start a new goal (preempting the current one where the robot is)."""
        self.goal_seq += 1
        self.goal = msg
        if self.play is not None:
            if not self.stalled:
                self.advance(self.sim_time())
            self.body.stop_at(self.pose, self.play.estimate_at(self.sim_time() - self.play_start))
            self.estimate = self.body.estimate
            self.play = None
            self.publish_status(NavStatus.ABORTED, 'preempted by a new goal', self.goal_seq - 1,
                                arrived=False)
        try:
            gx, gy, gyaw = convert.planar_pose(msg.pose)
        except convert.MessageError as exc:
            return self.publish_status(NavStatus.REJECTED, f'bad goal: {exc}')
        if msg.header.frame_id and msg.header.frame_id != self.map_frame:
            return self.publish_status(NavStatus.REJECTED, f'goal in frame '
                                       f'{msg.header.frame_id!r}, expected {self.map_frame!r}')
        route = self.body.route_to(self.nav, (gx, gy))
        if self.goal_seq == self.params['fault_reject_goal']:
            route = None  # fault injection: an obstacle the map does not have
        if route is None:
            return self.publish_status(NavStatus.REJECTED, f'unreachable: no free path to '
                                       f'({gx:.2f}, {gy:.2f})')
        left = self.params['max_travel'] - energy_used(self.distance, self.turning,
                                                       self.params['turn_energy'])
        length = route_length(route)
        if left <= EMPTY_BATTERY:
            return self.publish_status(NavStatus.REJECTED, f'battery: route {length:.2f} m, '
                                       f'{max(left, 0.0):.2f} m left')
        result = self.body.move(route, gyaw, left)
        self.play = Playback(result, self.kin, self.odom_pose)
        self.stalled = self.goal_seq == self.params['fault_stall_goal']  # fault injection
        self.play_start = self.sim_time()
        self.play_base = (self.distance, self.turning)
        self.plan_pub.publish(convert.path_msg(route, gyaw, self.map_frame,
                                               self.get_clock().now().to_msg()))
        self.publish_status(NavStatus.ACTIVE, f'driving {length:.2f} m')

    def advance(self, now):
        """Move the robot along the current playback to sim time ``now``; True when done."""
        t = now - self.play_start
        true, odo, travelled, turned, v, w = self.play.at(t)
        self.pose = np.array(true, dtype=np.float64)
        self.pose[2] = float(wrap(self.pose[2]))
        self.odom_pose = np.array(odo, dtype=np.float64)
        self.distance = self.play_base[0] + travelled
        self.turning = self.play_base[1] + turned
        self.last_v = (v * self.rate, w * self.rate)
        return t >= self.play.duration

    def timer_callback(self):
        """Advance the motion, publish odometry and ground truth, report arrival."""
        if self.play is not None and self.stalled:
            self.play_start = self.sim_time()  # frozen: the motion never progresses
        elif self.play is not None:
            done = self.advance(self.sim_time())
            if done:
                result = self.play.result
                self.pose = result.final.copy()
                self.estimate = result.final_estimate.copy()
                self.distance = self.play_base[0] + result.distance
                self.turning = self.play_base[1] + result.turning
                self.play = None
                self.last_v = (0.0, 0.0)
                if result.reached:
                    self.publish_status(NavStatus.SUCCEEDED, 'goal reached', arrived=True)
                else:
                    self.publish_status(NavStatus.ABORTED, f'stopped: {result.reason}',
                                        arrived=True)
        self.publish_state()
        now = self.get_clock().now().nanoseconds * 1e-9
        if self.status is not None and now - self.status_time >= HEARTBEAT:
            self.publish_status(self.status.status, self.status.message, self.status.goal_seq,
                                self.status.arrived)

    def odometry(self, frame, pose, stamp):
        msg = Odometry()
        msg.header.frame_id = frame
        msg.header.stamp = stamp
        msg.child_frame_id = self.base_frame
        msg.pose.pose = convert.pose_msg(*pose)
        msg.twist.twist.linear.x = float(self.last_v[0])
        msg.twist.twist.angular.z = float(self.last_v[1])
        return msg

    def publish_state(self):
        """Publish odom (dead reckoning) and ground_truth (true pose)."""
        stamp = self.get_clock().now().to_msg()
        self.odom_pub.publish(self.odometry(self.odom_frame, self.odom_pose, stamp))
        self.truth_pub.publish(self.odometry(self.map_frame, self.pose, stamp))

    def publish_status(self, status, message, seq=None, arrived=False):
        """Publish nav_status with the true pose and the odometer (repeated as a heartbeat)."""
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
        self.status_time = self.get_clock().now().nanoseconds * 1e-9
        if status in (NavStatus.REJECTED, NavStatus.ABORTED) and not repeat:
            self.get_logger().info(f'goal {msg.goal_seq}: {message}')


def main(args=None):
    """Run the diffdrive_sim node."""
    return spin_node(DiffDriveSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
