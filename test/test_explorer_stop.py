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

from ros_helpers import (
    domain_id,
    node_env,
    Processes,
    requires_ros,
    ros_context,
    spin_until,
    wait_for,
)

HOLDER = textwrap.dedent('''
    import sys, threading
    from pathlib import Path
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from viscover_interfaces.srv import NextGoal, Observe
    from viscover_ros.ros.qos import NEXT_GOAL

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
    # unsigned: the stand-in holds no team key (signed traffic: test_hostile_peer.py)
    return procs.start('viscover_ros.ros.nodes.explorer', '-r', '__ns:=/robot_0',
                       '-p', 'robot_id:=0', '-p', 'signing:=false', *args,
                       '-r', 'next_goal:=/coverage/next_goal')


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
    from viscover_ros.ros.nodes.explorer import heartbeat_due

    assert heartbeat_due(now, last, 1.0) is due


@pytest.mark.parametrize('now, answered, trusted', [(10.0, None, False), (10.0, 9.5, True),
                                                   (10.0, 9.0, False), (10.0, 10.0, True)])
def test_a_service_is_trusted_only_within_its_window_after_an_answer(now, answered, trusted):
    from viscover_ros.ros.nodes.explorer import trusted as is_trusted

    assert is_trusted(now, answered, 1.0) is trusted


class FakeClient:
    """A service client: counts the graph queries; ``there`` says whether the service is;
    ``answers`` whether a call to it is answered."""

    def __init__(self, there=True, answers=True):
        self.there, self.answers, self.queries, self.calls = there, answers, 0, 0

    def service_is_ready(self):
        self.queries += 1
        return self.there

    def wait_for_service(self, timeout_sec=None):
        self.queries += 1
        return self.there


def fake_explorer(clients):
    """What ExplorerNode.call_with_retry and ready_client use of the node, around ``clients``
    (the robot's own service first, then the team's): calls return at once, answered or not."""
    import threading
    import types

    from viscover_ros.ros.nodes.explorer import ExplorerNode

    def call(client, request, timeout):
        client.calls += 1
        return 'answer' if client.answers else None

    me = types.SimpleNamespace(
        answered_at={}, answered_once=set(), goal_clients=clients, calls=[],
        params={'request_timeout': 15.0}, stop_requested=threading.Event(), robot=0,
        last_request=0.0, call=call, alive=lambda: True,
        get_logger=lambda: types.SimpleNamespace(warning=lambda *a, **k: None))
    me.ready_client = types.MethodType(ExplorerNode.ready_client, me)
    me.call_with_retry = types.MethodType(ExplorerNode.call_with_retry, me)
    return me


@requires_ros
def test_a_service_answered_recently_is_called_without_asking_the_graph():
    own, team = FakeClient(), FakeClient()
    me = fake_explorer((own, team))
    assert me.call_with_retry(me.goal_clients, None, 'next_goal') == 'answer'
    assert own.queries == 1, 'the first call asks the graph'
    for _ in range(5):
        assert me.call_with_retry(me.goal_clients, None, 'next_goal') == 'answer'
    assert (own.queries, own.calls, team.calls) == (1, 6, 0), \
        'calls within READY_TRUST of an answer ask no more'
    me.answered_at[own] -= 2.0  # the last answer is older than READY_TRUST
    assert me.call_with_retry(me.goal_clients, None, 'next_goal') == 'answer'
    assert own.queries == 2


@requires_ros
def test_a_trusted_service_that_went_away_is_found_by_its_timeout_and_the_graph():
    """The robot's own service answered, then went away: the next call times out (it is
    trusted), and the retry asks the graph, which sends it to the team's service."""
    own, team = FakeClient(), FakeClient()
    me = fake_explorer((own, team))
    me.stop_requested.wait = lambda delay: False  # no back-off wait in this test
    assert me.call_with_retry(me.goal_clients, None, 'next_goal') == 'answer'
    own.there, own.answers = False, False
    assert me.call_with_retry(me.goal_clients, None, 'next_goal') == 'answer'
    assert own.calls == 2, 'the trusted service was called once more, and timed out'
    assert team.calls == 1, 'then the graph was asked and the team service answered'
    assert own.queries >= 2 and team.queries >= 1
    assert [c[2] for c in me.calls] == [True, False, True], 'the lost call is in the log'


@requires_ros
def test_an_explorer_waiting_for_its_answer_goes_on_beating(held):
    """A request that waits long is no sign of life after the first heartbeat_period: the
    heartbeat resumes (the controller would otherwise take the robot for lost)."""
    from viscover_interfaces.msg import ExplorerState
    from viscover_ros.ros.qos import LATCHED

    tmp_path, procs = held
    with ros_context(procs.domain) as (_, node, ex):
        beats = []
        node.create_subscription(ExplorerState, '/robot_0/explorer_state',
                                 lambda m: beats.append(time.monotonic()), LATCHED)
        start_explorer(procs, '-p', 'heartbeat_period:=0.25')
        assert spin_until(ex, lambda: (tmp_path / 'held').exists(), 60), \
            'the explorer never asked for a goal'
        # discovery between this node and the explorer is its own: wait for the match (its
        # latched state arrives then), or a late match reads as no heartbeat at all
        assert spin_until(ex, lambda: beats, 30), 'explorer_state never reached this node'
        since = time.monotonic()
        # the heartbeats of 1.5 s, from one heartbeat_period after the held request on
        assert spin_until(ex, lambda: time.monotonic() - since > 2.0, 10)
    after = [t for t in beats if t > since + 0.5]
    assert len(after) >= 4, f'{len(after)} heartbeats in 1.5 s of a held request'


@requires_ros
@pytest.mark.parametrize('there', [False, True])
def test_a_controller_that_left_the_graph_is_not_waited_for_at_the_stop(there):
    """finish(): with the controller's services gone from the graph the robot stops at once,
    saying why and that the stop is unconfirmed (it waited request_timeout before); with them
    there, the last request goes out and its answer ends the wait."""
    import types

    from rclpy.task import Future

    from viscover_ros.ros.nodes.explorer import ExplorerNode

    own, team = FakeClient(there), FakeClient(there)
    warnings, states, sent = [], [], []

    def call_async(request):
        sent.append(request)
        done = Future()
        done.set_result('answer')
        return done

    own.call_async = call_async
    me = fake_explorer((own, team))
    me.answered_once.add(own)
    me.controller_seen, me.sent, me.frame = True, 3, 'map'
    me.params['request_timeout'] = 15.0
    me.context = types.SimpleNamespace(ok=lambda: True)
    me.signing = types.SimpleNamespace(sign=lambda req, robot: req)
    me.publish_state = states.append
    me.get_logger = lambda: types.SimpleNamespace(warning=warnings.append)
    t0 = time.monotonic()
    ExplorerNode.finish(me, 'battery')
    assert time.monotonic() - t0 < 1.0
    assert states == ['stopped: battery; observations 3']
    if there:
        assert [r.stopped for r in sent] == ['battery'] and not warnings
    else:
        assert not sent and len(warnings) == 1
        assert 'stopped (battery)' in warnings[0] and 'not in the graph' in warnings[0]
