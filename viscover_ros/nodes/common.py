"""What every viscover node shares: parameters declared from the schema, QoS, and main().

Parameters: each node declares its own (its section of the schema and the shared ones) with a
descriptor that gives the description, unit, range (floating_point_range / integer_range) and
read_only for those that cannot change in a running node. Values from the params file or the
command line are checked against the schema at start (a bad one stops the node with one line,
exit 2); the parameters of the other nodes, which the one flat params file carries too, are
ignored, and a name the schema does not have is refused. Live changes through the parameter
services are checked the same way (type, range, choices, cross-parameter rules, and what the
node itself can apply) and refused with the reason, or applied through the node's
``apply_parameters(changed)``.

Stopping: SIGINT or SIGTERM asks every node to stop (``request_stop(reason)``), waits a moment
for the nodes that must finish something (an explorer cancels its goal and says why it
stopped), lets the nodes that take in what others publish drain (``activity()`` settles, and
``holding()`` says whether to wait longer: the recorder waits for the controller to leave),
lets every node close (the controller writes its final metrics and publishes its final stats,
the recorder closes its bag), then shuts down. A second signal stops at once. A launcher that
dies without stopping its children closes their lifeline pipe (procs.py): the node then asks
itself to stop (as a first signal would; PR_SET_PDEATHSIG's SIGTERM comes at the same moment and
counts as the same request), and exits LIFELINE_GRACE seconds later at most. Signals during the
final close are ignored: they would cut a bag's or the final metrics' writing short. Once every
file is closed, a ROS teardown (a node's ``teardown()`` of its action servers and clients,
destroying the nodes, rclpy's shutdown) that has not ended after
TEARDOWN_TIMEOUT seconds writes every thread's stack to the log and exits with the node's status;
SIGUSR1 writes the stacks at any time (the launcher sends it before it kills a hung node).
"""

import faulthandler
import math
import os
import signal
import sys
import threading
import time
import warnings

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions

from viscover_ros import procs
from viscover_ros.interrupts import GATE
from viscover_ros.core import params as P
from viscover_ros.core.errors import ConfigError, ViscoverError
from viscover_ros.nodes.executor import LeanExecutor

EXIT_CONFIG = 2  # a node refused its parameters
STOP_GRACE = 8.0  # [s] after a stop request, for nodes with a ``done`` future to finish
SETTLE = 0.1  # [s] of spinning after a stop request, for what it set off (a goal's result)
DRAIN_QUIET = 0.15  # [s] a draining node (the recorder) with nothing new for this long is done
DRAIN_MAX = 5.0  # [s] at most this long draining (a recorder waits for the controller to go)
INT64_MIN, INT64_MAX = -2**63, 2**63 - 1
LIFELINE_GRACE = 5.0  # [s] a node whose launcher died has to close its files (SIGTERM first)
TEARDOWN_TIMEOUT = 4.0  # [s] for rclpy and DDS to tear down once the files are closed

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
# next_goal, both ends: what DDS keeps until the one executor thread takes it. The controller's
# requests: the default (10) lost requests of teams above 10 robots while one fusion ran. The
# explorers' responses: every explorer's client reads the controller's one reply topic, so the
# answers to the whole team pass through it, and the default dropped a busy process's own
# answer behind the others' (8.7 % of the calls of 64 robots lost, each retried after
# request_timeout)
NEXT_GOAL = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)


# tf2's QoS: /tf as the dynamic broadcaster (reliable, volatile, depth 100), /tf_static as the
# static one (reliable, transient local, depth 1: late subscribers get the mounting at once)
TF = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE)
TF_STATIC = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# subscribers of /tf_static must keep one message per publisher (one per robot)
TF_STATIC_SUB = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def observations_qos(depth):
    """Return the observations QoS with a history of ``depth`` messages (publisher side)."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def descriptor(p):
    """Return the ParameterDescriptor of schema parameter ``p``: description with unit and
    range, the range machine-readable, read_only unless it may change in a running node."""
    unit = f' [{p.unit}]' if p.unit else ''
    desc = ParameterDescriptor(description=f'{p.description}{unit}; {p.range_text()}',
                               read_only=not p.live)
    if p.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(p.choices)
    elif p.lo is not None or p.hi is not None:
        # ROS ranges are closed; an open end (fov_deg's 0 and 180) is refused by the schema
        # check in the on-set callback, and said so here
        if p.lo_open or p.hi_open:
            desc.additional_constraints = f'range {p.range_text()} (open ends excluded)'
        if p.kind is float:
            desc.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if p.lo is None else float(p.lo),
                to_value=math.inf if p.hi is None else float(p.hi), step=0.0)]
        elif p.kind is int:
            desc.integer_range = [IntegerRange(
                from_value=INT64_MIN if p.lo is None else int(p.lo),
                to_value=INT64_MAX if p.hi is None else int(p.hi), step=1)]
    return desc


class LiveParameters:
    """A node's schema parameters: declared, checked at start, kept true on live changes.

    ``values`` is the dict of current values the node reads. ``check(changed, merged)`` (the
    node's, optional) raises ConfigError for a change the node cannot apply now; ``apply(changed)``
    applies an accepted change.
    """

    def __init__(self, node, section, check=None, apply=None):
        self.node = node
        self.section = section
        self.params = {p.name: p for p in P.section_params(section)}
        self.check = check
        self.apply = apply
        self.lock = threading.Lock()
        builtin = set(node._parameters)  # use_sim_time, start_type_description_service, ...
        # rclpy keeps every --params-file / -p value for this node (the flat /** file gives it
        # every node's parameters): check ours, ignore the other nodes', refuse unknown names
        # (a misspelt parameter would otherwise leave its default silently in force)
        overrides = dict(getattr(node, '_parameter_overrides', {}))
        unknown = sorted(n for n in overrides if n not in P.BY_NAME and n not in builtin
                         and not n.startswith('qos_overrides.'))
        if unknown:
            raise ConfigError(f'unknown parameter {unknown[0]!r} for node {section}')
        self.values = {}
        for name, p in self.params.items():
            value = p.check(overrides[name].value) if name in overrides else p.default
            node.declare_parameter(name, value, descriptor(p), ignore_override=True)
            self.values[name] = value
        P.validate(self.values)
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)

    def _coerce(self, parameters):
        """Turn an integer given for a float parameter into a float (``ros2 param set x 10``)."""
        out = []
        for param in parameters:
            p = self.params.get(param.name)
            if p is not None and p.kind is float and param.type_ == Parameter.Type.INTEGER:
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            out.append(param)
        return out

    def _validate(self, parameters):
        """Refuse, with the reason, a change the schema or the node does not allow."""
        changed = {}
        try:
            for param in parameters:
                p = self.params.get(param.name)
                if p is None:
                    continue
                if not p.live:
                    raise ConfigError(f'parameter {p.name} cannot change in a running node')
                changed[p.name] = p.check(param.value)
            with self.lock:
                merged = {**self.values, **changed}
            P.validate(merged)
            if self.check is not None and changed:
                self.check(changed, merged)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _applied(self, parameters):
        changed = {param.name: self.params[param.name].check(param.value)
                   for param in parameters if param.name in self.params}
        if not changed:
            return
        with self.lock:
            self.values.update(changed)
        self.node.get_logger().info('parameters changed: ' + ', '.join(
            f'{k}={v!r}' for k, v in changed.items()))
        if self.apply is not None:
            try:
                self.apply(changed)
            except Exception as exc:  # a running node never dies on a parameter change
                self.node.get_logger().error(f'applying {sorted(changed)} failed: {exc!r}')


def declare_parameters(node, section, check=None, apply=None):
    """Declare the schema parameters of ``section`` (and /**); return {name: value}, kept
    current on live changes (see LiveParameters). A value of the wrong type or out of range,
    or a name the schema does not have, raises ConfigError naming it."""
    node.live_parameters = LiveParameters(node, section, check, apply)
    return node.live_parameters.values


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
    every wake-up, twice, one of the walks a list search (quadratic in their number): 16 of the
    22 waitables of a simulated robot, the executor's largest cost in a process of 8 robots
    (benchmarks/load.py --profile). Handlers a caller asks for (``event_callbacks``) are kept;
    the other end of an incompatible connection (RViz, ros2 topic echo) still warns.
    """

    def create_publisher(self, *args, event_callbacks=None, **kwargs):
        return super().create_publisher(
            *args, event_callbacks=event_callbacks or PublisherEventCallbacks(
                use_default_callbacks=False), **kwargs)

    def create_subscription(self, *args, event_callbacks=None, **kwargs):
        return super().create_subscription(
            *args, event_callbacks=event_callbacks or SubscriptionEventCallbacks(
                use_default_callbacks=False), **kwargs)


class _Deferring:
    """An executor whose services marked ``deferred`` are answered later.

    rclpy answers a service with what its callback returns, so a callback that must wait (a
    next_goal request for an observation still on its way) has to be a coroutine; but rclpy's
    executor resumes every waiting coroutine at every turn of its loop, never sleeping while one
    waits: a busy loop that took 57 % of the controller's CPU with 64 robots waiting. The
    callback of a service whose ``deferred`` attribute is True is called with (request, header)
    instead, returns nothing, and answers when it can with ``service.send_response(response,
    header)``; nothing is left in the executor meanwhile.
    """

    def _take_service(self, srv):
        if not getattr(srv, 'deferred', False):
            return super()._take_service(srv)
        try:
            with srv.handle:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
        except InvalidHandle:  # destroyed meanwhile: nothing to answer
            return None

        async def _execute():
            if header is not None:
                srv.callback(request, header)
        return _execute


class DeferringExecutor(_Deferring, LeanExecutor):
    """LeanExecutor (rclpy's SingleThreadedExecutor, cheaper per wake-up) with deferred
    services (see _Deferring)."""


class DeferringMultiThreadedExecutor(_Deferring, MultiThreadedExecutor):
    """MultiThreadedExecutor with deferred services (see _Deferring)."""


def spin_node(factory, args=None, threads=None):
    """Init rclpy, build the node, spin until shutdown; return the exit status.

    factory: callable returning the node; threads: None for a single-threaded executor, or the
    number of threads of a MultiThreadedExecutor. A node with a ``done`` future (the explorer)
    ends the process when it completes. A ConfigError (bad parameter) prints one line and exits
    with status 2.
    """
    return spin_nodes([factory], args, threads)


class StopSignal:
    """SIGINT and SIGTERM as a stop request (the first) or an immediate stop (the second)."""

    def __init__(self):
        self.reason = None
        self.closing = False  # the nodes are closing their files: nothing cuts that short
        self._old = {}
        self._lock = threading.Lock()

    def request(self, reason):
        """Ask for a stop (from any thread); a stop already asked for is left as it is."""
        with self._lock:
            if self.reason is None:
                self.reason = reason

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)

    def restore(self):
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def _handler(self, signum, frame):
        if self.closing:
            return  # closing a bag or writing the final metrics takes moments: let it finish
        if self.reason is not None:
            GATE.interrupt()  # not from inside an rclpy call (viscover_ros.interrupts)
            return
        self.request(f'interrupted ({signal.Signals(signum).name})')


def spin_nodes(factories, args=None, threads=None):
    """Like spin_node for several nodes in one process (a container); ends when every node
    with a ``done`` future has completed, or at a stop signal (see the module docstring)."""
    stop = StopSignal()
    # SIGUSR1 writes every thread's Python stack to stderr (the node's log), even from inside a
    # C call that never returns: the launcher asks for it before it SIGKILLs a node that
    # ignored SIGINT and SIGTERM, so the log says where it hung
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # a node never outlives its launcher: the lifeline's end is a stop request (not a second
    # SIGTERM beside PR_SET_PDEATHSIG's, which would cut the stop short)
    procs.watch_from_env(grace=LIFELINE_GRACE,
                         stop=lambda: stop.request('interrupted (launcher gone)'))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    if threading.current_thread() is threading.main_thread():
        stop.install()
    nodes = []
    status = 0
    try:
        for factory in factories:
            nodes.append(factory())
        executor = (DeferringMultiThreadedExecutor(num_threads=threads) if threads
                    else DeferringExecutor())
        for node in nodes:
            executor.add_node(node)
        finishing = [n.done for n in nodes if getattr(n, 'done', None) is not None]
        try:
            while rclpy.ok() and stop.reason is None and not (
                    finishing and all(f.done() for f in finishing)):
                with GATE.deferred():
                    executor.spin_once(timeout_sec=0.1)
            if stop.reason is not None:
                _stop_gracefully(executor, nodes, finishing, stop.reason)
        finally:
            _shutdown(executor)
    except ViscoverError as exc:
        name = getattr(factories[len(nodes)] if len(nodes) < len(factories) else factories[0],
                       '__name__', 'node')
        print(f'{name}: error: {exc}', file=sys.stderr)
        status = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stop.closing = True
        for node in nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                try:
                    close()
                except Exception as exc:  # close the others all the same
                    print(f'{node.get_name()}: error while closing: {exc!r}', file=sys.stderr)
        # the files are closed: nothing is left to lose, and a DDS teardown that hangs (seen once
        # in CI: a simulator that ignored SIGINT and SIGTERM until SIGKILLed) must not keep
        # the process, or turn a finished run into a crashed one
        watchdog = threading.Timer(TEARDOWN_TIMEOUT, _teardown_hung, args=(status,))
        watchdog.daemon = True
        watchdog.start()
        try:
            for node in nodes:
                teardown = getattr(node, 'teardown', None)  # its action servers and clients
                if teardown is not None:
                    teardown()
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            watchdog.cancel()
        stop.restore()
    return status


def _teardown_hung(status):
    """The watchdog of spin_nodes' teardown: say where it hung (every thread's stack), exit."""
    print(f'the ROS teardown did not end within {TEARDOWN_TIMEOUT:g} s (every file was '
          f'closed before it): exiting with status {status}; the stacks:', file=sys.stderr,
          flush=True)
    faulthandler.dump_traceback(all_threads=True)
    sys.stderr.flush()
    os._exit(status)


def _shutdown(executor):
    """Shut the executor down once the callbacks it has handed to its threads are done.

    rclpy 9.1.2's Executor.shutdown() sets its shut-down flag before it tests it, so it never
    waits for the work a MultiThreadedExecutor has queued in its thread pool; a queued callback
    that runs after the executor's guard condition is destroyed raises in its thread
    ("exception never retrieved"). Draining the pool first avoids that.
    """
    pool = getattr(executor, '_executor', None)
    if pool is not None:
        for node in executor.get_nodes():
            for timer in list(node.timers):
                timer.cancel()
        pool.shutdown(wait=True)
    executor.shutdown()


def _stop_gracefully(executor, nodes, finishing, reason):
    """Ask every node to stop for ``reason``; spin while they finish and drain."""
    for node in nodes:
        request = getattr(node, 'request_stop', None)
        if request is not None:
            request(reason)
    deadline = time.monotonic() + STOP_GRACE
    settle = time.monotonic() + SETTLE
    while rclpy.ok() and (time.monotonic() < settle or finishing and not all(
            f.done() for f in finishing) and time.monotonic() < deadline):
        with GATE.deferred():
            executor.spin_once(timeout_sec=0.05)
    # nodes that record what others publish take what has already arrived before closing
    drains = [n for n in nodes if getattr(n, 'activity', None) is not None]
    if not drains:
        return
    deadline = time.monotonic() + DRAIN_MAX
    last, since = None, time.monotonic()
    while time.monotonic() < deadline and rclpy.ok():
        with GATE.deferred():
            executor.spin_once(timeout_sec=0.05)
        now_activity = tuple(n.activity() for n in drains)
        if now_activity != last:
            last, since = now_activity, time.monotonic()
        elif time.monotonic() - since > DRAIN_QUIET and not any(
                getattr(n, 'holding', lambda: False)() for n in drains):
            return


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


class TfListener:
    """/tf and /tf_static into a core TransformTree, as tf2's TransformListener fills a buffer.

    tree: the TransformTree (read it with ``lock`` held); on_update: called after each message.
    A message with a non-finite transform or a non-unit quaternion is ignored with a warning.
    """

    def __init__(self, node, callback_group=None, on_update=None):
        from tf2_msgs.msg import TFMessage

        from viscover_ros import convert
        from viscover_ros.core.transforms import TransformTree

        self.node = node
        self.tree = TransformTree()
        self.lock = threading.Lock()
        self.on_update = on_update
        self._edges = convert.transform_edges
        self._error = convert.MessageError
        node.create_subscription(TFMessage, '/tf', lambda m: self._callback(m, False), TF,
                                 callback_group=callback_group)
        node.create_subscription(TFMessage, '/tf_static', lambda m: self._callback(m, True),
                                 TF_STATIC_SUB, callback_group=callback_group)

    def _callback(self, msg, static):
        try:
            edges = self._edges(msg)
        except self._error as exc:
            self.node.get_logger().warning(f'/tf ignored: {exc}', throttle_duration_sec=5.0)
            return
        with self.lock:
            for parent, child, stamp, t in edges:
                self.tree.set(parent, child, stamp, t, static)
        if self.on_update is not None:
            self.on_update()


class Answers:
    """Sends a deferred service's answers, again when DDS could not deliver one yet.

    The answer to the first call of a client that has just discovered the service can find the
    service's answer writer not yet matched to the client's answer reader: rmw_fastrtps waits
    100 ms for the match, then drops the answer with a RuntimeWarning ("failed to send response
    (timeout)"). A controller that answers within milliseconds of its start met that in a full
    test suite (test_ros_controller: "no answer" after 20 s), and a client that does not retry
    would wait for ever. Such an answer is sent again every ``period`` seconds, at most
    ``attempts`` times (each attempt may block the caller up to rmw's 100 ms).
    """

    def __init__(self, node, period=0.25, attempts=8):
        self.node = node
        self.period = period
        self.attempts = attempts
        self.lock = threading.Lock()
        self.queue = []  # [service, response, header, attempts left]
        self.timer = None
        self.resent = 0  # answers that needed more than one send (tests read it)

    def send(self, service, response, header):
        """Send ``response`` to the call ``header`` of ``service``; True if it went out now."""
        if self._send_once(service, response, header):
            return True
        with self.lock:
            self.queue.append([service, response, header, self.attempts])
            if self.timer is None:
                self.timer = self.node.create_timer(self.period, self._retry)
        return False

    @staticmethod
    def _send_once(service, response, header):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            service.send_response(response, header)
        return not any('failed to send response' in str(w.message) for w in caught)

    def _retry(self):
        with self.lock:
            queue, self.queue = self.queue, []
        keep = []
        for item in queue:
            service, response, header, left = item
            try:
                sent = self._send_once(service, response, header)
            except Exception as exc:  # noqa: BLE001 the service went away: nothing to answer
                self.node.get_logger().warning(f'answer not sent again: {exc!r}')
                continue
            if sent:
                self.resent += 1
            elif left > 1:
                keep.append([service, response, header, left - 1])
            else:
                self.node.get_logger().warning(
                    f'{service.srv_name}: an answer could not be delivered ({self.attempts} '
                    f'attempts): the client is gone or never matched')
        with self.lock:
            self.queue = keep + self.queue
            if not self.queue and self.timer is not None:
                self.timer.cancel()
                self.node.destroy_timer(self.timer)
                self.timer = None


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
