"""The core's frames and transforms (REP 103/105), the camera's frustum, the heat map of a
decision, a team that grows, live reconfiguration, and what the nodes take from the schema."""

import math

from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest

from helpers import REPO
from viscover_ros.core import params as P
from viscover_ros.core import transforms as T

angles = st.floats(-math.pi, math.pi, allow_nan=False)
coords = st.floats(-100.0, 100.0, allow_nan=False)


@given(coords, coords, angles, coords, coords, angles)
def test_map_to_odom_composed_with_odom_gives_the_estimate(x, y, yaw, ox, oy, oyaw):
    t = T.map_to_odom((x, y, yaw), (ox, oy, oyaw)) @ T.planar(ox, oy, oyaw)
    got = T.planar_pose(t)
    assert got[:2] == pytest.approx((x, y), abs=1e-9)
    assert math.cos(got[2] - yaw) == pytest.approx(1.0, abs=1e-12)


def test_a_pose_in_odom_is_put_in_map_at_its_stamp():
    """pose_in: robot_0/odom 1 m east of map (then 2 m at t = 1 s), turned a quarter left; a goal
    1 m ahead of the odom origin is (1, 1) at t = 0 and (2, 1) at t = 1 s, facing +y + its yaw."""
    tree = T.TransformTree()
    tree.set('map', 'robot_0/odom', 0, T.planar(1.0, 0.0, math.pi / 2))
    tree.set('map', 'robot_0/odom', 10**9, T.planar(2.0, 0.0, math.pi / 2))
    tree.set('robot_0/odom', 'robot_0/base_link', 10**9, T.planar(0.0, 0.0, 0.0))
    goal = (1.0, 0.0, 0.25, 0.0)
    for stamp, x in ((0, 1.0), (10**9 // 2, 1.5), (10**9, 2.0), (None, 2.0)):
        got = T.pose_in(tree, 'map', 'robot_0/odom', goal, stamp)
        assert got == pytest.approx((x, 1.0, math.pi / 2 + 0.25)), stamp
    assert T.pose_in(tree, 'map', 'map', goal) == pytest.approx((1.0, 0.0, 0.25))
    with pytest.raises(T.TransformError, match='unknown'):
        T.pose_in(tree, 'map', 'robot_2/odom', goal)
    with pytest.raises(T.TransformError, match='yet'):
        T.pose_in(tree, 'map', 'robot_0/odom', goal, 2 * 10**9)


def test_optical_frame_axes_follow_rep_103():
    t = T.optical_in_camera()
    assert t[:3, 2] == pytest.approx([1, 0, 0])  # z (forward) along the body's x
    assert t[:3, 0] == pytest.approx([0, -1, 0])  # x (right) is the body's -y
    assert t[:3, 1] == pytest.approx([0, 0, -1])  # y (down) is the body's -z
    assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)
    # a point 5 m ahead of a robot at (2, 3) facing +y, seen in its optical frame
    t_map_opt = T.planar(2.0, 3.0, math.pi / 2) @ T.camera_mount(1.5) @ t
    assert T.apply(T.inverse(t_map_opt), [[2.0, 8.0, 1.5]])[0] == pytest.approx([0, 0, 5])


def test_tree_looks_up_along_the_chain_and_interpolates():
    tree = T.TransformTree()
    tree.set('map', 'r/odom', 0, T.planar(0.0, 0.0, 0.0))
    tree.set('map', 'r/odom', 2_000_000_000, T.planar(2.0, 0.0, math.pi / 2))
    tree.set('r/odom', 'r/base_link', 1_000_000_000, T.planar(1.0, 0.0, 0.0))
    tree.set('r/base_link', 'r/camera_link', 0, T.camera_mount(1.5), static=True)
    at = T.planar_pose(tree.lookup('map', 'r/odom', 1_000_000_000))
    assert at == pytest.approx((1.0, 0.0, math.pi / 4))  # halfway, slerped
    cam = tree.lookup('map', 'r/camera_link', 1_000_000_000)
    assert cam[:3, 3] == pytest.approx([1.0 + math.cos(math.pi / 4),
                                        math.sin(math.pi / 4), 1.5])
    # the inverse direction, and the newest common stamp of the dynamic edges
    back = tree.lookup('r/camera_link', 'map', 1_000_000_000)
    assert back @ cam == pytest.approx(np.eye(4))
    assert tree.newest('map', 'r/camera_link') == 1_000_000_000
    with pytest.raises(T.TransformError, match='no transform'):
        tree.lookup('map', 'r/base_link', 3_000_000_000)
    with pytest.raises(T.TransformError, match='unknown'):
        tree.lookup('map', 'other/base_link')
    tree.set('elsewhere', 'x', 0, np.eye(4))
    with pytest.raises(T.TransformError, match='not connected'):
        tree.lookup('map', 'x')


def test_odometer_counts_distance_and_turning():
    odo = T.Odometer()
    for pose in ((0, 0, 0), (3, 4, 0), (3, 4, math.pi / 2), (3, 4, -3.0)):
        odo.update(*pose)
    assert odo.distance == pytest.approx(5.0)
    assert odo.turning == pytest.approx(math.pi / 2 + (2 * math.pi - math.pi / 2 - 3.0))


def test_frustum_is_the_visibility_cone():
    from viscover_ros.core.visibility import Camera

    cam = Camera(fov_deg=40.0, delta_min=1.0, delta_max=20.0, height=1.5)
    pose = (3.0, -2.0, 0.7)
    seg = cam.frustum(pose, sides=16)
    assert seg.shape == (48, 2, 3)
    c, d = cam.centre(pose), cam.axis(pose[2])
    ends = seg.reshape(-1, 3) - c
    dist = np.linalg.norm(ends, axis=1)
    assert set(np.round(dist, 9)) == {1.0, 20.0}
    angle = np.degrees(np.arccos(ends @ d / dist))
    assert angle == pytest.approx(np.full(len(angle), 20.0))


def test_heat_map_of_a_decision_holds_its_goal(piazza, defaults):
    from viscover_ros.core.controller import CoverageController
    from viscover_ros.sim.episode import start_poses

    ctrl = CoverageController.from_params(piazza, defaults)
    pose = start_poses(piazza, 2, 10.0, 0)[0]
    cells, utility = ctrl.heat_map(0, pose)
    decision = ctrl.next_goal(0, pose)
    assert len(cells) == len(utility) > 100
    best = int(np.argmax(utility))
    assert utility[best] == pytest.approx(decision.utility, rel=1e-9, abs=1e-9)
    assert tuple(cells[best]) == decision.cell
    assert decision.candidates <= 8 * len(cells)


def test_a_robot_joins_with_its_own_stream_and_the_team_has_a_limit(piazza, defaults):
    from viscover_ros.core.controller import (
        CoverageController,
        generator,
        STREAM_RANDOM,
        TeamFull,
        UnknownRobot,
    )

    params = {**defaults, 'strategy': 'uncoordinated'}
    ctrl = CoverageController.from_params(piazza, params)
    assert ctrl.robot_ids == [0, 1]
    with pytest.raises(UnknownRobot, match='the team is 0, 1'):
        ctrl.record(7)
    ctrl.add_robot(7)
    assert ctrl.robot_ids == [0, 1, 7] and 7 in ctrl.own
    assert ctrl.rngs[7].random() == generator(params['seed'], STREAM_RANDOM, 7).random()
    with pytest.raises(TeamFull, match='3 robots'):
        ctrl.add_robot(9, limit=3)
    assert ctrl.add_robot(7, limit=3) is ctrl.records[7]  # one already in: no limit hit


def test_reconfigure_changes_the_next_decision(piazza, defaults):
    from viscover_ros.core.controller import CoverageController
    from viscover_ros.sim.episode import start_poses

    pose = start_poses(piazza, 2, 10.0, 0)[0]
    ctrl = CoverageController.from_params(piazza, defaults)
    before = ctrl.next_goal(0, pose)
    assert before.utility == pytest.approx(15.0 * before.reward - before.move_cost)
    ctrl.reconfigure({'alpha': 0.0, 'negative_utility': 'stop'})
    assert ctrl.next_goal(0, pose) is None  # no move is worth it, and the rule says stop
    ctrl.reconfigure({'negative_utility': 'move'})
    after = ctrl.next_goal(0, pose)
    assert after.utility == pytest.approx(-after.move_cost)
    assert after.move_cost <= before.move_cost  # the cheapest move wins when reward counts 0
    ctrl.reconfigure({'strategy': 'coordinated_plus', 'rotation_cost': 2.0})
    assert ctrl.strategy == 'coordinated_plus' and ctrl.planner.rotation_cost == 2.0
    with pytest.raises(ValueError, match='own map'):
        ctrl.reconfigure({'strategy': 'uncoordinated'})


def test_reconfigure_takes_the_reward_unit_and_the_random_strategy_live(piazza, defaults):
    """reward_scale and a switch between the random strategies reach the running planner."""
    from viscover_ros.core.controller import CoverageController
    from viscover_ros.sim.episode import start_poses
    pose = start_poses(piazza, 1, 10.0, 0)[0]
    ctrl = CoverageController.from_params(piazza, dict(defaults, robots=1))
    unit = ctrl.planner.reward_unit
    assert unit > 100.0  # a new view is worth hundreds of voxel rewards before the division
    view = ctrl.next_goal(0, pose)
    ctrl.reconfigure({'reward_scale': 'voxels'})
    assert ctrl.planner.reward_unit == 1.0
    plain = ctrl.next_goal(0, pose)
    assert plain.utility == pytest.approx(15.0 * plain.reward - plain.move_cost)
    # nothing seen yet: the best view is all unseen voxels, worth 1 in the view's unit
    assert view.reward == pytest.approx(1.0, rel=0.02)
    assert plain.reward == pytest.approx(unit, rel=0.02)
    ctrl.reconfigure({'strategy': 'random', 'reward_scale': 'view'})
    for _ in range(5):  # the paper's random arrives facing its travel: a principal heading
        d = ctrl.next_goal(0, pose)
        assert ctrl.planner.strategy == 'random' and d.cell != tuple(ctrl.grid.cell_of(pose[:2]))
        route = ctrl.planner.nav.route(pose[:2], d.goal[:2])
        last = np.subtract(route[-1], route[-2])  # the route's last segment
        off = np.angle(np.exp(1j * (d.goal[2] - math.atan2(last[1], last[0]))))
        assert abs(off) <= math.pi / 8 + 1e-9  # the nearest of the 8 principal headings
    ctrl.reconfigure({'strategy': 'random_heading'})
    assert ctrl.planner.strategy == 'random_heading'


def test_descriptors_carry_ranges_and_read_only_from_the_schema():
    from viscover_ros.ros.parameters import descriptor

    d = descriptor(P.BY_NAME['fov_deg'])
    assert d.read_only and d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 180.0 and 'open' in d.additional_constraints
    d = descriptor(P.BY_NAME['alpha'])
    assert not d.read_only and d.floating_point_range[0].to_value == math.inf
    d = descriptor(P.BY_NAME['robots'])
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 256)
    assert 'coordinated_plus' in descriptor(P.BY_NAME['strategy']).additional_constraints
    for p in P.PARAMS:
        assert '[' in descriptor(p).description or p.unit == ''


def test_record_topics_take_names_with_or_without_types():
    from viscover_ros.ros.nodes.recorder import parse_topics
    from viscover_ros.util.errors import ConfigError

    assert parse_topics('/map, /tf=tf2_msgs/msg/TFMessage,') == [
        ('/map', None), ('/tf', 'tf2_msgs/msg/TFMessage')]
    for bad in ('map', '/a//b', '/map=OccupancyGrid', '/map='):
        if bad == '/map=':
            assert parse_topics(bad) == [('/map', None)]
            continue
        with pytest.raises(ConfigError, match='record_topics'):
            parse_topics(bad)


def test_the_installed_rviz_config_is_the_generated_one():
    import yaml

    from viscover_ros.launch.rviz import rviz_config

    assert (REPO / 'config' / 'viscover.rviz').read_text() == rviz_config(2)
    doc = yaml.safe_load(rviz_config(5))
    names = [d['Name'] for d in doc['Visualization Manager']['Displays']]
    assert [f'robot_{r}' in names for r in range(5)] == [True] * 5
    assert 'TF' in names and doc['Visualization Manager']['Global Options'][
        'Fixed Frame'] == 'map'


def test_a_scene_by_name_resolves_in_the_package_from_any_folder(tmp_path, monkeypatch):
    from viscover_ros.scene.lookup import resolve_scene

    monkeypatch.chdir(tmp_path)
    for name in ('piazza', 'maps/piazza'):
        assert resolve_scene(name).resolve() == (REPO / 'maps' / 'piazza').resolve()
    (tmp_path / 'maps' / 'piazza').mkdir(parents=True)  # ./maps/ first
    assert resolve_scene('piazza').resolve() == (tmp_path / 'maps' / 'piazza').resolve()


@given(coords, coords, angles)
def test_a_planar_transform_message_is_the_general_one(x, y, yaw):
    from builtin_interfaces.msg import Time

    from viscover_ros.ros import convert

    fast = convert.planar_transform_msg(x, y, yaw, 'map', 'robot_0/odom', Time(sec=3))
    full = convert.transform_msg(T.planar(x, y, yaw), 'map', 'robot_0/odom', Time(sec=3))
    assert (fast.header, fast.child_frame_id) == (full.header, full.child_frame_id)
    a, b = fast.transform, full.transform
    assert (a.translation.x, a.translation.y, a.translation.z) == pytest.approx(
        (b.translation.x, b.translation.y, b.translation.z), abs=1e-12)
    qa = np.array([a.rotation.x, a.rotation.y, a.rotation.z, a.rotation.w])
    qb = np.array([b.rotation.x, b.rotation.y, b.rotation.z, b.rotation.w])
    assert abs(qa @ qb) == pytest.approx(1.0, abs=1e-12), 'the same rotation (q or -q)'


def test_viscover_nodes_add_no_default_qos_event_handlers():
    """rclpy's default incompatible-QoS handlers are waitables walked at every wake-up; the
    nodes' publishers and subscriptions have none unless one is asked for."""
    import rclpy
    from rclpy.context import Context
    from rclpy.event_handler import EventHandler, PublisherEventCallbacks
    from std_msgs.msg import String

    from ros_helpers import domain_id
    from viscover_ros.ros.graph import ViscoverNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    try:
        node = ViscoverNode('quiet', context=ctx, start_parameter_services=False)
        node.create_publisher(String, 'a', 1)
        node.create_subscription(String, 'b', lambda m: None, 1)
        assert not [w for w in node.waitables if isinstance(w, EventHandler)]
        node.create_publisher(String, 'c', 1, event_callbacks=PublisherEventCallbacks(
            incompatible_qos=lambda e: None))
        assert [w for w in node.waitables if isinstance(w, EventHandler)], 'asked for: kept'
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
