"""camera_sim on one executor thread: its views are taken by its views thread, so a view that
waits for its robot at rest is answered once the robot's nav_status (taken meanwhile by the
executor's thread) says so, and a view that fails is answered all the same (success false)."""

import os

import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros, spin_until, team_keys

pytestmark = [pytest.mark.ros, requires_ros]


@pytest.fixture
def camera(tmp_path):
    """Yield (executor, camera node, test node, observe client, nav_status publisher)."""
    import rclpy
    from rclpy.context import Context

    from viscover_interfaces.msg import NavStatus, Observation
    from viscover_interfaces.srv import Observe
    from viscover_ros.ros.graph import ViscoverNode
    from viscover_ros.ros.nodes.camera_sim import CameraSimNode
    from viscover_ros.ros.qos import OBSERVATIONS, STATUS
    from viscover_ros.ros.rclpy_ext import make_executor

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    key, _ = team_keys(tmp_path / 'keys')
    cam = CameraSimNode(context=ctx, cli_args=['--ros-args', '-p', f'scene:={PIAZZA}',
                                               '-p', 'robots:=1', '-p', f'key_file:={key}'])
    # the camera gives views once the coverage controller follows its observations
    ctl = ViscoverNode('coverage_controller', context=ctx)
    views = []
    ctl.create_subscription(Observation, '/observations', views.append, OBSERVATIONS)
    status = ctl.create_publisher(NavStatus, '/robot_0/nav_status', STATUS)
    client = ctl.create_client(Observe, '/robot_0/observe')
    ex = make_executor(context=ctx)
    for n in (cam, ctl):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: client.service_is_ready() and cam.controller_listening()
                          and status.get_subscription_count() == 1, 20)
        yield ex, cam, ctl, client, status, views
    finally:
        cam.close()
        ex.shutdown()
        for n in (cam, ctl):
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _status(node, code, x):
    from viscover_interfaces.msg import NavStatus
    from viscover_ros.ros import convert

    msg = NavStatus(status=code, message='test')
    msg.header.frame_id = 'map'
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.pose = convert.pose_msg(x, 0.5, 0.0)
    msg.estimate = convert.pose_msg(x, 0.5, 0.0)
    return msg


def test_a_view_waits_for_the_robot_at_rest_while_the_executor_takes_its_status(camera):
    from viscover_interfaces.msg import NavStatus
    from viscover_interfaces.srv import Observe

    ex, cam, ctl, client, status, views = camera
    status.publish(_status(ctl, NavStatus.ACTIVE, 0.0))  # driving
    assert spin_until(ex, lambda: cam.robots[0].status == NavStatus.ACTIVE, 10)
    answer = client.call_async(Observe.Request())
    spin_until(ex, answer.done, 0.5)
    assert not answer.done()  # it waits for the robot at rest (REST_TIMEOUT 3 s)
    status.publish(_status(ctl, NavStatus.SUCCEEDED, 1.5))  # at rest, 1.5 m further
    assert spin_until(ex, answer.done, 10)
    resp = answer.result()
    assert resp.success and resp.step == 0
    assert resp.camera_pose.pose.position.x == pytest.approx(1.5)  # from where it came to rest
    assert spin_until(ex, lambda: len(views) == 1, 10)
    assert views[0].camera_pose.position.x == pytest.approx(1.5)


def test_a_view_that_fails_is_answered_all_the_same(camera):
    from viscover_interfaces.msg import NavStatus
    from viscover_interfaces.srv import Observe

    ex, cam, ctl, client, status, views = camera
    status.publish(_status(ctl, NavStatus.SUCCEEDED, 0.0))
    assert spin_until(ex, lambda: cam.robots[0].status == NavStatus.SUCCEEDED, 10)

    def broken(robot, request, response):
        raise RuntimeError('a broken view')
    cam.observe_callback = broken
    answer = client.call_async(Observe.Request())
    assert spin_until(ex, answer.done, 10)
    assert not answer.result().success and 'a broken view' in answer.result().message
    del cam.observe_callback  # the node goes on: the next view is taken
    answer = client.call_async(Observe.Request())
    assert spin_until(ex, answer.done, 10) and answer.result().success


def test_a_restarted_camera_sends_again_the_views_never_acknowledged(tmp_path):
    """A camera with step_dir records each view it sends until the controller acknowledges it;
    one started again (the same step_dir) sends those views again, the same messages, until an
    acknowledgement, which empties the record."""
    import rclpy
    from rclpy.context import Context

    from viscover_interfaces.msg import NavStatus, Observation, ObservationAck
    from viscover_interfaces.srv import Observe
    from viscover_ros.ros.graph import ViscoverNode
    from viscover_ros.ros.nodes.camera_sim import CameraSimNode
    from viscover_ros.ros.observation_sender import ACK_QOS
    from viscover_ros.ros.qos import OBSERVATIONS, STATUS
    from viscover_ros.ros.rclpy_ext import make_executor
    from viscover_ros.runs import camera_steps

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    key, team = team_keys(tmp_path / 'keys')
    steps = tmp_path / 'run'
    args = ['--ros-args', '-p', f'scene:={PIAZZA}', '-p', 'robots:=1', '-p', f'key_file:={key}',
            '-p', f'step_dir:={steps}', '-p', 'observation_resend:=0.5']
    ctl = ViscoverNode('coverage_controller', context=ctx)  # takes views, acknowledges none
    views = []
    ctl.create_subscription(Observation, '/observations', views.append, OBSERVATIONS)
    status = ctl.create_publisher(NavStatus, '/robot_0/nav_status', STATUS)
    acks = ctl.create_publisher(ObservationAck, '/observations/ack', ACK_QOS)
    client = ctl.create_client(Observe, '/robot_0/observe')
    ex = make_executor(context=ctx)
    ex.add_node(ctl)
    cams = []
    try:
        cam = CameraSimNode(context=ctx, cli_args=args)
        cams.append(cam)
        ex.add_node(cam)
        assert spin_until(ex, lambda: client.service_is_ready() and cam.controller_listening()
                          and status.get_subscription_count() == 1, 20)
        for x in (0.0, 2.0):
            status.publish(_status(ctl, NavStatus.SUCCEEDED, x))
            assert spin_until(ex, lambda x=x: cam.robots[0].pose == (x, 0.5, 0.0), 10)
            answer = client.call_async(Observe.Request())
            assert spin_until(ex, answer.done, 10) and answer.result().success
        assert spin_until(ex, lambda: {int(v.step) for v in views} == {0, 1}, 10)
        sent = {int(v.step): v for v in reversed(views)}  # the first copy of each
        assert [v.step for v in camera_steps.read_record(steps, 0)[1]] == [0, 1]
        # the camera dies (its sender's buffer with it); another starts from the record
        ex.remove_node(cam)
        cam.close()
        cams.remove(cam)
        cam.destroy_node()
        views.clear()
        cam = CameraSimNode(context=ctx, cli_args=args)
        cams.append(cam)
        ex.add_node(cam)
        assert spin_until(ex, lambda: {int(v.step) for v in views} == {0, 1}, 20)
        assert cam.robots[0].step == 2 and cam.sender.pending(0) == 2
        for again in views[:2]:
            first = sent[int(again.step)]
            for name in ('header', 'robot_id', 'step', 'camera_pose', 'distance_m',
                         'turning_rad', 'points'):  # the signature is made afresh
                assert getattr(again, name) == getattr(first, name), name
            assert again.signature.timestamp > first.signature.timestamp
        assert spin_until(ex, lambda: len(views) >= 4, 10)  # resent until acknowledged
        ack = ObservationAck(robot_id=0, next_step=2, received_until=2)
        acks.publish(team.sign(ack, 0))
        assert spin_until(ex, lambda: cam.sender.pending(0) == 0, 10)
        assert spin_until(ex, lambda: camera_steps.read_record(steps, 0) == (2, []), 10)
    finally:
        for cam in cams:
            cam.close()
        ex.shutdown()
        for n in [*cams, ctl]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
