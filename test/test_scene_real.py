"""Scenes built from the real BAL reconstructions, and an alignment round trip.

The ground is estimated here independently of the aligner: the 5th percentile of the heights of
the scene's points within 20 m (horizontally) of a camera. What was measured with it (default
parameters, camera_height 1.5 m):

- Trafalgar (21 cameras): the median camera stands 1.59 m above that ground (1.06x); the cameras
  stand on three levels (8 near the ground plane, 8 at ~1.5 m, 5 at ~3.1 m: the square, its
  terrace and steps), so only 13 of 21 (62%) are between 0.5x and 2.5x camera_height.
- Dubrovnik (16 cameras, clustered within ~4 m): the aligner's ground is the 5th percentile of
  only 31 points within 4.2 m of the cameras (a ledge); the wider ground around them lies about
  2.1 m lower, so the median camera stands 3.6 m above it (2.4x camera_height); 11 of 16 (69%)
  are between 0.5x and 2.5x. Which ground is the street cannot be told from the points alone.

The bounds below are set to hold for these measurements while still failing on a scale that is
off by a factor of two (or on an up axis that is off by more than a few degrees).
"""

import re

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
import yaml

from helpers import bal_text, DUBROVNIK, run_cli, TRAFALGAR
from viscover_ros.core.grid import FREE
from viscover_ros.scene.map_server import PGM_FREE, read_pgm
from viscover_ros.scene.model import Scene
from viscover_ros.scene.synth import synth_piazza

HEIGHT = 1.5  # camera_height default [m]
NEAR = 20.0  # "near the cameras" for the independent ground [m]

# scene fixture name, bounds on the median camera height above the independent ground
# (in units of camera_height), least fraction of cameras within [0.5, 2.5] camera_height
REAL = {
    'trafalgar': ((0.75, 1.35), 0.55),  # measured 1.06x, 62%
    'dubrovnik': ((1.0, 3.0), 0.55),  # measured 2.4x, 69%: the ground is ambiguous (above)
}


def independent_heights(scene):
    """Return each camera's height [m] above the 5th percentile of nearby point heights."""
    cams = scene.cameras.centres
    dist, _ = cKDTree(cams[:, :2]).query(scene.points[:, :2])
    near = scene.points[dist <= NEAR, 2]
    assert len(near) > 1000
    return cams[:, 2] - np.percentile(near, 5)


@pytest.mark.parametrize('name', sorted(REAL))
def test_cameras_stand_about_camera_height_above_the_ground(name, request):
    scene = request.getfixturevalue(name)
    (lo, hi), least = REAL[name]
    h = independent_heights(scene) / HEIGHT
    assert lo <= np.median(h) <= hi, np.round(h, 2)
    assert np.mean((h >= 0.5) & (h <= 2.5)) >= least, np.round(h, 2)


@pytest.mark.parametrize('name', sorted(REAL))
def test_cameras_image_up_is_vertical(name, request):
    scene = request.getfixturevalue(name)
    up = scene.cameras.up
    mean = up.mean(axis=0)
    # all cameras: Trafalgar 0.0 deg, Dubrovnik 3.9 deg (one portrait photo, 103 deg off, pulls
    # the plain mean; the aligner leaves it out)
    assert _angle(mean, [0, 0, 1]) < 5.0
    agree = up[_angles(up, [0, 0, 1]) < 45.0]
    assert len(agree) >= len(up) - 1
    assert scene.meta['cameras_agreeing_on_up'] == len(agree)
    assert _angle(agree.mean(axis=0), [0, 0, 1]) < 0.1


@pytest.mark.parametrize('name', sorted(REAL))
def test_free_space_where_the_cameras_stood(name, request):
    scene = request.getfixturevalue(name)
    cells = scene.occupancy.cell_of(scene.cameras.centres[:, :2])
    on_free = scene.occupancy.is_free(cells)
    # measured: every camera's cell is free (before the fix in build_occupancy, cameras on the
    # hull's boundary stood on unknown cells: 81% and 69%)
    assert on_free.mean() >= 0.9
    assert np.count_nonzero(scene.occupancy.cells == FREE) > 100


def _angle(a, b):
    return float(_angles(np.asarray(a)[None], b)[0])


def _angles(a, b):
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    cos = a @ b / (np.linalg.norm(a, axis=1) * np.linalg.norm(b))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


@pytest.mark.parametrize('source', [TRAFALGAR, DUBROVNIK], ids=['trafalgar', 'dubrovnik'])
def test_scene_build_and_info_print_the_figures(source, tmp_path):
    if not source.is_file():
        pytest.skip(f'{source} is not available')
    out = tmp_path / 'scene'
    rc, stdout, stderr = run_cli(['scene', 'build', source, '--out', out])
    assert rc == 0, stderr
    rc, info, stderr = run_cli(['scene', 'info', out])
    assert rc == 0, stderr
    figures = dict(re.findall(r'^\s+(\w+)\s+(.+)$', info, re.M))
    points = np.load(out / 'points.npy')
    img, _ = read_pgm(out / 'map.pgm')
    meta = yaml.safe_load((out / 'scene.yaml').read_text())
    assert int(figures['points']) == len(points)
    assert int(figures['cameras']) == len(np.load(out / 'cameras.npy'))
    assert int(figures['free_cells']) == int(np.count_nonzero(img == PGM_FREE))
    assert figures['dims'] == str(meta['dims'])
    assert int(figures['voxels']) == int(np.prod(meta['dims']))
    assert float(figures['metres_per_unit']) == pytest.approx(meta['metres_per_unit'])
    assert figures['source'] == str(source)
    extent = [float(v) for v in figures['extent_m'].strip('[]').split(',')]
    assert extent == pytest.approx(np.ptp(points, axis=0), abs=1e-3)
    assert re.search(rf'^\s+points\s+{len(points)}$', stdout, re.M)  # build printed it too


# --------------------------------------------------------------------- alignment round trip

def _umeyama(x, y):
    """Return (s, R, t) minimising |y - (s R x + t)| over points (N, 3) (Umeyama 1991)."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    u, d, vt = np.linalg.svd(yc.T @ xc / len(x))
    sign = np.eye(3)
    sign[2, 2] = np.sign(np.linalg.det(u @ vt))
    rot = u @ sign @ vt
    s = np.trace(np.diag(d) @ sign) / (xc ** 2).sum(axis=1).mean()
    return s, rot, my - s * rot @ mx


@pytest.fixture(scope='module')
def round_trips(tmp_path_factory):
    """Build the piazza under two random similarities; return (original points, cameras,
    [(similarity, recovered scene)])."""
    points, cams = synth_piazza(0)
    out = []
    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        rot = Rotation.random(random_state=seed).as_matrix()
        scale = float(np.exp(rng.uniform(np.log(0.1), np.log(10.0))))
        shift = rng.uniform(-100.0, 100.0, 3)
        folder = tmp_path_factory.mktemp(f'round_trip_{seed}')
        path = folder / 'problem-40-74812-pre.txt'
        path.write_text(bal_text(scale * points @ rot.T + shift, scale * cams.centres @ rot.T
                                 + shift, cams.up @ rot.T, cams.forward @ rot.T, n_obs=100))
        rc, _, stderr = run_cli(['scene', 'build', path, '--out', folder / 'scene'])
        assert rc == 0, stderr
        out.append(((scale, rot, shift), Scene.load(folder / 'scene')))
    return points, cams, out


def _recovered(points, similarity, scene):
    """Return (s, R, t, residual) of the fit from the original points to the recovered ones."""
    scale, rot, shift = similarity
    transformed = scale * points @ rot.T + shift
    matrix = np.array(scene.meta['transform'])
    mapped = transformed @ matrix[:3, :3].T + matrix[:3, 3]
    dist, idx = cKDTree(mapped).query(scene.points)
    assert dist.max() < 1e-6 * np.ptp(mapped)  # the bundle holds the input points, aligned
    s, r, t = _umeyama(points[idx], scene.points)
    residual = np.linalg.norm(scene.points - (s * points[idx] @ r.T + t), axis=1).max()
    return s, r, t, residual


def test_round_trip_recovers_up_within_the_cameras_tilt(round_trips):
    points, cams, builds = round_trips
    # SPEC's up is the normalised mean of the image-up axes: for the synthetic cameras (pitch
    # up to 14 deg) that mean is itself 1.08 deg off the vertical; that is the expected residual
    mean = cams.up.mean(axis=0)
    expected = _angle(mean, [0, 0, 1])
    assert 0.5 < expected < 1.5
    for similarity, scene in builds:
        s, r, t, residual = _recovered(points, similarity, scene)
        assert residual < 1e-6 * np.ptp(points)  # a similarity: no distortion
        tilt = _angle(r @ [0, 0, 1], [0, 0, 1])
        assert tilt == pytest.approx(expected, abs=0.01)
        # the recovered frame's up is exactly the rotated mean image-up
        assert _angle(r @ mean, [0, 0, 1]) < 1e-6


def test_round_trip_scale(round_trips):
    """The recovered scale of the piazza is right within 8%: the ground is the 5th percentile of
    the heights under the cameras, a mixture of pavement (z = 0, with 4 cm of noise) and the
    lowest facade features, and the synthetic cameras stand at 1.5 +- 0.05 m; measured 1.05x.
    (Before the piazza's pavement had enough points, the ground landed on the facade plinths and
    the scale was 1.43-1.49x; this bound fails on that.)"""
    points, _, builds = round_trips
    for similarity, scene in builds:
        s = _recovered(points, similarity, scene)[0]
        assert abs(s - 1.0) < 0.08, s
        # the scale the build reports is what maps input units to metres
        assert scene.metres_per_unit == pytest.approx(s / similarity[0], rel=1e-9)


def test_round_trip_scale_does_not_depend_on_the_input_frame(round_trips):
    """The footprint under the cameras is measured along their principal axes, not the raw
    frame's (whose per-axis extents once gave 1.43x in one heading and 1.49x in another)."""
    points, _, builds = round_trips
    scales = [_recovered(points, similarity, scene)[0] for similarity, scene in builds]
    assert scales[0] == pytest.approx(scales[1], rel=1e-6)
