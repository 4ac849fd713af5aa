"""recorder: writes a rosbag2 folder (MCAP storage, metadata.yaml) of the topics it is given.

Parameters bag_path (the folder, which must not exist) and record_topics ("name=pkg/msg/Type"
comma-separated, absolute names). Messages are received serialized (raw subscriptions) and
written as CDR with rosbags, which ros2 bag, Foxglove and rosbags itself read. Topics whose
publishers keep a history (map, scene/points, coverage/voxels, observations, plan, nav_status,
goal_pose, explorer_state) are subscribed transient local, so what was published before the
recorder matched is still recorded. SIGINT or SIGTERM
closes the bag properly (metadata.yaml is written on close); a SIGKILL loses at most the last
FLUSH_PERIOD of messages, and bagtools.recover (which the launcher runs) repairs the folder.
"""

import importlib
import os
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, get_types_from_msg, Stores

from viscover_ros.core.errors import ConfigError
from viscover_ros.nodes.common import declare_parameters, spin_node

INTERFACES = Path(__file__).resolve().parents[2] / 'viscover_interfaces'


def viscover_types():
    """Return {type name: definition} of viscover_interfaces' messages, for rosbags."""
    types = {}
    folder = INTERFACES / 'msg'
    if not folder.is_dir():  # installed: the .msg files are in the interfaces' share folder
        from ament_index_python.packages import get_package_share_directory
        folder = Path(get_package_share_directory('viscover_interfaces')) / 'msg'
    for path in sorted(folder.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(),
                                        f'viscover_interfaces/msg/{path.stem}'))
    return types


def typestore():
    """Return a rosbags typestore of ROS 2 Kilted plus viscover_interfaces."""
    store = get_typestore(Stores.ROS2_KILTED)
    store.register(viscover_types())
    return store


def message_class(type_name):
    """Return the rclpy message class of 'pkg/msg/Type'."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def parse_topics(text):
    """Return [(topic, type)] from 'name=pkg/msg/Type,...'."""
    out = []
    for item in filter(None, (t.strip() for t in text.split(','))):
        if '=' not in item or item.count('/') < 3:
            raise ConfigError(f'parameter record_topics: {item!r} is not name=pkg/msg/Type')
        topic, type_name = item.split('=', 1)
        out.append((topic, type_name))
    return out


FLUSH_PERIOD = 1.0  # [s] at most this much of the recording is lost if the recorder is killed
LATCHED_TOPICS = ('/map', '/scene/points', '/coverage/voxels', '/observations')
LATCHED_SUFFIXES = ('/plan', '/nav_status', '/explorer_state', '/goal_pose',
                    '/observations_sent')


class RecorderNode(Node):
    """Raw subscriptions feeding a rosbags MCAP writer."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        p = declare_parameters(self, 'recorder')
        if not p['bag_path']:
            raise ConfigError('parameter bag_path: required (the rosbag2 folder to write)')
        topics = parse_topics(p['record_topics'])
        store = typestore()
        self.writer = Writer(p['bag_path'], version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.counts = {}
        for topic, type_name in topics:
            conn = self.writer.add_connection(topic, type_name, typestore=store)
            latched = topic in LATCHED_TOPICS or topic.endswith(LATCHED_SUFFIXES)
            qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            self.counts[topic] = 0
            self.create_subscription(message_class(type_name), topic,
                                     lambda data, c=conn, t=topic: self.write(c, t, data), qos,
                                     raw=True)
        self.create_timer(FLUSH_PERIOD, self.flush_callback)
        self.get_logger().info(f'recording {len(topics)} topics to {p["bag_path"]}')

    def flush_callback(self):
        """Close the pending MCAP chunk and flush it to disk.

        rosbags writes a chunk only once it holds 1 MiB; closing it every FLUSH_PERIOD bounds
        what a SIGKILL can lose to that period (bagtools.recover reads the complete chunks).
        This reaches into rosbags' MCAP storage writer (pinned 0.11.9: storage.chunk,
        storage.close_chunk(), storage.bio).
        """
        storage = getattr(self.writer, 'storage', None)
        if storage is None or not hasattr(storage, 'close_chunk'):
            return
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())

    def write(self, conn, topic, data):
        """Write one serialized message, stamped with the receive time."""
        self.writer.write(conn, self.get_clock().now().nanoseconds, bytes(data))
        self.counts[topic] += 1

    def close(self):
        """Close the bag (writes metadata.yaml)."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            self.get_logger().info('bag closed: ' + ', '.join(
                f'{t} {n}' for t, n in self.counts.items()))


def main(args=None):
    """Run the recorder node."""
    return spin_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
