"""Managed (lifecycle) nodes as nav2 has them: the coverage_controller, camera_sim and
diffdrive_sim are ``ManagedNode``s.

A managed node follows the ROS 2 node lifecycle (design.ros2.org/articles/node_lifecycle.html)
with rclpy's state machine and its standard services (``<node>/change_state``, ``get_state``,
``get_available_states``, ``get_available_transitions``, ``get_transition_graph``):

    unconfigured  made, its parameters declared and checked (a bad one ends the process, exit 2)
    inactive      configure: the node built what it serves and publishes from its current
                  parameters (``configure()``); its timers stand still, and what it is asked
                  is refused with the reason (each node says how: ``is_active``)
    active        activate: the timers run (``activate()``), it serves and publishes
    cleanup       back to unconfigured: every entity made since configure is destroyed and its
                  files closed (``release()``); a later configure builds again from the
                  parameters of then (a parameter change while unconfigured takes effect there)
    shutdown      finalized: as cleanup, then nothing more

With ``autostart`` (the default: a hand-started ``ros2 run`` line works on its own) the node
configures and activates itself as it starts, as launch_ros's ``autostart`` does; a failure to
configure then ends the process as a bad parameter does. ``viscover launch`` sets autostart
false and starts viscover's ``lifecycle_manager`` (nodes/lifecycle_manager.py), which brings
them up in order and brings back a node that was restarted.

With signing on, ``change_state`` carries no signature (lifecycle_msgs), so a managed node
refuses every transition asked through it, with the reason, and takes them from
``<node>/change_state_signed`` (viscover_interfaces/srv/SignedChangeState), signed with the team
key (ros/signing.py, stream ``lifecycle``): someone on the domain can read a node's state, not
change it. Its own autostart and a stop signal (spin.py) are not remote and need no signature.
The parameter services alike: with signing on a change through set_parameters is refused and
``<node>/set_parameters_signed`` (viscover_interfaces/srv/SignedSetParameters, stream
``parameters``) takes it, checked as set_parameters would check it.
"""

from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.parameter import Parameter

from viscover_interfaces.srv import SignedChangeState, SignedSetParameters
from viscover_ros.ros import signing
from viscover_ros.ros.graph import ViscoverNode
from viscover_ros.util import keys
from viscover_ros.util.errors import ConfigError

INACTIVE = 'inactive: '  # what a configured, inactive node's refusal begins with (ask again)
UNSIGNED_CHANGE = 'signing is on: lifecycle_msgs/ChangeState carries no signature; ask ' \
                  'change_state_signed (viscover lifecycle_manager)'
UNSIGNED_PARAMETERS = 'signing is on: no parameter change through the parameter services ' \
                      '(rcl_interfaces/SetParameters carries no signature)'
NO_KEY = 'signing is on and this node has no key_file: it takes no remote transition'
LABELS = {Transition.TRANSITION_CONFIGURE: 'configure',
          Transition.TRANSITION_CLEANUP: 'cleanup',
          Transition.TRANSITION_ACTIVATE: 'activate',
          Transition.TRANSITION_DEACTIVATE: 'deactivate',
          Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: 'shutdown',
          Transition.TRANSITION_INACTIVE_SHUTDOWN: 'shutdown',
          Transition.TRANSITION_ACTIVE_SHUTDOWN: 'shutdown'}


class ManagedNode(LifecycleNodeMixin, ViscoverNode):
    """A ViscoverNode with the lifecycle (see the module).

    A subclass declares its parameters in its constructor (``self.params``, with ``signing``
    and ``autostart``), then calls ``self.bring_up()``; it implements ``configure()`` (build
    everything from the parameters; raise to fail, a ConfigError with the reason), and may
    implement ``activate()``, ``deactivate()`` and ``release()`` (close files: cleanup and
    shutdown; also the process's end while configured). ``is_active`` says whether it serves.
    Its ``close()`` (spin.py) reaches ``release()`` only while configured, and its
    ``teardown()`` destroys its action servers then.
    """

    def __init__(self, node_name, **kwargs):
        ViscoverNode.__init__(self, node_name, **kwargs)
        # the lifecycle services in their own group: a transition waits for nothing else
        LifecycleNodeMixin.__init__(self, callback_group=MutuallyExclusiveCallbackGroup())
        self.is_active = False
        self.configured = False
        self.failure = None  # the exception of the last configure that failed
        self._owned = None  # [(kind, entity)] made since configure (None: not tracking)
        self._managed_timers = []  # the timers made since configure: they run while active
        self._building = False
        self._team_signing = None
        self._signed = False  # a change of set_parameters_signed is being applied

    # ------------------------------------------------------------------ bring-up

    def bring_up(self):
        """Set up the signed transitions, then with ``autostart`` configure and activate; a
        configure that fails raises its exception (the process ends as on a bad parameter)."""
        p = self.params
        # a node with signing on and no key (a simulator started by hand) can check no
        # signature: it takes no remote transition at all, only its own autostart's
        self._keyless = p['signing'] and not p['key_file']
        self._team_signing = signing.TeamSigning.from_params(
            {**p, 'signing': False} if self._keyless else p)
        if p['signing']:
            self._service_change_state.callback = self._refuse_unsigned
        group = self._service_get_state.callback_group
        ViscoverNode.create_service(self, SignedChangeState, '~/change_state_signed',
                                    self._signed_change_state, callback_group=group)
        ViscoverNode.create_service(self, SignedSetParameters, '~/set_parameters_signed',
                                    self._signed_set_parameters, callback_group=group)
        if self.params['autostart']:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise self.failure or RuntimeError(f'{self.get_name()}: configure failed')
            if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError(f'{self.get_name()}: activate failed')

    def _refuse_unsigned(self, request, response):
        label = LABELS.get(request.transition.id, request.transition.label or '?')
        self.get_logger().warning(f'change_state ({label}) refused: {UNSIGNED_CHANGE}',
                                  throttle_duration_sec=5.0)
        response.success = False
        return response

    def _refusal(self, request, stream, service):
        """Return why a signed request on ``stream`` (for ``service``) is refused, logged
        ('refused: <why> (signed team traffic)'), or None when it is the team's, for this node."""
        why = NO_KEY if self._keyless else self._team_signing.check(request, stream, keys.TEAM)
        if why is None and request.node != self.get_fully_qualified_name():
            why = f'signed for {request.node!r}, not {self.get_fully_qualified_name()!r}'
        if why is None:
            return None
        self.get_logger().warning(f'{service} refused: {why}', throttle_duration_sec=5.0)
        return f'refused: {why} (signed team traffic)'

    def _signed_change_state(self, request, response):
        """change_state_signed: a transition signed with the team key, for this node."""
        refused = self._refusal(request, signing.LIFECYCLE, 'change_state_signed')
        if refused is not None:
            response.success = False
            response.message = refused
            return response
        transition = int(request.transition)
        if transition in (Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                          Transition.TRANSITION_INACTIVE_SHUTDOWN,
                          Transition.TRANSITION_ACTIVE_SHUTDOWN):
            result = self.trigger_shutdown()
        elif transition in LABELS:
            result = {Transition.TRANSITION_CONFIGURE: self.trigger_configure,
                      Transition.TRANSITION_CLEANUP: self.trigger_cleanup,
                      Transition.TRANSITION_ACTIVATE: self.trigger_activate,
                      Transition.TRANSITION_DEACTIVATE: self.trigger_deactivate}[transition]()
        else:
            response.success = False
            response.message = f'no transition {transition}'
            return response
        response.success = result == TransitionCallbackReturn.SUCCESS
        if not response.success:
            state = self._state_machine.current_state[1]
            response.message = (f'{LABELS[transition]} failed: {self.failure}'
                                if self.failure is not None else
                                f'{LABELS[transition]} not possible from {state}')
        return response

    def lifecycle_label(self):
        """Return the lifecycle state's label ('unconfigured', 'inactive', 'active', ...)."""
        return self._state_machine.current_state[1]

    # ------------------------------------------------------------------ parameters

    def check_parameters(self, changed, merged):
        """Refuse a live change through the parameter services when signing is on (they
        carry no signature): it comes through set_parameters_signed. A subclass adds its own
        rules after calling this."""
        if self._team_signing is not None and self.params['signing'] and not self._signed:
            raise ConfigError(f'{UNSIGNED_PARAMETERS} ({self.get_name()}/'
                              f'set_parameters_signed takes them, signed by the team key)')

    def _signed_set_parameters(self, request, response):
        """set_parameters_signed: a change signed with the team key, for this node; each
        parameter checked as through set_parameters."""
        refused = self._refusal(request, signing.PARAMETERS, 'set_parameters_signed')
        if refused is not None:
            response.results = [SetParametersResult(successful=False, reason=refused)
                                for _ in request.parameters]
            return response
        self._signed = True
        try:
            response.results = self.set_parameters(
                [Parameter.from_parameter_msg(p) for p in request.parameters])
        finally:
            self._signed = False
        return response

    # ------------------------------------------------------------------ transitions

    def on_configure(self, state):
        self.failure = None
        self._owned, self._managed_timers, self._building = [], [], True
        try:
            self.configure()
        except Exception as exc:  # a bad value or scene: said, and back to unconfigured
            self.failure = exc
            self.get_logger().error(f'configure failed: {exc}')
            self._building = False
            self._destroy_owned()
            return TransitionCallbackReturn.FAILURE
        self._building = False
        for timer in self._managed_timers:
            timer.cancel()  # still until activated
        self.configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        for timer in self._managed_timers:
            timer.reset()
        self.is_active = True
        self.activate()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        self.is_active = False
        self.deactivate()
        for timer in self._managed_timers:
            timer.cancel()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        self._release_all()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        if self.is_active:
            self.is_active = False
            self.deactivate()
        self._release_all()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        self.is_active = False
        self._release_all()
        return TransitionCallbackReturn.SUCCESS

    def _release_all(self):
        if self.configured:
            self.configured = False
            try:
                self.release()
            finally:
                self._destroy_owned()

    def _destroy_owned(self):
        owned, self._owned, self._managed_timers = self._owned or [], None, []
        for kind, entity in reversed(owned):
            if kind == 'waitable':
                destroy = getattr(entity, 'destroy', None)
                destroy() if destroy is not None else self.remove_waitable(entity)
            else:
                getattr(self, f'destroy_{kind}')(entity)

    # ------------------------------------------------------------------ hooks

    def configure(self):
        """Build what the node serves and publishes (its subclass)."""
        raise NotImplementedError

    def activate(self):
        """The node serves from now on (its timers already run)."""

    def deactivate(self):
        """The node stops serving (its timers stop after this)."""

    def release(self):
        """Close what configure opened (files): cleanup, shutdown, the process's end."""

    def close(self):
        """spin.py's close at the process's end: release() while configured."""
        if self.configured:
            self.release()

    def teardown(self):
        """spin.py's teardown (under its watchdog): destroy the action servers made since
        configure."""
        kept = []
        for kind, entity in self._owned or ():
            if kind == 'waitable' and hasattr(entity, 'destroy'):
                entity.destroy()
            else:
                kept.append((kind, entity))
        if self._owned is not None:
            self._owned = kept

    # ------------------------------------------------------------------ entities

    def _own(self, kind, entity):
        if getattr(self, '_owned', None) is not None:  # rclpy's Node.__init__ makes some first
            self._owned.append((kind, entity))
        return entity

    def create_publisher(self, *args, **kwargs):
        return self._own('publisher', super().create_publisher(*args, **kwargs))

    def create_subscription(self, *args, **kwargs):
        return self._own('subscription', super().create_subscription(*args, **kwargs))

    def create_service(self, *args, **kwargs):
        return self._own('service', super().create_service(*args, **kwargs))

    def create_client(self, *args, **kwargs):
        return self._own('client', super().create_client(*args, **kwargs))

    def create_guard_condition(self, *args, **kwargs):
        return self._own('guard_condition', super().create_guard_condition(*args, **kwargs))

    def create_timer(self, *args, **kwargs):
        timer = self._own('timer', super().create_timer(*args, **kwargs))
        if getattr(self, '_owned', None) is not None:
            self._managed_timers.append(timer)
            if not self.is_active and not self._building:
                timer.cancel()  # made while inactive (a live rate change): runs from activate
        return timer

    def destroy_timer(self, timer):
        if timer in self._managed_timers:
            self._managed_timers.remove(timer)
        if self._owned is not None:
            self._owned = [(k, e) for k, e in self._owned if e is not timer]
        return super().destroy_timer(timer)

    def add_waitable(self, waitable):
        super().add_waitable(waitable)
        self._own('waitable', waitable)
