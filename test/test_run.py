"""`viscover run`: byte-for-byte reproducible for a seed, and SPEC's replay property."""

import json

import numpy as np
import pytest

from helpers import REPO, run_cli
from viscover_ros.core import params as P
from viscover_ros.core.metrics import replay
from viscover_ros.runs.files import OBSERVATIONS_HEADER, read_observations
from viscover_ros.scene.model import Scene

PIAZZA = REPO / 'maps' / 'piazza'
FILES = ('metrics.json', 'observations.csv', 'trajectory.csv', 'coverage_curve.csv',
         'decisions.csv', 'params.yaml')


def _run(out, seed, *extra):
    rc, stdout, stderr = run_cli(['run', '--scene', PIAZZA, '--robots', 2, '--seed', seed,
                                  '--out', out, '--set', 'max_travel=40', *extra])
    assert rc == 0, stderr
    assert 'voxels observed' in stdout
    return {name: (out / name).read_bytes() for name in FILES}


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    a = _run(tmp_path / 'a', 7)
    b = _run(tmp_path / 'b', 7)
    c = _run(tmp_path / 'c', 8)
    for name in FILES:
        assert a[name] == b[name], name
    assert a['metrics.json'] != c['metrics.json']
    assert a['observations.csv'] != c['observations.csv']
    ma, mc = json.loads(a['metrics.json']), json.loads(c['metrics.json'])
    assert (ma['seed'], mc['seed']) == (7, 8)


def test_run_folder_layout(tmp_path):
    files = _run(tmp_path / 'r', 2)
    m = json.loads(files['metrics.json'])
    for key in ('voxels_observed', 'voxels_full', 'voxels_empty', 'distance_m',
                'voxels_per_metre', 'mean_coverage', 'coverage_deviation', 'rotations',
                'robots', 'strategy', 'seed', 'per_robot', 'params'):
        assert key in m, key
    assert set(P.BY_NAME) <= set(m['params'])
    assert m['params']['max_travel'] == 40.0 and m['robots'] == 2
    assert len(m['per_robot']) == 2
    header = files['observations.csv'].decode().splitlines()[0]
    assert tuple(header.split(',')) == OBSERVATIONS_HEADER
    rows = read_observations(tmp_path / 'r' / 'observations.csv')
    assert len(rows) == m['observations']
    assert sorted({r[0] for r in rows}) == [0, 1]
    # steps count each robot's observations from 0
    for robot in (0, 1):
        steps = [r[1] for r in rows if r[0] == robot]
        assert steps == list(range(len(steps)))
    # params.yaml is a params file the schema reads back to the run's parameters
    back = P.load_yaml(tmp_path / 'r' / 'params.yaml')
    assert back == {k: v for k, v in m['params'].items() if k in P.BY_NAME}


@pytest.mark.parametrize('extra', [
    (),  # odometry noise on: the default
    ('--set', 'odom_alpha1=0', '--set', 'odom_alpha2=0', '--set', 'odom_alpha3=0',
     '--set', 'odom_alpha4=0'),
    ('--set', 'occlusion=true', '--strategy', 'uncoordinated'),
], ids=['noise', 'no-noise', 'occlusion'])
def test_replaying_observations_gives_back_the_metrics(tmp_path, extra):
    files = _run(tmp_path / 'r', 11, *extra)
    m = json.loads(files['metrics.json'])
    rows = read_observations(tmp_path / 'r' / 'observations.csv')
    poses = np.array([r[2:5] for r in rows])
    scene = Scene.load(PIAZZA)
    cmap = replay(scene, m['params'], poses)
    observed, full, empty = cmap.counts()
    assert observed == m['voxels_observed']
    assert full == m['voxels_full']
    assert empty == m['voxels_empty']
    assert cmap.mean_coverage() == m['mean_coverage']
    xs = (poses[:, :2] - np.asarray(scene.grid.origin[:2])) / scene.grid.size
    off_centre = np.abs(xs - np.floor(xs) - 0.5).max()
    if not extra:
        # with noise the robots end near, not at, their goal cell centres: the rows hold the
        # true poses, and the replay from them still agrees
        assert off_centre > 1e-3
    elif 'odom_alpha1=0' in extra:
        assert off_centre < 1e-9


def test_replay_of_other_poses_differs(tmp_path):
    files = _run(tmp_path / 'r', 11)
    m = json.loads(files['metrics.json'])
    rows = read_observations(tmp_path / 'r' / 'observations.csv')
    poses = np.array([r[2:5] for r in rows])
    poses[:, 2] += np.pi / 2  # every camera turned a quarter: other voxels
    cmap = replay(Scene.load(PIAZZA), m['params'], poses)
    assert cmap.counts()[0] != m['voxels_observed']
