"""What every viscover node shares: parameters declared from the schema, QoS, and main()."""

import sys
import threading

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from viscover_ros import procs
from viscover_ros.core import params as P
from viscover_ros.core.errors import ViscoverError

EXIT_CONFIG = 2  # a node refused its parameters
LIFELINE_GRACE = 5.0  # [s] a node whose launcher died has to close its files (SIGTERM first)

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)
STATUS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
# observations: reliable and transient local, so that a restarted controller (or one that came up
# late) receives the views it missed; it drops duplicates by (robot, step)
OBSERVATIONS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def observations_qos(depth):
    """Return the observations QoS with a history of ``depth`` messages (publisher side)."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def declare_parameters(node, section):
    """Declare every schema parameter of ``section`` (and /**); return {name: checked value}.

    Each is declared once, with a description that gives its unit and allowed range. Values are
    checked against the schema; a value of the wrong type or out of range, or a parameter the
    node does not have, raises ConfigError naming it.
    """
    values = {}
    for p in P.section_params(section):
        unit = f' [{p.unit}]' if p.unit else ''
        desc = ParameterDescriptor(description=f'{p.description}{unit}; {p.range_text()}',
                                   dynamic_typing=True)
        value = node.declare_parameter(p.name, p.default, desc).value
        values[p.name] = p.check(value)
    known = set(values) | {'use_sim_time'}
    # rclpy keeps every --params-file / -p value for this node; refuse names it does not declare
    # (a misspelt parameter would otherwise leave its default silently in force)
    overrides = getattr(node, '_parameter_overrides', {})
    unknown = sorted(set(overrides) - known)
    if unknown:
        others = [n for n in unknown if n in P.BY_NAME]
        if others:
            raise P.ConfigError(f'parameter {others[0]!r} is not a parameter of {section} '
                                f'(it belongs to {P.BY_NAME[others[0]].section})')
        raise P.ConfigError(f'unknown parameter {unknown[0]!r} for node {section}')
    P.validate(values)
    return values


def spin_node(factory, args=None, threads=None):
    """Init rclpy, build the node, spin until shutdown; return the exit status.

    factory: callable returning the node; threads: None for a single-threaded executor, or the
    number of threads of a MultiThreadedExecutor. A node with a ``done`` future (the explorer)
    ends the process when it completes. A ConfigError (bad parameter) prints one line and exits
    with status 2.
    """
    return spin_nodes([factory], args, threads)


def spin_nodes(factories, args=None, threads=None):
    """Like spin_node for several nodes in one process (a container); ends when every node
    with a ``done`` future has completed, or at shutdown."""
    procs.watch_from_env(grace=LIFELINE_GRACE)  # a node never outlives its launcher
    rclpy.init(args=args)
    nodes = []
    status = 0
    try:
        for factory in factories:
            nodes.append(factory())
        executor = (MultiThreadedExecutor(num_threads=threads) if threads
                    else SingleThreadedExecutor())
        for node in nodes:
            executor.add_node(node)
        finishing = [n.done for n in nodes if getattr(n, 'done', None) is not None]
        try:
            if finishing:
                while rclpy.ok() and not all(f.done() for f in finishing):
                    executor.spin_once(timeout_sec=0.2)
            else:
                executor.spin()
        finally:
            executor.shutdown()
    except ViscoverError as exc:
        name = getattr(factories[len(nodes)] if len(nodes) < len(factories) else factories[0],
                       '__name__', 'node')
        print(f'{name}: error: {exc}', file=sys.stderr)
        status = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status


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


class Waiter:
    """A condition to wait on with a timeout (steady clock), set from callbacks."""

    def __init__(self):
        self._cond = threading.Condition()

    def notify(self):
        """Wake every waiter to re-check its condition."""
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, predicate, timeout):
        """Return True once predicate() holds, False after ``timeout`` seconds."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout)
