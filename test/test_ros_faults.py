"""Faults injected for real into a running ROS 2 graph: killed robots, a killed controller, a
killed recorder, unreachable goals and a frozen robot. Each run is short (sim_rate 20)."""

import csv
import json
import signal
import subprocess
import sys

import numpy as np
import psutil
import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]


class Launch:
    """`viscover launch` running in the background."""

    def __init__(self, run, *args):
        self.run = run
        self.domain = domain_id()
        argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
                '--domain-id', str(self.domain), '--rate', '20', *args]
        self.out = open(run.parent / f'{run.name}.stdout', 'w+')
        self.proc = subprocess.Popen(argv, stdout=self.out, stderr=subprocess.STDOUT, text=True)

    def rows(self):
        path = self.run / 'observations.csv'
        if not path.exists():
            return []
        with open(path, newline='') as f:
            return list(csv.DictReader(f))

    def children(self, *needles):
        """Return the node processes of this run whose command line contains every needle."""
        out = []
        for p in psutil.process_iter(['cmdline']):
            cmd = ' '.join(p.info['cmdline'] or [])
            if str(self.run) in cmd and all(n in cmd for n in needles) \
                    and 'viscover_ros.cli' not in cmd:
                out.append(p)
        return out

    def kill(self, *needles):
        procs = self.children(*needles)
        assert procs, f'no process matching {needles!r}'
        for p in procs:
            p.send_signal(signal.SIGKILL)
        return procs

    def log(self, name):
        path = self.run / 'logs' / f'{name}.log'
        return path.read_text() if path.exists() else ''

    def finish(self, timeout=240):
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(30)
            raise
        self.out.seek(0)
        text = self.out.read()
        left = self.children('viscover_ros')
        assert not left, f'processes left behind: {[p.cmdline() for p in left]}'
        return self.proc.returncode, text

    def metrics(self):
        return json.loads((self.run / 'metrics.json').read_text())


# DDS after a SIGKILL: once in a while the recorder misses what the killed node's successor (or,
# in a fresh launch, the controller) publishes for seconds (a bag without the restarted
# controller's stats, a recovered bag whose /map came after the last complete chunk). The cause
# is not found (docs/design.md, Limitations): these tests run once more before they fail.
RERUN_AFTER_SIGKILL = pytest.mark.flaky(reruns=1)


def last_stats(bag):
    from rosbags.highlevel import AnyReader

    from viscover_ros.runs.typestore import typestore

    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == '/coverage/stats']
        msgs = [reader.deserialize(raw, c.msgtype)
                for c, _, raw in reader.messages(connections=conns)]
    return msgs


@RERUN_AFTER_SIGKILL
def test_killed_explorer_is_lost_stays_lost_and_the_others_finish(tmp_path):
    """Robot 1's explorer is SIGKILLed (its simulator lives on, still publishing its status):
    lost, and still lost after the controller is killed and restarted; the others go on and
    stop as asked (their batteries outlast every step: nothing here races their battery)."""
    run = tmp_path / 'kill_robot'
    launch = Launch(run, '--robots', '3', '--strategy', 'coordinated_plus', '--seed', '1',
                    '--record', str(run), '--set', 'max_travel=5000.0',
                    '--set', 'robot_timeout=3.0')
    assert wait_for(lambda: sum(r['robot'] == '1' for r in launch.rows()) >= 2, 120), \
        'robot 1 never observed'
    launch.kill('viscover_ros.ros.nodes.explorer', '__ns:=/robot_1')
    assert wait_for(lambda: 'robot 1 lost' in launch.log('coverage_controller'), 30)
    assert wait_for(lambda: json.loads(np.load(run / 'checkpoint.npz')['meta'].tobytes())[
        'records']['1']['lost'], 30), 'the lost robot is in the checkpoint'
    launch.kill('viscover_ros.ros.nodes.coverage_controller')
    assert wait_for(lambda: 'restored' in launch.log('coverage_controller'), 60), \
        'the controller was not restarted from its checkpoint'
    # the restarted controller answers the healthy robots again
    fused = len(launch.rows())
    assert wait_for(lambda: {'0', '2'} <= {r['robot'] for r in launch.rows()[fused:]}, 60)
    launch.proc.send_signal(signal.SIGINT)
    status, out = launch.finish()
    assert status == 130, out
    assert 'robot_1/explorer died' in out
    assert 'coverage_controller died (exit -9); restarting it' in out
    metrics = launch.metrics()
    assert metrics['robots_lost'] == [1]
    per = {r['robot']: r for r in metrics['per_robot']}
    assert per[1]['lost'] and not per[0]['lost'] and not per[2]['lost']
    assert per[0]['stopped'] == per[2]['stopped'] == 'interrupted (Ctrl-C)'
    log = launch.log('coverage_controller')
    assert 'robot 1 lost' in log and 'reservation are released' in log
    assert 'robot 1 is back' not in log, "its simulator's status is not its explorer's life"
    stats = last_stats(run / 'bag')
    final = {r.robot_id: r for r in stats[-1].robots}
    assert final[1].lost and not final[1].finished
    assert final[0].finished and final[2].finished
    lost = [{r.robot_id: r for r in s.robots}[1].lost for s in stats]
    assert not lost[0], 'robot 1 was alive before it was killed'
    first = lost.index(True)
    assert all(lost[first:]), 'once lost, robot 1 stays lost (also across the restart)'


def checkpoint_rows(run):
    """The observation rows in the run's checkpoint (none before the first one is written;
    it is replaced atomically, so a file there is whole)."""
    from viscover_ros.runs import checkpoint

    try:
        with np.load(run / 'checkpoint.npz') as z:
            meta = json.loads(z['meta'].tobytes())
    except FileNotFoundError:
        return []
    rows, width = meta['tables']['rows']  # its rows are in the table file beside it
    return checkpoint.TableFiles(run / 'checkpoint.npz').read('rows', rows, width).tolist()


@RERUN_AFTER_SIGKILL
def test_killed_controller_restarts_from_its_checkpoint(tmp_path):
    from viscover_ros.core import params as P
    from viscover_ros.core.metrics import replay
    from viscover_ros.scene.model import Scene

    run = tmp_path / 'kill_controller'
    launch = Launch(run, '--robots', '2', '--strategy', 'coordinated', '--seed', '2',
                    '--out', str(run), '--set', 'max_travel=25.0')
    # killed early in a long run: the run is still going (not winding down) at the kill. With
    # turning paid from the battery (issue 8) coordinated robots turn in place a lot, so 25 m
    # make dozens of goals each; 120 m would make hundreds, beyond the launch's time limit
    # the checkpoint is written in the background at most every checkpoint_period, so it can
    # lag the run files: wait for a checkpoint that holds 6 observations, then kill
    assert wait_for(lambda: len(checkpoint_rows(run)) >= 6, 120)
    launch.kill('viscover_ros.ros.nodes.coverage_controller')
    # the checkpoint of the controller that was killed: the state to come back to (fused
    # observations it did not hold yet were not acknowledged, so their senders send them again)
    saved = checkpoint_rows(run)
    status, out = launch.finish()
    assert 'coverage_controller died (exit -9); restarting it' in out
    assert status == 1, 'a crash, even one recovered from, is reported'
    metrics = launch.metrics()
    assert metrics['restored_observations'] >= len(saved) >= 6
    rows = launch.rows()
    poses = [(float(r['x']), float(r['y']), float(r['yaw'])) for r in rows]
    assert [tuple(map(float, s[2:5])) for s in saved] == poses[:len(saved)], \
        'the restarted map starts from the one before the kill'
    assert len(rows) > len(saved), 'and goes on from there'
    params = {**P.defaults(), **{k: v for k, v in metrics['params'].items() if k in P.BY_NAME}}
    cmap = replay(Scene.load(PIAZZA), params, np.array(poses))
    assert cmap.counts()[0] == metrics['voxels_observed']
    assert cmap.counts()[1] == metrics['voxels_full']
    # nothing lost: every observation the explorers sent was fused
    total = 0
    for r in range(2):
        log = (run / 'logs' / f'robot_{r}_explorer.log').read_text()
        total += int(log.rsplit('observations ', 1)[1].split()[0])
    assert metrics['observations'] == total


def test_unreachable_and_frozen_goals_are_blacklisted(tmp_path):
    run = tmp_path / 'blacklist'
    launch = Launch(run, '--robots', '1', '--strategy', 'coordinated', '--seed', '4',
                    '--out', str(run), '--set', 'max_travel=40.0',
                    '--set', 'fault_reject_goal=2', '--set', 'fault_stall_goal=4',
                    '--set', 'stuck_timeout=5.0')
    status, out = launch.finish()
    assert status == 0, out
    explorer = (run / 'logs' / 'robot_0_explorer.log').read_text()
    controller = (run / 'logs' / 'coverage_controller.log').read_text()
    assert 'goal cancelled' in explorer  # no motion for stuck_timeout
    assert controller.count('blacklisted') == 2
    assert '(rejected by navigate_to_pose)' in controller and '(stuck' in controller
    with open(run / 'decisions.csv', newline='') as f:
        decisions = list(csv.DictReader(f))
    goals = [(d['goal_x'], d['goal_y']) for d in decisions]
    # the goal rejected (the 2nd) and the one it froze on (the 4th) are never handed out again
    for k in (1, 3):
        assert goals[k] not in goals[k + 1:]
    assert launch.metrics()['per_robot'][0]['stopped'] == 'battery'


@RERUN_AFTER_SIGKILL
def test_killed_recorder_leaves_a_readable_bag(tmp_path):
    from viscover_ros.runs import bags as bagtools

    run = tmp_path / 'kill_recorder'
    launch = Launch(run, '--robots', '2', '--strategy', 'coordinated', '--seed', '5',
                    '--record', str(run), '--set', 'max_travel=50.0')
    assert wait_for(lambda: len(launch.rows()) >= 6, 120)
    # let the recorder flush at least one chunk with observations in it
    assert wait_for(lambda: (run / 'bag' / 'bag.mcap').stat().st_size > 1_200_000, 30)
    launch.kill('viscover_ros.ros.nodes.recorder')
    status, out = launch.finish()
    assert status == 1, out
    assert 'truncated at byte' in out and 'recovered' in out
    assert (run / 'bag' / 'metadata.yaml').exists()
    assert (run / 'bag' / 'bag.mcap.truncated').exists()
    counts = {t: n for t, (_, n) in bagtools.info(run / 'bag').items()}
    assert counts['/map'] == 1 and counts['/scene/points'] == 1
    assert counts['/observations'] >= 1
    assert counts['/observations'] <= launch.metrics()['observations']
