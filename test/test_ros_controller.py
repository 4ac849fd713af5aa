"""The coverage_controller node as a client sees it: real processes, real DDS on loopback.

The client code here uses only what docs/ros-interface.md documents: the service
/coverage/next_goal (viscover_interfaces/srv/NextGoal), the topic /observations
(viscover_interfaces/msg/Observation, reliable) and /coverage/stats
(viscover_interfaces/msg/CoverageStats).
"""

import math
import time

import numpy as np
import pytest

from ros_helpers import (
    call,
    domain_id,
    PIAZZA,
    Processes,
    requires_ros,
    ros_context,
    spin_until,
    team_keys,
)

pytestmark = [pytest.mark.ros, requires_ros]

ROBOTS = 2
SIGN = {}  # 'team': the TeamSigning of the controller fixture's team key


@pytest.fixture(scope='module')
def scene():
    from viscover_ros.scene.model import Scene

    return Scene.load(PIAZZA)


@pytest.fixture(scope='module')
def controller(tmp_path_factory):
    """A coverage_controller process for 2 robots on the piazza; yields (domain, process)."""
    tmp = tmp_path_factory.mktemp('controller')
    params = tmp / 'params.yaml'
    # max_robots = robots: a robot with another id cannot join this team
    key, SIGN['team'] = team_keys(tmp / 'keys')  # what the test sends is signed as the team's
    params.write_text(f'/**:\n  ros__parameters:\n    scene: {PIAZZA}\n    robots: {ROBOTS}\n'
                      f'    max_robots: {ROBOTS}\n    stats_period: 0.2\n'
                      f'    observation_wait: 0.5\n    key_file: {key}\n')
    domain = domain_id()
    procs = Processes(domain, tmp)
    proc = procs.start('viscover_ros.ros.nodes.coverage_controller', '--params-file', str(params))
    yield domain, proc
    status = procs.stop(proc)
    procs.close()
    assert status == 0, f'controller did not stop cleanly: {proc.log_path.read_text()[-2000:]}'


def request(robot, x, y, yaw, frame='map'):
    from viscover_interfaces.srv import NextGoal
    from viscover_ros.ros import convert

    req = NextGoal.Request()
    req.robot_id = robot
    from builtin_interfaces.msg import Time

    req.pose = convert.pose_stamped(x, y, yaw, frame, Time())
    return SIGN['team'].sign(req, robot)


def start_pose(scene, robot=0):
    from viscover_ros.sim.episode import start_poses

    return start_poses(scene, ROBOTS, 10.0, 0)[robot]


def test_next_goal_is_a_reachable_free_cell(controller, scene):
    from viscover_interfaces.srv import NextGoal
    from viscover_ros.core.navigation import Navigator

    domain, proc = controller
    x, y, yaw = start_pose(scene)
    with ros_context(domain) as (_, node, ex):
        client = node.create_client(NextGoal, '/coverage/next_goal')
        resp = call(ex, client, request(0, x, y, yaw))
    assert resp.success, resp.message
    assert resp.goal.header.frame_id == 'map'
    gx, gy = resp.goal.pose.position.x, resp.goal.pose.position.y
    nav = Navigator(scene.occupancy)
    assert nav.is_free_xy((gx, gy))
    assert nav.route((x, y), (gx, gy)) is not None
    q = resp.goal.pose.orientation
    gyaw = 2 * math.atan2(q.z, q.w)
    k = gyaw / (math.pi / 4)
    assert abs(k - round(k)) < 1e-9, 'goal heading is one of the 8 principal angles'
    assert resp.reward > 0 and resp.candidates > 0
    assert resp.utility == pytest.approx(15.0 * resp.reward - resp.move_cost)
    assert proc.poll() is None


def test_a_robot_beyond_max_robots_is_refused_and_service_goes_on(controller, scene):
    from viscover_interfaces.srv import NextGoal

    domain, proc = controller
    x, y, yaw = start_pose(scene)
    with ros_context(domain) as (_, node, ex):
        client = node.create_client(NextGoal, '/coverage/next_goal')
        bad = call(ex, client, request(7, x, y, yaw))
        assert not bad.success
        assert 'robot 7 cannot join' in bad.message and 'max_robots 2' in bad.message
        off_map = call(ex, client, request(1, 1e4, 1e4, 0.0))
        assert not off_map.success and 'free cell' in off_map.message
        good = call(ex, client, request(1, x, y, yaw))
    assert good.success, good.message
    assert proc.poll() is None


def test_each_robot_of_the_team_has_its_own_next_goal_service(controller, scene):
    """robot_<i>/next_goal answers robot i (its answers reach robot i's clients alone, where
    those of /coverage/next_goal reach every client of it) and refuses another robot's id; a
    robot that is not in the team has none."""
    from viscover_interfaces.srv import NextGoal

    domain, proc = controller
    x, y, yaw = start_pose(scene, 1)
    with ros_context(domain) as (_, node, ex):
        own = node.create_client(NextGoal, '/robot_1/next_goal')
        good = call(ex, own, request(1, x, y, yaw))
        wrong = call(ex, own, request(0, x, y, yaw))
        names = {name for name, _ in node.get_service_names_and_types()}
    assert good.success, good.message
    assert not wrong.success and "robot 1's own next_goal service" in wrong.message
    assert {'/robot_0/next_goal', '/robot_1/next_goal'} <= names
    assert not any(n.endswith('/next_goal') and n.startswith('/robot_7') for n in names)
    assert proc.poll() is None


def _observation(robot, step, pose, xyz, index, stamp=None, distance=0.0, frame='map'):
    from builtin_interfaces.msg import Time

    from viscover_interfaces.msg import Observation
    from viscover_ros.ros import convert

    msg = Observation()
    msg.header.frame_id = frame
    now = time.time()
    msg.header.stamp = stamp if stamp is not None else Time(sec=int(now),
                                                            nanosec=int(now % 1 * 1e9))
    msg.distance_m = float(distance)
    msg.robot_id = robot
    msg.step = step
    msg.camera_pose = convert.pose_msg(*pose)
    msg.points = convert.points_cloud(xyz, index, frame, msg.header.stamp)
    return msg


def test_bad_observations_are_dropped_counted_and_service_goes_on(controller, scene):
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import PointCloud2, PointField

    from viscover_interfaces.msg import CoverageStats, Observation
    from viscover_interfaces.srv import NextGoal
    from viscover_ros.core.visibility import Camera, PointVisibility
    from viscover_ros.ros.qos import OBSERVATIONS

    domain, proc = controller
    pose = start_pose(scene, 1)
    vis = PointVisibility(scene.points, Camera())
    idx = vis.visible(pose)
    assert len(idx) > 10
    pts = scene.points[idx]

    bad = []
    nan = pts.copy()
    nan[0, 0] = np.nan
    bad.append(_observation(1, 100, pose, nan, idx))
    inf = pts.copy()
    inf[1, 2] = np.inf
    bad.append(_observation(1, 101, pose, inf, idx))
    empty = Observation(robot_id=1, step=102)
    empty.camera_pose.orientation.w = 1.0
    empty.points = PointCloud2()  # no fields, no points
    bad.append(empty)
    far = _observation(1, 103, pose, pts + 1e4, np.full(len(pts), -1))
    bad.append(far)
    fields = _observation(1, 104, pose, pts, idx)
    fields.points.fields = [PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32,
                                       count=1) for k, n in enumerate('abc')]
    bad.append(fields)
    step = _observation(1, 105, pose, pts, idx)
    step.points.point_step = 4  # fields at offsets 4..12 no longer fit
    bad.append(step)
    quat = _observation(1, 106, pose, pts, idx)
    quat.camera_pose.orientation.w = 2.0
    bad.append(quat)
    unknown = _observation(9, 0, pose, pts, idx)
    bad.append(unknown)
    future = _observation(1, 107, pose, pts, idx, Time(sec=2**31 - 1))
    bad.append(future)
    good = _observation(1, 0, pose, pts, idx)
    again = _observation(1, 0, pose, pts, idx)  # the same step twice: a duplicate

    stats = []
    with ros_context(domain) as (_, node, ex):
        pub = node.create_publisher(Observation, '/observations', OBSERVATIONS)
        node.create_subscription(CoverageStats, '/coverage/stats', stats.append, 10)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 20.0)
        assert spin_until(ex, lambda: stats, 20.0), 'no /coverage/stats'
        before = stats[-1]
        for msg in bad + [good, again]:
            pub.publish(SIGN['team'].sign(msg, msg.robot_id))
        want_dropped = before.observations_dropped + len(bad) + 1
        assert spin_until(ex, lambda: stats[-1].observations_dropped >= want_dropped
                          and stats[-1].observations_fused >= before.observations_fused + 1,
                          20.0), f'stats: {stats[-1]}'
        last = stats[-1]
        assert last.observations_dropped == want_dropped
        assert last.observations_fused == before.observations_fused + 1
        assert last.voxels_full > before.voxels_full
        client = node.create_client(NextGoal, '/coverage/next_goal')
        resp = call(ex, client, request(1, *pose))
    assert resp.success, resp.message
    assert proc.poll() is None, 'the controller died on a bad message'
    log = proc.log_path.read_text()
    for reason in ('malformed', 'empty', 'outside_scene', 'team_full', 'duplicate'):
        assert f'observation dropped ({reason})' in log


def test_implausible_observations_are_dropped_by_reason(controller, scene):
    """Well formed but wrong (core/plausibility.py): dropped and counted like the malformed
    ones, each reason warned about; a plausible one between them is fused."""
    from builtin_interfaces.msg import Time

    from viscover_interfaces.msg import CoverageStats, Observation
    from viscover_ros.core.visibility import Camera, PointVisibility
    from viscover_ros.ros.qos import OBSERVATIONS

    domain, proc = controller
    pose = start_pose(scene, 0)
    idx = PointVisibility(scene.points, Camera()).visible(pose)
    pts = scene.points[idx]
    good = _observation(0, 20, pose, pts, idx, distance=5.0)
    far = _observation(0, 21, (1e30, pose[1], pose[2]), pts, idx, distance=6.0)
    negative = _observation(0, 22, pose, pts, idx, distance=-1000.0)
    absurd = _observation(0, 23, pose, pts, idx, distance=1e300)
    backwards = _observation(0, 24, pose, pts, idx, distance=4.0)  # step 20 had 5 m
    old = _observation(0, 25, pose, pts, idx, Time(sec=1), distance=6.0)  # 1970
    odom = _observation(0, 26, pose, pts, idx, distance=6.0, frame='odom')
    cloud = _observation(0, 27, pose, pts, idx, distance=6.0)
    cloud.points.header.frame_id = 'base_link'
    bad = [far, negative, absurd, backwards, old, odom, cloud]
    stats = []
    with ros_context(domain) as (_, node, ex):
        pub = node.create_publisher(Observation, '/observations', OBSERVATIONS)
        node.create_subscription(CoverageStats, '/coverage/stats', stats.append, 10)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0 and stats, 20.0)
        before = stats[-1]
        for msg in [good] + bad:
            pub.publish(SIGN['team'].sign(msg, msg.robot_id))
        want = before.observations_dropped + len(bad)
        assert spin_until(ex, lambda: stats[-1].observations_dropped >= want
                          and stats[-1].observations_fused > before.observations_fused, 20.0)
        last = stats[-1]
    assert last.observations_dropped == want
    assert last.observations_fused == before.observations_fused + 1
    assert proc.poll() is None
    log = proc.log_path.read_text()
    for reason in ('pose_outside_map', 'odometer', 'stamp', 'frame'):
        assert f'observation dropped ({reason})' in log, reason


def test_next_goal_in_a_frame_tf_connects_is_transformed_and_others_refused(controller, scene):
    """A request's pose in a frame TF connects to map (here by /tf_static, stamp 0: the latest)
    is put in map; one in a frame TF does not know, or with an empty frame_id, is refused with
    the reason (the same empty-frame rule as diffdrive_sim's NavigateToPose)."""
    from tf2_msgs.msg import TFMessage

    from viscover_interfaces.srv import NextGoal
    from viscover_ros.core import transforms as T
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import TF_STATIC

    domain, proc = controller
    x, y, yaw = start_pose(scene)
    with ros_context(domain) as (_, node, ex):
        tf = node.create_publisher(TFMessage, '/tf_static', TF_STATIC)
        stamp = node.get_clock().now().to_msg()
        tf.publish(TFMessage(transforms=[
            convert.transform_msg(T.planar(1.0, 0.5, 0.0), 'map', 'odom', stamp),
            convert.transform_msg(T.planar(1000.0, 1000.0, 0.0), 'map', 'far', stamp)]))
        client = node.create_client(NextGoal, '/coverage/next_goal')
        odom = call(ex, client, request(0, x - 1.0, y - 0.5, yaw, frame='odom'))
        far = call(ex, client, request(0, 0.0, 0.0, yaw, frame='far'))
        unknown = call(ex, client, request(0, x, y, yaw, frame='nowhere'))
        empty = call(ex, client, request(0, x, y, yaw, frame=''))
        good = call(ex, client, request(0, x, y, yaw))
    assert odom.success, odom.message
    # put in map: 1000 m off the map, so not plannable, and the refusal says where it was
    assert not far.success and 'pose (1000.00, 1000.00)' in far.message, far.message
    assert not unknown.success and "'nowhere'" in unknown.message, unknown.message
    assert 'unknown' in unknown.message
    assert not empty.success and 'frame_id is empty' in empty.message
    assert good.success, good.message
    assert proc.poll() is None


@pytest.mark.parametrize('override, word', [('alpha: -1.0', 'alpha'),
                                            ('fov_deg: 200.0', 'fov_deg'),
                                            ('alhpa: 3.0', 'alhpa'),
                                            ('local_grid_cells: 2.5', 'local_grid_cells')])
def test_bad_parameters_are_refused_at_start(tmp_path, override, word):
    import subprocess
    import sys

    from viscover_ros.launch.description import ros_env

    params = tmp_path / 'p.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    scene: {PIAZZA}\n'
                      f'/**/coverage_controller:\n  ros__parameters:\n    {override}\n')
    done = subprocess.run([sys.executable, '-m', 'viscover_ros.ros.nodes.coverage_controller',
                           '--ros-args', '--params-file', str(params)],
                          env=ros_env(domain_id()), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr
    assert word in lines[0] and 'Traceback' not in done.stderr
