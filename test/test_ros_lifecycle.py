"""The managed nodes as nav2's are (ros/lifecycle.py) and the lifecycle manager that brings them
up (nodes/lifecycle_manager.py), through their real services, with signing on and off.

Signed graph: a coverage_controller, a camera_sim and robot 0's diffdrive_sim started with
autostart false, and a lifecycle_manager without bring-up. They wait unconfigured; an unsigned
change_state and badly signed change_state_signed requests change nothing; the manager's
STARTUP brings them up; set_parameters is refused, set_parameters_signed by the team key takes
a change (checked as set_parameters checks it) and one signed by another key is refused; PAUSE
makes each refuse what it is asked (with the reason an explorer
retries on), RESUME serves again, a controller killed and restarted unconfigured is brought back
by the manager alone, and RESET takes them down.

Unsigned graph: the standard lifecycle_msgs/ChangeState (what any ROS 2 lifecycle manager
calls) deactivates the controller, which still takes a view sent to it, and takes a simulator
and the camera through cleanup and configure: the robot stays where it
drove to, and the camera's next view does not reuse a step the controller already holds.
"""

import math

import pytest

from ros_helpers import (
    call,
    domain_id,
    PIAZZA,
    Processes,
    requires_ros,
    ros_context,
    sim_params,
    spin_until,
    team_keys,
    wait_for,
)

pytestmark = [pytest.mark.ros, requires_ros]

MANAGED = ['/robot_0/diffdrive_sim', '/camera_sim', '/coverage_controller']
UNCONFIGURED, INACTIVE, ACTIVE = 1, 2, 3  # lifecycle_msgs/msg/State ids


def _state(ex, node, name, timeout=20.0):
    """Return ``name``'s lifecycle state id (get_state), None without an answer in time."""
    from lifecycle_msgs.srv import GetState

    client = node.create_client(GetState, f'{name}/get_state')
    try:
        if not spin_until(ex, client.service_is_ready, timeout):
            return None
        future = client.call_async(GetState.Request())
        if not spin_until(ex, future.done, timeout):
            return None  # DDS may drop the answer to a call made as the service appeared
        return future.result().current_state.id
    finally:
        node.destroy_client(client)


def _wait_state(ex, node, name, want, timeout=30.0):
    got = []

    def there():
        got.append(_state(ex, node, name, 2.0))
        return got[-1] == want
    assert spin_until(ex, there, timeout), f'{name}: state {got[-1:]} not {want}'


def _start_graph(procs, params, key=None, robot_key=None, manager=True):
    """Start the three managed nodes (autostart false) and the manager (no bring-up)."""
    common = ['--params-file', str(params), '-p', 'autostart:=false']
    common += ['-p', f'key_file:={key}'] if key else ['-p', 'signing:=false']
    started = {
        'controller': procs.start('viscover_ros.ros.nodes.coverage_controller', *common),
        'camera': procs.start('viscover_ros.ros.nodes.camera_sim', *common),
        'sim': procs.start('viscover_ros.ros.nodes.diffdrive_sim', *common, '-r',
                           '__ns:=/robot_0', name='diffdrive_sim_0')}
    if manager:
        started['manager'] = procs.start(
            'viscover_ros.ros.nodes.lifecycle_manager', '--params-file', str(params),
            '-p', f'managed_nodes:={",".join(MANAGED)}', '-p', 'bringup:=false',
            '-p', 'lifecycle_check_period:=0.5',
            *(['-p', f'key_file:={key}'] if key else ['-p', 'signing:=false']))
    return started


@pytest.fixture
def signed_graph(tmp_path):
    params = tmp_path / 'params.yaml'
    sim_params(params, robots=1)
    key, team = team_keys(tmp_path / 'keys', robots=1)
    other, _ = team_keys(tmp_path / 'other_keys', robots=1)
    domain = domain_id()
    procs = Processes(domain, tmp_path)
    started = _start_graph(procs, params, key)
    yield domain, procs, started, params, key, team, other
    for name in ('manager', 'sim', 'camera', 'controller'):
        procs.stop(started[name])
    procs.close()


def _manage(ex, node, command):
    from nav2_msgs.srv import ManageLifecycleNodes

    client = node.create_client(ManageLifecycleNodes, '/lifecycle_manager/manage_nodes')
    try:
        return call(ex, client, ManageLifecycleNodes.Request(command=command), 90.0).success
    finally:
        node.destroy_client(client)


def _next_goal(ex, node, team):
    from viscover_interfaces.srv import NextGoal
    from viscover_ros.ros import convert

    client = node.create_client(NextGoal, '/robot_0/next_goal')
    try:
        req = NextGoal.Request(robot_id=0, observations_sent=0)
        req.pose = convert.pose_stamped(0.0, 0.0, 0.0, 'map', node.get_clock().now().to_msg())
        return call(ex, client, team.sign(req, 0), 30.0)
    finally:
        node.destroy_client(client)


def test_a_signed_team_is_brought_up_paused_resumed_and_respawned_by_its_manager(signed_graph):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from nav2_msgs.action import NavigateToPose
    from nav2_msgs.srv import ManageLifecycleNodes
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.action import ActionClient
    from std_srvs.srv import Trigger

    from viscover_interfaces.srv import SignedChangeState, SignedSetParameters
    from viscover_ros.ros import convert
    from viscover_ros.ros.lifecycle import INACTIVE as INACTIVE_TEXT
    from viscover_ros.ros.signing import TeamSigning
    from viscover_ros.util import keys

    domain, procs, started, params, key, team, other = signed_graph
    cmd = ManageLifecycleNodes.Request
    with ros_context(domain) as (_, node, ex):
        for name in MANAGED:  # made, waiting for a manager
            _wait_state(ex, node, name, UNCONFIGURED)
        # anyone on the domain: the unsigned standard service changes nothing
        change = node.create_client(ChangeState, '/coverage_controller/change_state')
        req = ChangeState.Request()
        req.transition.id = Transition.TRANSITION_CONFIGURE
        assert call(ex, change, req).success is False
        signed = node.create_client(SignedChangeState,
                                    '/coverage_controller/change_state_signed')
        stranger = TeamSigning(keys.load(other))
        forged = stranger.sign(SignedChangeState.Request(
            transition=Transition.TRANSITION_CONFIGURE, node='/coverage_controller'), keys.TEAM)
        answer = call(ex, signed, forged)
        assert answer.success is False and 'bad_signature' in answer.message
        elsewhere = team.sign(SignedChangeState.Request(
            transition=Transition.TRANSITION_CONFIGURE, node='/camera_sim'), keys.TEAM)
        answer = call(ex, signed, elsewhere)
        assert answer.success is False and '/camera_sim' in answer.message
        assert _state(ex, node, '/coverage_controller') == UNCONFIGURED
        # the manager brings them up in order
        assert _manage(ex, node, cmd.STARTUP)
        for name in MANAGED:
            assert _state(ex, node, name) == ACTIVE
        is_active = node.create_client(Trigger, '/lifecycle_manager/is_active')
        assert call(ex, is_active, Trigger.Request()).success
        assert _next_goal(ex, node, team).success
        # parameters: set_parameters carries no signature either
        alpha = Parameter(name='alpha', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                             double_value=7.5))
        plain = node.create_client(SetParameters, '/coverage_controller/set_parameters')
        result = call(ex, plain, SetParameters.Request(parameters=[alpha])).results[0]
        assert not result.successful and 'signing is on' in result.reason
        camera = node.create_client(SetParameters, '/camera_sim/set_parameters')
        resend = Parameter(name='observation_resend', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=9.0))
        result = call(ex, camera, SetParameters.Request(parameters=[resend])).results[0]
        assert not result.successful and 'signing is on' in result.reason
        signed_set = node.create_client(SignedSetParameters,
                                        '/coverage_controller/set_parameters_signed')
        forged = stranger.sign(SignedSetParameters.Request(
            parameters=[alpha], node='/coverage_controller'), keys.TEAM)
        result = call(ex, signed_set, forged).results[0]
        assert not result.successful and 'bad_signature' in result.reason
        get = node.create_client(GetParameters, '/coverage_controller/get_parameters')
        assert call(ex, get, GetParameters.Request(names=['alpha'])).values[0].double_value \
            == 15.0
        request = team.sign(SignedSetParameters.Request(parameters=[alpha],
                                                        node='/coverage_controller'), keys.TEAM)
        result = call(ex, signed_set, request).results[0]
        assert result.successful, result.reason
        assert call(ex, get, GetParameters.Request(names=['alpha'])).values[0].double_value \
            == 7.5
        alpha.value.double_value = -1.0  # signed, and checked as set_parameters checks
        result = call(ex, signed_set, team.sign(SignedSetParameters.Request(
            parameters=[alpha], node='/coverage_controller'), keys.TEAM)).results[0]
        assert not result.successful and 'alpha' in result.reason
        # paused: each refuses what it is asked, saying so
        assert _manage(ex, node, cmd.PAUSE)
        for name in MANAGED:
            assert _state(ex, node, name) == INACTIVE
        assert call(ex, is_active, Trigger.Request()).success is False
        answer = _next_goal(ex, node, team)
        assert answer.success is False and answer.message.startswith(INACTIVE_TEXT)
        nav = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
        assert spin_until(ex, nav.server_is_ready, 20.0)
        goal = NavigateToPose.Goal()
        goal.pose = convert.pose_stamped(0.0, 0.0, 0.0, 'map', node.get_clock().now().to_msg())
        sent = nav.send_goal_async(goal)
        assert spin_until(ex, sent.done, 20.0) and not sent.result().accepted
        assert _manage(ex, node, cmd.RESUME)
        assert _next_goal(ex, node, team).success
        # a controller killed, restarted by its supervisor unconfigured: the manager alone
        # brings it back
        procs.stop(started['controller'], timeout=0.0)
        started['controller'] = procs.start(
            'viscover_ros.ros.nodes.coverage_controller', '--params-file', str(params),
            '-p', 'autostart:=false', '-p', f'key_file:={key}', name='controller_again')
        _wait_state(ex, node, '/coverage_controller', ACTIVE, 60.0)
        assert wait_for(lambda: 'is unconfigured (restarted): bringing it up' in
                        started['manager'].log_path.read_text(), 10.0)
        assert _next_goal(ex, node, team).success
        assert _manage(ex, node, cmd.RESET)
        for name in MANAGED:
            assert _state(ex, node, name) == UNCONFIGURED
        nav.destroy()


def test_the_standard_change_state_reconfigures_an_unsigned_robot_where_it_stands(tmp_path):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient
    from test_ros_citizen import _free_cell_towards

    from viscover_interfaces.msg import NavStatus, ObservationAck
    from viscover_interfaces.srv import Observe
    from viscover_ros.ros import convert
    from viscover_ros.ros.observation_sender import ACK_QOS
    from viscover_ros.ros.qos import STATUS
    from viscover_ros.scene.model import Scene

    params = tmp_path / 'params.yaml'
    x, y = sim_params(params, robots=1)
    domain = domain_id()
    procs = Processes(domain, tmp_path)
    started = _start_graph(procs, params, manager=False)
    scene = Scene.load(PIAZZA)
    try:
        with ros_context(domain) as (_, node, ex):
            status = []
            node.create_subscription(NavStatus, '/robot_0/nav_status', status.append, STATUS)

            def go(name, *transitions):
                client = node.create_client(ChangeState, f'{name}/change_state')
                for t in transitions:
                    req = ChangeState.Request()
                    req.transition.id = t
                    assert call(ex, client, req, 60.0).success, f'{name}: transition {t}'
                node.destroy_client(client)

            up = (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE)
            down = (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP)
            for name in MANAGED:
                go(name, *up)
                assert _state(ex, node, name) == ACTIVE
            observe = node.create_client(Observe, '/robot_0/observe')

            def view():
                answer = []
                assert spin_until(ex, lambda: answer.append(call(ex, observe, Observe.Request()))
                                  or answer[-1].success, 30.0), answer[-1].message
                return answer[-1].step
            first = view()
            # an inactive controller still takes the views sent to it, in their order (held
            # back, one would be fused after the decision it was to inform)
            go('/coverage_controller', Transition.TRANSITION_DEACTIVATE)
            assert _state(ex, node, '/coverage_controller') == INACTIVE
            acks = []
            node.create_subscription(ObservationAck, '/observations/ack', acks.append, ACK_QOS)
            second = view()
            assert spin_until(ex, lambda: any(a.robot_id == 0 and a.next_step > second
                                              for a in acks), 10.0), 'not held while inactive'
            go('/coverage_controller', Transition.TRANSITION_ACTIVATE)
            nav = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
            assert spin_until(ex, nav.server_is_ready, 20.0)
            gx, gy = _free_cell_towards(scene, (x, y), 6.0)
            goal = NavigateToPose.Goal()
            goal.pose = convert.pose_stamped(gx, gy, 0.0, 'map', node.get_clock().now().to_msg())
            sent = nav.send_goal_async(goal)
            assert spin_until(ex, sent.done, 20.0) and sent.result().accepted
            done = sent.result().get_result_async()
            assert spin_until(ex, done.done, 120.0)
            assert spin_until(ex, lambda: status[-1].status != NavStatus.ACTIVE, 5.0)
            there = convert.planar_pose(status[-1].pose)
            odometer = status[-1].distance_m
            assert math.hypot(there[0] - x, there[1] - y) > 1.0
            for name in ('/robot_0/diffdrive_sim', '/camera_sim'):
                go(name, *down)
                assert _state(ex, node, name) == UNCONFIGURED
                go(name, *up)
            status.clear()
            assert spin_until(ex, lambda: status, 10.0)
            again = convert.planar_pose(status[-1].pose)
            assert again == pytest.approx(there, abs=1e-9)
            assert status[-1].distance_m == pytest.approx(odometer)
            assert view() == second + 1 == first + 2  # no step the controller already holds
            nav.destroy()
    finally:
        for name in ('sim', 'camera', 'controller'):
            status_code = procs.stop(started[name])
            assert status_code == 0, started[name].log_path.read_text()[-2000:]
        procs.close()


def test_a_managed_node_keeps_every_timer_and_attribute_rclpy_gave_its_node():
    """ManagedNode's own state must not replace rclpy's: a ``_timers`` of its own, reset at
    configure, once hid the node's timers from the executor (a fleet's timer, made before
    configure, never fired). A timer made before configure is still the node's after
    configure and cleanup; each attribute rclpy's Node and LifecycleNodeMixin set keeps its
    type; a timer made by configure is destroyed by cleanup."""
    import rclpy
    from rclpy.context import Context
    from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

    from viscover_ros.ros.lifecycle import ManagedNode

    class Probe(ManagedNode):
        def configure(self):
            self.made = self.create_timer(10.0, lambda: None)

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    try:
        plain = LifecycleNode('plain', context=ctx)
        ours = Probe('probe', context=ctx)
        for name in vars(plain):
            assert type(getattr(ours, name)) is type(getattr(plain, name)), name
        before = ours.create_timer(10.0, lambda: None)
        assert ours.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert before in list(ours.timers) and ours.made in list(ours.timers)
        assert ours.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert ours.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert ours.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert before in list(ours.timers) and ours.made not in list(ours.timers)
        plain.destroy_node()
        ours.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
