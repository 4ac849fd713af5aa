"""Each place where viscover departs from (or pins down further) ../shared/SPEC.md, as the README's
"Departures from SPEC.md" lists them: one test per entry, asserting the chosen behaviour."""

import math

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.align import estimate_up
from viscover_ros.core.descriptor import DEGENERATE_PENETRATION, describe, penetration
from viscover_ros.core.fusion import CoverageMap, FIXED_ONE
from viscover_ros.core.grid import build_occupancy, FREE, OCCUPIED, VoxelGrid
from viscover_ros.core.planner import argmax_ties, nearest_heading, Planner, TIE_TOLERANCE
from viscover_ros.core.visibility import Camera, HEADINGS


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
    planner = Planner(piazza, params)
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


def test_an_episode_ends_even_when_rotations_are_free(piazza):
    """7. turning in place costs no battery (the battery is max_travel metres of travel); every
    robot still stops, by battery, no candidate, or max_steps goals."""
    from viscover_ros.core.episode import run_episode

    params = P.resolve(overrides={'robots': 1, 'max_travel': 5.0, 'max_steps': 12})
    res = run_episode(piazza, params)
    robot = res.metrics['per_robot'][0]
    assert robot['stopped'] in ('battery', 'max_steps', 'no_candidate')
    assert robot['moves'] <= 12 and robot['distance_m'] <= 5.0 + 1e-9


def test_noise_perturbs_the_motion_not_the_localisation(piazza):
    """8. odometry noise makes the executed motion differ from the commanded one (the robot
    lands near its goal, not on it), and the next decision starts from where it really is
    (amcl is taken as exact); the observation is taken from that true pose."""
    from viscover_ros.core.episode import run_episode

    noisy = run_episode(piazza, P.resolve(overrides={'robots': 1, 'max_travel': 40.0}))
    moved = [row for row in noisy.observations[1:]]
    goals = {(round(d[3], 6), round(d[4], 6)) for d in noisy.decisions}
    off_goal = [row for row in moved if (round(row[2], 6), round(row[3], 6)) not in goals]
    assert off_goal, 'with noise the observation poses are not the goal cell centres'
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
    ctrl_on, ctrl_off = CoverageController(piazza, on), CoverageController(piazza, off)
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
    from viscover_ros import convert

    for h in HEADINGS:
        yaw = float(np.arctan2(np.sin(h), np.cos(h)))
        back = convert.planar_pose(convert.pose_msg(1.0, 2.0, yaw))[2]
        assert back == pytest.approx(yaw, abs=1e-15) or abs(abs(back) - math.pi) < 1e-15
    off = convert.planar_pose(convert.pose_msg(0.0, 0.0, 0.3))[2]
    assert off == pytest.approx(0.3, abs=1e-12) and off != 0.0
