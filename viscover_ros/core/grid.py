"""The voxel grid over a scene and the 2D occupancy grid the robots drive on.

Index conventions: a voxel is ``(ix, iy, iz)``; flat voxel ids are C-order over ``dims``
(z fastest). Occupancy cells are the ``(ix, iy)`` columns of the voxel grid, stored as
``cells[ix, iy]`` (x first); the ROS message layout (row-major, x fastest) is made in convert.py.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from viscover_ros.util.errors import SceneError

FREE = 0  # OccupancyGrid value of a free cell
OCCUPIED = 100  # OccupancyGrid value of an occupied cell
UNKNOWN = -1  # OccupancyGrid value of a cell outside the scene's footprint

MAX_VOXELS = 2**31 - 1  # flat ids are int64 but per-voxel counters are sized by this


@dataclass(frozen=True)
class VoxelGrid:
    """A regular grid of cubic voxels.

    origin: (3,) float [m], the corner of voxel (0, 0, 0); size: edge s [m];
    dims: (3,) int, (nx, ny, nz).
    """

    origin: tuple
    size: float
    dims: tuple

    def __post_init__(self):
        object.__setattr__(self, 'origin', tuple(float(v) for v in self.origin))
        object.__setattr__(self, 'size', float(self.size))
        object.__setattr__(self, 'dims', tuple(int(v) for v in self.dims))
        if not (self.size > 0 and math.isfinite(self.size)):
            raise SceneError(f'voxel size must be positive, got {self.size}')
        if len(self.dims) != 3 or min(self.dims) < 1:
            raise SceneError(f'voxel grid dims must be 3 positive integers, got {self.dims}')
        if self.n_voxels > MAX_VOXELS:
            raise SceneError(f'voxel grid {self.dims} has {self.n_voxels} voxels, more than '
                             f'{MAX_VOXELS}; use a larger voxel size')

    @classmethod
    def covering(cls, points, size, offset=0.0):
        """Return the grid of voxel edge ``size`` [m] whose lattice holds every point.

        The lattice is aligned to multiples of ``size`` from the map origin, shifted by
        ``offset`` voxels along x, y and z, so a cell centre sits at ``(k + offset + 0.5) *
        size``. points: (N, 3) float64 [m].
        """
        points = np.asarray(points, dtype=np.float64)
        mn = points.min(axis=0)
        off = float(offset)
        k = np.floor(mn / size - off)
        # (k + off) * size can round above a minimum within an ulp of the lattice, which would
        # leave that point in voxel -1: step one voxel down there
        lo = np.where((k + off) * size > mn, (k - 1 + off) * size, (k + off) * size)
        hi = points.max(axis=0)
        with np.errstate(over='ignore', invalid='ignore'):
            span = np.floor((hi - lo) / size) + 1  # float: 1e12 m / 1 m must not wrap in int64
        if not np.all(np.isfinite(span)) or math.prod(float(v) for v in span) > MAX_VOXELS:
            raise SceneError(
                f'the points span {" x ".join(f"{v:.3g}" for v in hi - lo)} m, which needs '
                f'{" x ".join(f"{v:.3g}" for v in span)} voxels of {size:g} m, more than '
                f'{MAX_VOXELS}; use a larger voxel size (or crop the cloud)')
        return cls(tuple(lo), size, tuple(int(v) for v in span))

    @property
    def n_voxels(self):
        """Return nx * ny * nz (Python integers: no int64 wrap-around for absurd dims)."""
        return math.prod(self.dims)

    @property
    def origin_array(self):
        """Return the origin as a (3,) float64 array [m]."""
        return np.asarray(self.origin, dtype=np.float64)

    @property
    def extent(self):
        """Return the (3,) size of the grid box [m]."""
        return np.asarray(self.dims, dtype=np.float64) * self.size

    def voxel_index(self, points):
        """Return floor((x - o) / s) for points (N, 3) [m] as (N, 3) int64 (may be outside)."""
        return np.floor((np.asarray(points, dtype=np.float64) - self.origin_array)
                        / self.size).astype(np.int64)

    def inside(self, idx):
        """Return (N,) bool: which voxel indices (N, 3) lie in the grid."""
        idx = np.asarray(idx)
        return np.all((idx >= 0) & (idx < np.asarray(self.dims)), axis=-1)

    def flat(self, idx):
        """Return the flat ids (N,) int64 of in-grid voxel indices (N, 3)."""
        idx = np.asarray(idx, dtype=np.int64)
        nx, ny, nz = self.dims
        return (idx[..., 0] * ny + idx[..., 1]) * nz + idx[..., 2]

    def unflat(self, flat):
        """Return voxel indices (N, 3) int64 of flat ids (N,)."""
        return np.stack(np.unravel_index(np.asarray(flat, dtype=np.int64), self.dims), axis=-1)

    def centres(self, flat):
        """Return voxel centres (N, 3) [m] of flat ids (N,)."""
        return self.origin_array + (self.unflat(flat) + 0.5) * self.size

    def cell_centre(self, ix, iy):
        """Return the (x, y) [m] centre of occupancy cell(s) ``(ix, iy)``."""
        return (self.origin[0] + (np.asarray(ix) + 0.5) * self.size,
                self.origin[1] + (np.asarray(iy) + 0.5) * self.size)

    def cell_of(self, xy):
        """Return the (ix, iy) int64 cell holding planar point(s) xy (..., 2) [m]."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.floor((xy - self.origin_array[:2]) / self.size).astype(np.int64)

    def to_dict(self):
        """Return the scene.yaml fields of the grid."""
        return {'voxel_size': self.size, 'origin': list(self.origin), 'dims': list(self.dims)}


@dataclass
class OccupancyGrid:
    """The 2D navigation grid: the (x, y) columns of a voxel grid.

    cells: (nx, ny) int8 of FREE, OCCUPIED or UNKNOWN; origin: (x, y) [m] of cell (0, 0)'s
    corner; resolution: cell edge [m].
    """

    cells: np.ndarray
    origin: tuple
    resolution: float

    @property
    def shape(self):
        """Return (nx, ny)."""
        return self.cells.shape

    @property
    def free(self):
        """Return (nx, ny) bool of free cells."""
        return self.cells == FREE

    def cell_of(self, xy):
        """Return the (..., 2) int64 cell index of planar point(s) xy [m]."""
        return np.floor((np.asarray(xy, dtype=np.float64) - np.asarray(self.origin))
                        / self.resolution).astype(np.int64)

    def cell_centre(self, cell):
        """Return the (..., 2) centre [m] of cell index(es) (..., 2)."""
        cell = np.asarray(cell, dtype=np.float64)
        return np.asarray(self.origin) + (cell + 0.5) * self.resolution

    def in_bounds(self, cell):
        """Return (...,) bool: which cell indices (..., 2) lie in the grid."""
        cell = np.asarray(cell)
        return np.all((cell >= 0) & (cell < np.asarray(self.shape)), axis=-1)

    def is_free(self, cell):
        """Return (...,) bool: which cell indices are in the grid and free."""
        cell = np.asarray(cell, dtype=np.int64)
        ok = self.in_bounds(cell)
        out = np.zeros(ok.shape, dtype=bool)
        c = cell[ok]
        out[ok] = self.cells[c[..., 0], c[..., 1]] == FREE
        return out


HULL_TOLERANCE = 1e-9  # [m per m of coordinate] a cell centre this close outside the hull is in


def footprint_mask(points_xy, grid):
    """Return (nx, ny) bool: cells whose centre lies in the convex hull of points_xy (N, 2) [m].

    The hull's edges (Qhull, O(N log N)) are half-planes n . x + c <= 0, tested on every cell
    centre one edge at a time: a hull has tens of edges, where a triangulation of millions of
    points (a point location per cell) took minutes. A centre on an edge, up to rounding, is in.
    """
    nx, ny = grid.dims[0], grid.dims[1]
    cx, cy = grid.cell_centre(np.arange(nx), np.arange(ny))
    pts = np.asarray(points_xy, dtype=np.float64)
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return np.zeros((nx, ny), dtype=bool)
    tol = HULL_TOLERANCE * max(1.0, float(np.abs(pts).max()))
    inside = np.ones((nx, ny), dtype=bool)
    for a, b, c in hull.equations:
        inside &= (a * cx)[:, None] + (b * cy + c)[None, :] <= tol
    return inside


def build_occupancy(points, grid, obstacle_min_z, obstacle_max_z, occupied_threshold,
                    inflate_radius=0.0, known_xy=None):
    """Derive the occupancy grid of a scene (the paper's footnote 6).

    A cell is occupied when the points of its column with height in
    [obstacle_min_z, obstacle_max_z] [m] number more than ``occupied_threshold``; cells outside
    the convex hull of the points' (x, y) and of ``known_xy`` (K, 2) [m] (where the cameras stood)
    are unknown; occupied cells are grown by ``inflate_radius`` [m]. Counting points by height
    is the voxel formulation of SPEC.md when the band's bounds are voxel faces, and stays
    faithful when they are not.
    points: (N, 3) float64 [m]. Returns an OccupancyGrid.
    """
    points = np.asarray(points, dtype=np.float64)
    nx, ny = grid.dims[0], grid.dims[1]
    band = points[(points[:, 2] >= obstacle_min_z) & (points[:, 2] <= obstacle_max_z)]
    counts = np.zeros((nx, ny), dtype=np.int64)
    if len(band):
        cell = grid.cell_of(band[:, :2])
        ok = (cell[:, 0] >= 0) & (cell[:, 0] < nx) & (cell[:, 1] >= 0) & (cell[:, 1] < ny)
        np.add.at(counts, (cell[ok, 0], cell[ok, 1]), 1)
    occupied = counts > occupied_threshold
    if inflate_radius > 0 and occupied.any():
        r = int(np.ceil(inflate_radius / grid.size))
        ax = np.arange(-r, r + 1) * grid.size
        disk = (ax[:, None] ** 2 + ax[None, :] ** 2) <= inflate_radius ** 2
        occupied = ndimage.binary_dilation(occupied, structure=disk)
    hull_xy = points[:, :2] if known_xy is None else np.vstack([points[:, :2], known_xy])
    inside = footprint_mask(hull_xy, grid)
    if known_xy is not None and len(known_xy):
        # where a camera stood is known ground, even when its cell's centre falls just outside
        # the hull (a camera on the hull's boundary)
        kc = grid.cell_of(np.asarray(known_xy, dtype=np.float64)[:, :2])
        ok = (kc[:, 0] >= 0) & (kc[:, 0] < nx) & (kc[:, 1] >= 0) & (kc[:, 1] < ny)
        inside[kc[ok, 0], kc[ok, 1]] = True
    cells = np.full((nx, ny), UNKNOWN, dtype=np.int8)
    cells[inside] = FREE
    cells[occupied] = OCCUPIED
    return OccupancyGrid(cells, (grid.origin[0], grid.origin[1]), grid.size)
