"""The camera visibility model (eq. 3-7): field of view cone, focus and resolution ranges.

A robot pose is (x, y, yaw) on the plane z = 0; its camera's optical centre is at height
``camera_height`` and looks along d = (cos yaw, sin yaw, 0). A point x is visible when
angle(x - c, d) < fov / 2 and delta_min < |x - c| < delta_max; with occlusion on, also when the
segment c -> x crosses no blocking voxel before x's own voxel.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np

N_HEADINGS = 8  # the set Theta: k * pi / 4
BUCKETS_PER_RANGE = 12  # planar point buckets per delta_max (PointVisibility)
MAX_BUCKETS = 2**22  # ... at most this many (larger buckets on huge extents)
SQRT_HALF = math.sqrt(0.5)  # half-diagonal of a unit square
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

    def frustum(self, pose, sides=12):
        """Return line segments (K, 2, 3) [m] drawing the view cone of robot pose (x, y, yaw).

        The cone between delta_min and delta_max: ``sides`` rays from the near rim to the far
        rim, and both rims as polygons of ``sides`` edges (RViz's LINE_LIST takes them as they
        are). The cone is the visibility test's, so what is drawn is what is seen.
        """
        c, d = self.centre(pose), self.axis(float(pose[2]))
        u = np.array([-d[1], d[0], 0.0])  # left of the axis, horizontal
        w = np.cross(d, u)  # up
        half = math.radians(self.fov_deg) / 2.0
        a = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
        rays = (math.cos(half) * d[None, :] + math.sin(half) * (
            np.cos(a)[:, None] * u[None, :] + np.sin(a)[:, None] * w[None, :]))
        near = c + self.delta_min * rays
        far = c + self.delta_max * rays
        nxt = np.roll(np.arange(sides), -1)
        return np.concatenate([np.stack([near, far], axis=1),
                               np.stack([near, near[nxt]], axis=1),
                               np.stack([far, far[nxt]], axis=1)])

    def cone_bounds(self, centre, axis):
        """Return (lo, hi) (3,) of a box that holds the whole view cone from ``centre`` [m]."""
        lo, hi = self._cone_extent(axis)
        return centre + self.delta_max * np.array(lo), centre + self.delta_max * np.array(hi)

    def _cone_extent(self, axis):
        """Return (lo, hi), 3 floats each: the cone's box around the centre, in delta_max."""
        half = math.radians(self.fov_deg) / 2.0
        lo, hi = [], []
        for k in range(3):
            theta = math.acos(max(-1.0, min(1.0, float(axis[k]))))  # angle to +e_k
            up = 1.0 if theta <= half else math.cos(theta - half)
            down = -1.0 if theta + half >= math.pi else math.cos(theta + half)
            lo.append(min(0.0, down))
            hi.append(max(0.0, up))
        return lo, hi


def view_box(camera, grid, centre, axis):
    """Return (i0, i1), tuples of 3 ints: the voxel index box [i0, i1) around the view cone.

    Every voxel whose centre can be visible from ``centre`` [m] along ``axis`` lies in it; the
    box is clipped to the grid and may be empty (i1 <= i0 on some axis).
    """
    lo, hi = camera._cone_extent(axis)
    r = camera.delta_max
    o = grid.origin
    s = grid.size
    i0, i1 = [], []
    for k, n in enumerate(grid.dims):
        c = float(centre[k])
        i0.append(min(max(math.floor((c + r * lo[k] - o[k]) / s - 0.5), 0), n))
        i1.append(min(max(math.ceil((c + r * hi[k] - o[k]) / s - 0.5) + 1, 0), n))
    return tuple(i0), tuple(i1)


@functools.lru_cache(maxsize=16)
def _centre_coordinates(origin, size, dims):
    """Return the voxel centre coordinates along each axis: (i + 0.5) s + o, i < n [m]."""
    out = []
    for o, n in zip(origin, dims):
        a = (np.arange(n) + 0.5) * size + o
        a.flags.writeable = False
        out.append(a)
    return tuple(out)


def view_mask(camera, grid, centre, axis, i0, i1):
    """Return (b0, b1, b2) bool over the index box [i0, i1): which voxel centres are visible.

    The test is Camera.visible's, evaluated on the box by broadcasting: the per-axis offsets
    of the voxel centres are separable, so no (K, 3) array of offsets is ever formed. For a
    horizontal axis (every robot camera), a column whose (x, y) offset already fails the cone
    or the far limit fails for every z (the dot product does not depend on z, the distance only
    grows, and rounding is monotone), so only the columns inside the planar wedge are tested.
    """
    axes = _centre_coordinates(grid.origin, grid.size, grid.dims)
    rel = [axes[k][i0[k]:i1[k]] - float(centre[k]) for k in range(3)]
    cos_half = camera.cos_half_fov
    dot_xy = (rel[0] * axis[0])[:, None] + (rel[1] * axis[1])[None, :]
    sq_xy = (rel[0] * rel[0])[:, None] + (rel[1] * rel[1])[None, :]
    sq_z = rel[2] * rel[2]
    if axis[2] != 0:
        dot = dot_xy[:, :, None] + (rel[2] * axis[2])[None, None, :]
        dist = np.sqrt(sq_xy[:, :, None] + sq_z[None, None, :])
        ok = dot > cos_half * dist
        ok &= dist > camera.delta_min
        ok &= dist < camera.delta_max
        return ok
    dist_xy = np.sqrt(sq_xy)
    cols = np.flatnonzero((dot_xy > cos_half * dist_xy) & (dist_xy < camera.delta_max))
    ok = np.zeros((dot_xy.size, len(rel[2])), dtype=bool)
    if len(cols):
        # rel . axis = dot_xy + rel_z * 0 = dot_xy exactly, the same for every z
        dist = np.add(sq_xy.reshape(-1)[cols][:, None], sq_z[None, :])
        np.sqrt(dist, out=dist)
        sub = dist < camera.delta_max
        sub &= dist > camera.delta_min
        dist *= cos_half
        sub &= dot_xy.reshape(-1)[cols][:, None] > dist
        ok[cols] = sub
    return ok.reshape(dot_xy.shape + (len(rel[2]),))


def box_ids(grid, i0, shape, local):
    """Return the flat grid ids (K,) int64 of box-local C-order ids (K,) of the box at i0.

    A box's C order and the grid's agree, so sorted local ids give sorted grid ids.
    """
    return box_columns(grid, i0, shape)[0](local)


def box_columns(grid, i0, shape):
    """Return (to_grid, base): a function mapping box-local ids to grid ids, and its table.

    base (shape[0] * shape[1],) int64 holds the grid id of each box column's lowest voxel.
    """
    ny, nz = grid.dims[1], grid.dims[2]
    base = ((np.arange(i0[0], i0[0] + shape[0]) * ny)[:, None]
            + np.arange(i0[1], i0[1] + shape[1])[None, :]).reshape(-1) * nz + i0[2]
    b2 = int(shape[2])

    def to_grid(local):
        col, z = np.divmod(np.asarray(local, dtype=np.int64), b2)
        return base[col] + z

    return to_grid, base


def voxels_in_view(camera, grid, centre, axis):
    """Return the sorted flat ids (K,) int64 of voxels whose centre is visible (V^n of eq. 10).

    Only voxels inside the box around the view cone are tested.
    """
    i0, i1 = view_box(camera, grid, centre, axis)
    if any(b <= a for a, b in zip(i0, i1)):
        return np.zeros(0, dtype=np.int64)
    ok = view_mask(camera, grid, centre, axis, i0, i1)
    return box_ids(grid, i0, ok.shape, np.flatnonzero(ok))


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
    """Which scene points a camera sees: the points of the planar buckets the view can reach,
    then the cone test.

    points: (N, 3) float64 [m]; occluder: an Occluder or None (occlusion off, the default).
    The points are bucketed once on a planar grid of BUCKETS_PER_RANGE cells per delta_max.
    A robot's camera axis is horizontal, so a visible point's planar offset q from the camera
    lies in the planar sector of radius delta_max and half-angle fov / 2 (q . d = (x - c) . d
    > cos(fov / 2) |x - c| >= cos(fov / 2) |q|); a bucket can hold one only if its centre p
    passes the same test loosened by the bucket's half-diagonal r: |p| <= delta_max + r and
    p . d >= (|p| - r) cos(fov / 2) - r. The exact cone test then runs on those points only.
    """

    def __init__(self, points, camera, occluder=None):
        self.points = np.asarray(points, dtype=np.float64)
        self.camera = camera
        self.occluder = occluder
        n = len(self.points)
        self.bucket = max(camera.delta_max / BUCKETS_PER_RANGE, 1e-6)
        if n:
            lo = self.points[:, :2].min(axis=0)
            hi = self.points[:, :2].max(axis=0)
            shape = np.floor((hi - lo) / self.bucket).astype(np.int64) + 1
            while int(shape[0]) * int(shape[1]) > MAX_BUCKETS:
                self.bucket *= 2.0
                shape = np.floor((hi - lo) / self.bucket).astype(np.int64) + 1
        else:
            lo, shape = np.zeros(2), np.ones(2, dtype=np.int64)
        self.lo = lo
        self.shape = (int(shape[0]), int(shape[1]))
        ids = np.zeros(n, dtype=np.int64)
        for k in range(2):  # column by column: no (N, 2) temporaries
            col = self.points[:, k] - lo[k]
            col /= self.bucket
            np.floor(col, out=col)
            np.clip(col, 0, self.shape[k] - 1, out=col)
            if k == 0:
                ids += col.astype(np.int64) * self.shape[1]
            else:
                ids += col.astype(np.int64)
        del col
        order = np.argsort(ids, kind='stable')
        # int32 halves the one array kept per point (indices are converted when returned)
        self.order = order.astype(np.int32) if n < 2**31 else order
        del order
        self.starts = np.concatenate([[0], np.cumsum(np.bincount(
            ids, minlength=self.shape[0] * self.shape[1]))])

    def candidates(self, pose):
        """Return the indices (K,) int64 of the points in the buckets the view from pose reaches.

        A superset of the visible points (unsorted).
        """
        cam = self.camera
        r_max = cam.delta_max
        b = self.bucket
        reach = r_max + b  # a bucket centre within this of the camera, on each axis
        x, y = float(pose[0]), float(pose[1])
        i0 = max(math.floor((x - reach - self.lo[0]) / b), 0)
        i1 = min(math.floor((x + reach - self.lo[0]) / b) + 1, self.shape[0])
        j0 = max(math.floor((y - reach - self.lo[1]) / b), 0)
        j1 = min(math.floor((y + reach - self.lo[1]) / b) + 1, self.shape[1])
        if i1 <= i0 or j1 <= j0:
            return np.zeros(0, dtype=np.int64)
        px = self.lo[0] + (np.arange(i0, i1) + 0.5) * b - x
        py = self.lo[1] + (np.arange(j0, j1) + 0.5) * b - y
        half_diag = b * SQRT_HALF * (1.0 + 1e-9) + 1e-9  # a hair more, for rounding
        dist = np.hypot(px[:, None], py[None, :])
        along = px[:, None] * math.cos(pose[2]) + py[None, :] * math.sin(pose[2])
        ok = (dist <= r_max + half_diag) & (
            along >= (dist - half_diag) * cam.cos_half_fov - half_diag)
        a, c = np.nonzero(ok)
        cells = (a + i0) * self.shape[1] + (c + j0)
        first = self.starts[cells]
        count = self.starts[cells + 1] - first
        total = int(count.sum())
        if total == 0:
            return np.zeros(0, dtype=np.int64)
        # the concatenation of the ranges [first, first + count), without a Python loop
        shift = np.repeat(first - (np.cumsum(count) - count), count)
        return self.order[np.arange(total) + shift].astype(np.int64)

    def visible(self, pose):
        """Return the sorted indices (M,) int64 of the points visible from pose (x, y, yaw)."""
        c = self.camera.centre(pose)
        axis = self.camera.axis(pose[2])
        near = self.candidates(pose)
        if len(near) == 0:
            return near
        # each point's test is its own (row-wise arithmetic), so sort only what passes it
        idx = near[self.camera.visible(self.points[near] - c, axis)]
        idx.sort()
        if self.occluder is not None and len(idx):
            idx = idx[~self.occluder.hidden(c, self.points[idx])]
        return idx
