"""One observation's per-voxel coverage descriptor (eq. 8).

For a visible point x_l in voxel v_k seen from camera centre c, the line c + u (x_l - c) enters
v_k's box at u_in and leaves it at u_out (slab test; u_in clamped to 0 when c is inside the box);
the penetration is p = (1 - u_in) / (u_out - u_in) in [0, 1], and psi_k is its mean over the
visible points of v_k.
"""

from dataclasses import dataclass

import numpy as np

from viscover_ros.core.visibility import voxels_in_view

DEGENERATE_CHORD = 1e-12  # a chord shorter than this (in units of u) grazes an edge or corner
DEGENERATE_PENETRATION = 0.5  # ... and is given the value that keeps p(c) + p(2x - c) = 1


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


def penetration(centre, points, grid):
    """Return (penetration (M,) float64, voxel ids (M,) int64, in-grid mask (M,) bool).

    centre: (3,) [m] camera centre; points: (M, 3) [m]. Points outside the grid get penetration
    NaN and id -1 (SPEC.md: they are ignored).
    """
    x = np.asarray(points, dtype=np.float64)
    c = np.asarray(centre, dtype=np.float64)
    idx = grid.voxel_index(x)
    inside = grid.inside(idx)
    lo = grid.origin_array + idx * grid.size
    hi = lo + grid.size
    d = x - c
    with np.errstate(divide='ignore', invalid='ignore'):
        t1 = (lo - c) / d
        t2 = (hi - c) / d
    zero = d == 0
    # an axis the ray runs parallel to does not bound u (the point's own slab holds the ray)
    t_near = np.where(zero, -np.inf, np.minimum(t1, t2))
    t_far = np.where(zero, np.inf, np.maximum(t1, t2))
    u_in = np.clip(t_near.max(axis=1), 0.0, 1.0)
    u_out = np.maximum(t_far.min(axis=1), 1.0)
    chord = u_out - u_in
    with np.errstate(divide='ignore', invalid='ignore'):
        p = np.where(chord > DEGENERATE_CHORD, (1.0 - u_in) / chord, DEGENERATE_PENETRATION)
    p = np.clip(p, 0.0, 1.0)
    ids = np.full(len(x), -1, dtype=np.int64)
    ids[inside] = grid.flat(idx[inside])
    p[~inside] = np.nan
    return p, ids, inside


def describe(centre, axis, points, grid, camera, occluder=None):
    """Return the Observation of visible points (M, 3) [m] seen from centre (3,) along axis (3,).

    The empty voxels are those of V^{p_i} (centre visible; with an occluder, not hidden) that
    hold none of the visible points.
    """
    p, ids, inside = penetration(centre, points, grid)
    p = p[inside]
    ids = ids[inside]
    if len(ids):
        full, inverse, counts = np.unique(ids, return_inverse=True, return_counts=True)
        psi = np.bincount(inverse, weights=p, minlength=len(full)) / counts
    else:
        full = np.zeros(0, dtype=np.int64)
        psi = np.zeros(0, dtype=np.float64)
    in_view = voxels_in_view(camera, grid, centre, axis)
    if occluder is not None and len(in_view):
        in_view = in_view[~occluder.hidden(centre, grid.centres(in_view))]
    empty = np.setdiff1d(in_view, full, assume_unique=True)
    return Observation(full, psi, empty, int(len(ids)))
