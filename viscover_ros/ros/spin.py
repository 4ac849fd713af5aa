"""How a viscover process spins its nodes and stops them.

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
A node that sets ``exit_status`` (the recorder, when its disk is full) ends its process at once
with that status: it has closed its files itself.
"""

import faulthandler
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from viscover_ros.ros import rclpy_ext
from viscover_ros.ros.parameters import EXIT_CONFIG
from viscover_ros.util import procs
from viscover_ros.util.errors import ViscoverError
from viscover_ros.util.interrupts import GATE

STOP_GRACE = 8.0  # [s] after a stop request, for nodes with a ``done`` future to finish
SETTLE = 0.1  # [s] of spinning after a stop request, for what it set off (a goal's result)
DRAIN_QUIET = 0.15  # [s] a draining node (the recorder) with nothing new for this long is done
DRAIN_MAX = 5.0  # [s] at most this long draining (a recorder waits for the controller to go)
LIFELINE_GRACE = 5.0  # [s] a node whose launcher died has to close its files (SIGTERM first)
TEARDOWN_TIMEOUT = 4.0  # [s] for rclpy and DDS to tear down once the files are closed


def spin_node(factory, args=None, threads=None):
    """Init rclpy, build the node, spin until shutdown; return the exit status.

    factory: callable returning the node; threads: None for a single-threaded executor, or the
    number of threads of a multi-threaded one (rclpy_ext.make_executor). A node with a
    ``done`` future (the explorer) ends the process when it completes. A ConfigError (bad
    parameter) prints one line and exits with status 2.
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
            GATE.interrupt()  # not from inside an rclpy call (viscover_ros.util.interrupts)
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
        executor = rclpy_ext.make_executor(threads)
        for node in nodes:
            executor.add_node(node)
        finishing = [n.done for n in nodes if getattr(n, 'done', None) is not None]
        try:
            while rclpy.ok() and stop.reason is None and not exit_status(nodes) and not (
                    finishing and all(f.done() for f in finishing)):
                with GATE.deferred():
                    executor.spin_once(timeout_sec=0.1)
            if stop.reason is not None:
                _stop_gracefully(executor, nodes, finishing, stop.reason)
        finally:
            rclpy_ext.shutdown_executor(executor)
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
    return status or exit_status(nodes)


def exit_status(nodes):
    """Return the status a node asks its process to end with at once (``exit_status``: the
    recorder, once its disk is full and its bag closed), or 0."""
    return max((getattr(n, 'exit_status', 0) for n in nodes), default=0)


def _teardown_hung(status):
    """The watchdog of spin_nodes' teardown: say where it hung (every thread's stack), exit."""
    print(f'the ROS teardown did not end within {TEARDOWN_TIMEOUT:g} s (every file was '
          f'closed before it): exiting with status {status}; the stacks:', file=sys.stderr,
          flush=True)
    faulthandler.dump_traceback(all_threads=True)
    sys.stderr.flush()
    os._exit(status)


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
