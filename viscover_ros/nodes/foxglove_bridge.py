"""foxglove_bridge: the graph's topics served live to the Foxglove app (foxglove-sdk WebSocket).

  subscribes  every topic a run records (launcher.recorded_topics for the parameter robots,
              the one list the bag uses too, so a topic added there is served as well), raw
              (serialized CDR) with the recorder's QoS: transient local for the latched ones
  serves      ws://foxglove_host:foxglove_port, the Foxglove WebSocket protocol v1 (subprotocol
              foxglove.sdk.v1: foxglove-sdk's name for foxglove.websocket.v1, the same messages)

Each topic is one Foxglove channel: message encoding cdr, schema encoding ros2msg, schema the
type's definition as rosbags' typestore (ROS 2 Kilted plus viscover_interfaces, the recorder's)
writes it into the bag. Messages are forwarded as received, not decoded, with the receive time.
The protocol has no latching: the last message of each latched topic (the map, the scene points,
the voxels, the plans, ...) is kept and sent to every client that subscribes to it, so an app
that connects mid-run shows them at once. foxglove_host is 127.0.0.1 by default: only this
machine can connect.
"""

import threading

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from viscover_ros.core.errors import ConfigError
from viscover_ros.launcher import recorded_topics
from viscover_ros.nodes.common import declare_parameters, spin_node
from viscover_ros.nodes.recorder import (LATCHED_SUFFIXES, LATCHED_TOPICS, message_class,
                                         typestore)

SERVER_NAME = 'viscover'
SUBSCRIPTION_DEPTH = 100  # messages queued per topic before the oldest is dropped


def is_latched(topic):
    """Return True for topics the graph publishes transient local (re-sent to new clients)."""
    return topic in LATCHED_TOPICS or topic.endswith(LATCHED_SUFFIXES) or topic == '/tf_static'


def ros2msg_schema(store, type_name):
    """Return the ros2msg schema text of 'pkg/msg/Type' (its definition, then its dependencies,
    each after a line of '=' and 'MSG: pkg/Type', as rosbag2 and Foxglove read it)."""
    text, _ = store.generate_msgdef(type_name, ros_version=2)
    return text


class Listener:
    """foxglove-sdk's server listener (called from the server's thread)."""

    def __init__(self, bridge):
        self.bridge = bridge

    def on_subscribe(self, client, channel):
        """A client subscribed to a channel: a latched topic's last message goes to it."""
        self.bridge.resend_latched(client.id, channel.id)

    def on_unsubscribe(self, client, channel):
        """A client unsubscribed (nothing to do: the channel stays advertised)."""


class FoxgloveBridgeNode(Node):
    """Raw subscriptions forwarded to foxglove-sdk channels of a WebSocket server."""

    def __init__(self, **kwargs):
        import foxglove
        from foxglove import Channel, Schema

        super().__init__('foxglove_bridge', **kwargs)
        p = declare_parameters(self, 'foxglove_bridge')
        self.topics = recorded_topics(p['robots'])
        store = typestore()
        self.lock = threading.Lock()
        self.latest = {}  # channel id -> last message of a latched topic
        self.channels = {}
        self.counts = {}
        try:
            self.server = foxglove.start_server(name=SERVER_NAME, host=p['foxglove_host'],
                                                port=p['foxglove_port'],
                                                server_listener=Listener(self))
        except RuntimeError as exc:
            raise ConfigError(f'foxglove_port {p["foxglove_port"]}: cannot serve on '
                              f'{p["foxglove_host"]}: {exc}') from None
        for topic, type_name in self.topics:
            channel = Channel(topic, message_encoding='cdr',
                              schema=Schema(name=type_name, encoding='ros2msg',
                                            data=ros2msg_schema(store, type_name).encode()))
            latched = is_latched(topic)
            qos = QoSProfile(depth=SUBSCRIPTION_DEPTH, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            self.channels[channel.id()] = channel
            self.counts[topic] = 0
            self.create_subscription(
                message_class(type_name), topic,
                lambda data, c=channel, t=topic, keep=latched: self.forward(c, t, data, keep),
                qos, raw=True)
        self.get_logger().info(f'Foxglove: ws://{p["foxglove_host"]}:{self.server.port} '
                               f'serving {len(self.topics)} topics')

    def forward(self, channel, topic, data, keep):
        """Log one serialized message to its channel (kept for new clients when latched)."""
        data = bytes(data)
        stamp = self.get_clock().now().nanoseconds
        if keep:
            with self.lock:
                self.latest[channel.id()] = (data, stamp)
        channel.log(data, log_time=stamp)
        self.counts[topic] += 1

    def resend_latched(self, client_id, channel_id):
        """Send a new subscriber the last message of a latched topic (its own sink only)."""
        with self.lock:
            kept = self.latest.get(channel_id)
        if kept is not None:
            self.channels[channel_id].log(kept[0], log_time=kept[1], sink_id=client_id)

    def close(self):
        """Stop the WebSocket server."""
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()
            self.server = None
            self.get_logger().info('Foxglove server stopped; forwarded ' + ', '.join(
                f'{t} {n}' for t, n in self.counts.items() if n))


def main(args=None):
    """Run the foxglove_bridge node."""
    return spin_node(FoxgloveBridgeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
