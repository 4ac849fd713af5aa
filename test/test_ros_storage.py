"""The run's storage through the real launcher: a full disk is a clear stop (issue C item 3), and
a recorder that stalls either keeps every view or the launcher says what the bag lacks (item 4).

Each launch is short (two robots, sim_rate 25); the full disk is a small tmpfs, mounted for the
test (skipped where mounting is not permitted) and always unmounted.
"""

import csv
import json
import signal
import subprocess
import sys
import time

import psutil
import pytest

from helpers import small_tmpfs
from ros_helpers import domain_id, PIAZZA, requires_ros

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]

FULL_DISK_BOUND = 120.0  # [s] a full-disk launch ends within this (it stalled 234 s before)
STALL = 12.0  # [s] the recorder is held (SIGSTOP): longer than observation_history's views take


def _argv(run, *args):
    return [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--domain-id', str(domain_id()), '--rate', '25', '--robots', '2', '--strategy',
            'coordinated', '--seed', '0', '--record', str(run), *args]


def _leftovers(run):
    return [p.info['cmdline'] for p in psutil.process_iter(['cmdline'])
            if str(run) in ' '.join(p.info['cmdline'] or [])]


def _bag_observations(bag):
    from rosbags.highlevel import AnyReader

    from viscover_ros.runs.typestore import typestore

    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == '/observations']
        return {(m.robot_id, m.step) for m in (reader.deserialize(raw, c.msgtype)
                                               for c, _, raw in reader.messages(conns))}


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MiB tmpfs on tmp_path/disk (skip when mounting is not permitted)."""
    with small_tmpfs(tmp_path / 'disk', '3m') as disk:
        yield disk


def test_a_full_disk_launch_ends_in_order_and_names_the_path(small_disk):
    run = small_disk / 'run'
    start = time.monotonic()
    done = subprocess.run(_argv(run, '--set', 'max_travel=60.0', '--duration', '150'),
                          capture_output=True, text=True, timeout=FULL_DISK_BOUND + 60)
    took = time.monotonic() - start
    assert not _leftovers(run)
    out = done.stdout + done.stderr
    assert took < FULL_DISK_BOUND, f'{took:.0f} s: ' + out[-3000:]
    assert done.returncode == 1, out[-3000:]
    # one last line, naming the file that filled, from the launcher (not a bare errno)
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith('viscover launch: '), done.stderr[-2000:]
    path = last.removeprefix('viscover launch: ').split(': ')[0]
    assert path.startswith(str(run) + '/') and 'No space left on device' in last, last
    assert 'viscover: error' not in out and 'Traceback' not in out
    # stopped in order: the explorers said why, no node crashed on the error
    assert 'stopping the run' in done.stdout
    assert 'restarting it' not in done.stdout, 'the controller never dies of a full disk'
    assert 'stopped: the run folder cannot be written' in done.stdout
    # the bag reads (closed at its last complete chunk, or recovered)
    bag = run / 'bag'
    assert (bag / 'metadata.yaml').exists()
    from viscover_ros.runs import bags

    assert bags.check(bag)
    assert _bag_observations(bag)
    # metrics.json is there (the controller's final one, saying what failed), or the reason
    metrics = run / 'metrics.json'
    if metrics.exists():
        m = json.loads(metrics.read_text())
        assert m['observations'] > 0
        assert any('No space left on device' in line for line in m['storage_errors'])
    else:
        assert f'{metrics}: not written' in done.stdout


def test_a_recorder_stalled_past_the_histories_loses_nothing_or_says_what(tmp_path):
    run = tmp_path / 'run'
    proc = subprocess.Popen(_argv(run, '--set', 'max_travel=50.0', '--duration', '150'),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        for line in proc.stdout:  # waits on the launcher's own words, no sleep
            lines.append(line)
            if line.startswith('graph up'):
                break
        recorder = next(p for p in psutil.process_iter(['cmdline'])
                        if 'viscover_ros.ros.nodes.recorder' in ' '.join(p.info['cmdline'] or [])
                        and str(run) in ' '.join(p.info['cmdline']))
        recorder.send_signal(signal.SIGSTOP)
        try:
            time.sleep(STALL)  # the stimulus: the recorder held while the team goes on
        finally:
            recorder.send_signal(signal.SIGCONT)
        rest, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = ''.join(lines) + rest
    assert proc.returncode == 0, out[-3000:] + err[-3000:]
    assert not _leftovers(run)
    with open(run / 'observations.csv', newline='') as f:
        held = {(int(r['robot']), int(r['step'])) for r in csv.DictReader(f)}
    in_bag = _bag_observations(run / 'bag')
    missing = held - in_bag
    gap = json.loads((run / 'metrics.json').read_text())['bag_gap']
    assert gap['observations'] == len(held) > 10
    assert gap['observations_missing'] == len(missing)
    assert sorted(map(tuple, gap['missing'])) == sorted(missing)[:len(gap['missing'])]
    if missing or gap['goals_missing']:
        gap_lines = [ln for ln in out.splitlines() if ln.startswith('bag ') and 'lacks' in ln]
        assert len(gap_lines) == 1, out[-3000:]
        assert f'lacks {len(missing)} of {len(held)} observations' in gap_lines[0]
