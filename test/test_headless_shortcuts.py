"""The headless episode's exact shortcuts give the previous paths' results bit for bit.

Each shortcut (viscover_ros.bench.previous) is checked on its own, then whole episodes are
run with the previous paths and with today's, for several strategies, and every row and
metric compared exactly: a last-bit difference in a reward or a particle weight changes a
printed digit, and sooner or later a decision.
"""

import numpy as np
import pytest
from scipy import fft as sfft

from viscover_ros.bench.previous import plain_correct, previous_paths, whole_inverse_rows
from viscover_ros.core import params as P
from viscover_ros.core.reward import _irfft2_rows
from viscover_ros.sim.episode import run_episode, start_poses
from viscover_ros.sim.localisation import Localiser, LocaliserConfig
from viscover_ros.sim.odometry import OdometryNoise

MAX_TRAVEL = 25.0  # [m] a short battery: a few dozen decisions per robot


@pytest.mark.parametrize('shape', [(81, 81), (80, 81), (64, 64), (45, 128), (125, 6), (5, 7)])
def test_rows_of_the_inverse_are_those_of_the_whole_inverse(shape, rng):
    spec = (rng.normal(size=(4, shape[0], shape[1] // 2 + 1))
            + 1j * rng.normal(size=(4, shape[0], shape[1] // 2 + 1)))
    rows = rng.integers(0, shape[0], size=min(shape[0], 21))
    got = _irfft2_rows(spec, shape, rows)
    assert got.shape == (4, len(rows), shape[1])
    assert np.array_equal(got, whole_inverse_rows(spec, shape, rows))
    # and the previous path is the plain 2D inverse (the reference is not the code under test)
    assert np.array_equal(whole_inverse_rows(spec, shape, rows),
                          sfft.irfft2(spec, s=shape, axes=(1, 2))[:, rows])


def test_the_looked_up_likelihood_weighs_as_the_computed_one(piazza, defaults, rng):
    start = start_poses(piazza, 1, defaults['start_area_radius'], 0)[0]
    loc = Localiser('amcl', start, piazza.occupancy, None, OdometryNoise.from_params(defaults),
                    LocaliserConfig.from_params(defaults), np.random.default_rng(5))
    pf = loc.filter
    pf.particles[:, :2] += rng.normal(0.0, 2.0, (len(pf.particles), 2))  # some far off the map
    pf.particles[:5, :2] += 1e3
    ranges = loc.laser.scan(start, rng)
    ranges[::7] = np.inf  # beams with no return are skipped
    assert np.isfinite(ranges).sum() > 10
    before = (pf.weights.copy(), pf.w_slow, pf.w_fast)
    plain_correct(pf, ranges)
    want = (pf.weights.copy(), pf.w_slow, pf.w_fast)
    pf.weights, pf.w_slow, pf.w_fast = before[0].copy(), before[1], before[2]
    pf.correct(ranges)
    assert np.array_equal(pf.weights, want[0])
    assert (pf.w_slow, pf.w_fast) == want[1:]
    assert not np.allclose(want[0], want[0][0])  # the scan told the particles apart


def episode_rows(result):
    return repr((result.metrics, result.observations, result.trajectory, result.curve,
                 result.decisions, result.moves))


@pytest.mark.parametrize('strategy,robots,extra', [
    ('coordinated', 3, {}),
    ('uncoordinated', 2, {}),
    ('coordinated_plus', 3, {}),
    ('random', 2, {}),
    # a robot that weighs the whole map twice on one gain (local utilities all negative):
    # the second time is a repeat
    ('coordinated_plus', 2, {'negative_utility': 'reward', 'max_travel': 40.0, 'seed': 0}),
])
def test_an_episode_is_the_same_with_the_previous_paths(piazza, strategy, robots, extra):
    params = P.resolve(overrides={'robots': robots, 'strategy': strategy, 'seed': 2,
                                  'max_travel': MAX_TRAVEL, **extra})  # extra overrides
    with previous_paths():
        before = run_episode(piazza, params)
    now = run_episode(piazza, params)
    assert len(now.decisions) >= 4 * robots
    assert episode_rows(now) == episode_rows(before)
    stats = now.controller.planner.fields.stats
    if strategy != 'random':
        assert stats['window'] > 0
    if extra:
        assert stats['repeat'] > 0
        assert before.controller.planner.fields.stats['repeat'] == 0
