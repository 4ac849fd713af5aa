"""Observations that are never lost: sent, kept until acknowledged, resent when missing.

The coverage controller acknowledges on ``<observations topic>/ack``
(viscover_interfaces/ObservationAck, one message per robot and change) what it holds for good:
every step below next_step, and the steps below received_until that are not listed as missing.
An ObservationSender keeps every Observation it published until it is acknowledged, resends at
once the ones the controller reports missing (a later step arrived, this one did not) and,
after observation_resend seconds (the wait doubling with each send, up to 8 x
observation_resend), any still unacknowledged (the last one lost, the ack lost, a restarted
controller). It keeps at most observation_window unacknowledged observations per
robot: ``send`` waits (back-pressure) for room, so memory stays bounded when the controller
falls behind. A resent copy of a step the controller already holds is dropped there as a
duplicate, and acknowledged again: nothing is fused twice.

With signing (a ros/signing.TeamSigning holding the robots' keys) each copy is signed as it
is sent, a resend afresh (the controller refuses a timestamp it has seen), and an
acknowledgement is taken only when the controller signed it with the robot's key: a forged one
could otherwise make the sender forget views the controller never got.

Used by camera_sim, observation_adapter and benchmarks/load.py's flood.
"""

import threading
import time

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from viscover_interfaces.msg import Observation, ObservationAck
from viscover_ros.ros.qos import observations_qos
from viscover_ros.ros.signing import ACK

ACK_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
RESEND_CHECK = 0.25  # [s] between two looks for observations to resend
BACKOFF_MAX = 8  # the wait before a resend doubles with each send, up to this many times


def ack_topic(observations_topic):
    """Return the acknowledgement topic of an observations topic (resolved name)."""
    return observations_topic.rstrip('/') + '/ack'


class Unacknowledged:
    """One robot's observations sent and not yet acknowledged:
    step -> [msg, last send [s, steady clock], sends]."""

    def __init__(self):
        self.sent = {}
        self.resent = 0


class ObservationSender:
    """Publish Observations on ``topic`` and keep each until the controller acknowledges it.

    node: the rclpy node; window: unacknowledged observations kept per robot (observation_window);
    resend_after: seconds before an unacknowledged observation is sent again
    (observation_resend); history: the publisher's transient-local depth (for a late or
    restarted controller); callback_group: for the ack subscription and the resend timer (a
    group other than the one of a callback that blocks in ``send``); signing: a
    ros/signing.TeamSigning (None: unsigned); on_acknowledged: callable(robot, steps) called,
    outside the sender's lock, with the steps an acknowledgement made it forget (camera_sim
    keeps its record of the unacknowledged views by it).
    """

    def __init__(self, node, topic='observations', window=16, resend_after=5.0, history=10,
                 callback_group=None, signing=None, on_acknowledged=None):
        self.node = node
        self.signing = signing
        self.on_acknowledged = on_acknowledged
        self.publish_lock = threading.Lock()  # copies signed and published in timestamp order
        self.window = int(window)
        self.resend_after = float(resend_after)  # live: observation_resend (reconfigure)
        self.pub = node.create_publisher(Observation, topic, observations_qos(history))
        self.topic = self.pub.topic_name
        self.robots = {}
        self.cond = threading.Condition()
        self.acks = 0
        node.create_subscription(ObservationAck, ack_topic(self.topic), self.ack_callback,
                                 ACK_QOS, callback_group=callback_group)
        self.timer = node.create_timer(RESEND_CHECK, self.resend_callback,
                                       callback_group=callback_group)

    # ------------------------------------------------------------------ sending

    def _robot(self, robot):
        return self.robots.setdefault(int(robot), Unacknowledged())

    def has_room(self, robot):
        """Return True when ``robot`` has fewer than window observations unacknowledged."""
        with self.cond:
            return len(self._robot(robot).sent) < self.window

    def wait_for_room(self, robot, timeout):
        """Wait (another thread handling the acks) until ``robot`` has room; True if it has."""
        with self.cond:
            return self.cond.wait_for(lambda: len(self._robot(robot).sent) < self.window,
                                      timeout)

    def reconfigure(self, changed):
        """Apply live parameter changes that name the senders (Applies.SENDERS in the schema)."""
        if 'observation_resend' in changed:
            with self.cond:
                self.resend_after = float(changed['observation_resend'])

    def send(self, msg, timeout=None):
        """Publish Observation ``msg`` and keep it until acknowledged; return True.

        With ``timeout`` (seconds), wait that long for room first (the acks must be handled by
        another executor thread meanwhile) and return False, sending nothing, when there is
        none; without, send at once (the caller checked ``has_room``, or hands over views an
        earlier sender had sent and not seen acknowledged: a restarted camera's).
        """
        robot = int(msg.robot_id)
        if timeout is not None and not self.wait_for_room(robot, timeout):
            return False
        with self.cond:
            self._robot(robot).sent[int(msg.step)] = [msg, time.monotonic(), 1]
        self._publish(msg)
        return True

    def _publish(self, msg):
        """Sign (afresh) and publish one copy of Observation ``msg``."""
        with self.publish_lock:
            if self.signing is not None:
                self.signing.sign(msg, msg.robot_id)
            self.pub.publish(msg)

    def pending(self, robot=None):
        """Return how many observations (of ``robot``, or of all) are unacknowledged."""
        with self.cond:
            if robot is not None:
                return len(self._robot(robot).sent)
            return sum(len(u.sent) for u in self.robots.values())

    def resent(self):
        """Return how many observations were sent again."""
        with self.cond:
            return sum(u.resent for u in self.robots.values())

    # ------------------------------------------------------------------ acknowledgements

    def ack_callback(self, ack):
        """Forget what the controller holds; resend at once what it reports missing. An
        acknowledgement the controller did not sign with the robot's key is ignored."""
        if self.signing is not None and int(ack.robot_id) in self.robots and \
                self.signing.check(ack, ACK, ack.robot_id) is not None:
            self.node.get_logger().warning(f'observation ack of robot {ack.robot_id} not '
                                           f'signed by the controller: ignored',
                                           throttle_duration_sec=5.0)
            return
        again = []
        with self.cond:
            u = self.robots.get(int(ack.robot_id))
            if u is None:
                return
            self.acks += 1
            missing = {int(s) for s in ack.missing}
            held = [s for s in u.sent if s < ack.next_step
                    or (s < ack.received_until and s not in missing)]
            for s in held:
                del u.sent[s]
            now = time.monotonic()
            for s in sorted(missing):
                entry = u.sent.get(s)
                # a step just (re)sent may still be on its way: not again within a moment
                if entry is not None and now - entry[1] >= min(self.resend_after, 0.2):
                    entry[1] = now
                    entry[2] += 1
                    u.resent += 1
                    again.append(entry[0])
            if held:
                self.cond.notify_all()
        for msg in again:
            self._publish(msg)
        if held and self.on_acknowledged is not None:
            self.on_acknowledged(int(ack.robot_id), held)

    def resend_callback(self):
        """Send again what has been unacknowledged for resend_after seconds, doubling the wait
        with each send (a controller that falls behind is not flooded with copies)."""
        now = time.monotonic()
        again = []
        with self.cond:
            for u in self.robots.values():
                for entry in u.sent.values():
                    if now - entry[1] >= self.resend_after * min(2 ** (entry[2] - 1),
                                                                 BACKOFF_MAX):
                        entry[1] = now
                        entry[2] += 1
                        u.resent += 1
                        again.append(entry[0])
        for msg in again:
            self._publish(msg)
