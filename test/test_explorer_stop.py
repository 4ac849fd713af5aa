"""The explorer while a call waits for its answer.

Stopped then, the call was cut short by the stop: it did not time out and was not lost. Before
this was fixed the explorer logged "next_goal timed out; retrying" when a stop ended its wait,
and its request log counted the call unanswered: the load benchmark's "lost" answers included
every call a stop cut short. And it goes on showing that it lives: its heartbeat pauses only
while its next_goal requests (the controller's other sign of life) come often enough.
"""

import csv
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from ros_helpers import (Processes, domain_id, node_env, requires_ros, ros_context,
                         spin_until, wait_for)

HOLDER = textwrap.dedent('''
    import sys, threading
    from pathlib import Path
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from viscover_interfaces.srv import NextGoal, Observe
    from viscover_ros.nodes.common import NEXT_GOAL

    out = Path(sys.argv[1])
    release = threading.Event()

    def observe(request, response):
        response.success = True
        response.estimate.pose.orientation.w = 1.0
        return response

    def next_goal(request, response):
        """Answers a robot's last request (its stop) at once and holds every other."""
        if not request.stopped:
            (out / 'held').touch()
            release.wait()
        else:
            (out / 'stopped').write_text(request.stopped)
        return response

    rclpy.init()
    node = rclpy.create_node('holder')
    group = ReentrantCallbackGroup()
    node.create_service(Observe, '/robot_0/observe', observe, callback_group=group)
    node.create_service(NextGoal, '/coverage/next_goal', next_goal, qos_profile=NEXT_GOAL,
                        callback_group=group)
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        release.set()
''')


@pytest.fixture
def held(tmp_path):
    """A controller stand-in (HOLDER) that holds every next_goal request; yields (tmp_path,
    Processes of its domain) for the explorer under test, and stops them all afterwards."""
    domain = domain_id()
    holder = subprocess.Popen([sys.executable, '-c', HOLDER, str(tmp_path)],
                              env=node_env(domain), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    procs = Processes(domain, tmp_path)
    try:
        yield tmp_path, procs
    finally:
        procs.close()
        holder.send_signal(signal.SIGINT)
        try:
            holder.wait(20)
        except subprocess.TimeoutExpired:
            holder.kill()
            holder.wait()


def start_explorer(procs, *args):
    """Start robot 0's explorer, asking the stand-in's /coverage/next_goal."""
    return procs.start('viscover_ros.nodes.explorer', '-r', '__ns:=/robot_0',
                       '-p', 'robot_id:=0', *args, '-r', 'next_goal:=/coverage/next_goal')


@requires_ros
def test_a_call_cut_short_by_a_stop_is_neither_timed_out_nor_lost(held):
    tmp_path, procs = held
    requests = tmp_path / 'requests.csv'
    explorer = start_explorer(procs, '-p', f'request_log:={requests}')
    assert wait_for(lambda: (tmp_path / 'held').exists(), 60), \
        'the explorer never asked for a goal'
    explorer.send_signal(signal.SIGINT)
    explorer.wait(60)
    log = explorer.log_path.read_text()
    assert explorer.returncode == 0, log[-2000:]
    assert 'timed out' not in log, log[-2000:]
    assert (tmp_path / 'stopped').read_text().startswith('interrupted'), \
        'the controller was told why it stopped'
    with open(requests) as f:
        rows = list(csv.DictReader(f))
    assert all(r['answered'] in ('1', 'True') for r in rows), rows


@pytest.mark.parametrize('now, last, due', [(10.0, -float('inf'), True), (10.0, 9.5, False),
                                            (10.0, 9.0, True), (10.0, 8.0, True)])
def test_the_heartbeat_is_due_once_no_request_went_out_for_a_period(now, last, due):
    from viscover_ros.nodes.explorer import heartbeat_due

    assert heartbeat_due(now, last, 1.0) is due


@requires_ros
def test_an_explorer_waiting_for_its_answer_goes_on_beating(held):
    """A request that waits long is no sign of life after the first heartbeat_period: the
    heartbeat resumes (the controller would otherwise take the robot for lost)."""
    from std_msgs.msg import String

    from viscover_ros.nodes.common import LATCHED

    tmp_path, procs = held
    with ros_context(procs.domain) as (_, node, ex):
        beats = []
        node.create_subscription(String, '/robot_0/explorer_state',
                                 lambda m: beats.append(time.monotonic()), LATCHED)
        start_explorer(procs, '-p', 'heartbeat_period:=0.25')
        assert spin_until(ex, lambda: (tmp_path / 'held').exists(), 60), \
            'the explorer never asked for a goal'
        since = time.monotonic()
        # the heartbeats of 1.5 s, from one heartbeat_period after the held request on
        assert spin_until(ex, lambda: time.monotonic() - since > 2.0, 10)
    after = [t for t in beats if t > since + 0.5]
    assert len(after) >= 4, f'{len(after)} heartbeats in 1.5 s of a held request'
