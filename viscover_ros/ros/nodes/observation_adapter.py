"""observation_adapter: a real robot's camera to an Observation (one per robot, /robot_<i>).

This is the observation contract for a real camera: a feature tracker that publishes the
features it sees as a standard point cloud, plus TF, is all a robot needs; this node turns them
into the Observation the coverage controller fuses, and serves the observe service the explorer
calls, exactly as camera_sim does for simulated robots.

Subscribes  features          sensor_msgs/PointCloud2 (fields x, y, z; any numeric type): the
                              features in view, in the frame of its header (the camera's
                              optical frame, or any frame TF connects to map_frame), stamped
                              with the time they were seen
            /tf, /tf_static   tf2_msgs/TFMessage: map_frame -> the cloud's frame, and
                              map_frame -> <prefix>base_link (the robot's pose)
            odom              nav_msgs/Odometry: the odometer (distance travelled, turning)
Serves      observe           viscover_interfaces/srv/Observe: the first cloud seen after the
                              request (within observe_timeout), put in map_frame with the
                              transforms at its stamp; its non-finite points are dropped, and
                              a cloud of points that are all non-finite is no view: refused
                              (success false, the reason and the count of such clouds)
Publishes   observations      viscover_interfaces/Observation (remap to /observations; reliable,
                              transient local): camera_pose is the robot's base pose in
                              map_frame at the cloud's stamp, points in map_frame, index -1;
                              each kept until acknowledged on <observations>/ack and resent
                              when missing (ros/observation_sender.py)
            observations_sent std_msgs/UInt32 (transient local): views published so far

The controller models the camera as SPEC.md does: at camera_height above the base, looking
along the robot's heading, with the fov and ranges of the parameters; points it cannot place in
the scene's voxel grid are dropped there. TF here is the robot's belief (map -> odom from its
localiser): the view is placed where the robot thinks it is, as on any real robot; a simulated
camera_sim puts the features in the optical frame of the truth, so the localisation error shows
in the fused map as it would.
"""

import threading

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import UInt32

from viscover_interfaces.msg import Observation
from viscover_interfaces.srv import Observe
from viscover_ros.core import transforms as T
from viscover_ros.ros import convert, signing
from viscover_ros.ros.answers import Waiter
from viscover_ros.ros.graph import frame_prefix, ViscoverNode
from viscover_ros.ros.observation_sender import ObservationSender
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.qos import LATCHED, OBSERVATIONS, RELIABLE
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.tf import TfListener
from viscover_ros.util.errors import ConfigError

ROOM_TIMEOUT = 1.0  # [s] observe waits this long for the controller to acknowledge views
NON_FINITE = 'non_finite'  # a cloud whose points are all NaN or infinite: not a view


class ObservationAdapterNode(ViscoverNode):
    """Features cloud + TF + odometry -> Observation, on request."""

    def __init__(self, **kwargs):
        super().__init__('observation_adapter', **kwargs)
        self.params = p = declare_parameters(self, 'observation_adapter',
                                             apply=self.apply_parameters)
        self.robot = p['robot_id']
        self.frame = p['map_frame']
        self.base_frame = frame_prefix(self, p['frame_prefix']) + p['base_frame']
        self.odometer = T.Odometer()
        self.lock = threading.Lock()
        self.waiter = Waiter()
        self.cloud = None  # the latest features cloud
        self.step = 0
        self.dropped = {NON_FINITE: 0}  # clouds refused as views, by reason
        # kept until the controller acknowledges them, resent when missing
        keys = signing.TeamSigning.from_params(p)
        if not keys.holds(self.robot):
            raise ConfigError(f'{p["key_file"]}: holds no key of robot {self.robot}')
        self.sender = ObservationSender(self, 'observations', p['observation_window'],
                                        p['observation_resend'], OBSERVATIONS.depth,
                                        callback_group=MutuallyExclusiveCallbackGroup(),
                                        signing=keys)
        self.count_pub = self.create_publisher(UInt32, 'observations_sent', LATCHED)
        inputs = ReentrantCallbackGroup()
        self.create_subscription(PointCloud2, 'features', self.features_callback, RELIABLE,
                                 callback_group=inputs)
        self.create_subscription(Odometry, 'odom', self.odom_callback, RELIABLE,
                                 callback_group=inputs)
        self.tf = TfListener(self, inputs, on_update=self.waiter.notify)
        self.create_service(Observe, 'observe', self.observe_callback,
                            callback_group=MutuallyExclusiveCallbackGroup())

    def apply_parameters(self, changed):
        """Apply live parameter changes (observation_resend reaches the sender)."""
        self.sender.reconfigure(changed)

    def features_callback(self, msg):
        with self.lock:
            self.cloud = msg
        self.waiter.notify()

    def odom_callback(self, msg):
        try:
            pose = convert.planar_pose(msg.pose.pose)
        except convert.MessageError:
            return
        with self.lock:
            self.odometer.update(*pose)

    def _ready(self, since):
        """Return (cloud, T_map_cloud, base pose) once a cloud stamped at or after ``since``
        [ns] and its transforms are there, else None (lock held)."""
        cloud = self.cloud
        if cloud is None or convert.stamp_ns(cloud.header.stamp) < since:
            return None
        stamp = convert.stamp_ns(cloud.header.stamp)
        try:
            with self.tf.lock:
                t_map_cloud = self.tf.tree.lookup(self.frame, cloud.header.frame_id, stamp)
                pose = T.planar_pose(self.tf.tree.lookup(self.frame, self.base_frame, stamp))
        except T.TransformError:
            return None
        return cloud, t_map_cloud, pose

    def observe_callback(self, request, response):
        """Observe: the first features cloud after the request, in map_frame."""
        since = self.get_clock().now().nanoseconds
        found = []

        def ready():
            with self.lock:
                got = self._ready(since)
            if got is not None:
                found.append(got)
            return got is not None

        if not self.waiter.wait_for(ready, self.params['observe_timeout']):
            response.success = False
            with self.lock:
                cloud = self.cloud
            response.message = (
                f'no features cloud after the request within {self.params["observe_timeout"]} '
                f's' if cloud is None or convert.stamp_ns(cloud.header.stamp) < since else
                f'no transform from {cloud.header.frame_id!r} and {self.base_frame!r} to '
                f"{self.frame!r} at the cloud's stamp")
            return response
        cloud, t_map_cloud, pose = found[-1]
        if not self.sender.wait_for_room(self.robot, ROOM_TIMEOUT):
            response.success = False
            response.message = (f'{self.sender.pending(self.robot)} observations not '
                                f'acknowledged by the controller yet (observation_window)')
            return response
        try:
            f = convert.cloud_fields(cloud, ('x', 'y', 'z'))
        except convert.MessageError as exc:
            response.success = False
            response.message = f'features cloud unusable: {exc}'
            return response
        xyz = np.column_stack([f['x'], f['y'], f['z']]).astype(np.float64)
        finite = np.isfinite(xyz).all(axis=1)
        if len(xyz) and not finite.any():
            # a camera that saw nothing sends an empty cloud; one whose every point is NaN
            # measured nothing: fused, it would count as a view of nothing
            with self.lock:
                self.dropped[NON_FINITE] += 1
                count = self.dropped[NON_FINITE]
            response.success = False
            response.message = (f'features cloud dropped ({NON_FINITE}): all {len(xyz)} points '
                                f'are NaN or infinite; {count} such clouds so far')
            self.get_logger().warning(response.message, throttle_duration_sec=5.0)
            return response
        xyz = xyz[finite]
        points = T.apply(t_map_cloud, xyz)
        with self.lock:
            step = self.step
            self.step += 1
            distance, turning = self.odometer.distance, self.odometer.turning
        msg = Observation()
        msg.header.frame_id = self.frame
        msg.header.stamp = cloud.header.stamp
        msg.robot_id = self.robot
        msg.step = step
        msg.camera_pose = convert.pose_msg(*pose)
        msg.distance_m = float(distance)
        msg.turning_rad = float(turning)
        msg.points = convert.points_cloud(points, np.full(len(points), -1), self.frame,
                                          cloud.header.stamp)
        self.sender.send(msg)
        self.count_pub.publish(UInt32(data=step + 1))
        response.success = True
        response.message = f'step {step}: {len(points)} points'
        response.step = step
        response.observations_sent = step + 1
        response.camera_pose = convert.pose_stamped(*pose, self.frame, cloud.header.stamp)
        response.estimate = response.camera_pose  # from /tf: the robot's localisation
        response.distance_m = float(distance)
        response.turning_rad = float(turning)
        response.points = len(points)
        return response


def main(args=None):
    """Run the observation_adapter node."""
    return spin_node(ObservationAdapterNode, args, threads=3)


if __name__ == '__main__':
    raise SystemExit(main())
