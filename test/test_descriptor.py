"""The coverage descriptor of one observation (eq. 8): hand-computed cases and properties.

Grid used by the hand cases: unit voxels from the origin, so voxel (1, 1, 1) is the box
[1, 2]^3 and its centre (1.5, 1.5, 1.5). A point on a voxel's lower face belongs to that voxel
(floor((x - o) / s)); which face is "far" depends on where the camera is.
"""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from viscover_ros.core.descriptor import describe, penetration
from viscover_ros.core.fusion import CoverageMap
from viscover_ros.core.grid import VoxelGrid
from viscover_ros.core.visibility import Camera

GRID = VoxelGrid((0.0, 0.0, 0.0), 1.0, (4, 4, 4))
CAM = Camera(fov_deg=30.0, delta_min=1.0, delta_max=30.0, height=1.5)
VOXEL = (1 * 4 + 1) * 4 + 1  # flat id of voxel (1, 1, 1), C order, z fastest


def _p(centre, point, grid=GRID):
    p, ids, inside = penetration(np.asarray(centre, float), np.asarray([point], float), grid)
    assert inside[0]
    return float(p[0]), int(ids[0])


def test_middle_of_voxel_along_an_axis_is_one_half():
    p, vid = _p((-5.0, 1.5, 1.5), (1.5, 1.5, 1.5))
    assert vid == VOXEL
    assert p == 0.5


def test_opposite_sides_fuse_to_one_half():
    point = np.array([[1.5, 1.5, 1.5]])
    left = describe(np.array([-5.0, 1.5, 1.5]), np.array([1.0, 0, 0]), point, GRID, CAM)
    right = describe(np.array([8.0, 1.5, 1.5]), np.array([-1.0, 0, 0]), point, GRID, CAM)
    assert list(left.full) == [VOXEL] and list(right.full) == [VOXEL]
    assert left.psi[0] == 0.5 and right.psi[0] == 0.5
    cmap = CoverageMap(GRID.n_voxels)
    cmap.fuse(left)
    cmap.fuse(right)
    assert cmap.n[VOXEL] == 2
    assert cmap.psi()[VOXEL] == 0.5
    assert cmap.mean_coverage() == 0.5


def test_point_on_far_face_gives_one():
    # the lower x face (x = 1) of voxel (1, 1, 1), seen from +x: the ray leaves the voxel there
    p, vid = _p((8.0, 1.5, 1.5), (1.0, 1.5, 1.5))
    assert vid == VOXEL
    assert p == pytest.approx(1.0, abs=1e-12)


def test_point_on_near_face_gives_zero_and_still_fills_its_voxel():
    # the same point seen from -x: the ray enters the voxel there
    centre = np.array([-6.0, 1.5, 1.5])
    point = np.array([[1.0, 1.5, 1.5]])
    p, vid = _p(centre, point[0])
    assert vid == VOXEL
    assert p == pytest.approx(0.0, abs=1e-12)
    obs = describe(centre, np.array([1.0, 0, 0]), point, GRID, CAM)
    assert list(obs.full) == [VOXEL]
    assert VOXEL not in obs.empty
    cmap = CoverageMap(GRID.n_voxels)
    cmap.fuse(obs)
    assert cmap.n[VOXEL] == 1
    assert cmap.full[VOXEL] and not cmap.empty[VOXEL]
    assert cmap.psi()[VOXEL] == pytest.approx(0.0, abs=1e-9)


def test_oblique_ray_hand_computed():
    # c = (-1, 0, 0.5), x = (0.25, 0.5, 0.5) in voxel (0, 0, 0): d = (1.25, 0.5, 0); the line
    # enters at x = 0 (u = 0.8, y = 0.4) and leaves at x = 1 (u = 1.6, y = 0.8), both inside
    # the y range: p = (1 - 0.8) / (1.6 - 0.8) = 0.25
    p, vid = _p((-1.0, 0.0, 0.5), (0.25, 0.5, 0.5))
    assert vid == 0
    assert p == pytest.approx(0.25, abs=1e-12)


def test_ray_leaving_through_a_side_face():
    # c = (-1, 0.5, 0.5), x = (0.5, 0.9, 0.5): d = (1.5, 0.4, 0); enters at x = 0 (u = 2/3,
    # y = 0.767) and leaves through y = 1 (u = 1.25) before x = 1 (u = 4/3):
    # p = (1 - 2/3) / (1.25 - 2/3) = 4/7
    p, _ = _p((-1.0, 0.5, 0.5), (0.5, 0.9, 0.5))
    assert p == pytest.approx(4.0 / 7.0, abs=1e-12)


def test_camera_inside_the_voxel():
    # c = (1.2, 1.3, 1.5), x = (1.4, 1.6, 1.5) both in voxel (1, 1, 1): d = (0.2, 0.3, 0);
    # u_in clamps to 0 (the ray starts inside), the line leaves through y = 2 at
    # u = 0.7 / 0.3 = 7/3 (x = 2 only at u = 4): p = 1 / u_out = 3/7
    p, vid = _p((1.2, 1.3, 1.5), (1.4, 1.6, 1.5))
    assert vid == VOXEL
    assert p == pytest.approx(3.0 / 7.0, abs=1e-12)


def test_points_outside_the_grid_are_ignored():
    pts = np.array([[1.5, 1.5, 1.5], [-0.5, 1.5, 1.5], [4.0, 1.5, 1.5]])
    p, ids, inside = penetration(np.array([-5.0, 1.5, 1.5]), pts, GRID)
    assert list(inside) == [True, False, False]
    assert list(ids[1:]) == [-1, -1]
    assert np.isnan(p[1:]).all()
    obs = describe(np.array([-5.0, 1.5, 1.5]), np.array([1.0, 0, 0]), pts, GRID, CAM)
    assert obs.points == 1 and list(obs.full) == [VOXEL]


def test_psi_is_the_mean_over_the_voxels_points():
    # three points of voxel (1, 1, 1) on the camera's x line: p = x - 1 for x in the voxel
    c = np.array([-5.0, 1.5, 1.5])
    pts = np.array([[1.2, 1.5, 1.5], [1.5, 1.5, 1.5], [1.9, 1.5, 1.5], [2.5, 1.5, 1.5]])
    obs = describe(c, np.array([1.0, 0, 0]), pts, GRID, CAM)
    other = (2 * 4 + 1) * 4 + 1
    assert list(obs.full) == [VOXEL, other]
    assert obs.psi == pytest.approx([(0.2 + 0.5 + 0.9) / 3, 0.5], abs=1e-12)


def test_empty_voxels_are_visible_centres_without_points():
    # a narrow camera along the row y = z = 1.5 sees the centres of voxels (x, 1, 1), x = 0..3
    cam = Camera(fov_deg=10.0, delta_min=0.1, delta_max=30.0)
    c = np.array([-5.0, 1.5, 1.5])
    pts = np.array([[2.5, 1.5, 1.5]])
    obs = describe(c, np.array([1.0, 0, 0]), pts, GRID, cam)
    row = [(x * 4 + 1) * 4 + 1 for x in range(4)]
    assert list(obs.full) == [row[2]]
    assert list(obs.empty) == [row[0], row[1], row[3]]


unit = st.floats(0.0, 1.0, allow_nan=False)
coord = st.floats(-40.0, 40.0, allow_nan=False)


@st.composite
def voxel_and_point(draw):
    """A grid with non-lattice origin and size, a voxel in it and a point inside that voxel."""
    size = draw(st.floats(0.2, 3.0))
    origin = np.array([draw(st.floats(-10, 10)) for _ in range(3)])
    grid = VoxelGrid(tuple(origin), size, (5, 5, 5))
    idx = np.array([draw(st.integers(0, 4)) for _ in range(3)])
    frac = np.array([draw(st.floats(0.0, 0.999)) for _ in range(3)])
    point = origin + (idx + frac) * size
    assume(np.array_equal(grid.voxel_index(point[None])[0], idx))
    return grid, idx, point


@settings(max_examples=300, deadline=None)
@given(voxel_and_point(), st.tuples(coord, coord, coord))
def test_penetration_is_in_unit_interval(gp, c):
    grid, idx, point = gp
    c = np.array(c)
    assume(np.linalg.norm(point - c) > 1e-6)
    p, ids, inside = penetration(c, point[None], grid)
    assert inside[0]
    assert ids[0] == grid.flat(idx)
    assert 0.0 <= p[0] <= 1.0


def _outside(grid, idx, c, margin=1e-6):
    lo = grid.origin_array + idx * grid.size
    return np.any(c < lo - margin) or np.any(c > lo + grid.size + margin)


def _slab(grid, idx, c, point):
    """Return (u_in, u_out) of the line c + u (point - c) through voxel idx's box."""
    d = point - c
    lo = grid.origin_array + idx * grid.size
    hi = lo + grid.size
    u_in, u_out = -math.inf, math.inf
    for k in range(3):
        if d[k] == 0:
            continue
        a, b = (lo[k] - c[k]) / d[k], (hi[k] - c[k]) / d[k]
        u_in, u_out = max(u_in, min(a, b)), min(u_out, max(a, b))
    return u_in, u_out


@settings(max_examples=300, deadline=None)
@given(voxel_and_point(), st.tuples(coord, coord, coord))
def test_mirrored_camera_penetrations_sum_to_one(gp, c):
    grid, idx, point = gp
    c = np.array(c)
    mirror = 2 * point - c
    assume(_outside(grid, idx, c) and _outside(grid, idx, mirror))
    assume(np.linalg.norm(point - c) > 1e-3)
    # a ray that only grazes an edge or corner (a chord shorter than a hundredth of the
    # voxel) makes p ill-conditioned: 1 - u_in loses digits; leave those out
    u_in, u_out = _slab(grid, idx, c, point)
    assume((u_out - u_in) * np.linalg.norm(point - c) > 1e-2 * grid.size)
    p1, _, _ = penetration(c, point[None], grid)
    p2, _, _ = penetration(mirror, point[None], grid)
    assert p1[0] + p2[0] == pytest.approx(1.0, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(voxel_and_point(), st.tuples(coord, coord, coord))
def test_penetration_matches_a_plain_slab_walk(gp, c):
    """Compare with a plain reference: the slab test written out axis by axis, and eq. 8's
    geometric form |x_entry - x_l| / |x_exit - x_entry| from the entry and exit points."""
    grid, idx, point = gp
    c = np.array(c)
    assume(_outside(grid, idx, c, margin=1e-3))
    d = point - c
    assume(np.linalg.norm(d) > 1e-2)
    lo = grid.origin_array + idx * grid.size
    hi = lo + grid.size
    u_in, u_out = _slab(grid, idx, c, point)
    chord = u_out - u_in
    assume(chord * np.linalg.norm(d) > 1e-3 * grid.size)  # not grazing (see above)
    expected = (1.0 - u_in) / chord
    p, _, _ = penetration(c, point[None], grid)
    # the entry and exit points lie on the box and x between them
    entry, exit_ = c + u_in * d, c + u_out * d
    assert np.all(entry >= lo - 1e-9) and np.all(entry <= hi + 1e-9)
    assert np.all(exit_ >= lo - 1e-9) and np.all(exit_ <= hi + 1e-9)
    assert p[0] == pytest.approx(
        np.linalg.norm(entry - point) / np.linalg.norm(exit_ - entry), abs=1e-7)
    assert p[0] == pytest.approx(expected, abs=1e-9)
