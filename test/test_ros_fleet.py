"""A fleet process (--robots-per-process K: K simulators ticked by one timer, one /tf message,
and their explorers) behaves as K single-robot processes: with the odometry noise off and the
uncoordinated strategy (each robot's decisions depend on its own views only), every robot is
sent to the same goals and observes from the same poses either way (the fleet's explorers
driving their simulators by direct calls, the others through navigate_to_pose)."""

import csv
import subprocess
import sys

import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]

ROBOTS = 3
NOISE_OFF = [a for k in range(1, 5) for a in ('--set', f'odom_alpha{k}=0.0')]


def _run(run, per_process):
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--domain-id', str(domain_id()), '--rate', '20', '--robots', str(ROBOTS),
            '--strategy', 'uncoordinated', '--seed', '4', '--out', str(run),
            '--robots-per-process', str(per_process), '--set', 'max_travel=30.0',
            '--startup-timeout', '120', *NOISE_OFF]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = {}
    for name, keys in (('decisions.csv', ('goal_x', 'goal_y', 'goal_yaw')),
                       ('observations.csv', ('x', 'y', 'yaw'))):
        with open(run / name, newline='') as f:
            rows = list(csv.DictReader(f))
        for r in range(ROBOTS):
            out[name, r] = [tuple(round(float(row[k]), 6) for k in keys)
                            for row in rows if int(row['robot']) == r]
    return out


def test_a_fleet_process_drives_its_robots_as_single_robot_processes(tmp_path):
    """The fleet's explorers drive their simulators by direct calls (in_process_navigation),
    the single-robot processes through navigate_to_pose: the same goals and views."""
    from viscover_ros.ros.nodes.explorer import IN_PROCESS

    alone = _run(tmp_path / 'alone', 1)
    fleet = _run(tmp_path / 'fleet', ROBOTS)
    log = (tmp_path / 'fleet' / 'logs' / f'robots_0-{ROBOTS - 1}.log').read_text()
    assert log.count(IN_PROCESS) == ROBOTS
    assert not any(IN_PROCESS in f.read_text() for f in (tmp_path / 'alone' / 'logs').glob('*')
                   if f.is_file())
    for r in range(ROBOTS):
        assert len(alone['decisions.csv', r]) >= 2, f'robot {r} hardly moved'
        assert fleet['decisions.csv', r] == alone['decisions.csv', r], f'robot {r} goals'
        assert fleet['observations.csv', r] == alone['observations.csv', r], f'robot {r} views'
