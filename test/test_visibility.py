"""The camera model (eq. 3-7): the cone, the focus and resolution limits, voxels in view.

Default camera: fov 30 degrees (15 either side of the axis), delta_min 1 m, delta_max 30 m,
optical centre 1.5 m above the robot.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from viscover_ros.core.grid import VoxelGrid
from viscover_ros.core.visibility import (
    Camera,
    HEADINGS,
    Occluder,
    PointVisibility,
    voxels_in_view,
)

CAM = Camera(fov_deg=30.0, delta_min=1.0, delta_max=30.0, height=1.5)
X = np.array([1.0, 0.0, 0.0])


def _at_angle(deg, dist, plane='xy'):
    a = math.radians(deg)
    if plane == 'xy':
        return np.array([dist * math.cos(a), dist * math.sin(a), 0.0])
    return np.array([dist * math.cos(a), 0.0, dist * math.sin(a)])


@pytest.mark.parametrize('rel, seen, why', [
    ((5.0, 0.0, 0.0), True, 'on the optical axis (angle 0)'),
    ((29.99, 0.0, 0.0), True, 'just inside the resolution limit'),
    ((1.01, 0.0, 0.0), True, 'just beyond the focus limit'),
    ((0.5, 0.0, 0.0), False, 'nearer than delta_min'),
    ((1.0, 0.0, 0.0), False, 'at delta_min (the limits are strict)'),
    ((30.0, 0.0, 0.0), False, 'at delta_max'),
    ((31.0, 0.0, 0.0), False, 'farther than delta_max'),
    ((-5.0, 0.0, 0.0), False, 'behind the camera'),
    ((0.0, 5.0, 0.0), False, 'square to the axis'),
    (tuple(_at_angle(14.0, 5.0)), True, '14 deg off the axis, sideways'),
    (tuple(_at_angle(16.0, 5.0)), False, '16 deg off the axis, sideways'),
    (tuple(_at_angle(-14.0, 5.0)), True, '14 deg off the axis, other side'),
    (tuple(_at_angle(14.0, 5.0, 'xz')), True, '14 deg above the axis (a cone, not a wedge)'),
    (tuple(_at_angle(-16.0, 5.0, 'xz')), False, '16 deg below the axis'),
    (tuple(_at_angle(14.0, 29.0)), True, 'near both the cone edge and delta_max'),
])
def test_camera_visible(rel, seen, why):
    assert bool(CAM.visible(np.array([rel]), X)[0]) is seen, why


def test_cone_is_around_the_axis_for_every_heading():
    for yaw in HEADINGS:
        axis = Camera.axis(yaw)
        inside = np.array([_rot_z(_at_angle(13.0, 8.0), yaw), _rot_z(_at_angle(-13.0, 8.0), yaw)])
        outside = np.array([_rot_z(_at_angle(17.0, 8.0), yaw), _rot_z(_at_angle(180, 8.0), yaw)])
        assert CAM.visible(inside, axis).all()
        assert not CAM.visible(outside, axis).any()


def _rot_z(v, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def test_point_visibility_from_a_pose():
    # pose (2, 3, pi/2): camera at (2, 3, 1.5) looking along +y
    pts = np.array([
        [2.0, 8.0, 1.5],                               # 0: on the axis
        [2.0 + 5 * math.tan(math.radians(20)), 8.0, 1.5],  # 1: 20 deg off
        [2.0, 3.5, 1.5],                               # 2: too near
        [2.0, 40.0, 1.5],                              # 3: too far
        [2.0, -2.0, 1.5],                              # 4: behind
        [2.0, 8.0, 1.5 + 5 * math.tan(math.radians(10))],  # 5: 10 deg up
        [2.0, 8.0, 0.0],                               # 6: 16.7 deg down
    ])
    vis = PointVisibility(pts, CAM)
    assert list(vis.visible((2.0, 3.0, math.pi / 2))) == [0, 5]
    assert list(vis.visible((2.0, 3.0, -math.pi / 2))) == [4]
    assert list(vis.visible((2.0, 3.0, 0.0))) == []


def test_point_visibility_matches_a_plain_loop(rng):
    pts = rng.uniform([-40, -40, -2], [40, 40, 15], (3000, 3))
    cam = Camera(fov_deg=47.3, delta_min=2.1, delta_max=23.7, height=1.3)
    vis = PointVisibility(pts, cam)
    for _ in range(10):
        pose = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-math.pi, math.pi))
        c = np.array([pose[0], pose[1], 1.3])
        d = np.array([math.cos(pose[2]), math.sin(pose[2]), 0.0])
        expected = []
        for i, x in enumerate(pts):
            r = x - c
            dist = math.sqrt(r @ r)
            angle = math.degrees(math.acos(max(-1.0, min(1.0, (r @ d) / dist))))
            if angle < 47.3 / 2 and 2.1 < dist < 23.7:
                expected.append(i)
        assert list(vis.visible(pose)) == expected



def test_point_visibility_is_the_cameras_test_of_every_point_bit_for_bit(rng):
    """The bucketed lookup tests a subset of the points, in bucket order, and sorts what passes:
    it must give exactly Camera.visible applied to the whole cloud in id order (the same
    arithmetic per point, whatever the order or the subset), points on the cone's edge too."""
    pts = rng.uniform([-60, -60, -2], [60, 60, 15], (40000, 3))
    cam = Camera(fov_deg=30.0, delta_min=0.5, delta_max=25.0, height=1.5)
    vis = PointVisibility(pts, cam)
    for _ in range(40):
        pose = (rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi))
        whole = np.flatnonzero(cam.visible(pts - cam.centre(pose), cam.axis(pose[2])))
        got = vis.visible(pose)
        assert got.dtype == np.int64 and np.array_equal(got, whole)

@settings(max_examples=60, deadline=None)
@given(st.floats(-8, 8), st.floats(-8, 8), st.floats(-1, 6), st.floats(-math.pi, math.pi),
       st.floats(5, 120), st.floats(0.3, 4), st.floats(0.4, 1.7))
def test_voxels_in_view_is_the_brute_force_set(x, y, z, yaw, fov, dmin, size):
    """The cone's bounding box only prunes: the result equals testing every voxel centre."""
    cam = Camera(fov_deg=fov, delta_min=dmin, delta_max=dmin + 6.5, height=z)
    grid = VoxelGrid((-10.3, -9.7, -2.2), size, (int(20 / size) + 1, int(20 / size) + 1,
                                                 int(9 / size) + 1))
    centre = np.array([x, y, z])
    axis = cam.axis(yaw)
    every = np.arange(grid.n_voxels)
    brute = every[cam.visible(grid.centres(every) - centre, axis)]
    assert np.array_equal(voxels_in_view(cam, grid, centre, axis), brute)


def test_voxels_in_view_of_an_inclined_axis(rng):
    cam = Camera(fov_deg=40.0, delta_min=0.5, delta_max=9.0)
    grid = VoxelGrid((-10.0, -10.0, -10.0), 1.0, (20, 20, 20))
    every = np.arange(grid.n_voxels)
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        centre = rng.uniform(-3, 3, 3)
        brute = every[cam.visible(grid.centres(every) - centre, axis)]
        assert len(brute) > 0
        assert np.array_equal(voxels_in_view(cam, grid, centre, axis), brute)


def test_occluder_hides_what_is_behind_a_blocking_voxel():
    grid = VoxelGrid((0.0, 0.0, 0.0), 1.0, (10, 3, 3))
    wall = np.array([[5.5, 1.5, 1.5], [5.4, 1.6, 1.5]])  # two points: voxel (5, 1, 1) blocks
    occ = Occluder(grid, grid.flat(grid.voxel_index(wall)), 2)
    c = np.array([0.5, 1.5, 1.5])
    targets = np.array([[3.5, 1.5, 1.5], [5.5, 1.5, 1.5], [8.5, 1.5, 1.5], [8.5, 1.9, 1.2],
                        [8.5, 0.2, 1.5]])
    # in front: seen; the blocking voxel itself: seen; behind it: hidden; a slanted ray that is
    # at y in [1.725, 1.775], z in [1.29, 1.33] for x in [5, 6], inside the wall: hidden; one
    # that drops to the row y < 1 at x = 3.58, before the wall: seen
    assert list(occ.hidden(c, targets)) == [False, False, True, True, False]
    loose = Occluder(grid, grid.flat(grid.voxel_index(wall[:1])), 2)
    assert not loose.hidden(c, targets).any()
