"""One observation's per-voxel coverage descriptor (eq. 8).

For a visible point x_l in voxel v_k seen from camera centre c, the line c + u (x_l - c) enters
v_k's box at u_in and leaves it at u_out (slab test; u_in clamped to 0 when c is inside the box);
the penetration is p = (1 - u_in) / (u_out - u_in) in [0, 1], and psi_k is its mean over the
visible points of v_k.
"""

from dataclasses import dataclass
import math

import numpy as np

from viscover_ros.core.visibility import box_columns, view_box, view_mask, voxels_in_view

DEGENERATE_CHORD = 1e-12  # a chord shorter than this (in units of u) grazes an edge or corner
DEGENERATE_PENETRATION = 0.5  # ... and is given the value that keeps p(c) + p(2x - c) = 1
DENSE_BOX_FACTOR = 8  # bincount over the index box unless it exceeds this many voxels per item


@dataclass
class Observation:
    """What one camera pose contributes to the fused map.

    full: (F,) int64 sorted flat ids of voxels holding a visible point; psi: (F,) float64 their
    descriptor psi_k; empty: (E,) int64 sorted flat ids of voxels whose centre is visible but that
    hold no visible point; points: number of visible points in the grid.
    """

    full: np.ndarray
    psi: np.ndarray
    empty: np.ndarray
    points: int


def _penetrate(centre, points, grid):
    """Return (p (M,) float64, cell (3, M) int64, inside (M,) bool or None when all are inside).

    The slab test of eq. 8, arithmetic for arithmetic as SPEC.md writes it (so degenerate rays,
    a camera on a voxel face, say, come out as they do there), on (3, M) rows: numpy is slow on
    the short trailing axis of (M, 3) arrays and on reductions along it.
    """
    x = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3).T)
    o = grid.origin_array[:, None]
    c = np.asarray(centre, dtype=np.float64).reshape(3, 1)
    s = grid.size
    cellf = np.floor((x - o) / s)
    lo = cellf * s
    lo += o
    d = x - c
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        t1 = (lo - c) / d
        lo += s
        lo -= c
        t2 = np.divide(lo, d, out=lo)
        zero = d == 0
        # an axis the ray runs parallel to does not bound u (its own slab holds the ray)
        t_near = np.minimum(t1, t2)
        t_near[zero] = -np.inf
        t_far = np.maximum(t1, t2, out=t1)
        t_far[zero] = np.inf
        u_in = np.maximum(np.maximum(t_near[0], t_near[1]), t_near[2])
        np.minimum(np.maximum(u_in, 0.0, out=u_in), 1.0, out=u_in)
        u_out = np.minimum(np.minimum(t_far[0], t_far[1]), t_far[2])
        np.maximum(u_out, 1.0, out=u_out)
        chord = u_out - u_in
        p = np.where(chord > DEGENERATE_CHORD, (1.0 - u_in) / chord, DEGENERATE_PENETRATION)
    np.minimum(np.maximum(p, 0.0, out=p), 1.0, out=p)
    cell = cellf.astype(np.int64)
    m = x.shape[1]
    inside = None
    if m:
        lo = cell.min(axis=1)
        hi = cell.max(axis=1)
        if lo.min() < 0 or any(hi[k] >= n for k, n in enumerate(grid.dims)):
            inside = np.ones(m, dtype=bool)
            for k, n in enumerate(grid.dims):
                inside &= (cell[k] >= 0) & (cell[k] < n)
    return p, cell, inside


def penetration(centre, points, grid):
    """Return (penetration (M,) float64, voxel ids (M,) int64, in-grid mask (M,) bool).

    centre: (3,) [m] camera centre; points: (M, 3) [m]. Points outside the grid get penetration
    NaN and id -1 (SPEC.md: they are ignored).
    """
    p, cell, inside = _penetrate(centre, points, grid)
    ny, nz = grid.dims[1], grid.dims[2]
    ids = (cell[0] * ny + cell[1]) * nz + cell[2]
    if inside is None:
        return p, ids, np.ones(len(p), dtype=bool)
    ids[~inside] = -1
    p[~inside] = np.nan
    return p, ids, inside


def describe(centre, axis, points, grid, camera, occluder=None):
    """Return the Observation of visible points (M, 3) [m] seen from centre (3,) along axis (3,).

    The empty voxels are those of V^{p_i} (centre visible; with an occluder, not hidden) that
    hold none of the visible points.

    The per-voxel sums are bincounts over the index box that holds the view cone and the
    points' voxels (a box's C order is the grid's, so ids come out sorted); points spread far
    beyond the cone fall back to a sort.
    """
    c = np.asarray(centre, dtype=np.float64)
    p, cell, inside = _penetrate(c, points, grid)
    if inside is not None:
        p = p[inside]
        cell = cell[:, inside]
    m = len(p)
    v0, v1 = view_box(camera, grid, c, axis)
    has_view = all(b > a for a, b in zip(v0, v1))
    lo, hi = v0, v1
    if m:
        c_lo = cell.min(axis=1).tolist()
        c_hi = (cell.max(axis=1) + 1).tolist()
        if not has_view:
            lo, hi = c_lo, c_hi
        elif any(a < b for a, b in zip(c_lo, v0)) or any(a > b for a, b in zip(c_hi, v1)):
            lo = [min(a, b) for a, b in zip(c_lo, v0)]
            hi = [max(a, b) for a, b in zip(c_hi, v1)]
    elif not has_view:
        return Observation(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64),
                           0)
    shape = (hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])
    volume = shape[0] * shape[1] * shape[2]
    view_volume = math.prod(b - a for a, b in zip(v0, v1)) if has_view else 0
    if volume > DENSE_BOX_FACTOR * (view_volume + m):
        return _describe_sparse(c, axis, p, cell, grid, camera, occluder, m)
    to_grid, _ = box_columns(grid, lo, shape)
    local = ((cell[0] - lo[0]) * shape[1] + (cell[1] - lo[1])) * shape[2] + (cell[2] - lo[2])
    counts = np.bincount(local, minlength=volume)
    sums = np.bincount(local, weights=p, minlength=volume)
    full_local = np.flatnonzero(counts > 0)
    psi = sums[full_local] / counts[full_local]
    full = to_grid(full_local)
    if not has_view:
        return Observation(full, psi, np.zeros(0, dtype=np.int64), m)
    mask = view_mask(camera, grid, c, axis, v0, v1)
    if (lo, hi) == (v0, v1):
        seen = mask.reshape(-1)
    else:
        seen = np.zeros(shape, dtype=bool)
        seen[v0[0] - lo[0]:v1[0] - lo[0], v0[1] - lo[1]:v1[1] - lo[1],
             v0[2] - lo[2]:v1[2] - lo[2]] = mask
        seen = seen.reshape(-1)
    seen[full_local] = False
    empty = to_grid(np.flatnonzero(seen))
    if occluder is not None and len(empty):
        empty = empty[~occluder.hidden(c, grid.centres(empty))]
    return Observation(full, psi, empty, m)


def _describe_sparse(c, axis, p, cell, grid, camera, occluder, m):
    """Return the Observation by sorting voxel ids (points scattered far from the view cone)."""
    ids = (cell[0] * grid.dims[1] + cell[1]) * grid.dims[2] + cell[2]
    full, inverse, counts = np.unique(ids, return_inverse=True, return_counts=True)
    psi = np.bincount(inverse, weights=p, minlength=len(full)) / counts
    in_view = voxels_in_view(camera, grid, c, axis)
    empty = np.setdiff1d(in_view, full, assume_unique=True)
    if occluder is not None and len(empty):
        empty = empty[~occluder.hidden(c, grid.centres(empty))]
    return Observation(full, psi, empty, m)
