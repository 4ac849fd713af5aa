"""The whole ROS 2 graph through the launcher: real processes, real DDS, a real MCAP bag.

Kept short for CI (batteries of 30-40 m, sim_rate 25): each launch takes 15-30 s.
"""

import csv
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import psutil
import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]

NOISE_OFF = ['--set', 'odom_alpha1=0', '--set', 'odom_alpha2=0', '--set', 'odom_alpha3=0',
             '--set', 'odom_alpha4=0']


def launch(run_dir, *args, timeout=240):
    """Run `viscover launch` in a subprocess; return the CompletedProcess."""
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--domain-id', str(domain_id()), '--rate', '25', *args]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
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
    assert 'starting 6 processes' not in done.stdout  # 7 with the recorder
    assert 'starting 7 processes' in done.stdout
    for name in ('coverage_controller', 'camera_sim', 'robot_0/diffdrive_sim',
                 'robot_1/explorer', 'recorder'):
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

    from viscover_ros.launcher import recorded_topics
    from viscover_ros.nodes.recorder import typestore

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
            assert counts[f'/robot_{r}/goal_pose'] >= moves
            assert counts[f'/robot_{r}/nav_status'] >= 2 * moves  # ACTIVE and arrival
            assert counts[f'/robot_{r}/odom'] > 10
        stats = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/coverage/stats'])]
        observed = [s.voxels_observed for s in stats]
        assert observed == sorted(observed), 'observed voxels never decrease'
        assert observed[-1] == metrics['voxels_observed'] > observed[0]
        obs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == '/observations'])]
        assert {o.robot_id for o in obs} == {0, 1}
        assert all(o.points.width > 0 for o in obs[:2])


def test_observations_csv_replays_to_the_metrics(recorded):
    from viscover_ros.core import params as P
    from viscover_ros.core.metrics import replay
    from viscover_ros.core.scene import Scene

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
    from viscover_ros.core.episode import run_episode
    from viscover_ros.core.scene import Scene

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


def test_launch_refuses_an_existing_run_folder(tmp_path):
    run = tmp_path / 'busy'
    run.mkdir()
    (run / 'something').write_text('x')
    done = launch(run, '--robots', '1', '--out', str(run), timeout=60)
    assert done.returncode == 2
    assert 'not written by viscover' in done.stderr and 'Traceback' not in done.stderr
    assert not Path(run / 'logs').exists()
