"""Headless episodes on Trafalgar: batteries, collisions and the consistency of the metrics."""

from collections import defaultdict
import math

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.navigation import Navigator
from viscover_ros.sim.episode import run_episode, start_poses

STRATEGIES = ('coordinated', 'uncoordinated', 'random')
MAX_TRAVEL = 60.0  # [m]


@pytest.fixture(scope='module')
def episodes(trafalgar):
    out = {}
    for strategy in STRATEGIES:
        params = P.resolve(overrides={'robots': 2, 'strategy': strategy, 'seed': 3,
                                      'max_travel': MAX_TRAVEL})
        out[strategy] = run_episode(trafalgar, params)
    return out


@pytest.mark.parametrize('strategy', STRATEGIES)
def test_batteries_are_respected(episodes, strategy):
    result = episodes[strategy]
    per_robot = result.metrics['per_robot']
    assert len(per_robot) == 2
    for r in per_robot:
        assert 0.0 < r['distance_m'] <= MAX_TRAVEL + 1e-9
        # the battery is spent by driving and by turning
        energy = r['distance_m'] + result.metrics['params']['turn_energy'] * r['turning_rad']
        assert r['energy_m'] == pytest.approx(energy, abs=1e-9)
        assert r['energy_m'] <= MAX_TRAVEL + 1e-9
        assert r['battery_left_m'] == pytest.approx(MAX_TRAVEL - energy, abs=1e-9)
    for row in result.observations:
        assert row[5] <= MAX_TRAVEL + 1e-9


@pytest.mark.parametrize('strategy', STRATEGIES)
def test_no_robot_enters_an_occupied_cell(episodes, strategy, trafalgar):
    nav = Navigator(trafalgar.occupancy)
    by_robot = defaultdict(list)
    for robot, _, _, x, y, *_ in episodes[strategy].trajectory:
        by_robot[robot].append((x, y))
    assert sorted(by_robot) == [0, 1]
    for robot, poses in by_robot.items():
        assert len(poses) > 2
        for (x, y) in poses:
            cell = trafalgar.occupancy.cell_of((x, y))
            assert trafalgar.occupancy.is_free(cell), (robot, x, y)
        for a, b in zip(poses[:-1], poses[1:]):
            assert nav.segment_free(a, b), (robot, a, b)


@pytest.mark.parametrize('strategy', STRATEGIES)
def test_distance_is_the_length_of_the_trajectory(episodes, strategy):
    result = episodes[strategy]
    by_robot = defaultdict(list)
    for robot, _, t, x, y, _, dist, *_ in result.trajectory:
        by_robot[robot].append((t, x, y, dist))
    for r in result.metrics['per_robot']:
        rows = np.array(by_robot[r['robot']])
        assert np.all(np.diff(rows[:, 0]) >= 0)  # time runs forward
        length = np.linalg.norm(np.diff(rows[:, 1:3], axis=0), axis=1).sum()
        assert length == pytest.approx(r['distance_m'], abs=1e-6)
        assert rows[-1, 3] == pytest.approx(r['distance_m'], abs=1e-9)


@pytest.mark.parametrize('strategy', STRATEGIES)
def test_metrics_are_consistent(episodes, strategy):
    result = episodes[strategy]
    m = result.metrics
    assert m['strategy'] == strategy and m['robots'] == 2
    curve = np.array([row[:4] for row in result.curve], dtype=float)
    assert len(curve) == len(result.observations) == m['observations']
    assert np.all(np.diff(curve[:, 2]) >= 0), 'observed voxels never shrink'
    assert np.all(np.diff(curve[:, 3]) >= 0), 'full voxels never shrink'
    assert np.all(np.diff(curve[:, 1]) >= 0), 'team distance never shrinks'
    assert curve[-1, 2] == m['voxels_observed']
    assert curve[-1, 3] == m['voxels_full']
    assert m['voxels_observed'] == m['voxels_full'] + m['voxels_empty']
    assert m['voxels_full'] > 0 and m['voxels_empty'] > 0
    distance = sum(r['distance_m'] for r in m['per_robot'])
    assert m['distance_m'] == pytest.approx(distance, abs=1e-9)
    assert curve[-1, 1] == pytest.approx(distance, abs=1e-9)
    assert m['voxels_per_metre'] == pytest.approx(m['voxels_observed'] / distance, rel=1e-12)
    assert m['full_voxels_per_metre'] == pytest.approx(m['voxels_full'] / distance, rel=1e-12)
    assert m['coverage_deviation'] == pytest.approx(abs(m['mean_coverage'] - 0.5), abs=1e-12)
    assert 0.0 <= m['mean_coverage'] <= 1.0
    assert m['observations'] == sum(r['observations'] for r in m['per_robot'])
    # every robot observes once at its start, then once per move
    for r in m['per_robot']:
        assert r['observations'] == r['moves'] + 1
        assert r['stopped'] in ('battery', 'no_candidate', 'max_steps', 'unreachable', 'no_gain')
    assert m['moves'] == sum(r['moves'] for r in m['per_robot']) == len(result.decisions)
    assert m['params']['max_travel'] == MAX_TRAVEL


def test_decisions_go_to_free_cell_centres_at_principal_headings(episodes, trafalgar):
    for strategy, result in episodes.items():
        for row in result.decisions:
            gx, gy, gyaw = row[3:6]
            cell = trafalgar.occupancy.cell_of((gx, gy))
            assert trafalgar.occupancy.is_free(cell)
            centre = trafalgar.occupancy.cell_centre(cell)
            assert np.allclose(centre, (gx, gy), atol=1e-9)
            k = gyaw / (math.pi / 4)
            assert abs(k - round(k)) < 1e-9, (strategy, gyaw)


def test_strategies_take_different_decisions(episodes):
    """The three strategies take different decisions from the same starts."""
    goals = {s: [tuple(np.round(r[3:6], 6)) for r in res.decisions]
             for s, res in episodes.items()}
    assert goals['coordinated'] != goals['random']
    assert goals['uncoordinated'] != goals['random']


def test_start_poses_are_distinct_free_and_seeded(trafalgar):
    a = start_poses(trafalgar, 4, 10.0, seed=5)
    b = start_poses(trafalgar, 4, 10.0, seed=5)
    c = start_poses(trafalgar, 4, 10.0, seed=6)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    cells = {tuple(trafalgar.occupancy.cell_of(p[:2])) for p in a}
    assert len(cells) == 4
    assert all(trafalgar.occupancy.is_free(np.array(cell)) for cell in cells)


def test_a_robot_stops_when_its_battery_cannot_cover_the_next_move(piazza):
    params = P.resolve(overrides={'robots': 1, 'max_travel': 0.5, 'seed': 1})
    result = run_episode(piazza, params)
    r = result.metrics['per_robot'][0]
    # it may turn in place (odometry noise aside, no distance), but every other cell centre is
    # at least 1 m away, more than the battery holds
    assert r['stopped'] == 'battery'
    assert r['distance_m'] <= 0.5
    for row in result.decisions:  # no decision ever sent it to another cell
        cell = piazza.occupancy.cell_of(row[3:5])
        assert np.array_equal(cell, piazza.occupancy.cell_of(result.observations[0][2:4]))
