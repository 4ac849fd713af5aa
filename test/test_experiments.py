"""Sweeps: the pool and Dask agree, a killed sweep resumes exactly, crashes are recorded, the
summary and report are computed from runs.csv, and the figures are drawn.

The sweeps here are tiny (the piazza, 2 seeds, 1-2 robots, 2 strategies, a 12 m battery) so
that the whole file runs in well under a minute on two shared cores.
"""

import csv
import json
import math
import os
import signal
import statistics
import subprocess
import sys

import numpy as np
import pytest
import yaml

from helpers import REPO, run_cli, wait_for
from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED, VoxelGrid
from viscover_ros.experiments import claims as C
from viscover_ros.experiments import report as REP
from viscover_ros.experiments import results as R
from viscover_ros.experiments.plan import load_experiment
from viscover_ros.experiments.runner import run_sweep
from viscover_ros.experiments.summary import SUMMARY_COLUMNS
from viscover_ros.scene.model import Scene
from viscover_ros.util.errors import ViscoverError

PIAZZA = REPO / 'maps' / 'piazza'
COMPARED = [c for c in R.RUN_COLUMNS if c != 'wall_s']  # all but the wall time must agree


def write_experiment(path, **overrides):
    """Write a tiny experiment file; return its path."""
    doc = {'name': 'tiny', 'scenes': [{'name': 'piazza', 'bundle': str(PIAZZA)}],
           'robots': [1, 2], 'seeds': 2, 'strategies': ['coordinated', 'random'],
           'params': {'max_travel': 12.0}, 'keep_runs': {'robots': [2], 'seeds': [0]},
           'ros': {'scene': 'piazza', 'robots': 2, 'strategy': 'coordinated',
                   'sim_rate': 25.0}}
    doc.update(overrides)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def comparable(rows):
    """Return the rows as sorted tuples of every column but the wall time."""
    return sorted(tuple(r[c] for c in COMPARED) for r in rows)


def csv_rows(path):
    """Return the rows of a CSV file read with the csv module only (header first)."""
    with open(path, newline='') as f:
        return list(csv.reader(f))


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    """Return (experiment file, results folder) of the tiny sweep run on the process pool."""
    base = tmp_path_factory.mktemp('tiny')
    exp = write_experiment(base / 'tiny.yaml')
    out = base / 'pool'
    res = run_sweep(exp, out, workers=2, progress=False, log=lambda *_: None)
    assert res.done == res.total == 8 and res.errors == 0 and not res.aborted
    return exp, out


def test_every_run_has_one_complete_row(tiny):
    exp, out = tiny
    rows = R.read_rows(out / R.RUNS_FILE)
    keys = [R.row_key(r) for r in rows]
    assert len(keys) == len(set(keys)) == 8
    assert {(r['robots'], r['strategy'], r['seed']) for r in rows} == {
        (n, s, k) for n in (1, 2) for s in ('coordinated', 'random') for k in (0, 1)}
    raw = csv_rows(out / R.RUNS_FILE)
    assert tuple(raw[0]) == R.RUN_COLUMNS
    assert all(len(line) == len(R.RUN_COLUMNS) for line in raw)
    for r in rows:
        assert r['status'] == R.STATUS_OK
        assert r['distance_m'] <= r['robots'] * 12.0 + 1e-9
        assert math.isclose(r['voxels_per_metre'], r['voxels_observed'] / r['distance_m'])
        assert r['voxels_observed'] == r['voxels_full'] + r['voxels_empty']
        assert (r['overlap'] == 0.0) == (r['robots'] == 1)
        assert 0.0 <= r['overlap'] < 1.0
    # curves: one per run, ending at the run's final count and distance
    curves = {}
    for c in R.read_rows(out / R.CURVES_FILE, R.CURVE_COLUMNS):
        curves.setdefault(R.row_key(c), []).append(c)
    assert set(curves) == set(keys)
    for r in rows:
        last = curves[R.row_key(r)][-1]
        assert last['voxels_observed'] == r['voxels_observed']
        assert math.isclose(last['team_distance_m'], r['distance_m'])
    # the kept runs (2 robots, seed 0) have whole run folders
    kept = sorted(p.name for p in (out / 'runs').iterdir())
    assert kept == ['piazza_coordinated_r2_s0', 'piazza_random_r2_s0']
    m = json.loads((out / 'runs' / kept[0] / 'metrics.json').read_text())
    row = next(r for r in rows if (r['strategy'], r['robots'], r['seed'])
               == ('coordinated', 2, 0))
    assert m['voxels_observed'] == row['voxels_observed']


def test_resuming_a_finished_sweep_runs_nothing(tiny):
    exp, out = tiny
    before = (out / R.RUNS_FILE).read_bytes()
    res = run_sweep(exp, out, workers=2, progress=False, log=lambda *_: None)
    assert (res.done, res.skipped) == (0, 8)
    assert (out / R.RUNS_FILE).read_bytes() == before


def test_a_changed_parameter_makes_new_runs(tiny, tmp_path):
    exp, out = tiny
    other = write_experiment(tmp_path / 'other.yaml', params={'max_travel': 11.0})
    a = {r.key for r in load_runs(exp, out)}
    b = {r.key for r in load_runs(other, out)}
    assert len(a) == len(b) == 8 and not a & b  # every key's params hash differs


def load_runs(exp_file, out):
    from viscover_ros.experiments.scenes import prepare_scenes

    exp = load_experiment(exp_file)
    scenes = prepare_scenes(exp, out, log=lambda *_: None)
    return exp.runs({k: v[0] for k, v in scenes.items()}, {k: v[1] for k, v in scenes.items()})


def test_dask_cluster_gives_the_rows_of_the_pool(tiny, tmp_path):
    distributed = pytest.importorskip('distributed')
    exp, out = tiny
    import dask

    # the workers' scratch in the test's folder: by default dask leaves $TMPDIR/dask-scratch-space
    with dask.config.set({'temporary-directory': str(tmp_path / 'dask-scratch')}), \
            distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                     dashboard_address=None, host='127.0.0.1') as cluster:
        res = run_sweep(exp, tmp_path / 'dask', scheduler=cluster.scheduler_address,
                        progress=False, log=lambda *_: None)
    assert res.done == 8 and res.errors == 0
    pool_rows = R.read_rows(out / R.RUNS_FILE)
    dask_rows = R.read_rows(tmp_path / 'dask' / R.RUNS_FILE)
    assert comparable(dask_rows) == comparable(pool_rows)
    pool_curves = R.read_rows(out / R.CURVES_FILE, R.CURVE_COLUMNS)
    dask_curves = R.read_rows(tmp_path / 'dask' / R.CURVES_FILE, R.CURVE_COLUMNS)
    key = lambda c: tuple(c[k] for k in R.CURVE_COLUMNS)  # noqa: E731
    assert sorted(map(key, dask_curves)) == sorted(map(key, pool_curves))


def _data_rows(path):
    if not path.exists():
        return 0
    return max(0, path.read_bytes().count(b'\n') - 1)


def test_a_killed_sweep_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path):
    # a longer sweep than the others, on one worker, so that the kill lands midway
    exp = write_experiment(tmp_path / 'long.yaml', seeds=6, params={'max_travel': 25.0},
                           keep_runs={'robots': [], 'seeds': []})
    out = tmp_path / 'killed'
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, '-m', 'viscover_ros.cli', 'experiment', str(exp),
                             '--out', str(out), '--workers', '1', '--no-progress'],
                            cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        assert wait_for(lambda: _data_rows(out / R.RUNS_FILE) >= 3, timeout=90.0), \
            'the sweep wrote no rows'
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, as a crash would
        proc.wait(timeout=30)
    n_killed = _data_rows(out / R.RUNS_FILE)
    assert 3 <= n_killed < 24, 'the kill came too late to test a resume'
    # a torn last line, as a kill in the middle of a write would leave
    with open(out / R.RUNS_FILE, 'ab') as f:
        f.write(b'piazza,2,coordinated,,5,0123456789ab,ok,1')
    res = run_sweep(exp, out, workers=2, progress=False, log=lambda *_: None)
    assert res.skipped == n_killed and res.done == 24 - n_killed
    raw = csv_rows(out / R.RUNS_FILE)
    assert all(len(line) == len(R.RUN_COLUMNS) for line in raw)  # no partial row
    resumed = R.read_rows(out / R.RUNS_FILE)
    keys = [R.row_key(r) for r in resumed]
    assert len(keys) == len(set(keys)) == 24  # no duplicates
    ref = tmp_path / 'reference'
    run_sweep(exp, ref, workers=2, progress=False, log=lambda *_: None)
    assert comparable(resumed) == comparable(R.read_rows(ref / R.RUNS_FILE))
    key = lambda c: tuple(c[k] for k in R.CURVE_COLUMNS)  # noqa: E731
    assert sorted(map(key, R.read_rows(out / R.CURVES_FILE, R.CURVE_COLUMNS))) == \
        sorted(map(key, R.read_rows(ref / R.CURVES_FILE, R.CURVE_COLUMNS)))


def two_cell_bundle(folder):
    """Write a scene bundle with only two free cells (room for 1 or 2 robots, not 3)."""
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(0, 4, 400), rng.uniform(0, 3, 400),
                           rng.uniform(2.5, 4.0, 400)])  # high up: no obstacle
    grid = VoxelGrid((0.0, 0.0, 0.0), 1.0, (4, 3, 4))
    cells = np.full((4, 3), OCCUPIED, dtype=np.int8)
    cells[1, 1] = cells[2, 1] = FREE
    Scene(pts, grid, OccupancyGrid(cells, (0.0, 0.0), 1.0), None,
          {'source': 'two cells', 'metres_per_unit': 1.0}).save(folder)
    return folder


def test_a_crashing_run_is_recorded_and_the_others_finish(tmp_path):
    bundle = two_cell_bundle(tmp_path / 'two_cells')
    exp = write_experiment(tmp_path / 'crash.yaml', robots=[1, 3], strategies=['coordinated'],
                           scenes=[{'name': 'cells', 'bundle': str(bundle)}],
                           ros={'scene': 'cells', 'robots': 1, 'strategy': 'coordinated'})
    out = tmp_path / 'out'
    res = run_sweep(exp, out, workers=2, progress=False, log=lambda *_: None)
    assert (res.done, res.errors) == (4, 2)
    rows = R.read_rows(out / R.RUNS_FILE)
    bad = [r for r in rows if r['status'] == R.STATUS_ERROR]
    good = [r for r in rows if r['status'] == R.STATUS_OK]
    assert {r['robots'] for r in bad} == {3} and {r['robots'] for r in good} == {1}
    assert all('SceneError' in r['error'] and 'fewer than 3' in r['error'] for r in bad)
    assert all(r['voxels_observed'] is None for r in bad)
    summary = (out / 'summary.md').read_text()
    assert '2 failed' in summary and 'fewer than 3' in summary
    # resuming keeps the errors; --retry-failed runs them again, without duplicating rows
    res = run_sweep(exp, out, workers=2, progress=False, log=lambda *_: None)
    assert (res.done, res.skipped) == (0, 4)
    res = run_sweep(exp, out, workers=2, retry_failed=True, progress=False,
                    log=lambda *_: None)
    assert (res.done, res.skipped, res.errors) == (2, 2, 2)
    assert len(R.read_rows(out / R.RUNS_FILE)) == 4


def test_a_missing_scene_file_is_one_line_and_status_2_before_any_run(tmp_path):
    exp = write_experiment(tmp_path / 'missing.yaml', scenes=[
        {'name': 'piazza', 'bundle': str(PIAZZA)},
        {'name': 'nowhere', 'bal': 'no/such/problem-1-2-pre.txt.bz2'}])
    out = tmp_path / 'out'
    rc, stdout, err = run_cli(['experiment', exp, '--out', out, '--no-progress'])
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert 'nowhere' in lines[0] and 'no such BAL file' in lines[0] and 'missing.yaml' in lines[0]
    assert not (out / R.RUNS_FILE).exists()


@pytest.mark.parametrize('change, message', [
    ({'robots': [0, 1]}, 'robots: expected a non-empty list of integers from 1 to 256'),
    ({'strategies': ['coordinated', 'coordinated']}, "name 'coordinated' is used twice"),
    ({'strategies': [{'name': 'x', 'strategy': 'greedy'}]}, "'greedy' is not one of"),
    ({'params': {'alpha': -1.0}}, 'params: parameter alpha'),
    ({'params': {'seed': 3}}, "'seed' is set by the sweep itself"),
    ({'sweep': {'alpha': []}}, 'sweep: alpha: expected a non-empty list'),
    ({'bogus': 1}, "unknown key 'bogus'"),
])
def test_bad_experiment_files_are_refused_with_the_reason(tmp_path, change, message):
    exp = write_experiment(tmp_path / 'bad.yaml', **change)
    with pytest.raises(ViscoverError) as info:
        load_experiment(exp)
    assert message in str(info.value) and 'bad.yaml' in str(info.value)


def test_sweep_variants_multiply_the_runs(tmp_path):
    exp = load_experiment(write_experiment(tmp_path / 'a.yaml', sweep={'alpha': [5.0, 15.0]}))
    assert [label for label, _ in exp.variants()] == ['alpha=5', 'alpha=15']
    runs = exp.runs({'piazza': PIAZZA}, {'piazza': 'f'})
    assert len(runs) == 2 * 2 * 2 * 2
    assert {r.params['alpha'] for r in runs if r.variant == 'alpha=5'} == {5.0}


def test_run_keys_hold_the_code_and_scene_content_not_paths(tmp_path):
    exp = load_experiment(write_experiment(tmp_path / 'a.yaml'))
    keys = lambda dirs, fp, code: {r.key for r in exp.runs(dirs, fp, code)}  # noqa: E731
    base = keys({'piazza': PIAZZA}, {'piazza': 'f1'}, 'c1')
    assert keys({'piazza': tmp_path / 'elsewhere'}, {'piazza': 'f1'}, 'c1') == base
    assert not keys({'piazza': PIAZZA}, {'piazza': 'f1'}, 'c2') & base  # other engine code
    assert not keys({'piazza': PIAZZA}, {'piazza': 'f2'}, 'c1') & base  # other scene content


def test_a_worker_refuses_a_run_of_other_engine_code(tiny):
    from viscover_ros.core import params as P
    from viscover_ros.experiments.runner import run_task

    key = dict(zip(R.KEY_COLUMNS, ('piazza', 1, 'coordinated', '', 0, 'x')))
    task = {'key': key, 'params': P.resolve(overrides={'robots': 1, 'max_travel': 5.0}),
            'scene_dir': str(PIAZZA), 'code': 'not-this-code'}
    res = run_task(task)
    assert res['row']['status'] == R.STATUS_ERROR
    assert 'engine code changed during the sweep' in res['row']['error']
    from viscover_ros.experiments.plan import code_digest
    res = run_task(dict(task, code=code_digest()))
    assert res['row']['status'] == R.STATUS_OK and res['row']['voxels_observed'] > 0


def test_bal_scenes_are_built_once_and_rebuilt_when_their_build_changes(tmp_path):
    from helpers import DUBROVNIK
    from viscover_ros.experiments.scenes import prepare_scenes

    if not DUBROVNIK.is_file():
        pytest.skip(f'{DUBROVNIK} is not available')
    spec = [{'name': 'dub', 'bal': str(DUBROVNIK)}]
    exp = load_experiment(write_experiment(tmp_path / 'a.yaml', scenes=spec,
                                           ros={'scene': 'dub'}))
    out = tmp_path / 'out'
    logs = []
    first = prepare_scenes(exp, out, log=logs.append)
    assert len(logs) == 1 and 'building scene dub' in logs[0]
    folder, fingerprint, scene = first['dub']
    assert folder == out / 'scenes' / 'dub' and (folder / 'points.npy').is_file()
    again = prepare_scenes(exp, out, log=logs.append)
    assert len(logs) == 1 and again['dub'][1] == fingerprint  # reused, not rebuilt
    other = load_experiment(write_experiment(tmp_path / 'b.yaml', scenes=spec,
                                             ros={'scene': 'dub'},
                                             scene_build={'voxel_size': 2.0}))
    rebuilt = prepare_scenes(other, out, log=logs.append)
    assert len(logs) == 2 and rebuilt['dub'][2].grid.size == 2.0
    assert rebuilt['dub'][1] != fingerprint


def test_experiment_options_are_checked(tmp_path):
    exp = write_experiment(tmp_path / 'a.yaml')
    rc, _, err = run_cli(['experiment', exp, '--out', tmp_path / 'o', '--runs', '2'])
    assert rc == 2 and '--runs' in err
    rc, _, err = run_cli(['experiment', exp, '--out', tmp_path / 'o', '--engine', 'ros',
                          '--runs', '9'])
    assert rc == 2 and 'repeats 1 to 2 runs' in err


def test_summary_equals_a_plain_recomputation(tiny):
    _, out = tiny
    raw = csv_rows(out / R.RUNS_FILE)
    header, data = raw[0], raw[1:]
    col = {c: i for i, c in enumerate(header)}
    with open(out / 'summary.csv', newline='') as f:
        summary = list(csv.DictReader(f))
    assert tuple(summary[0].keys()) == SUMMARY_COLUMNS
    assert len(summary) == 4
    for s in summary:
        group = [d for d in data if (d[col['scene']], d[col['robots']], d[col['strategy']])
                 == (s['scene'], s['robots'], s['strategy'])]
        assert int(s['n']) == len(group) == 2
        for metric in ('voxels_per_metre', 'coverage_deviation', 'rotations', 'distance_m'):
            values = [float(d[col[metric]]) for d in group]
            mean = statistics.fmean(values)
            se = statistics.stdev(values) / math.sqrt(len(values))
            assert math.isclose(float(s[f'{metric}_mean']), mean, rel_tol=1e-12)
            assert math.isclose(float(s[f'{metric}_se']), se, rel_tol=1e-9, abs_tol=1e-12)
    md = (out / 'summary.md').read_text()
    assert 'Fig. 4' in md and 'Table I' in md
    first = next(s for s in summary if (s['robots'], s['strategy']) == ('1', 'coordinated'))
    assert f'{float(first["voxels_per_metre_mean"]):.2f} ± ' \
           f'{float(first["voxels_per_metre_se"]):.2f}' in md


def test_plots_and_report_are_written(tiny, tmp_path):
    exp, out = tiny
    report = tmp_path / 'REPORT.md'
    rc, stdout, err = run_cli(['plot', out, '--report', report])
    assert rc == 0, err
    figures = out / 'figures'
    for name in ('fig4_voxels_per_metre', 'fig4_voxels_observed', 'fig4_measures',
                 'coverage_curves',
                 'fig6_piazza_coordinated_vs_random',
                 'trajectories/piazza_coordinated_r2_s0'):
        png, svg = figures / f'{name}.png', figures / f'{name}.svg'
        assert png.stat().st_size > 10_000 and svg.stat().st_size > 10_000, name
        import matplotlib.image as mpimg
        img = mpimg.imread(png)
        assert img.ndim == 3 and img[..., :3].std() > 0.05, name  # not a blank canvas
        assert svg.read_text().lstrip().startswith('<?xml')
    text = report.read_text()
    assert '## Verdicts' in text and 'Fig. 4' in text
    assert '### Under every measure' in text and 'Full voxels at a spent battery:' in text


def test_alpha_sweep_figure_and_best_alpha(tmp_path):
    exp = write_experiment(tmp_path / 'alpha.yaml', robots=[1], strategies=['coordinated'],
                           sweep={'alpha': [2.0, 15.0]}, keep_runs={'robots': [], 'seeds': []})
    out = tmp_path / 'alpha'
    run_sweep(exp, out, workers=2, progress=False, log=lambda *_: None)
    from viscover_ros.experiments.plots import write_figures
    from viscover_ros.experiments.summary import plan_rows

    files = write_figures(out)
    png = out / 'figures' / 'alpha_voxels_per_metre.png'
    assert png in files and png.stat().st_size > 10_000
    plan, rows, _ = plan_rows(out)
    claim, best = REP.alpha_section(plan, rows)
    bests = {}
    for metric in ('voxels_observed', 'voxels_per_metre'):
        means = {a: statistics.fmean(r[metric] for r in rows if r['variant'] == f'alpha={a:g}')
                 for a in (2.0, 15.0)}
        bests[metric] = max(means, key=means.get)
    assert best == bests['voxels_observed']  # at a fixed battery
    fifteen = sum(b == 15.0 for b in bests.values())
    assert claim.verdict == (C.HOLDS, C.PARTLY, C.FAILS)[2 - fifteen]


# ------------------------------------------------------------------ the report's verdicts

STRATS = ('coordinated', 'uncoordinated', 'random', 'coordinated_plus')


def crafted(holds, rng):
    """Return (plan, rows): two scenes, robots 1-3, 10 seeds, where the claims hold or not."""
    plan = {'name': 'crafted', 'file': 'crafted.yaml', 'robots': [1, 2, 3],
            'seeds': list(range(10)), 'variants': [''], 'sweep': {}, 'params': {},
            'scenes': [{'name': n} for n in ('s1', 's2')],
            'strategies': [{'name': s, 'strategy': s, 'params': {}} for s in STRATS]}
    rows = []
    for scene in ('s1', 's2'):
        for n in plan['robots']:
            for st in STRATS:
                for seed in plan['seeds']:
                    if holds:
                        vpm = {'coordinated': 200, 'uncoordinated': 150, 'random': 100,
                               'coordinated_plus': 240}[st] / n
                        dev = {'coordinated': 0.005}.get(st, 0.02)
                        rot = {'coordinated': 30, 'coordinated_plus': 30}.get(st, 10)
                    else:
                        vpm = {'coordinated': 100, 'uncoordinated': 150, 'random': 200,
                               'coordinated_plus': 80}[st] * n
                        dev = {'coordinated': 0.03}.get(st, 0.01)
                        rot = 10
                    if n == 1 and st == 'uncoordinated':  # one robot: the same algorithm
                        vpm, dev = (200 if holds else 100) / 1, (0.005 if holds else 0.03)
                    rows.append({'scene': scene, 'robots': n, 'strategy': st, 'variant': '',
                                 'seed': seed, 'status': R.STATUS_OK,
                                 'voxels_per_metre': vpm * (1 + 0.02 * rng.standard_normal()),
                                 'voxels_observed': 1000 * n,
                                 'coverage_deviation': dev * (1 + 0.1 * rng.standard_normal()),
                                 'mean_coverage': 0.5 - dev, 'overlap': 0.1,
                                 'rotations': rot + int(rng.integers(0, 2)), 'moves': 12,
                                 'rotations_in_place': 2, 'rotation_rad': rot * 1.5,
                                 'turning_rad': rot * 2.0, 'distance_m': 100.0,
                                 'energy_m': 100.0 + 0.25 * rot * 2.0,
                                 'battery_left_m': 0.1 * n, 'robots_max_steps': 0,
                                 'localisation_error_mean_m': 0.1,
                                 'localisation_error_max_m': 0.4 + 0.01 * seed,
                                 'heading_error_max_rad': 0.1, 'unconverged': 0, 'bumps': 0})
    return plan, rows


@pytest.mark.parametrize('holds', [True, False])
def test_report_verdicts_are_computed(holds, rng):
    plan, rows = crafted(holds, rng)
    claims = [REP.claim_coordinated_best(plan, rows), REP.claim_falls_with_robots(plan, rows),
              REP.claim_coverage_closest(plan, rows), REP.claim_rotations(plan, rows)]
    expected = C.HOLDS if holds else C.FAILS
    assert [c.verdict for c in claims] == [expected] * 4
    gain, est = REP.gain_section(plan, rows)
    assert gain.verdict == (C.GAINS if holds else C.LOSES)
    truth = (0.2 if holds else -0.2)  # coordinated_plus is 240/200 or 80/100 of coordinated
    assert abs(est['multi'][0] - truth) < 0.02
    assert (est['multi'][1] > 0) if holds else (est['multi'][2] < 0)
    if not holds:
        text = '\n'.join(claims[0].lines)
        assert 'coordinated is lower' in text
        assert 'rises from' in '\n'.join(claims[1].lines)


def test_table_i_carries_its_standard_errors_and_the_offset_check(rng):
    plan, rows = crafted(True, rng)
    shifted = [dict(r, coverage_deviation=r['coverage_deviation'] * 1.5) for r in rows]
    text = '\n'.join(REP.table_i_lines(plan, rows, (plan, shifted)))
    assert text.count('+50.0 %') == 2 * 3  # 2 scenes x 3 strategies of the paper
    assert "changes coordinated's deviation by 50 to 50 %" in text
    coord = [r['coverage_deviation'] for r in rows if r['scene'] == 's1' and r['robots'] == 2
             and r['strategy'] == 'coordinated']
    assert f'{statistics.fmean(coord):.4f} ± {statistics.stdev(coord) / 10 ** 0.5:.4f}' in text


def test_the_sensitivity_table_gives_each_setting_its_verdicts(rng):
    plan, rows = crafted(True, rng)
    _, bad = crafted(False, rng)
    sens = dict(plan, name='sensitivity_free_turns', params={'turn_energy': 0.0},
                robots=[2, 3])
    bad = [r for r in bad if r['robots'] in (2, 3)]
    lines, table = REP.sensitivity_lines(('paper', plan, rows), [('s', sens, bad)])
    verdicts = [[c.verdict for c in claims] for _, claims in table]
    assert verdicts == [[C.HOLDS] * 4, [C.FAILS] * 4]
    assert 'turn_energy = 0' in table[1][0] and 'robots 2, 3' in table[0][0]
    assert len([ln for ln in lines if ln.startswith('| ')]) == 1 + 2  # header and two rows


def test_battery_lines_count_the_robots_the_cap_stopped(rng):
    plan, rows = crafted(True, rng)
    rows[0]['robots_max_steps'] = 1
    text = '\n'.join(REP.battery_lines(plan, rows))
    coord = next(ln for ln in text.splitlines() if ln.startswith('| coordinated |'))
    cells = [c.strip() for c in coord.strip('|').split('|')]
    assert cells[1] == str(2 * 10 * (1 + 2 + 3))  # robots over the runs
    assert cells[3] == str(int(rows[0]['strategy'] == 'coordinated'))
    assert cells[5].endswith('(0.49)')  # the largest localisation error of its runs


def test_a_bundle_with_a_lattice_offset_is_revoxelised(tmp_path):
    from viscover_ros.experiments.plan import load_experiment
    from viscover_ros.experiments.scenes import prepare_scenes
    from viscover_ros.scene.model import Scene

    exp = load_experiment(write_experiment(tmp_path / 'offset.yaml', scenes=[
        {'name': 'shifted', 'bundle': str(PIAZZA), 'build': {'grid_offset': 0.5}}],
        ros={'scene': 'shifted'}))
    scenes = prepare_scenes(exp, tmp_path / 'out', log=lambda *_: None)
    folder, _, scene = scenes['shifted']
    assert folder == tmp_path / 'out' / 'scenes' / 'shifted'
    base = Scene.load(PIAZZA)
    assert np.array_equal(scene.points, base.points)  # the same points, not cleaned again
    frac = np.mod(np.asarray(scene.grid.origin) / scene.grid.size, 1.0)
    assert np.allclose(frac, 0.5) and not np.allclose(scene.grid.origin, base.grid.origin)
    again = prepare_scenes(exp, tmp_path / 'out', log=lambda *_: pytest.fail('rebuilt'))
    assert again['shifted'][1] == scenes['shifted'][1]  # cached: the same fingerprint


def test_a_claim_that_holds_on_one_scene_only_partly_holds(rng):
    plan, rows = crafted(True, rng)
    for r in rows:  # on s2, random becomes as good as coordinated
        if r['scene'] == 's2' and r['strategy'] == 'random':
            r['voxels_per_metre'] *= 2.0
    claim = REP.claim_coordinated_best(plan, rows)
    assert claim.verdict == C.PARTLY
    assert 'it is at every team size: s1' in claim.summary


# ------------------------------------------------------------------ the ROS engine

@pytest.mark.ros
@pytest.mark.slow
def test_ros_engine_repeats_a_run_and_compares(tmp_path):
    exp = write_experiment(tmp_path / 'ros.yaml', params={'max_travel': 20.0})
    out = tmp_path / 'out'
    from viscover_ros.experiments.ros_check import run_ros_check

    report = run_ros_check(exp, out, 1, progress=False, log=lambda *_: None)
    assert report.ok, report.lines
    rows = R.read_rows(out / 'ros_runs.csv')
    assert len(rows) == 1 and rows[0]['status'] == R.STATUS_OK
    r = rows[0]
    assert (r['robots'], r['strategy'], r['seed']) == (2, 'coordinated', 0)
    assert r['voxels_observed'] > 0 and 0 < r['distance_m'] <= 2 * 20.0 + 1e-6
    doc = json.loads((out / 'ros_comparison.json').read_text())
    metrics = {m['metric']: m for m in doc['metrics']}
    assert metrics['voxels_observed']['runs'] == 1
    assert metrics['voxels_observed']['ros_mean'] == r['voxels_observed']
    assert (out / 'ros' / 'piazza_coordinated_r2_s0' / 'metrics.json').is_file()
