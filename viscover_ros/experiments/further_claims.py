"""The claims beyond the paper's four, evaluated like them (claims.py): data in, verdicts out.

A strategy's gain over another (coordinated_plus over coordinated, and in other experiments
every strategy over coordinated) under any measure of experiments.measures (the default: voxels
observed per metre driven), estimated with bootstrap intervals over the cells and Welch and
paired tests in each; and the paper's tuning, whether alpha 15 is the best alpha of a sweep on
average over its scenes and team sizes, with each scene's best alpha and its interval under
every measure (the best value moves with the scene's size).
"""

from dataclasses import dataclass, field
import math

import numpy as np

from viscover_ros.experiments import results as R
from viscover_ros.experiments.claims import (
    by_seed,
    cell_values,
    FAILS,
    GAINS,
    HOLDS,
    LACKING,
    LOSES,
    NO_DIFFERENCE,
    PARTLY,
    plan_param,
    SIGNIFICANCE,
    strategy_names,
    UNTESTED,
)
from viscover_ros.experiments.measures import BY_KEY, MEASURES, PAPER
from viscover_ros.experiments.stats import (
    bootstrap_argmax,
    bootstrap_ratio,
    mean_se,
    paired,
    welch,
)
from viscover_ros.experiments.summary import groups

BOOTSTRAP_SEED = 20130  # the bootstrap's Generator seed (fixed: the interval is reproducible)
ARGMAX_REPLICATES = 2000  # bootstrap replicates of a scene's best alpha


# ------------------------------------------------- beyond the paper: a strategy's gain


@dataclass
class GainCell:
    """One (scene, robots) cell: the Welch comparison of ``strategy`` against ``baseline``
    and the comparison paired by seed."""

    scene: str
    robots: int
    test: object  # stats.Comparison
    paired: object  # stats.Comparison


@dataclass
class Gain:
    """Whether ``strategy`` gains over ``baseline`` in ``measure``. estimates: the
    bootstrap (mean, lo, hi) relative difference over the cells with 2 or more robots
    ('multi'), with 1 ('single') and all; positive, negative: the cells whose Welch interval
    lies above or below 0; has_multi, has_single: whether there are such cells."""

    title: str
    verdict: str
    strategy: str
    baseline: str
    untested: str = ''
    measure: str = PAPER.key
    cells: list = field(default_factory=list)
    estimates: dict = field(default_factory=dict)
    positive: int = 0
    negative: int = 0
    has_multi: bool = False
    has_single: bool = False


def gain(plan, rows, strategy='coordinated_plus', baseline='coordinated', metric=PAPER.key):
    """Return the Gain of ``strategy`` over ``baseline`` in ``metric`` (a key of
    experiments.measures)."""
    title = f'{strategy} gains over {baseline} in {BY_KEY[metric].what}'
    names = strategy_names(plan)
    if strategy not in names or baseline not in names:
        return Gain(title, UNTESTED, strategy, baseline, LACKING, metric)
    v = plan['variants'][0]
    by = groups(rows)
    out = Gain(title, UNTESTED, strategy, baseline, measure=metric)
    multi, single = [], []
    for s in plan['scenes']:
        for n in plan['robots']:
            a = cell_values(by, s['name'], n, strategy, v, metric)
            b = cell_values(by, s['name'], n, baseline, v, metric)
            c = welch(a, b)
            pc = paired(by_seed(by, s['name'], n, strategy, v, metric),
                        by_seed(by, s['name'], n, baseline, v, metric))
            (multi if n > 1 else single).append((a, b))
            out.positive += c.lo > 0
            out.negative += c.hi < 0
            out.cells.append(GainCell(s['name'], n, c, pc))
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    est = out.estimates
    est['multi'] = bootstrap_ratio(multi, rng)
    est['single'] = bootstrap_ratio(single, rng)
    est['all'] = bootstrap_ratio(multi + single, rng)
    m = est['multi']
    out.verdict = (GAINS if m[1] > 0 else LOSES if m[2] < 0 else NO_DIFFERENCE) if multi \
        else UNTESTED
    out.has_multi, out.has_single = bool(multi), bool(single)
    return out


# ------------------------------------------------- the paper's tuning: alpha 15


ALPHA_METRICS = MEASURES  # every measure; the verdict is the paper's two (alpha)


@dataclass
class AlphaCell:
    """One (scene, robots) cell of an alpha sweep: the mean of each alpha, the best alpha,
    the Welch p of alpha 15 against the best, and ``tied``: the alphas whose runs the best's
    do not beat significantly (Welch, SIGNIFICANCE), the best among them."""

    scene: str
    robots: int
    means: np.ndarray
    best: float
    p: float
    tied: list = field(default_factory=list)


@dataclass
class AlphaScene:
    """One scene's best alpha under a measure, over its team sizes (each cell divided by its
    best, averaged): ``best``, the bootstrap percentile interval [lo, hi] of the best alpha
    (stats.bootstrap_argmax, resampling the seeds of every alpha and team size), and
    ``share``: the replicates in which ``best`` is the best."""

    scene: str
    best: float
    lo: float
    hi: float
    share: float


@dataclass
class AlphaMetric:
    """One metric of an alpha sweep. average: each alpha's mean over the cells of its value
    divided by the cell's best (A,); best: the alpha of the highest average; share15: alpha
    15's average; within15: cells where 15 is within noise of the best, of ``cells_tested``;
    scenes: each scene's best alpha with its interval (AlphaScene)."""

    metric: str
    what: str
    digits: int
    cells: list
    average: np.ndarray
    best: float
    share15: float
    within15: int
    cells_tested: int
    scenes: list = field(default_factory=list)


@dataclass
class Alpha:
    """The alpha sweep's verdict. capped: robots the goal cap stopped, of ``robots``;
    moves: the mean moves per robot of each alpha."""

    title: str
    verdict: str
    untested: str = ''
    alphas: list = field(default_factory=list)
    metrics: list = field(default_factory=list)
    max_steps: int = 0
    capped: int = 0
    robots: int = 0
    moves: list = field(default_factory=list)
    best_observed: float | None = None


def _alpha_scene(scene, samples, alphas, rng):
    """Return the AlphaScene of one scene from ``samples``: per team size, the values of each
    alpha (None without any)."""
    best, lo, hi, share = bootstrap_argmax(samples, rng, ARGMAX_REPLICATES)
    if best < 0:
        return None
    return AlphaScene(scene, alphas[best], alphas[lo], alphas[hi], share)


def _alpha_metric(plan, rows, measure):
    """Return the AlphaMetric of one measure (experiments.measures.Measure) of an alpha sweep
    (None without any cell)."""
    metric = measure.key
    by = groups(rows)
    alphas = [float(a) for a in plan['sweep']['alpha']]
    variants = plan['variants']
    st = plan['strategies'][0]['name']
    norm, cells_ok, n_cells, cells, scenes = [], 0, 0, [], []
    has15 = 15.0 in alphas
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    for sc in plan['scenes']:
        samples = []
        for n in plan['robots']:
            vals = [cell_values(by, sc['name'], n, st, v, metric) for v in variants]
            means = np.array([mean_se(x)[1] for x in vals])
            if not np.isfinite(means).any():
                continue
            samples.append(vals)
            k = int(np.nanargmax(means))
            p = math.nan
            if has15:
                p = welch(vals[k], vals[alphas.index(15.0)]).p
                n_cells += 1
                cells_ok += not p < SIGNIFICANCE
            tied = [a for j, a in enumerate(alphas) if np.isfinite(means[j])
                    and (j == k or not welch(vals[k], vals[j]).p < SIGNIFICANCE)]
            norm.append(means / np.nanmax(means))
            cells.append(AlphaCell(sc['name'], n, means, alphas[k], p, tied))
        best = _alpha_scene(sc['name'], samples, alphas, rng) if samples else None
        if best is not None:
            scenes.append(best)
    if not norm:
        return None
    avg = np.nanmean(np.array(norm), axis=0)
    share15 = avg[alphas.index(15.0)] if 15.0 in alphas else math.nan
    return AlphaMetric(metric, measure.what, measure.digits, cells, avg,
                       alphas[int(np.nanargmax(avg))], share15, cells_ok, n_cells, scenes)


def _moves_per_robot(plan, rows):
    """Return the mean moves per robot over the finished runs of each alpha (variant)."""
    by = groups(rows)
    st = plan['strategies'][0]['name']
    return [np.mean([r['moves'] / r['robots'] for v in [plan['variants'][i]]
                     for sc in plan['scenes'] for n in plan['robots']
                     for r in by.get((sc['name'], n, st, v), [])
                     if r['status'] == R.STATUS_OK] or [math.nan])
            for i in range(len(plan['sweep']['alpha']))]


def alpha(plan, rows):
    """Return the Alpha verdict of an alpha sweep: is 15 the best alpha on average?"""
    title = "The best alpha is 15 (the paper's tuning, on average over the scenarios)"
    if 'alpha' not in plan.get('sweep', {}) or len(plan['sweep']) != 1:
        return Alpha(title, UNTESTED, 'no alpha sweep')
    alphas = [float(a) for a in plan['sweep']['alpha']]
    metrics = [m for m in (_alpha_metric(plan, rows, spec) for spec in ALPHA_METRICS)
               if m is not None]
    if not metrics:
        return Alpha(title, UNTESTED, 'no finished runs')
    bests = {m.metric: m.best for m in metrics}
    holds = [m for m in ('voxels_observed', 'voxels_per_metre') if bests.get(m) == 15.0]
    verdict = HOLDS if len(holds) == 2 else PARTLY if holds else FAILS
    return Alpha(title, verdict, alphas=alphas, metrics=metrics,
                 max_steps=plan_param(plan, 'max_steps'),
                 capped=sum(r['robots_max_steps'] or 0 for r in rows
                            if r['status'] == R.STATUS_OK),
                 robots=sum(r['robots'] for r in rows if r['status'] == R.STATUS_OK),
                 moves=_moves_per_robot(plan, rows), best_observed=bests.get('voxels_observed'))
