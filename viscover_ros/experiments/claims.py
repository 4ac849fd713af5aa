"""The paper's four claims, evaluated on a plan and its runs.csv rows: data in, verdicts out.

Every verdict is computed from the rows; nothing is tuned to make a claim hold. A claim *holds*
when it holds in every cell it is about, *partly* when in some, and *does not hold* when in
none; each verdict object keeps the numbers of every cell (and of the cells where it fails) so
that report.py can print them beside it. Significance: two-sided Welch t test at SIGNIFICANCE
over the repetitions (seeds). Nothing here formats text: report.py renders the verdicts, and
further_claims.py evaluates the claims beyond these four the same way.

The claims about voxels per metre (1 and 2) take the measure they are judged by
(experiments.measures: each count per metre driven, at a spent battery, per metre of battery);
the default is the paper's, voxels observed per metre driven. Table I (claim 3) is about the
coverage of the full voxels and claim 4 about rotations: neither depends on the measure. When
no scene's comparison of Table I is significant, its verdict is NOISE, whichever strategy
happens to be closest: the data show no difference.
"""

from dataclasses import dataclass, field
import math

import numpy as np
from scipy import stats as sps

from viscover_ros.core import params as P
from viscover_ros.experiments import results as R
from viscover_ros.experiments.measures import BY_KEY, PAPER
from viscover_ros.experiments.stats import mean_se, welch
from viscover_ros.experiments.summary import groups, ok_values, PAPER_TABLE_I, table_i_robots

SIGNIFICANCE = 0.05
ROTATION_RATIO = 3.0  # the paper: coordinated robots rotate "three times more" than random
ROTATION_TOLERANCE = 1.0  # "about three times": a ratio within 3 +- 1
SATURATION = 0.9  # a cell observing this share of the most any run saw on its scene saturates
HOLDS, PARTLY, FAILS, UNTESTED = 'holds', 'partly holds', 'does not hold', 'not tested'
GAINS, LOSES, NO_DIFFERENCE = 'gains', 'loses', 'no significant difference'
NOISE = 'the data show no difference (sampling noise)'  # no comparison is significant
LACKING = 'the experiment lacks the strategies to compare'  # why a comparison is untested
NOT_A_RATE = ("the team's battery grows with its size, so a count at a spent battery is not "
              'a rate that could fall')  # why claim 2 is untested under such a measure


def verdict_of(n_ok, n_all):
    """Return the verdict of a claim that holds in ``n_ok`` of its ``n_all`` cells."""
    if n_all == 0:
        return UNTESTED
    return HOLDS if n_ok == n_all else FAILS if n_ok == 0 else PARTLY


def strategy_names(plan):
    """Return the names of the plan's strategies, in its order."""
    return [s['name'] for s in plan['strategies']]


def cell_values(by, scene, n, strategy, variant, metric):
    """Return the finished runs' values of ``metric`` in one cell of ``by`` (summary.groups)."""
    return ok_values(by.get((scene, n, strategy, variant), []), metric)


def by_seed(by, scene, n, strategy, variant, metric=PAPER.key):
    """Return {seed: value of ``metric``} of one cell's finished runs."""
    return {r['seed']: r[metric] for r in by.get((scene, n, strategy, variant), [])
            if r['status'] == R.STATUS_OK}


def plan_param(plan, name):
    """Return the effective value of a parameter for the plan's runs (schema default or the
    experiment's override)."""
    return P.resolve(overrides=plan.get('params') or {})[name]


def _scene_max(rows, scene):
    values = [r['voxels_observed'] for r in rows
              if r['scene'] == scene and r['status'] == R.STATUS_OK]
    return max(values) if values else math.nan


# ------------------------------------------------- 1. coordinated beats the others


@dataclass
class Versus:
    """Coordinated against ``other`` in one cell: the Welch comparison of the claim's measure.

    same_algorithm: one robot against uncoordinated (no comparison; identical: whether their
    runs agree seed by seed); holds: significantly better; overlap: (coordinated, other) mean
    overlap share when it fails against uncoordinated; observed: the smaller of the two mean
    voxels observed when both reach SATURATION of the scene's most (``top`` voxels).
    """

    other: str
    test: object  # stats.Comparison
    same_algorithm: bool = False
    identical: bool = False
    holds: bool = False
    overlap: tuple | None = None
    observed: float | None = None
    top: float = math.nan


@dataclass
class BestCell:
    """One (scene, robots) cell: coordinated's mean and s.e. of the claim's measure, and its
    comparisons with the other strategies."""

    scene: str
    robots: int
    mean: float
    se: float
    versus: list = field(default_factory=list)


@dataclass
class CoordinatedBest:
    """Claim 1's verdict under ``measure`` (a runs.csv column of experiments.measures): the
    cells, how many comparisons hold, the scenes where all do."""

    title: str
    verdict: str
    untested: str = ''
    measure: str = PAPER.key
    others: list = field(default_factory=list)
    cells: list = field(default_factory=list)
    n_ok: int = 0
    n_all: int = 0
    good_scenes: list = field(default_factory=list)


def _versus(by, scene, n, other, variant, a, top, metric):
    """Return coordinated (its values ``a`` of ``metric``) against ``other`` in one cell."""
    b = cell_values(by, scene, n, other, variant, metric)
    c = welch(a, b)
    if other == 'uncoordinated' and n == 1:
        same = (by_seed(by, scene, n, 'coordinated', variant, metric)
                == by_seed(by, scene, n, other, variant, metric))
        return Versus(other, c, same_algorithm=True, identical=same)
    good = c.diff > 0 and c.p < SIGNIFICANCE
    out = Versus(other, c, holds=bool(good), top=top)
    if not good:
        if other == 'uncoordinated':
            ov_a = mean_se(cell_values(by, scene, n, 'coordinated', variant, 'overlap'))[1]
            ov_b = mean_se(cell_values(by, scene, n, other, variant, 'overlap'))[1]
            out.overlap = (ov_a, ov_b)
        obs_a = mean_se(cell_values(by, scene, n, 'coordinated', variant, 'voxels_observed'))[1]
        obs_b = mean_se(cell_values(by, scene, n, other, variant, 'voxels_observed'))[1]
        if top and min(obs_a, obs_b) >= SATURATION * top:
            out.observed = min(obs_a, obs_b)
    return out


def coordinated_best(plan, rows, metric=PAPER.key):
    """The paper: coordinated beats uncoordinated and random in voxels per metre, every map;
    judged by ``metric`` (a key of experiments.measures)."""
    title = (f'Coordinated beats uncoordinated and random in {BY_KEY[metric].what} on every '
             'scene')
    names = strategy_names(plan)
    others = [o for o in ('uncoordinated', 'random') if o in names]
    if 'coordinated' not in names or not others:
        return CoordinatedBest(title, UNTESTED, LACKING, metric)
    v = plan['variants'][0]
    by = groups(rows)
    out = CoordinatedBest(title, UNTESTED, measure=metric, others=others)
    scene_ok = {}
    for s in plan['scenes']:
        sc = s['name']
        top = _scene_max(rows, sc)
        scene_ok[sc] = True
        for n in plan['robots']:
            a = cell_values(by, sc, n, 'coordinated', v, metric)
            _, ma, sa = mean_se(a)
            cell = BestCell(sc, n, ma, sa)
            for o in others:
                versus = _versus(by, sc, n, o, v, a, top, metric)
                cell.versus.append(versus)
                if versus.same_algorithm:
                    continue
                out.n_all += 1
                out.n_ok += versus.holds
                scene_ok[sc] &= versus.holds
            out.cells.append(cell)
    out.verdict = verdict_of(out.n_ok, out.n_all)
    out.good_scenes = [sc for sc, ok in scene_ok.items() if ok]
    return out


# ------------------------------------------------- 2. voxels per metre falls with robots


@dataclass
class FallSeries:
    """One (scene, strategy) series over the team sizes: the mean of the measure for each,
    the regression slope per robot with its 95 % interval and p, and whether it falls at every
    step. steps: (robots, next robots, mean, next mean) of each step."""

    scene: str
    strategy: str
    means: list
    slope: float
    lo: float
    hi: float
    p: float
    falls: bool
    steps: list


@dataclass
class FallsWithRobots:
    """Claim 2's verdict under ``measure``: the series, and in how many it falls at every
    step."""

    title: str
    verdict: str
    untested: str = ''
    measure: str = PAPER.key
    robots: list = field(default_factory=list)
    series: list = field(default_factory=list)
    n_ok: int = 0
    n_all: int = 0


def _fall_series(by, plan, scene, strategy, variant, metric):
    robots = plan['robots']
    means = [mean_se(cell_values(by, scene, n, strategy, variant, metric))[1]
             for n in robots]
    xs, ys = [], []
    for n in robots:
        vals = cell_values(by, scene, n, strategy, variant, metric)
        xs += [n] * len(vals)
        ys += vals
    slope = lo = hi = p = math.nan
    if len(set(xs)) > 1:
        lr = sps.linregress(xs, ys)
        tcrit = sps.t.ppf(0.975, len(xs) - 2)
        slope, p = lr.slope, lr.pvalue
        lo, hi = slope - tcrit * lr.stderr, slope + tcrit * lr.stderr
    steps = [(robots[i], robots[i + 1], means[i], means[i + 1]) for i in range(len(robots) - 1)]
    falls = all(b < a for _, _, a, b in steps)
    return FallSeries(scene, strategy, means, slope, lo, hi, p, falls, steps)


def falls_with_robots(plan, rows, metric=PAPER.key):
    """The paper: voxels per metre decreases as robots are added; judged by ``metric`` (a
    rate of experiments.measures; a count is untested: NOT_A_RATE)."""
    what = BY_KEY[metric].what
    title = f'{what[0].upper() + what[1:]} falls as robots are added'
    if not BY_KEY[metric].rate:
        return FallsWithRobots(title, UNTESTED, NOT_A_RATE, metric)
    if len(plan['robots']) < 2:
        return FallsWithRobots(title, UNTESTED, 'one team size only', metric)
    v = plan['variants'][0]
    by = groups(rows)
    out = FallsWithRobots(title, UNTESTED, measure=metric, robots=plan['robots'])
    for s in plan['scenes']:
        for st in strategy_names(plan):
            series = _fall_series(by, plan, s['name'], st, v, metric)
            out.series.append(series)
            out.n_all += 1
            out.n_ok += series.falls
    out.verdict = verdict_of(out.n_ok, out.n_all)
    return out


# ------------------------------------------------- 3. coverage closest to 0.5 (Table I)


@dataclass
class ClosestScene:
    """One scene of Table I: each strategy's mean deviation and mean coverage, the closest
    strategy, the Welch test of coordinated against the closest other one, whether that test
    is significant, and whether coordinated is the closest (``holds``)."""

    scene: str
    means: dict
    coverage: dict
    best: str
    test: object  # stats.Comparison
    holds: bool
    significant: bool = False


@dataclass
class CoverageClosest:
    """Claim 3's verdict. n_ok: scenes where coordinated is the closest; n_significant: scenes
    whose comparison is significant, n_closer: those where coordinated is the closest;
    paper_best: the closest strategy of each map of the paper's own Table I, paper_ok: the maps
    where it is coordinated."""

    title: str
    verdict: str
    untested: str = ''
    names: list = field(default_factory=list)
    scenes: list = field(default_factory=list)
    n_ok: int = 0
    n_significant: int = 0
    n_closer: int = 0
    paper_best: dict = field(default_factory=dict)
    paper_ok: list = field(default_factory=list)


def coverage_closest(plan, rows):
    """The paper (Table I): the coordinated average coverage is the closest to 0.5."""
    n = table_i_robots(plan)
    title = f"The coordinated strategy's average coverage is the closest to 0.5 ({n} robots)"
    names = [o for o in ('coordinated', 'uncoordinated', 'random') if o in strategy_names(plan)]
    if 'coordinated' not in names or len(names) < 2:
        return CoverageClosest(title, UNTESTED, LACKING)
    v = plan['variants'][0]
    by = groups(rows)
    out = CoverageClosest(title, UNTESTED, names=names)
    for s in plan['scenes']:
        sc = s['name']
        dev = {o: cell_values(by, sc, n, o, v, 'coverage_deviation') for o in names}
        cov = {o: mean_se(cell_values(by, sc, n, o, v, 'mean_coverage'))[1] for o in names}
        means = {o: mean_se(dev[o])[1] for o in names}
        best = min(names, key=lambda o: (means[o] if math.isfinite(means[o]) else math.inf))
        rival = min((o for o in names if o != 'coordinated'), key=lambda o: means[o])
        c = welch(dev['coordinated'], dev[rival])
        ok = best == 'coordinated'
        significant = bool(c.p < SIGNIFICANCE)
        out.n_ok += ok
        out.n_significant += significant
        out.n_closer += ok and significant
        out.scenes.append(ClosestScene(sc, means, cov, best, c, ok, significant))
    out.paper_best = {m: min(v_, key=v_.get) for m, v_ in PAPER_TABLE_I.items()}
    out.paper_ok = [m for m, b in out.paper_best.items() if b == 'coordinated']
    out.verdict = table_i_verdict(out.n_closer, out.n_significant, len(plan['scenes']))
    return out


def table_i_verdict(n_closer, n_significant, n_scenes):
    """Return Table I's verdict: NOISE when no scene's comparison is significant (whichever
    strategy happens to be closest), else as verdict_of the scenes where coordinated is
    significantly the closest, of all."""
    if n_scenes and n_significant == 0:
        return NOISE
    return verdict_of(n_closer, n_scenes)


# ------------------------------------------------- 4. three times more rotations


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


@dataclass
class RotationCell:
    """One (scene, robots) cell: coordinated's mean rotations and turns in place, and for each
    random strategy its mean rotations, the ratio, and its mean turns in place."""

    scene: str
    robots: int
    coordinated: float
    in_place: float
    randoms: list  # (mean rotations, ratio, mean turns in place) per random strategy


@dataclass
class Rotations:
    """Claim 4's verdict. ratios: {definition key: [pooled ratio against each random]};
    within: cells whose ratio against random is within the tolerance, of ``cells_compared``;
    readings: the definitions within it; moves_ratio: coordinated's moves over random's."""

    title: str
    verdict: str
    untested: str = ''
    randoms: list = field(default_factory=list)
    cells: list = field(default_factory=list)
    ratios: dict = field(default_factory=dict)
    pooled: float = math.nan
    within: int = 0
    cells_compared: int = 0
    readings: list = field(default_factory=list)
    moves_ratio: float = math.nan
    turn_energy: float = math.nan


def _rotation_cells(plan, ok_rows, randoms):
    """Return the RotationCell of every (scene, robots) and the ratios against random."""
    cells, ratios = [], []
    for sc in plan['scenes']:
        for n in plan['robots']:
            c = mean_se([r['rotations'] for r in ok_rows('coordinated', sc['name'], n)])[1]
            ip = mean_se([r['rotations_in_place'] for r in ok_rows(
                'coordinated', sc['name'], n)])[1]
            per = []
            for rnd in randoms:
                m = mean_se([r['rotations'] for r in ok_rows(rnd, sc['name'], n)])[1]
                ratio = c / m if m else math.nan
                if rnd == 'random':
                    ratios.append(ratio)
                per.append((m, ratio, mean_se([r['rotations_in_place'] for r in ok_rows(
                    rnd, sc['name'], n)])[1]))
            cells.append(RotationCell(sc['name'], n, c, ip, per))
    return cells, ratios


def rotations(plan, rows):
    """The paper: coordinated robots perform about three times more rotations than random."""
    title = 'Coordinated robots rotate about three times more than random ones'
    names = strategy_names(plan)
    if 'coordinated' not in names or 'random' not in names:
        return Rotations(title, UNTESTED, LACKING)
    v = plan['variants'][0]
    randoms = [r for r in ('random', 'random_heading') if r in names]

    cells_of_plan = {(sc['name'], n) for sc in plan['scenes'] for n in plan['robots']}

    def ok_rows(st, scene=None, n=None):
        return [r for r in rows if r['strategy'] == st and r['variant'] == v
                and r['status'] == R.STATUS_OK and (r['scene'], r['robots']) in cells_of_plan
                and (scene is None or r['scene'] == scene) and (n is None or r['robots'] == n)]

    out = Rotations(title, UNTESTED, randoms=randoms)
    out.cells, ratios = _rotation_cells(plan, ok_rows, randoms)
    for key, _ in ROTATION_DEFINITIONS:
        out.ratios[key] = [_pooled_ratio(ok_rows('coordinated'), ok_rows(rnd), key)
                           for rnd in randoms]
    out.pooled = out.ratios['rotations'][0]
    ok = abs(out.pooled - ROTATION_RATIO) <= ROTATION_TOLERANCE
    out.within = sum(1 for x in ratios if abs(x - ROTATION_RATIO) <= ROTATION_TOLERANCE)
    out.cells_compared = len(ratios)
    out.readings = [k for k, _ in ROTATION_DEFINITIONS
                    if abs(out.ratios[k][0] - ROTATION_RATIO) <= ROTATION_TOLERANCE]
    c_rows, r_rows = ok_rows('coordinated'), ok_rows('random')
    out.moves_ratio = (np.mean([r['moves'] for r in c_rows])
                       / np.mean([r['moves'] for r in r_rows]) if c_rows and r_rows
                       else math.nan)
    out.turn_energy = plan_param(plan, 'turn_energy')
    out.verdict = HOLDS if ok else FAILS
    return out
