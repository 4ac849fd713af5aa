"""Ctrl-C never reaches rclpy's C++ code as an exception (viscover_ros.util.interrupts).

Seen in CI: a launcher Ctrl-C'd while rclpy converted a ``/coverage/stats`` message crashed
with ``RuntimeError: Unable to convert call argument '0' to Python object`` and exit 1, not its
orderly stop and exit 130. The ROS tests here make the signal arrive exactly there, every
time: the nested message's ``__init__`` (which rclpy's C++ calls while it converts a taken
message) sends it.
"""

import subprocess
import sys
import textwrap
import threading

import pytest

from ros_helpers import domain_id, node_env, requires_ros
from viscover_ros.util.interrupts import Gate


def test_an_interrupt_outside_a_deferred_block_is_raised_at_once():
    with pytest.raises(KeyboardInterrupt):
        Gate().interrupt()


def test_an_interrupt_inside_is_held_until_the_outermost_block_ends():
    gate = Gate()
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with gate.deferred():
            with gate.deferred():
                gate.interrupt()
                reached.append('inner')
            reached.append('outer')  # the inner block's end does not raise it
    assert reached == ['inner', 'outer']
    assert not gate.pending
    with gate.deferred():  # one interrupt is raised once
        pass


def test_other_threads_do_not_defer():
    """Signal handlers run in the main thread only: another thread's blocks do not count."""
    gate = Gate()
    seen = []

    def work():
        with gate.deferred():
            seen.append(gate._depth)

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert seen == [0]


SCRIPT = textwrap.dedent('''
    import os, signal, sys, time
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from viscover_interfaces.msg import CoverageStats, RobotStats

    MODE = sys.argv[1]
    STATS = CoverageStats(robots=[RobotStats(robot_id=i) for i in range(3)])
    _init = RobotStats.__init__

    calls = []

    def init(self, *args, **kwargs):  # runs inside rclpy's C++ while it converts a taken message
        _init(self, *args, **kwargs)
        calls.append(1)
        os.kill(os.getpid(), signal.SIGINT)

    if MODE == 'node':
        from viscover_ros.ros import graph, spin

        class Loop(graph.ViscoverNode):
            """Takes its own stats: every message taken carries a Ctrl-C."""
            def __init__(self):
                super().__init__('loop')
                self.pub = self.create_publisher(CoverageStats, 'stats', 10)
                self.create_subscription(CoverageStats, 'stats', lambda m: None, 10)
                self.create_timer(0.01, lambda: self.pub.publish(STATS))
                RobotStats.__init__ = init

        status = spin.spin_nodes([Loop])
        print('exit', status, flush=True)
        sys.exit(status)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    if MODE == 'watcher':  # what the launcher runs
        from viscover_ros.launch.graph import GraphWatcher
        from viscover_ros.util.interrupts import GATE
        signal.signal(signal.SIGINT, GATE.handler)
        node = GraphWatcher(1)
        spin = node.spin
    else:  # plain rclpy, Python's own SIGINT handler: the control
        # set it: a job started in the background by a non-interactive shell (a suite run as
        # `.ci/run &`) inherits SIGINT ignored, and Python then installs no handler of its own
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # nor blocked
        node = rclpy.create_node('plain')
        node.create_subscription(CoverageStats, '/coverage/stats', lambda m: None, 10)
        spin = lambda seconds: rclpy.spin_once(node, timeout_sec=seconds)
    pub = node.create_publisher(CoverageStats, '/coverage/stats', 10)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        spin(0.05)  # matched before any Ctrl-C is armed (a suite once saw 30 s without a match)
    if pub.get_subscription_count() == 0:
        print('DDS did not match the subscription', flush=True)
        sys.exit(0)
    RobotStats.__init__ = init
    deadline = time.monotonic() + 30
    try:
        while time.monotonic() < deadline:
            pub.publish(STATS)
            spin(0.1)
        # what a suite saw twice (never alone): say what happened, for the rerun's record
        print(f'no message taken: {len(calls)} conversions, SIGINT pending '
              f'{signal.SIGINT in signal.sigpending()}, handler {signal.getsignal(signal.SIGINT)}',
              flush=True)
    except KeyboardInterrupt:
        print('KeyboardInterrupt', flush=True)
    except Exception as exc:
        print(type(exc).__name__, exc, flush=True)
''')


def _run(mode, tmp_path):
    proc = subprocess.run([sys.executable, '-c', SCRIPT, mode], env=node_env(domain_id()),
                          cwd=tmp_path, capture_output=True, text=True, timeout=90)
    return proc.returncode, proc.stdout.strip().splitlines(), proc.stderr


# twice in a full suite (never alone, nor in a suite of the ROS tests) the control below
# printed "no message taken": 30 s of its own messages without one Ctrl-C raised; the script
# now waits for its subscription's match, sets Python's SIGINT handler and unblocks SIGINT,
# and says what happened if it happens again; that case, and an unmatched DDS, run again once
RERUN_UNMATCHED = pytest.mark.flaky(reruns=1, only_rerun=['DDS did not match',
                                                          'no message taken'])


@RERUN_UNMATCHED
@requires_ros
def test_the_control_plain_rclpy_turns_that_ctrl_c_into_a_runtime_error(tmp_path):
    """The hazard is real: without the gate, this Ctrl-C comes out of rclpy as RuntimeError
    (if rclpy ever stops doing that, the tests below no longer test anything)."""
    status, out, err = _run('plain', tmp_path)
    assert out and out[-1].startswith('RuntimeError'), (out, err[-2000:])


@RERUN_UNMATCHED
@requires_ros
def test_the_launchers_watcher_gets_that_ctrl_c_as_keyboard_interrupt(tmp_path):
    status, out, err = _run('watcher', tmp_path)
    assert out == ['KeyboardInterrupt'], (out, err[-2000:])


@requires_ros
def test_a_node_stopped_twice_inside_rclpy_ends_cleanly(tmp_path):
    """A node's first stop signal asks for an orderly stop, the second stops it at once: both
    arrive while rclpy converts a message, and the node ends with status 0, no traceback."""
    status, out, err = _run('node', tmp_path)
    assert status == 0 and out == ['exit 0'], (status, out, err[-2000:])
    assert 'Traceback' not in err, err[-2000:]
