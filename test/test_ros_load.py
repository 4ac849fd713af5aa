"""16 robots on one controller (coordinated_plus), 8 robots per process: every next_goal is
answered, no two robots are sent to the same cell at the same time, no observation is lost.
(32 robots and the request latencies: benchmarks/load.py.)"""

import csv
import json
import math
import re
import subprocess
import sys

import psutil
import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]

ROBOTS = 16


def goal_intervals(decisions, end, stops=None):
    """Return [(robot, cell, start, stop)]: a goal is held from its decision to the robot's next
    decision, or until the robot stopped (stops: {robot: wall time}), or the end of the run."""
    by_robot = {}
    for d in decisions:
        by_robot.setdefault(int(d['robot']), []).append(d)
    out = []
    for robot, ds in by_robot.items():
        ds.sort(key=lambda d: float(d['t_s']))
        for k, d in enumerate(ds):
            stop = float(ds[k + 1]['t_s']) if k + 1 < len(ds) else (stops or {}).get(robot, end)
            out.append((robot, (d['goal_x'], d['goal_y']), float(d['t_s']), stop))
    return out


def test_sixteen_robots_on_one_controller(tmp_path):
    run = tmp_path / 'load'
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--domain-id', str(domain_id()), '--rate', '20', '--robots', str(ROBOTS),
            '--strategy', 'coordinated_plus', '--seed', '7', '--out', str(run),
            '--robots-per-process', '8', '--set', 'max_travel=25.0',
            '--startup-timeout', '120']
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert not [p for p in psutil.process_iter(['cmdline'])
                if str(run) in ' '.join(p.info['cmdline'] or [])]
    metrics = json.loads((run / 'metrics.json').read_text())
    # every next_goal answered: the only call allowed to go unanswered is a robot's very first
    # (DDS can drop the response of a call made just after discovery; it is retried)
    calls = 0
    for r in range(ROBOTS):
        with open(run / 'logs' / f'robot_{r}_requests.csv', newline='') as f:
            rows = list(csv.DictReader(f))
        assert rows, f'robot {r} never asked for a goal'
        lost = [k for k, row in enumerate(rows) if row['answered'] != 'True']
        assert lost in ([], [0]), f'robot {r}: requests {lost} went unanswered'
        assert rows[-1]['answered'] == 'True'
        calls += len(rows)
    assert calls >= ROBOTS
    # no observation lost: what the explorers say they sent was all fused
    sent = 0
    for log in (run / 'logs').glob('robots_*.log'):
        sent += sum(int(n) for n in re.findall(r'stopped: [^;]*; observations (\d+)',
                                               log.read_text()))
    assert metrics['observations'] == sent
    assert sum(r['observations'] for r in metrics['per_robot']) == sent
    # nothing dropped but a resent copy of a view already held (its acknowledgement came after
    # observation_resend: by design dropped as a duplicate, never fused twice; seen once in a
    # run on two cores that a sweep was loading)
    assert not set(metrics['observations_dropped']) - {'duplicate'}, \
        metrics['observations_dropped']
    # the controller timed every request it answered: one row per decision, phases that fit in
    # the time the request spent in the controller
    with open(run / 'next_goal_timing.csv', newline='') as f:
        timing = list(csv.DictReader(f))
    with open(run / 'decisions.csv', newline='') as f:
        assert len(timing) >= len(list(csv.DictReader(f)))
    for row in timing:
        phases = sum(float(row[k]) for k in ('wait_arrival_s', 'fusion_s', 'wake_s', 'lock_s',
                                              'decision_s'))
        assert phases <= float(row['server_s']) + 1e-6, row
        assert float(row['decision_s']) > 0 or row['success'] == '0', row
        assert min(float(row[k]) for k in row if k.endswith('_s')) >= 0, row
    # rmw's source and received timestamps split the request's way in (the same clock as the
    # stamp: seconds since the epoch): both known, both within it
    split = [(float(r['sender_s']), float(r['queue_s']), float(r['inbound_s'])) for r in timing]
    known = [x for x in split if all(math.isfinite(v) for v in x)]
    assert len(known) >= 0.9 * len(split), split[:5]
    assert all(s + q <= i + 1e-6 for s, q, i in known), known[:5]
    # never two robots holding the same goal cell at the same time
    with open(run / 'decisions.csv', newline='') as f:
        decisions = list(csv.DictReader(f))
    end = max(float(d['t_s']) for d in decisions) + 1e6
    # a robot that stopped holds no goal any more (the controller dropped its reservation)
    stops = {int(r): float(t) for log in (run / 'logs').glob('robots_*.log')
             for t, r in re.findall(r'\[(\d+\.\d+)\] \[robot_\d+\.explorer\]: robot (\d+): '
                                    r'stopped:', log.read_text())}
    held = goal_intervals(decisions, end, stops)
    for i, (ra, ca, sa, ea) in enumerate(held):
        for rb, cb, sb, eb in held[i + 1:]:
            if ra != rb and ca == cb:
                assert ea <= sb or eb <= sa, f'robots {ra} and {rb} both sent to {ca}'
