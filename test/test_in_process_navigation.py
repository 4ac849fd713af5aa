"""In-process navigation (ros/fleet.py's InProcessNavigation, the explorers of a fleet) drives a
simulator exactly as its navigate_to_pose action does: two simulators of one fleet at the same
start with the noise off, one driven through the action and one by direct calls, end each goal
with the same status, message and pose, both give feedback, a goal in a frame TF does not
connect is aborted by both, and a cancel stops both where they are."""

import os

import pytest

from ros_helpers import domain_id, requires_ros, sim_params, spin_until

pytestmark = [pytest.mark.ros, requires_ros]


@pytest.fixture
def fleet(tmp_path):
    """Yield (executor, sim_action, sim_local, action_client, node) in a private context."""
    from nav2_msgs.action import NavigateToPose
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.context import Context

    from viscover_ros.ros.executor import LeanExecutor
    from viscover_ros.ros.fleet import Fleet
    from viscover_ros.ros.graph import ViscoverNode
    from viscover_ros.ros.nodes.diffdrive_sim import DiffDriveSimNode

    params = tmp_path / 'params.yaml'
    x, y = sim_params(params, robots=2, max_travel=40.0)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    group = Fleet()
    sims = [DiffDriveSimNode(fleet=group, context=ctx, cli_args=[
        '--ros-args', '--params-file', str(params), '-r', f'__ns:=/robot_{i}',
        '-p', f'robot_id:={i}']) for i in range(2)]
    node = ViscoverNode('nav_test', context=ctx)
    client = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
    ex = LeanExecutor(context=ctx)
    for n in (*sims, node):
        ex.add_node(n)
    try:
        assert spin_until(ex, client.server_is_ready, 20)
        yield ex, sims[0], sims[1], client, node, group, (x, y)
    finally:
        ex.shutdown()
        client.destroy()
        for n in (*sims, node):
            if hasattr(n, 'action'):
                n.action.destroy()
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _goal(x, y, yaw, frame='map'):
    from builtin_interfaces.msg import Time
    from nav2_msgs.action import NavigateToPose

    from viscover_ros.ros import convert

    goal = NavigateToPose.Goal()
    goal.pose = convert.pose_stamped(x, y, yaw, frame, Time())
    return goal


def _drive(ex, nav, goal, cancel_after=None):
    """Send ``goal`` through ``nav`` (ActionClient or InProcessNavigation); return (accepted,
    status, error_msg, feedback count)."""
    feedback = []
    sent = nav.send_goal_async(goal, feedback_callback=feedback.append)
    assert spin_until(ex, sent.done, 10)
    handle = sent.result()
    if not handle.accepted:
        return False, None, None, 0
    result = handle.get_result_async()
    if cancel_after is not None:
        assert spin_until(ex, lambda: len(feedback) >= cancel_after, 20)
        handle.cancel_goal_async()
    assert spin_until(ex, result.done, 30)
    res = result.result()
    return True, res.status, res.result.error_msg, len(feedback)


def test_direct_calls_drive_the_robot_as_the_action_does(fleet):
    from action_msgs.msg import GoalStatus
    import numpy as np

    ex, sim_a, sim_b, client, node, group, (x, y) = fleet
    local = group.navigation('/robot_1/navigate_to_pose')
    assert local is not None and local.sim is sim_b
    assert group.navigation('/robot_9/navigate_to_pose') is None
    for gx, gy, yaw in ((x + 2.0, y, 0.0), (x + 2.0, y + 1.5, 1.5), (x, y, 3.0)):
        a = _drive(ex, client, _goal(gx, gy, yaw))
        b = _drive(ex, local, _goal(gx, gy, yaw))
        assert a[:3] == b[:3], (a, b)
        assert a[3] >= 1 and b[3] >= 1  # feedback both ways
        np.testing.assert_allclose(sim_a.pose, sim_b.pose, atol=1e-9)
        assert sim_a.distance == pytest.approx(sim_b.distance, abs=1e-9)
    assert a[1] in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED)

    # aborted the same way: a goal in a frame TF does not connect (each robot's is
    # robot_<i>/odom), accepted then aborted with TF_ERROR and the reason (bt_navigator's way)
    a = _drive(ex, client, _goal(x, y, 0.0, 'odom'))
    b = _drive(ex, local, _goal(x, y, 0.0, 'odom'))
    assert a[:2] == b[:2] == (True, GoalStatus.STATUS_ABORTED)
    for got in (a, b):
        assert got[2].startswith("TF error: goal frame 'odom': no transform from 'odom'"), got
    assert sim_a.goal_seq == sim_b.goal_seq

    # a cancel stops the robot short of the goal, cancelled
    far = (x + 6.0, y + 4.0, 0.0)
    a = _drive(ex, client, _goal(*far), cancel_after=2)
    b = _drive(ex, local, _goal(*far), cancel_after=2)
    assert a[1] == b[1] == GoalStatus.STATUS_CANCELED
    for sim in (sim_a, sim_b):
        assert np.hypot(sim.pose[0] - far[0], sim.pose[1] - far[1]) > 0.1
