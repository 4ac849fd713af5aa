"""A hostile peer on a real signed graph (issue C 1): the cases of hostile_team_corpus.py,
round after round during a 1-robot launch, are dropped and counted by stream and reason, the
services refuse them, and the team's map, metrics and battery equal the headless run of the
same seed exactly (one robot, noise off: nothing interleaves). The corpus is reported apart
from the test count at the end of the session."""

import csv
import json
import signal
import subprocess
import sys

import corpus_report
from hostile_team_corpus import CASES
import pytest

from ros_helpers import domain_id, node_env, PIAZZA, requires_ros, ROOT, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]
pytest_plugins = ['corpus_report']  # the corpus's line at the end of the session

SEED, BATTERY = 3, 40.0
NOISE_OFF = {f'odom_alpha{k}': 0.0 for k in range(1, 5)}
BY_KIND = {c.kind: c for c in CASES}


@pytest.fixture(scope='module')
def attacked(tmp_path_factory):
    """A 1-robot launch with hostile_peer.py on its domain from start to end; returns
    (metrics.json, the peer's report, run folder)."""
    tmp = tmp_path_factory.mktemp('hostile')
    domain = domain_id()
    run = tmp / 'run'
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--domain-id', str(domain), '--rate', '25', '--robots', '1', '--seed', str(SEED),
            '--out', str(run), '--set', f'max_travel={BATTERY}']
    for k, v in NOISE_OFF.items():
        argv += ['--set', f'{k}={v}']
    report = tmp / 'peer.json'
    launch = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peer = subprocess.Popen([sys.executable, str(ROOT / 'test' / 'hostile_peer.py'),
                             str(report), str(run)], env=node_env(domain),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        out, _ = launch.communicate(timeout=300)
    finally:
        peer.send_signal(signal.SIGINT)
        _, peer_err = peer.communicate(timeout=60)
        if launch.poll() is None:
            launch.kill()
            launch.wait()
    assert launch.returncode == 0, out[-3000:]
    assert wait_for(report.exists, 10), peer_err[-2000:]
    sent = json.loads(report.read_text())
    assert sent['rounds'] >= 3, f'the peer attacked for {sent["rounds"]} rounds: {peer_err}'
    return json.loads((run / 'metrics.json').read_text()), sent, run


def test_the_team_under_attack_does_exactly_what_it_does_alone(attacked):
    from viscover_ros.core import params as P
    from viscover_ros.scene.model import Scene
    from viscover_ros.sim.episode import run_episode

    m, _, run = attacked
    headless = run_episode(Scene.load(PIAZZA), P.resolve(overrides={
        'robots': 1, 'seed': SEED, 'max_travel': BATTERY, **NOISE_OFF}))
    with open(run / 'observations.csv', newline='') as f:
        poses = [(float(r['x']), float(r['y']), float(r['yaw'])) for r in csv.DictReader(f)]
    assert poses == [tuple(row[2:5]) for row in headless.observations]
    for key in ('voxels_observed', 'voxels_full', 'voxels_empty', 'rotations', 'moves'):
        assert m[key] == headless.metrics[key], key
    assert m['distance_m'] == pytest.approx(headless.metrics['distance_m'], abs=1e-9)
    assert m['robots'] == 1 and m['robots_lost'] == []
    assert [r['stopped'] for r in m['per_robot']] == ['battery']
    # what was dropped is the peer's only
    expected = {c.counted for c in CASES if c.counted}
    untrusted = {(stream, why) for stream, reasons in m['untrusted'].items() for why in reasons}
    assert untrusted == expected
    assert set(m['observations_dropped']) <= {why for stream, why in expected
                                              if stream == 'observation'}


@pytest.mark.parametrize('kind', list(BY_KIND))
def test_each_hostile_case_is_refused_and_counted(attacked, kind):
    m, sent, run = attacked
    case = BY_KIND[kind]
    n = sent['sent'][kind]
    assert n > 0, f'{case.name}: never sent'
    if case.counted:
        stream, why = case.counted
        # the cases counted under one key together: all of them, but those of the last two
        # rounds (sent between the controller's last metrics.json and its final stats, which
        # stop the peer)
        total = sum(sent['sent'][c.kind] for c in CASES if c.counted == case.counted)
        got = m['untrusted'].get(stream, {}).get(why, 0)
        per_round = -(-total // sent['rounds'])
        assert total - 2 * per_round <= got <= total, (case.name, got, total)
    if case.refused is not None:
        answers = sent['answers'][kind]
        assert answers, f'{case.name}: no answer'
        assert all(not ok and case.refused in text for ok, text in answers), answers[:3]
    if case.logged:
        name, text = case.logged
        assert text in (run / 'logs' / name).read_text(), (case.name, name)


corpus_report.register('hostile team corpus (a real signed graph)',
                       'test_each_hostile_case_is_refused_and_counted',
                       {c.kind: 'error' for c in CASES}, param='kind',
                       words=('refused and counted', 'accepted'))
