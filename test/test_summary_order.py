"""summary.csv and summary.md do not depend on the order of runs.csv's rows (a sweep resumed
after a kill appends its rows in another order than an uninterrupted one)."""

import json
import math

import numpy as np
import pytest

from viscover_ros.experiments import results as R
from viscover_ros.experiments.plan import PLAN_FILE, PLAN_KEYS
from viscover_ros.experiments.stats import mean_se
from viscover_ros.experiments.summary import SUMMARY_CSV, SUMMARY_MD, write_summary

SEEDS = list(range(10))
STRATEGIES = ('coordinated', 'random')


def _rows(rng):
    """Return typed runs.csv rows of 2 strategies x 2 team sizes x 10 seeds, one failed, their
    floats of every magnitude (where a pairwise sum rounds differently in another order)."""
    rows = []
    for robots in (1, 2):
        for strategy in STRATEGIES:
            for seed in SEEDS:
                row = dict.fromkeys(R.RUN_COLUMNS)
                row.update(scene='piazza', robots=robots, strategy=strategy, variant='default',
                           seed=seed, params_hash='h', status=R.STATUS_OK, error='')
                for c in R.METRIC_COLUMNS + ('overlap', 'wall_s'):
                    if c in R.INT_COLUMNS:
                        row[c] = int(rng.integers(0, 1000))
                    elif c not in R.STR_COLUMNS:
                        row[c] = float(rng.random() * 10.0 ** rng.integers(-3, 4))
                rows.append(row)
    rows[5].update(status='error', error='boom')
    return rows


def _folder(path, rows):
    path.mkdir()
    plan = {'name': 'order', 'seeds': SEEDS, 'robots': [1, 2], 'variants': ['default'],
            'scenes': [{'name': 'piazza'}], 'strategies': [{'name': s} for s in STRATEGIES],
            'keys': [list(R.row_key(r)) for r in rows]}
    plan = {**dict.fromkeys(PLAN_KEYS), **plan}
    (path / PLAN_FILE).write_text(json.dumps(plan))
    (path / R.RUNS_FILE).write_text(','.join(R.RUN_COLUMNS) + '\n'
                                    + R.lines_text(R.RUN_COLUMNS, rows))
    write_summary(path)
    return (path / SUMMARY_CSV).read_bytes(), (path / SUMMARY_MD).read_bytes()


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_shuffled_rows_give_byte_identical_summaries(tmp_path, seed):
    rng = np.random.default_rng(seed)
    rows = _rows(rng)
    first = _folder(tmp_path / 'in_order', rows)
    for k in range(5):
        shuffled = [rows[i] for i in rng.permutation(len(rows))]
        assert _folder(tmp_path / f'shuffled_{k}', shuffled) == first
    assert b'boom' in first[1]


def test_mean_se_is_order_free_and_exactly_rounded():
    values = [1e16, 1.0, -1e16, 3.0, 0.1, 0.2, 0.3] * 3
    n, mean, se = mean_se(values)
    assert n == 21 and mean == math.fsum(values) / 21
    rng = np.random.default_rng(7)
    for _ in range(20):
        assert mean_se([values[i] for i in rng.permutation(len(values))]) == (n, mean, se)
    # a plain running sum of the same values depends on their order (what made summary.csv
    # differ in its last digit after a resume)
    sums = {sum(values[i] for i in rng.permutation(len(values))) for _ in range(50)}
    assert len(sums) > 1


def test_mean_se_values():
    assert mean_se([2.0, 4.0, None, math.nan, 6.0]) == (3, 4.0, 2.0 / math.sqrt(3))
    assert mean_se([5.0])[:2] == (1, 5.0) and math.isnan(mean_se([5.0])[2])
    assert mean_se([])[0] == 0
