"""viscover view's page, read back without a browser: self-contained, its data equal to the
replay, the vendored three.js intact, bad input refused, the size bounded on big scenes.

The page is decoded here independently of the viewer's JavaScript: base64, gzip, the byte
shuffle and the run-wise differences of page.py's Blob, as its docstrings define them.
"""

import base64
import gzip
import hashlib
import json
import re

import numpy as np
import pytest

from helpers import REPO, run_cli
from viscover_ros.core import params as P
from viscover_ros.runs.files import write_run
from viscover_ros.sim.episode import run_episode
from viscover_ros.sim.timeline import build_timeline
from viscover_ros.view import page as V

SIZE_LIMIT = 20e6  # [bytes] the page of a 1e6-voxel scene stays under this (issue 10)
TYPES = {'u1': '<u1', 'u2': '<u2', 'u4': '<u4', 'i1': '<i1', 'f4': '<f4'}


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory, piazza):
    """A headless 2-robot run on the piazza, with a per-robot key no release has yet."""
    params = P.resolve(overrides={'robots': 2, 'max_travel': 40.0, 'seed': 2,
                                  'scene': str(REPO / 'maps' / 'piazza')})
    result = run_episode(piazza, params)
    result.metrics['scene'] = str(REPO / 'maps' / 'piazza')
    for r in result.metrics['per_robot']:
        r['future_metric'] = 7 + r['robot']  # another branch adds metrics: they must show
    result.metrics['team_future_metric'] = 'yes'
    out = tmp_path_factory.mktemp('view') / 'run'
    write_run(out, result)
    return out


def decode(page):
    """Return (data JSON, {module name: text}, blob bytes) of a page's HTML."""
    def script(name):
        m = re.search(rf'<script id="{name}" type="application/json">(.*?)</script>', page, re.S)
        return json.loads(m.group(1))

    payload = script('viscover-payload')
    modules = {k: gzip.decompress(base64.b64decode(v)).decode() for k, v in
               payload['modules'].items()}
    return script('viscover-data'), modules, gzip.decompress(base64.b64decode(payload['blob']))


def array(blob, d):
    """Return one packed array of the blob (un-shuffled)."""
    dtype = np.dtype(TYPES[d['t']])
    raw = np.frombuffer(blob, np.uint8, d['n'] * dtype.itemsize, d['o'])
    if d['s']:
        raw = raw.reshape(dtype.itemsize, d['n']).T
    return np.ascontiguousarray(raw).view(dtype).ravel()


def undelta(delta, starts):
    out = np.empty(len(delta), dtype=np.int64)
    for i, (d, s) in enumerate(zip(delta.astype(np.int64), starts)):
        out[i] = d if s else out[i - 1] + d
    return out


def test_the_page_is_one_self_contained_file(run_dir, tmp_path):
    out = tmp_path / 'page.html'
    rc, stdout, err = run_cli(['view', run_dir, '--out', out])
    assert rc == 0, err
    assert f'wrote {out}' in stdout and 'no network' in stdout
    page = out.read_text()
    # nothing is fetched: no src or href attributes, no stylesheet links, and the CSP says so
    assert not re.search(r'\ssrc\s*=|<link|\shref\s*=', page)
    csp = re.search(r'Content-Security-Policy" content="([^"]+)"', page).group(1)
    assert "default-src 'none'" in csp and 'http' not in csp
    assert V.written_by_viscover(out)
    _, modules, _ = decode(page)
    # the modules are the vendored files (three.module.js with its one import renamed)
    for name, path in V.MODULES.items():
        text = path.read_text()
        if name == 'three':
            assert text.count(V.CORE_IMPORT) == modules[name].count("from 'three/core'") >= 1
            text = text.replace(V.CORE_IMPORT, "from 'three/core'")
        assert modules[name] == text, name


def test_the_data_is_the_replay_of_the_run(run_dir, piazza, tmp_path):
    out = tmp_path / 'page.html'
    assert run_cli(['view', run_dir, '--out', out])[0] == 0
    data, _, blob = decode(out.read_text())
    (run,) = data['runs']
    metrics = json.loads((run_dir / 'metrics.json').read_text())
    # whatever metrics.json holds is shown: every key, and every per-robot key
    assert run['metrics']['team_future_metric'] == 'yes'
    assert [r['future_metric'] for r in run['per_robot']] == [7, 8]
    assert run['params'] == metrics['params'] and run['kind'] == 'headless'
    a = {k: array(blob, d) for k, d in run['arrays'].items()}
    obs = np.loadtxt(run_dir / 'observations.csv', delimiter=',', skiprows=1, ndmin=2)
    params = V.effective_params(metrics)
    timeline = build_timeline(piazza, params, obs[:, 2:5])
    assert run['timeline']['steps'] == len(obs) == metrics['observations']
    assert a['observed'][-1] == metrics['voxels_observed']
    assert a['full'][-1] == metrics['voxels_full']
    assert a['mean_coverage'][-1] == pytest.approx(metrics['mean_coverage'], abs=1e-6)
    assert np.array_equal(a['observed'], timeline.observed)
    first = a['first']
    voxel = undelta(a['voxel_delta'], np.r_[True, first[1:] != first[:-1]])
    assert np.array_equal(voxel, timeline.voxel) and np.array_equal(first, timeline.first)
    starts = np.zeros(len(a['change_slot_delta']), dtype=bool)
    starts[a['change_offsets'][:-1][a['change_offsets'][:-1] < len(starts)]] = True
    assert np.array_equal(undelta(a['change_slot_delta'], starts), timeline.change_slot)
    assert np.array_equal(a['change_psi'], timeline.change_psi)
    # team distance: each robot's odometer at its latest view, summed
    assert a['team_distance'][-1] == pytest.approx(
        sum(r['distance_m'] for r in metrics['per_robot']), abs=1e-3)
    assert np.allclose(a['obs_pose'].reshape(-1, 3), obs[:, 2:5], atol=1e-5)
    # the points, quantised over their box, are the scene's to within 2 mm
    q = a['points'].reshape(-1, 3).astype(np.float64) / 65535.0
    points = np.asarray(run['scene']['points_lo']) + q * run['scene']['points_span']
    assert len(points) == len(piazza.points)
    assert np.abs(points - piazza.points).max() < 2e-3
    # trajectories from trajectory.csv: every vertex is shown by the end
    assert run['trajectory_source'] == 'trajectory.csv'
    assert all(array(blob, t['step']).max() <= len(obs) for t in run['trajectories'])
    assert not run['notes']


def test_vendored_three_js_is_the_npm_release():
    manifest = json.loads((V.VENDOR / 'MANIFEST.json').read_text())
    assert manifest['package'] == 'three' and manifest['license'] == 'MIT'
    for name, entry in manifest['files'].items():
        digest = hashlib.sha256((V.VENDOR / name).read_bytes()).hexdigest()
        assert digest == entry['sha256'], f'{name} differs from three@{manifest["version"]}'
    assert 'MIT License' in (V.VENDOR / 'LICENSE').read_text()
    script = (REPO / 'scripts' / 'vendor_three.py').read_text()
    assert f"THREE_VERSION = '{manifest['version']}'" in script


def test_a_file_viscover_did_not_write_is_never_replaced(run_dir, tmp_path):
    mine = tmp_path / 'notes.html'
    mine.write_text('<html>my own notes</html>')
    rc, _, err = run_cli(['view', run_dir, '--out', mine])
    assert rc == 2 and 'not a page viscover view wrote' in err and 'Traceback' not in err
    assert mine.read_text() == '<html>my own notes</html>'
    page = tmp_path / 'page.html'
    assert run_cli(['view', run_dir, '--out', page])[0] == 0
    before = page.stat().st_mtime_ns
    assert run_cli(['view', run_dir, '--out', page])[0] == 0  # its own page: replaced
    assert page.stat().st_mtime_ns >= before and V.written_by_viscover(page)


@pytest.mark.parametrize('case, message', [
    ('no folder', 'no such run folder'),
    ('no metrics', 'metrics.json: missing'),
    ('bad metrics', 'metrics.json: not valid JSON'),
    ('bad row', 'observations.csv, line 3: expected robot,step,x,y,yaw,distance_m'),
    ('robot out of range', 'observations.csv, line 2'),
    ('no scene', 'is not found; give --scene'),
    ('three runs', 'one run folder, or two'),
])
def test_bad_run_folders_are_refused_in_one_line(run_dir, tmp_path, case, message):
    bad = tmp_path / 'bad'
    if case != 'no folder':
        bad.mkdir()
        for name in ('metrics.json', 'observations.csv'):
            (bad / name).write_bytes((run_dir / name).read_bytes())
    rows = (run_dir / 'observations.csv').read_text().splitlines()
    argv = ['view', bad]
    if case == 'no metrics':
        (bad / 'metrics.json').unlink()
    elif case == 'bad metrics':
        (bad / 'metrics.json').write_text('{"voxels_observed": 1,')
    elif case == 'bad row':
        (bad / 'observations.csv').write_text('\n'.join(rows[:2] + ['0,1,nan,2,3,4']) + '\n')
    elif case == 'robot out of range':
        (bad / 'observations.csv').write_text('\n'.join([rows[0], '9,0,1,2,3,4']) + '\n')
    elif case == 'no scene':
        doc = json.loads((bad / 'metrics.json').read_text())
        doc['scene'] = doc['params']['scene'] = 'maps/no_such_scene'
        (bad / 'metrics.json').write_text(json.dumps(doc))
    elif case == 'three runs':
        argv = ['view', run_dir, run_dir, run_dir]
    rc, _, err = run_cli(argv)
    assert rc == 2, err
    assert message in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.rglob('*.html'))


def test_a_scene_named_on_the_command_line_replaces_a_moved_one(run_dir, tmp_path):
    moved = tmp_path / 'moved'
    moved.mkdir()
    for name in ('metrics.json', 'observations.csv'):
        (moved / name).write_bytes((run_dir / name).read_bytes())
    doc = json.loads((moved / 'metrics.json').read_text())
    doc['scene'] = doc['params']['scene'] = str(tmp_path / 'gone')
    (moved / 'metrics.json').write_text(json.dumps(doc))
    rc, stdout, err = run_cli(['view', moved, '--scene', REPO / 'maps' / 'piazza'])
    assert rc == 0, err
    assert (moved / 'view.html').exists() and 'straight lines between the views' in stdout


def test_a_run_with_no_views_still_gives_a_page(run_dir, tmp_path):
    empty = tmp_path / 'empty'
    empty.mkdir()
    (empty / 'metrics.json').write_bytes((run_dir / 'metrics.json').read_bytes())
    (empty / 'observations.csv').write_text('robot,step,x,y,yaw,distance_m\n')
    rc, stdout, err = run_cli(['view', empty])
    assert rc == 0, err
    data, _, _ = decode((empty / 'view.html').read_text())
    assert data['runs'][0]['timeline']['steps'] == 0
    assert 'gives 0 voxels observed' in stdout  # it says the replay differs from the metrics


def test_a_damaged_trajectory_falls_back_to_the_views_and_says_where(run_dir, tmp_path):
    damaged = tmp_path / 'damaged'
    damaged.mkdir()
    for name in ('metrics.json', 'observations.csv', 'trajectory.csv'):
        (damaged / name).write_bytes((run_dir / name).read_bytes())
    lines = (damaged / 'trajectory.csv').read_text().splitlines()
    lines[4] = '0,1,0.5,not-a-number,2.0,0.0,0.0'
    (damaged / 'trajectory.csv').write_text('\n'.join(lines) + '\n')
    rc, stdout, err = run_cli(['view', damaged])
    assert rc == 0, err
    assert 'trajectory.csv, line 5' in stdout and 'straight lines between the views' in stdout
    data, _, _ = decode((damaged / 'view.html').read_text())
    assert data['runs'][0]['trajectory_source'] == 'straight lines between the views'


@pytest.mark.slow
def test_the_page_of_a_million_voxel_scene_stays_under_the_limit(tmp_path):
    """A real run on the benchmark's synthetic 1e6-voxel town, and the worst case the
    decimation allows (every budget full: 400,000 voxels, 3,000,000 changes, 200,000 points)."""
    from viscover_ros.bench import scale_scene

    scene = scale_scene(1_000_000, 1_000_000)
    assert scene.grid.n_voxels >= 1_000_000
    scene.save(tmp_path / 'town')
    params = P.resolve(overrides={'robots': 4, 'max_travel': 100.0, 'seed': 1,
                                  'scene': str(tmp_path / 'town')})
    result = run_episode(scene, params)
    result.metrics['scene'] = str(tmp_path / 'town')
    write_run(tmp_path / 'run', result)
    rc, stdout, err = run_cli(['view', tmp_path / 'run', '--out', tmp_path / 'town.html'])
    assert rc == 0, err
    size = (tmp_path / 'town.html').stat().st_size
    assert size < SIZE_LIMIT, f'{size / 1e6:.1f} MB'
    data, _, _ = decode((tmp_path / 'town.html').read_text())
    assert data['runs'][0]['scene']['points_shown'] == V.MAX_POINTS < len(scene.points)
    # the worst case: every decimation budget used, on the same scene
    page, _ = V.page_of([V.budget_run(scene, result.metrics, params)])
    assert len(page.encode()) < SIZE_LIMIT, f'{len(page.encode()) / 1e6:.1f} MB'


# ------------------------------------------------------------------ a decentralised team

PEER_SETTINGS = {'robots': 3, 'max_travel': 25.0, 'seed': 4, 'team_mode': 'decentralised',
                 'strategy': 'coordinated_plus', 'radio_range': 15.0, 'radio_blocking': True,
                 'radio_loss': 0.2, 'radio_latency': 0.5}


@pytest.fixture(scope='module')
def peer_run(tmp_path_factory, piazza):
    """A headless decentralised 3-robot run on the piazza (a short, walled, lossy radio) and
    its EpisodeResult, whose PeerTeam holds each robot's own map."""
    params = P.resolve(overrides={**PEER_SETTINGS, 'scene': str(REPO / 'maps' / 'piazza')})
    result = run_episode(piazza, params)
    result.metrics['scene'] = str(REPO / 'maps' / 'piazza')
    out = tmp_path_factory.mktemp('peers') / 'run'
    write_run(out, result)
    return out, result


def timeline_of(arrays, blob):
    """Return a sim.timeline.Timeline of a packed timeline's arrays (what psi_at needs)."""
    from viscover_ros.sim.timeline import Timeline

    a = {k: array(blob, d) for k, d in arrays.items()}
    first = a['first'].astype(np.int64)
    voxel = undelta(a['voxel_delta'], np.r_[True, first[1:] != first[:-1]])
    starts = np.zeros(len(a['change_slot_delta']), dtype=bool)
    starts[a['change_offsets'][:-1][a['change_offsets'][:-1] < len(starts)]] = True
    return a, Timeline(len(a['observed']) - 1, 1, None, 1.0, None, a['observed'], a['full'],
                       a['mean_coverage'], voxel, first, a['first_psi'], a['frame_end'],
                       a['change_offsets'], undelta(a['change_slot_delta'], starts),
                       a['change_psi'], None)


def test_each_robots_map_on_the_page_is_its_own_map_in_the_core(peer_run, tmp_path):
    from viscover_ros.core.fusion import FIXED_ONE
    from viscover_ros.sim.timeline import quantise

    folder, result = peer_run
    agents = result.peers.robots
    rows = np.loadtxt(folder / 'peers.csv', delimiter=',', skiprows=1, ndmin=2)
    read = V.read_run(folder)
    data, _, blob = decode(V.page_of([read])[0])
    (run,) = data['runs']
    assert [m['robot'] for m in run['team']['maps']] == [0, 1, 2]
    steps = run['timeline']['steps']
    views = sorted({key for me in agents.values() for key in me.hold})
    assert steps == len(views) == result.metrics['observations']
    sizes = set()
    for m in run['team']['maps']:
        me = agents[m['robot']]
        team = me.ctrl.team  # the robot's own fused map in the core
        mine = rows[rows[:, 0] == m['robot']]
        # the views it held, in the order it got them
        assert [tuple(map(int, r[1:3])) for r in mine] == list(me.hold)
        a, timeline = timeline_of(m['arrays'], blob)
        assert m['views'] == len(me.hold) == timeline.steps
        assert np.array_equal(a['held_step'], mine[:, 4])
        # at the end of the replay: the same voxels full with the same psi, the same counts
        slots, psi = timeline.psi_at(timeline.steps)
        ids = np.flatnonzero(team.n)
        assert np.array_equal(np.sort(timeline.voxel[slots]), ids)
        exact = team.sum_fixed[ids] / (team.n[ids].astype(np.float64) * FIXED_ONE)
        order = np.argsort(timeline.voxel[slots])
        assert np.array_equal(psi[order], quantise(exact))
        assert (a['observed'][-1], a['full'][-1]) == team.counts()[:2]
        assert a['observed'][-1] == me.ctrl.team.counts()[0] == next(
            e['voxels_observed'] for e in result.metrics['peers']['per_robot']
            if e['robot'] == m['robot'])
        # and the full-resolution map the page was built from is the core's, bit for bit
        cmap = read.team.maps[m['robot']][0].cmap
        assert np.array_equal(cmap.n, team.n) and np.array_equal(cmap.sum_fixed, team.sum_fixed)
        assert np.array_equal(cmap.seen_empty, team.seen_empty)
        sizes.add(len(ids))
    assert len(sizes) > 1  # the radio kept the maps apart: each robot's is its own
    # the team's map is every view's, as before
    assert array(blob, run['arrays']['observed'])[-1] == result.metrics['voxels_observed']


def test_the_radio_contact_at_each_step_is_the_cores_reach(peer_run, piazza):
    from viscover_ros.core.radio import Radio, RadioConfig

    folder, result = peer_run
    run = V.read_run(folder)
    team = run.team
    obs = run.obs
    # where the robots were: the robot of view k stood at that view's pose
    for k in range(1, len(obs) + 1):
        r = int(obs[k - 1, 0])
        assert team.placed[k, r] and np.array_equal(team.positions[k, r], obs[k - 1, 2:4])
    assert team.placed.all()  # every robot has its start pose from step 0 on
    radio = Radio(RadioConfig.from_params(run.params), piazza.occupancy, {})
    assert radio.config == RadioConfig(15.0, True, 0.2, 0.5, 0.0)
    expected = [[(a, b) for a in range(3) for b in range(a + 1, 3)
                 if radio.hears(team.positions[k, a], team.positions[k, b])]
                for k in range(len(obs) + 1)]
    assert team.contacts == expected
    # the pairs could have been otherwise: some steps in contact, some not, and some pair
    # within range but behind a wall
    assert any(expected) and not all(expected)
    near = [(k, a, b) for k in range(len(obs) + 1) for a in range(3) for b in range(a + 1, 3)
            if np.hypot(*(team.positions[k, a] - team.positions[k, b])) <= 15.0]
    assert any((a, b) not in expected[k] for k, a, b in near)
    # the page ships the same pairs
    data, _, blob = decode(V.page_of([run])[0])
    t = data['runs'][0]['team']
    off = array(blob, t['arrays']['contact_offsets'])
    pair = array(blob, t['arrays']['contact_pair'])
    shipped = [[(int(p) // 3, int(p) % 3) for p in pair[off[k]:off[k + 1]]]
               for k in range(len(obs) + 1)]
    assert shipped == expected
    assert t['radio'] == {'range_m': 15.0, 'blocking': True, 'loss': 0.2, 'latency': 0.5,
                          'bandwidth': 0.0}


def test_a_central_run_has_no_team_and_no_peers_file(run_dir):
    assert not (run_dir / 'peers.csv').exists()
    data, _, _ = decode(V.page_of([V.read_run(run_dir)])[0])
    assert data['runs'][0]['team'] is None


@pytest.mark.parametrize('line, row, message', [
    (2, '0,0,x,0.0,1', 'peers.csv, line 2: expected robot,view_robot,view_step,t_s,team_step'),
    (3, '0,9,0,0.0,1', 'peers.csv, line 3: expected robot,view_robot'),
    (2, '0,0,99,0.0,1', 'peers.csv, line 2: robot 0 view 99 is not in observations.csv'),
    (3, '1,1,0,0.0,1', 'peers.csv, line 3: team step 1 is before the view was taken'),
    (3, '0,0,0,0.0,1', 'peers.csv, line 3: robot 0 holds robot 0 view 0 twice'),
    (2, '0,0,0,0.0', 'peers.csv, line 2: expected robot'),
])
def test_a_malformed_peers_file_is_refused_in_one_line(peer_run, tmp_path, line, row, message):
    folder, _ = peer_run
    bad = tmp_path / 'bad'
    bad.mkdir()
    for name in ('metrics.json', 'observations.csv', 'trajectory.csv', 'coverage_curve.csv'):
        (bad / name).write_bytes((folder / name).read_bytes())
    lines = (folder / 'peers.csv').read_text().splitlines()
    lines[line - 1] = row
    (bad / 'peers.csv').write_text('\n'.join(lines) + '\n')
    rc, _, err = run_cli(['view', bad])
    assert rc == 2, err
    assert message in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1
    assert not (bad / 'view.html').exists()


def test_a_ros_robots_folder_says_its_map_cannot_be_shown(peer_run, tmp_path):
    """A decentralised launch's robot_<i>/ has no peers.csv (its observations.csv holds only
    its own views): the page says so; the launch's own folder names where to look."""
    from viscover_ros.view.team import NO_PEERS_ROS

    folder, _ = peer_run
    launch = tmp_path / 'launch'
    robot = launch / 'robot_0'
    robot.mkdir(parents=True)
    doc = json.loads((folder / 'metrics.json').read_text())
    doc['engine'] = 'ros'
    (robot / 'metrics.json').write_text(json.dumps(doc))
    rows = [r for r in (folder / 'observations.csv').read_text().splitlines()
            if r.startswith(('robot', '0,'))]
    (robot / 'observations.csv').write_text('\n'.join(rows) + '\n')
    run = V.read_run(robot)
    assert NO_PEERS_ROS in run.notes and run.team.maps == {}
    assert run.team.position_source == "each robot's latest view pose"
    data, _, _ = decode(V.page_of([run])[0])
    assert data['runs'][0]['team']['maps'] == [] and NO_PEERS_ROS in data['runs'][0]['notes']
    rc, _, err = run_cli(['view', launch])
    assert rc == 2 and 'robot_<i>' in err and len(err.strip().splitlines()) == 1
