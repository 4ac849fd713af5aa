"""A simulated camera's views as Observation messages, and what rebuilds one exactly.

camera_sim takes each view with ``take_view``: a deterministic function of the robot's true
pose, its odometer, the stamp and the frame (the points are core.visibility's of the pose), so
a view sent and not acknowledged is recorded (``pending_view``: a runs/camera_steps.PendingView)
by those values alone, and a restarted camera rebuilds the very message from them
(``rebuild_view``), its cloud byte for byte. The record also keeps the cloud's point count and
CRC-32: a camera whose scene or camera parameters changed since would rebuild other points,
and sends nothing under that step rather than another view. No rclpy: the messages only.
"""

import zlib

import numpy as np

from viscover_interfaces.msg import Observation
from viscover_ros.ros import convert
from viscover_ros.runs import camera_steps


def take_view(vis, points, robot, step, pose, distance, turning, stamp, frame):
    """Return the Observation of ``robot``'s view ``step`` from its true ``pose``.

    vis: core.visibility.PointVisibility of the scene; points: (N, 3) float64 [m] the scene's
    points; pose: (x, y, yaw) [m, rad]; distance [m], turning [rad]: the odometer; stamp:
    builtin_interfaces/Time; frame: the map frame. Unsigned (the sender signs each copy).
    A deterministic function of its arguments: what a restarted camera rebuilds a view from.
    """
    idx = vis.visible(np.asarray(pose))
    msg = Observation()
    msg.header.frame_id = frame
    msg.header.stamp = stamp
    msg.robot_id = int(robot)
    msg.step = int(step)
    msg.camera_pose = convert.pose_msg(*pose)
    msg.distance_m = float(distance)
    msg.turning_rad = float(turning)
    msg.points = convert.points_cloud(points[idx], idx, frame, stamp)
    return msg


def pending_view(msg, pose):
    """Return the camera_steps.PendingView that rebuilds Observation ``msg`` (take_view's),
    seen from ``pose`` (x, y, yaw) [m, rad], the floats it was taken from."""
    return camera_steps.PendingView(int(msg.step), tuple(float(v) for v in pose),
                                    float(msg.distance_m), float(msg.turning_rad),
                                    convert.stamp_ns(msg.header.stamp), msg.header.frame_id,
                                    int(msg.points.width), zlib.crc32(msg.points.data))


def rebuild_view(vis, points, robot, pending):
    """Return the Observation that ``pending`` (camera_steps.PendingView) records, as
    take_view built it, or None when the points differ from those sent (the scene or the
    camera's parameters changed since): a different view is never sent under its step."""
    msg = take_view(vis, points, robot, pending.step, pending.pose, pending.distance,
                    pending.turning, convert.time_msg(pending.stamp), pending.frame)
    if msg.points.width != pending.points or zlib.crc32(msg.points.data) != pending.crc32:
        return None
    return msg
