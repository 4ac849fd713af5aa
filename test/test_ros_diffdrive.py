"""diffdrive_sim as a real process: its battery is spent by turning as turn_energy says (on
goal_pose and through NavigateToPose), and its status carries the localisation estimate beside
the true pose (issue 8)."""

import math

import pytest

from ros_helpers import domain_id, Processes, requires_ros, ros_context, sim_params, spin_until

pytestmark = [pytest.mark.ros, requires_ros]

TURN_ENERGY = 1.0  # [m/rad]: a turn of a right angle spends 1.57 m of battery
BATTERY = 2.0  # [m]


@pytest.fixture
def sim(tmp_path):
    """A diffdrive_sim process at a free cell of the piazza, noise off; yields its domain."""
    params = tmp_path / 'params.yaml'
    x, y = sim_params(params, turn_energy=TURN_ENERGY, max_travel=BATTERY)
    domain = domain_id()
    procs = Processes(domain, tmp_path)
    proc = procs.start('viscover_ros.ros.nodes.diffdrive_sim', '--params-file', str(params),
                       '-r', '__ns:=/robot_0')
    yield domain, (x, y), proc
    status = procs.stop(proc)
    procs.close()
    assert status == 0, proc.log_path.read_text()[-2000:]


def test_a_turn_in_place_spends_the_battery_turn_energy_says(sim):
    from action_msgs.msg import GoalStatus
    from geometry_msgs.msg import PoseStamped
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient

    from viscover_interfaces.msg import NavStatus
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import RELIABLE, STATUS

    domain, (x, y), _ = sim
    with ros_context(domain) as (_, node, executor):
        got = []
        node.create_subscription(NavStatus, '/robot_0/nav_status', got.append, STATUS)
        pub = node.create_publisher(PoseStamped, '/robot_0/goal_pose', RELIABLE)
        assert spin_until(executor, lambda: got and pub.get_subscription_count() > 0, 30.0)

        def goal(seq, yaw):
            pub.publish(convert.pose_stamped(x, y, yaw, 'map', node.get_clock().now().to_msg()))
            terminal = (NavStatus.SUCCEEDED, NavStatus.ABORTED, NavStatus.REJECTED)
            assert spin_until(executor, lambda: any(
                m.goal_seq == seq and m.status in terminal for m in got), 30.0), got[-1:]
            return next(m for m in got if m.goal_seq == seq and m.status in terminal)

        first = goal(1, math.pi / 2)  # a right angle on the spot: 1.571 m of the 2 m
        assert first.status == NavStatus.SUCCEEDED
        assert first.distance_m == 0.0
        assert first.turning_rad == pytest.approx(math.pi / 2, abs=1e-9)
        # the estimate is published beside the true pose (equal with the noise off)
        assert convert.planar_pose(first.estimate) == pytest.approx(
            convert.planar_pose(first.pose), abs=1e-9)
        second = goal(2, math.pi)  # another right angle: only 0.429 m of battery is left
        assert second.status == NavStatus.ABORTED and 'battery' in second.message
        assert second.turning_rad == pytest.approx(BATTERY / TURN_ENERGY, abs=1e-9)
        third = goal(3, 0.0)
        assert third.status == NavStatus.REJECTED and third.message.startswith('battery')
        # the action the explorer drives with says so too: aborted, naming the battery
        client = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
        assert spin_until(executor, client.server_is_ready, 30.0)
        request = NavigateToPose.Goal()
        request.pose = convert.pose_stamped(x, y, math.pi, 'map', node.get_clock().now().to_msg())
        sent = client.send_goal_async(request)
        assert spin_until(executor, sent.done, 30.0) and sent.result().accepted
        done = sent.result().get_result_async()
        assert spin_until(executor, done.done, 30.0)
        assert done.result().status == GoalStatus.STATUS_ABORTED
        assert done.result().result.error_msg.startswith('battery')
