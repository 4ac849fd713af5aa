"""Stage's world: the body moves as commanded, the odometry reading carries the error.

sim/motion.py's odom_error_model 'stage' (the default) against 'executed' (the model before),
and odom_alpha_reading's three readings of the alphas: the spread of the reading's error is the
one each reading says (a statistical test over many draws and over many control steps), a turn
in place moves the body nowhere, an open-loop body arrives exactly, and with the noise off both
error models are the same exact motion.
"""

import math

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.controller import generator, STREAM_LOCALISATION, STREAM_NOISE
from viscover_ros.core.costs import wrap
from viscover_ros.core.navigation import Navigator
from viscover_ros.sim.episode import run_episode
from viscover_ros.sim.motion import Body
from viscover_ros.sim.odometry import OdometryNoise

NOISE_OFF = {'odom_alpha1': 0.0, 'odom_alpha2': 0.0, 'odom_alpha3': 0.0, 'odom_alpha4': 0.0}
START = np.array([0.5, 0.5, 0.3])  # a free cell of the piazza, off a principal heading
STREET = np.array([-8.5, -36.5, 0.0])  # the piazza's south street: 12 free cells east of it


def expected_sd(reading, a, rot1, trans, rot2):
    """The standard deviations (3,) of (rot1, trans, rot2) by hand, from the reading's text."""
    a1, a2, a3, a4 = a
    r1, t, r2 = abs(rot1), abs(trans), abs(rot2)
    if reading == 'sd':
        return np.array([a1 * r1 + a2 * t, a3 * t + a4 * (r1 + r2), a1 * r2 + a2 * t])
    var = np.array([a1 * r1**2 + a2 * t**2, a3 * t**2 + a4 * (r1**2 + r2**2),
                    a1 * r2**2 + a2 * t**2])
    return var if reading == 'ros1_diff' else np.sqrt(var)


@pytest.mark.parametrize('reading', ['variance', 'sd', 'ros1_diff'])
@pytest.mark.parametrize('motion', [(0.5, 0.4, 0.2), (-0.3, 0.0, 0.0), (0.0, 0.5, 0.0)])
def test_the_reading_error_has_the_spread_the_alphas_give(reading, motion):
    a = (0.2, 0.1, 0.3, 0.15)
    noise = OdometryNoise(*a, reading=reading)
    n = 40_000
    rng = np.random.default_rng(11)
    draws = np.array([noise.sample(*motion, rng) for _ in range(n)])
    want = expected_sd(reading, a, *motion)
    for k in range(3):
        if want[k] == 0:
            assert np.all(draws[:, k] == motion[k])
            continue
        if k == 1 and motion[1] > 0 and want[1] > 0.2 * motion[1]:
            continue  # a translation never changes sign: a wide spread is cut at 0
        err = draws[:, k] - motion[k]
        # the sample variance of n normal draws has a relative sd of sqrt(2 / n) (0.7 %)
        assert np.var(err) == pytest.approx(want[k] ** 2, rel=6 * math.sqrt(2 / n))
        assert abs(np.mean(err)) < 6 * want[k] / math.sqrt(n)


def test_the_readings_agree_on_unit_motions_and_differ_elsewhere():
    a = (0.2,) * 4
    for reading in ('variance', 'sd', 'ros1_diff'):
        sds = OdometryNoise(*a, reading=reading).sds(1.0, 0.0, 0.0)
        assert sds[0] == pytest.approx({'variance': math.sqrt(0.2)}.get(reading, 0.2))
    small = [OdometryNoise(*a, reading=r).sds(0.0, 0.5, 0.0)[1] for r in ('variance', 'sd',
                                                                           'ros1_diff')]
    assert small == pytest.approx([math.sqrt(0.2) * 0.5, 0.2 * 0.5, 0.2 * 0.25])


def _body(piazza, seed, **over):
    params = P.resolve(overrides={'localisation': 'exact', **over})
    nav = Navigator(piazza.occupancy)
    return Body(nav, piazza.occupancy, params, generator(seed, STREAM_NOISE),
                generator(seed, STREAM_LOCALISATION), START)


@pytest.mark.parametrize('seed', range(6))
def test_a_turn_in_place_turns_the_robot_and_moves_it_nowhere(piazza, seed):
    body = _body(piazza, seed)
    here = np.array([START[:2], START[:2]])
    goal_yaw = float(wrap(START[2] + (seed + 1) * math.pi / 4))
    res = body.move(here, goal_yaw, battery=50.0)
    assert res.distance == 0.0 and res.turning > 0.5
    assert np.all(res.poses[:, :2] == START[:2])  # exactly: the body never slid
    assert abs(float(wrap(res.final[2] - goal_yaw))) <= P.defaults()['yaw_goal_tolerance']
    # the odometer may report a slip nonetheless: the reading carries the error
    assert np.any(res.odometry[:, 1] != 0.0)


def test_under_the_executed_model_a_turn_in_place_slides_the_robot(piazza):
    moved = []
    for seed in range(6):
        body = _body(piazza, seed, odom_error_model='executed', odom_alpha_reading='sd')
        here = np.array([START[:2], START[:2]])
        res = body.move(here, float(wrap(START[2] + (seed + 1) * math.pi / 4)), battery=50.0)
        moved.append(res.distance)
    assert min(moved) > 0.0  # every turn slid the body, and the follower drove back


def test_the_odometry_drifts_by_the_reading_over_many_control_steps(piazza):
    """Straight 0.5 m control steps along an open street: the body moves exactly 0.5 m each
    (Stage), the odometer reads 0.5 m plus an error of sd sqrt(alpha3) x 0.5 (variance
    reading), independent from step to step."""
    errors = []
    for seed in range(60):
        body = _body(piazza, seed, odom_alpha1=0.0, odom_alpha2=0.0, odom_alpha4=0.0)
        start = STREET.copy()
        body.pose = start.copy()
        body.localiser.relocate(start)
        route = np.array([start[:2], start[:2] + [6.0, 0.0]])
        res = body.move(route, 0.0, battery=50.0)
        assert res.reached and res.poses[-1, 0] == pytest.approx(STREET[0] + 6.0)
        steps = np.diff(res.poses[:, 0])
        full = np.isclose(steps, 0.5)
        errors += list(res.odometry[full, 1] - 0.5)
    errors = np.array(errors)
    assert len(errors) > 500
    want = (math.sqrt(0.2) * 0.5) ** 2
    assert np.var(errors) == pytest.approx(want, rel=6 * math.sqrt(2 / len(errors)))


def test_an_open_loop_body_under_stage_arrives_exactly(piazza):
    body = _body(piazza, 3, localisation='open_loop')
    body.pose = STREET.copy()
    route = np.array([STREET[:2], STREET[:2] + [4.0, 0.0], STREET[:2] + [4.0, 3.0]])
    res = body.move(route, math.pi / 2, battery=50.0)
    assert res.reached
    assert res.final == pytest.approx([STREET[0] + 4.0, STREET[1] + 3.0, math.pi / 2],
                                      abs=1e-12)
    assert np.any(res.odometry[:, 1] != np.abs(np.diff(res.travelled)))  # the reading erred


def test_with_the_noise_off_both_error_models_are_the_same_motion(piazza):
    runs = [run_episode(piazza, P.resolve(overrides={'robots': 2, 'seed': 4, 'max_travel': 30.0,
                                                     'odom_error_model': m, **NOISE_OFF}))
            for m in ('stage', 'executed')]
    assert runs[0].observations == runs[1].observations
    assert runs[0].metrics['voxels_observed'] == runs[1].metrics['voxels_observed']


def test_bumps_in_a_row_escalate_the_recovery_and_a_clean_move_resets_it(piazza):
    """nav2's recovery sequence, over consecutive bumped moves: the first backs up BACKUP,
    the second twice that and spins a quarter turn, the third three times that, clears the
    filter and spins a full turn, whatever the goals; a move that does not bump starts again
    from the first level; a robot without a filter only backs away."""
    from viscover_ros.sim.motion import BACKUP, RECOVERY_SPIN

    params = P.resolve()
    nav = Navigator(piazza.occupancy)
    start = np.array([0.5, 0.5, 0.0])  # an obstacle stands 1.5 m east of it
    body = Body(nav, piazza.occupancy, params, generator(1, STREAM_NOISE),
                generator(1, STREAM_LOCALISATION), start)
    into_the_wall = np.array([start[:2], start[:2] + [3.0, 0.0]])
    levels = []
    for k in range(1, 5):
        body.pose = start.copy()
        body.localiser.relocate(start)
        res = body.move(into_the_wall, 0.0, battery=100.0)
        assert res.reason == 'bumped' and body.bumps_in_a_row == k
        # what the recovery added after the bump: reversing and spinning
        back = np.diff(res.travelled)[np.diff(res.poses[:, 0]) < 0].sum()
        levels.append((res.turning, back))
    level = [min(k, 3) for k in range(1, 5)]
    for (turning, _), lv in zip(levels, level):
        assert turning >= RECOVERY_SPIN[lv] - 1e-9
    assert levels[1][0] > levels[0][0] + 1.0 and levels[2][0] > levels[1][0] + 4.0
    assert levels[2][1] > levels[0][1] + BACKUP  # it backed up further
    body.pose = start.copy()
    body.localiser.relocate(start)
    res = body.move(np.array([start[:2], start[:2] + [0.5, 0.0]]), 0.0, battery=100.0)
    assert res.reason != 'bumped' and body.bumps_in_a_row == 0
    for k, goal_yaw in enumerate((0.1, 0.2), start=1):  # goal after goal: it escalates
        body.pose = start.copy()
        body.localiser.relocate(start)
        res = body.move(into_the_wall, goal_yaw, battery=100.0)
        assert res.reason == 'bumped' and body.bumps_in_a_row == k
    exact = _body(piazza, 1)  # localisation exact: no filter to re-localise
    for _ in range(3):
        exact.pose = start.copy()
        res = exact.move(into_the_wall, 0.0, battery=100.0)
        assert res.reason == 'bumped' and res.turning < math.pi / 2  # no recovery spin
