"""diffdrive_sim as a real process: its battery is spent by turning as turn_energy says (on
goal_pose and through NavigateToPose), and its status carries the localisation estimate beside
the true pose (issue 8)."""

import math
import re

import pytest

from ros_helpers import (
    domain_id,
    PIAZZA,
    Processes,
    requires_ros,
    ros_context,
    sim_params,
    spin_until,
)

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


@pytest.fixture
def noisy_sim(tmp_path):
    """A diffdrive_sim process at a free cell of the piazza with odometry noise (alphas 0.2) and
    amcl (the Stage model: the reading drifts, the body moves as commanded); yields (domain,
    start (x, y))."""
    params = tmp_path / 'params.yaml'
    x, y = sim_params(params, max_travel=200.0)
    # the node's own section outranks -p (a /** override): the noise goes in the file
    params.write_text(re.sub(r'odom_alpha(\d): 0.0', r'odom_alpha\1: 0.2', params.read_text()))
    domain = domain_id()
    procs = Processes(domain, tmp_path)
    proc = procs.start('viscover_ros.ros.nodes.diffdrive_sim', '--params-file', str(params),
                       '-r', '__ns:=/robot_0')
    yield domain, (x, y)
    status = procs.stop(proc)
    procs.close()
    assert status == 0, proc.log_path.read_text()[-2000:]


def _tf_tree(node, seen):
    """Subscribe ``node`` to /tf and /tf_static into a core TransformTree; return it, and keep
    in ``seen`` [(stamp [ns], parent, child)] of every dynamic edge received."""
    from tf2_msgs.msg import TFMessage

    from viscover_ros.core import transforms as T
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import TF, TF_STATIC_SUB

    tree = T.TransformTree()

    def take(msg, static):
        for parent, child, stamp, t in convert.transform_edges(msg):
            tree.set(parent, child, stamp, t, static)
            if not static:
                seen.append((stamp, parent, child))

    node.create_subscription(TFMessage, '/tf', lambda m: take(m, False), TF)
    node.create_subscription(TFMessage, '/tf_static', lambda m: take(m, True), TF_STATIC_SUB)
    return tree


def test_tf_is_the_belief_and_the_truth_hangs_apart_as_nav2_publishes_them(noisy_sim):
    """REP 105 as nav2 has it: odom -> base_link is the odometry reading (/robot_0/odom), map ->
    odom the localiser's correction, so map -> base_link is the estimate (nav_status, the
    action's feedback) at every tick; the truth is ground_truth and map ->
    robot_0/ground_truth/base_link, centimetres away after some driving with the noise on."""
    from nav2_msgs.action import NavigateToPose
    from nav_msgs.msg import Odometry
    from rclpy.action import ActionClient
    from test_ros_citizen import _free_cell_towards

    from viscover_interfaces.msg import NavStatus
    from viscover_ros.core import transforms as T
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import RELIABLE, STATUS
    from viscover_ros.scene.model import Scene

    domain, (x, y) = noisy_sim
    scene = Scene.load(PIAZZA)
    with ros_context(domain) as (_, node, ex):
        status, odom, truth, edges, feedback = [], [], [], [], []
        tree = _tf_tree(node, edges)
        node.create_subscription(NavStatus, '/robot_0/nav_status', status.append, STATUS)
        node.create_subscription(Odometry, '/robot_0/odom', odom.append, RELIABLE)
        node.create_subscription(Odometry, '/robot_0/ground_truth', truth.append, RELIABLE)
        client = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
        assert spin_until(ex, lambda: client.server_is_ready() and status and odom, 30.0)
        pose = (x, y, 0.0)
        apart = 0.0
        for leg in range(4):  # there and back twice: the reading drifts, amcl corrects
            gx, gy = _free_cell_towards(scene, (x, y), 8.0) if leg % 2 == 0 else (x, y)
            goal = NavigateToPose.Goal()
            goal.pose = convert.pose_stamped(gx, gy, 0.0, 'map', node.get_clock().now().to_msg())
            sent = client.send_goal_async(goal, feedback_callback=feedback.append)
            assert spin_until(ex, sent.done, 30.0) and sent.result().accepted
            done = sent.result().get_result_async()
            assert spin_until(ex, done.done, 120.0)
            # the goal's last status went out before its result, on another topic: it may
            # arrive after it
            assert spin_until(ex, lambda: status[-1].status != NavStatus.ACTIVE, 5.0)
            last = status[-1]
            assert spin_until(ex, lambda: odom and truth and odom[-1].header.stamp.sec > 0, 5.0)
            pose = convert.planar_pose(last.pose)
            estimate = convert.planar_pose(last.estimate)
            apart = max(apart, math.hypot(pose[0] - estimate[0], pose[1] - estimate[1]))
        # at rest: every stream of this instant agrees, once each has caught up with the last
        # status (under load /tf, odom and ground_truth may arrive behind it: other topics)
        rest = convert.stamp_ns(status[-1].header.stamp)
        assert spin_until(ex, lambda: (
            any(s >= rest and c == 'robot_0/base_link' for s, _, c in edges)
            and any(s >= rest and c == 'robot_0/ground_truth/base_link' for s, _, c in edges)
            and convert.stamp_ns(odom[-1].header.stamp) >= rest
            and convert.stamp_ns(truth[-1].header.stamp) >= rest), 10.0)
        got = T.planar_pose(tree.lookup('map', 'robot_0/base_link'))
        assert got == pytest.approx(convert.planar_pose(status[-1].estimate), abs=1e-6)
        reading = T.planar_pose(tree.lookup('robot_0/odom', 'robot_0/base_link'))
        assert reading == pytest.approx(convert.planar_pose(odom[-1].pose.pose), abs=1e-6)
        assert odom[-1].header.frame_id == 'robot_0/odom'
        true = T.planar_pose(tree.lookup('map', 'robot_0/ground_truth/base_link'))
        assert true == pytest.approx(convert.planar_pose(status[-1].pose), abs=1e-6)
        assert true == pytest.approx(convert.planar_pose(truth[-1].pose.pose), abs=1e-6)
        # the estimate is not the truth: the noise made them centimetres apart
        assert apart > 0.02, f'estimate and truth only {apart:.4f} m apart'
        assert math.hypot(got[0] - true[0], got[1] - true[1]) > 1e-4
        # on the way: each feedback's current_pose is TF's map -> base_link of its tick (the
        # feedback goes out right after the /tf of the same step)
        checked = 0
        for fb in feedback:
            t = convert.stamp_ns(fb.feedback.current_pose.header.stamp)
            tick = max((s for s, _, c in edges if c == 'robot_0/base_link' and s <= t),
                       default=None)
            if tick is None or t - tick > 20 * 10**6:  # [ns] not the same step's /tf
                continue
            belief = T.planar_pose(tree.lookup('map', 'robot_0/base_link', tick))
            assert belief == pytest.approx(
                convert.planar_pose(fb.feedback.current_pose.pose), abs=1e-6)
            checked += 1
        assert checked > 10, f'{checked} feedbacks beside their /tf'


def test_goals_in_any_frame_tf_connects_are_driven_and_others_aborted_with_tf_error(
        noisy_sim):
    """NavigateToPose as nav2's bt_navigator takes it: a goal in robot_0/odom at a stamp (or in
    robot_0/base_link, stamp 0: the latest) is put in map through TF and driven; a goal in a
    frame TF does not know, or with an empty frame_id, is accepted and then aborted with
    TF_ERROR and a reason naming the frame."""
    from action_msgs.msg import GoalStatus
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient

    from viscover_interfaces.msg import NavStatus
    from viscover_ros.core import transforms as T
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import STATUS

    domain, _ = noisy_sim
    with ros_context(domain) as (_, node, ex):
        status, edges = [], []
        tree = _tf_tree(node, edges)
        node.create_subscription(NavStatus, '/robot_0/nav_status', status.append, STATUS)
        client = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
        assert spin_until(ex, lambda: client.server_is_ready() and status and edges, 30.0)

        def drive(x, y, yaw, frame, stamp):
            goal = NavigateToPose.Goal()
            goal.pose = convert.pose_stamped(x, y, yaw, frame, convert.time_msg(stamp))
            sent = client.send_goal_async(goal)
            assert spin_until(ex, sent.done, 30.0)
            assert sent.result().accepted, 'nav2 accepts a goal that is a pose'
            done = sent.result().get_result_async()
            assert spin_until(ex, done.done, 60.0)
            return done.result()

        # the odom frame's origin is the start: 2 m ahead of it, at the newest /tf's stamp
        stamp = max(s for s, _, c in edges if c == 'robot_0/odom')
        want = T.pose_in(tree, 'map', 'robot_0/odom', (2.0, 0.0, 0.5, 0.0), stamp)
        res = drive(2.0, 0.0, 0.5, 'robot_0/odom', stamp)
        assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.error_msg
        goal = status[-1].goal
        assert goal.header.frame_id == 'map'
        assert convert.planar_pose(goal.pose) == pytest.approx(want, abs=1e-6)
        # 1 m behind where the robot believes it is, at the latest transforms
        res = drive(-1.0, 0.0, 0.0, 'robot_0/base_link', 0)
        assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.error_msg
        for frame, words in (('nowhere', ("'nowhere'", 'unknown')), ('', ('empty',))):
            res = drive(0.0, 0.0, 0.0, frame, node.get_clock().now().nanoseconds)
            assert res.status == GoalStatus.STATUS_ABORTED
            assert res.result.error_code == NavigateToPose.Result.TF_ERROR
            assert all(w in res.result.error_msg for w in words), res.result.error_msg
