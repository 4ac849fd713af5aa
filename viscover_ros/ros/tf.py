"""A TF listener: the latest transform of every edge on /tf and /tf_static, composed by
core/transforms.py (there is no tf2_ros wheel); and poses put in another frame through it.
"""

import threading
import time

from viscover_ros.core import transforms as T
from viscover_ros.ros.qos import TF, TF_STATIC_SUB

EXPIRY_PERIOD = 0.1  # [s] between two looks for pending poses past their deadline


class TfListener:
    """/tf and /tf_static into a core TransformTree, as tf2's TransformListener fills a buffer.

    tree: the TransformTree (read it with ``lock`` held); on_update: called after each message.
    A message with a non-finite transform or a non-unit quaternion is ignored with a warning.
    """

    def __init__(self, node, callback_group=None, on_update=None):
        from tf2_msgs.msg import TFMessage

        from viscover_ros.core.transforms import TransformTree
        from viscover_ros.ros import convert

        self.node = node
        self.tree = TransformTree()
        self.lock = threading.Lock()
        self.on_update = on_update
        self._edges = convert.transform_edges
        self._error = convert.MessageError
        node.create_subscription(TFMessage, '/tf', lambda m: self._callback(m, False), TF,
                                 callback_group=callback_group)
        node.create_subscription(TFMessage, '/tf_static', lambda m: self._callback(m, True),
                                 TF_STATIC_SUB, callback_group=callback_group)

    def _callback(self, msg, static):
        try:
            edges = self._edges(msg)
        except self._error as exc:
            self.node.get_logger().warning(f'/tf ignored: {exc}', throttle_duration_sec=5.0)
            return
        with self.lock:
            for parent, child, stamp, t in edges:
                self.tree.set(parent, child, stamp, t, static)
        if self.on_update is not None:
            self.on_update()


class PoseTransformer:
    """Poses in any frame TF connects to ``target``, put in ``target`` as nav2 puts a goal in
    its global frame (nav2_util::transformPoseInTargetFrame): with the transforms at the pose's
    stamp (a zero stamp: the latest, tf2's rule), waiting up to ``timeout`` [s] for them.

    A pose already in ``target`` is taken at once, and no TF is followed until a pose in
    another frame comes: the first one makes the TfListener (its /tf subscription would cost
    every simulator and the controller the whole team's /tf at update_rate for goals that are
    nearly always in map), so that one waits for the tree to fill. A pose stamped before the
    listener was made has no history to be looked up in: it is taken at the latest transforms
    (tf2's rule for a zero stamp), the one place this departs from a buffer that was always
    there. ``transform`` answers
    through a callback, from the caller's thread (at once) or from the TF callback or the
    expiry timer (later): no thread waits meanwhile.
    """

    def __init__(self, node, target, timeout, callback_group=None):
        self.node = node
        self.target = target
        self.timeout = timeout  # [s]
        self.group = callback_group
        self.tf = None
        self.since = None  # [ns] the node's clock when the listener was made
        self.lock = threading.Lock()
        self.pending = []  # [(deadline [s, monotonic], frame, pose (x, y, yaw, z), stamp, done)]
        self.timer = None

    def transform(self, msg, done):
        """Put PoseStamped ``msg`` in target: call done(pose, None) with pose (x, y [m], yaw
        [rad]) in target, or done(None, reason) when it cannot be (bad pose, empty frame_id, or
        no transform within timeout: tf2's reason)."""
        from viscover_ros.ros import convert

        try:
            x, y, yaw = convert.planar_pose(msg.pose)
        except convert.MessageError as exc:
            return done(None, f'bad pose: {exc}')
        frame = msg.header.frame_id.lstrip('/')
        if not frame:
            return done(None, f'pose frame_id is empty: name the frame the pose is in '
                              f'({self.target!r}, or any frame TF connects to it)')
        if frame == self.target:
            return done((x, y, yaw), None)
        stamp = convert.stamp_ns(msg.header.stamp) or None
        item = (time.monotonic() + self.timeout, frame, (x, y, yaw, msg.pose.position.z), stamp,
                done)
        if self.tf is None:
            self.since = self.node.get_clock().now().nanoseconds
            self.tf = TfListener(self.node, self.group, on_update=self._retry)
            self.timer = self.node.create_timer(EXPIRY_PERIOD, self._expire,
                                                callback_group=self.group)
        with self.lock:
            self.pending.append(item)
        self._retry()

    def _attempt(self, item):
        """Return (pose, None), or (None, reason) once tf2 cannot do it (TransformError)."""
        _, frame, pose, stamp, _ = item
        if stamp is not None and stamp < self.since:
            stamp = None  # from before the listener: no history (see the class)
        try:
            with self.tf.lock:
                return T.pose_in(self.tf.tree, self.target, frame, pose, stamp), None
        except T.TransformError as exc:
            when = 'the latest' if stamp is None else f'{stamp * 1e-9:.3f} s'
            return None, (f'no transform from {frame!r} to {self.target!r} at {when} within '
                          f'{self.timeout:g} s: {exc}')

    def _retry(self, expire=False):
        """Answer the pending poses TF can now transform (and, with ``expire``, those past
        their deadline with the reason)."""
        if not self.pending:
            return
        now = time.monotonic()
        with self.lock:
            items, self.pending = self.pending, []
        keep = []
        for item in items:
            pose, why = self._attempt(item)
            if pose is not None:
                item[4](pose, None)
            elif expire and now >= item[0]:
                item[4](None, why)
            else:
                keep.append(item)
        with self.lock:
            self.pending = keep + self.pending

    def _expire(self):
        self._retry(expire=True)
