"""LeanExecutor: rclpy's SingleThreadedExecutor, the same callbacks on the same thread, at a
fraction of its cost per wake-up.

Where a process of 8 simulated robots spent its time (benchmarks/load.py --profile, 16 robots,
2026-12-16): rclpy's executor took 51 % of the Python time. ``benchmarks/executors.py --fleet
K`` measures one wake-up (one ready guard condition) in a process shaped like it (8 robots:
451 us with rclpy's, 171 us with this one). What rclpy does at every wake-up, and what this
executor does instead:

- it walks every entity of every node in Python (a filter, a callback-group check with a lock,
  a context manager on an ExitStack, an add to the wait set, then a readiness test each); six
  of a node's entities are its parameter services (rcl_interfaces), 96 of the 170 entities of
  8 robots, asked a few times a run. Here the entity lists are kept until a node's change, the
  callback groups are asked once each, and the parameter and type-description services (the
  *cold* services) are in the wait set at most every ``cold_period`` (0.1 s): a parameter
  request waits up to that long, no other callback waits longer;
- every callback it hands out triggers the executor's guard condition twice (so that another
  thread's wait takes the entity back), which wakes the next wait at once for nothing: one
  extra walk per wake-up. On one thread nothing waits meanwhile, so nothing is triggered;
- every answered service call schedules its future's done callbacks as new executor tasks
  (the client's bookkeeping and any waiter's), a further turn of the loop before a waiting
  thread learns of its answer. Here they run at once, as rclpy runs those of a future no
  executor has taken (``Future._schedule_or_invoke_done_callbacks``). Not for actions: the
  action client's own done callback on a result drops the goal's feedback callback, and run at
  once it would drop the feedback that came with the result;
- every coroutine awaiting a Future (a NavigateToPose goal being driven) is resumed at every
  wake-up to find it still pending. Here a task whose innermost await is a pending
  ``rclpy.task.Future`` is left alone until the future is done;
- an action's every take sets the executor on every future the action keeps (each result
  future for 15 minutes); here once per future;
- ``spin_once(timeout_sec)`` creates an rcl timer for the timeout; here the wait's own timeout;
- a subscription gives one message per wake-up. One whose ``drain`` attribute is N > 1 (the
  controller's observations) gives up to N in a row: a next_goal request taken in the same
  wake-up as its robot's observation no longer waits a turn of the loop per observation queued
  before it.

The order within one wake-up is rclpy's (tasks, waitables, timers, subscriptions, guard
conditions, clients, services), the callback groups are honoured, and rclpy's public API is
unchanged (``test/test_executor.py`` compares both executors on every kind of entity).
Written against rclpy 9.1.2 (Kilted): it uses rclpy internals (``Node`` entity lists, ``Task``
and ``Future`` state), and the tests fail if a later rclpy changes them.
"""

import time

from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    GetParameterTypes,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    await_or_execute,
    ConditionReachedException,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
    TimeoutException,
    TimeoutObject,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.task import Future, Task
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

try:  # the type-description service every node of Jazzy and later serves
    from type_description_interfaces.srv import GetTypeDescription
    _TYPE_DESCRIPTION = (GetTypeDescription,)
except ImportError:  # pragma: no cover - older ROS 2
    _TYPE_DESCRIPTION = ()

COLD_SERVICE_TYPES = frozenset((DescribeParameters, GetParameters, GetParameterTypes,
                                ListParameters, SetParameters, SetParametersAtomically)
                               + _TYPE_DESCRIPTION)
COLD_PERIOD = 0.1  # [s] the cold services are in the wait set at least this often
_AWAIT_CODE = Future.__await__.__code__
MESSAGE_ONLY = Subscription.CallbackType.MessageOnly


def awaited_future(task):
    """Return the rclpy Future that ``task``'s coroutine is suspended on, or None (not a
    coroutine, not started, finished, or suspended on something else)."""
    aw = getattr(task._handler, 'cr_await', None)
    while aw is not None:
        inner = getattr(aw, 'cr_await', None)
        if inner is None:
            inner = getattr(aw, 'gi_yieldfrom', None)
        if inner is None:
            break
        aw = inner
    frame = getattr(aw, 'gi_frame', None)
    if frame is None or frame.f_code is not _AWAIT_CODE:
        return None
    return frame.f_locals.get('self')


def _can_run(entity):
    """Return whether ``entity``'s callback group lets its callback run now."""
    group = entity.callback_group
    return group is not None and group.can_execute(entity)


def parked(task):
    """Return whether resuming ``task`` would only find its awaited Future still pending."""
    future = awaited_future(task)
    return future is not None and not future.done()


class _Entities:
    """The entities of the executor's nodes, kept until one of the nodes changes."""

    # rclpy.Node's own lists (its properties are generators, slower to copy than the lists)
    KINDS = ('_subscriptions', '_timers', '_clients', '_services', '_guards', '_Node__waitables')

    def __init__(self, nodes):
        self.key = self.key_of(nodes)
        self.subscriptions, self.timers, self.clients = [], [], []
        self.services, self.cold, self.guards, self.waitables = [], [], [], []
        for node, subs, timers, clients, services, guards, waitables in self.key:
            self.subscriptions += [(e, node) for e in subs]
            self.timers += [(e, node) for e in timers]
            self.clients += [(e, node) for e in clients]
            for e in services:
                (self.cold if e.srv_type in COLD_SERVICE_TYPES else self.services).append(
                    (e, node))
            self.guards += [(e, node) for e in guards]
            self.waitables += [(e, node) for e in waitables]
        self.sizes = {wt: wt.get_num_entities() for wt, _ in self.waitables}  # constant

    @classmethod
    def key_of(cls, nodes):
        return tuple((node,) + tuple(tuple(getattr(node, kind)) for kind in cls.KINDS)
                     for node in nodes)


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor at a fraction of the cost per wake-up (see the module docstring).

    ``waits`` counts the wait-set waits so far (the tests and benchmarks read it).
    """

    def __init__(self, *, context=None, cold_period=COLD_PERIOD):
        super().__init__(context=context)
        self.cold_period = cold_period
        self.waits = 0
        self._entities = None
        self._cold_due = 0.0  # [s, monotonic] the cold services are waited on from then

    # ------------------------------------------------------------ callbacks run at once

    def _take_client(self, client):
        try:
            with client.handle:
                header, response = client.handle.take_response(client.srv_type.Response)
        except InvalidHandle:  # destroyed meanwhile
            return None

        async def _execute():
            if header is None:
                return
            try:
                future = client.get_pending_request(header.request_id.sequence_number)
            except KeyError:  # the request was given up
                return
            future.set_result(response)  # no executor: its done callbacks run now
        return _execute

    def _take_waitable(self, waitable):
        """rclpy's, but a future of the waitable gets the executor once, not at every take: an
        action server keeps every goal's result future for result_timeout (15 min), and
        rclpy sets each again whenever its action takes anything (3.6 % of a process of 8
        robots' Python time, growing with the run)."""
        data = waitable.take_data()

        async def _execute():
            for future in waitable._futures:
                if future._executor() is not self:
                    future._set_executor(self)
            await waitable.execute(data)
        return _execute

    def _take_subscription(self, sub):
        """rclpy's take of one message; a subscription with a ``drain`` attribute N > 1 has up
        to N of its waiting messages handled in this turn, one after the other, each taken
        once the callback of the one before has returned (nothing is taken that a failing
        callback would lose)."""
        drain = getattr(sub, 'drain', 1)
        if drain <= 1:
            return super()._take_subscription(sub)

        def take():
            try:
                with sub.handle:
                    info = sub.handle.take_message(sub.msg_type, sub.raw)
            except InvalidHandle:  # destroyed meanwhile
                return None
            if info is None:
                return None
            return (info[0],) if sub._callback_type is MESSAGE_ONLY else info
        first = take()
        if first is None:
            return None

        async def _execute():
            args, n = first, 0
            while args is not None:
                await await_or_execute(sub.callback, *args)
                n += 1
                args = take() if n < drain else None
        return _execute

    def _make_handler(self, entity, node, take_from_wait_list):
        """rclpy's handler without the guard-condition triggers (one thread: nothing waits
        while a callback runs, and the next wait takes the entity back)."""
        entity._executor_event = True

        async def handler(entity, is_shutdown, work_tracker):
            group = entity.callback_group
            if is_shutdown or group is not None and not group.beginning_execution(entity):
                entity._executor_event = False
                return
            with work_tracker:
                call_coroutine = take_from_wait_list(entity)
                entity._executor_event = False
                try:
                    if call_coroutine is not None:
                        await call_coroutine()
                finally:
                    if group is not None:
                        group.ending_execution(entity)
        task = Task(handler, (entity, self._is_shutdown, self._work_tracker), executor=self)
        with self._tasks_lock:
            self._tasks.append((task, entity, node))
        return task

    # ------------------------------------------------------------ the wait

    def _runnable(self, pairs, groups):
        """Return the (entity, node) pairs whose callbacks may run now."""
        out = []
        for entity, node in pairs:
            if entity._executor_event:
                continue
            group = entity.callback_group
            if group is None:
                continue
            ok = groups.get(group)
            if ok is None:  # asked once per wake-up for the groups that allow it
                if type(group) is ReentrantCallbackGroup:
                    ok = True
                elif type(group) is MutuallyExclusiveCallbackGroup:
                    ok = group.can_execute(entity)  # the same answer for every member
                else:
                    ok = 'each'
                groups[group] = ok
            if ok is True or ok == 'each' and group.can_execute(entity):
                out.append((entity, node))
        return out

    def _wait_for_ready_callbacks(self, timeout_sec=None, nodes=None, condition=lambda: False):
        timeout_nsec = timeout_sec_to_nsec(
            timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else timeout_sec)
        deadline = time.monotonic() + timeout_nsec * 1e-9 if timeout_nsec > 0 else None
        yielded_work = False
        while not yielded_work and not self._is_shutdown and not condition():
            nodes_to_use = self.get_nodes() if nodes is None else nodes

            with self._tasks_lock:
                tasks = list(self._tasks)
            if tasks:
                for task, entity, node in tasks:
                    if (not task.executing() and not task.done() and
                            (node is None or node in nodes_to_use) and not parked(task)):
                        yielded_work = True
                        yield task, entity, node
                with self._tasks_lock:
                    self._tasks = [t for t in self._tasks
                                   if not t[0].done() and not t[0].cancelled()]

            if self._entities is None or _Entities.key_of(nodes_to_use) != self._entities.key:
                self._entities = _Entities(nodes_to_use)
            ents = self._entities
            now = time.monotonic()
            with_cold = now >= self._cold_due
            if with_cold:
                self._cold_due = now + self.cold_period
            # how long to wait [ns]: -1 for ever, 0 not at all
            if timeout_nsec == 0:
                wait_nsec = 0
            elif deadline is None:
                wait_nsec = -1
            else:
                wait_nsec = max(0, int((deadline - now) * 1e9))
            if not with_cold and ents.cold:
                cold_nsec = max(0, int((self._cold_due - now) * 1e9))
                wait_nsec = cold_nsec if wait_nsec < 0 else min(wait_nsec, cold_nsec)

            groups = {}
            subs = self._runnable(ents.subscriptions, groups)
            timers = self._runnable(ents.timers, groups)
            clients = self._runnable(ents.clients, groups)
            services = self._runnable(ents.services + ents.cold if with_cold
                                      else ents.services, groups)
            waitables = self._runnable(ents.waitables, groups)
            guards = []
            for gc, node in self._runnable(ents.guards, groups):
                if gc._executor_triggered:  # triggered but not handled: wait on it again
                    gc.trigger()
                guards.append((gc, node))
            own = [g for g in (self._guard, self._sigint_gc) if g]

            entered = []
            ready = {}
            ready_waitables = []
            try:
                def enter(pairs):
                    kept = []
                    for entity, node in pairs:
                        try:
                            entity.handle.__enter__()
                        except InvalidHandle:
                            continue
                        entered.append(entity.handle)
                        kept.append((entity, node))
                    return kept
                subs, clients, services, timers = (enter(subs), enter(clients),
                                                   enter(services), enter(timers))
                guards = enter(guards)
                own_entered = [g for g, _ in enter([(g, None) for g in own])]
                counts = NumberOfEntities(len(subs), len(guards) + len(own_entered),
                                          len(timers), len(clients), len(services))
                kept_waitables = []
                for wt, node in waitables:
                    try:
                        wt.__enter__()
                    except InvalidHandle:
                        continue
                    entered.append(wt)
                    kept_waitables.append((wt, node))
                    counts += ents.sizes[wt]
                if self._context.handle is None:
                    raise RuntimeError('Cannot enter context if context is None')
                with self._context.handle:
                    wait_set = _rclpy.WaitSet(
                        counts.num_subscriptions, counts.num_guard_conditions,
                        counts.num_timers, counts.num_clients, counts.num_services,
                        counts.num_events, self._context.handle)
                    wait_set.clear_entities()
                    for e, _ in subs:
                        wait_set.add_subscription(e.handle)
                    for e, _ in clients:
                        wait_set.add_client(e.handle)
                    for e, _ in services:
                        wait_set.add_service(e.handle)
                    for e, _ in timers:
                        wait_set.add_timer(e.handle)
                    for e, _ in guards:
                        wait_set.add_guard_condition(e.handle)
                    for g in own_entered:
                        wait_set.add_guard_condition(g.handle)
                    for wt, _ in kept_waitables:
                        wt.add_to_wait_set(wait_set)

                    self.waits += 1
                    wait_set.wait(wait_nsec)
                    if self._is_shutdown:
                        raise ShutdownException()
                    if not self._context.ok():
                        raise ExternalShutdownException()

                    for kind in ('subscription', 'guard_condition', 'timer', 'client',
                                 'service'):
                        ready[kind] = set(wait_set.get_ready_entities(kind))
                    for gc, _ in guards:
                        if gc.handle.pointer in ready['guard_condition']:
                            gc._executor_triggered = True
                    ready_waitables = [(wt, node) for wt, node in kept_waitables
                                       if wt.is_ready(wait_set)]
            finally:
                for handle in reversed(entered):
                    handle.__exit__(None, None, None)

            order = (  # rclpy's: waitables, timers, subscriptions, guard conditions, clients,
                # services
                (ready_waitables, lambda w: True, self._take_waitable),
                (timers, lambda t: t.handle.pointer in ready['timer'] and
                 t.handle.is_timer_ready(), self._take_timer),
                (subs, lambda s: s.handle.pointer in ready['subscription'],
                 self._take_subscription),
                (guards, lambda g: g._executor_triggered, self._take_guard_condition),
                (clients, lambda c: c.handle.pointer in ready['client'], self._take_client),
                (services, lambda v: v.handle.pointer in ready['service'], self._take_service))
            for pairs, is_ready, take in order:
                for entity, node in pairs:
                    if is_ready(entity) and _can_run(entity):
                        yielded_work = True
                        yield self._make_handler(entity, node, take), entity, node

            if not yielded_work and (timeout_nsec == 0 or deadline is not None and
                                     time.monotonic() >= deadline):
                raise TimeoutException()
        if self._is_shutdown:
            raise ShutdownException()
        if condition():
            raise ConditionReachedException()
