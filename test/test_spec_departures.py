"""Each place where viscover departs from (or pins down further) ../shared/SPEC.md, as
docs/design.md's "Departures from SPEC.md" lists them: one test per entry, asserting the chosen
behaviour."""

import math

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.descriptor import DEGENERATE_PENETRATION, describe, penetration
from viscover_ros.core.fusion import CoverageMap, FIXED_ONE
from viscover_ros.core.grid import build_occupancy, FREE, OCCUPIED, VoxelGrid
from viscover_ros.core.planner import (
    argmax_ties,
    nearest_heading,
    Planner,
    PlannerConfig,
    TIE_TOLERANCE,
)
from viscover_ros.core.visibility import Camera, HEADINGS
from viscover_ros.scene.align import estimate_up


def test_up_ignores_cameras_that_disagree_with_the_consensus():
    """1. up is the mean image-up of the cameras that agree (within 45 deg) with the mean, not
    of all cameras: one portrait photo does not tilt the map."""
    rng = np.random.default_rng(1)
    ups = np.tile([0.0, 0.0, 1.0], (12, 1)) + rng.normal(0, 0.02, (12, 3))
    ups = np.vstack([ups, [[1.0, 0.0, 0.0]]])  # a camera held sideways
    plain = ups / np.linalg.norm(ups, axis=1, keepdims=True)
    plain = plain.mean(axis=0)
    plain /= np.linalg.norm(plain)
    up, inliers = estimate_up(ups)
    assert not inliers[-1] and inliers[:-1].all()
    assert math.degrees(math.acos(up[2])) < 1.0
    assert math.degrees(math.acos(plain[2])) > 3.0  # what SPEC's plain mean would give


def test_fused_sums_are_fixed_point_and_exactly_order_independent():
    """2. sum_k is kept in units of 2^-32 (int64), so any fusion order gives the same bits;
    psi is quantised by at most 2^-33."""
    grid = VoxelGrid((0, 0, 0), 1.0, (4, 4, 4))
    rng = np.random.default_rng(2)
    obs = []
    for _ in range(30):
        pts = rng.uniform(0.01, 3.99, (50, 3))
        c = np.array([-3.0, rng.uniform(0, 4), 2.0])
        obs.append(describe(c, np.array([1.0, 0, 0]), pts, grid, Camera(170, 0.0, 50.0, 2.0)))
    a, b = CoverageMap(grid.n_voxels), CoverageMap(grid.n_voxels)
    for o in obs:
        a.fuse(o)
    for o in reversed(obs):
        b.fuse(o)
    assert np.array_equal(a.sum_fixed, b.sum_fixed) and np.array_equal(a.psi(), b.psi())
    plain = np.zeros(grid.n_voxels)
    for o in obs:
        plain[o.full] += o.psi
    assert np.max(np.abs(a.sum_fixed / FIXED_ONE - plain)) <= len(obs) * 2.0 ** -33


def test_a_ray_grazing_an_edge_has_penetration_one_half():
    """3. a chord of zero length (the ray touches the voxel at an edge or corner only) is given
    p = 0.5, the value that keeps p(c) + p(2x - c) = 1."""
    grid = VoxelGrid((0, 0, 0), 1.0, (2, 2, 2))
    x = np.array([[1.0, 1.0, 0.5]])  # on the edge shared by four voxels
    c = np.array([-1.0, 3.0, 0.5])  # the line through x touches voxel (1, 1, 0) only at x
    p, ids, _ = penetration(c, x, grid)
    assert p[0] == DEGENERATE_PENETRATION == 0.5


def test_occupancy_counts_point_heights_in_the_band():
    """4. a cell is occupied when the points of its column with height in [obstacle_min_z,
    obstacle_max_z] number more than the threshold: points, not whole voxels, so a band that
    does not end on voxel faces (0.3 m to 2.0 m with 1 m voxels) keeps ground points out."""
    grid = VoxelGrid((0, 0, 0), 1.0, (3, 1, 3))
    ground = np.column_stack([np.full(5, 0.5), np.full(5, 0.5), np.full(5, 0.1)])  # in voxel z0
    wall = np.column_stack([np.full(5, 1.5), np.full(5, 0.5), np.linspace(0.4, 1.9, 5)])
    corner = np.array([[0.0, 0.0, 2.9], [2.99, 0.99, 2.9], [0.0, 0.99, 2.9], [2.99, 0.0, 2.9]])
    occ = build_occupancy(np.vstack([ground, wall, corner]), grid, 0.3, 2.0, 1)
    assert occ.cells[0, 0] == FREE  # ground points share voxel z0 with the band, yet do not count
    assert occ.cells[1, 0] == OCCUPIED


def test_the_current_view_is_not_a_candidate(piazza):
    """5. the robot's own cell at its own principal heading is never chosen (it would re-take
    the view it has, at no cost, for ever)."""
    params = P.resolve(overrides={'candidates': 'local'})
    planner = Planner(piazza, PlannerConfig.from_params(params))
    free = np.argwhere(piazza.occupancy.cells == FREE)[len(np.argwhere(
        piazza.occupancy.cells == FREE)) // 2]
    x, y = piazza.grid.cell_centre(*free)
    gain = np.full(piazza.grid.n_voxels, 0.5)
    for h in range(8):
        yaw = float(HEADINGS[h])
        d = planner.decide(gain, (x, y, yaw))
        assert not (d.cell == tuple(free) and d.heading == nearest_heading(yaw))


def test_near_ties_go_to_the_first_candidate():
    """6. utilities within 1e-9 of the largest |utility| are a tie, won by the first candidate
    in (heading, x, y) order, so the FFT's last-bit rounding cannot change the choice."""
    util = np.array([[1.0, 5.0 - 0.5e-9 * 5.0, 5.0]])
    assert argmax_ties(util) == 1
    util = np.array([[1.0, 5.0 - 2 * TIE_TOLERANCE * 5.0, 5.0]])
    assert argmax_ties(util) == 2


def test_turning_spends_the_battery_and_only_affordable_goals_count(piazza):
    """7. the battery (max_travel metres) is spent by driving and by turning (turn_energy
    metres per radian), and a robot weighs only the goals it can afford (grid path + turning
    within what is left), going on until none is left: SPEC's robot stops at the first goal
    whose route exceeds the battery, with turning free."""
    from viscover_ros.sim.episode import run_episode

    params = P.resolve(overrides={'robots': 1, 'seed': 1, 'max_travel': 12.0})
    res = run_episode(piazza, params)
    robot = res.metrics['per_robot'][0]
    spent = robot['distance_m'] + params['turn_energy'] * robot['turning_rad']
    assert robot['energy_m'] == pytest.approx(spent) and robot['distance_m'] < spent
    assert robot['stopped'] == 'battery'
    if robot['cheapest_goal_m'] is None:  # the battery ran out during the last move
        assert robot['battery_left_m'] <= 1e-9
    else:  # it went on until no goal was affordable
        assert robot['battery_left_m'] < robot['cheapest_goal_m']


def test_the_robot_moves_on_its_estimate_and_observes_from_the_truth(piazza):
    """8. noise and localisation: the robot executes noisy motions, follows its route closed
    loop on an amcl-like estimate to within the goal tolerances, and asks the controller from
    its estimate; the observation is taken (and fused, and written to observations.csv) from
    the true pose. With the noise off both are exact and a move lands on its goal."""
    from viscover_ros.sim.episode import run_episode

    noisy = run_episode(piazza, P.resolve(overrides={'robots': 1, 'max_travel': 40.0}))
    moved = list(noisy.observations[1:])
    goals = {(round(d[3], 6), round(d[4], 6)) for d in noisy.decisions}
    off_goal = [row for row in moved if (round(row[2], 6), round(row[3], 6)) not in goals]
    assert off_goal, 'with noise the observation poses are not the goal cell centres'
    for m, row in zip(noisy.moves, moved):
        assert row[2:5] == pytest.approx(m[5:8], abs=1e-12)  # observed from the truth
        if m[11]:  # reached: the estimate is within the tolerances of the goal
            assert math.hypot(m[8] - m[2], m[9] - m[3]) <= 0.25 + 1e-9
    exact = run_episode(piazza, P.resolve(overrides={
        'robots': 1, 'max_travel': 40.0, 'odom_alpha1': 0.0, 'odom_alpha2': 0.0,
        'odom_alpha3': 0.0, 'odom_alpha4': 0.0}))
    goals = [(d[3], d[4]) for d in exact.decisions]
    assert [(r[2], r[3]) for r in exact.observations[1:]] == goals[:len(exact.observations) - 1]


def test_occlusion_hides_points_but_the_reward_uses_the_open_cone(piazza):
    """9. with occlusion on, observations hide points and voxel centres behind blocking voxels,
    while the planner's reward still sums the unoccluded view cone V^n of eq. 10-12."""
    from viscover_ros.core.controller import CoverageController

    on = P.resolve(overrides={'occlusion': True})
    off = P.resolve()
    ctrl_on = CoverageController.from_params(piazza, on)
    ctrl_off = CoverageController.from_params(piazza, off)
    gain = np.full(piazza.grid.n_voxels, 0.5)
    pose = (0.5, -12.5, math.pi / 2)  # looking north at the monument
    a = ctrl_on.planner.decide(gain, pose)
    b = ctrl_off.planner.decide(gain, pose)
    assert a.reward == b.reward and a.goal == b.goal
    from viscover_ros.core.visibility import PointVisibility

    seen_on = PointVisibility(piazza.points, Camera(), ctrl_on.occluder).visible(pose)
    seen_off = PointVisibility(piazza.points, Camera()).visible(pose)
    assert set(seen_on) < set(seen_off)


def test_quaternion_round_trip_snaps_to_the_principal_headings():
    """10. a yaw within 1e-9 rad of k pi/4 read back from a quaternion is k pi/4 exactly (the
    ROS graph then decides exactly as the headless runner)."""
    pytest.importorskip('rclpy')
    from viscover_ros.ros import convert

    for h in HEADINGS:
        yaw = float(np.arctan2(np.sin(h), np.cos(h)))
        back = convert.planar_pose(convert.pose_msg(1.0, 2.0, yaw))[2]
        assert back == pytest.approx(yaw, abs=1e-15) or abs(abs(back) - math.pi) < 1e-15
    off = convert.planar_pose(convert.pose_msg(0.0, 0.0, 0.3))[2]
    assert off == pytest.approx(0.3, abs=1e-12) and off != 0.0


def test_the_reward_is_divided_by_what_a_new_view_is_worth(piazza):
    """13. with reward_scale view (the default) the utility is alpha * rew / u - moveCost,
    u = lim_cov x the mean voxels in view: the same decisions as SPEC's plain reward with
    alpha / u, and a view of only unseen voxels worth 1."""
    from viscover_ros.core.controller import CoverageController
    from viscover_ros.sim.episode import start_poses

    view = CoverageController.from_params(piazza, P.resolve(), 1)
    u = view.planner.reward_unit
    assert u == pytest.approx(0.5 * np.mean(view.planner.engine.stencils.size))
    plain = CoverageController.from_params(
        piazza, P.resolve(overrides={'reward_scale': 'voxels', 'alpha': 15.0 / u}), 1)
    rng = np.random.default_rng(13)
    for pose in start_poses(piazza, 4, 20.0, 13):
        gain = rng.uniform(0.0, 0.5, piazza.grid.n_voxels)
        a, b = view.planner.decide(gain, pose), plain.planner.decide(gain, pose)
        assert (a.cell, a.heading) == (b.cell, b.heading)
        assert a.reward * u == pytest.approx(b.reward, rel=1e-12)


def test_random_arrives_facing_its_travel_and_random_heading_is_specs(piazza):
    """14. random (the paper's words: a random location of the local grid) arrives facing its
    direction of travel; SPEC's random, which also draws the heading, is random_heading."""
    from viscover_ros.core.navigation import Navigator

    nav = Navigator(piazza.occupancy)
    gain = np.full(piazza.grid.n_voxels, 0.5)
    pose = np.array([0.5, 0.5, 0.0])
    headings = {}
    for strategy in ('random', 'random_heading'):
        config = PlannerConfig.from_params(P.resolve(overrides={'strategy': strategy}))
        planner = Planner(piazza, config)
        rng = np.random.default_rng(14)
        match = 0
        for _ in range(40):
            d = planner.decide(gain, pose, rng=rng)
            route = nav.route(pose[:2], np.array(d.goal[:2]))
            seg = route[-1] - route[-2]
            match += nearest_heading(math.atan2(seg[1], seg[0])) == d.heading
        headings[strategy] = match
    assert headings['random'] == 40 and headings['random_heading'] < 20


def test_an_estimate_just_off_the_free_map_is_planned_from_the_nearest_free_cell(piazza):
    """15. SPEC plans from the robot's pose, which must lie on a free cell; a localisation
    estimate can stray a little into an obstacle's cell, and is then planned from the centre
    of the nearest free cell (within 2 cells; farther it is refused)."""
    from viscover_ros.core.controller import CoverageController

    ctrl = CoverageController.from_params(piazza, P.resolve(), 1)
    occ = np.argwhere(piazza.occupancy.cells == OCCUPIED)
    nav = ctrl.planner.nav
    near_free = [c for c in occ if nav.nearest_free(nav.cell_centre(c))[1] <= 1.0]
    cell = near_free[len(near_free) // 2]
    pose = np.array([*nav.cell_centre(cell), 0.0])
    snapped = ctrl.planning_pose(pose)
    assert snapped is not None and nav.is_free_xy(snapped[:2])
    assert math.hypot(*(snapped[:2] - pose[:2])) <= 1.5 * nav.res
    assert ctrl.next_goal(0, pose) is not None
