"""The paper's setting, faithfully (issue 8): each of its changes, checked where it lives.

A reward on a fixed scale; turning that spends the battery; the literal random baseline;
starts around the centre of the free space; batteries spent to the last affordable goal;
closed-loop motion on a bounded localisation estimate; the search-and-rescue metrics.
"""

import math

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.controller import (
    CoverageController,
    generator,
    STREAM_LOCALISATION,
    STREAM_NOISE,
)
from viscover_ros.core.costs import wrap
from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED, VoxelGrid
from viscover_ros.core.metrics import above_terrain, ground_heights
from viscover_ros.core.navigation import Navigator
from viscover_ros.core.planner import nearest_heading, NO_BATTERY
from viscover_ros.core.visibility import HEADINGS
from viscover_ros.scene.model import Scene
from viscover_ros.sim.episode import free_centroid, run_episode, start_area, start_poses
from viscover_ros.sim.motion import Body

NOISE_OFF = {'odom_alpha1': 0.0, 'odom_alpha2': 0.0, 'odom_alpha3': 0.0, 'odom_alpha4': 0.0}


def open_square(size, extent=80.0, height=12.0):
    """Return a Scene: a square of ``extent`` metres, all free, voxels of ``size`` metres."""
    n = int(round(extent / size))
    nz = int(round(height / size))
    grid = VoxelGrid((-extent / 2, -extent / 2, -size), size, (n, n, nz))
    cells = np.full((n, n), FREE, dtype=np.int8)
    points = np.array([[0.0, 0.0, 0.5 * height]])
    return Scene(points, grid, OccupancyGrid(cells, (-extent / 2, -extent / 2), size), None,
                 {'source': f'open square, {size} m voxels', 'metres_per_unit': 1.0})


# ------------------------------------------------------------------ 1. the reward's scale

@pytest.mark.parametrize('size', [0.5, 1.0, 2.0, 4.0])
def test_a_view_of_only_unseen_voxels_is_worth_one_whatever_the_voxel_size(size):
    from viscover_ros import bench

    scene = open_square(size)
    params = P.resolve()
    ctrl = CoverageController.from_params(scene, params, 1)
    planner = ctrl.planner
    n = scene.grid.dims[0]
    centre = (n // 2, n // 2)
    window = (centre[0], centre[1], 1, 1)
    gain = np.full(scene.grid.n_voxels, params['lim_cov'])  # nothing seen yet
    normalised = planner.rewards(gain, window)[:, 0, 0]
    # each heading's all-new view is worth 1 within the lattice's spread, their mean exactly
    assert np.mean(normalised) == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.abs(normalised - 1.0) < 0.02), normalised
    plain = planner.engine.fields(gain, window)[:, 0, 0]
    assert np.mean(plain) == pytest.approx(planner.reward_unit, rel=1e-12)
    # the plain baseline computes the same unit its own way
    base = bench.load_baseline().PlainPlanner(scene.grid.origin, scene.grid.size, scene.grid.dims,
                                   scene.occupancy.free, params)
    assert base.unit == pytest.approx(planner.reward_unit, rel=1e-12)


def test_the_plain_reward_scales_with_the_voxel_count_and_the_normalised_one_does_not():
    params = P.resolve()
    gain_units = {}
    for size in (1.0, 2.0):
        planner = CoverageController.from_params(open_square(size), params, 1).planner
        gain_units[size] = planner.reward_unit
    # a voxel of twice the edge: about 8 times fewer voxels in view
    assert 6.0 < gain_units[1.0] / gain_units[2.0] < 10.0
    plain = P.resolve(overrides={'reward_scale': 'voxels'})
    assert CoverageController.from_params(open_square(1.0), plain, 1).planner.reward_unit == 1.0


def test_alpha_changes_the_runs(piazza):
    """At alpha 5, 15 and 50 the normalised reward gives three different runs (with the plain
    reward of 1 m voxels they were the same: the reward term swamped the cost)."""
    goals = {}
    for alpha in (5.0, 15.0, 50.0):
        res = run_episode(piazza, P.resolve(overrides={'robots': 1, 'seed': 2, 'alpha': alpha,
                                                       'max_travel': 25.0, **NOISE_OFF}))
        goals[alpha] = [tuple(d[3:6]) for d in res.decisions]
    assert goals[5.0] != goals[15.0] != goals[50.0] != goals[5.0]


# ------------------------------------------------------------------ 2. turning spends battery

def test_a_turn_in_place_spends_what_turn_energy_says(piazza):
    params = P.resolve(overrides={**NOISE_OFF, 'turn_energy': 0.3})
    nav = Navigator(piazza.occupancy)
    start = np.array([0.5, 0.5, 0.0])
    body = Body(nav, piazza.occupancy, params, generator(0, STREAM_NOISE),
                generator(0, STREAM_LOCALISATION), start)
    res = body.move(np.array([start[:2], start[:2]]), math.pi / 2, battery=10.0)
    assert res.reached and res.distance == 0.0
    assert res.turning == pytest.approx(math.pi / 2, abs=1e-12)
    assert res.energy == pytest.approx(0.3 * math.pi / 2, abs=1e-12)
    # a turn the battery cannot pay for stops where the battery runs out
    res = body.move(np.array([start[:2], start[:2]]), -math.pi / 2, battery=0.3)
    assert not res.reached and res.reason == 'battery'
    assert res.turning == pytest.approx(1.0, abs=1e-12) and res.energy == pytest.approx(0.3)


def test_the_episode_spends_the_battery_on_driving_and_turning(piazza):
    params = P.resolve(overrides={'robots': 2, 'seed': 1, 'max_travel': 30.0,
                                  'turn_energy': 0.4})
    res = run_episode(piazza, params)
    for r in res.metrics['per_robot']:
        energy = r['distance_m'] + 0.4 * r['turning_rad']
        assert r['energy_m'] == pytest.approx(energy, abs=1e-9)
        assert r['battery_left_m'] == pytest.approx(max(0.0, 30.0 - energy), abs=1e-9)
        assert r['turning_rad'] > 0 and r['distance_m'] < 30.0  # turning took its share
    m = res.metrics
    assert m['energy_m'] == pytest.approx(sum(r['energy_m'] for r in m['per_robot']))
    assert m['voxels_per_energy'] == pytest.approx(m['voxels_observed'] / m['energy_m'])
    # the trajectory's energy column ends at each robot's energy
    for r in m['per_robot']:
        last = [row for row in res.trajectory if row[0] == r['robot']][-1]
        assert last[10] == pytest.approx(r['energy_m'], abs=1e-9)


# ------------------------------------------------------------------ 3. the literal random

@pytest.mark.parametrize('seed', [0, 1])
def test_random_arrives_facing_its_direction_of_travel(piazza, seed):
    params = P.resolve(overrides={'robots': 1, 'seed': seed, 'strategy': 'random',
                                  'max_travel': 60.0, **NOISE_OFF})
    res = run_episode(piazza, params)
    nav = Navigator(piazza.occupancy)
    poses = [row[2:5] for row in res.observations]
    assert len(res.decisions) >= 4
    for k, d in enumerate(res.decisions):
        here, goal = np.asarray(poses[k]), np.asarray(d[3:5])
        assert tuple(nav.cell_of(here[:2])) != tuple(nav.cell_of(goal))  # never its own cell
        route = nav.route(here[:2], goal)
        seg = route[-1] - route[-2]
        assert nearest_heading(math.atan2(seg[1], seg[0])) == nearest_heading(d[5])


def test_random_heading_draws_headings_that_are_not_the_travel_direction(piazza):
    params = P.resolve(overrides={'robots': 2, 'seed': 0, 'strategy': 'random_heading',
                                  'max_travel': 80.0, **NOISE_OFF})
    res = run_episode(piazza, params)
    nav = Navigator(piazza.occupancy)
    poses = {}
    differs = 0
    obs = iter(res.observations)
    for row in obs:
        poses.setdefault(row[0], []).append(row[2:5])
    for d in res.decisions:
        here = np.asarray(poses[d[0]][d[1]])
        route = nav.route(here[:2], np.asarray(d[3:5]))
        if route is None or np.allclose(route[-1], route[-2]):
            continue
        seg = route[-1] - route[-2]
        differs += nearest_heading(math.atan2(seg[1], seg[0])) != nearest_heading(d[5])
    assert differs >= len(res.decisions) // 2  # 7 in 8 by chance


# ------------------------------------------------------------------ 4. centred starts

@pytest.fixture(scope='module', params=['piazza', 'trafalgar', 'dubrovnik'])
def scene(request):
    return request.getfixturevalue(request.param)


def test_every_robot_starts_in_the_start_area_around_the_free_space_centroid(scene):
    radius = 10.0
    nav = Navigator(scene.occupancy)
    free = np.argwhere(nav.free)
    centroid = nav.cell_centre(free).mean(axis=0)
    assert np.allclose(free_centroid(scene), centroid)
    counts = np.bincount(nav.labels[nav.free])
    biggest = int(np.argmax(counts[1:]) + 1)
    for n in (1, 2, 3, 4):
        cells, centre = start_area(scene, n, radius)
        assert np.allclose(centre, centroid)
        dist = np.hypot(*(nav.cell_centre(cells) - centroid).T)
        in_radius = (nav.labels == biggest) & (np.hypot(*(
            nav.cell_centre(np.argwhere(np.ones(nav.free.shape, bool))) - centroid).T)
            .reshape(nav.free.shape) <= radius)
        if in_radius.sum() >= n:
            assert dist.max() <= radius  # the area is the disc ...
            assert len(cells) == in_radius.sum()
        else:  # ... or, when the disc holds too few, the nearest cells of the biggest area
            assert len(cells) == n
        for seed in range(10):
            starts = start_poses(scene, n, radius, seed)
            got = {tuple(nav.cell_of(p[:2])) for p in starts}
            assert len(got) == n and got <= {tuple(c) for c in cells}
            assert all(nav.labels[c] == biggest for c in got)
            assert all(abs(k - round(k)) < 1e-12 for k in starts[:, 2] / (math.pi / 4))


def test_the_origin_start_area_stays_available(scene):
    cells, centre = start_area(scene, 2, 10.0, 'origin')
    assert np.array_equal(centre, [0.0, 0.0])
    nav = Navigator(scene.occupancy)
    assert np.all(np.hypot(*nav.cell_centre(cells).T) <= 10.0 * 1.5 ** 8)
    starts = start_poses(scene, 2, 10.0, 0, 'origin')
    assert {tuple(nav.cell_of(p[:2])) for p in starts} <= {tuple(c) for c in cells}


def test_the_episode_starts_in_the_start_area(piazza):
    res = run_episode(piazza, P.resolve(overrides={'robots': 3, 'seed': 4, 'max_travel': 5.0}))
    cells, _ = start_area(piazza, 3, 10.0)
    first = {}
    for row in res.observations:
        first.setdefault(row[0], row[2:5])
    assert {tuple(piazza.occupancy.cell_of(p[:2])) for p in first.values()} <= \
        {tuple(c) for c in cells}


# ------------------------------------------------------------------ 5. batteries spent

def _cheapest_by_hand(ctrl, robot, pose, te, strategy='coordinated'):
    """The cheapest candidate's energy [m], from the candidates' definition, in plain loops.

    The random strategy's candidates are the cells other than the robot's own, each at the
    heading it is reached with along the straight line (core/planner.py's _random_cells)."""
    nav = ctrl.planner.nav
    pose = np.asarray(pose, dtype=np.float64)
    cell = nav.cell_of(pose[:2])
    dist = nav.distances(pose[:2])
    half = ctrl.config.planner.local_grid_cells // 2
    own = nearest_heading(pose[2])
    best = math.inf
    for i in range(cell[0] - half, cell[0] + half + 1):
        for j in range(cell[1] - half, cell[1] + half + 1):
            if not (0 <= i < nav.free.shape[0] and 0 <= j < nav.free.shape[1]):
                continue
            if not np.isfinite(dist[i, j]) or (i, j) in ctrl.records[robot].blacklist:
                continue
            c = nav.cell_centre(np.array([i, j]))
            straight = math.hypot(c[0] - pose[0], c[1] - pose[1])
            direction = math.atan2(c[1] - pose[1], c[0] - pose[0])
            for h, yaw in enumerate(HEADINGS):
                if (i, j) == tuple(cell) and h == own:
                    continue
                if strategy == 'random' and ((i, j) == tuple(cell) or straight < 1e-9
                                             or h != nearest_heading(direction)):
                    continue
                if straight < 1e-9:
                    turn = abs(float(wrap(yaw - pose[2])))
                else:
                    turn = (abs(float(wrap(direction - pose[2])))
                            + abs(float(wrap(yaw - direction))))
                best = min(best, dist[i, j] + te * turn)
    return best


@pytest.mark.parametrize('strategy', ['coordinated', 'random'])
def test_a_robot_stopped_by_battery_has_less_left_than_its_cheapest_candidate(piazza, strategy):
    params = P.resolve(overrides={'robots': 2, 'seed': 5, 'strategy': strategy,
                                  'max_travel': 30.0})
    res = run_episode(piazza, params)
    ctrl = res.controller
    stopped = 0
    for r in res.metrics['per_robot']:
        assert r['stopped'] == 'battery', r  # not max_steps: the cap does not bind
        rec = ctrl.records[r['robot']]
        if rec.refusal is None:  # the battery ran out during its last move
            assert r['battery_left_m'] <= 1e-9
            continue
        stopped += 1
        assert rec.refusal.reason == NO_BATTERY
        left = r['battery_left_m']
        assert left == pytest.approx(rec.refusal.battery, abs=1e-9)
        assert left < rec.refusal.cheapest == pytest.approx(r['cheapest_goal_m'])
        # where it stopped (its estimate), no candidate is cheaper than what it was refused
        est = [row for row in res.trajectory if row[0] == r['robot']][-1][7:10]
        by_hand = _cheapest_by_hand(ctrl, r['robot'], est, params['turn_energy'], strategy)
        assert by_hand == pytest.approx(rec.refusal.cheapest, abs=1e-9)
    assert res.metrics['robots_max_steps'] == 0


def test_every_goal_handed_out_was_affordable(piazza):
    params = P.resolve(overrides={'robots': 1, 'seed': 6, 'max_travel': 20.0, **NOISE_OFF})
    ctrl = CoverageController.from_params(piazza, params, 1)
    pose = start_poses(piazza, 1, 10.0, 6)[0]
    ctrl.observe(0, pose, piazza.points[:0], 0.0, distance_m=17.0, turning_rad=2.0)
    left = ctrl.battery(0)
    assert left == pytest.approx(20.0 - 17.0 - 0.25 * 2.0)
    d = ctrl.next_goal(0, pose)
    assert d is not None and d.energy <= left + 1e-9
    # spent: nothing is affordable any more, and the refusal says why
    ctrl.observe(0, pose, piazza.points[:0], 0.0, distance_m=19.9, turning_rad=0.4)
    assert ctrl.next_goal(0, pose) is None
    assert ctrl.record(0).refusal.reason == NO_BATTERY
    assert ctrl.record(0).refusal.cheapest > ctrl.battery(0)


# ------------------------------------------------------------------ 6. closed-loop motion

@pytest.fixture(scope='module')
def long_run(piazza):
    """One robot, the paper's noise (0.2), amcl, a 250 m battery."""
    params = P.resolve(overrides={'robots': 1, 'seed': 7, 'max_travel': 250.0,
                                  'strategy': 'random'})
    return params, run_episode(piazza, params)


def test_with_noise_0_2_nearly_every_move_ends_within_the_tolerances(long_run):
    params, res = long_run
    assert params['odom_alpha1'] == 0.2 and params['localisation'] == 'amcl'
    moves = res.moves
    assert len(moves) >= 20
    reached = [m for m in moves if m[11]]
    assert len(reached) >= 0.9 * len(moves)
    for m in reached:  # what move_base checks: the estimate, against the tolerances
        goal, est = np.asarray(m[2:5]), np.asarray(m[8:11])
        assert math.hypot(*(est[:2] - goal[:2])) <= params['xy_goal_tolerance'] + 1e-9
        assert abs(float(wrap(est[2] - goal[2]))) <= params['yaw_goal_tolerance'] + 1e-9
    # and the true pose too, within the tolerances plus the localisation error
    true_ok = [m for m in reached
               if math.hypot(m[5] - m[2], m[6] - m[3]) <= params['xy_goal_tolerance'] + 0.3
               and abs(float(wrap(m[7] - m[4]))) <= params['yaw_goal_tolerance'] + 0.1]
    assert len(true_ok) >= 0.9 * len(reached)


def _estimate_errors(res):
    """Return (position error (K,) [m], heading error (K,) [rad]) at every keyframe."""
    traj = np.array([row[3:10] for row in res.trajectory], dtype=np.float64)
    return (np.hypot(traj[:, 0] - traj[:, 4], traj[:, 1] - traj[:, 5]),
            np.abs(wrap(traj[:, 2] - traj[:, 6])))


def _assert_bounded(res, p95, yaw_p95):
    """A long run's estimate error: at most 1.5 m and 1 rad, median under 0.3 m, the 95th
    percentiles under ``p95`` [m] and ``yaw_p95`` [rad], and no drift from the first third of
    the run to the last."""
    err, yaw = _estimate_errors(res)
    assert res.metrics['distance_m'] > 150.0
    assert err.max() < 1.5 and np.median(err) < 0.3 and np.percentile(err, 95) < p95
    assert yaw.max() < 1.0 and np.percentile(yaw, 95) < yaw_p95
    thirds = np.array_split(err, 3)
    assert np.percentile(thirds[2], 90) < 2 * np.percentile(thirds[0], 90) + 0.1  # no drift


def test_the_estimate_error_stays_bounded_over_a_long_episode(long_run):
    """The default (Stage's error model, the alphas as variances): the reading's noise is
    larger than under the previous standard-deviation reading for every control step (at most
    control_step metres and TURN_STEP radians, where sqrt(0.2 x) > 0.2 x), so the bounds on
    the tail are wider than the previous model's below; the filter still holds it, and it
    does not drift."""
    _, res = long_run
    _assert_bounded(res, p95=0.8, yaw_p95=0.5)


def test_the_previous_error_model_keeps_its_bounds(piazza):
    """odom_error_model executed with odom_alpha_reading sd is the model before Stage's, kept
    as a named setting: its estimate error is as bounded as it was."""
    res = run_episode(piazza, P.resolve(overrides={
        'robots': 1, 'seed': 7, 'max_travel': 250.0, 'strategy': 'random',
        'odom_error_model': 'executed', 'odom_alpha_reading': 'sd'}))
    _assert_bounded(res, p95=0.6, yaw_p95=0.25)


def test_open_loop_with_the_same_noise_misses_the_goal_heading(piazza):
    """The motion before closed loop (one noisy turn-drive-turn per leg), under the error
    model that perturbs the executed motion: with the paper's 0.2 the arrival heading is
    often off by more than the tolerance; closed loop it is not. (Under Stage's model an
    open-loop body moves exactly as commanded, so it arrives exactly: a test below.)"""
    errors = {}
    for mode in ('open_loop', 'amcl'):
        res = run_episode(piazza, P.resolve(overrides={'robots': 1, 'seed': 8,
                                                       'max_travel': 60.0,
                                                       'localisation': mode,
                                                       'odom_error_model': 'executed',
                                                       'odom_alpha_reading': 'sd'}))
        errors[mode] = [abs(float(wrap(m[7] - m[4]))) for m in res.moves if m[11]]
    tol = P.defaults()['yaw_goal_tolerance']
    assert np.mean(np.array(errors['open_loop']) > tol) > 0.2
    assert np.mean(np.array(errors['amcl']) > tol + 0.1) < 0.05


def test_the_controller_gets_the_estimate_and_the_camera_the_truth(piazza):
    params = P.resolve(overrides={'robots': 1, 'seed': 9, 'max_travel': 25.0})
    res = run_episode(piazza, params)
    ests = {(row[1]): row[7:10] for row in res.trajectory}
    # the observations are taken at the true poses: the end points of the moves
    for m, obs in zip(res.moves, res.observations[1:]):
        assert obs[2:5] == pytest.approx(m[5:8], abs=1e-12)
        assert ests[m[1]] == pytest.approx(m[8:11], abs=1e-12)
    assert any(abs(m[5] - m[8]) > 1e-6 for m in res.moves)  # and the two differ


# ------------------------------------------------------------------ 7. terrain metrics

def test_voxels_below_the_terrain_are_not_counted_above_it():
    grid = VoxelGrid((0.0, 0.0, -3.0), 1.0, (3, 1, 6))
    pts = np.array([[0.5, 0.5, 0.2],    # column 0: ground at 0 (points above 0 keep it there)
                    [1.5, 0.5, -2.2],   # column 1: the terrain falls to -2.2
                    [2.5, 0.5, 1.5]])   # column 2: a point above ground
    cells = np.full((3, 1), FREE, dtype=np.int8)
    scene = Scene(pts, grid, OccupancyGrid(cells, (0.0, 0.0), 1.0), None, {})
    assert np.allclose(ground_heights(scene)[:, 0], [0.0, -2.2, 0.0])
    mask = above_terrain(scene).reshape(3, 1, 6)[:, 0]
    zc = -3.0 + np.arange(6) + 0.5
    assert mask[0].tolist() == (zc >= 0.0).tolist()
    assert mask[1].tolist() == (zc >= -2.2).tolist()


def test_the_terrain_count_lies_between_the_full_and_the_observed(piazza):
    res = run_episode(piazza, P.resolve(overrides={'robots': 2, 'seed': 0, 'max_travel': 20.0}))
    m = res.metrics
    assert m['voxels_full'] <= m['voxels_above_terrain'] < m['voxels_observed']
    team = res.controller.team
    mask = above_terrain(piazza)
    assert m['voxels_above_terrain'] == int((team.full | (team.seen_empty & mask)).sum())
    assert m['terrain_voxels_per_energy'] == pytest.approx(m['voxels_above_terrain']
                                                           / m['energy_m'])


def test_same_seed_same_episode_with_the_filter(piazza):
    params = P.resolve(overrides={'robots': 2, 'seed': 3, 'max_travel': 20.0})
    a, b = run_episode(piazza, params), run_episode(piazza, params)
    assert a.metrics == b.metrics and a.trajectory == b.trajectory


def test_an_estimate_next_to_a_wall_is_planned_from_the_free_map():
    cells = np.full((6, 6), FREE, dtype=np.int8)
    cells[3, :] = OCCUPIED
    scene = Scene(np.array([[0.5, 0.5, 1.0]]), VoxelGrid((0.0, 0.0, 0.0), 1.0, (6, 6, 4)),
                  OccupancyGrid(cells, (0.0, 0.0), 1.0), None, {})
    # nothing to see in this scene: every move has a negative utility, taken regardless here
    ctrl = CoverageController.from_params(scene, P.resolve(overrides={
        'robots': 1, 'negative_utility': 'move'}), 1)
    pose = np.array([3.1, 2.5, 0.0])  # an estimate 0.1 m inside the wall
    snapped = ctrl.planning_pose(pose)
    assert tuple(ctrl.planner.nav.cell_of(snapped[:2])) in ((2, 2), (4, 2))
    assert ctrl.next_goal(0, pose) is not None
    assert ctrl.planning_pose(np.array([30.0, 30.0, 0.0])) is None  # far off: refused
