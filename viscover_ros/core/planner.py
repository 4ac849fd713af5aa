"""Next-goal decisions (eq. 10-14): candidates, move cost, utility, and the strategies.

Candidates are free cells reachable from the robot (the paper's local grid of n x n cells
centred on it, or every free cell of the map) times the 8 headings of Theta. Each gets
util = alpha * rew - moveCost with moveCost = travel + rotation_cost * |wrap(phi - phi_c)| / pi;
the travel part is the straight-line distance (the paper) or the path length on the grid.
The robot's own cell at its own principal heading is never a candidate (it would re-take the
view it has), nor is a blacklisted or (coordinated_plus) another robot's reserved cell.
"""

from dataclasses import dataclass

import numpy as np

from viscover_ros.core.fields import RewardFields
from viscover_ros.core.motion import wrap
from viscover_ros.core.navigation import Navigator
from viscover_ros.core.reward import RewardEngine
from viscover_ros.core.visibility import Camera, HEADINGS, N_HEADINGS


@dataclass
class Decision:
    """A next goal. goal: (x, y, yaw) [m, rad] at a cell centre; cell: (ix, iy); heading: index
    into Theta; utility, reward, move_cost, travel [m]; candidates: how many were weighed."""

    goal: tuple
    cell: tuple
    heading: int
    utility: float
    reward: float
    move_cost: float
    travel: float
    candidates: int


TIE_TOLERANCE = 1e-9  # utilities within this fraction of the largest are a tie


def argmax_ties(util):
    """Return the flat index of the largest utility, the first (in C order) among ties.

    Utilities within TIE_TOLERANCE of the largest |utility| count as equal: the FFT rewards
    carry ~1e-13 relative rounding that may differ between processes (SIMD alignment), and
    symmetric views (unseen space to the left and to the right) tie exactly in theory, so
    without this the choice among them would not be reproducible.
    """
    finite = np.isfinite(util)
    scale = TIE_TOLERANCE * max(1.0, float(np.abs(util[finite]).max()))
    best = float(util[finite].max())
    return int(np.flatnonzero((util >= best - scale) & finite)[0])


def nearest_heading(yaw):
    """Return the index in Theta of the principal heading nearest to ``yaw`` [rad]."""
    return int(np.round(float(wrap(yaw)) / (2 * np.pi / N_HEADINGS))) % N_HEADINGS


class Planner:
    """Evaluates candidates on a scene for given per-voxel gains; holds no coverage state.

    scene: core.scene.Scene; params: effective parameters (alpha, local_grid_cells, candidates,
    move_cost, rotation_cost and the camera's).
    """

    def __init__(self, scene, params, nav=None):
        self.scene = scene
        self.grid = scene.grid
        self.camera = Camera.from_params(params)
        self.nav = nav if nav is not None else Navigator(scene.occupancy)
        self.engine = RewardEngine(self.grid, self.camera)
        self.fields = RewardFields(self.engine)  # per window, or cropped from a whole-map field
        self.alpha = float(params['alpha'])
        self.local_cells = int(params['local_grid_cells'])
        self.whole_map = params['candidates'] == 'map'
        self.path_cost = params['move_cost'] == 'path'
        self.rotation_cost = float(params['rotation_cost'])

    def window(self, pose):
        """Return the candidate window (i0, j0, wx, wy) of cells for a robot at pose.

        The local grid centred on the robot (or the whole map), clipped to the grid: a cell
        outside it is never a candidate, and the rewards of fewer cells cost less. Clipping
        keeps the C order of the cells, so ties and the random strategy pick as before.
        """
        nx, ny = self.grid.dims[:2]
        if self.whole_map or (self.local_cells >= 2 * nx and self.local_cells >= 2 * ny):
            return 0, 0, nx, ny
        c = self.nav.cell_of(pose[:2])
        h = self.local_cells // 2
        i0, i1 = max(int(c[0]) - h, 0), min(int(c[0]) + h + 1, nx)
        j0, j1 = max(int(c[1]) - h, 0), min(int(c[1]) + h + 1, ny)
        return i0, j0, max(i1 - i0, 0), max(j1 - j0, 0)

    def valid_cells(self, pose, window, excluded=()):
        """Return (wx, wy) bool: window cells that are free, reachable and not excluded."""
        i0, j0, wx, wy = window
        nx, ny = self.grid.dims[:2]
        reach = self.nav.reachable(pose[:2])
        valid = np.zeros((wx, wy), dtype=bool)
        sa, ea = max(i0, 0), min(i0 + wx, nx)
        sb, eb = max(j0, 0), min(j0 + wy, ny)
        if sa < ea and sb < eb:
            valid[sa - i0:ea - i0, sb - j0:eb - j0] = reach[sa:ea, sb:eb]
        for (ci, cj) in excluded:
            if 0 <= ci - i0 < wx and 0 <= cj - j0 < wy:
                valid[ci - i0, cj - j0] = False
        return valid

    def costs(self, pose, window):
        """Return (travel (wx, wy) [m], rotation cost (8,) [m]) from pose to the window's cells."""
        i0, j0, wx, wy = window
        if self.path_cost:
            d = self.nav.distances(pose[:2])
            travel = np.full((wx, wy), np.inf)
            nx, ny = self.grid.dims[:2]
            sa, ea = max(i0, 0), min(i0 + wx, nx)
            sb, eb = max(j0, 0), min(j0 + wy, ny)
            if sa < ea and sb < eb:
                travel[sa - i0:ea - i0, sb - j0:eb - j0] = d[sa:ea, sb:eb]
        else:
            cx, cy = self.grid.cell_centre(np.arange(i0, i0 + wx), np.arange(j0, j0 + wy))
            travel = np.hypot(cx[:, None] - pose[0], cy[None, :] - pose[1])
        rot = self.rotation_cost * np.abs(wrap(HEADINGS - pose[2])) / np.pi
        return travel, rot

    def decide(self, gain, pose, excluded=(), rng=None):
        """Return the best Decision for a robot at pose (x, y, yaw), or None without candidates.

        gain: (V,) float64 per-voxel delta_k; excluded: cells (ix, iy) never to choose;
        rng: a Generator for the random strategy (uniform over the candidates) or None (argmax).
        """
        pose = np.asarray(pose, dtype=np.float64)
        window = self.window(pose)
        i0, j0, wx, wy = window
        if wx == 0 or wy == 0:
            return None
        valid = np.broadcast_to(self.valid_cells(pose, window, excluded),
                                (N_HEADINGS, wx, wy)).copy()
        own = self.nav.cell_of(pose[:2]) - (i0, j0)
        if 0 <= own[0] < wx and 0 <= own[1] < wy:
            valid[nearest_heading(pose[2]), own[0], own[1]] = False
        n_valid = int(valid.sum())
        if n_valid == 0:
            return None
        travel, rot = self.costs(pose, window)
        cost = travel[None, :, :] + rot[:, None, None]
        if rng is not None:
            pick = int(rng.integers(n_valid))
            h, a, b = (int(v[pick]) for v in np.nonzero(valid))
            reward = self.engine.reward_at(gain, (a + i0, b + j0), h)
        else:
            rewards = self.fields(gain, window)
            util = np.where(valid, self.alpha * rewards - cost, -np.inf)
            h, a, b = np.unravel_index(argmax_ties(util), util.shape)
            reward = float(rewards[h, a, b])
        ci, cj = int(a + i0), int(b + j0)
        x, y = self.grid.cell_centre(ci, cj)
        mc = float(cost[h, a, b])
        return Decision((float(x), float(y), float(wrap(HEADINGS[h]))), (ci, cj), int(h),
                        self.alpha * reward - mc, reward, mc, float(travel[a, b]), n_valid)

    def utility_field(self, gain, pose, excluded=()):
        """Return (cells (K, 2) int, utility (K,)) of the candidate cells for a robot at pose.

        Each cell's utility is the best over the 8 headings (the heat map of a decision); the
        candidates are those decide() weighs (free, reachable, not excluded, not the robot's
        own view), the cells in C order.
        """
        pose = np.asarray(pose, dtype=np.float64)
        window = self.window(pose)
        i0, j0, wx, wy = window
        if wx == 0 or wy == 0:
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
        valid = np.broadcast_to(self.valid_cells(pose, window, excluded),
                                (N_HEADINGS, wx, wy)).copy()
        own = self.nav.cell_of(pose[:2]) - (i0, j0)
        if 0 <= own[0] < wx and 0 <= own[1] < wy:
            valid[nearest_heading(pose[2]), own[0], own[1]] = False  # as decide() does
        travel, rot = self.costs(pose, window)
        rewards = self.fields(gain, window)
        util = np.where(valid, self.alpha * rewards - (travel[None] + rot[:, None, None]),
                        -np.inf).max(axis=0)
        a, b = np.nonzero(np.isfinite(util))
        return np.column_stack([a + i0, b + j0]).astype(np.int64), util[a, b]
