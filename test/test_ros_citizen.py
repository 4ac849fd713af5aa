"""viscover's nodes as a ROS 2 user meets them from the outside: started by hand from another
folder with the default params file and `-p` overrides, queried and changed through their
parameter services, driven through nav2's NavigateToPose, fed by a camera through TF.

One graph serves the module: a controller (alpha 7.5 from the command line), a camera_sim for
robot 0, robot 0's diffdrive_sim (its start pose from the command line, noise off), and, for
the observation contract, robot 1: its diffdrive_sim, a second camera_sim that only publishes
what robot 1's camera sees (features, in its optical frame) and robot 1's observation_adapter;
plus an explorer and a recorder that only show their parameters.
"""

import csv
import math

import numpy as np
import pytest

from helpers import run_cli
from ros_helpers import (
    call,
    domain_id,
    PIAZZA,
    Processes,
    requires_ros,
    ROOT,
    ros_context,
    spin_until,
    wait_for,
)

pytestmark = [pytest.mark.ros, requires_ros]

CONFIG = ROOT / 'config' / 'viscover.yaml'


@pytest.fixture(scope='module')
def scene():
    from viscover_ros.scene.model import Scene

    return Scene.load(PIAZZA)


@pytest.fixture(scope='module')
def starts(scene):
    from viscover_ros.sim.episode import start_poses

    return start_poses(scene, 2, 10.0, 4)


@pytest.fixture(scope='module')
def graph(tmp_path_factory, starts):
    """The module's graph, started from a folder that has no maps/ (the scene comes by name
    from the package); yields (domain, {name: process}, tmp folder)."""
    import os

    tmp = tmp_path_factory.mktemp('citizen')
    elsewhere = tmp / 'elsewhere'
    elsewhere.mkdir()
    domain = domain_id()
    procs = Processes(domain, tmp)
    here = os.getcwd()
    os.chdir(elsewhere)  # the children inherit it: no ./maps there
    # signing off, the compatibility mode: a signed controller takes no parameter change from
    # outside at all (test_live_params.py), and this graph's tests are of those changes
    common = ['--params-file', str(CONFIG), '-p', 'signing:=false']
    noise_off = [a for k in range(1, 5) for a in ('-p', f'odom_alpha{k}:=0.0')]
    try:
        nodes = {
            'controller': procs.start('viscover_ros.ros.nodes.coverage_controller', *common,
                                      '-p', 'alpha:=7.5', '-p', 'robots:=1',
                                      '-p', 'max_robots:=3', '-p', 'stats_period:=0.3',
                                      name='controller'),
            'camera': procs.start('viscover_ros.ros.nodes.camera_sim', *common,
                                  '-p', 'robots:=1', '-p', 'max_robots:=1',
                                  '-p', 'observation_history:=5', name='camera'),
            'features': procs.start('viscover_ros.ros.nodes.camera_sim', *common,
                                    '-r', '__node:=features_camera', '-p', 'robots:=2',
                                    '-p', 'camera_output:=features', '-p', 'features_rate:=5.0',
                                    name='features'),
            'explorer': procs.start('viscover_ros.ros.nodes.explorer', *common,
                                    '-r', '__ns:=/robot_9', '-p', 'robot_id:=9',
                                    '-p', 'max_steps:=7', name='explorer'),
            'recorder': procs.start('viscover_ros.ros.nodes.recorder', *common,
                                    '-p', f'bag_path:={tmp / "bag"}',
                                    '-p', 'record_topics:=/map,/robot_0/nav_status',
                                    name='recorder'),
            'adapter': procs.start('viscover_ros.ros.nodes.observation_adapter', *common,
                                   '-r', '__ns:=/robot_1', '-p', 'robot_id:=1',
                                   '-r', 'observations:=/observations',
                                   '-p', 'observe_timeout:=5.0', name='adapter'),
        }
        for r in (0, 1):
            x, y, yaw = (float(v) for v in starts[r])
            nodes[f'sim{r}'] = procs.start(
                'viscover_ros.ros.nodes.diffdrive_sim', *common, '-r', f'__ns:=/robot_{r}',
                '-p', f'robot_id:={r}', '-p', f'start_x:={x!r}', '-p', f'start_y:={y!r}',
                '-p', f'start_yaw:={yaw!r}', '-p', 'sim_rate:=8.0', *noise_off,
                name=f'sim{r}')
    finally:
        os.chdir(here)
    yield domain, nodes, tmp
    codes = {name: procs.stop(p) for name, p in nodes.items()}
    procs.close()
    logs = {name: p.log_path.read_text()[-1500:] for name, p in nodes.items()}
    assert all(c == 0 for c in codes.values()), (codes, logs)


def _parameters(ex, node, target, names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = node.create_client(GetParameters, f'{target}/get_parameters')
    resp = call(ex, client, GetParameters.Request(names=list(names)))
    return {n: parameter_value_to_python(v) for n, v in zip(names, resp.values)}


def _set(ex, node, target, **values):
    """Set parameters one by one; return {name: (successful, reason)}."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, f'{target}/set_parameters')
    out = {}
    for name, value in values.items():
        resp = call(ex, client, SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        out[name] = (resp.results[0].successful, resp.results[0].reason)
    return out


def _latest_status(ex, node, robot, timeout=20.0):
    """Return robot's nav_status, the first one published after this call (the heartbeat
    repeats it every second; the transient-local history before it does not count)."""
    from viscover_interfaces.msg import NavStatus
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import STATUS

    since = node.get_clock().now().nanoseconds
    seen = []
    sub = node.create_subscription(NavStatus, f'/robot_{robot}/nav_status', seen.append, STATUS)
    try:
        assert spin_until(ex, lambda: seen and convert.stamp_ns(seen[-1].header.stamp) >= since,
                          timeout), f'no new nav_status of robot {robot}'
        return seen[-1]
    finally:
        node.destroy_subscription(sub)


def test_command_line_overrides_the_params_file_for_every_node(graph, starts):
    """-p name:=value beats the default params file's value, for every node type."""
    from viscover_ros.core import params as P
    from viscover_ros.ros import convert

    domain, nodes, tmp = graph
    expected = {'/coverage_controller': {'alpha': 7.5, 'max_robots': 3, 'stats_period': 0.3},
                '/camera_sim': {'observation_history': 5},
                '/features_camera': {'camera_output': 'features', 'features_rate': 5.0},
                '/robot_0/diffdrive_sim': {'start_x': float(starts[0][0]),
                                           'start_y': float(starts[0][1]), 'sim_rate': 8.0,
                                           'odom_alpha1': 0.0},
                '/robot_9/explorer': {'max_steps': 7, 'robot_id': 9},
                '/recorder': {'bag_path': str(tmp / 'bag')},
                '/robot_1/observation_adapter': {'observe_timeout': 5.0, 'robot_id': 1}}
    with ros_context(domain) as (_, node, ex):
        for target, values in expected.items():
            got = _parameters(ex, node, target, values)
            assert got == values, target
            for name, value in values.items():
                assert value != P.BY_NAME[name].default, f'{name}: -p must differ'
        # and the simulator really starts there
        status = _latest_status(ex, node, 0)
    x, y, _ = convert.planar_pose(status.pose)
    assert (x, y) == (float(starts[0][0]), float(starts[0][1]))
    assert (tmp / 'bag').is_dir()
    for name, proc in nodes.items():
        assert proc.poll() is None, f'{name} died: {proc.log_path.read_text()[-2000:]}'


def test_live_parameter_changes_are_checked_and_take_effect(graph, starts):
    from rcl_interfaces.srv import DescribeParameters

    from viscover_interfaces.srv import NextGoal
    from viscover_ros.ros import convert

    domain, nodes, _ = graph
    ctl = '/coverage_controller'
    with ros_context(domain) as (_, node, ex):
        refused = _set(ex, node, ctl, alpha=-5.0, strategy='bogus', fov_deg=500.0,
                       lim_cov=0.0, local_grid_cells=20, scene='elsewhere',
                       max_robots=1000)
        for name, (ok, reason) in refused.items():
            assert not ok, f'{name} was accepted'
            assert reason, f'{name}: refused without a reason'
        assert 'alpha out of range' in refused['alpha'][1]  # rclpy reads the descriptor
        assert 'one of coordinated' in refused['strategy'][1]
        assert 'read-only' in refused['fov_deg'][1] and 'read-only' in refused['scene'][1]
        assert '(0, 1]' in refused['lim_cov'][1]
        assert 'odd' in refused['local_grid_cells'][1]
        assert 'out of range' in refused['max_robots'][1] and '256' in refused['max_robots'][1]
        ok, reason = _set(ex, node, ctl, alpha='high')['alpha']
        assert not ok and 'type' in reason.lower()
        ok, reason = _set(ex, node, ctl, strategy='uncoordinated')['strategy']
        assert not ok and 'start the controller with it' in reason
        assert _parameters(ex, node, ctl, ['alpha', 'strategy', 'fov_deg']) == {
            'alpha': 7.5, 'strategy': 'coordinated', 'fov_deg': 30.0}

        describe = node.create_client(DescribeParameters, f'{ctl}/describe_parameters')
        d = call(ex, describe, DescribeParameters.Request(
            names=['alpha', 'fov_deg', 'robots', 'strategy'])).descriptors
        assert (d[0].floating_point_range[0].from_value,
                d[0].floating_point_range[0].to_value) == (0.0, math.inf)
        assert not d[0].read_only and d[1].read_only
        assert (d[1].floating_point_range[0].from_value,
                d[1].floating_point_range[0].to_value) == (0.0, 180.0)
        assert (d[2].integer_range[0].from_value, d[2].integer_range[0].to_value) == (1, 256)
        assert 'coordinated_plus' in d[3].additional_constraints

        # applied: the utility is alpha * reward - move cost with the alpha in force
        client = node.create_client(NextGoal, '/coverage/next_goal')
        req = NextGoal.Request(robot_id=0)
        req.pose = convert.pose_stamped(*starts[0], 'map', node.get_clock().now().to_msg())
        before = call(ex, client, req)
        assert before.success, before.message
        assert before.utility == pytest.approx(7.5 * before.reward - before.move_cost)
        assert _set(ex, node, ctl, alpha=0.0, rotation_cost=3.0, observation_wait=1)[
            'alpha'] == (True, '')
        after = call(ex, client, req)
        assert after.success and after.utility == pytest.approx(-after.move_cost)
        assert _parameters(ex, node, ctl, ['observation_wait']) == {'observation_wait': 1.0}
        # the simulator: a rate change is live, a bad one refused
        sim = '/robot_0/diffdrive_sim'
        assert _set(ex, node, sim, sim_rate=20)['sim_rate'] == (True, '')
        assert _parameters(ex, node, sim, ['sim_rate']) == {'sim_rate': 20.0}
        assert not _set(ex, node, sim, odom_alpha1=-1.0)['odom_alpha1'][0]
        assert not _set(ex, node, sim, start_x=1.0)['start_x'][0]


def _free_cell_towards(scene, start, distance, reachable=True):
    """Return (x, y) of a free cell about ``distance`` [m] from start, reachable from it."""
    from viscover_ros.core.navigation import Navigator

    nav = Navigator(scene.occupancy)
    reach = nav.reachable(start[:2])
    cells = np.argwhere(reach) if reachable else np.argwhere(~nav.free)
    xs, ys = scene.grid.cell_centre(cells[:, 0], cells[:, 1])
    d = np.hypot(xs - start[0], ys - start[1])
    k = int(np.argmin(np.abs(d - distance)))
    return float(xs[k]), float(ys[k])


def test_navigate_to_pose_round_trip_with_rejection_abort_and_cancel(graph, scene, starts):
    from action_msgs.msg import GoalStatus
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient

    from viscover_ros.ros import convert

    domain, nodes, _ = graph
    start = starts[0]
    with ros_context(domain) as (_, node, ex):
        client = ActionClient(node, NavigateToPose, '/robot_0/navigate_to_pose')
        assert spin_until(ex, lambda: client.server_is_ready(), 20.0)

        def send(x, y, yaw=0.0, frame='map', feedback=None):
            goal = NavigateToPose.Goal()
            goal.pose = convert.pose_stamped(x, y, yaw, frame, node.get_clock().now().to_msg())
            fut = client.send_goal_async(goal, feedback_callback=feedback)
            assert spin_until(ex, fut.done, 20.0), 'no answer to the goal'
            return fut.result()

        def result(handle, timeout=60.0):
            fut = handle.get_result_async()
            assert spin_until(ex, fut.done, timeout), 'no result'
            return fut.result()

        # a goal in a frame TF does not connect ('odom': this robot's is robot_0/odom) is
        # accepted, then aborted with TF_ERROR and the reason, as nav2's bt_navigator does
        res = result(send(start[0], start[1], frame='odom'))
        assert res.status == GoalStatus.STATUS_ABORTED
        assert res.result.error_code == NavigateToPose.Result.TF_ERROR
        assert "'odom'" in res.result.error_msg and 'unknown' in res.result.error_msg
        # a reachable goal: feedback on the way, then succeeded, the robot there
        gx, gy = _free_cell_towards(scene, start, 6.0)
        feedback = []
        handle = send(gx, gy, math.pi / 2, feedback=feedback.append)
        assert handle.accepted
        res = result(handle)
        assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.error_msg
        assert res.result.error_code == NavigateToPose.Result.NONE
        assert feedback and all(f.feedback.current_pose.header.frame_id == 'map'
                                for f in feedback)
        assert feedback[0].feedback.distance_remaining > feedback[-1].feedback.distance_remaining
        pose = convert.planar_pose(_latest_status(ex, node, 0).pose)
        assert pose == pytest.approx((gx, gy, math.pi / 2), abs=1e-9)
        # an occupied cell: aborted, saying why
        ox, oy = _free_cell_towards(scene, pose, 5.0, reachable=False)
        res = result(send(ox, oy))
        assert res.status == GoalStatus.STATUS_ABORTED
        assert res.result.error_msg.startswith('unreachable')
        assert res.result.error_code == NavigateToPose.Result.UNKNOWN
        # a far goal, slowly: cancelled on the way, the robot stops where it is
        ok = _set(ex, node, '/robot_0/diffdrive_sim', sim_rate=0.5)['sim_rate']
        assert ok == (True, '')
        fx, fy = _free_cell_towards(scene, pose, 20.0)
        feedback.clear()
        handle = send(fx, fy, feedback=feedback.append)
        assert handle.accepted
        assert spin_until(ex, lambda: len(feedback) >= 3, 20.0)
        cancel = handle.cancel_goal_async()
        assert spin_until(ex, cancel.done, 20.0)
        res = result(handle)
        assert res.status == GoalStatus.STATUS_CANCELED
        stopped = convert.planar_pose(_latest_status(ex, node, 0).pose)
        later = convert.planar_pose(_latest_status(ex, node, 0).pose)  # a second later
        assert stopped == later
        assert math.hypot(stopped[0] - fx, stopped[1] - fy) > 1.0, 'it stopped short'
        assert _set(ex, node, '/robot_0/diffdrive_sim', sim_rate=8.0)['sim_rate'][0]


def test_observation_adapter_turns_a_camera_cloud_and_tf_into_an_observation(
        graph, scene, starts):
    """The contract for a real camera: a PointCloud2 in the optical frame plus TF."""
    from viscover_interfaces.msg import CoverageStats, Observation
    from viscover_interfaces.srv import Observe
    from viscover_ros.core.visibility import Camera, PointVisibility
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import OBSERVATIONS

    domain, nodes, _ = graph
    seen, stats = [], []
    with ros_context(domain) as (_, node, ex):
        node.create_subscription(Observation, '/observations', seen.append, OBSERVATIONS)
        node.create_subscription(CoverageStats, '/coverage/stats', stats.append, 10)
        client = node.create_client(Observe, '/robot_1/observe')
        resp = call(ex, client, Observe.Request())
        assert resp.success, resp.message
        assert spin_until(ex, lambda: any(o.robot_id == 1 for o in seen), 20.0)
        assert spin_until(ex, lambda: stats and any(
            r.robot_id == 1 and r.observations >= 1 for r in stats[-1].robots), 20.0), \
            "the controller did not fuse the adapter's view (robot 1 joins with it)"
    obs = [o for o in seen if o.robot_id == 1][-1]
    assert obs.header.frame_id == 'map' and resp.step == obs.step == 0
    pose = convert.planar_pose(obs.camera_pose)
    assert pose == pytest.approx(tuple(starts[1]), abs=1e-9), 'the pose TF gives'
    xyz, index = convert.observation_points(obs.points)
    assert (index == -1).all() and len(xyz) == resp.points > 10
    truth = scene.points[PointVisibility(scene.points, Camera()).visible(np.asarray(pose))]
    assert len(xyz) == len(truth)
    # what the camera saw, through its optical frame and back: the same points (float32)
    order = np.lexsort(xyz.T)
    assert np.allclose(xyz[order], truth[np.lexsort(truth.T)], atol=1e-4)


def _join_robot_2(run, procs, scene, max_travel):
    """Start robot 2's simulator and explorer by hand with the params file of the launched
    team in ``run``, as the README's two lines do; return their processes (sim, explorer)."""
    from viscover_ros.sim.episode import start_poses

    x, y, yaw = (float(v) for v in start_poses(scene, 3, 10.0, 3)[2])
    # its key, as docs/ros-interface.md says: viscover keys --team RUN/keys/team.key
    made = run_cli(['keys', '--team', run / 'keys' / 'team.key', '--robot', '2',
                    '--out', run / 'keys'])
    assert made[0] == 0, made
    common = ['--params-file', str(run / 'params.yaml'), '-r', '__ns:=/robot_2',
              '-p', 'robot_id:=2', '-p', f'max_travel:={max_travel!r}',
              '-p', f'key_file:={run / "keys" / "robot_2.key"}']
    sim = procs.start('viscover_ros.ros.nodes.diffdrive_sim', *common, '-p', f'start_x:={x!r}',
                      '-p', f'start_y:={y!r}', '-p', f'start_yaw:={yaw!r}', name='sim2')
    # no remapping: robot 2 asks /coverage/next_goal until the controller, which it joins
    # with its first request or view, serves /robot_2/next_goal, and then that one
    explorer = procs.start('viscover_ros.ros.nodes.explorer', *common, name='explorer2')
    return sim, explorer


@pytest.mark.slow
def test_a_third_robot_started_by_hand_joins_a_running_two_robot_graph(tmp_path, scene):
    """Robot 2's simulator and explorer, started by hand with the run's params file, join the
    team of a running `viscover launch`: the camera serves it, the controller registers it
    with its first view, answers its requests, fuses its views; it stops as stopped."""
    import json
    import signal

    from test_ros_faults import Launch

    run = tmp_path / 'team'
    # the team's batteries outlast robot 2's; the run is ended by Ctrl-C once robot 2 stopped
    launch = Launch(run, '--robots', '2', '--seed', '3', '--out', str(run),
                    '--set', 'max_travel=1000.0')
    procs = Processes(launch.domain, tmp_path)
    try:
        assert wait_for(lambda: len(launch.rows()) >= 2, 120), 'the team did not start'
        sim, explorer = _join_robot_2(run, procs, scene, 20.0)
        assert wait_for(lambda: explorer.poll() is not None, 120), \
            'robot 2 did not finish: ' + explorer.log_path.read_text()[-2000:]
        assert explorer.returncode == 0, explorer.log_path.read_text()[-2000:]
        assert procs.stop(sim) == 0
        assert launch.proc.poll() is None, 'the team was still running'
        launch.proc.send_signal(signal.SIGINT)
        status, out = launch.finish()
    finally:
        procs.close()
    assert status == 130, out
    metrics = json.loads((run / 'metrics.json').read_text())
    per = {r['robot']: r for r in metrics['per_robot']}
    assert metrics['robots'] == 3 and set(per) == {0, 1, 2}
    assert per[2]['observations'] >= 2 and per[2]['distance_m'] <= 20.0 + 1e-6
    assert per[2]['stopped'] == 'battery' and not per[2]['lost']
    assert per[0]['stopped'] == per[1]['stopped'] == 'interrupted (Ctrl-C)'
    assert metrics['robots_lost'] == []
    assert sum(r['robot'] == '2' for r in launch.rows()) == per[2]['observations']
    assert 'robot 2 joined' in launch.log('camera_sim')
    assert 'robot 2 joined the team' in launch.log('coverage_controller')
    # every robot asks through its own service once it is there: the team's from the start
    # (the first request at most may come before the explorer has discovered it)
    with open(run / 'next_goal_timing.csv', newline='') as f:
        services = [(r['robot'], r['service']) for r in csv.DictReader(f)]
    for robot in ('0', '1'):
        asked = [s for r, s in services if r == robot]
        assert len(asked) >= 2 and set(asked[1:]) == {'own'}, (robot, asked)
    robot2 = [s for r, s in services if r == '2']
    assert robot2 and robot2[-1] == 'own', robot2
    assert robot2 == sorted(robot2, reverse=True), 'team first, then its own'


@pytest.mark.slow
def test_a_joined_robot_is_recorded_counted_and_stopped_with_the_team(tmp_path, scene):
    """Robot 2 joins a recorded two-robot launch and still runs at Ctrl-C: the bag has its
    topics (the recorder followed the graph), the launcher asks it to stop with the team's
    reason (signed with robot 2's key) and its explorer exits before the launcher does; the
    metrics say so, and the status line counts the team of three."""
    import json
    import signal

    from rosbags.highlevel import AnyReader
    from test_ros_faults import Launch

    from viscover_ros.ros.topics import robot_topics
    from viscover_ros.runs.typestore import typestore

    run = tmp_path / 'team'
    launch = Launch(run, '--robots', '2', '--seed', '3', '--record', str(run),
                    '--set', 'max_travel=1000.0')
    procs = Processes(launch.domain, tmp_path)
    try:
        assert wait_for(lambda: len(launch.rows()) >= 2, 120), 'the team did not start'
        sim, explorer = _join_robot_2(run, procs, scene, 1000.0)
        assert wait_for(lambda: sum(r['robot'] == '2' for r in launch.rows()) >= 2, 120), \
            'robot 2 did not observe: ' + explorer.log_path.read_text()[-2000:]
        assert explorer.poll() is None and launch.proc.poll() is None
        launch.proc.send_signal(signal.SIGINT)
        launch.proc.wait(240)
        # the launcher waited for it: not left to time out on a controller that is gone
        assert explorer.poll() is not None, 'robot 2 outlived the launcher'
        assert explorer.returncode == 0, explorer.log_path.read_text()[-2000:]
        log = explorer.log_path.read_text()
        assert 'did not confirm' not in log, log[-2000:]
        assert procs.stop(sim) == 0  # its simulator is its starter's to stop
        status, out = launch.finish()
    finally:
        procs.close()
    assert status == 130, out
    metrics = json.loads((run / 'metrics.json').read_text())
    per = {r['robot']: r for r in metrics['per_robot']}
    assert set(per) == {0, 1, 2}
    assert per[2]['stopped'] == 'interrupted (Ctrl-C)' and not per[2]['lost']
    assert per[0]['stopped'] == per[1]['stopped'] == 'interrupted (Ctrl-C)'
    # the status line (plain lines: stdout is a file) counts the live team, and its battery
    lines = [ln for ln in out.splitlines() if 'robots lost' in ln]
    assert lines and 'robots lost 0 of 3' in lines[-1], lines[-3:]
    assert 'of 3000 m' in lines[-1], lines[-1]
    with AnyReader([run / 'bag'], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    for topic, _ in robot_topics(2):
        assert topic in counts, f'{topic} not recorded: {sorted(counts)}'
    for topic in ('odom', 'nav_status', 'explorer_state', 'observations_sent'):
        assert counts[f'/robot_2/{topic}'] >= 1, topic
    assert counts['/robot_2/odom'] > 10
    # recorded with its publishers' QoS, as the initial team's: the latched state is latched
    assert qos['/robot_2/explorer_state'] and \
        qos['/robot_2/explorer_state'] == qos['/robot_0/explorer_state']
