"""Every use of rclpy's private code, in one place: LeanExecutor, the deferred services, and a
Node's parameter overrides.

Imported by ``rclpy_ext`` only, once it has checked that the installed rclpy is a version this
code was tested with (``rclpy_ext.TESTED_RCLPY``); on any other version this module is never
imported. Written against rclpy 9.1.2 (Kilted): ``Node`` entity lists and parameter overrides,
``Executor`` task lists and handlers, ``Task`` and ``Future`` state, a service handle's take.

LeanExecutor: rclpy's SingleThreadedExecutor, the same callbacks on the same thread, at a
fraction of its cost per wake-up (``benchmarks/executors.py --fleet K``; docs/performance.md).
What rclpy does at every wake-up, and what this executor does instead:

- it walks every entity of every node in Python (a filter, a callback-group check with a lock,
  a context manager on an ExitStack, an add to the wait set, then a readiness test each); six
  of a node's entities are its parameter services (rcl_interfaces), most of a simulated
  robot's entities, asked a few times a run. Here the entity lists are kept until a node's
  change, the callback groups are asked once each, and the parameter and type-description
  services (the *cold* services) are in the wait set at most every ``cold_period`` (0.1 s): a
  parameter request waits up to that long, no other callback waits longer;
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
- an action's every take sets the executor on every future it keeps; here once per future;
- ``spin_once(timeout_sec)`` creates an rcl timer for the timeout; here the wait's own timeout;
- a subscription gives one message per wake-up. One whose ``drain`` attribute is N > 1 (the
  controller's observations) gives up to N in a row (a request no longer waits a turn of the
  loop per observation queued before its robot's).

The order within one wake-up is rclpy's (tasks, waitables, timers, subscriptions, guard
conditions, clients, services), the callback groups are honoured, and rclpy's public API is
unchanged (``test/test_executor.py`` compares both executors on every kind of entity).

Deferred services (DeferringExecutor, DeferringMultiThreadedExecutor): the callback of a
service whose ``deferred`` attribute is True gets (request, header), returns nothing, and the
node answers later with ``service.send_response(response, header)``: nothing waits in the
executor meanwhile (why: rclpy_ext.DeferredService, which nodes use).
"""

import time

from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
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
    MultiThreadedExecutor,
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

from viscover_interfaces.srv import SignedChangeState

try:  # the type-description service every node of Jazzy and later serves
    from type_description_interfaces.srv import GetTypeDescription
    _TYPE_DESCRIPTION = (GetTypeDescription,)
except ImportError:  # pragma: no cover - older ROS 2
    _TYPE_DESCRIPTION = ()

# a managed node's lifecycle services are asked a few times a run, like its parameters'
COLD_SERVICE_TYPES = frozenset((DescribeParameters, GetParameters, GetParameterTypes,
                                ListParameters, SetParameters, SetParametersAtomically,
                                ChangeState, GetAvailableStates, GetAvailableTransitions,
                                GetState, SignedChangeState)
                               + _TYPE_DESCRIPTION)
COLD_PERIOD = 0.1  # [s] the cold services are in the wait set at least this often
_AWAIT_CODE = Future.__await__.__code__
MESSAGE_ONLY = Subscription.CallbackType.MessageOnly
READY_KINDS = ('subscription', 'guard_condition', 'timer', 'client', 'service')


def parameter_overrides(node):
    """Return {name: rclpy Parameter} of every --params-file / -p / parameter_overrides value
    rclpy holds for ``node`` (the flat /** file gives it every node's parameters)."""
    return dict(getattr(node, '_parameter_overrides', {}))


def drain_pool(executor):
    """Let a MultiThreadedExecutor's pool finish what it has queued, its nodes' timers
    cancelled (nothing new is queued); nothing to do for a single-threaded executor.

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


def _enter(pairs, entered, handle_of=lambda entity: entity.handle):
    """Enter the handles of the (entity, node) pairs; return the pairs entered (a destroyed
    entity is left out), each handle appended to ``entered``. A waitable is its own handle."""
    kept = []
    for entity, node in pairs:
        handle = handle_of(entity)
        try:
            handle.__enter__()
        except InvalidHandle:
            continue
        entered.append(handle)
        kept.append((entity, node))
    return kept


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


class _Round:
    """The (entity, node) pairs of one wake-up, by kind; after the wait, those entered and
    what the wait set found ready."""

    def __init__(self, subs, timers, clients, services, waitables, guards, own):
        self.subs, self.timers, self.clients = subs, timers, clients
        self.services, self.waitables, self.guards = services, waitables, guards
        self.own = own  # the executor's own guard conditions (its wake-up, SIGINT)
        self.ready = {}  # kind -> set of the ready handles' pointers
        self.ready_waitables = []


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
        action server keeps every goal's result future for result_timeout (15 min), and rclpy
        sets each again whenever its action takes anything (a cost growing with the run)."""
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
            yielded_work = yield from self._ready_tasks(nodes_to_use)

            if self._entities is None or _Entities.key_of(nodes_to_use) != self._entities.key:
                self._entities = _Entities(nodes_to_use)
            ents = self._entities
            now = time.monotonic()
            with_cold = now >= self._cold_due
            if with_cold:
                self._cold_due = now + self.cold_period
            wait_nsec = self._wait_nsec(timeout_nsec, deadline, now, with_cold, ents)
            ready = self._wait(self._candidates(ents, with_cold), ents, wait_nsec)
            if (yield from self._ready_handlers(ready)):
                yielded_work = True

            if not yielded_work and (timeout_nsec == 0 or deadline is not None and
                                     time.monotonic() >= deadline):
                raise TimeoutException()
        if self._is_shutdown:
            raise ShutdownException()
        if condition():
            raise ConditionReachedException()

    def _ready_tasks(self, nodes_to_use):
        """Yield the executor's tasks that may run now (not parked on a pending Future), then
        forget the finished ones; return whether any was yielded."""
        yielded = False
        with self._tasks_lock:
            tasks = list(self._tasks)
        if tasks:
            for task, entity, node in tasks:
                if (not task.executing() and not task.done() and
                        (node is None or node in nodes_to_use) and not parked(task)):
                    yielded = True
                    yield task, entity, node
            with self._tasks_lock:
                self._tasks = [t for t in self._tasks
                               if not t[0].done() and not t[0].cancelled()]
        return yielded

    def _wait_nsec(self, timeout_nsec, deadline, now, with_cold, ents):
        """Return how long to wait [ns]: -1 for ever, 0 not at all; no longer than until the
        cold services are due when they are not in this wait."""
        if timeout_nsec == 0:
            wait_nsec = 0
        elif deadline is None:
            wait_nsec = -1
        else:
            wait_nsec = max(0, int((deadline - now) * 1e9))
        if not with_cold and ents.cold:
            cold_nsec = max(0, int((self._cold_due - now) * 1e9))
            wait_nsec = cold_nsec if wait_nsec < 0 else min(wait_nsec, cold_nsec)
        return wait_nsec

    def _candidates(self, ents, with_cold):
        """Return the _Round of the entities whose callbacks may run now (the cold services
        with ``with_cold`` only); a guard condition triggered but not handled is triggered
        again, to be waited on again."""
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
        return _Round(subs, timers, clients, services, waitables, guards, own)

    def _wait(self, rnd, ents, wait_nsec):
        """Enter the handles of ``rnd`` (_Round), wait on them up to ``wait_nsec``; return
        ``rnd`` holding only the entities entered, with what is ready."""
        entered = []
        try:
            rnd.subs, rnd.clients = _enter(rnd.subs, entered), _enter(rnd.clients, entered)
            rnd.services, rnd.timers = (_enter(rnd.services, entered),
                                        _enter(rnd.timers, entered))
            rnd.guards = _enter(rnd.guards, entered)
            rnd.own = [g for g, _ in _enter([(g, None) for g in rnd.own], entered)]
            counts = NumberOfEntities(len(rnd.subs), len(rnd.guards) + len(rnd.own),
                                      len(rnd.timers), len(rnd.clients), len(rnd.services))
            rnd.waitables = _enter(rnd.waitables, entered, lambda wt: wt)
            for wt, _ in rnd.waitables:
                counts += ents.sizes[wt]
            if self._context.handle is None:
                raise RuntimeError('Cannot enter context if context is None')
            with self._context.handle:
                self._wait_on(rnd, counts, wait_nsec)
        finally:
            for handle in reversed(entered):
                handle.__exit__(None, None, None)
        return rnd

    def _wait_on(self, rnd, counts, wait_nsec):
        """Build the wait set of ``rnd``'s entered entities, wait, and note what is ready
        (handles entered, the context's too)."""
        wait_set = _rclpy.WaitSet(
            counts.num_subscriptions, counts.num_guard_conditions, counts.num_timers,
            counts.num_clients, counts.num_services, counts.num_events, self._context.handle)
        wait_set.clear_entities()
        for e, _ in rnd.subs:
            wait_set.add_subscription(e.handle)
        for e, _ in rnd.clients:
            wait_set.add_client(e.handle)
        for e, _ in rnd.services:
            wait_set.add_service(e.handle)
        for e, _ in rnd.timers:
            wait_set.add_timer(e.handle)
        for e, _ in rnd.guards:
            wait_set.add_guard_condition(e.handle)
        for g in rnd.own:
            wait_set.add_guard_condition(g.handle)
        for wt, _ in rnd.waitables:
            wt.add_to_wait_set(wait_set)

        self.waits += 1
        wait_set.wait(wait_nsec)
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()

        for kind in READY_KINDS:
            rnd.ready[kind] = set(wait_set.get_ready_entities(kind))
        for gc, _ in rnd.guards:
            if gc.handle.pointer in rnd.ready['guard_condition']:
                gc._executor_triggered = True
        rnd.ready_waitables = [(wt, node) for wt, node in rnd.waitables
                               if wt.is_ready(wait_set)]

    def _ready_handlers(self, rnd):
        """Yield a handler for every ready entity of ``rnd`` whose group lets it run, in
        rclpy's order (waitables, timers, subscriptions, guard conditions, clients,
        services); return whether any was yielded."""
        ready = rnd.ready
        order = (
            (rnd.ready_waitables, lambda w: True, self._take_waitable),
            (rnd.timers, lambda t: t.handle.pointer in ready['timer'] and
             t.handle.is_timer_ready(), self._take_timer),
            (rnd.subs, lambda s: s.handle.pointer in ready['subscription'],
             self._take_subscription),
            (rnd.guards, lambda g: g._executor_triggered, self._take_guard_condition),
            (rnd.clients, lambda c: c.handle.pointer in ready['client'], self._take_client),
            (rnd.services, lambda v: v.handle.pointer in ready['service'], self._take_service))
        yielded = False
        for pairs, is_ready, take in order:
            for entity, node in pairs:
                if is_ready(entity) and _can_run(entity):
                    yielded = True
                    yield self._make_handler(entity, node, take), entity, node
        return yielded


class _Deferring:
    """An executor whose services marked ``deferred`` are answered later (see the module
    docstring): their callback gets (request, header), the node answers with
    ``service.send_response(response, header)``."""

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
    """LeanExecutor with deferred services (see _Deferring)."""


class DeferringMultiThreadedExecutor(_Deferring, MultiThreadedExecutor):
    """MultiThreadedExecutor with deferred services (see _Deferring)."""
