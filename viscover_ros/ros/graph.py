"""The node base class and what a node asks of the ROS graph: frame prefixes, matched
subscriptions, the publishers of a topic to follow.
"""


from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node


def frame_prefix(node, configured):
    """Return the prefix of a robot's frames: ``configured``, or the node's namespace without
    its leading slash ('/robot_0' gives 'robot_0/', the root namespace gives '')."""
    if configured:
        return configured
    ns = node.get_namespace().strip('/')
    return f'{ns}/' if ns else ''


class ViscoverNode(Node):
    """rclpy's Node without the default QoS event handlers on publishers and subscriptions.

    rclpy gives every publisher and subscription two event handlers by default (a warning on
    an incompatible QoS or type), and each is a Python waitable that the executor walks at
    every wake-up, twice, one of the walks a list search (quadratic in their number): most of
    a simulated robot's waitables, and the executor's largest cost in a process of several
    robots (``benchmarks/load.py --profile``; see docs/performance.md). Handlers a caller asks
    for (``event_callbacks``) are kept; the other end of an incompatible connection (RViz,
    ros2 topic echo) still warns.

    ``node_options`` keeps the keyword arguments the node was made with (its cli_args,
    parameter_overrides, ...): rclpy_ext reads a node's parameter overrides from them when it
    may not use rclpy's private code.
    """

    def __init__(self, node_name, **kwargs):
        self.node_options = dict(kwargs)
        super().__init__(node_name, **kwargs)

    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        return super().create_publisher(
            *args, event_callbacks=event_callbacks or PublisherEventCallbacks(
                use_default_callbacks=False), **kwargs)

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        return super().create_subscription(
            *args, event_callbacks=event_callbacks or SubscriptionEventCallbacks(
                use_default_callbacks=False), **kwargs)


def matched_all(node, publisher, required_node=None):
    """Return True when ``publisher`` has matched every subscription the graph shows (>= 1).

    Discovery of a subscription and its match with this publisher are separate events; data
    published in between is lost for that subscriber (volatile QoS). required_node: a node name
    that must be among the subscribers.
    """
    subs = node.get_subscriptions_info_by_topic(publisher.topic_name)
    if not subs or (required_node and not any(i.node_name == required_node for i in subs)):
        return False
    return publisher.get_subscription_count() >= len(subs)


def publishers_to_follow(node, topic, want, refused, verb):
    """Return (type name, publishers' infos) of ``topic`` when it can be subscribed to now.

    None while it has no publisher, or when its publishers' type is not ``want`` (any single
    type when ``want`` is empty) or they disagree: then ``topic`` is added to ``refused`` and
    one error line says why (``verb``: what the node would have done, "recorded", "served").
    """
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return None
    types = {i.topic_type for i in infos}
    type_name = want or sorted(types)[0]
    if types != {type_name}:
        refused.add(topic)
        node.get_logger().error(f'{topic}: not {verb}: published as '
                                f'{", ".join(sorted(types))}, expected {type_name}')
        return None
    return type_name, infos
