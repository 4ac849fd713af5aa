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

from viscover_ros.core import atomic, outputs, params as P
from viscover_ros.experiments import results as R
from viscover_ros.experiments.stats import bootstrap_ratio, fmt_p, mean_se, paired, welch
from viscover_ros.experiments.summary import (groups, metric_table, ok_values, PAPER_TABLE_I,
                                              plan_rows, summarise, table_i_robots)

SIGNIFICANCE = 0.05
ROTATION_RATIO = 3.0  # the paper: coordinated robots rotate "three times more" than random
ROTATION_TOLERANCE = 1.0  # "about three times": a ratio within 3 +- 1
SATURATION = 0.9  # a cell observing this share of the most any run saw on its scene saturates
BOOTSTRAP_SEED = 20130  # the bootstrap's Generator seed (fixed: the interval is reproducible)
HOLDS, PARTLY, FAILS, UNTESTED = 'holds', 'partly holds', 'does not hold', 'not tested'
GAINS, LOSES, NO_DIFFERENCE = 'gains', 'loses', 'no significant difference'
SETUP_PARAMS = ('alpha', 'fov_deg', 'delta_min', 'delta_max', 'camera_height', 'max_travel',
                'local_grid_cells', 'candidates', 'move_cost', 'lim_cov', 'rotation_cost',
                'odom_alpha1', 'odom_alpha2', 'odom_alpha3', 'odom_alpha4', 'start_area_radius',
                'occlusion', 'stuck_moves', 'progress_timeout', 'stuck_blacklist_radius',
                'voxel_size')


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
                        why += (f'; the uncoordinated robots\' views overlap by '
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
    title = f'The coordinated strategy\'s average coverage is the closest to 0.5 ({n} robots)'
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
    lines += ['', f'In the paper\'s own Table I coordinated is the closest on '
              f'{len(paper_ok)} of {len(paper_best)} maps ({", ".join(paper_ok) or "none"}); '
              'elsewhere the closest is ' + '; '.join(
                  f'{b} on {m}' for m, b in paper_best.items() if b != 'coordinated') + '.',
              'The deviation is |mean coverage - 0.5| of each run, averaged over the seeds; the '
              'mean coverage (in brackets) is the mean psi over the full voxels of the team.']
    return Claim(title, _verdict(n_ok, len(plan['scenes'])), summary, lines)


def claim_rotations(plan, rows):
    """The paper: coordinated robots perform about three times more rotations than random."""
    title = 'Coordinated robots rotate about three times more than random ones'
    names = _strategies(plan)
    if 'coordinated' not in names or 'random' not in names:
        return Claim(title, UNTESTED, 'the experiment lacks the strategies to compare')
    v = plan['variants'][0]
    by = groups(rows)
    lines = ['| scene | robots | rotations coordinated | rotations random | ratio | '
             'moves coordinated | moves random | in-place rotations coordinated | random |',
             '|---|---|---|---|---|---|---|---|---|']
    tot = {'coordinated': [0, 0, 0, 0.0], 'random': [0, 0, 0, 0.0]}
    ratios = []
    for s in plan['scenes']:
        for n in plan['robots']:
            m = {}
            for st in ('coordinated', 'random'):
                rs = [r for r in by.get((s['name'], n, st, v), []) if r['status'] == R.STATUS_OK]
                m[st] = (mean_se([r['rotations'] for r in rs])[1],
                         mean_se([r['moves'] for r in rs])[1],
                         mean_se([r['rotations_in_place'] for r in rs])[1])
                for k, key in enumerate(('rotations', 'moves', 'rotations_in_place',
                                         'rotation_rad')):
                    tot[st][k] += sum(r[key] for r in rs)
            ratio = m['coordinated'][0] / m['random'][0] if m['random'][0] else math.nan
            ratios.append(ratio)
            lines.append(f'| {s["name"]} | {n} | {_f(m["coordinated"][0], 1)} | '
                         f'{_f(m["random"][0], 1)} | {_f(ratio)} | {_f(m["coordinated"][1], 1)} '
                         f'| {_f(m["random"][1], 1)} | {_f(m["coordinated"][2], 1)} | '
                         f'{_f(m["random"][2], 1)} |')
    c, r = tot['coordinated'], tot['random']
    pooled = c[0] / r[0] if r[0] else math.nan
    ok = abs(pooled - ROTATION_RATIO) <= ROTATION_TOLERANCE
    per_move_c = c[0] / c[1] if c[1] else math.nan
    per_move_r = r[0] / r[1] if r[1] else math.nan
    moves_ratio = c[1] / r[1] if r[1] else math.nan
    within = sum(1 for x in ratios if abs(x - ROTATION_RATIO) <= ROTATION_TOLERANCE)
    summary = (f'coordinated robots rotate {_f(pooled)} times as often as random ones over '
               f'all runs (the claim: about {ROTATION_RATIO:g}, taken as within '
               f'{ROTATION_TOLERANCE:g}); {within} of {len(ratios)} cells are within it')
    lines += ['', f'Why: a random goal has a random heading, so random robots turn in '
              f'{100 * per_move_r:.0f} % of their moves (7/8 expected); coordinated robots turn '
              f'in {100 * per_move_c:.0f} % and make {_f(moves_ratio)} times as many moves '
              f'(turning in place is cheap: 1 m of cost for 180 degrees), of which '
              f'{c[2]} rotations in place against {r[2]} for random. The ratio of rotations '
              f'is the ratio of moves times that of turns per move '
              f'({_f(moves_ratio)} x {_f(per_move_c / per_move_r if per_move_r else math.nan)}).',
              'A rotation is a move whose goal heading differs from the principal heading the '
              'robot had. Other readings of the claim: the total angle turned to goal headings '
              f'is {_f(c[3] / r[3] if r[3] else math.nan)} times random\'s, and rotations in '
              f'place (a new heading, the same cell) are {c[2]} against {r[2]}'
              + (f' ({_f(c[2] / r[2], 0)} times)' if r[2] else '') + '.']
    return Claim(title, HOLDS if ok else FAILS, summary, lines)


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
               f'(bootstrap 95 % CI [{_pct(m[1])}, {_pct(m[2])}] %) from {baseline}\'s, '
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


def alpha_section(plan, rows, paper_folder=None):
    """Return (Claim, best alpha on average) of an alpha sweep."""
    title = 'The best alpha is 15 (the paper\'s tuning, on average over the scenarios)'
    if 'alpha' not in plan.get('sweep', {}) or len(plan['sweep']) != 1:
        return Claim(title, UNTESTED, 'no alpha sweep'), None
    by = groups(rows)
    alphas = [float(a) for a in plan['sweep']['alpha']]
    variants = plan['variants']
    st = plan['strategies'][0]['name']
    lines = ['| scene | robots | ' + ' | '.join(f'{a:g}' for a in alphas)
             + ' | best | alpha 15 vs best: p |', '|---|---|' + '---|' * len(alphas) + '---|---|']
    norm, cells_ok, cells = [], 0, 0
    obs_lines = ['| scene | robots | ' + ' | '.join(f'{a:g}' for a in alphas) + ' |',
                 '|---|---|' + '---|' * len(alphas)]
    has15 = 15.0 in alphas
    for s in plan['scenes']:
        for n in plan['robots']:
            vals = [_cell(by, s['name'], n, st, v, 'voxels_per_metre') for v in variants]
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
            observed = [mean_se(_cell(by, s['name'], n, st, v, 'voxels_observed'))[1]
                        for v in variants]
            lines.append(f'| {s["name"]} | {n} | ' + ' | '.join(_f(m, 1) for m in means)
                         + f' | {alphas[k]:g} | {fmt_p(p)} |')
            obs_lines.append(f'| {s["name"]} | {n} | ' + ' | '.join(_f(m, 0) for m in observed)
                             + ' |')
    if not norm:
        return Claim(title, UNTESTED, 'no finished runs'), None
    avg = np.nanmean(np.array(norm), axis=0)
    best = alphas[int(np.nanargmax(avg))]
    share15 = avg[alphas.index(15.0)] if has15 else math.nan
    lines += ['', 'Averaged over scenes and team sizes (each cell divided by its best): '
              + ', '.join(f'{a:g}: {x:.3f}' for a, x in zip(alphas, avg)) + '.', '',
              'Voxels observed within the battery (mean over the seeds):', ''] + obs_lines
    scale = decision_scale(paper_folder) if paper_folder is not None else None
    if scale is not None:
        med_r, med_c, count = scale
        lines += ['', f'Why alpha = 15 does not transfer: here a goal\'s reward (eq. 12, the sum '
                  f'of delta over the voxels in view of 1 m voxels) is a median {med_r:.0f} '
                  f'against a median move cost of {med_c:.1f} m (over {count} decisions of the '
                  f'kept coordinated runs of {paper_folder}), so at alpha = 15 the reward term '
                  f'is about {15 * med_r / med_c:.0f} times the cost and the cost hardly steers '
                  f'the choice: the robot goes for the richest view in the local grid. With a '
                  f'smaller alpha it prefers nearer views and turns in place more, which spends '
                  f'less battery per view. The reward scales with the number of voxels in view '
                  f'(voxel size, scene density), which the paper does not give, so its alpha '
                  f'is not comparable. At alpha = 0 (left out of the sweep) a robot only turns '
                  f'in place, since turning costs no battery: voxels per metre then measures '
                  f'how little it drives, not how much it sees, so the voxels observed above '
                  f'are the check on any alpha chosen by voxels per metre.']
    edge = ''
    if best in (alphas[0], alphas[-1]):
        edge = (f' (the {"smallest" if best == alphas[0] else "largest"} value tried: the '
                f'optimum lies at or beyond the edge of the range)')
    summary = (f'the best alpha on average is {best:g}{edge}; alpha = 15 reaches '
               f'{100 * share15:.1f} % '
               f'of each cell\'s best on average, and is not significantly worse than the best '
               f'alpha (p >= {SIGNIFICANCE}) in {cells_ok} of {cells} cells')
    return Claim(title, HOLDS if best == 15.0 else FAILS, summary, lines), best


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
            out.append(f'The {len(paper)} runs of the paper\'s three strategies take '
                       f'{100 * share:.0f} % of the runs\' compute time, so about '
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
    from viscover_ros.core.scene import Scene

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
               'seed gives the same start poses and noise streams, but the robots\' requests '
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
    paper = next(((f, p, r) for f, p, r in loaded if 'alpha' not in p.get('sweep', {})), None)
    alpha = next(((f, p, r) for f, p, r in loaded if 'alpha' in p.get('sweep', {})), None)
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
        lines += ['## Voxels observed per metre (the paper\'s Fig. 4)', '',
                  'Mean ± standard error over the seeds; figure: '
                  f'`{folder}/figures/fig4_voxels_per_metre.png`.', '']
        lines += metric_table(plan, summary, 'voxels_per_metre') + ['']
        t1 = table_i_robots(plan)
        lines += [f'## Average coverage deviation from 0.5, {t1} robots (the paper\'s Table I)',
                  '']
        lines += metric_table(plan, summary, 'coverage_deviation', 4, robots=t1) + ['']
        lines += ['## The paper\'s claims', '']
        for k, c in enumerate(claims, 1):
            lines += _claim_block(k, c)
        lines += ['## Beyond the paper: coordinated_plus', '',
                  'coordinated_plus discounts, for every other robot, the voxels expected to be '
                  'seen from the goals already handed out (until those views arrive) and costs '
                  'moves by their path length on the occupancy grid. Same experiment, same '
                  'seeds, same start poses.', '']
        lines += _claim_block(len(claims) + 1, gain)
        lines += ['Overlap: the share of the robots\' observed voxels that another robot '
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
    for folder, plan, rows in loaded:
        if paper is not None and folder == paper[0] or alpha is not None and folder == alpha[0]:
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
