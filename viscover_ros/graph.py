"""The launcher's window on the ROS graph: what is up, the latest stats, the explorers' states."""

import re
import time

import rclpy
from rclpy.node import Node
from std_msgs.msg import String

from viscover_interfaces.msg import CoverageStats

from viscover_ros.nodes.common import LATCHED, RELIABLE

_OBSERVATIONS = re.compile(r'observations (\d+)')


class GraphWatcher(Node):
    """Discovers the graph and follows /coverage/stats and every /robot_<i>/explorer_state."""

    def __init__(self, robots):
        super().__init__('viscover_launcher')
        self.robots = robots
        self.stats = None
        self.states = {}
        self.create_subscription(CoverageStats, '/coverage/stats', self._stats, RELIABLE)
        for r in range(robots):
            self.create_subscription(String, f'/robot_{r}/explorer_state',
                                     lambda msg, r=r: self.states.__setitem__(r, msg.data),
                                     LATCHED)

    def _stats(self, msg):
        self.stats = msg

    def spin(self, seconds):
        """Process callbacks for up to ``seconds``."""
        rclpy.spin_once(self, timeout_sec=seconds)

    def required(self, record):
        """Return (services, topics) that must exist for the graph to be up."""
        services = ['/coverage/next_goal'] + [f'/robot_{r}/observe' for r in range(self.robots)]
        topics = ['/map', '/coverage/stats', '/observations']
        topics += [f'/robot_{r}/nav_status' for r in range(self.robots)]
        return services, topics

    def missing(self, record):
        """Return the names of required services and topics not discovered yet."""
        services, topics = self.required(record)
        have_s = {name for name, _ in self.get_service_names_and_types()}
        have_t = {name for name, _ in self.get_topic_names_and_types()}
        return [s for s in services if s not in have_s] + [t for t in topics if t not in have_t]

    def recorder_missing(self, topics, node='recorder'):
        """Return the recorded topics on which ``node``'s subscription is not visible."""
        return [t for t in topics if not any(
            i.node_name == node for i in self.get_subscriptions_info_by_topic(t))]

    def wait_recorder(self, topics, timeout, abort, node='recorder'):
        """Wait until ``node`` (the recorder, the Foxglove bridge) subscribes to every topic;
        return those still missing."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.recorder_missing(topics, node)
            if not missing or abort() or time.monotonic() > deadline:
                return missing
            self.spin(0.1)

    def wait_graph(self, timeout, record, abort):
        """Wait until the graph is up; return what is still missing ([] when up)."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.missing(record)
            if not missing or abort() or time.monotonic() > deadline:
                return missing
            self.spin(0.2)

    def expected_observations(self, robots):
        """Return the observations the explorers of ``robots`` say they sent (None if unknown)."""
        total = 0
        for r in robots:
            m = _OBSERVATIONS.search(self.states.get(r, ''))
            if m is None:
                return None
            total += int(m.group(1))
        return total

    def wait_fused(self, timeout, robots):
        """Wait until the controller has fused every observation the stopped explorers of
        ``robots`` say they sent (robots that died are not waited for)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            want = self.expected_observations(robots)
            if want is not None and self.stats is not None \
                    and self.stats.observations_fused >= want:
                return True
            self.spin(0.2)
        return False
