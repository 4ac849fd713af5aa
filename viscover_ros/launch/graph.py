"""The launcher's window on the ROS graph: what is up, the latest stats, the explorers' states,
the files the nodes could not write (/storage_errors), the lifecycle manager's is_active, and the
explorers' stop services."""

import re
import time

import rclpy
from std_srvs.srv import Trigger

from viscover_interfaces.msg import CoverageStats, ExplorerState, StorageError
from viscover_interfaces.srv import Stop
from viscover_ros.ros.graph import ViscoverNode
from viscover_ros.ros.qos import LATCHED, RELIABLE, STATUS
from viscover_ros.ros.signing import STATE, TeamSigning
from viscover_ros.ros.storage import STORAGE_ERRORS
from viscover_ros.util.interrupts import GATE

IS_ACTIVE = '/lifecycle_manager/is_active'  # nodes/lifecycle_manager.py
_OBSERVATIONS = re.compile(r'observations (\d+)')


class GraphWatcher(ViscoverNode):
    """Discovers the graph and follows /coverage/stats and every /robot_<i>/explorer_state:
    the initial team's from the start, a robot's that joined the team once the stats list it.

    Every rclpy call is made inside ``GATE.deferred()`` (see viscover_ros.util.interrupts): a
    Ctrl-C reaches the launcher as KeyboardInterrupt once the call is over, never as
    rclpy's RuntimeError from the middle of a message conversion.

    keyring: the team's keys (util.keys.Keyring; None: signing off): the explorers' states are
    taken only when signed, and the stop requests are signed; window [s]: signing_window.
    decentralised: each robot has its own coverage_controller, whose stats are
    /robot_<i>/coverage/stats: ``stats`` is then the stats of the robot whose map holds the
    most, its team list the robots' own entries, and ``final_time`` when the last robot's
    final stats came.
    """

    def __init__(self, robots, keyring=None, window=60.0, decentralised=False):
        super().__init__('viscover_launcher')
        self.robots = robots
        self.decentralised = decentralised
        self.robot_stats = {}  # decentralised: robot -> its node's latest stats
        self.signing = TeamSigning(keyring, window)
        self.stats = None
        self.stats_time = 0.0  # [s, steady clock] when the last stats arrived
        self.final_time = 0.0  # ... and the last one marked final (a controller's last)
        self.states = {}
        self.followed = set()  # the robots whose explorer_state is subscribed
        self.storage_errors = []  # the lines of /storage_errors, in arrival order, once each
        if decentralised:
            for r in range(robots):
                self.create_subscription(CoverageStats, f'/robot_{r}/coverage/stats',
                                         lambda msg, r=r: self._robot_stats(r, msg), RELIABLE)
        else:
            self.create_subscription(CoverageStats, '/coverage/stats', self._stats, RELIABLE)
        self.create_subscription(StorageError, STORAGE_ERRORS, self._storage, STATUS)
        self.is_active = self.create_client(Trigger, IS_ACTIVE)
        for r in range(robots):
            self._follow(r)

    def _follow(self, robot):
        """Subscribe to ``robot``'s explorer_state (once)."""
        if robot not in self.followed:
            self.followed.add(robot)
            self.create_subscription(ExplorerState, f'/robot_{robot}/explorer_state',
                                     lambda msg, r=robot: self._state(r, msg), LATCHED)

    def team(self):
        """Return the sorted robot ids of the team: the initial ones and every robot the
        controller's stats list (a robot that joined)."""
        listed = [] if self.stats is None else [int(r.robot_id) for r in self.stats.robots]
        return sorted(set(range(self.robots)) | set(listed))

    def joined_running(self):
        """Return the robots not of the initial team that the stats show neither finished nor
        lost, and whose explorer has not said it stopped (they still run)."""
        if self.stats is None:
            return []
        return [int(r.robot_id) for r in self.stats.robots
                if int(r.robot_id) >= self.robots and not (r.finished or r.lost)
                and not self.stopped(int(r.robot_id))]

    def _state(self, robot, msg):
        if int(msg.robot_id) == robot and self.signing.check(msg, STATE, robot) is None:
            self.states[robot] = msg.state

    def _storage(self, msg):
        """A node could not write a file: taken when signed by a key of the team (an
        outsider's line would stop the run)."""
        if self.signing.check(msg, 'storage', msg.robot_id) is None and \
                msg.line not in self.storage_errors:
            self.storage_errors.append(msg.line)

    def _stats(self, msg):
        self.stats = msg
        for r in msg.robots:  # a robot that joined: its state is followed from now
            self._follow(int(r.robot_id))
        self.stats_time = time.monotonic()
        if msg.final:
            self.final_time = self.stats_time

    def _robot_stats(self, robot, msg):
        """A decentralised robot's stats: its own entry stands for it in the team's."""
        self.robot_stats[robot] = msg
        best = max(self.robot_stats.values(), key=lambda m: (m.voxels_observed, m.final))
        team = best.__class__()
        for name in best.get_fields_and_field_types():
            setattr(team, name, getattr(best, name))
        own = {r: next((e for e in m.robots if int(e.robot_id) == r), None)
               for r, m in self.robot_stats.items()}
        team.robots = [e for e in own.values() if e is not None]
        team.observations_fused = sum(m.observations_fused for m in self.robot_stats.values())
        team.final = (len(self.robot_stats) == self.robots
                      and all(m.final for m in self.robot_stats.values()))
        self._stats(team)

    def spin(self, seconds):
        """Process callbacks for up to ``seconds``."""
        with GATE.deferred():
            rclpy.spin_once(self, timeout_sec=seconds)

    def required(self, record):
        """Return (services, topics) that must exist for the graph to be up."""
        services = [IS_ACTIVE] + [f'/robot_{r}/{name}' for r in range(self.robots)
                                  for name in ('observe', 'next_goal')]
        if self.decentralised:
            topics = ['/observations'] + [f'/robot_{r}/coverage/stats'
                                          for r in range(self.robots)]
        else:
            services.append('/coverage/next_goal')
            topics = ['/map', '/coverage/stats', '/observations']
        topics += [f'/robot_{r}/nav_status' for r in range(self.robots)]
        return services, topics

    def missing(self, record):
        """Return the names of required services and topics not discovered yet."""
        services, topics = self.required(record)
        with GATE.deferred():
            have_s = {name for name, _ in self.get_service_names_and_types()}
            have_t = {name for name, _ in self.get_topic_names_and_types()}
        return [s for s in services if s not in have_s] + [t for t in topics if t not in have_t]

    def recorder_missing(self, topics, node='recorder'):
        """Return the recorded topics that have publishers but no subscription of ``node``
        (the recorder, the Foxglove bridge) yet: the recorder subscribes to a topic once it
        has a publisher, as ros2 bag does."""
        with GATE.deferred():
            return [t for t in topics if self.get_publishers_info_by_topic(t) and not any(
                i.node_name == node for i in self.get_subscriptions_info_by_topic(t))]

    def wait_recorder(self, topics, timeout, abort, node='recorder'):
        """Wait until ``node`` (the recorder, the Foxglove bridge) subscribes to every topic
        that has a publisher; return those still missing."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.recorder_missing(topics, node)
            if not missing or abort() or time.monotonic() > deadline:
                return missing
            self.spin(0.1)

    def wait_active(self, timeout, abort):
        """Wait until the lifecycle manager says every managed node is active; return '' then,
        else what it said last (each node's state) or that it did not answer."""
        deadline = time.monotonic() + timeout
        said = f'no answer from {IS_ACTIVE}'
        while not abort() and time.monotonic() < deadline:
            with GATE.deferred():
                ready = self.is_active.service_is_ready()
            if ready:
                future = self.is_active.call_async(Trigger.Request())
                end = min(deadline, time.monotonic() + 2.0)
                while not future.done() and time.monotonic() < end:
                    self.spin(0.05)
                if future.done():
                    if future.result().success:
                        return ''
                    said = future.result().message
                else:
                    self.is_active.remove_pending_request(future)
            self.spin(0.2)
        return said

    def wait_graph(self, timeout, record, abort):
        """Wait until the graph is up; return what is still missing ([] when up)."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.missing(record)
            if not missing or abort() or time.monotonic() > deadline:
                return missing
            self.spin(0.2)

    def stopped(self, robot):
        """Return True once robot's explorer has said that it stopped."""
        return self.states.get(robot, '').startswith('stopped')

    def expected_observations(self, robots):
        """Return the observations the explorers of ``robots`` say they sent (None if unknown)."""
        total = 0
        for r in robots:
            m = _OBSERVATIONS.search(self.states.get(r, ''))
            if m is None:
                return None
            total += int(m.group(1))
        return total

    def settled(self, robots, since=0.0):
        """Return True when the controller's stats (received after ``since``, steady clock)
        have every observation the stopped explorers of ``robots`` say they sent, and show
        each of them stopped or lost."""
        want = self.expected_observations(robots)
        if want is None or self.stats is None or self.stats_time <= since \
                or self.stats.observations_fused < want:
            return False
        seen = {r.robot_id: r for r in self.stats.robots}
        return all(r in seen and (seen[r].finished or seen[r].lost) for r in robots)

    def wait_settled(self, timeout, robots, since=0.0):
        """Wait until settled(robots, since) (robots that died are not waited for)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.settled(robots, since):
                return True
            self.spin(0.1)
        return False

    def wait_gone(self, robots, timeout):
        """Wait until the explorers of ``robots`` have left the graph (their stop service is
        gone) or ``timeout``; return the robots still there."""
        deadline = time.monotonic() + timeout
        while True:
            with GATE.deferred():
                have = {name for name, _ in self.get_service_names_and_types()}
            there = [r for r in robots if f'/robot_{r}/stop' in have]
            if not there or time.monotonic() > deadline:
                return there
            self.spin(0.05)

    def stop_explorers(self, robots, reason, timeout, ended):
        """Ask the explorers of ``robots`` (any robot of the team, a joined one too) to stop
        for ``reason`` (their stop service, the request signed with that robot's key, which
        the team key derives); wait until ended() or ``timeout``; return the robots whose
        explorer did not answer."""
        with GATE.deferred():
            clients = {r: self.create_client(Stop, f'/robot_{r}/stop') for r in robots}
        futures = {}
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline and not ended():
                with GATE.deferred():
                    for r, client in clients.items():
                        if r not in futures and client.service_is_ready():
                            futures[r] = client.call_async(self.signing.sign(
                                Stop.Request(reason=reason, robot_id=r), r))
                self.spin(0.05)
        finally:
            with GATE.deferred():
                for client in clients.values():
                    self.destroy_client(client)
        return [r for r in robots if r not in futures or not futures[r].done()]
