"""lifecycle_manager: brings viscover's managed nodes up and down, as nav2_lifecycle_manager.

Serves      ~/manage_nodes   nav2_msgs/srv/ManageLifecycleNodes: STARTUP (configure, then
                             activate every node), PAUSE (deactivate), RESUME (activate),
                             RESET (deactivate, cleanup), SHUTDOWN (deactivate, cleanup,
                             shutdown), CONFIGURE, CLEANUP; success false when a node refused
                             or did not answer within transition_timeout (the log says which)
            ~/is_active      std_srvs/srv/Trigger: success true when every node was brought up
                             and, at the last check, each was active

Parameters managed_nodes (fully qualified names, commas between them, in order), bringup (the
STARTUP at start: nav2's autostart), lifecycle_check_period, transition_timeout, and the signing
ones. A transition goes to the nodes in order (configure, activate: first to last; deactivate,
cleanup, shutdown: last to first). Activate and deactivate go one node at a time, so the last
(the controller, in viscover launch's list) serves only once the others are active and stops
serving before them; configure, cleanup and shutdown go to every node without waiting for one
node's answer before asking the next, since each loads or frees in its own process. The manager
waits for every answer before the next transition. With signing on it asks each node's
``change_state_signed`` (viscover_interfaces/srv/SignedChangeState, signed with the team key:
key_file), else the standard ``change_state`` (lifecycle_msgs/srv/ChangeState), so that with
signing off it also manages any lifecycle node, and nav2's own manager manages viscover's.

It follows each node's ``transition_event`` (every transition, whoever asked for it), and every
lifecycle_check_period looks at the graph for the processes publishing it (nav2's bond, from
the graph: a local query, no call; a 16-robot team's manager spent 7 s of CPU in 119 s asking
every node's get_state each second): a new process, or a node whose state is unknown, is asked
its ``get_state``. A node found unconfigured while the system is active (the launcher restarted
a controller that died, and it came back unconfigured, which it announces by no event) is
configured and activated again, alone; a node that left the graph is reported lost once, and
the others go on (nav2 would reset them all: a team keeps driving while its controller is
restarted).
"""

import queue
import threading
import time

from lifecycle_msgs.msg import State, Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetState
from nav2_msgs.srv import ManageLifecycleNodes
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from std_srvs.srv import Trigger

from viscover_interfaces.srv import SignedChangeState
from viscover_ros.ros import signing
from viscover_ros.ros.answers import Answers
from viscover_ros.ros.graph import ViscoverNode
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.rclpy_ext import DeferredService
from viscover_ros.ros.spin import spin_node
from viscover_ros.util import keys
from viscover_ros.util.errors import ConfigError

UP = (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE)
# one node at a time, in order: the last node (the controller) serves only once the others do,
# and stops serving first; configure and cleanup go to every node at once
ONE_BY_ONE = (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE)
GOAL = {Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
        Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
        Transition.TRANSITION_DEACTIVATE: State.PRIMARY_STATE_INACTIVE,
        Transition.TRANSITION_CLEANUP: State.PRIMARY_STATE_UNCONFIGURED,
        Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: State.PRIMARY_STATE_FINALIZED}
NAMES = {Transition.TRANSITION_CONFIGURE: 'configure', Transition.TRANSITION_ACTIVATE: 'activate',
         Transition.TRANSITION_DEACTIVATE: 'deactivate', Transition.TRANSITION_CLEANUP: 'cleanup',
         Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: 'shutdown'}
# a state's shutdown transition (lifecycle_msgs numbers one per state)
SHUTDOWN_FROM = {State.PRIMARY_STATE_UNCONFIGURED: Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                 State.PRIMARY_STATE_INACTIVE: Transition.TRANSITION_INACTIVE_SHUTDOWN,
                 State.PRIMARY_STATE_ACTIVE: Transition.TRANSITION_ACTIVE_SHUTDOWN}
FIRST_ANSWER = 5.0  # [s] then a missing answer is looked for in the node's state
WAIT_LOG = 5.0  # [s] between two "waiting for" lines while a node is not there yet


def parse_names(text):
    """Return the node names of ``text`` (commas between them), each fully qualified; raise
    ConfigError naming one that is not."""
    names = [n.strip() for n in text.split(',') if n.strip()]
    for name in names:
        if not name.startswith('/') or name.endswith('/') or '//' in name:
            raise ConfigError(f'managed_nodes: {name!r} is not a fully qualified node name '
                              f'(/name or /namespace/name)')
    if len(set(names)) != len(names):
        raise ConfigError('managed_nodes: a node is named twice')
    return names


class Managed:
    """One managed node as the manager sees it: its clients and its last known state."""

    def __init__(self, node, name, group, signed):
        self.name = name
        self.get_state = node.create_client(GetState, f'{name}/get_state', callback_group=group)
        self.change = (node.create_client(SignedChangeState, f'{name}/change_state_signed',
                                          callback_group=group) if signed else
                       node.create_client(ChangeState, f'{name}/change_state',
                                          callback_group=group))
        self.state = None  # the lifecycle_msgs State id last read, None before any
        self.lost = False
        self.instances = frozenset()  # endpoint gids of its transition_event publisher
        self.topic = f'{name}/transition_event'
        # every transition the node makes, whoever asked for it: its state without a call
        node.create_subscription(TransitionEvent, self.topic, self._event, 10,
                                 callback_group=group)

    def _event(self, msg):
        self.state = int(msg.goal_state.id)


class LifecycleManagerNode(ViscoverNode):
    """nav2_lifecycle_manager's job for viscover's managed nodes (see the module)."""

    def __init__(self, **kwargs):
        super().__init__('lifecycle_manager', **kwargs)
        self.params = p = declare_parameters(self, 'lifecycle_manager')
        self.names = parse_names(p['managed_nodes'])
        self.signing = signing.TeamSigning.from_params(p)
        if self.signing.enabled and not self.signing.holds(keys.TEAM):
            raise ConfigError(f'{p["key_file"]}: the lifecycle manager needs the team key')
        self.clients_group = ReentrantCallbackGroup()
        self.nodes = [Managed(self, n, self.clients_group, self.signing.enabled)
                      for n in self.names]
        self.system_active = False
        self.stopping = threading.Event()
        group = MutuallyExclusiveCallbackGroup()
        # a command waits for the nodes' answers: it runs in the manager's thread and is
        # answered from there (a deferred service), so one executor thread serves the rest
        self.commands = queue.Queue()
        self.manage_service = DeferredService(
            self, ManageLifecycleNodes, '~/manage_nodes',
            lambda request, call: self.commands.put((request, call)), Answers(self),
            callback_group=group)
        self.create_service(Trigger, '~/is_active', self.is_active_callback,
                            callback_group=group)
        self.thread = threading.Thread(target=self._run, name='lifecycle_manager', daemon=True)
        self.thread.start()
        self.get_logger().info(f'managing {len(self.nodes)} nodes: {", ".join(self.names)}')

    # ------------------------------------------------------------------ commands

    def run_command(self, request):
        """Run a manage_nodes command (the manager's thread); return its response."""
        response = ManageLifecycleNodes.Response()
        commands = {ManageLifecycleNodes.Request.STARTUP: self.startup,
                    ManageLifecycleNodes.Request.PAUSE: self.pause,
                    ManageLifecycleNodes.Request.RESUME: self.resume,
                    ManageLifecycleNodes.Request.RESET: self.reset,
                    ManageLifecycleNodes.Request.SHUTDOWN: self.shutdown,
                    ManageLifecycleNodes.Request.CONFIGURE:
                        lambda: self.transition_all(Transition.TRANSITION_CONFIGURE),
                    ManageLifecycleNodes.Request.CLEANUP:
                        lambda: self.transition_all(Transition.TRANSITION_CLEANUP)}
        command = commands.get(request.command)
        if command is None:
            self.get_logger().error(f'manage_nodes: no command {request.command}')
            response.success = False
            return response
        response.success = bool(command())
        return response

    def is_active_callback(self, request, response):
        response.success = self.system_active and all(
            m.state == State.PRIMARY_STATE_ACTIVE for m in self.nodes)
        response.message = ', '.join(f'{m.name}: {self._label(m.state)}' for m in self.nodes)
        return response

    def startup(self):
        self.get_logger().info('bringing up the managed nodes')
        ok = all(self.transition_all(t) for t in UP)
        self.system_active = ok
        self.get_logger().info('the managed nodes are active' if ok else
                               'bring-up failed: the managed nodes are not all active')
        return ok

    def pause(self):
        self.system_active = False
        return self.transition_all(Transition.TRANSITION_DEACTIVATE)

    def resume(self):
        self.system_active = self.transition_all(Transition.TRANSITION_ACTIVATE)
        return self.system_active

    def reset(self):
        self.system_active = False
        return (self.transition_all(Transition.TRANSITION_DEACTIVATE)
                and self.transition_all(Transition.TRANSITION_CLEANUP))

    def shutdown(self):
        self.system_active = False
        ok = self.transition_all(Transition.TRANSITION_DEACTIVATE)
        ok = self.transition_all(Transition.TRANSITION_CLEANUP) and ok
        return self.transition_all(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN) and ok

    # ------------------------------------------------------------------ transitions

    def transition_all(self, transition):
        """Ask every node for ``transition`` (in order, or the reverse going down) and wait
        for all; a node already in its goal state is left alone, and so is an active node
        asked to configure (a manager the launcher restarted brings up a team that is up
        already: it adopts the active nodes and configures only the others). Return True
        when all are there."""
        order = self.nodes if transition in UP else list(reversed(self.nodes))
        at_once = transition not in ONE_BY_ONE
        asked = []
        ok = True
        for m in order:
            # its state first (a manager just restarted discovers the nodes' services)
            if not self._wait_service(m.get_state):
                return False
            self.refresh(m)
            if m.state == GOAL[transition] or (transition == Transition.TRANSITION_CONFIGURE
                                               and m.state == State.PRIMARY_STATE_ACTIVE):
                continue  # (configured and active: a manager restarted finds the team up)
            if not self._wait_service(m.change):
                return False
            asked.append((m, self._ask(m, transition)))
            if not at_once:
                ok = self._settled(asked.pop(), transition) and ok
        for item in asked:
            ok = self._settled(item, transition) and ok
        return ok

    def _settled(self, item, transition):
        m, future = item
        why = self._settle(m, transition, future)
        if why:
            self.get_logger().error(f'{m.name}: {NAMES[transition]} failed: {why}')
        return not why

    def _settle(self, m, transition, future):
        """Wait until ``m`` has made ``transition`` (asked with ``future``); return '' then,
        else why not. DDS may drop the answer to a call made just after the service appeared:
        an answer that does not come within FIRST_ANSWER is looked for in the node's state
        instead, and the transition is asked again if the node is still where it was."""
        deadline = time.monotonic() + self.params['transition_timeout']
        before = m.state
        answer = self._result(future, min(FIRST_ANSWER, self.params['transition_timeout']))
        while answer is None and time.monotonic() < deadline and not self.stopping.is_set():
            state = self.refresh(m, 1.0)
            if state == GOAL[transition]:
                return ''
            left = deadline - time.monotonic()
            if state == before and left > 0:  # not begun: the request was lost
                answer = self._result(self._ask(m, transition), left)
            else:
                self.stopping.wait(0.1)  # transitioning (a configure loading its scene)
        self.refresh(m)
        if answer is None:
            return 'no answer within transition_timeout'
        if not answer.success:
            return getattr(answer, 'message', '') or 'refused'
        return ''

    def _ask(self, m, transition):
        if transition == Transition.TRANSITION_UNCONFIGURED_SHUTDOWN:
            transition = SHUTDOWN_FROM.get(m.state, transition)
        if self.signing.enabled:
            request = SignedChangeState.Request(transition=transition, node=m.name)
            return m.change.call_async(self.signing.sign(request, keys.TEAM))
        request = ChangeState.Request()
        request.transition.id = transition
        return m.change.call_async(request)

    def refresh(self, m, timeout=None):
        """Read ``m``'s state (get_state); None when it does not answer."""
        timeout = self.params['transition_timeout'] if timeout is None else timeout
        if not m.get_state.service_is_ready():
            m.state = None
            return None
        answer = self._result(m.get_state.call_async(GetState.Request()), timeout)
        m.state = None if answer is None else int(answer.current_state.id)
        return m.state

    def _wait_service(self, client):
        """Wait for ``client``'s service while the node runs; False at a stop."""
        last = 0.0
        while not self.stopping.is_set():
            if client.wait_for_service(timeout_sec=0.5):
                return True
            if time.monotonic() - last > WAIT_LOG:
                last = time.monotonic()
                self.get_logger().info(f'waiting for {client.srv_name}')
        return False

    def _result(self, future, timeout):
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout) or self.stopping.is_set():
            future.cancel()
            return None
        return future.result()

    @staticmethod
    def _label(state):
        return {None: 'unknown', State.PRIMARY_STATE_UNCONFIGURED: 'unconfigured',
                State.PRIMARY_STATE_INACTIVE: 'inactive', State.PRIMARY_STATE_ACTIVE: 'active',
                State.PRIMARY_STATE_FINALIZED: 'finalized'}.get(state, f'transitioning ({state})')

    # ------------------------------------------------------------------ the watch

    def _run(self):
        """The manager's thread: the bring-up, then the commands and the checks in turn."""
        if self.params['bringup']:
            self.startup()
        period = self.params['lifecycle_check_period']
        due = time.monotonic() + period
        while not self.stopping.is_set():
            try:
                request, call = self.commands.get(timeout=max(due - time.monotonic(), 0.0))
            except queue.Empty:
                self.check()
                due = time.monotonic() + period
                continue
            self.manage_service.answer(self.run_command(request), call)

    def check(self):
        """Follow every node: its instances in the graph (the publishers of its
        transition_event, one per running process; a call only when they change or its state
        is unknown), and its state from its transition events; bring back up one that came
        back unconfigured (a restarted node starts there without an event)."""
        for m in self.nodes:
            instances = frozenset(bytes(i.endpoint_gid) for i in
                                  self.get_publishers_info_by_topic(m.topic))
            if not instances:
                if not m.lost and m.state is not None:
                    m.lost = True
                    self.get_logger().warning(f'{m.name} left the graph: lost')
                m.instances, m.state = instances, None
                continue
            if instances - m.instances or m.state is None:  # a new process, or never read
                m.state = self.refresh(m, timeout=period_timeout(self.params))
            m.instances = instances
            if m.state is None:
                continue
            if m.lost:
                m.lost = False
                self.get_logger().info(f'{m.name} is back ({self._label(m.state)})')
            if self.system_active and m.state == State.PRIMARY_STATE_UNCONFIGURED:
                self.get_logger().info(f'{m.name} is unconfigured (restarted): bringing it up')
                for transition in UP:
                    why = self._settle(m, transition, self._ask(m, transition))
                    if why:
                        self.get_logger().error(f'{m.name}: {NAMES[transition]} failed: {why}')
                        break

    def request_stop(self, reason):
        self.stopping.set()

    def close(self):
        self.stopping.set()
        self.thread.join(timeout=2.0)


def period_timeout(p):
    """Return how long a check's get_state may take [s]: the period, at most 1 s."""
    return min(p['lifecycle_check_period'], 1.0)


def main(args=None):
    """Run the lifecycle_manager node."""
    return spin_node(LifecycleManagerNode, args)  # one thread: the waits are the manager's


if __name__ == '__main__':
    raise SystemExit(main())
