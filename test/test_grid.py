"""The voxel grid and the occupancy grid, and the map_server files they are written as."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from viscover_ros.core.grid import (
    build_occupancy,
    FREE,
    OccupancyGrid,
    OCCUPIED,
    UNKNOWN,
    VoxelGrid,
)
from viscover_ros.scene.bundle import write_bundle
from viscover_ros.scene.map_server import (
    image_to_occupancy,
    map_yaml,
    occupancy_to_image,
    read_pgm,
)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([0.05, 0.1, 0.25, 0.3, 0.7, 1.0, 1.3]), st.integers(-3000, 3000),
       st.sampled_from([0.0, 1e-17, -1e-17, 5e-16, -5e-16, 1e-9]),
       st.lists(st.floats(0, 20), min_size=3, max_size=3))
def test_covering_grid_holds_every_point(size, k, nudge, span):
    """Even a minimum within an ulp of the lattice lands in the grid (it once fell in voxel -1)."""
    low = k * size + nudge * max(1, abs(k))
    pts = np.array([[low, low, low], np.add(low, span)])
    grid = VoxelGrid.covering(pts, size)
    idx = grid.voxel_index(pts)
    assert grid.inside(idx).all(), (grid, idx)
    # the origin is on the lattice of multiples of size, and no voxel layer is wasted
    assert np.allclose(np.asarray(grid.origin) / size, np.round(np.asarray(grid.origin) / size),
                       atol=1e-6)
    assert np.all(idx[1] == np.asarray(grid.dims) - 1)
    assert np.all(idx[0] <= 1)


def test_voxel_of_a_point_on_a_face():
    grid = VoxelGrid((-1.0, 0.0, 0.0), 0.5, (4, 4, 4))
    pts = np.array([[-1.0, 0.0, 0.0], [-0.5, 0.5, 1.0], [-0.5000001, 0.4999999, 0.99]])
    assert grid.voxel_index(pts).tolist() == [[0, 0, 0], [1, 1, 2], [0, 0, 1]]
    assert grid.flat(np.array([1, 1, 2])) == (1 * 4 + 1) * 4 + 2
    assert grid.unflat(np.array([22])).tolist() == [[1, 1, 2]]
    assert grid.centres(np.array([22])).tolist() == [[-0.25, 0.75, 1.25]]


def test_occupancy_hand_computed():
    # a 4 x 3 column grid of 1 m cells from (0, 0); points: column (0, 0) has 2 in the band,
    # column (1, 0) 1 (not more than the threshold 1), column (2, 1) 3 but one above the band
    # and one below it, column (3, 2) a point on each side of the hull's corner
    grid = VoxelGrid((0.0, 0.0, -1.0), 1.0, (4, 3, 4))
    pts = np.array([
        [0.5, 0.5, 0.5], [0.2, 0.7, 1.9],
        [1.5, 0.5, 1.0],
        [2.5, 1.5, 1.0], [2.5, 1.5, 2.5], [2.5, 1.5, 0.1],
        [0.0, 0.0, 0.0], [4.0, 3.0, 0.0], [0.0, 3.0, 0.0], [4.0, 0.0, 0.0],
    ])
    occ = build_occupancy(pts, grid, 0.3, 2.0, 1)
    expected = np.full((4, 3), FREE)
    expected[0, 0] = OCCUPIED
    assert occ.cells.tolist() == expected.tolist()
    occ = build_occupancy(pts, grid, 0.3, 2.0, 0)
    expected[1, 0] = expected[2, 1] = OCCUPIED
    assert occ.cells.tolist() == expected.tolist()


def test_cells_outside_the_footprint_are_unknown_but_not_where_a_camera_stood():
    grid = VoxelGrid((0.0, 0.0, 0.0), 1.0, (6, 6, 3))
    # a triangle of points (0, 0), (5, 0), (0, 5): cells above the diagonal are outside
    pts = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    occ = build_occupancy(pts, grid, 0.3, 2.0, 1)
    centres = (np.arange(6) + 0.5)
    inside = (centres[:, None] + centres[None, :]) <= 5.0
    assert np.array_equal(occ.cells == FREE, inside)
    assert np.array_equal(occ.cells == UNKNOWN, ~inside)
    # a camera at (5.1, 5.1) stretches the hull to a quadrilateral whose right edge runs from
    # (5, 0) to (5.1, 5.1): the centre (5.5, 5.5) of the camera's own cell lies outside it, yet
    # where a camera stood is known ground; its neighbour (5, 4) (centre (5.5, 4.5)) stays
    # unknown
    occ = build_occupancy(pts, grid, 0.3, 2.0, 1, known_xy=np.array([[5.1, 5.1]]))
    assert occ.cells[5, 5] == FREE
    assert occ.cells[5, 4] == UNKNOWN
    assert occ.cells[4, 4] == FREE  # centre (4.5, 4.5) inside the enlarged hull


def test_inflation_grows_occupied_cells():
    grid = VoxelGrid((0.0, 0.0, 0.0), 1.0, (7, 7, 3))
    corners = np.array([[0.0, 0.0, 0.0], [7.0, 0.0, 0.0], [0.0, 7.0, 0.0], [7.0, 7.0, 0.0]])
    post = np.array([[3.5, 3.5, 1.0], [3.4, 3.6, 1.2]])
    occ = build_occupancy(np.vstack([corners, post]), grid, 0.3, 2.0, 1, inflate_radius=1.0)
    occupied = {tuple(c) for c in np.argwhere(occ.cells == OCCUPIED)}
    assert occupied == {(3, 3), (2, 3), (4, 3), (3, 2), (3, 4)}  # a disc of radius 1 cell


def _map_server_cells(img, doc):
    """map_server's trinary reading of a PGM (plain reference): occupancy = (255 - p) / 255
    (negate 0); above occupied_thresh occupied, below free_thresh free, else unknown."""
    occ = (255.0 - img.astype(float)) / 255.0
    cells = np.full(img.shape, UNKNOWN)
    cells[occ > doc['occupied_thresh']] = OCCUPIED
    cells[occ < doc['free_thresh']] = FREE
    return np.flipud(cells).T  # row 0 of the image is the top (largest y)


def test_map_files_read_back_as_written(rng, tmp_path):
    cells = rng.choice(np.array([FREE, OCCUPIED, UNKNOWN], dtype=np.int8), (9, 5))
    occ = OccupancyGrid(cells, (-2.0, 3.0), 0.5)
    grid = VoxelGrid((-2.0, 3.0, 0.0), 0.5, (9, 5, 2))
    write_bundle(tmp_path / 'b', np.zeros((1, 3)), grid, occ,
                 {'source': 'test', 'metres_per_unit': 1.0})
    img, _ = read_pgm(tmp_path / 'b' / 'map.pgm')
    doc = yaml.safe_load((tmp_path / 'b' / 'map.yaml').read_text())
    assert img.shape == (5, 9)
    assert doc['mode'] == 'trinary' and doc['resolution'] == 0.5
    assert doc['origin'] == [-2.0, 3.0, 0.0]
    # a map_server reading of the files gives back every cell, unknown ones included
    assert np.array_equal(_map_server_cells(img, doc), cells)
    back = image_to_occupancy(img, doc['origin'], doc['resolution'], doc['negate'],
                              doc['occupied_thresh'], doc['free_thresh'])
    assert np.array_equal(back.cells, cells)
    assert map_yaml(occ) == doc


def test_image_layout_row_zero_is_the_top():
    cells = np.full((3, 2), FREE, dtype=np.int8)
    cells[2, 1] = OCCUPIED  # the cell of largest x and largest y
    img = occupancy_to_image(OccupancyGrid(cells, (0.0, 0.0), 1.0))
    assert img.shape == (2, 3)
    assert img[0, 2] == 0 and (img == 254).sum() == 5


@pytest.mark.parametrize('xy, cell', [((0.0, 0.0), (2, 1)), ((-1.0, -0.5), (0, 0)),
                                      ((-0.0001, 0.4999), (1, 1))])
def test_cell_of_and_centre(xy, cell):
    occ = OccupancyGrid(np.zeros((4, 4), np.int8), (-1.0, -0.5), 0.5)
    assert tuple(occ.cell_of(xy)) == cell
    assert np.allclose(occ.cell_centre(cell), np.array([-1.0, -0.5]) + (np.array(cell) + 0.5)
                       * 0.5)


@pytest.mark.parametrize('offset', [0.25, 0.5])
def test_covering_grid_with_a_lattice_offset(offset, rng):
    points = rng.uniform(-7.3, 9.1, (200, 3))
    plain = VoxelGrid.covering(points, 1.5)
    grid = VoxelGrid.covering(points, 1.5, offset)
    frac = np.mod(np.asarray(grid.origin) / 1.5, 1.0)
    assert np.allclose(frac, offset, atol=1e-9)  # the lattice moved by offset voxels
    k = np.asarray(plain.origin) / 1.5
    assert np.allclose(k, np.round(k), atol=1e-9)  # without an offset: multiples of the edge
    idx = grid.voxel_index(points)
    assert grid.inside(idx).all()


def test_the_footprint_is_the_cells_whose_centre_a_triangulation_of_the_points_holds():
    # reference: point location in a Delaunay triangulation (the hull's interior and edges)
    from scipy.spatial import Delaunay

    from viscover_ros.core.grid import footprint_mask

    grid = VoxelGrid((-6.3, -5.1, 0.0), 0.7, (19, 16, 1))
    cx, cy = grid.cell_centre(np.arange(19), np.arange(16))
    query = np.stack(np.meshgrid(cx, cy, indexing='ij'), axis=-1).reshape(-1, 2)
    rng = np.random.default_rng(9)
    for _ in range(40):
        n = int(rng.integers(3, 60))
        pts = rng.uniform(-6.0, 6.0, (n, 2)) * rng.uniform(0.2, 1.0, 2)
        got = footprint_mask(pts, grid)
        expect = (Delaunay(pts).find_simplex(query) >= 0).reshape(19, 16)
        assert np.array_equal(got, expect)
        assert 0 < got.sum() < got.size
    # points on cell centres: the centres on the hull's edges are in
    lattice = np.array([grid.cell_centre(i, j) for i, j in ((2, 3), (12, 3), (2, 11), (12, 11))])
    inside = footprint_mask(lattice, grid)
    assert inside.sum() == 11 * 9 and inside[2:13, 3:12].all()
    assert not footprint_mask(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), grid).any()
