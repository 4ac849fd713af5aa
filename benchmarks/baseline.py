"""A plain implementation of SPEC.md: the reference that `viscover bench` measures against.

Nothing here is clever, and that is the point: every figure of the benchmark is printed beside
the same work done the straightforward way, and test/test_bench_agreement.py checks that both
give the same fused map and the same rewards and decisions.

- Visibility (eq. 3-7): the angle between x - c and the optical axis is computed with arccos
  and compared with fov / 2, the distance with the focus and resolution limits.
- The descriptor (eq. 8): a Python loop over the visible points, a slab test per point, the
  penetrations collected per voxel in a dict; the empty voxels are found by testing every
  voxel centre of the grid against the view cone.
- Fusion (eq. 9): a dict voxel id -> [n_k, sum of psi_k] and a set of voxels seen empty.
- Reward (eq. 10-13): per candidate, every voxel centre of the grid is tested against the
  candidate's view cone and the gains delta_k of the visible ones are summed.
- Decision (eq. 14): the free cells of the local grid (or of the whole map) that a 4-connected
  flood fill reaches from the robot's cell, times the 8 headings; straight-line travel plus
  rotation cost; the argmax of alpha * rew - moveCost. With reward_scale ``view`` (the default)
  rew is divided by what a view of only unseen voxels is worth: lim_cov times the number of
  voxel centres a camera at a cell centre sees, counted on the grid's layers extended
  sideways without end, averaged over the 8 headings.

This file imports numpy only; it takes the scene's grids as plain attributes (origin, size,
dims; free cells) so that it shares no code with the fast path it checks.
"""

from collections import deque
import math

import numpy as np

N_HEADINGS = 8
HEADINGS = [k * 2.0 * math.pi / N_HEADINGS for k in range(N_HEADINGS)]  # the set Theta [rad]
DEGENERATE_CHORD = 1e-12  # SPEC.md's slab test: a chord this short grazes an edge ...
DEGENERATE_PENETRATION = 0.5  # ... and counts as half penetrated (as the project pins it)


class PlainCamera:
    """The visibility model: fov [deg] (full cone), delta_min, delta_max, height [m]."""

    def __init__(self, fov_deg=30.0, delta_min=1.0, delta_max=30.0, height=1.5):
        self.fov = math.radians(fov_deg)
        self.delta_min = delta_min
        self.delta_max = delta_max
        self.height = height

    @classmethod
    def from_params(cls, p):
        """Build from the effective parameters (fov_deg, delta_min, delta_max, camera_height)."""
        return cls(float(p['fov_deg']), float(p['delta_min']), float(p['delta_max']),
                   float(p['camera_height']))

    def centre(self, x, y):
        """Return the optical centre (3,) [m] of a robot standing at (x, y)."""
        return np.array([x, y, self.height])

    def visible(self, rel, axis):
        """Return (M,) bool: which offsets rel = x - c (M, 3) [m] the camera sees along axis."""
        dist = np.linalg.norm(rel, axis=1)
        with np.errstate(divide='ignore', invalid='ignore'):
            cos_angle = (rel @ axis) / dist
        angle = np.arccos(np.clip(cos_angle, -1.0, 1.0))
        return (angle < self.fov / 2.0) & (dist > self.delta_min) & (dist < self.delta_max)


def axis_of(yaw):
    """Return the optical axis (3,) of heading yaw [rad]."""
    return np.array([math.cos(yaw), math.sin(yaw), 0.0])


def voxel_centres(origin, size, dims):
    """Return the centres (V, 3) [m] of every voxel, in flat-id order (C order, z fastest)."""
    ix, iy, iz = np.meshgrid(np.arange(dims[0]), np.arange(dims[1]), np.arange(dims[2]),
                             indexing='ij')
    idx = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1)
    return np.asarray(origin, dtype=np.float64) + (idx + 0.5) * size


def penetration(c, x, origin, size, dims):
    """Return (flat voxel id, p) of point x seen from c (both 3 floats), or None outside the grid.

    The slab test of SPEC.md: the line c + u (x - c) enters x's voxel at u_in and leaves it at
    u_out; p = (1 - u_in) / (u_out - u_in), u_in clamped to >= 0 (the camera inside the voxel).
    """
    idx = [math.floor((x[k] - origin[k]) / size) for k in range(3)]
    if any(idx[k] < 0 or idx[k] >= dims[k] for k in range(3)):
        return None
    u_in, u_out = -math.inf, math.inf
    for k in range(3):
        d = x[k] - c[k]
        if d == 0:
            continue  # the ray runs inside this axis's slab: it bounds nothing
        lo = origin[k] + idx[k] * size
        t1 = (lo - c[k]) / d
        t2 = (lo + size - c[k]) / d
        u_in = max(u_in, min(t1, t2))
        u_out = min(u_out, max(t1, t2))
    u_in = min(max(u_in, 0.0), 1.0)
    u_out = max(u_out, 1.0)
    chord = u_out - u_in
    p = (1.0 - u_in) / chord if chord > DEGENERATE_CHORD else DEGENERATE_PENETRATION
    flat = (idx[0] * dims[1] + idx[1]) * dims[2] + idx[2]
    return flat, min(max(p, 0.0), 1.0)


def observe(c, axis, points, origin, size, dims, camera, centres=None):
    """Return (psi dict voxel id -> psi_k, empty set of voxel ids, points in the grid) (eq. 8).

    centres: the grid's voxel centres (V, 3) (computed when None).
    """
    per_voxel = {}
    inside = 0
    cl = [float(v) for v in c]
    for x in np.asarray(points, dtype=np.float64).tolist():
        hit = penetration(cl, x, origin, size, dims)
        if hit is None:
            continue
        inside += 1
        flat, p = hit
        per_voxel.setdefault(flat, []).append(p)
    psi = {k: sum(v) / len(v) for k, v in per_voxel.items()}
    if centres is None:
        centres = voxel_centres(origin, size, dims)
    seen = np.flatnonzero(camera.visible(centres - c, axis))
    empty = {int(k) for k in seen if int(k) not in psi}
    return psi, empty, inside


class PlainMap:
    """The fused map (eq. 9) as a dict voxel id -> [n_k, sum of psi_k] and a set seen empty."""

    def __init__(self, n_voxels):
        self.n_voxels = n_voxels
        self.voxels = {}
        self.seen_empty = set()

    def fuse(self, psi, empty):
        """Fuse one observation: psi dict voxel id -> psi_k (the full voxels), empty set."""
        for k, value in psi.items():
            entry = self.voxels.setdefault(k, [0, 0.0])
            entry[0] += 1
            entry[1] += value
        self.seen_empty |= empty

    def n(self):
        """Return n_k (V,) int64."""
        out = np.zeros(self.n_voxels, dtype=np.int64)
        for k, (n, _) in self.voxels.items():
            out[k] = n
        return out

    def psi(self):
        """Return psi^P (V,) float64 (0 outside F)."""
        out = np.zeros(self.n_voxels)
        for k, (n, total) in self.voxels.items():
            out[k] = total / n
        return out

    def empty(self):
        """Return the set E: seen empty and never full."""
        return {k for k in self.seen_empty if k not in self.voxels}

    def gain(self, lim_cov=0.5):
        """Return delta_k (V,) float64 = |psi_hat_k - psi^P_k| / (n_k + 1) (eq. 13)."""
        out = np.full(self.n_voxels, lim_cov)  # unseen: |lim_cov - 0| / 1
        for k in self.empty():
            out[k] = 0.0
        for k, (n, total) in self.voxels.items():
            out[k] = abs(lim_cov - total / n) / (n + 1)
        return out


def reward(gain, c, axis, centres, camera):
    """Return rew of a camera at c (3,) along axis: the sum of delta_k over visible centres."""
    return float(gain[camera.visible(centres - c, axis)].sum())


def wrap(angle):
    """Return angle [rad] wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def reachable(free, start):
    """Return the set of cells (i, j) a 4-connected flood fill over free (nx, ny) reaches."""
    nx, ny = free.shape
    i, j = start
    if not (0 <= i < nx and 0 <= j < ny and free[i, j]):
        return set()
    seen = {(i, j)}
    todo = deque([(i, j)])
    while todo:
        a, b = todo.popleft()
        for da, db in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (a + da, b + db)
            if 0 <= n[0] < nx and 0 <= n[1] < ny and free[n] and n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


class PlainPlanner:
    """Candidates, move cost and utility (eq. 10-14), the straightforward way.

    origin, size, dims: the voxel grid; free: (nx, ny) bool of free cells (the occupancy grid
    is the voxel grid's columns); params: the effective parameters.
    """

    def __init__(self, origin, size, dims, free, params):
        self.origin = tuple(float(v) for v in origin)
        self.size = float(size)
        self.dims = tuple(int(v) for v in dims)
        self.free = np.asarray(free, dtype=bool)
        self.camera = PlainCamera.from_params(params)
        self.alpha = float(params['alpha'])
        self.local_cells = int(params['local_grid_cells'])
        self.whole_map = params['candidates'] == 'map'
        self.rotation_cost = float(params['rotation_cost'])
        if params['move_cost'] != 'straight':
            raise ValueError('the baseline implements the straight-line move cost only')
        self.centres = voxel_centres(self.origin, self.size, self.dims)
        self.unit = 1.0
        if params.get('reward_scale', 'voxels') == 'view':
            self.unit = self.new_view_reward(float(params['lim_cov'])) or 1.0

    def new_view_reward(self, lim_cov):
        """Return lim_cov x the mean number of voxel centres in view of a camera at a cell
        centre (a grid as tall as this one, wide enough for the whole view)."""
        r = int(math.ceil(self.camera.delta_max / self.size))
        side = 2 * r + 1
        origin = (-(r + 0.5) * self.size, -(r + 0.5) * self.size, self.origin[2])
        centres = voxel_centres(origin, self.size, (side, side, self.dims[2]))
        c = self.camera.centre(0.0, 0.0)
        counts = [int(self.camera.visible(centres - c, axis_of(yaw)).sum()) for yaw in HEADINGS]
        return lim_cov * sum(counts) / len(counts)

    def cell_of(self, x, y):
        """Return the cell (i, j) holding (x, y) [m]."""
        return (math.floor((x - self.origin[0]) / self.size),
                math.floor((y - self.origin[1]) / self.size))

    def cell_centre(self, i, j):
        """Return the (x, y) [m] centre of cell (i, j)."""
        return self.origin[0] + (i + 0.5) * self.size, self.origin[1] + (j + 0.5) * self.size

    def candidates(self, pose):
        """Return the candidates [(i, j, h)] of a robot at pose (x, y, yaw), in a fixed order."""
        ci, cj = self.cell_of(pose[0], pose[1])
        reach = reachable(self.free, (ci, cj))
        half = self.local_cells // 2
        own_heading = round(wrap(pose[2]) / (2 * math.pi / N_HEADINGS)) % N_HEADINGS
        out = []
        for (i, j) in sorted(reach):
            if not self.whole_map and (abs(i - ci) > half or abs(j - cj) > half):
                continue
            for h in range(N_HEADINGS):
                if (i, j) == (ci, cj) and h == own_heading:
                    continue  # it would re-take the view the robot has
                out.append((i, j, h))
        return out

    def reward(self, gain, cand):
        """Return rew of candidate (i, j, h), in the unit of reward_scale."""
        i, j, h = cand
        x, y = self.cell_centre(i, j)
        return reward(gain, self.camera.centre(x, y), axis_of(HEADINGS[h]), self.centres,
                      self.camera) / self.unit

    def move_cost(self, pose, cand):
        """Return (moveCost, travel [m]) from pose to candidate (i, j, h)."""
        x, y = self.cell_centre(cand[0], cand[1])
        travel = math.hypot(x - pose[0], y - pose[1])
        return travel + self.rotation_cost * abs(wrap(HEADINGS[cand[2]] - pose[2])) / math.pi, \
            travel

    def utility(self, gain, pose, cand):
        """Return (util, rew, moveCost) of one candidate."""
        rew = self.reward(gain, cand)
        cost, _ = self.move_cost(pose, cand)
        return self.alpha * rew - cost, rew, cost

    def decide(self, gain, pose, candidates=None):
        """Return (best candidate (i, j, h), its util, {candidate: rew}) or (None, -inf, {}).

        candidates: a subset to weigh (default all of ``self.candidates(pose)``).
        """
        if candidates is None:
            candidates = self.candidates(pose)
        best, best_util, rewards = None, -math.inf, {}
        for cand in candidates:
            util, rew, _ = self.utility(gain, pose, cand)
            rewards[cand] = rew
            if util > best_util:
                best, best_util = cand, util
        return best, best_util, rewards
