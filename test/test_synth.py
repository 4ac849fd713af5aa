"""The synthetic piazza: deterministic for a seed, and the committed maps/piazza is seed 0."""

import numpy as np

from helpers import REPO
from viscover_ros.core import params as P
from viscover_ros.scene.model import Scene, synth_scene
from viscover_ros.scene.synth import HALF_X, HALF_Y, synth_piazza


def test_same_seed_same_piazza_other_seed_other_piazza():
    a_pts, a_cams = synth_piazza(3)
    b_pts, b_cams = synth_piazza(3)
    c_pts, c_cams = synth_piazza(4)
    assert np.array_equal(a_pts, b_pts)
    assert np.array_equal(a_cams.as_array(), b_cams.as_array())
    assert a_pts.shape != c_pts.shape or not np.array_equal(a_pts, c_pts)
    assert not np.array_equal(a_cams.as_array(), c_cams.as_array())


def test_piazza_is_a_metric_z_up_square():
    pts, cams = synth_piazza(0)
    assert pts.dtype == np.float64 and pts.shape[1] == 3 and len(pts) > 50000
    # cameras at eye height inside the square, image-up near vertical, looking level-ish
    assert np.all(np.abs(cams.centres[:, 2] - 1.5) < 0.3)
    assert np.all(np.abs(cams.centres[:, 0]) < HALF_X) and np.all(np.abs(cams.centres[:, 1])
                                                                   < HALF_Y)
    assert np.allclose(np.linalg.norm(cams.up, axis=1), 1) and np.all(cams.up[:, 2] > 0.95)
    assert np.allclose(np.einsum('ij,ij->i', cams.up, cams.forward), 0, atol=1e-12)
    # the pavement is at z = 0 (noise 4 cm): the lowest points, bar the strays
    assert abs(np.percentile(pts[:, 2], 1)) < 0.1


def test_committed_piazza_is_seed_zero(piazza):
    fresh = synth_scene(0, P.defaults())
    assert np.array_equal(piazza.points, fresh.points)
    assert piazza.grid == fresh.grid
    assert piazza.occupancy.origin == fresh.occupancy.origin
    assert piazza.occupancy.resolution == fresh.occupancy.resolution
    assert np.array_equal(piazza.occupancy.cells, fresh.occupancy.cells)
    assert np.array_equal(piazza.cameras.as_array(), fresh.cameras.as_array())
    # the bundle keeps the unknown cells outside the footprint (it once reloaded them as free)
    assert np.count_nonzero(piazza.occupancy.cells == -1) > 0


def test_bundle_round_trip_keeps_every_cell(tmp_path, piazza):
    piazza.save(tmp_path / 'p')
    back = Scene.load(tmp_path / 'p')
    assert np.array_equal(back.occupancy.cells, piazza.occupancy.cells)
    assert np.array_equal(back.points, piazza.points)
    assert back.grid == piazza.grid
    assert (REPO / 'maps' / 'piazza' / 'map.yaml').read_text() == \
        (tmp_path / 'p' / 'map.yaml').read_text()
