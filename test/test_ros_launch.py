"""The whole ROS 2 graph through the launcher: real processes, real DDS, a real MCAP bag.

Kept short for CI (batteries of 30-40 m, sim_rate 25): each launch takes 15-30 s.
"""

import csv
import json
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]

NOISE_OFF = ['--set', 'odom_alpha1=0', '--set', 'odom_alpha2=0', '--set', 'odom_alpha3=0',
             '--set', 'odom_alpha4=0']


def launch(run_dir, *args, timeout=240, env=None):
    """Run `viscover launch` in a subprocess; return the CompletedProcess."""
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--domain-id', str(domain_id()), '--rate', '25', *args]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env)
    leftovers = [p for p in psutil.process_iter(['cmdline'])
                 if str(run_dir) in ' '.join(p.info['cmdline'] or [])]
    assert not leftovers, f'processes left behind: {[p.info["cmdline"] for p in leftovers]}'
    return done


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A 2-robot coordinated launch on the piazza, recorded; yields (run folder, process)."""
    run = tmp_path_factory.mktemp('launch') / 'run'
    done = launch(run, '--robots', '2', '--strategy', 'coordinated', '--seed', '0',
                  '--record', str(run), '--set', 'max_travel=40.0', '--duration', '150')
    return run, done


def test_launch_runs_to_the_end_and_exits_cleanly(recorded):
    run, done = recorded
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    # it says what it starts, with command lines, before running them
    # 7 nodes and the lifecycle manager: 8 with the recorder
    assert 'starting 8 processes' in done.stdout
    for name in ('coverage_controller', 'camera_sim', 'robot_0/diffdrive_sim',
                 'robot_1/explorer', 'recorder', 'lifecycle_manager'):
        assert f'  {name}: ' in done.stdout
    assert 'graph up' in done.stdout and 'voxels per metre' in done.stdout
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['robots'] == 2 and metrics['engine'] == 'ros'
    for robot in metrics['per_robot']:
        assert robot['observations'] >= 2, 'both robots were served goals and observed'
        assert robot['distance_m'] <= 40.0 + 1e-6, 'battery respected'
    assert metrics['voxels_observed'] > 0
    assert (run / 'trajectories.png').stat().st_size > 10_000


def test_bag_holds_every_topic_and_reads_back(recorded):
    from rosbags.highlevel import AnyReader

    from viscover_ros.ros.topics import recorded_topics
    from viscover_ros.runs.typestore import typestore

    run, done = recorded
    assert done.returncode == 0
    bag = run / 'bag'
    assert (bag / 'metadata.yaml').exists()
    assert list(bag.glob('*.mcap'))
    metrics = json.loads((run / 'metrics.json').read_text())
    with AnyReader([bag], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for topic, _ in recorded_topics(2):
            assert topic in counts, f'{topic} not recorded'
        assert counts['/map'] == 1 and counts['/scene/points'] == 1
        assert counts['/observations'] == metrics['observations']
        for r in range(2):
            moves = metrics['per_robot'][r]['moves']
            assert counts[f'/robot_{r}/nav_status'] >= 2 * moves  # ACTIVE and arrival
            assert counts[f'/robot_{r}/odom'] > 10
            assert counts[f'/robot_{r}/observations_sent'] >= 1
        stats = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/coverage/stats'])]
        observed = [s.voxels_observed for s in stats]
        assert observed == sorted(observed), 'observed voxels never decrease'
        assert observed[-1] == metrics['voxels_observed'] > observed[0]
        # the search-and-rescue figures travel with the paper's (issue 8)
        last = stats[-1]
        assert last.voxels_above_terrain == metrics['voxels_above_terrain']
        assert metrics['voxels_full'] <= last.voxels_above_terrain < last.voxels_observed
        assert last.energy_m == pytest.approx(metrics['energy_m'], abs=1e-9)
        assert last.energy_m > last.distance_m  # turning spent battery too
        assert last.voxels_per_energy == pytest.approx(metrics['voxels_per_energy'])
        obs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/observations'])]
        assert {o.robot_id for o in obs} == {0, 1}
        assert all(o.points.width > 0 for o in obs[:2])
        markers = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/coverage/markers'])]
    kinds = {(m.ns, m.id) for msg in markers for m in msg.markers if m.ns}
    assert {('goal', 0), ('goal', 1), ('frustum', 0), ('name', 1), ('heat', 0)} <= kinds
    heats = [m for msg in markers for m in msg.markers if m.ns == 'heat']
    assert all(len(m.points) == len(m.colors) for m in heats)
    # the heat map shows the candidates the robot can afford: many while the battery is full,
    # few once it is nearly spent (issue 8), so the last map may be small
    assert max(len(m.points) for m in heats) > 10
    names = [m.text for m in markers[-1].markers if m.ns == 'name']
    assert sorted(names) == ['robot_0 (stopped)', 'robot_1 (stopped)']


def test_bag_metadata_offers_the_publishers_qos_as_rosbag2_does(recorded):
    import yaml

    run, _ = recorded
    meta = yaml.safe_load((run / 'bag' / 'metadata.yaml').read_text())
    topics = {t['topic_metadata']['name']: t['topic_metadata']
              for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    for name, info in topics.items():
        assert info['offered_qos_profiles'], f'{name}: no offered_qos_profiles'
    durability = {n: {q['durability'] for q in t['offered_qos_profiles']}
                  for n, t in topics.items()}
    for latched in ('/map', '/scene/points', '/coverage/voxels', '/tf_static',
                    '/robot_0/explorer_state'):
        assert durability[latched] == {'transient_local'}, latched
    assert durability['/tf'] == {'volatile'}


def test_tf_gives_every_robot_its_frames_its_belief_and_its_truth_apart(recorded):
    """/tf as nav2 publishes it (REP 105): robot_i/odom -> robot_i/base_link is the odometry
    reading (/robot_i/odom), map -> robot_i/odom the localiser's correction, so map ->
    base_link is the robot's estimate (nav_status), not its true pose, which hangs from map as
    robot_i/ground_truth/base_link (/robot_i/ground_truth); /tf_static: the camera at
    camera_height and its optical frame (REP 103)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    from viscover_ros.core import transforms as T
    from viscover_ros.runs.typestore import typestore

    def planar(stamp, pose):
        q = pose.orientation
        return (stamp, pose.position.x, pose.position.y, 2 * np.arctan2(q.z, q.w))

    run, _ = recorded
    tree = T.TransformTree()
    streams = {}  # (robot, 'ground_truth' | 'odom') -> [(stamp, x, y, yaw)]
    estimates = {}  # robot -> [(stamp, x, y, yaw)] of nav_status
    edges = set()
    with AnyReader([run / 'bag'], default_typestore=typestore()) as reader:
        tf_conns = [c for c in reader.connections if c.topic in ('/tf', '/tf_static')]
        # the definition built from tf2_msgs (no wheel) is Kilted's own: the same type hash
        kilted = get_typestore(Stores.ROS2_KILTED).hash_rihs01('tf2_msgs/msg/TFMessage')
        assert {c.digest for c in tf_conns} == {kilted}
        conns = tf_conns + [c for c in reader.connections if c.topic.rsplit('/', 1)[-1] in (
            'ground_truth', 'odom', 'nav_status')]
        for c, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            robot, kind = c.topic.split('/')[1], c.topic.rsplit('/', 1)[-1]
            if kind in ('ground_truth', 'odom'):
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                streams.setdefault((robot, kind), []).append(planar(stamp, msg.pose.pose))
                continue
            if kind == 'nav_status':
                estimates.setdefault(robot, []).append(planar(0, msg.estimate))
                continue
            for ts in msg.transforms:
                tr, q = ts.transform.translation, ts.transform.rotation
                stamp = ts.header.stamp.sec * 10**9 + ts.header.stamp.nanosec
                edges.add((ts.header.frame_id, ts.child_frame_id))
                tree.set(ts.header.frame_id, ts.child_frame_id, stamp,
                         T.matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)),
                         static=c.topic == '/tf_static')
        for r in range(2):
            p, name = f'robot_{r}/', f'robot_{r}'
            truth_frame = p + 'ground_truth/base_link'
            assert {('map', p + 'odom'), (p + 'odom', p + 'base_link'), ('map', truth_frame),
                    (p + 'base_link', p + 'camera_link'),
                    (p + 'camera_link', p + 'camera_optical_frame')} <= edges
            mount = tree.lookup(p + 'base_link', p + 'camera_optical_frame')
            assert mount[:3, 3] == pytest.approx([0.0, 0.0, 1.5])
            # the optical frame looks along the body's x, its x right and y down
            assert mount[:3, 2] == pytest.approx([1, 0, 0])
            assert mount[:3, 0] == pytest.approx([0, -1, 0])
            assert mount[:3, 1] == pytest.approx([0, 0, -1])
            # each stream is the TF of its stamp: the last one the bag holds both of (a
            # simulator that ends right after publishing its topics and its /tf of one stamp
            # may take the /tf with it: seen twice in full suites, the TF one tick (50 ms) older)
            newest = min(tree.edges[f].stamps[-1] for f in (p + 'odom', p + 'base_link',
                                                             truth_frame))
            for kind, parent, child in (('ground_truth', 'map', truth_frame),
                                        ('odom', p + 'odom', p + 'base_link')):
                got_stream = streams[(name, kind)]
                stamp, x, y, yaw = next(s for s in reversed(got_stream) if s[0] <= newest)
                assert got_stream[-1][0] - stamp <= 0.2e9, 'at most the last ticks'
                got = T.planar_pose(tree.lookup(parent, child, stamp))
                assert got[:2] == pytest.approx((x, y), abs=1e-6), kind
                assert np.cos(got[2] - yaw) == pytest.approx(1.0, abs=1e-9), kind
            # at the end, at rest: map -> base_link is the last estimate, away from the truth
            belief = T.planar_pose(tree.lookup('map', p + 'base_link'))
            _, x, y, yaw = estimates[name][-1]
            assert belief[:2] == pytest.approx((x, y), abs=1e-6)
            true = T.planar_pose(tree.lookup('map', truth_frame))
            assert np.hypot(belief[0] - true[0], belief[1] - true[1]) > 1e-3, \
                'the odometry noise is on: the belief is not the truth'


def test_metrics_equal_the_bags_last_stats(recorded):
    run, _ = recorded
    metrics = json.loads((run / 'metrics.json').read_text())
    assert_metrics_match_last_stats(run, metrics)


def assert_metrics_match_last_stats(run, metrics):
    """The controller's last /coverage/stats in the bag says what metrics.json says."""
    from test_ros_faults import last_stats

    last = last_stats(run / 'bag')[-1]
    for key in ('voxels_observed', 'voxels_full', 'voxels_empty', 'rotations'):
        assert getattr(last, key) == metrics[key], key
    assert last.observations_fused == metrics['observations']
    assert last.distance_m == pytest.approx(metrics['distance_m'], abs=1e-12)
    per = {r['robot']: r for r in metrics['per_robot']}
    assert {r.robot_id for r in last.robots} == set(per)
    for r in last.robots:
        assert r.lost == per[r.robot_id]['lost']
        assert r.observations == per[r.robot_id]['observations']
        assert r.finished == bool(per[r.robot_id]['stopped'])


def test_observations_csv_replays_to_the_metrics(recorded):
    from viscover_ros.core import params as P
    from viscover_ros.core.metrics import replay
    from viscover_ros.scene.model import Scene

    run, _ = recorded
    metrics = json.loads((run / 'metrics.json').read_text())
    with open(run / 'observations.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    poses = np.array([[float(r['x']), float(r['y']), float(r['yaw'])] for r in rows])
    params = {**P.defaults(), **{k: v for k, v in metrics['params'].items() if k in P.BY_NAME}}
    cmap = replay(Scene.load(PIAZZA), params, poses)
    observed, full, _ = cmap.counts()
    assert (observed, full) == (metrics['voxels_observed'], metrics['voxels_full'])
    assert cmap.mean_coverage() == pytest.approx(metrics['mean_coverage'], abs=1e-9)


@pytest.mark.parametrize('strategy, noise', [('coordinated', False), ('random', False),
                                             ('coordinated', True)])
def test_single_robot_matches_the_headless_runner(tmp_path, strategy, noise):
    """With one robot the graph's goals are exactly the headless runner's: with noise off, and
    with the default odometry noise too (one robot, one noise stream, nothing interleaves)."""
    from viscover_ros.core import params as P
    from viscover_ros.scene.model import Scene
    from viscover_ros.sim.episode import run_episode

    run = tmp_path / 'ros'
    done = launch(run, '--robots', '1', '--strategy', strategy, '--seed', '3', '--out', str(run),
                  '--set', 'max_travel=60.0', *([] if noise else NOISE_OFF))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    overrides = {'robots': 1, 'strategy': strategy, 'seed': 3, 'max_travel': 60.0}
    if not noise:
        overrides.update(odom_alpha1=0.0, odom_alpha2=0.0, odom_alpha3=0.0, odom_alpha4=0.0)
    headless = run_episode(Scene.load(PIAZZA), P.resolve(overrides=overrides))
    with open(run / 'observations.csv', newline='') as f:
        ros_poses = [(float(r['x']), float(r['y']), float(r['yaw'])) for r in csv.DictReader(f)]
    head_poses = [tuple(row[2:5]) for row in headless.observations]
    assert len(head_poses) >= 5
    if noise:  # a noisy yaw goes through a quaternion and may come back an ulp off
        assert len(ros_poses) == len(head_poses)
        assert np.allclose(ros_poses, head_poses, rtol=0, atol=1e-12)
    else:
        assert ros_poses == head_poses
    ros = json.loads((run / 'metrics.json').read_text())
    for key in ('voxels_observed', 'voxels_full', 'voxels_empty', 'rotations', 'moves'):
        assert ros[key] == headless.metrics[key], key
    assert ros['distance_m'] == pytest.approx(headless.metrics['distance_m'], abs=1e-9)
    assert ros['mean_coverage'] == pytest.approx(headless.metrics['mean_coverage'], abs=1e-12)
    # decisions.csv numbers each goal as both engines do: the robot's moves before it
    with open(run / 'decisions.csv', newline='') as f:
        ros_steps = [(int(r['robot']), int(r['step'])) for r in csv.DictReader(f)]
    assert ros_steps == [(d[0], d[1]) for d in headless.decisions]


def test_launch_refuses_an_existing_run_folder(tmp_path):
    run = tmp_path / 'busy'
    run.mkdir()
    (run / 'something').write_text('x')
    done = launch(run, '--robots', '1', '--out', str(run), timeout=60)
    assert done.returncode == 2
    assert 'not written by viscover' in done.stderr and 'Traceback' not in done.stderr
    assert not Path(run / 'logs').exists()


def explorer_times(run):
    """Return {robot: (wall time of its first state, of its 'stopped' state)} from the logs."""
    out = {}
    for log in sorted((run / 'logs').glob('robot_*_explorer.log')):
        stamps = [(float(m.group(1)), m.group(2)) for m in re.finditer(
            r'\[INFO\] \[(\d+\.\d+)\] \[robot_\d+\.explorer\]: robot \d+: (\w+)',
            log.read_text())]
        robot = int(log.name.split('_')[1])
        out[robot] = (stamps[0][0], max(t for t, word in stamps if word == 'stopped'))
    return out


def test_duration_stops_the_robots_as_stopped_and_counts_from_the_graph_up(tmp_path):
    from test_ros_faults import Launch

    run = tmp_path / 'duration'
    launch = Launch(run, '--robots', '2', '--seed', '1', '--record', str(run),
                    '--set', 'max_travel=1000.0', '--duration', '6')

    def printed(text):
        launch.out.flush()
        return text in Path(launch.out.name).read_text()

    assert wait_for(lambda: printed('graph up in'), 120), 'the graph did not come up'
    up = time.time()
    status, out = launch.finish(120)
    ended = time.time()
    assert status == 0, out
    assert 'duration of 6 s reached' in out
    metrics = launch.metrics()
    assert metrics['robots_lost'] == []
    for robot in metrics['per_robot']:
        assert not robot['lost'] and robot['stopped'] == 'duration 6 s reached', robot
    stops = [stopped for _, stopped in explorer_times(run).values()]
    assert min(stops) - up >= 6.0 - 0.25, 'the duration counts from the graph being up'
    # the controller's last stats wait up to FINAL_ACK_TIMEOUT for every subscriber's
    # acknowledgement (Fast DDS sends it at its writer's 3 s heartbeat: 1.6-2.9 s measured),
    # then 3 s for the teardown (the controller, the recorder, the launcher: 2.2-3.6 s in all
    # measured); a machine whose load is above twice its cores slows that down, and gets twice
    # as long. The idle wait this guards against was 15 s.
    import os

    from viscover_ros.ros.nodes.coverage_controller import FINAL_ACK_TIMEOUT

    limit = FINAL_ACK_TIMEOUT + 3.0
    if os.getloadavg()[0] > 2 * os.cpu_count():
        limit *= 2
    assert ended - max(stops) <= limit, f'the launcher took {ended - max(stops):.1f} s to exit'
    assert 'lost' not in launch.log('coverage_controller')
    assert_metrics_match_last_stats(run, metrics)


def test_sigint_stops_the_robots_as_interrupted_not_lost(tmp_path):
    from test_ros_faults import Launch

    run = tmp_path / 'sigint'
    launch = Launch(run, '--robots', '2', '--seed', '2', '--record', str(run),
                    '--set', 'max_travel=1000.0')
    # both robots have joined (a robot still in discovery has nothing to be interrupted in)
    assert wait_for(lambda: {'0', '1'} <= {r['robot'] for r in launch.rows()}, 120), \
        'the robots did not observe'
    launch.proc.send_signal(signal.SIGINT)
    status, out = launch.finish(60)
    assert status == 130, out
    metrics = launch.metrics()
    assert metrics['robots_lost'] == []
    for robot in metrics['per_robot']:
        assert not robot['lost'] and robot['stopped'] == 'interrupted (Ctrl-C)', robot
    assert len(launch.rows()) == metrics['observations']
    assert_metrics_match_last_stats(run, metrics)


def test_the_ros_log_files_go_with_the_run_not_into_the_home_folder(tmp_path):
    """rcl writes one log file per ROS process into ROS_LOG_DIR, by default ~/.ros/log, where
    thousands piled up: a launch puts them (its own and its nodes') in the run's logs/ros."""
    import os

    home = tmp_path / 'home'
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if k != 'ROS_LOG_DIR'}
    env['HOME'] = str(home)
    run = tmp_path / 'run'
    done = launch(run, '--robots', '1', '--seed', '0', '--out', str(run),
                  '--set', 'max_travel=5.0', env=env)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    files = list((run / 'logs' / 'ros').glob('*.log'))
    assert len(files) >= 5, files  # the launcher, controller, camera, simulator, explorer
    assert not list(home.rglob('*.log')), list(home.rglob('*'))
