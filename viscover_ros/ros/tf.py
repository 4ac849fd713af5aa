"""A TF listener: the latest transform of every edge on /tf and /tf_static, composed by
core/transforms.py (there is no tf2_ros wheel).
"""

import threading

from viscover_ros.ros.qos import TF, TF_STATIC_SUB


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
