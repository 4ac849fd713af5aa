"""camera_sim: the team's camera simulator (the paper's "ad-hoc procedures").

For each robot i (ids 0..robots-1) it
  subscribes  robot_<i>/nav_status   viscover_interfaces/NavStatus (the true pose, on arrival
                                     and in the 1 s heartbeat; ground_truth at update_rate
                                     would cost a team of 32 robots 640 messages a second)
  serves      robot_<i>/observe      std_srvs/Trigger: observe now, from the latest true pose
  publishes   robot_<i>/observations_sent std_msgs/UInt32 (transient local): how many so far
and publishes observations            viscover_interfaces/Observation (reliable, transient local,
                                      depth observation_history)
whenever a robot arrives (a status with arrived set, once per goal; observe_on_arrival) or on
request (refused until the coverage controller's subscription is matched, so that the first view
of a robot is not published into the void). The visible features come from the core's visibility
model (FoV cone, focus and resolution ranges, occlusion when enabled) applied to the scene from
the robot's TRUE pose; the message carries that pose as camera_pose, as SPEC.md's
observations.csv does.
"""

import threading

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import UInt32
from std_srvs.srv import Trigger

from viscover_interfaces.msg import NavStatus, Observation

from viscover_ros import convert
from viscover_ros.resources import resolve_scene
from viscover_ros.core.scene import Scene
from viscover_ros.core.visibility import Camera, Occluder, PointVisibility
from viscover_ros.nodes.common import (declare_parameters, LATCHED, matched_all,
                                       observations_qos, spin_node, STATUS)

class RobotView:
    """What the camera knows of one robot."""

    def __init__(self):
        self.pose = None  # latest true pose (x, y, yaw)
        self.distance = 0.0
        self.turning = 0.0
        self.step = 0
        self.last_goal = -1


class CameraSimNode(Node):
    """Publishes what each robot's camera sees."""

    def __init__(self, **kwargs):
        super().__init__('camera_sim', **kwargs)
        self.params = p = declare_parameters(self, 'camera_sim')
        self.frame = p['map_frame']
        scene = Scene.load(resolve_scene(p['scene']))
        self.points = scene.points
        camera = Camera.from_params(p)
        occluder = None
        if p['occlusion']:
            occluder = Occluder(scene.grid, scene.point_voxels(), p['occlusion_min_points'])
        self.vis = PointVisibility(scene.points, camera, occluder)
        self.lock = threading.Lock()
        self.robots = {r: RobotView() for r in range(p['robots'])}
        self.pub = self.create_publisher(Observation, 'observations',
                                         observations_qos(p['observation_history']))
        group = MutuallyExclusiveCallbackGroup()  # one observation at a time, in order
        self.count_pubs = {}
        for r in self.robots:
            ns = f'robot_{r}'
            self.count_pubs[r] = self.create_publisher(UInt32, f'{ns}/observations_sent', LATCHED)
            self.create_subscription(NavStatus, f'{ns}/nav_status',
                                     lambda msg, r=r: self.status_callback(r, msg), STATUS,
                                     callback_group=group)
            self.create_service(Trigger, f'{ns}/observe',
                                lambda req, resp, r=r: self.observe_callback(r, req, resp),
                                callback_group=group)

    def status_callback(self, robot, msg):
        """Observe when ``robot`` arrives somewhere (once per goal)."""
        try:
            pose = convert.planar_pose(msg.pose)
        except convert.MessageError as exc:
            self.get_logger().warning(f'robot {robot}: status ignored: {exc}')
            return
        view = self.robots[robot]
        with self.lock:
            view.pose = pose
            view.distance = msg.distance_m
            view.turning = msg.turning_rad
            arrived = msg.arrived and msg.goal_seq != view.last_goal
            if arrived:
                view.last_goal = msg.goal_seq
        if arrived and self.params['observe_on_arrival']:
            self.observe(robot)

    def observe_callback(self, robot, request, response):
        """Trigger: observe from the latest true pose; the message says which step it was."""
        if self.robots[robot].pose is None:
            response.success = False
            response.message = f'robot {robot}: no pose received yet'
            return response
        if not self.controller_listening():
            response.success = False
            response.message = 'the coverage controller is not subscribed to observations yet'
            return response
        step, n = self.observe(robot)
        response.success = True
        response.message = f'step {step}: {n} points'
        return response

    def controller_listening(self):
        """Return True once every subscriber of observations (the controller among them, and the
        recorder if any) is matched."""
        return matched_all(self, self.pub, 'coverage_controller')

    def observe(self, robot):
        """Publish the Observation of ``robot`` from its latest true pose; return (step, n)."""
        with self.lock:
            view = self.robots[robot]
            pose = view.pose
            step = view.step
            view.step += 1
            distance, turning = view.distance, view.turning
        idx = self.vis.visible(np.asarray(pose))
        msg = Observation()
        msg.header.frame_id = self.frame
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.robot_id = robot
        msg.step = step
        msg.camera_pose = convert.pose_msg(*pose)
        msg.distance_m = float(distance)
        msg.turning_rad = float(turning)
        msg.points = convert.points_cloud(self.points[idx], idx, self.frame, msg.header.stamp)
        self.pub.publish(msg)
        self.count_pubs[robot].publish(UInt32(data=step + 1))
        return step, len(idx)


def main(args=None):
    """Run the camera_sim node."""
    return spin_node(CameraSimNode, args, threads=2)


if __name__ == '__main__':
    raise SystemExit(main())
