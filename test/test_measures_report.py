"""The report under every measure, on crafted runs.csv rows with hand-computed answers: each
count per metre driven, at a spent battery and per metre of battery; Table I stated as what it
is; each scene's best alpha with its interval; bumps per robot and wedged robots; results
files of an earlier version read."""

import math

import numpy as np
import pytest

from viscover_ros.experiments import claims as C
from viscover_ros.experiments import further_claims as F
from viscover_ros.experiments import report as REP
from viscover_ros.experiments import report_measures as M
from viscover_ros.experiments import results as R
from viscover_ros.experiments.measures import MEASURES, PAPER
from viscover_ros.experiments.report_alpha import alpha_best_lines
from viscover_ros.experiments.report_sections import robustness_lines
from viscover_ros.experiments.stats import bootstrap_argmax
from viscover_ros.experiments.summary import SUMMARY_COLUMNS, SUMMARY_METRICS
from viscover_ros.util.errors import ViscoverError

SEEDS = list(range(5))
SPREAD = (-0.02, -0.01, 0.0, 0.01, 0.02)  # relative offsets of the 5 seeds: the mean is exact


def plan_of(strategies, robots=(2,), scenes=('s1',), sweep=None):
    variants = [f'alpha={a:g}' for a in sweep] if sweep else ['']
    return {'name': 'crafted', 'file': 'crafted.yaml', 'robots': list(robots), 'seeds': SEEDS,
            'variants': variants, 'sweep': {'alpha': list(sweep)} if sweep else {},
            'params': {}, 'scenes': [{'name': n} for n in scenes],
            'strategies': [{'name': s, 'strategy': s, 'params': {}} for s in strategies]}


def row(scene, robots, strategy, seed, variant='', **values):
    """Return a runs.csv row: every column None but the key, status and ``values``."""
    out = dict.fromkeys(R.RUN_COLUMNS)
    out.update(scene=scene, robots=robots, strategy=strategy, variant=variant, seed=seed,
               params_hash='h', status=R.STATUS_OK, error='')
    out.update(values)
    return out


def cell(scene, robots, strategy, variant='', **means):
    """Return the 5 seeds' rows of one cell, each measure ``means[key] * (1 + SPREAD[seed])``."""
    return [row(scene, robots, strategy, s, variant,
                **{k: v * (1 + SPREAD[s]) for k, v in means.items()}) for s in SEEDS]


def measures(observed, per_metre, per_energy):
    """Return every measure of MEASURES from the observed count's three figures (full voxels a
    fifth of them, voxels above the terrain nine tenths)."""
    out = {}
    for share, keys in ((1.0, ('voxels_observed', 'voxels_per_metre', 'voxels_per_energy')),
                        (0.2, ('voxels_full', 'full_voxels_per_metre', 'full_voxels_per_energy')),
                        (0.9, ('voxels_above_terrain', 'terrain_voxels_per_metre',
                               'terrain_voxels_per_energy'))):
        for key, value in zip(keys, (observed, per_metre, per_energy)):
            out[key] = share * value
    return out


def test_every_measure_is_a_runs_and_a_summary_column():
    assert [m.key for m in MEASURES][:1] == ['voxels_per_metre'] and PAPER is MEASURES[0]
    assert len({m.key for m in MEASURES}) == 9
    for m in MEASURES:
        assert m.key in R.METRIC_COLUMNS and m.key in SUMMARY_METRICS, m.key
        assert f'{m.key}_mean' in SUMMARY_COLUMNS and f'{m.key}_se' in SUMMARY_COLUMNS
    for key in ('bumps_max', 'robots_wedged'):
        assert key in R.METRIC_COLUMNS and key in R.INT_COLUMNS


# ------------------------------------------------------------------ the gain in every measure


def gain_rows():
    """coordinated_plus sees 10 % more at a spent battery but drives 25 % more: per metre
    driven it is 12 % lower (1.1 / 1.25 = 0.88); per metre of battery 10 % higher."""
    rows = []
    for n in (1, 2):
        rows += cell('s1', n, 'coordinated', **measures(1000.0, 100.0, 50.0))
        plus = measures(1100.0, 88.0, 55.0) if n == 2 else measures(1000.0, 100.0, 50.0)
        rows += cell('s1', n, 'coordinated_plus', **plus)
    return rows


def test_the_gain_is_judged_in_every_measure():
    plan, rows = plan_of(['coordinated', 'coordinated_plus'], robots=(1, 2)), gain_rows()
    measured = M.evaluate(plan, rows)
    verdicts = {m.key: v for m, v in zip(MEASURES, measured['gain'])}
    for m in MEASURES:
        v = verdicts[m.key]
        truth = -0.12 if m.key.endswith('per_metre') else 0.10
        est, lo, hi = v.estimates['multi']
        assert est == pytest.approx(truth, abs=1e-12), m.key  # mean(a) / mean(b) - 1
        assert lo < est < hi
        assert v.verdict == (C.LOSES if truth < 0 else C.GAINS), m.key
        assert v.estimates['single'][0] == pytest.approx(0.0, abs=1e-12)  # one robot: equal
        assert (v.positive, v.negative) == ((0, 1) if truth < 0 else (1, 0))
        assert v.measure == m.key and m.what in v.title
    lines = '\n'.join(M.gain_lines(measured['gain']))
    assert '| voxels observed per metre driven' + M.PREVIOUS + ' | **loses** | -12.0 %' in lines
    assert '| full voxels at a spent battery | **gains** | +10.0 %' in lines


def test_claim_one_under_every_measure_and_two_untested_on_counts():
    plan = plan_of(['coordinated', 'uncoordinated', 'random'], robots=(2, 4))
    rows = []
    for n in (2, 4):
        # coordinated sees more at a spent battery, but drives more: fewer voxels per metre
        rows += cell('s1', n, 'coordinated', **measures(1200.0 * n, 80.0 / n, 60.0 / n))
        rows += cell('s1', n, 'uncoordinated', **measures(1000.0 * n, 100.0 / n, 50.0 / n))
        rows += cell('s1', n, 'random', **measures(900.0 * n, 90.0 / n, 40.0 / n))
    measured = M.evaluate(plan, rows)
    for m, best, falls in zip(MEASURES, measured['best'], measured['falls']):
        per_metre = m.key.endswith('per_metre')
        assert best.verdict == (C.FAILS if per_metre else C.HOLDS), m.key
        assert (best.n_ok, best.n_all) == ((0, 4) if per_metre else (4, 4))
        if m.rate:
            assert falls.verdict == C.HOLDS and falls.n_ok == falls.n_all == 3
        else:
            assert falls.verdict == C.UNTESTED and falls.untested == C.NOT_A_RATE
    text = '\n'.join(M.best_lines(measured['best']))
    # vs uncoordinated: 1200 / 1000 - 1 at a spent battery, 80 / 100 - 1 per metre driven
    assert '| voxels observed at a spent battery | **holds** | 4 of 4 | s1 | +20.0 % |' in text
    assert '| +20.0 % | +33.3 % |' in text  # and 1200 / 900 - 1 against random
    assert '**does not hold** | 0 of 4 | none | -20.0 % | -11.1 % |' in text
    table = M.verdict_lines(measured)
    assert len(table) == 2 + len(MEASURES)
    assert table[2].startswith('| voxels observed per metre driven' + M.PREVIOUS)
    assert table[3] == ('| voxels observed at a spent battery | **holds** | **not tested** | '
                        '**not tested** |')


# ------------------------------------------------------------------ Table I stated as it is


def table_i_rows(coordinated, others):
    """Return rows of one scene per value list: coverage deviations of each seed."""
    rows = []
    for st, devs in (('coordinated', coordinated), *others.items()):
        for seed, dev in enumerate(devs):
            rows.append(row('s1', 2, st, seed, coverage_deviation=dev, mean_coverage=0.5 + dev))
    return rows


NOISY = [0.010, 0.020, 0.030, 0.015, 0.025]  # mean 0.02, spread 0.008
CLOSE = [0.010, 0.011, 0.012, 0.011, 0.011]
FAR = [0.030, 0.031, 0.032, 0.031, 0.031]


@pytest.mark.parametrize('coordinated, other, verdict', [
    (NOISY, [x + 0.002 for x in NOISY], C.NOISE),  # coordinated closest, within noise
    ([x + 0.002 for x in NOISY], NOISY, C.NOISE),  # the other closest, within noise
    (CLOSE, FAR, C.HOLDS),
    (FAR, CLOSE, C.FAILS),
])
def test_table_i_is_noise_when_no_comparison_is_significant(coordinated, other, verdict):
    plan = plan_of(['coordinated', 'uncoordinated'])
    rows = table_i_rows(coordinated, {'uncoordinated': other})
    v = C.coverage_closest(plan, rows)
    assert v.verdict == verdict
    claim = REP.claim_coverage_closest(plan, rows)
    if verdict == C.NOISE:
        assert 'the data show no difference' in claim.summary
        assert 'partly' not in claim.summary and 'partly' not in v.verdict
    else:
        assert 'significantly the closest to 0.5 on ' + str(int(verdict == C.HOLDS)) \
            in claim.summary


@pytest.mark.parametrize('closer, significant, scenes, verdict', [
    (0, 0, 3, C.NOISE),
    (0, 0, 0, C.UNTESTED),
    (1, 1, 3, C.PARTLY),  # significantly closest on one scene, noise on two
    (0, 2, 3, C.FAILS),  # another significantly closer on two, noise on one
    (3, 3, 3, C.HOLDS),
])
def test_the_table_i_verdict_rule(closer, significant, scenes, verdict):
    assert C.table_i_verdict(closer, significant, scenes) == verdict


def test_table_i_on_three_scenes_of_noise_does_not_partly_hold():
    """The issue's case: coordinated closest on 1 of 3 scenes, every p >= .33."""
    plan = plan_of(['coordinated', 'uncoordinated'], scenes=('a', 'b', 'c'))
    rows = []
    for scene, shift in (('a', -0.002), ('b', 0.002), ('c', 0.003)):
        for r in table_i_rows(NOISY, {'uncoordinated': [x - shift for x in NOISY]}):
            rows.append(dict(r, scene=scene))
    v = C.coverage_closest(plan, rows)
    assert v.n_ok == 1 and v.n_significant == 0
    assert min(s.test.p for s in v.scenes) >= 0.33
    assert v.verdict == C.NOISE


# ------------------------------------------------------------------ the best alpha per scene


@pytest.mark.parametrize('groups, expected', [
    # one group, option 1 best without spread: certain
    ([[[1.0, 1.0], [3.0, 3.0], [2.0, 2.0]]], (1, 1, 1, 1.0)),
    # two groups: normalised [1/2, 1, 2/3] and [1, 0.9, 0]: averages [0.75, 0.95, 1/3]
    ([[[1.0], [2.0], [4 / 3]], [[10.0], [9.0], [0.0]]], (1, 1, 1, 1.0)),
    # an option missing in a group is averaged over the groups where it has values:
    # normalised [1/2, -, 1] and [1, 1/2, -] give [3/4, 1/2, 1]
    ([[[1.0], [], [2.0]], [[2.0], [1.0], []]], (2, 2, 2, 1.0)),
    ([[[], []]], (-1, -1, -1, math.nan)),
])
def test_bootstrap_argmax_by_hand(groups, expected):
    got = bootstrap_argmax(groups, np.random.default_rng(0), n_boot=200)
    assert got[:3] == expected[:3]
    assert got[3] == expected[3] or (math.isnan(got[3]) and math.isnan(expected[3]))


def test_bootstrap_argmax_spans_options_within_noise():
    rng = np.random.default_rng(1)
    a = [10.0, 11.0, 12.0, 9.0, 13.0]  # mean 11
    b = [10.5, 11.5, 12.5, 9.5, 12.5]  # mean 11.3: the best, but within noise of a
    c = [1.0, 1.1, 0.9, 1.0, 1.0]
    best, lo, hi, share = bootstrap_argmax([[a, b, c]], rng, n_boot=2000)
    assert (best, lo, hi) == (1, 0, 1)
    assert 0.5 < share < 0.95


def alpha_rows():
    """Two scenes whose best alpha differs: the small one's is 5 (of 2, 5, 15, 50), clearly;
    the large one's 50, with 15 within 1 %; 15 is second on both."""
    rows = []
    for scene, per_alpha in (('small', {2.0: 80, 5.0: 100, 15.0: 90, 50.0: 60}),
                             ('large', {2.0: 40, 5.0: 60, 15.0: 99, 50.0: 100})):
        for n in (1, 2):
            for a, value in per_alpha.items():
                rows += cell(scene, n, 'coordinated', f'alpha={a:g}', moves=10.0 * n,
                             **measures(value * 100.0, value, value / 2))
    return rows


def test_each_scene_has_its_best_alpha_with_an_interval():
    plan = plan_of(['coordinated'], robots=(1, 2), scenes=('small', 'large'),
                   sweep=(2.0, 5.0, 15.0, 50.0))
    v = F.alpha(plan, alpha_rows())
    assert len(v.metrics) == len(MEASURES)
    for m in v.metrics:
        scenes = {s.scene: s for s in m.scenes}
        assert (scenes['small'].best, scenes['large'].best) == (5.0, 50.0)
        # seeds within 2 % against a gap of 10 %: the bootstrap never picks another; against
        # a gap of 1 % it picks 15 or 50
        assert (scenes['small'].lo, scenes['small'].hi, scenes['small'].share) == (5.0, 5.0, 1.0)
        assert (scenes['large'].lo, scenes['large'].hi) == (15.0, 50.0)
        assert 0.5 < scenes['large'].share < 1.0
        # averaged over the scenes: 15 reaches (0.9 + 0.99) / 2 of the best, 5 and 50 0.8
        assert m.best == 15.0 and m.share15 == pytest.approx(0.945)
        tied = {(c.scene, c.robots): c.tied for c in m.cells}
        assert tied[('large', 1)] == [15.0, 50.0]  # 99 vs 100: within noise (Welch p 0.35)
        assert tied[('small', 1)] == [5.0]
    assert v.verdict == C.HOLDS
    lines = '\n'.join(alpha_best_lines(v))
    assert '| voxels observed at a spent battery | 5 [5, 5] (100 %) | 50 [15, 50] (' in lines
    assert M.alpha_verdict(v.metrics[0]) == C.HOLDS


# ------------------------------------------------------------------ bumps and wedged robots


def test_bumps_per_robot_and_runs_with_a_wedged_robot():
    plan = plan_of(['coordinated', 'random'])
    rows = [row('s1', 2, 'coordinated', 0, bumps=4, bumps_max=3, robots_wedged=0, stuck=0),
            row('s1', 2, 'coordinated', 1, bumps=30, bumps_max=28, robots_wedged=1, stuck=5),
            row('s1', 4, 'random', 0, bumps=None, bumps_max=None, robots_wedged=None, stuck=0)]
    lines = robustness_lines(plan, rows)
    coord = [c.strip() for c in lines[2].strip('|').split('|')]
    # bumps per robot: (4 / 2 + 30 / 2) / 2 = 8.5; most of one robot 28; 1 of 2 runs wedged
    assert coord == ['coordinated', '2', '0', '8.50', '28', '1 of 2', '5', '1']
    rand = [c.strip() for c in lines[3].strip('|').split('|')]
    assert rand[3:6] == ['n/a', 'unknown', 'unknown']
    assert 'at least 10 times, on more than 10 % of its moves' in '\n'.join(lines)


# ------------------------------------------------------------------ results of an earlier version


def test_a_runs_file_of_an_earlier_version_is_read_with_the_new_columns_none(tmp_path):
    old = [c for c in R.RUN_COLUMNS if c not in ('terrain_voxels_per_metre', 'bumps_max',
                                                 'robots_wedged')]
    path = tmp_path / 'runs.csv'
    values = dict.fromkeys(old, '')
    values.update(scene='s1', robots='2', strategy='coordinated', variant='', seed='3',
                  params_hash='h', status='ok', voxels_per_metre='12.5', bumps='7')
    path.write_text(','.join(old) + '\n' + ','.join(values[c] for c in old) + '\n')
    (r,) = R.read_rows(path)
    assert set(r) == set(R.RUN_COLUMNS)
    assert (r['seed'], r['voxels_per_metre'], r['bumps']) == (3, 12.5, 7)
    assert r['terrain_voxels_per_metre'] is None and r['robots_wedged'] is None
    path.write_text(','.join(old + ['surprise']) + '\n')
    with pytest.raises(ViscoverError, match='unexpected header'):
        R.read_rows(path)
    path.write_text(','.join(c for c in old if c != 'status') + '\n')
    with pytest.raises(ViscoverError, match='unexpected header'):
        R.read_rows(path)
