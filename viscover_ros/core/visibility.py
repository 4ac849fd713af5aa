"""The camera visibility model (eq. 3-7): field of view cone, focus and resolution ranges.

A robot pose is (x, y, yaw) on the plane z = 0; its camera's optical centre is at height
``camera_height`` and looks along d = (cos yaw, sin yaw, 0). A point x is visible when
angle(x - c, d) < fov / 2 and delta_min < |x - c| < delta_max; with occlusion on, also when the
segment c -> x crosses no blocking voxel before x's own voxel.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.spatial import cKDTree

N_HEADINGS = 8  # the set Theta: k * pi / 4
HEADINGS = np.arange(N_HEADINGS) * (2.0 * np.pi / N_HEADINGS)  # [rad]


@dataclass(frozen=True)
class Camera:
    """The visibility model. fov_deg: full cone angle [deg]; delta_min, delta_max [m];
    height: optical centre above the ground [m]."""

    fov_deg: float = 30.0
    delta_min: float = 1.0
    delta_max: float = 30.0
    height: float = 1.5

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters (fov_deg, delta_min, delta_max, camera_height)."""
        return cls(float(p['fov_deg']), float(p['delta_min']), float(p['delta_max']),
                   float(p['camera_height']))

    @property
    def cos_half_fov(self):
        """Return cos(fov / 2)."""
        return math.cos(math.radians(self.fov_deg) / 2.0)

    def centre(self, pose):
        """Return the optical centre (3,) [m] of robot pose (x, y, yaw)."""
        return np.array([float(pose[0]), float(pose[1]), self.height])

    @staticmethod
    def axis(yaw):
        """Return the optical axis (3,) of heading ``yaw`` [rad]."""
        return np.array([math.cos(yaw), math.sin(yaw), 0.0])

    def visible(self, rel, axis):
        """Return (M,) bool: which offsets rel = x - c (M, 3) [m] are visible along ``axis``.

        angle(rel, axis) < fov/2 is tested as rel . axis > cos(fov/2) |rel|, which also keeps a
        point on the axis (angle 0) visible, as SPEC.md reads the paper's "0 <".
        """
        rel = np.asarray(rel, dtype=np.float64)
        dist = np.sqrt(np.einsum('ij,ij->i', rel, rel))
        return ((rel @ axis) > self.cos_half_fov * dist) & (dist > self.delta_min) \
            & (dist < self.delta_max)

    def cone_bounds(self, centre, axis):
        """Return (lo, hi) (3,) of a box that holds the whole view cone from ``centre`` [m]."""
        half = math.radians(self.fov_deg) / 2.0
        lo = np.empty(3)
        hi = np.empty(3)
        for k in range(3):
            theta = math.acos(max(-1.0, min(1.0, float(axis[k]))))  # angle to +e_k
            up = 1.0 if theta <= half else math.cos(theta - half)
            down = -1.0 if theta + half >= math.pi else math.cos(theta + half)
            lo[k] = min(0.0, down)
            hi[k] = max(0.0, up)
        return centre + self.delta_max * lo, centre + self.delta_max * hi


def voxels_in_view(camera, grid, centre, axis):
    """Return the sorted flat ids (K,) int64 of voxels whose centre is visible (V^n of eq. 10).

    Only voxels inside the box around the view cone are tested.
    """
    lo, hi = camera.cone_bounds(centre, axis)
    o = grid.origin_array
    s = grid.size
    dims = np.asarray(grid.dims)
    i0 = np.clip(np.floor((lo - o) / s - 0.5).astype(np.int64), 0, dims)
    i1 = np.clip(np.ceil((hi - o) / s - 0.5).astype(np.int64) + 1, 0, dims)
    if np.any(i1 <= i0):
        return np.zeros(0, dtype=np.int64)
    axes = [np.arange(i0[k], i1[k]) for k in range(3)]
    rel = [o[k] + (axes[k] + 0.5) * s - centre[k] for k in range(3)]
    rx, ry, rz = np.meshgrid(*rel, indexing='ij')
    rel3 = np.stack([rx.ravel(), ry.ravel(), rz.ravel()], axis=1)
    ok = camera.visible(rel3, axis)
    ix, iy, iz = np.meshgrid(*axes, indexing='ij')
    flat = (ix.ravel() * grid.dims[1] + iy.ravel()) * grid.dims[2] + iz.ravel()
    return flat[ok]


class Occluder:
    """Blocking voxels (those holding at least ``min_points`` scene points) and ray marching."""

    def __init__(self, grid, point_voxels, min_points):
        counts = np.bincount(point_voxels, minlength=grid.n_voxels)
        self.grid = grid
        self.blocking = counts >= min_points

    def hidden(self, centre, targets):
        """Return (M,) bool: which targets (M, 3) [m] lie behind a blocking voxel seen from centre.

        A 3D DDA (Amanatides and Woo) walks every ray c -> x through the voxels it crosses, all
        rays at once; x is hidden when a blocking voxel comes before x's own voxel.
        """
        targets = np.asarray(targets, dtype=np.float64)
        m = len(targets)
        hidden = np.zeros(m, dtype=bool)
        if m == 0:
            return hidden
        g = self.grid
        o, s, dims = g.origin_array, g.size, np.asarray(g.dims)
        d = targets - centre
        cur = np.floor((centre - o) / s).astype(np.int64) * np.ones((m, 1), dtype=np.int64)
        goal = np.floor((targets - o) / s).astype(np.int64)
        step = np.where(d > 0, 1, -1)
        with np.errstate(divide='ignore', invalid='ignore'):
            nxt = o + (cur + (step > 0)) * s
            t_max = np.where(d != 0, (nxt - centre) / d, np.inf)
            t_delta = np.where(d != 0, s / np.abs(d), np.inf)
        active = np.ones(m, dtype=bool)
        nz = g.dims[2]
        ny = g.dims[1]
        for _ in range(int(np.abs(goal - cur).sum(axis=1).max()) + 3):
            if not active.any():
                break
            idx = np.flatnonzero(active)
            c = cur[idx]
            at_goal = np.all(c == goal[idx], axis=1)
            inside = np.all((c >= 0) & (c < dims), axis=1)
            flat = (c[:, 0] * ny + c[:, 1]) * nz + c[:, 2]
            block = np.zeros(len(idx), dtype=bool)
            block[inside] = self.blocking[flat[inside]]
            block &= ~at_goal
            hidden[idx[block]] = True
            done = at_goal | block
            tm = t_max[idx]
            ax = np.argmin(tm, axis=1)
            past = tm[np.arange(len(idx)), ax] > 1.0  # numerically past x: nothing in between
            done |= past
            active[idx[done]] = False
            go = idx[~done]
            ax = ax[~done]
            cur[go, ax] += step[go, ax]
            t_max[go, ax] += t_delta[go, ax]
        return hidden


class PointVisibility:
    """Which scene points a camera sees: a KD-tree range query, then the cone test.

    points: (N, 3) float64 [m]; occluder: an Occluder or None (occlusion off, the default).
    """

    def __init__(self, points, camera, occluder=None):
        self.points = np.asarray(points, dtype=np.float64)
        self.camera = camera
        self.occluder = occluder
        self.tree = cKDTree(self.points)

    def visible(self, pose):
        """Return the sorted indices (M,) int64 of the points visible from pose (x, y, yaw)."""
        c = self.camera.centre(pose)
        axis = self.camera.axis(pose[2])
        near = np.asarray(self.tree.query_ball_point(c, self.camera.delta_max), dtype=np.int64)
        near.sort()
        if len(near) == 0:
            return near
        ok = self.camera.visible(self.points[near] - c, axis)
        idx = near[ok]
        if self.occluder is not None and len(idx):
            idx = idx[~self.occluder.hidden(c, self.points[idx])]
        return idx
