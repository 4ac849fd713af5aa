"""`viscover launch --decentralised` (issue F, items 3 and 4): no central controller; each robot's
own coverage_controller and radio_sim; the run is recorded with each robot's map and peer
traffic; a robot's node killed mid-run is restarted from its checkpoint and its peers give it
what it missed, the
radio killed is restarted too while every robot goes on, and the run ends with both crashes
reported (a crash recovered from is reported, as the central controller's). A robot's camera
killed mid-run is restarted while the others go on, and its views go on from its next step."""

import csv
import json

import pytest
from test_ros_faults import Launch

from helpers import wait_for
from ros_helpers import requires_ros
from viscover_ros.runs import camera_steps

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]
ROBOTS = 3


def _metrics(run, robot):
    path = run / f'robot_{robot}' / 'metrics.json'
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _own(metrics, robot):
    return next(e for e in metrics['per_robot'] if e['robot'] == robot)


def _recovered(rc, out, *died):
    """Assert the launch ended reporting that each of ``died`` (process names) was SIGKILLed
    and restarted: exit 1, as a crash recovered from is reported."""
    assert rc == 1, out[-3000:]
    for name in died:
        assert f'{name} died (exit -9); restarting it' in out, out[-3000:]


def test_a_decentralised_team_survives_a_killed_node_and_a_killed_radio(tmp_path):
    from rosbags.highlevel import AnyReader

    from viscover_ros.runs.typestore import typestore

    run = tmp_path / 'peers'
    launch = Launch(run, '--robots', str(ROBOTS), '--decentralised', '--set',
                    'strategy=coordinated_plus', '--set', 'max_travel=30', '--set',
                    'radio_range=1000', '--set', 'stats_period=0.5', '--record', str(run))
    try:
        # robot 1's map holds views of every robot (the radio works), then its node dies
        assert wait_for(lambda: (m := _metrics(run, 1)) is not None
                        and m['voxels_observed'] > 0 and _own(m, 1)['observations'] >= 2,
                        120.0, 0.2), \
            launch.log('robot_1_coverage_controller')
        before = _metrics(run, 1)['voxels_observed']
        assert launch.children('viscover_ros.ros.nodes.radio_sim')
        launch.kill('viscover_ros.ros.nodes.coverage_controller', '__ns:=/robot_1')
        moves = {r: _own(_metrics(run, r), r)['moves'] for r in (0, 2)}
        # restarted, it comes back from its checkpoint (its map and the views it is made of),
        # and its peers give it what it missed meanwhile
        assert wait_for(lambda: (m := _metrics(run, 1)) is not None
                        and m['restored_observations'] > 0
                        and m['voxels_observed'] >= before, 120.0, 0.2)
        launch.kill('viscover_ros.ros.nodes.radio_sim')
        rc, out = launch.finish(300)
    finally:
        if launch.proc.poll() is None:
            launch.proc.kill()
    _recovered(rc, out, 'robot_1/coverage_controller', 'radio_sim')
    for r in (0, 2):  # they went on
        assert _own(_metrics(run, r), r)['moves'] > moves[r], out[-2000:]
    for r in range(ROBOTS):
        m = _metrics(run, r)
        assert _own(m, r)['stopped'] or m['voxels_observed'] > 0
        assert f'robot {r}: its map' in out
    with AnyReader([run / 'bag'], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for r in range(ROBOTS):
        assert counts.get(f'/robot_{r}/peers/out', 0) > 0, sorted(counts)
        assert counts.get(f'/robot_{r}/coverage/stats', 0) > 0
    assert '/coverage/stats' not in counts  # no central controller


def test_a_robots_killed_camera_is_restarted_and_goes_on_from_its_next_step(tmp_path):
    """No central camera: robot 1's camera killed, the others go on; restarted, it takes its
    robot's views again from the step after its last (none dropped as a duplicate)."""
    run = tmp_path / 'cams'
    launch = Launch(run, '--robots', str(ROBOTS), '--decentralised', '--out', str(run),
                    '--set', 'max_travel=40', '--set', 'stats_period=0.5')
    try:
        assert wait_for(lambda: (m := _metrics(run, 1)) is not None
                        and _own(m, 1)['observations'] >= 2, 120.0, 0.2), \
            launch.log('robot_1_camera_sim')
        launch.kill('viscover_ros.ros.nodes.camera_sim', '__ns:=/robot_1')
        seen = _own(_metrics(run, 1), 1)['observations']
        moves = {r: _own(_metrics(run, r), r)['moves'] for r in (0, 2)}
        # the others go on meanwhile; robot 1's camera comes back and its views go on
        assert wait_for(lambda: 'views go on from step' in launch.log('robot_1_camera_sim'),
                        120.0, 0.2), launch.log('robot_1_camera_sim')
        assert wait_for(lambda: all(_own(_metrics(run, r), r)['moves'] > moves[r]
                                    for r in (0, 2)), 120.0, 0.2)
        assert wait_for(lambda: _own(_metrics(run, 1), 1)['observations'] > seen, 120.0, 0.2), \
            launch.log('robot_1_camera_sim')
        rc, out = launch.finish(300)
    finally:
        if launch.proc.poll() is None:
            launch.proc.kill()
    _recovered(rc, out, 'robot_1/camera_sim')
    m = _metrics(run, 1)
    assert _own(m, 1)['observations'] > seen
    # no step taken twice: every held step once, none missing (a copy the camera sent again
    # after its restart, of a view the node held, is dropped as a duplicate: not a reuse)
    held = _held_steps(run, 1)
    assert held == list(range(len(held))), held
    assert m['observations_missed'] == 0
    steps = camera_steps.read(run, 1)
    assert steps >= _own(m, 1)['observations']  # held steps are below the recorded next one
    for r in range(ROBOTS):
        assert f'robot {r}: its map' in out


def _held_steps(run, robot):
    """Return the steps of ``robot``'s views its own coverage node fused, in step order."""
    path = run / f'robot_{robot}' / 'observations.csv'
    if not path.exists():
        return []
    with open(path, newline='') as f:
        return sorted(int(row['step']) for row in csv.DictReader(f)
                      if int(row['robot']) == robot)


def test_views_unacknowledged_when_a_robots_camera_and_node_die_are_sent_again(tmp_path):
    """Robot 1's camera and its coverage node killed together while the camera's step file
    lists views sent and not acknowledged (acknowledged with a checkpoint, written at most
    every checkpoint_period: long here): the node comes back from a checkpoint without them,
    and the restarted camera sends them again from its record, so no step is missing."""
    run = tmp_path / 'resend'
    launch = Launch(run, '--robots', str(ROBOTS), '--decentralised', '--out', str(run),
                    '--set', 'max_travel=40', '--set', 'stats_period=0.5',
                    '--set', 'checkpoint_period=20')
    try:
        assert wait_for(lambda: (m := _metrics(run, 1)) is not None
                        and _own(m, 1)['observations'] >= 2
                        and camera_steps.read_record(run, 1)[1], 120.0, 0.05), \
            launch.log('robot_1_camera_sim')
        launch.kill('viscover_ros.ros.nodes.camera_sim', '__ns:=/robot_1')
        launch.kill('viscover_ros.ros.nodes.coverage_controller', '__ns:=/robot_1')
        next_step, pending = camera_steps.read_record(run, 1)
        assert pending, 'acknowledged between the wait and the kill'
        assert wait_for(lambda: 'sent again' in launch.log('robot_1_camera_sim'), 120.0, 0.2), \
            launch.log('robot_1_camera_sim')
        # the views it goes on with make any step still missing below them a gap
        assert wait_for(lambda: max(_held_steps(run, 1), default=-1) >= next_step, 120.0, 0.2), \
            launch.log('robot_1_coverage_controller')
        rc, out = launch.finish(300)
    finally:
        if launch.proc.poll() is None:
            launch.proc.kill()
    _recovered(rc, out, 'robot_1/camera_sim', 'robot_1/coverage_controller')
    m = _metrics(run, 1)
    held = _held_steps(run, 1)
    assert m['observations_missed'] == 0, (m['observations_missed'], held)
    assert held == list(range(len(held))), held
    assert len(held) > next_step


def test_a_killed_lifecycle_manager_is_restarted_and_still_brings_back_a_node_that_dies(
        tmp_path):
    """The lifecycle manager killed mid-run: the team goes on, the launcher restarts it, and
    the restarted manager adopts the active nodes (it does not fail its bring-up on them), so
    robot 1's node killed afterwards comes back configured and active, from its checkpoint."""
    run = tmp_path / 'manager'
    launch = Launch(run, '--robots', str(ROBOTS), '--decentralised', '--set',
                    'max_travel=40', '--set', 'radio_range=1000', '--set', 'stats_period=0.5',
                    '--out', str(run))
    try:
        assert wait_for(lambda: all((m := _metrics(run, r)) is not None
                                    and _own(m, r)['observations'] >= 2
                                    for r in range(ROBOTS)), 120.0, 0.2), \
            launch.log('robot_1_coverage_controller')
        launch.kill('viscover_ros.ros.nodes.lifecycle_manager')
        moves = {r: _own(_metrics(run, r), r)['moves'] for r in range(ROBOTS)}
        # restarted, it finds the team up and says so
        assert wait_for(lambda: launch.log('lifecycle_manager').count(
            'the managed nodes are active') >= 2, 120.0, 0.2), launch.log('lifecycle_manager')
        assert 'bring-up failed' not in launch.log('lifecycle_manager')
        launch.kill('viscover_ros.ros.nodes.coverage_controller', '__ns:=/robot_1')
        assert wait_for(lambda: (m := _metrics(run, 1)) is not None
                        and m['restored_observations'] > 0
                        and _own(m, 1)['moves'] > moves[1], 120.0, 0.2), \
            launch.log('robot_1_coverage_controller') + launch.log('lifecycle_manager')
        rc, out = launch.finish(300)
    finally:
        if launch.proc.poll() is None:
            launch.proc.kill()
    _recovered(rc, out, 'lifecycle_manager', 'robot_1/coverage_controller')
    for r in (0, 2):  # they went on throughout
        assert _own(_metrics(run, r), r)['moves'] > moves[r], out[-2000:]
