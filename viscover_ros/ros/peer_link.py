"""A decentralised robot's coverage node and its peers: core.peers.PeerAgent on two topics.

The node (coverage_controller with team_mode decentralised, one per robot) fuses its own
robot's views and tells its peers through the link: every view, every change of its goal
(coordinated_plus), and the syncs that answer a peer's summary, each a PeerMessage on
``peers/out`` (relative: /robot_<i>/peers/out in the robot's namespace). What its peers say
arrives on ``peers/in``: radio_sim carries it between simulated robots by their true positions
(core.radio), the network between real ones (remap both names to one topic, /peers). A message
not signed by its sender's key is dropped and counted (stream ``peer``); one that does not
decode is dropped with a warning; neither stops the node.

Every HEARTBEAT seconds the node also broadcasts its summary alone (kind ``summary``): robots
that come into range while neither takes a view (one stopped, say), or whose last message was
lost (or sent before the radio had matched them), still find out what each lacks.
"""

import struct

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from viscover_interfaces.msg import PeerMessage
from viscover_ros.core.peers import Message, MESSAGE_HEADER

PEER = 'peer'  # the signing stream of peer traffic
HEARTBEAT = 2.0  # [s] between two summaries a node broadcasts by itself
BROADCAST = -1  # PeerMessage.receiver of a message for every peer that hears it
_LENGTH = struct.Struct('<I')
# a lossy radio: best effort (a lost message is not resent by DDS; the exchange asks again),
# volatile (a robot that comes into range gets what it lacks by a sync, not a replay), and a
# deep history so that a burst of syncs is not cut short by the queue itself
PEERS = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)


_DESCRIBED = {}  # (scene, camera and grid parameters) -> {(robot, step): Observation}
# the parameters a view's description depends on besides the scene (core.descriptor)
DESCRIPTION_PARAMS = ('fov_deg', 'delta_min', 'delta_max', 'camera_height', 'occlusion',
                      'occlusion_min_points', 'voxel_size')


def shared_descriptions(params):
    """Return the cache of peers' views already described that the decentralised nodes of
    one process (a container's robots) share, for the scene, camera and grid of ``params``:
    each peer view is described once per process instead of once per robot's node (a
    description is a function of the view and those parameters alone, as the headless team
    shares it)."""
    key = (str(params['scene']),) + tuple(repr(params.get(name)) for name in DESCRIPTION_PARAMS)
    return _DESCRIBED.setdefault(key, {})


def to_msg(message, receiver=BROADCAST):
    """Return the PeerMessage of a core.peers.Message (for ``receiver``, or every peer)."""
    msg = PeerMessage()
    msg.sender = int(message.sender)
    msg.receiver = int(receiver)
    msg.kind = message.kind
    msg.views = b''.join(_LENGTH.pack(len(v)) + v for v in message.views)
    msg.summary = bytes(message.summary)
    msg.intent = bytes(message.intent)
    return msg


def from_msg(msg):
    """Return the core.peers.Message of a PeerMessage; ValueError when its views are cut."""
    data = bytes(msg.views)
    views, at = [], 0
    while at < len(data):
        if at + _LENGTH.size > len(data):
            raise ValueError(f'peer message of robot {msg.sender}: a view length is cut')
        (n,) = _LENGTH.unpack_from(data, at)
        at += _LENGTH.size
        if at + n > len(data):
            raise ValueError(f'peer message of robot {msg.sender}: a view of {n} bytes has '
                             f'{len(data) - at}')
        views.append(data[at:at + n])
        at += n
    return Message(msg.kind, int(msg.sender), tuple(views), bytes(msg.summary),
                   bytes(msg.intent))


def message_size(msg):
    """Return the bytes a PeerMessage puts on the radio: its payload (the views with their
    lengths) and core.peers' header."""
    return len(msg.views) + len(msg.summary) + len(msg.intent) + MESSAGE_HEADER


class PeerLink:
    """The peers topics of one robot's coverage node. node: the node (its ``lock``,
    ``signing``, ``wall``, logger); agent: its core.peers.PeerAgent; on_change: called after a
    peer's message changed the map (the node republishes its voxels)."""

    def __init__(self, node, agent, on_change, callback_group=None):
        self.node = node
        self.agent = agent
        self.on_change = on_change
        self.pub = node.create_publisher(PeerMessage, 'peers/out', PEERS)
        self.sub = node.create_subscription(PeerMessage, 'peers/in', self.peers_callback, PEERS,
                                            callback_group=callback_group)
        self.refused = 0  # messages that did not decode
        self.timer = node.create_timer(HEARTBEAT, self.heartbeat_callback,
                                       callback_group=callback_group)

    def heartbeat_callback(self):
        """Broadcast the summary of what this robot holds (once it holds anything)."""
        with self.node.lock:
            if self.agent.hold:
                self.send(Message('summary', self.agent.robot, (), self.agent.summary()))

    def send(self, message, receiver=BROADCAST):
        """Sign and publish a core.peers.Message (None: nothing to send)."""
        if message is None:
            return
        msg = to_msg(message, receiver)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.node.signing.sign(msg, self.agent.robot)
        self.agent.sent(message)
        self.pub.publish(msg)

    def own_view(self, view, obs):
        """Fuse the robot's own view (core.peer_codec.PeerView, described as ``obs``) and
        broadcast it. Called under the node's lock."""
        _, message = self.agent.own_view(view, obs)
        self.send(message)

    def goal_changed(self):
        """Broadcast the robot's goal as it is now (coordinated_plus). Under the node's lock."""
        self.send(self.agent.intent_message(self.node.wall()))

    def peers_callback(self, msg):
        """A peer's message: checked, taken, and answered with a sync when the peer lacks
        views this robot holds (or holds views it lacks)."""
        me = self.agent.robot
        if int(msg.sender) == me or int(msg.receiver) not in (BROADCAST, me):
            return  # its own, echoed by a shared topic, or another robot's sync
        why = self.node.signing.check(msg, PEER, int(msg.sender))
        if why is not None:
            return self.node.warn_untrusted('peer message', int(msg.sender), why)
        try:
            message = from_msg(msg)
            with self.node.lock:
                reply = self.agent.receive(message, self.node.wall())
                self.send(reply, int(msg.sender))
        except (ValueError, KeyError, IndexError) as exc:
            self.refused += 1
            self.node.get_logger().warning(f'peer message of robot {msg.sender} dropped: '
                                           f'{exc}', throttle_duration_sec=5.0)
            return
        self.on_change()
