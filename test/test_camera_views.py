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
