"""REPORT.md: whether each claim of the paper holds here, computed from the results folders.

Every verdict is computed from runs.csv (and its numbers are printed beside it); nothing is
tuned to make a claim hold. A claim *holds* when it holds in every cell it is about, *partly*
when in some, and *does not hold* when in none; the cells where it fails are listed with the
reason the numbers give (a lower mean, a difference within noise, a saturated scene).
Significance: two-sided Welch t test at SIGNIFICANCE over the repetitions (seeds).
"""

from dataclasses import dataclass, field
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats as sps

from viscover_ros.core import params as P
from viscover_ros.experiments import results as R
from viscover_ros.experiments.stats import bootstrap_ratio, fmt_p, mean_se, paired, welch
from viscover_ros.experiments.summary import (
    groups,
    metric_table,
    ok_values,
    PAPER_TABLE_I,
    plan_rows,
    summarise,
    table_i_robots,
)
from viscover_ros.util import atomic, outputs

SIGNIFICANCE = 0.05
ROTATION_RATIO = 3.0  # the paper: coordinated robots rotate "three times more" than random
ROTATION_TOLERANCE = 1.0  # "about three times": a ratio within 3 +- 1
SATURATION = 0.9  # a cell observing this share of the most any run saw on its scene saturates
BOOTSTRAP_SEED = 20130  # the bootstrap's Generator seed (fixed: the interval is reproducible)
HOLDS, PARTLY, FAILS, UNTESTED = 'holds', 'partly holds', 'does not hold', 'not tested'
GAINS, LOSES, NO_DIFFERENCE = 'gains', 'loses', 'no significant difference'
SETUP_PARAMS = ('alpha', 'reward_scale', 'fov_deg', 'delta_min', 'delta_max', 'camera_height',
                'max_travel', 'turn_energy', 'max_steps', 'local_grid_cells', 'candidates',
                'move_cost', 'lim_cov', 'rotation_cost', 'odom_alpha1', 'odom_alpha2',
                'odom_alpha3', 'odom_alpha4', 'localisation', 'particles', 'laser_beams',
                'laser_max_range', 'control_step', 'xy_goal_tolerance', 'yaw_goal_tolerance',
                'start_area', 'start_area_radius', 'occlusion', 'stuck_moves', 'progress_timeout',
                'stuck_blacklist_radius', 'voxel_size')


@dataclass
class Claim:
    """One claim: its verdict, a one-sentence summary, and the lines that back it."""

    title: str
    verdict: str
    summary: str
    lines: list = field(default_factory=list)


def _verdict(n_ok, n_all):
    if n_all == 0:
        return UNTESTED
    return HOLDS if n_ok == n_all else FAILS if n_ok == 0 else PARTLY


def _f(x, digits=2):
    return 'n/a' if x is None or not math.isfinite(x) else f'{x:.{digits}f}'


def _pct0(x):
    return 'n/a' if x is None or not math.isfinite(x) else f'{100 * x:.0f} %'


def _pct(x):
    return 'n/a' if x is None or not math.isfinite(x) else f'{100 * x:+.1f}'


def _cell(by, scene, n, strategy, variant, metric):
    return ok_values(by.get((scene, n, strategy, variant), []), metric)


def _strategies(plan):
    return [s['name'] for s in plan['strategies']]


def _scene_max(rows, scene):
    values = [r['voxels_observed'] for r in rows
              if r['scene'] == scene and r['status'] == R.STATUS_OK]
    return max(values) if values else math.nan


def claim_coordinated_best(plan, rows):
    """The paper: coordinated beats uncoordinated and random in voxels per metre, every map."""
    title = ('Coordinated beats uncoordinated and random in voxels observed per metre on every '
             'scene')
    names = _strategies(plan)
    others = [o for o in ('uncoordinated', 'random') if o in names]
    if 'coordinated' not in names or not others:
        return Claim(title, UNTESTED, 'the experiment lacks the strategies to compare')
    v = plan['variants'][0]
    by = groups(rows)
    head = '| scene | robots | coordinated | ' + ' | '.join(
        f'{o} | diff. [95 % CI] | p' for o in others) + ' |'
    lines = [head, '|---|---|---|' + '---|---|---|' * len(others)]
    fails, n_ok, n_all, identical = [], 0, 0, []
    scene_ok = {}
    for s in plan['scenes']:
        sc = s['name']
        top = _scene_max(rows, sc)
        scene_ok[sc] = True
        for n in plan['robots']:
            a = _cell(by, sc, n, 'coordinated', v, 'voxels_per_metre')
            _, ma, sa = mean_se(a)
            cells = [f'{_f(ma)} ± {_f(sa)}']
            for o in others:
                b = _cell(by, sc, n, o, v, 'voxels_per_metre')
                c = welch(a, b)
                if o == 'uncoordinated' and n == 1:
                    same = _by_seed(by, sc, n, 'coordinated', v) == _by_seed(by, sc, n, o, v)
                    identical.append((sc, same))
                    cells.append(f'{_f(c.mean_b)} | (one robot: the same algorithm) | –')
                    continue
                n_all += 1
                good = c.diff > 0 and c.p < SIGNIFICANCE
                n_ok += good
                scene_ok[sc] &= bool(good)
                cells.append(f'{_f(c.mean_b)} | {_f(c.diff)} [{_f(c.lo)}, {_f(c.hi)}] | '
                             f'{fmt_p(c.p)}')
                if not good:
                    if not math.isfinite(c.p):
                        why = (f'not testable: {c.n_a} and {c.n_b} runs with a value (a run '
                               f'that drove no distance has none)')
                    elif c.diff <= 0:
                        why = f'coordinated is lower ({_f(c.mean_a)} vs {_f(c.mean_b)})'
                    else:
                        why = (f'coordinated is higher by {_f(c.diff)} but within noise '
                               f'(p = {fmt_p(c.p)})')
                    if o == 'uncoordinated':
                        ov_a = mean_se(_cell(by, sc, n, 'coordinated', v, 'overlap'))[1]
                        ov_b = mean_se(_cell(by, sc, n, o, v, 'overlap'))[1]
                        why += (f"; the uncoordinated robots' views overlap by "
                                f'{_pct0(ov_b)} (coordinated: {_pct0(ov_a)}), the most a '
                                f'shared map can save')
                    obs_a = mean_se(_cell(by, sc, n, 'coordinated', v, 'voxels_observed'))[1]
                    obs_b = mean_se(_cell(by, sc, n, o, v, 'voxels_observed'))[1]
                    if top and min(obs_a, obs_b) >= SATURATION * top:
                        why += (f'; both observe {100 * min(obs_a, obs_b) / top:.0f} % or more '
                                f'of the most any run saw on {sc} ({top} voxels): the scene '
                                f'saturates, so voxels per metre measures the distance '
                                f'driven, not the coordination')
                    fails.append(f'- {sc}, {n} robots, vs {o}: {why}.')
            lines.append(f'| {sc} | {n} | ' + ' | '.join(cells) + ' |')
    verdict = _verdict(n_ok, n_all)
    good_scenes = [sc for sc, ok in scene_ok.items() if ok]
    summary = (f'coordinated is significantly better (p < {SIGNIFICANCE}) in {n_ok} of {n_all} '
               f'comparisons; scenes where it is at every team size: '
               f'{", ".join(good_scenes) if good_scenes else "none"}')
    lines += [''] + (['Where it does not hold:'] + fails if fails else [])
    for sc, same in identical:
        verdict_1 = 'identical, as they must be' if same else 'NOT identical: a bug'
        lines.append(f'- {sc}, 1 robot: coordinated and uncoordinated are the same algorithm '
                     f'(one map); their runs are {verdict_1}.')
    return Claim(title, verdict, summary, lines)


def _by_seed(by, scene, n, strategy, variant, metric='voxels_per_metre'):
    return {r['seed']: r[metric] for r in by.get((scene, n, strategy, variant), [])
            if r['status'] == R.STATUS_OK}


def claim_falls_with_robots(plan, rows):
    """The paper: voxels per metre decreases as robots are added."""
    title = 'Voxels observed per metre falls as robots are added'
    if len(plan['robots']) < 2:
        return Claim(title, UNTESTED, 'one team size only')
    v = plan['variants'][0]
    by = groups(rows)
    robots = plan['robots']
    lines = ['| scene | strategy | ' + ' | '.join(f'{n} robots' for n in robots)
             + ' | slope per robot [95 % CI] | p | falls at every step |',
             '|---|---|' + '---|' * len(robots) + '---|---|---|']
    n_ok, n_all, fails = 0, 0, []
    for s in plan['scenes']:
        for st in _strategies(plan):
            means = [mean_se(_cell(by, s['name'], n, st, v, 'voxels_per_metre'))[1]
                     for n in robots]
            xs, ys = [], []
            for n in robots:
                vals = _cell(by, s['name'], n, st, v, 'voxels_per_metre')
                xs += [n] * len(vals)
                ys += vals
            slope = lo = hi = p = math.nan
            if len(set(xs)) > 1:
                lr = sps.linregress(xs, ys)
                tcrit = sps.t.ppf(0.975, len(xs) - 2)
                slope, p = lr.slope, lr.pvalue
                lo, hi = slope - tcrit * lr.stderr, slope + tcrit * lr.stderr
            steps = [(robots[i], robots[i + 1], means[i], means[i + 1])
                     for i in range(len(robots) - 1)]
            falls = all(b < a for _, _, a, b in steps)
            n_all += 1
            n_ok += falls
            lines.append(f'| {s["name"]} | {st} | ' + ' | '.join(_f(m) for m in means)
                         + f' | {_f(slope)} [{_f(lo)}, {_f(hi)}] | {fmt_p(p)} | '
                         f'{"yes" if falls else "no"} |')
            for n1, n2, a, b in steps:
                if not b < a:
                    fails.append(f'- {s["name"]}, {st}: from {n1} to {n2} robots it rises from '
                                 f'{_f(a)} to {_f(b)}.')
    summary = f'falls at every added robot in {n_ok} of {n_all} (scene, strategy) series'
    lines += [''] + (['Where it does not fall:'] + fails if fails else [])
    return Claim(title, _verdict(n_ok, n_all), summary, lines)


def claim_coverage_closest(plan, rows):
    """The paper (Table I): the coordinated average coverage is the closest to 0.5."""
    n = table_i_robots(plan)
    title = f"The coordinated strategy's average coverage is the closest to 0.5 ({n} robots)"
    names = [o for o in ('coordinated', 'uncoordinated', 'random') if o in _strategies(plan)]
    if 'coordinated' not in names or len(names) < 2:
        return Claim(title, UNTESTED, 'the experiment lacks the strategies to compare')
    v = plan['variants'][0]
    by = groups(rows)
    lines = ['| scene | ' + ' | '.join(f'{o} deviation (mean coverage)' for o in names)
             + ' | closest | coordinated vs the closest other: p |',
             '|---|' + '---|' * len(names) + '---|---|']
    n_ok, fails = 0, []
    for s in plan['scenes']:
        sc = s['name']
        dev = {o: _cell(by, sc, n, o, v, 'coverage_deviation') for o in names}
        cov = {o: mean_se(_cell(by, sc, n, o, v, 'mean_coverage'))[1] for o in names}
        means = {o: mean_se(dev[o])[1] for o in names}
        best = min(names, key=lambda o: (means[o] if math.isfinite(means[o]) else math.inf))
        rival = min((o for o in names if o != 'coordinated'), key=lambda o: means[o])
        c = welch(dev['coordinated'], dev[rival])
        ok = best == 'coordinated'
        n_ok += ok
        lines.append(f'| {sc} | ' + ' | '.join(
            f'{_f(means[o], 4)} ({_f(cov[o], 4)})' for o in names)
            + f' | {best} | {fmt_p(c.p)} |')
        if not ok:
            noise = ('the difference is within noise' if not c.p < SIGNIFICANCE
                     else 'the difference is significant')
            fails.append(f'- {sc}: {best} is closer ({_f(means[best], 4)} vs coordinated '
                         f'{_f(means["coordinated"], 4)}); {noise} (p = {fmt_p(c.p)}).')
    paper_best = {m: min(v_, key=v_.get) for m, v_ in PAPER_TABLE_I.items()}
    paper_ok = [m for m, b in paper_best.items() if b == 'coordinated']
    summary = (f'coordinated is the closest to 0.5 on {n_ok} of {len(plan["scenes"])} scenes')
    lines += [''] + (['Where it does not hold:'] + fails if fails else [])
    lines += ['', f"In the paper's own Table I coordinated is the closest on "
              f'{len(paper_ok)} of {len(paper_best)} maps ({", ".join(paper_ok) or "none"}); '
              'elsewhere the closest is ' + '; '.join(
                  f'{b} on {m}' for m, b in paper_best.items() if b != 'coordinated') + '.',
              'The deviation is |mean coverage - 0.5| of each run, averaged over the seeds; the '
              'mean coverage (in brackets) is the mean psi over the full voxels of the team.']
    return Claim(title, _verdict(n_ok, len(plan['scenes'])), summary, lines)


ROTATION_DEFINITIONS = (
    ('rotations', 'goals that change the principal heading (the primary reading)'),
    ('rotations_in_place', 'turns in place (a new heading at the same cell)'),
    ('rotation_rad', 'angle turned to goal headings [rad]'),
    ('turning_rad', 'all turning [rad], also to face the travel direction and the closed '
                    "loop's corrections"),
    ('rotations_per_metre', 'goals that change heading, per metre driven'),
    ('turning_per_metre', 'all turning per metre driven [rad/m]'),
)


def _rotation_value(row, key):
    if key == 'rotations_per_metre':
        return row['rotations'] / row['distance_m'] if row['distance_m'] else math.nan
    if key == 'turning_per_metre':
        return row['turning_rad'] / row['distance_m'] if row['distance_m'] else math.nan
    return row[key]


def _pooled_ratio(rows_a, rows_b, key):
    """Return the ratio of the means over runs of a key (per-metre keys: of the run values);
    inf when only b's mean is 0."""
    a = [_rotation_value(r, key) for r in rows_a]
    b = [_rotation_value(r, key) for r in rows_b]
    a = [x for x in a if x is not None and math.isfinite(x)]
    b = [x for x in b if x is not None and math.isfinite(x)]
    if not a or not b:
        return math.nan
    if np.mean(b) == 0:
        return math.inf if np.mean(a) > 0 else math.nan
    return float(np.mean(a) / np.mean(b))


def _ratio_text(x):
    return 'infinite (none for random)' if x == math.inf else _f(x)


def claim_rotations(plan, rows):
    """The paper: coordinated robots perform about three times more rotations than random."""
    title = 'Coordinated robots rotate about three times more than random ones'
    names = _strategies(plan)
    if 'coordinated' not in names or 'random' not in names:
        return Claim(title, UNTESTED, 'the experiment lacks the strategies to compare')
    v = plan['variants'][0]
    randoms = [r for r in ('random', 'random_heading') if r in names]

    cells_of_plan = {(sc['name'], n) for sc in plan['scenes'] for n in plan['robots']}

    def ok_rows(st, scene=None, n=None):
        return [r for r in rows if r['strategy'] == st and r['variant'] == v
                and r['status'] == R.STATUS_OK and (r['scene'], r['robots']) in cells_of_plan
                and (scene is None or r['scene'] == scene) and (n is None or r['robots'] == n)]

    lines = ['| scene | robots | rotations coordinated | ' + ' | '.join(
        f'{r} | ratio' for r in randoms) + ' | in place coordinated | '
        + ' | '.join(f'{r}' for r in randoms) + ' |',
        '|---|---|---|' + '---|---|' * len(randoms) + '---|' + '---|' * len(randoms)]
    ratios = []
    for sc in plan['scenes']:
        for n in plan['robots']:
            c = mean_se([r['rotations'] for r in ok_rows('coordinated', sc['name'], n)])[1]
            cells = [_f(c, 1)]
            ip = [_f(mean_se([r['rotations_in_place'] for r in ok_rows(
                'coordinated', sc['name'], n)])[1], 1)]
            for rnd in randoms:
                m = mean_se([r['rotations'] for r in ok_rows(rnd, sc['name'], n)])[1]
                ratio = c / m if m else math.nan
                if rnd == 'random':
                    ratios.append(ratio)
                cells += [_f(m, 1), _f(ratio)]
                ip.append(_f(mean_se([r['rotations_in_place'] for r in ok_rows(
                    rnd, sc['name'], n)])[1], 1))
            lines.append(f'| {sc["name"]} | {n} | ' + ' | '.join(cells + ip) + ' |')
    defs = {}
    lines += ['', 'The ratio coordinated / random over all runs, by definition of a rotation:',
              '', '| definition | ' + ' | '.join(f'vs {r}' for r in randoms) + ' |',
              '|---|' + '---|' * len(randoms)]
    for key, what in ROTATION_DEFINITIONS:
        row = [_pooled_ratio(ok_rows('coordinated'), ok_rows(rnd), key) for rnd in randoms]
        defs[key] = row
        lines.append(f'| {what} | ' + ' | '.join(_ratio_text(x) for x in row) + ' |')
    pooled = defs['rotations'][0]
    ok = abs(pooled - ROTATION_RATIO) <= ROTATION_TOLERANCE
    within = sum(1 for x in ratios if abs(x - ROTATION_RATIO) <= ROTATION_TOLERANCE)
    readings = [k for k, _ in ROTATION_DEFINITIONS
                if abs(defs[k][0] - ROTATION_RATIO) <= ROTATION_TOLERANCE]
    c_rows, r_rows = ok_rows('coordinated'), ok_rows('random')
    moves_ratio = (np.mean([r['moves'] for r in c_rows]) / np.mean([r['moves'] for r in r_rows])
                   if c_rows and r_rows else math.nan)
    summary = (f'coordinated robots make {_f(pooled)} times as many goals that change heading '
               f"as the paper's random (the claim: about {ROTATION_RATIO:g}, taken as within "
               f'{ROTATION_TOLERANCE:g}); {within} of {len(ratios)} cells are within it; under '
               f'the other readings the ratio is '
               + ', '.join(f'{_ratio_text(defs[k][0])} ({k})'
                           for k, _ in ROTATION_DEFINITIONS[1:])
               + f'; the readings within 3 +- 1: {", ".join(readings) or "none"}')
    lines += ['', f'Coordinated robots make {_f(moves_ratio)} times as many moves as random '
              f'ones (many of them turns in place, which a turn_energy of '
              f'{_fmt_param(plan_param(plan, "turn_energy"))} m/rad makes cheap but not free); '
              f"the paper's random reaches each goal facing its direction of travel, so it "
              f'changes heading whenever it travels in a new direction, and never turns in '
              f"place (its goals are other cells). random_heading (SPEC.md's random) draws "
              f'the heading too.']
    return Claim(title, HOLDS if ok else FAILS, summary, lines)


def plan_param(plan, name):
    """Return the effective value of a parameter for the plan's runs (schema default or the
    experiment's override)."""
    return P.resolve(overrides=plan.get('params') or {})[name]


def gain_section(plan, rows, strategy='coordinated_plus', baseline='coordinated'):
    """Return (Claim, relative gain estimate dict) of ``strategy`` over ``baseline``."""
    title = f'{strategy} gains over {baseline} in voxels observed per metre'
    names = _strategies(plan)
    if strategy not in names or baseline not in names:
        return Claim(title, UNTESTED, 'the experiment lacks the strategies to compare'), {}
    v = plan['variants'][0]
    by = groups(rows)
    lines = [f'| scene | robots | {baseline} | {strategy} | Welch diff. [95 % CI] | relative '
             f'[95 % CI] | p | paired by seed: diff. [95 % CI] |',
             '|---|---|---|---|---|---|---|---|']
    multi, single, n_pos, n_neg, n_all = [], [], 0, 0, 0
    for s in plan['scenes']:
        for n in plan['robots']:
            a = _cell(by, s['name'], n, strategy, v, 'voxels_per_metre')
            b = _cell(by, s['name'], n, baseline, v, 'voxels_per_metre')
            c = welch(a, b)
            pc = paired(_by_seed(by, s['name'], n, strategy, v),
                        _by_seed(by, s['name'], n, baseline, v))
            (multi if n > 1 else single).append((a, b))
            n_all += 1
            n_pos += c.lo > 0
            n_neg += c.hi < 0
            lines.append(f'| {s["name"]} | {n} | {_f(c.mean_b)} | {_f(c.mean_a)} | '
                         f'{_f(c.diff)} [{_f(c.lo)}, {_f(c.hi)}] | {_pct(c.relative)} % '
                         f'[{_pct(c.relative_lo)}, {_pct(c.relative_hi)}] | '
                         f'{fmt_p(c.p)} | {_f(pc.diff)} [{_f(pc.lo)}, {_f(pc.hi)}] |')
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    est = {}
    est['multi'] = bootstrap_ratio(multi, rng)
    est['single'] = bootstrap_ratio(single, rng)
    est['all'] = bootstrap_ratio(multi + single, rng)
    m = est['multi']
    verdict = (GAINS if m[1] > 0 else LOSES if m[2] < 0 else NO_DIFFERENCE) if multi \
        else UNTESTED
    summary = (f'with 2 or more robots, voxels per metre differs by {_pct(m[0])} % '
               f"(bootstrap 95 % CI [{_pct(m[1])}, {_pct(m[2])}] %) from {baseline}'s, "
               f'averaged over scenes and team sizes; the Welch 95 % interval of the '
               f'difference lies above 0 in {n_pos} and below 0 in {n_neg} of {n_all} cells')
    s1 = est['single']
    one = (f'; with 1 robot (no one to coordinate with: only the move cost can differ): '
           f'{_pct(s1[0])} % [{_pct(s1[1])}, {_pct(s1[2])}]' if single else '')
    lines += ['', f'Mean relative difference over the cells with 2 or more robots: '
              f'{_pct(m[0])} % [{_pct(m[1])}, {_pct(m[2])}]{one} (bootstrap '
              f'percentile intervals, resampling the seeds within each cell; Generator seed '
              f'{BOOTSTRAP_SEED}).',
              'The paired intervals use that a seed gives both strategies the same start poses '
              'and noise streams.']
    return Claim(title, verdict, summary, lines), est


def robustness_lines(plan, rows):
    """Return lines on failed runs, bumps and stuck detections per strategy."""
    lines = ['| strategy | runs | failed | bumps (mean per run) | stuck detections | runs with '
             'one |', '|---|---|---|---|---|---|']
    for st in _strategies(plan):
        rs = [r for r in rows if r['strategy'] == st]
        ok = [r for r in rs if r['status'] == R.STATUS_OK]
        lines.append(f'| {st} | {len(rs)} | {len(rs) - len(ok)} | '
                     f'{_f(mean_se([r["bumps"] for r in ok])[1])} | '
                     f'{sum(r["stuck"] or 0 for r in ok)} | '
                     f'{sum(1 for r in ok if r["stuck"])} |')
    return lines


ALPHA_METRICS = (('voxels_observed', 'voxels observed at a fixed battery', 0),
                 ('voxels_per_metre', "voxels observed per metre (the paper's metric)", 1),
                 ('voxels_per_energy', 'voxels observed per metre of battery', 1))


def decision_scale(folder, strategy='coordinated'):
    """Return (median reward, median move cost [m], decisions) over the kept runs' decisions.csv
    of ``strategy`` in a results folder, or None without any."""
    import csv

    from viscover_ros.experiments.runner import RUNS_DIR

    rewards, costs = [], []
    runs = Path(folder) / RUNS_DIR
    if not runs.is_dir():
        return None
    for run in sorted(r for r in runs.iterdir() if not r.name.startswith('.')):  # no .tmp
        path = run / 'decisions.csv'
        metrics = run / 'metrics.json'
        if not path.is_file() or not metrics.is_file():
            continue
        if json.loads(metrics.read_text())['strategy'] != strategy:
            continue
        with open(path, newline='') as f:
            for row in csv.DictReader(f):
                rewards.append(float(row['reward']))
                costs.append(float(row['move_cost']))
    if not rewards:
        return None
    return float(np.median(rewards)), float(np.median(costs)), len(rewards)


def _alpha_table(plan, rows, metric, digits):
    """Return (lines, average of each cell divided by its best (A,), best alpha, cells where 15
    is within noise of the best, cells) of one metric of an alpha sweep."""
    by = groups(rows)
    alphas = [float(a) for a in plan['sweep']['alpha']]
    variants = plan['variants']
    st = plan['strategies'][0]['name']
    lines = ['| scene | robots | ' + ' | '.join(f'{a:g}' for a in alphas)
             + ' | best | alpha 15 vs best: p |', '|---|---|' + '---|' * len(alphas) + '---|---|']
    norm, cells_ok, cells = [], 0, 0
    has15 = 15.0 in alphas
    for sc in plan['scenes']:
        for n in plan['robots']:
            vals = [_cell(by, sc['name'], n, st, v, metric) for v in variants]
            means = np.array([mean_se(x)[1] for x in vals])
            if not np.isfinite(means).any():
                continue
            k = int(np.nanargmax(means))
            p = math.nan
            if has15:
                p = welch(vals[k], vals[alphas.index(15.0)]).p
                cells += 1
                cells_ok += not p < SIGNIFICANCE
            norm.append(means / np.nanmax(means))
            lines.append(f'| {sc["name"]} | {n} | ' + ' | '.join(_f(m, digits) for m in means)
                         + f' | {alphas[k]:g} | {fmt_p(p)} |')
    if not norm:
        return lines, None, None, 0, 0
    avg = np.nanmean(np.array(norm), axis=0)
    return lines, avg, alphas[int(np.nanargmax(avg))], cells_ok, cells


def alpha_section(plan, rows, paper_folder=None):
    """Return (Claim, best alpha on average by voxels observed) of an alpha sweep."""
    title = "The best alpha is 15 (the paper's tuning, on average over the scenarios)"
    if 'alpha' not in plan.get('sweep', {}) or len(plan['sweep']) != 1:
        return Claim(title, UNTESTED, 'no alpha sweep'), None
    alphas = [float(a) for a in plan['sweep']['alpha']]
    lines, bests, parts = [], {}, []
    for metric, what, digits in ALPHA_METRICS:
        table, avg, best, ok15, cells = _alpha_table(plan, rows, metric, digits)
        if avg is None:
            continue
        bests[metric] = best
        share15 = avg[alphas.index(15.0)] if 15.0 in alphas else math.nan
        edge = ''
        if best in (alphas[0], alphas[-1]):
            edge = (f', the {"smallest" if best == alphas[0] else "largest"} value tried')
        parts.append(f'by {metric} the best on average is {best:g}{edge} (15 reaches '
                     f"{100 * share15:.1f} % of each cell's best and is within noise of it in "
                     f'{ok15} of {cells} cells)')
        lines += [f'{what[0].upper() + what[1:]} (mean over the seeds):', ''] + table + [
            '', 'Averaged over scenes and team sizes (each cell divided by its best): '
            + ', '.join(f'{a:g}: {x:.3f}' for a, x in zip(alphas, avg)) + '.', '']
    if not bests:
        return Claim(title, UNTESTED, 'no finished runs'), None
    by = groups(rows)
    st = plan['strategies'][0]['name']
    caps = sum(r['robots_max_steps'] or 0 for r in rows if r['status'] == R.STATUS_OK)
    robots = sum(r['robots'] for r in rows if r['status'] == R.STATUS_OK)
    lines += [f'The goal cap (max_steps {plan_param(plan, "max_steps")}) stopped {caps} of the '
              f'{robots} robots of the sweep; every other robot stopped when no goal was left '
              f'that it could afford (or its battery ran out on the way).',
              '', 'Moves per robot, mean over the runs: '
              + '; '.join(f'{a:g}: ' + _f(np.mean([r['moves'] / r['robots'] for v in
                                                   [plan['variants'][i]]
                                                   for sc in plan['scenes']
                                                   for n in plan['robots']
                                                   for r in by.get((sc['name'], n, st, v), [])
                                                   if r['status'] == R.STATUS_OK] or [math.nan]),
                                          0)
                          for i, a in enumerate(alphas)) + '.',
              '', 'With reward_scale view a view of only unseen voxels is worth 1, so alpha is '
              'what such a view is worth in metres of travel (the paper: "the reward that has '
              'the same value for moving 1 meter or rotating by 180 degrees", i.e. 1/alpha of '
              'a new view). At small alpha the robots turn in place (the cheapest move) and see '
              'little; at large alpha they cross the local grid for the richest view and spend '
              'the battery on driving. Every robot spends its whole battery, so voxels per '
              'metre of battery ranks the alphas as voxels observed does; voxels per metre '
              'driven rewards the alphas that turn more and drive less.']
    holds = [m for m in ('voxels_observed', 'voxels_per_metre') if bests.get(m) == 15.0]
    verdict = HOLDS if len(holds) == 2 else PARTLY if holds else FAILS
    return Claim(title, verdict, '; '.join(parts), lines), bests.get('voxels_observed')


def table_i_lines(plan, rows, offset=None):
    """Return lines of Table I with its noise: the deviation and the mean coverage, mean and
    standard error over the seeds, and (given an offset folder's (plan, rows)) the same cells
    with the voxel lattice shifted by half a voxel."""
    n = table_i_robots(plan)
    names = [o for o in ('coordinated', 'uncoordinated', 'random', 'random_heading')
             if o in _strategies(plan)]
    v = plan['variants'][0]
    by = groups(rows)
    oby = groups(offset[1]) if offset is not None else {}
    ov = offset[0]['variants'][0] if offset is not None else None
    head = '| scene | strategy | deviation | mean coverage | s.e. of the mean coverage |'
    rule = '|---|---|---|---|---|'
    if offset is not None:
        head += ' deviation, lattice shifted by half a voxel | change |'
        rule += '---|---|'
    lines = [head, rule]
    changes = []
    for sc in plan['scenes']:
        for st in names:
            dev = mean_se(_cell(by, sc['name'], n, st, v, 'coverage_deviation'))
            cov = mean_se(_cell(by, sc['name'], n, st, v, 'mean_coverage'))
            row = (f'| {sc["name"]} | {st} | {_f(dev[1], 4)} ± {_f(dev[2], 4)} | '
                   f'{_f(cov[1], 4)} ± {_f(cov[2], 4)} | {_f(cov[2], 4)} |')
            if offset is not None:
                odev = mean_se(ok_values(oby.get((sc['name'], n, st, ov), []),
                                         'coverage_deviation'))
                change = (odev[1] - dev[1]) / dev[1] if dev[1] else math.nan
                if st == 'coordinated' and math.isfinite(change):
                    changes.append(abs(change))
                row += f' {_f(odev[1], 4)} ± {_f(odev[2], 4)} | {_pct(change)} % |'
            lines.append(row)
    lines += ['', 'A deviation comparable to the standard error of the mean coverage, and one '
              'that moves when the lattice moves by half a voxel, is sampling noise, not a '
              'property of the strategy.']
    if changes:
        lines.append(f"Shifting the lattice changes coordinated's deviation by "
                     f'{100 * min(changes):.0f} to {100 * max(changes):.0f} % across the '
                     f'scenes.')
    return lines


SAR_METRICS = (('voxels_above_terrain', 'voxels observed above the terrain', 0),
               ('voxels_full', 'full voxels observed (surfaces seen)', 0),
               ('mean_coverage', 'their mean coverage', 4),
               ('terrain_voxels_per_energy', 'voxels above the terrain per metre of battery', 1),
               ('voxels_per_energy', 'voxels observed per metre of battery', 1))


def sar_lines(plan, summary_rows):
    """Return the search-and-rescue metrics' tables (means ± s.e. over the seeds)."""
    lines = []
    for metric, what, digits in SAR_METRICS:
        lines += [f'{what[0].upper() + what[1:]}:', ''] + metric_table(
            plan, summary_rows, metric, digits) + ['']
    return lines


def battery_lines(plan, rows):
    """Return lines on how the batteries were spent and how well the robots were localised."""
    lines = ['| strategy | robots | battery left per robot [m], mean (max) | stopped by '
             'max_steps | energy on turning | localisation error, mean (max) [m] | heading '
             'error max [rad] | moves not converged | bumps per run |',
             '|---|---|---|---|---|---|---|---|---|']
    te = plan_param(plan, 'turn_energy')
    for st in _strategies(plan):
        rs = [r for r in rows if r['strategy'] == st and r['status'] == R.STATUS_OK]
        if not rs:
            continue
        robots = sum(r['robots'] for r in rs)
        left = [r['battery_left_m'] / r['robots'] for r in rs]
        turning = sum(te * r['turning_rad'] for r in rs) / max(sum(r['energy_m'] for r in rs),
                                                                1e-12)
        lines.append(f'| {st} | {robots} | {_f(np.mean(left))} ({_f(max(left))}) | '
                     f'{sum(r["robots_max_steps"] for r in rs)} | {_pct0(turning)} | '
                     f'{_f(np.mean([r["localisation_error_mean_m"] for r in rs]))} '
                     f'({_f(max(r["localisation_error_max_m"] for r in rs))}) | '
                     f'{_f(max(r["heading_error_max_rad"] for r in rs))} | '
                     f'{sum(r["unconverged"] for r in rs)} | '
                     f'{_f(np.mean([r["bumps"] for r in rs]))} |')
    lines += ['', 'Battery left: what a robot had when no goal it could afford was left (a '
              'robot whose battery ran out during its last move has 0). Localisation error: '
              'the distance between the true pose and the estimate at the end of each move.']
    return lines


SENSITIVITY_PREFIX = 'sensitivity_'  # experiment names of the sensitivity grids
OFFSET_NAME = 'table1_offset'  # the experiment of Table I with the lattice shifted
SENSITIVITY_CLAIMS = (claim_coordinated_best, claim_falls_with_robots, claim_coverage_closest,
                      claim_rotations)


def _restricted(plan, robots, strategies):
    """Return a copy of ``plan`` limited to these team sizes and strategies."""
    out = dict(plan)
    out['robots'] = [n for n in plan['robots'] if n in robots]
    out['strategies'] = [s for s in plan['strategies'] if s['name'] in strategies]
    return out


def _setting_text(plan):
    return ', '.join(f'{k} = {_fmt_param(v)}' for k, v in sorted(plan['params'].items())) \
        or 'the default setting'


def sensitivity_lines(paper, others):
    """Return (lines, verdict rows) of how each claim's verdict moves with the setting.

    paper: (folder, plan, rows) of the default grid; others: [(folder, plan, rows)] of the
    sensitivity grids (the same scenes and strategies, fewer team sizes, one setting changed).
    The default grid is restricted to the same team sizes and strategies, so each row is
    computed on the same cells.
    """
    if not others:
        return [], []
    robots = others[0][1]['robots']
    strategies = [s['name'] for s in others[0][1]['strategies']]
    titles = [f(paper[1], paper[2]).title for f in SENSITIVITY_CLAIMS]
    lines = ['| setting | ' + ' | '.join(f'claim {k}' for k in range(1, len(titles) + 1))
             + ' |', '|---|' + '---|' * len(titles)]
    table = []
    settings = [('default (paper.yaml, robots ' + ', '.join(map(str, robots)) + ')',
                 _restricted(paper[1], robots, strategies), paper[2])]
    settings += [(f'`{o[1]["name"]}`: {_setting_text(o[1])}', o[1], o[2]) for o in others]
    for label, plan, rows in settings:
        claims = [f(plan, rows) for f in SENSITIVITY_CLAIMS]
        table.append((label, claims))
        lines.append(f'| {label} | ' + ' | '.join(
            f'**{c.verdict}**: {"; ".join(c.summary.split("; ")[:2])}' for c in claims) + ' |')
    lines = ['Claims: ' + '; '.join(f'{k}. {t}' for k, t in enumerate(titles, 1)) + '.', '',
             'Each verdict computed on the same cells (robots ' + ', '.join(map(str, robots))
             + '; strategies ' + ', '.join(strategies) + '; 10 seeds), the setting changed one '
             'at a time:', ''] + lines
    return lines, table


PAPER_STRATEGIES = ('coordinated', 'uncoordinated', 'random')


def sweep_timing(folder, plan, rows=None):
    """Return lines on the measured wall time of the folder's sweeps (and, given the rows,
    the share of the paper's three strategies in it)."""
    from viscover_ros.experiments.runner import read_sweeps

    sweeps = read_sweeps(folder)
    full = [s for s in sweeps if s['runs_skipped'] == 0 and not s['aborted']
            and s['runs_done'] == s['runs_total']]
    if full:
        s = full[-1]
        out = [f'The full sweep of {s["runs_total"]} runs took {s["wall_s"]:.1f} s of wall '
               f'time ({s["engine"]} of {s["workers"]} workers, {s["cpu_count"]} cores on '
               f'{s["host"]}, started {s["started"]}), scenes built included.']
        ok = [r for r in rows or [] if r['status'] == R.STATUS_OK and r['wall_s']]
        paper = [r for r in ok if r['strategy'] in PAPER_STRATEGIES]
        total = sum(r['wall_s'] for r in ok)
        if paper and len(paper) < len(ok) and total:
            share = sum(r['wall_s'] for r in paper) / total
            out.append(f"The {len(paper)} runs of the paper's three strategies take "
                       f"{100 * share:.0f} % of the runs' compute time, so about "
                       f'{share * s["wall_s"]:.0f} s of wall time on this pool (the issue\'s '
                       f'target: 360 runs in under 10 minutes on 2 cores).')
        return out
    if sweeps:
        total = sum(s['wall_s'] for s in sweeps)
        return [f'The sweep ran in {len(sweeps)} invocations (resumed) taking {total:.1f} s of '
                f'wall time in all; no single invocation ran it from the start.']
    return ['No sweep timing recorded.']


def scale_check(bundle):
    """Return (cameras' spread [m], median camera-to-point distance [m], 95th percentile point
    height [m]) of a bundle with cameras, or None: what a scale must make plausible."""
    from viscover_ros.scene.model import Scene

    scene = Scene.load(bundle)
    if scene.cameras is None or len(scene.cameras) == 0:
        return None
    c = scene.cameras.centres
    pts = scene.points[::max(1, len(scene.points) // 5000)]
    d = np.linalg.norm(pts[None, :, :] - c[:, None, :], axis=2)
    spread = np.ptp(c[:, :2], axis=0)
    return (f'{spread[0]:.1f} x {spread[1]:.1f}', float(np.median(d)),
            float(np.percentile(scene.points[:, 2], 95)))


def _fmt_param(v):
    return f'{v:g}' if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else v


def setup_lines(plan, rows):
    """Return the lines describing scenes, parameters and counts."""
    lines = [f'Experiment `{plan["file"]}`: {len(plan["keys"])} runs = {len(plan["scenes"])} '
             f'scenes x robots {plan["robots"]} x strategies '
             f'{", ".join(_strategies(plan))} x {len(plan["variants"])} variant(s) x seeds '
             f'{plan["seeds"][0]}..{plan["seeds"][-1]}; '
             f'{sum(r["status"] == R.STATUS_OK for r in rows)} finished, '
             f'{sum(r["status"] != R.STATUS_OK for r in rows)} failed.', '',
             '| scene | source | points | free cells | extent [m] | metres per unit | note |',
             '|---|---|---|---|---|---|---|']
    for s in plan['scenes']:
        info = s['info']
        ext = ' x '.join(f'{x:.0f}' for x in info['extent_m'][:2])
        lines.append(f'| {s["name"]} | {Path(s["input"]).name} | {info["points"]} | '
                     f'{info["free_cells"]} | {ext} | {info["metres_per_unit"]:.4g} | '
                     f'{" ".join(s["note"].split())} |')
    lines += ['', f'Engine code digest {plan.get("code", "?")} (viscover_ros/core; git '
              f'{plan.get("git") or "n/a"}): it is part of every run key, so results of other '
              f'code are never mixed in.']
    checks = [(s['name'], scale_check(s['bundle'])) for s in plan['scenes']
              if s['kind'] == 'bal' and Path(s['bundle']).is_dir()]
    checks = [(n, c) for n, c in checks if c is not None]
    if checks:
        lines += ['', 'What the scale of each reconstruction implies, to judge it by (in metres): '
                  + '; '.join(f'{n}: the cameras stand within {c[0]} m, a median {c[1]:.0f} m '
                              f'from the points, and 95 % of the points lie below {c[2]:.0f} m'
                              for n, c in checks) + '.']
    effective = P.resolve(overrides=plan['params'])
    lines += ['', 'Parameters of every run (schema defaults unless the experiment file says '
              'otherwise): ' + ', '.join(f'{k} = {_fmt_param(effective[k])}'
                                         for k in SETUP_PARAMS) + '.',
              'Per strategy: ' + '; '.join(
                  f'{s["name"]} (strategy {s["strategy"]}'
                  + (', ' + ', '.join(f'{k} = {_fmt_param(x)}' for k, x in s['params'].items())
                     if s['params'] else '') + ')' for s in plan['strategies']) + '.']
    return lines


def _claim_block(k, claim):
    return [f'### {k}. {claim.title}: **{claim.verdict}**', '', claim.summary[0].upper()
            + claim.summary[1:] + '.', ''] + claim.lines + ['']


def ros_lines(folder):
    """Return the ROS check section lines of a folder (empty without one)."""
    from viscover_ros.experiments.ros_check import COMPARISON, comparison_lines

    path = Path(folder) / f'{COMPARISON}.json'
    if not path.is_file():
        return []
    doc = json.loads(path.read_text())
    return ([f'{len(doc["seeds"])} runs ({doc["scene"]}, {doc["robots"]} robots, '
             f'{doc["strategy"]}, seeds {doc["seeds"]}) went through the ROS 2 graph (every '
             f'node its own process, private ROS_DOMAIN_ID, sim_rate {doc["sim_rate"]:g}) and '
             f'are compared with the headless runs of the same seeds:', '']
            + comparison_lines(doc['metrics'])
            + ['', 'The graph is not expected to reproduce the headless runs exactly: the same '
               "seed gives the same start poses and noise streams, but the robots' requests "
               'interleave by wall-clock timing rather than by simulated arrival time, so the '
               'decisions part ways early and the runs diverge; what should agree is the '
               'scale of the metrics.'])


def write_report(folders, out):
    """Write the reproduction report of results folders (paper, alpha, others) to ``out``."""
    folders = [Path(f) for f in folders]
    loaded = []
    for f in folders:
        plan, rows, _ = plan_rows(f)
        loaded.append((f, plan, rows))
    alpha = next(((f, p, r) for f, p, r in loaded if 'alpha' in p.get('sweep', {})), None)
    sensitivity = [x for x in loaded if x[1]['name'].startswith(SENSITIVITY_PREFIX)]
    offset = next((x for x in loaded if x[1]['name'] == OFFSET_NAME), None)
    paper = next(((f, p, r) for f, p, r in loaded if 'alpha' not in p.get('sweep', {})
                  and (f, p, r) not in sensitivity and (f, p, r) is not offset), None)
    cmd_folders = ' '.join(str(f) for f in folders)
    lines = ['# Reproduction report: Visual Coverage Using Autonomous Mobile Robots (SSRR 2013)',
             '', f'Generated by `viscover plot {cmd_folders}` from the results folders; do not '
             f'edit by hand. Regenerate after re-running the experiments.', '']
    verdicts = []
    if paper is not None:
        folder, plan, rows = paper
        claims = [claim_coordinated_best(plan, rows), claim_falls_with_robots(plan, rows),
                  claim_coverage_closest(plan, rows), claim_rotations(plan, rows)]
        gain, _ = gain_section(plan, rows)
        summary = summarise(plan, rows)
        verdicts += [(c.title, c.verdict, c.summary) for c in claims + [gain]]
        lines += ['## Setup', ''] + setup_lines(plan, rows) + ['']
        lines += sweep_timing(folder, plan, rows) + ['']
        lines += [f'Produced by `viscover experiment {plan["file"]} --out {folder}`.', '']
        lines += ["## Voxels observed per metre (the paper's Fig. 4)", '',
                  'Mean ± standard error over the seeds; figure: '
                  f'`{folder}/figures/fig4_voxels_per_metre.png`.', '']
        lines += metric_table(plan, summary, 'voxels_per_metre') + ['']
        t1 = table_i_robots(plan)
        lines += [f"## Average coverage deviation from 0.5, {t1} robots (the paper's Table I)",
                  '']
        lines += metric_table(plan, summary, 'coverage_deviation', 4, robots=t1) + ['']
        lines += ['With its noise: mean ± standard error over the seeds'
                  + (f', and the same cells with the voxel lattice shifted by half a voxel '
                     f'(`{offset[0]}`, `viscover experiment {offset[1]["file"]}`)'
                     if offset is not None else '') + ':', '']
        lines += table_i_lines(plan, rows, offset[1:] if offset is not None else None) + ['']
        lines += ['## What search and rescue needs', '',
                  "Beside the paper's figures: the voxels a camera on the ground could see "
                  '(without the voxel centres below the terrain that the view cones sweep), the '
                  'surfaces seen and how well, and the battery each costs (driving and '
                  'turning). Mean ± standard error over the seeds.', '']
        lines += sar_lines(plan, summary)
        lines += ['## Batteries and localisation', '']
        lines += battery_lines(plan, rows) + ['']
        lines += ["## The paper's claims", '']
        for k, c in enumerate(claims, 1):
            lines += _claim_block(k, c)
        lines += ['## Beyond the paper: coordinated_plus', '',
                  'coordinated_plus discounts, for every other robot, the voxels expected to be '
                  'seen from the goals already handed out (until those views arrive) and costs '
                  'moves by their path length on the occupancy grid. Same experiment, same '
                  'seeds, same start poses.', '']
        lines += _claim_block(len(claims) + 1, gain)
        lines += ["Overlap: the share of the robots' observed voxels that another robot "
                  'observed too (what coordination can save), mean ± s.e.:', '']
        lines += metric_table(plan, summary, 'overlap', 3) + ['']
        lines += ['## Robustness: failed runs, bumps and stuck robots', '',
                  'A robot that makes no progress to its goal (stuck_moves moves, or '
                  'progress_timeout seconds) blacklists it and the cells around it.', '']
        lines += robustness_lines(plan, rows) + ['']
        rl = ros_lines(folder)
        if rl:
            lines += ['## The ROS 2 graph against the headless runs', ''] + rl + [
                '', f'Produced by `viscover experiment {plan["file"]} --out {folder} --engine '
                f'ros --runs K`.', '']
    if alpha is not None:
        folder, plan, rows = alpha
        claim, _ = alpha_section(plan, rows, paper[0] if paper is not None else None)
        verdicts.append((claim.title, claim.verdict, claim.summary))
        lines += ['## Tuning alpha', '', f'Produced by `viscover experiment {plan["file"]} '
                  f'--out {folder}`; figure: `{folder}/figures/alpha_voxels_per_metre.png`. '
                  + ' '.join(sweep_timing(folder, plan)), '',
                  f'The table gives the voxels observed per metre (mean over the seeds) of '
                  f'{plan["strategies"][0]["name"]} for each alpha; every other parameter as '
                  f'above.', '']
        lines += _claim_block(len(verdicts), claim)
    if paper is not None and sensitivity:
        sl, table = sensitivity_lines(paper, sensitivity)
        lines += ['## Sensitivity of every verdict', '',
                  'Produced by `viscover experiment config/experiments/sensitivity_NAME.yaml '
                  '--out results/sensitivity_NAME` for each setting below.', ''] + sl + ['']
    for folder, plan, rows in loaded:
        if paper is not None and folder == paper[0] or alpha is not None and folder == alpha[0]:
            continue
        if (folder, plan, rows) in sensitivity or (offset is not None and folder == offset[0]):
            continue
        summary = summarise(plan, rows)
        lines += [f'## {plan["name"]} (`{folder}`)', ''] + setup_lines(plan, rows) + ['']
        lines += metric_table(plan, summary, 'voxels_per_metre') + ['']
        for st in _strategies(plan):
            if st != 'coordinated':
                claim, _ = gain_section(plan, rows, st)
                if claim.verdict != UNTESTED:
                    lines += [f'### {claim.title}: **{claim.verdict}**', '',
                              claim.summary + '.', ''] + claim.lines + ['']
    head = ['## Verdicts', '', '| claim | verdict | in numbers |', '|---|---|---|']
    head += [f'| {t} | **{v}** | {s} |' for t, v, s in verdicts]
    lines[4:4] = head + ['']
    # the mark that lets a later `viscover plot` replace this file (core.outputs)
    lines += ['', f'<!-- {outputs.file_mark("report")} -->']
    atomic.write_text(out, '\n'.join(lines) + '\n')
    return out
