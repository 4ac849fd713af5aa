"""recorder: writes a rosbag2 folder (MCAP storage, metadata.yaml) of the topics it is given.

Parameters bag_path (the folder, which must not exist) and record_topics (comma-separated
absolute topic names, each optionally with its type: "/map" or "/map=nav_msgs/msg/OccupancyGrid").
As ros2 bag record does, a topic is subscribed once a publisher of it is discovered: its type
comes from the graph (it must match a type given), metadata.yaml lists the QoS profiles its
publishers offer (offered_qos_profiles, so a replay serves /map transient local again), and the
subscription takes the QoS they allow (reliable if all are reliable, transient local if all keep
a history: what was published before the recorder matched is still recorded). Messages are
received serialized (raw subscriptions) and written as CDR with rosbags (runs.bagwriter, which
adds the chunk and section CRCs rosbags leaves 0, so damage can be found), which ros2 bag,
Foxglove and rosbags itself read. SIGINT or SIGTERM takes in what has already arrived, then
closes the bag properly (metadata.yaml is written on close); a SIGKILL loses at most the last
FLUSH_PERIOD of messages, and runs.bags.recover (which the launcher runs) repairs the folder.
A write that fails (a full, read-only or vanished folder) closes the bag at its last complete
chunk, with its summary and metadata.yaml (room for them is held from the start, RESERVE), says
so on /storage_errors (ros/storage.py: the launcher ends the run and names the file) and ends
the process with EXIT_STORAGE. Reliable topics are recorded KEEP_ALL (subscription_qos).

The team follows the graph: a per-robot topic of record_topics (/robot_<i>/<name>,
ros.topics.ROBOT_TOPIC) stands for that topic of every robot, so a robot that joins the running
team (it is not in the launcher's list) is recorded too, as `ros2 bag record --all` would with
discovery: every DISCOVERY_PERIOD the graph's topic names are matched, and a new one is taken
in like the initial ones (its publishers' type and QoS, a channel added to the bag mid-file).
"""

import contextlib
import importlib
import os
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from viscover_ros.ros import signing
from viscover_ros.ros.graph import publishers_to_follow, ViscoverNode
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.storage import EXIT_STORAGE, StorageReport
from viscover_ros.ros.topics import robot_patterns, robot_topic_name
from viscover_ros.runs.bagwriter import mcap_writer
from viscover_ros.runs.typestore import typestore
from viscover_ros.util import keys
from viscover_ros.util.errors import ConfigError


def message_class(type_name):
    """Return the rclpy message class of 'pkg/msg/Type'."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def parse_topics(text):
    """Return [(topic, type or None)] from '/name,/other=pkg/msg/Type,...' (absolute names)."""
    out = []
    for item in filter(None, (t.strip() for t in text.split(','))):
        topic, _, type_name = item.partition('=')
        topic, type_name = topic.strip(), type_name.strip() or None
        if not topic.startswith('/') or topic.endswith('/') or '//' in topic:
            raise ConfigError(f'parameter record_topics: {topic!r} is not an absolute topic '
                              f'name (e.g. /map)')
        if type_name is not None and (type_name.count('/') != 2 or '' in type_name.split('/')):
            raise ConfigError(f'parameter record_topics: {item!r}: the type must be '
                              f'pkg/msg/Type')
        out.append((topic, type_name))
    return out


def bag_qos(profile):
    """Return the rosbags Qos of an rclpy QoSProfile (the enums share the rmw values)."""
    def t(duration):
        ns = duration.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               t(profile.deadline), t(profile.lifespan), QosLiveliness(int(profile.liveliness)),
               t(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offered):
    """Return the QoS to record with, given the publishers' profiles (as ros2 bag adapts it).

    Reliable topics are recorded KEEP_ALL: a recorder that stalls (a slow disk, SIGSTOP) then
    loses nothing on its own side; what it can still lose is what the publishers' histories no
    longer hold when it comes back (a KEEP_LAST writer overwrites what a stalled reader has not
    acknowledged), which the launcher counts at the end (launch/bagcount.py). Best-effort
    topics keep the deepest history offered (at least 100).
    """
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(depth=max([100] + [int(q.depth) for q in offered]),
                      history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


FLUSH_PERIOD = 1.0  # [s] at most this much of the recording is lost if the recorder is killed
# [bytes] held in the bag folder while recording, freed when a write fails: room for the
# summary and metadata.yaml of a bag closed on a full disk (a 600-chunk bag's take ~80 KiB)
RESERVE = 256 << 10
RESERVE_NAME = '.recorder-reserve'
# [s] between two looks for publishers of the topics not recorded yet, and for the topics of
# robots that joined the team
DISCOVERY_PERIOD = 0.1


class RecorderNode(ViscoverNode):
    """Raw subscriptions feeding a rosbags MCAP writer (with CRCs, runs.bagwriter)."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        p = declare_parameters(self, 'recorder')
        if not p['bag_path']:
            raise ConfigError('parameter bag_path: required (the rosbag2 folder to write)')
        self.wanted = dict(parse_topics(p['record_topics']))
        self.patterns = robot_patterns(self.wanted.items())  # '/<name>' -> type, any robot's
        self.store = typestore()
        self.writer = mcap_writer(p['bag_path'])
        self.writer.open()
        self.reserve = Path(p['bag_path']) / RESERVE_NAME
        self._hold_reserve()
        try:  # a recorder started by hand may have no key: its lines then go unsigned
            keyring = signing.TeamSigning.from_params(p)
        except ConfigError:
            keyring = None
        self.storage = StorageReport(self, keyring, keys.TEAM)
        self.exit_status = 0  # EXIT_STORAGE once a write failed and the bag is closed
        self.counts = {}  # topic -> messages written, for the topics subscribed so far
        self.refused = set()
        self.create_timer(DISCOVERY_PERIOD, self.discovery_callback)
        self.create_timer(FLUSH_PERIOD, self.flush_callback)
        self.discovery_callback()
        self.get_logger().info(f'recording {len(self.wanted)} topics to {p["bag_path"]}')

    def follow_team(self):
        """Add to the wanted topics every robot's topic of a per-robot name recorded (a robot
        that joined the team after the start)."""
        if not self.patterns:
            return
        for topic, _ in self.get_topic_names_and_types():
            name = robot_topic_name(topic)
            if topic not in self.wanted and name in self.patterns:
                self.wanted[topic] = self.patterns[name]
                self.get_logger().info(f'{topic}: a robot that joined the team: recorded too')

    def discovery_callback(self):
        """Subscribe to every wanted topic that has publishers now."""
        self.follow_team()
        for topic, want in list(self.wanted.items()):
            if topic in self.counts or topic in self.refused:
                continue
            found = publishers_to_follow(self, topic, want, self.refused, 'recorded')
            if found is None:
                continue
            type_name, infos = found
            offered = [i.qos_profile for i in infos]
            try:
                cls = message_class(type_name)
                conn = self.writer.add_connection(
                    topic, type_name, typestore=self.store,
                    offered_qos_profiles=[bag_qos(q) for q in offered])
            except Exception as exc:  # a type rosbags or rclpy does not know
                self.refused.add(topic)
                self.get_logger().error(f'{topic}: not recorded: {exc}')
                continue
            self.counts[topic] = 0
            self.create_subscription(cls, topic,
                                     lambda data, c=conn, t=topic: self.write(c, t, data),
                                     subscription_qos(offered), raw=True)

    def activity(self):
        """Return how many messages were written (a drain waits until it stops growing)."""
        return sum(self.counts.values())

    def holding(self):
        """Return True while a drain should go on: /coverage/stats is recorded and its
        publisher (the controller, whose last stats end a run) is still in the graph."""
        return '/coverage/stats' in self.counts and bool(
            self.get_publishers_info_by_topic('/coverage/stats'))

    def flush_callback(self):
        """Close the pending MCAP chunk and put it on disk (a commit point, runs.bagwriter).

        rosbags writes a chunk only once it holds 1 MiB; closing it every FLUSH_PERIOD bounds
        what a SIGKILL can lose to that period (runs.bags.recover reads the complete chunks),
        and what a full disk costs (the bag is closed at its last commit).
        """
        if self.writer is None:
            return
        try:
            self.writer.commit()
        except OSError as exc:
            self.fail(exc)

    def write(self, conn, topic, data):
        """Write one serialized message, stamped with the receive time."""
        if self.writer is None:
            return  # the disk is full: the bag is closed
        try:
            self.writer.write(conn, self.get_clock().now().nanoseconds, bytes(data))
        except OSError as exc:
            self.fail(exc)
            return
        self.counts[topic] += 1

    def _hold_reserve(self):
        """Take RESERVE bytes in the bag folder (freed to close the bag on a full disk)."""
        fd = os.open(self.reserve, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            os.posix_fallocate(fd, 0, RESERVE)
        except OSError:  # a file system without fallocate: write it
            os.write(fd, bytes(RESERVE))
        finally:
            os.close(fd)

    def _free_reserve(self):
        with contextlib.suppress(OSError):
            self.reserve.unlink()

    def fail(self, exc):
        """A write failed (a full, read-only or vanished folder): close the bag at its last
        commit (its summary and metadata.yaml written in the reserve's room), say so on
        /storage_errors, and end the process with EXIT_STORAGE."""
        writer, self.writer = self.writer, None
        if writer is None:
            return
        self._free_reserve()
        path = getattr(writer.storage, 'path', writer.path)
        try:
            writer.close_committed()
            what = (f'bag closed at its last complete chunk, {writer.committed_messages()} '
                    f'messages; recording stopped')
        except Exception as again:  # the launcher recovers what it can (runs.bags.recover)
            with contextlib.suppress(Exception):
                writer.abort()
            what = f'recording stopped; the bag could not be closed either ({again})'
        self.storage.failed(exc, path, what)
        self.storage.flush()
        self.exit_status = EXIT_STORAGE

    def close(self):
        """Close the bag (writes metadata.yaml)."""
        if self.writer is not None:
            self._free_reserve()  # the summary and metadata.yaml may need its room
            try:
                self.writer.close()
            except OSError as exc:
                self.fail(exc)
                return
            self.writer = None
            self.get_logger().info('bag closed: ' + ', '.join(
                f'{t} {n}' for t, n in self.counts.items()))


def main(args=None):
    """Run the recorder node."""
    return spin_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
