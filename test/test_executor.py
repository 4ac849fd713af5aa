"""LeanExecutor (ros/executor.py) against rclpy's SingleThreadedExecutor: the same callbacks
for every kind of entity, callback groups honoured, parameter services answered, nodes that
change while spinning, and the savings it exists for (one wait per event, done callbacks at
once, parked coroutines left alone)."""

import os
import time

import pytest

from ros_helpers import domain_id, requires_ros, spin_until

pytestmark = requires_ros

KINDS = ('rclpy', 'lean')


@pytest.fixture
def ros(request):
    """Yield (context, make_executor) of a private rclpy context; nodes made with
    ``context.node(name)`` are destroyed at the end."""
    import rclpy
    from rclpy.context import Context

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    made = []

    def node(name, **kw):
        from viscover_ros.ros.graph import ViscoverNode
        n = ViscoverNode(name, context=ctx, **kw)
        made.append(n)
        return n
    ctx.node = node
    executors = []

    def executor(kind):
        from rclpy.executors import SingleThreadedExecutor

        from viscover_ros.ros.executor import LeanExecutor
        ex = (LeanExecutor if kind == 'lean' else SingleThreadedExecutor)(context=ctx)
        executors.append(ex)
        return ex

    def spun(name, kind):
        """Return (a new node, an executor of ``kind`` spinning it)."""
        made_node, ex = node(name), executor(kind)
        ex.add_node(made_node)
        return made_node, ex
    ctx.spun = spun
    try:
        yield ctx, executor
    finally:
        for ex in executors:
            ex.shutdown()
        for n in made:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('kind', KINDS)
def test_timers_subscriptions_services_and_guards_run_as_with_rclpy(ros, kind):
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    ctx, make = ros
    node, ex = ctx.spun('lean_a', kind)
    got, ticks, guarded = [], [], []
    node.create_subscription(String, 'chatter', lambda m: got.append(m.data), 10)
    pub = node.create_publisher(String, 'chatter', 10)
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))

    def answer(request, response):
        response.success, response.message = True, f'answer {len(got)}'
        return response
    node.create_service(Trigger, 'ask', answer)
    client = node.create_client(Trigger, 'ask')
    gc = node.create_guard_condition(lambda: guarded.append(1))

    assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 10)
    for i in range(5):
        pub.publish(String(data=str(i)))
    assert spin_until(ex, lambda: len(got) == 5, 10)
    assert got == ['0', '1', '2', '3', '4']
    assert spin_until(ex, client.service_is_ready, 10)
    future = client.call_async(Trigger.Request())
    assert spin_until(ex, future.done, 10)
    assert future.result().success and future.result().message == 'answer 5'
    gc.trigger()
    assert spin_until(ex, lambda: guarded == [1], 5)
    n = len(ticks)
    assert spin_until(ex, lambda: len(ticks) >= n + 5, 5)


@pytest.mark.parametrize('kind', KINDS)
def test_an_action_goal_awaited_by_a_coroutine_is_driven_to_its_result(ros, kind):
    """The shape of diffdrive_sim: an async execute callback awaiting a Future that a timer
    completes, and an action client on the same executor."""
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient, ActionServer
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.task import Future

    ctx, make = ros
    node, ex = ctx.spun('lean_action', kind)
    pending = []
    feedback = []

    async def execute(handle):
        done = Future()
        pending.append(done)
        await done
        handle.publish_feedback(NavigateToPose.Feedback(distance_remaining=0.0))
        handle.succeed()
        return NavigateToPose.Result(error_msg=f'done {done.result()}')
    group = ReentrantCallbackGroup()
    ActionServer(node, NavigateToPose, 'nav', execute, callback_group=group)
    client = ActionClient(node, NavigateToPose, 'nav', callback_group=group)
    node.create_timer(0.05, lambda: [f.set_result('by timer') for f in pending
                                     if not f.done()])
    assert spin_until(ex, client.server_is_ready, 10)
    sent = client.send_goal_async(NavigateToPose.Goal(),
                                  feedback_callback=lambda m: feedback.append(m))
    assert spin_until(ex, sent.done, 10) and sent.result().accepted
    result = sent.result().get_result_async()
    assert spin_until(ex, result.done, 10)
    assert result.result().result.error_msg == 'done by timer'
    assert spin_until(ex, lambda: len(feedback) == 1, 5)


@pytest.mark.parametrize('kind', KINDS)
def test_a_mutually_exclusive_group_runs_one_callback_at_a_time(ros, kind):
    """A coroutine suspended in a mutually exclusive group holds it: a subscription of the same
    group waits until the coroutine ends, then gets its message."""
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.task import Future
    from std_msgs.msg import String

    ctx, make = ros
    node, ex = ctx.spun('lean_group', kind)
    group = MutuallyExclusiveCallbackGroup()
    log = []
    gate = Future()

    async def slow(msg):
        log.append(f'start {msg.data}')
        await gate
        log.append(f'end {msg.data}')
    node.create_subscription(String, 'slow', slow, 10, callback_group=group)
    node.create_subscription(String, 'fast', lambda m: log.append(f'fast {m.data}'), 10,
                             callback_group=group)
    slow_pub = node.create_publisher(String, 'slow', 10)
    fast_pub = node.create_publisher(String, 'fast', 10)
    assert spin_until(ex, lambda: slow_pub.get_subscription_count() == 1 and
                      fast_pub.get_subscription_count() == 1, 10)
    slow_pub.publish(String(data='1'))
    assert spin_until(ex, lambda: log == ['start 1'], 10)
    fast_pub.publish(String(data='2'))
    spin_until(ex, lambda: len(log) > 1, 0.5)  # it must not run while the group is held
    assert log == ['start 1']
    gate.set_result(None)
    assert spin_until(ex, lambda: log == ['start 1', 'end 1', 'fast 2'], 10), log


@pytest.mark.parametrize('kind', KINDS)
def test_parameter_services_are_answered(ros, kind):
    """The cold services (parameters) are in the lean executor's wait set every cold_period:
    a live parameter change is answered and applied."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    ctx, make = ros
    node = ctx.node('lean_params')
    node.declare_parameter('alpha', 1.0)
    ex = make(kind)
    ex.add_node(node)
    asker = ctx.node('lean_asker')
    ex.add_node(asker)
    client = asker.create_client(SetParameters, '/lean_params/set_parameters')
    assert spin_until(ex, client.service_is_ready, 10)
    for value in (2.5, 7.0):
        req = SetParameters.Request(parameters=[Parameter(name='alpha', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        future = client.call_async(req)
        assert spin_until(ex, future.done, 10)
        assert future.result().results[0].successful
        assert node.get_parameter('alpha').value == value


@pytest.mark.parametrize('kind', KINDS)
def test_entities_made_and_destroyed_while_spinning(ros, kind):
    from std_msgs.msg import String

    ctx, make = ros
    node, ex = ctx.spun('lean_change', kind)
    ticks = []
    timer = node.create_timer(0.01, lambda: ticks.append(1))
    assert spin_until(ex, lambda: len(ticks) >= 3, 5)
    node.destroy_timer(timer)
    ex.spin_once(timeout_sec=0.05)
    n = len(ticks)
    spin_until(ex, lambda: len(ticks) > n, 0.3)
    assert len(ticks) == n  # a destroyed timer no longer fires
    got = []
    pub = node.create_publisher(String, 'late', 10)
    node.create_subscription(String, 'late', lambda m: got.append(m.data), 10)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 10)
    pub.publish(String(data='late'))
    assert spin_until(ex, lambda: got == ['late'], 10)
    other = ctx.node('lean_added')
    flag = []
    other.create_timer(0.01, lambda: flag.append(1))
    ex.add_node(other)  # a node added while spinning is spun
    assert spin_until(ex, lambda: flag, 5)
    ex.remove_node(other)
    ex.spin_once(timeout_sec=0.05)
    n = len(flag)
    spin_until(ex, lambda: len(flag) > n, 0.3)
    assert len(flag) == n


def test_one_wait_per_event_and_done_callbacks_at_once(ros):
    """What the lean executor saves: rclpy's handler triggers the executor's guard condition
    (the next wait returns at once, for nothing), and an answered call's done callback waits
    for a later turn of the loop; here one wait per message, and the callback has run when the
    answer's spin_once returns."""
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    ctx, make = ros
    node, ex = ctx.spun('lean_waits', 'lean')
    got = []
    node.create_subscription(String, 'beat', lambda m: got.append(m.data), 10)
    pub = node.create_publisher(String, 'beat', 10)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 10)
    ex.spin_once(timeout_sec=0.2)
    ex.spin_once(timeout_sec=0.2)
    waits0 = ex.waits
    for i in range(20):
        pub.publish(String(data=str(i)))
        assert spin_until(ex, lambda: len(got) == i + 1, 5)
    assert len(got) == 20
    assert ex.waits - waits0 <= 20 + 2  # a cold-period wake-up may fall in between

    node.create_service(Trigger, 'ask', lambda req, resp: resp)
    client = node.create_client(Trigger, 'ask')
    assert spin_until(ex, client.service_is_ready, 10)
    called = []
    future = client.call_async(Trigger.Request())
    future.add_done_callback(lambda f: called.append(f.result()))
    while not future.done():
        ex.spin_once(timeout_sec=1.0)
    assert len(called) == 1  # in the spin_once that set the result, not a later one
    assert not client._pending_requests  # rclpy's own done callback ran too


def test_a_coroutine_on_a_pending_future_is_parked_until_the_future_is_done(ros):
    from rclpy.task import Future

    from viscover_ros.ros.executor import awaited_future, parked

    ctx, make = ros
    node, ex = ctx.spun('lean_parked', 'lean')
    future = Future()
    resumed = []

    class Poll:
        """An awaitable that is not an rclpy Future: resumed at every turn, as with rclpy."""

        def __init__(self, turns):
            self.turns = turns

        def __await__(self):
            for _ in range(self.turns):
                resumed.append(1)
                yield

    async def waiter():
        value = await future
        await Poll(3)
        return value
    task = ex.create_task(waiter)
    ex.spin_once(timeout_sec=0.05)
    assert awaited_future(task) is future and parked(task)
    for _ in range(3):
        ex.spin_once(timeout_sec=0.02)
    assert not task.done() and resumed == []
    future.set_result(42)
    assert not parked(task)
    assert spin_until(ex, task.done, 5)
    assert task.result() == 42 and len(resumed) == 3


def test_a_drained_subscription_takes_what_is_queued_in_one_turn(ros):
    """One message per subscription per wake-up (rclpy's take), unless the subscription asks
    for a drain: then what is queued is handled in one turn, in order; a callback that raises
    leaves the messages after it queued (taken by the next turn, none lost)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    ctx, make = ros
    node, ex = ctx.spun('lean_drain', 'lean')
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    plain, drained = [], []
    node.create_subscription(String, 'plain', lambda m: plain.append(m.data), qos)

    def take(msg):
        drained.append(msg.data)
        if msg.data == 'boom':
            raise RuntimeError('a bad message')
    sub = node.create_subscription(String, 'drained', take, qos)
    sub.drain = 8
    pubs = {name: node.create_publisher(String, name, qos) for name in ('plain', 'drained')}
    assert spin_until(ex, lambda: all(p.get_subscription_count() == 1
                                      for p in pubs.values()), 10)
    for i in range(5):
        pubs['plain'].publish(String(data=str(i)))
    ex.spin_once(timeout_sec=2.0)
    assert plain == ['0']  # the other four are still queued (delivered in this process at once)
    assert spin_until(ex, lambda: len(plain) == 5, 5)

    for i in range(5):
        pubs['drained'].publish(String(data=str(i)))
    ex.spin_once(timeout_sec=2.0)
    assert drained == ['0', '1', '2', '3', '4']  # one turn

    for data in ('a', 'boom', 'b', 'c'):
        pubs['drained'].publish(String(data=data))
    with pytest.raises(RuntimeError, match='a bad message'):
        ex.spin_once(timeout_sec=2.0)
    assert drained[5:] == ['a', 'boom']
    assert spin_until(ex, lambda: drained[5:] == ['a', 'boom', 'b', 'c'], 5)


@pytest.mark.parametrize('kind', KINDS)
def test_an_action_server_s_kept_futures_get_the_executor_once(ros, kind, monkeypatch):
    """rclpy sets the executor again on every future an action keeps (each goal's result
    future, for result_timeout) at every take: calls that grow with the goals done; none
    here."""
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient, ActionServer
    from rclpy.task import Future

    ctx, make = ros
    node, ex = ctx.spun('lean_futures', kind)
    calls = []
    original = Future._set_executor

    def counted(self, executor):
        if executor is not None and getattr(self, '_executor', None) is not None and \
                self._executor() is executor:
            calls.append(1)  # set again: it had this executor already
        return original(self, executor)
    monkeypatch.setattr(Future, '_set_executor', counted)

    def execute(handle):
        handle.succeed()
        return NavigateToPose.Result()
    ActionServer(node, NavigateToPose, 'nav', execute)
    client = ActionClient(node, NavigateToPose, 'nav')
    assert spin_until(ex, client.server_is_ready, 10)
    goals = 12
    for _ in range(goals):
        sent = client.send_goal_async(NavigateToPose.Goal())
        assert spin_until(ex, sent.done, 10) and sent.result().accepted
        result = sent.result().get_result_async()
        assert spin_until(ex, result.done, 10)
    if kind == 'lean':
        assert calls == []
    else:  # the control: rclpy's repeated calls grow with the futures kept
        assert len(calls) > goals * goals / 2, len(calls)
