"""foxglove_bridge: the graph's topics served live to the Foxglove app (foxglove-sdk WebSocket).

  subscribes  every topic a run records (ros.topics.recorded_topics for the parameter robots,
              the one list the bag uses too, so a topic added there is served as well: the
              map, the scene, the voxels, the stats, the markers, /tf and /tf_static, each
              robot's odometry, ground truth, plan, navigation and explorer state), raw
              (serialized CDR); as the recorder does, each once a publisher of it is discovered,
              with the QoS its publishers offer (transient local when they all keep a history)
  serves      ws://foxglove_host:foxglove_port, the Foxglove WebSocket protocol v1 under both
              subprotocol names: foxglove.sdk.v1 (and v1.1, foxglove-sdk's; relayed to the sdk
              server on a loopback port) and foxglove.websocket.v1 (the protocol's published
              name, Lichtblick's and older Foxglove apps'; served by foxglove-websocket), one
              front server that looks at the subprotocol offered (ros/foxglove_ws.py)
  publishes   /robot_<i>/goal_pose  geometry_msgs/PoseStamped (reliable, volatile), what a
              client of either subprotocol publishes there (capability clientPublish, cdr or
              json); the publisher is created when a client first publishes on the topic
  calls       /robot_<i>/next_goal (signed with robot i's key) and the controller's parameter
              services, for clients of either subprotocol (ros/foxglove_calls.py; the sdk's
              handlers in ros/foxglove_sdk.py)

Each topic is one Foxglove channel, advertised from the start: message encoding cdr, schema
encoding ros2msg, schema the type's definition as rosbags' typestore (ROS 2 Kilted plus
viscover_interfaces, the recorder's) writes it into the bag. Messages are forwarded as received,
not decoded, with the receive time. The protocol has no latching: the last message of each
publisher of a transient-local topic (the map, the scene points, the voxels, the plans, every
robot's /tf_static, ...) is kept and sent to every client that subscribes to it, so an app that
connects mid-run shows them at once. A robot that joins the running team (not counted in robots)
is served too: every DISCOVERY_PERIOD the graph's /robot_<i>/<name> topics of a robot topic
name (ros.topics.ROBOT_TOPICS) are matched, and a new one gets its channel, advertised to the
clients connected then, and its subscription as the initial ones. foxglove_host is 127.0.0.1
by default: only this machine can connect.
"""

import logging
import threading

from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy

from viscover_ros.ros import signing
from viscover_ros.ros.foxglove_calls import BridgeCalls
from viscover_ros.ros.foxglove_sdk import sdk_services, SdkParameters
from viscover_ros.ros.foxglove_ws import CLIENT_ENCODINGS, FrontServer, pose_stamped_from_json
from viscover_ros.ros.graph import publishers_to_follow, ViscoverNode
from viscover_ros.ros.nodes.recorder import message_class, subscription_qos
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.qos import RELIABLE
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.topics import recorded_topics, robot_topic_name, ROBOT_TOPICS
from viscover_ros.runs.typestore import service_schemas, typestore
from viscover_ros.util.errors import ConfigError

SERVER_NAME = 'viscover'
# [s] between two looks for publishers of the topics not served yet, and for the topics of
# robots that joined the team
DISCOVERY_PERIOD = 0.1
LOOPBACK = ('127.0.0.1', 'localhost', '::1')
GOAL_TYPES = ('geometry_msgs/msg/PoseStamped', 'geometry_msgs/PoseStamped')


def ros2msg_schema(store, type_name):
    """Return the ros2msg schema text of 'pkg/msg/Type' (its definition, then its dependencies,
    each after a line of '=' and 'MSG: pkg/Type', as rosbag2 and Foxglove read it)."""
    text, _ = store.generate_msgdef(type_name, ros_version=2)
    return text


def publisher_key(info):
    """Return a hashable key of the publisher of a message (rclpy's MessageInfo)."""
    gid = (info or {}).get('publisher_gid')
    if isinstance(gid, dict):
        return tuple(sorted((k, bytes(v) if isinstance(v, (list, bytes, bytearray)) else v)
                            for k, v in gid.items()))
    return gid


class Listener:
    """foxglove-sdk's server listener (called from the server's thread)."""

    def __init__(self, bridge):
        self.bridge = bridge
        self.advertised = {}  # (client id, client channel id) -> (topic, encoding)

    def on_subscribe(self, client, channel):
        """A client subscribed to a channel: a latched topic's last messages go to it."""
        self.bridge.resend_latched(client.id, channel.id)

    def on_unsubscribe(self, client, channel):
        """A client unsubscribed (nothing to do: the channel stays advertised)."""

    def on_client_advertise(self, client, channel):
        """A client's channel: kept when it may publish there (a robot's goal_pose)."""
        problem = self.bridge.publishable(channel.topic, channel.schema_name)
        if problem is None and channel.encoding not in CLIENT_ENCODINGS:
            problem = f'encoding {channel.encoding!r}'
        if problem is not None:
            self.bridge.get_logger().warning(f'Foxglove client {client.id}: cannot publish '
                                             f'{channel.topic}: {problem}')
            return
        self.advertised[(client.id, channel.id)] = (channel.topic, channel.encoding)

    def on_client_unadvertise(self, client, client_channel_id):
        """A client's channel is gone."""
        self.advertised.pop((client.id, client_channel_id), None)

    def on_get_parameters(self, client, param_names, request_id=None):
        """The controller's parameters (ros/foxglove_sdk.py)."""
        params = self.bridge.sdk_parameters
        return [] if params is None else params.get(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        """A change of the controller's parameters, validated (or refused) by it."""
        params = self.bridge.sdk_parameters
        return parameters if params is None else params.set(parameters)

    def on_message_data(self, client, client_channel_id, data):
        """A client's message on a channel it may publish on: published to ROS."""
        found = self.advertised.get((client.id, client_channel_id))
        if found is None:
            return
        try:
            self.bridge.publish_callback(found[0], found[1], bytes(data))
        except (ValueError, TypeError, KeyError) as exc:
            self.bridge.get_logger().warning(f'{found[0]}: not published: {exc}')


class FoxgloveBridgeNode(ViscoverNode):
    """Raw subscriptions forwarded to foxglove-sdk channels of a WebSocket server."""

    def __init__(self, **kwargs):
        import foxglove
        from foxglove import Channel, Schema
        from foxglove.websocket import Capability

        super().__init__('foxglove_bridge', **kwargs)
        p = declare_parameters(self, 'foxglove_bridge')
        self.topics = recorded_topics(p['robots'], p['team_mode'] == 'decentralised')
        store = typestore()
        self.lock = threading.Lock()
        self.latest = {}  # channel id -> {publisher: (data, stamp)} of a latched topic
        self.channels = {}  # channel id -> Channel
        self.by_topic = {}  # topic -> Channel
        self.counts = {}  # topic -> messages forwarded, for the topics subscribed so far
        self.last_plain = {}  # topic -> the last message of a robot's observations_sent
        self.refused = set()
        self.goal_topics = {f'/robot_{i}/goal_pose' for i in range(p['robots'])}
        self.goal_pubs = {}  # topic -> the publisher of what clients publish there
        self.calls = self.make_calls(p)
        srv_schemas = service_schemas(store, 'NextGoal')
        self.sdk_parameters = None if self.calls is None else SdkParameters(
            self.calls, lambda: self.server)
        capabilities = [Capability.ClientPublish]
        capabilities += [Capability.Services, Capability.Parameters] if self.calls else []
        # the sdk listens on loopback only, on a port the system picks: clients reach it
        # through the front server (both subprotocols on the public port)
        self.server = foxglove.start_server(
            name=SERVER_NAME, host='127.0.0.1', port=0, server_listener=Listener(self),
            capabilities=capabilities, supported_encodings=CLIENT_ENCODINGS,
            services=sdk_services(self.calls, *srv_schemas) if self.calls else None)
        schemas = []
        for topic, type_name in self.topics:
            text = ros2msg_schema(store, type_name)
            schemas.append((topic, type_name, text))
            channel = Channel(topic, message_encoding='cdr',
                              schema=Schema(name=type_name, encoding='ros2msg',
                                            data=text.encode()))
            self.channels[channel.id()] = channel
            self.by_topic[topic] = channel
        services = self.calls.services(*srv_schemas) if self.calls else []
        self.front = FrontServer(SERVER_NAME, p['foxglove_host'], p['foxglove_port'],
                                 self.server.port, schemas, self.latched_messages,
                                 self.publishable, self.publish_callback,
                                 logging.getLogger('foxglove_bridge.ws'), services=services,
                                 call=self.calls and self.calls.call, parameters=self.calls)
        try:
            self.front.start()
        except RuntimeError as exc:
            self.close()
            raise ConfigError(f'foxglove_port {p["foxglove_port"]}: cannot serve on '
                              f'{p["foxglove_host"]}: {exc}') from None
        self.types = dict(self.topics)
        self.create_timer(DISCOVERY_PERIOD, self.discovery_callback)
        self.discovery_callback()
        self.get_logger().info(f'Foxglove: ws://{p["foxglove_host"]}:{self.front.port} '
                               f'serving {len(self.topics)} topics (foxglove.sdk.v1 and '
                               f'foxglove.websocket.v1; clients may publish '
                               f'/robot_<i>/goal_pose; services: {len(services)} next_goal; '
                               f'parameters: {"the controller" if self.calls else "none"})')

    def discovery_callback(self):
        """Subscribe to every served topic that has publishers now (of the expected type); a
        robot topic of a robot that joined the team gets its channel first."""
        from foxglove import Channel, Schema

        patterns = {f'/{name}': type_name for name, type_name in ROBOT_TOPICS}
        for topic, _ in self.get_topic_names_and_types():
            type_name = patterns.get(robot_topic_name(topic))
            if type_name is None or topic in self.types:
                continue
            if getattr(self, 'joined_store', None) is None:
                self.joined_store = typestore()
            text = ros2msg_schema(self.joined_store, type_name)
            channel = Channel(topic, message_encoding='cdr',
                              schema=Schema(name=type_name, encoding='ros2msg',
                                            data=text.encode()))
            self.channels[channel.id()] = channel
            self.by_topic[topic] = channel
            self.types[topic] = type_name
            self.front.add_channel(topic, type_name, text)  # foxglove.websocket.v1 clients
            self.get_logger().info(f'{topic}: a robot that joined the team: served too')
        for topic, type_name in list(self.types.items()):
            if topic in self.counts or topic in self.refused:
                continue
            found = publishers_to_follow(self, topic, type_name, self.refused, 'served')
            if found is None:
                continue
            infos = found[1]
            qos = subscription_qos([i.qos_profile for i in infos])
            latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
            channel = self.by_topic[topic]
            self.counts[topic] = 0
            self.create_subscription(
                message_class(type_name), topic,
                lambda data, info, c=channel, t=topic, keep=latched:
                    self.forward(c, t, data, info, keep),
                qos, raw=True)

    def forward(self, channel, topic, data, info=None, keep=False):
        """Log one serialized message to its channel (kept for new clients when latched)."""
        data = bytes(data)
        stamp = self.get_clock().now().nanoseconds
        if keep:
            with self.lock:
                self.latest.setdefault(channel.id(), {})[publisher_key(info)] = (data, stamp)
        elif topic.endswith('/observations_sent'):  # what a next_goal request says it sent
            with self.lock:
                self.last_plain[topic] = data
        channel.log(data, log_time=stamp)
        if self.front is not None:
            self.front.log(topic, data, stamp)
        self.counts[topic] += 1

    def make_calls(self, p):
        """Return the BridgeCalls of the services and parameters served, or None when signing
        is on and no key_file was given (a hand-started bridge: topics only, said so)."""
        try:
            team = signing.TeamSigning.from_params(p)
        except ConfigError as exc:
            self.get_logger().warning(f'Foxglove: no services nor parameters: {exc}')
            return None
        if team.enabled and p['foxglove_host'] not in LOOPBACK:
            self.get_logger().warning(
                f'Foxglove: foxglove_host {p["foxglove_host"]} is not loopback: every client '
                'that reaches it can call next_goal signed with the keys of the robots')
        return BridgeCalls(self, team, range(p['robots']), self.last_message)

    def last_message(self, topic):
        """Return the newest message of a topic (cdr bytes) kept for the service calls (a
        latched topic's, or a robot's observations_sent), or None."""
        with self.lock:
            if topic in self.last_plain:
                return self.last_plain[topic]
        kept = self.latched_messages(topic)
        return kept[-1][0] if kept else None

    def latched_messages(self, topic):
        """Return [(data, stamp)] of a latched topic, oldest first (any thread)."""
        channel = self.by_topic.get(topic)
        with self.lock:
            kept = self.latest.get(channel.id(), {}) if channel is not None else {}
            return sorted(kept.values(), key=lambda m: m[1])

    def publishable(self, topic, schema_name):
        """Return why a client may not publish ``topic`` (None: it may)."""
        if topic not in self.goal_topics:
            return f'clients may publish only {", ".join(sorted(self.goal_topics))}'
        if schema_name not in GOAL_TYPES:
            return f'schema {schema_name!r}: a goal is a {GOAL_TYPES[0]}'
        return None

    def publish_callback(self, topic, encoding, payload):
        """Publish a client's goal (cdr bytes as they are, json built into a PoseStamped);
        diffdrive_sim rejects a goal that is not a pose, as from any publisher."""
        with self.lock:
            pub = self.goal_pubs.get(topic)
            if pub is None:
                pub = self.goal_pubs[topic] = self.create_publisher(PoseStamped, topic, RELIABLE)
        if encoding == 'cdr':
            pub.publish(payload)
        else:
            pub.publish(pose_stamped_from_json(payload, PoseStamped))
        self.get_logger().info(f'{topic}: a goal from a Foxglove client ({encoding})')

    def resend_latched(self, client_id, channel_id):
        """Send a new subscriber the last message of each publisher of a latched topic (to
        its own sink only), oldest first."""
        with self.lock:
            kept = sorted(self.latest.get(channel_id, {}).values(), key=lambda m: m[1])
        for data, stamp in kept:
            self.channels[channel_id].log(data, log_time=stamp, sink_id=client_id)

    def close(self):
        """Stop the WebSocket servers."""
        front = getattr(self, 'front', None)
        if front is not None:
            front.close()
            self.front = None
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
