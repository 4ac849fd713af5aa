"""Next-goal decisions (eq. 10-14): candidates, move cost, utility, and the strategies.

Candidates are free cells reachable from the robot (the paper's local grid of n x n cells
centred on it, or every free cell of the map) times the 8 headings of Theta. Each gets
util = alpha * rew - moveCost with moveCost = travel + rotation_cost * |wrap(phi - phi_c)| / pi;
the travel part is the straight-line distance (the paper) or the path length on the grid.
The robot's own cell at its own principal heading is never a candidate (it would re-take the
view it has), nor is a blacklisted or (coordinated_plus) another robot's reserved cell.

Three things sit between eq. 12 and the argmax, each in one place:
- the reward's unit (``rewards``): with reward_scale ``view`` rew is divided by what a view of
  only unseen voxels is worth (RewardEngine.new_view_reward), so that alpha is what such a view
  is worth in metres of travel, whatever the voxel size; ``voxels`` keeps SPEC's plain sum;
- affordability (``energy``): given the battery left, a candidate whose route (grid path
  length, Navigator.distances) plus turning (to face the cell, then to the goal heading,
  times turn_energy) costs more than that is not a candidate;
- the random strategies (``_random``): ``random`` picks a free cell and arrives facing its
  direction of travel (the last route segment's, nearest principal heading), as move_base
  orients a goal given without a heading; ``random_heading`` also draws the heading.
"""

from dataclasses import dataclass
import math

import numpy as np

from viscover_ros.core.costs import wrap
from viscover_ros.core.fields import RewardFields
from viscover_ros.core.navigation import Navigator
from viscover_ros.core.reward import RewardEngine
from viscover_ros.core.visibility import Camera, HEADINGS, N_HEADINGS


@dataclass
class NoGoal:
    """Why a robot got no goal. reason: NO_CANDIDATE, NO_BATTERY or NO_GAIN; cheapest: the
    energy [m] of the cheapest candidate (inf when there was none); battery: what was left [m];
    utility: the best candidate's utility (NO_GAIN: negative)."""

    reason: str
    cheapest: float = math.inf
    battery: float = math.inf
    utility: float = math.nan


NO_CANDIDATE = 'no_candidate'
NO_BATTERY = 'battery'
NO_GAIN = 'no_gain'  # every candidate's utility is negative (negative_utility: stop)


@dataclass
class Decision:
    """A next goal. goal: (x, y, yaw) [m, rad] at a cell centre; cell: (ix, iy); heading: index
    into Theta; utility, reward (in the unit of reward_scale), move_cost, travel [m]; candidates:
    how many were weighed; energy: the battery [m] the move is expected to cost (nan when the
    battery was not given)."""

    goal: tuple
    cell: tuple
    heading: int
    utility: float
    reward: float
    move_cost: float
    travel: float
    candidates: int
    energy: float = math.nan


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


@dataclass(frozen=True)
class PlannerConfig:
    """What a Planner weighs its candidates with, each field the parameter of its name.

    camera: the visibility model (core.visibility.Camera); alpha: the reward weight of eq. 14
    [m]; lim_cov: LimCov, which sets the reward's unit with reward_scale ``view``; reward_scale:
    'view' or 'voxels'; local_grid_cells: the side of the local grid [cells] (odd); candidates:
    'local' or 'map'; move_cost: 'straight' or 'path'; rotation_cost: the moveCost of a half
    turn [m]; turn_energy: the battery a radian of turning spends [m/rad]; strategy: one of
    core.params.STRATEGIES (the random ones draw their goals); negative_utility: 'stop' (no
    goal, NO_GAIN, when the best utility is negative) or 'move' (the argmax regardless).
    """

    camera: Camera
    alpha: float
    lim_cov: float
    reward_scale: str
    local_grid_cells: int
    candidates: str
    move_cost: str
    rotation_cost: float
    turn_energy: float
    strategy: str
    negative_utility: str

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters (those of the fields, and the camera's)."""
        return cls(Camera.from_params(p), float(p['alpha']), float(p['lim_cov']),
                   p['reward_scale'], int(p['local_grid_cells']), p['candidates'],
                   p['move_cost'], float(p['rotation_cost']), float(p['turn_energy']),
                   p['strategy'], p['negative_utility'])


class Planner:
    """Evaluates candidates on a scene for given per-voxel gains; holds no coverage state.

    scene: scene.model.Scene; config: PlannerConfig; nav: the Navigator of the scene's map, when
    one is at hand (a new planner after a live change keeps its routes' caches).
    """

    def __init__(self, scene, config, nav=None):
        self.scene = scene
        self.config = config
        self.grid = scene.grid
        self.camera = config.camera
        self.nav = nav if nav is not None else Navigator(scene.occupancy)
        self.engine = RewardEngine(self.grid, self.camera)
        self.reward_unit = (self.engine.new_view_reward(config.lim_cov)
                            if config.reward_scale == 'view' else 1.0)
        if not self.reward_unit > 0:
            self.reward_unit = 1.0  # a camera that sees no voxel at all: nothing to scale
        self.fields = RewardFields(self.engine)  # per window, or cropped from a whole-map field
        self.alpha = config.alpha
        self.turn_energy = config.turn_energy
        self.strategy = config.strategy
        self.local_cells = config.local_grid_cells
        self.whole_map = config.candidates == 'map'
        self.path_cost = config.move_cost == 'path'
        self.rotation_cost = config.rotation_cost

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

    def _window_of(self, full, window, fill):
        """Return the (wx, wy) part of a grid-sized array (nx, ny) under ``window``."""
        i0, j0, wx, wy = window
        out = np.full((wx, wy), fill, dtype=np.float64)
        nx, ny = self.grid.dims[:2]
        sa, ea = max(i0, 0), min(i0 + wx, nx)
        sb, eb = max(j0, 0), min(j0 + wy, ny)
        if sa < ea and sb < eb:
            out[sa - i0:ea - i0, sb - j0:eb - j0] = full[sa:ea, sb:eb]
        return out

    def costs(self, pose, window):
        """Return (travel (wx, wy) [m], rotation cost (8,) [m]) from pose to the window's cells."""
        i0, j0, wx, wy = window
        if self.path_cost:
            travel = self._window_of(self.nav.distances(pose[:2]), window, np.inf)
        else:
            cx, cy = self.grid.cell_centre(np.arange(i0, i0 + wx), np.arange(j0, j0 + wy))
            travel = np.hypot(cx[:, None] - pose[0], cy[None, :] - pose[1])
        rot = self.rotation_cost * np.abs(wrap(HEADINGS - pose[2])) / np.pi
        return travel, rot

    def rewards(self, gain, window):
        """Return rew (8, wx, wy) of the window's candidates, in the unit of reward_scale.

        The plain fields come from ``self.fields`` (per window, or a crop of the whole-map
        field a batch prepared): the unit divides them here, in one place for every path.
        """
        fields = self.fields(gain, window)
        return fields if self.reward_unit == 1.0 else fields / self.reward_unit

    def reward_at(self, gain, cell, h):
        """Return rew of one candidate (cell, heading index h), in the unit of reward_scale."""
        return self.engine.reward_at(gain, cell, h) / self.reward_unit

    def travel_directions(self, pose, window):
        """Return (direction (wx, wy) [rad] from pose to each cell centre, straight distance
        (wx, wy) [m])."""
        i0, j0, wx, wy = window
        cx, cy = self.grid.cell_centre(np.arange(i0, i0 + wx), np.arange(j0, j0 + wy))
        dx = np.broadcast_to(cx[:, None] - pose[0], (wx, wy))
        dy = np.broadcast_to(cy[None, :] - pose[1], (wx, wy))
        return np.arctan2(dy, dx), np.hypot(dx, dy)

    def energy(self, pose, window, limit=np.inf):
        """Return (8, wx, wy) battery [m] that moving to each candidate costs.

        The grid path length from pose (Navigator.distances: 8-connected, so at least the
        length of the route actually driven, which straightens it) plus turn_energy times the
        turning of turn-and-go: face the cell, drive, turn to the candidate's heading. A
        candidate at the robot's position costs the turn to its heading only. Cells farther
        than ``limit`` [m] along the grid get inf.
        """
        path = self._window_of(self.nav.distances(pose[:2], limit), window, np.inf)
        if self.turn_energy == 0:
            return np.broadcast_to(path, (N_HEADINGS,) + path.shape)
        direction, straight = self.travel_directions(pose, window)
        here = straight < 1e-9
        face = np.where(here, 0.0, np.abs(wrap(direction - pose[2])))
        arrive = np.abs(wrap(HEADINGS[:, None, None] - direction[None]))
        arrive = np.where(here[None], np.abs(wrap(HEADINGS - pose[2]))[:, None, None], arrive)
        return path[None] + self.turn_energy * (face[None] + arrive)

    def decide(self, gain, pose, excluded=(), rng=None, battery=None):
        """Return the best Decision for a robot at pose (x, y, yaw), or a NoGoal.

        gain: (V,) float64 per-voxel delta_k; excluded: cells (ix, iy) never to choose;
        rng: a Generator for the random strategies, else None (argmax); battery: what the
        robot has left [m] (None: no limit), so that only affordable candidates count.

        When the best candidate's utility is negative (nothing is worth its move), by
        negative_utility: 'move' takes it regardless; 'stop' and 'reward' weigh every free cell
        of the map instead of the local grid and take the best there if its utility is not
        negative; failing that, 'reward' takes the candidate of the most reward on the map
        (cost aside) while any candidate still has some, and 'stop' gives NoGoal(NO_GAIN), as
        'reward' does when nothing on the map has any reward left.
        """
        pose = np.asarray(pose, dtype=np.float64)
        window = self.window(pose)
        rule = self.config.negative_utility
        choice = self._decide(gain, pose, window, excluded, rng, battery)
        if (rng is not None or not isinstance(choice, Decision) or choice.utility >= 0
                or rule == 'move'):
            return choice
        whole = (0, 0) + tuple(int(n) for n in self.grid.dims[:2])
        if window != whole:
            wide = self._decide(gain, pose, whole, excluded, None, battery)
            if isinstance(wide, Decision) and wide.utility >= 0:
                return wide
        if rule == 'reward':
            richest = self._decide(gain, pose, whole, excluded, None, battery, by_reward=True)
            if isinstance(richest, Decision) and richest.reward > 0:
                return richest
        return NoGoal(NO_GAIN, battery=math.inf if battery is None else float(battery),
                      utility=choice.utility)

    def _decide(self, gain, pose, window, excluded, rng, battery, by_reward=False):
        """Return the best Decision among the candidates of ``window`` (i0, j0, wx, wy), or
        a NoGoal (see decide): the best by utility, or with ``by_reward`` by reward alone."""
        i0, j0, wx, wy = window
        if wx == 0 or wy == 0:
            return NoGoal(NO_CANDIDATE)
        valid = np.broadcast_to(self.valid_cells(pose, window, excluded),
                                (N_HEADINGS, wx, wy)).copy()
        own = self.nav.cell_of(pose[:2]) - (i0, j0)
        if 0 <= own[0] < wx and 0 <= own[1] < wy:
            valid[nearest_heading(pose[2]), own[0], own[1]] = False
        if not valid.any():
            return NoGoal(NO_CANDIDATE)
        energy = None
        if battery is not None:
            energy = self.energy(pose, window, float(battery) + ENERGY_SLACK + 1.0)
            costs = energy
            if self.strategy == 'random':  # its candidates: other cells, reached facing travel
                costs = np.where(self._random_cells(pose, window, valid), energy, np.inf)
            affordable = valid & (costs <= float(battery) + ENERGY_SLACK)
            if not affordable.any():
                return NoGoal(NO_BATTERY, float(costs[valid].min()), float(battery))
            valid = affordable
        n_valid = int(valid.sum())
        travel, rot = self.costs(pose, window)
        cost = travel[None, :, :] + rot[:, None, None]
        if rng is not None:
            h, a, b = self._random(pose, window, valid, energy, battery, rng)
            reward = self.reward_at(gain, (a + i0, b + j0), h)
        else:
            rewards = self.rewards(gain, window)
            score = rewards if by_reward else self.alpha * rewards - cost
            util = np.where(valid, score, -np.inf)
            h, a, b = np.unravel_index(argmax_ties(util), util.shape)
            reward = float(rewards[h, a, b])
        ci, cj = int(a + i0), int(b + j0)
        x, y = self.grid.cell_centre(ci, cj)
        mc = float(cost[h, a, b])
        spent = math.nan if energy is None else float(energy[h, a, b])
        return Decision((float(x), float(y), float(wrap(HEADINGS[h]))), (ci, cj), int(h),
                        self.alpha * reward - mc, reward, mc, float(travel[a, b]), n_valid,
                        spent)

    def utility_field(self, gain, pose, excluded=(), battery=None):
        """Return (cells (K, 2) int, utility (K,)) of the candidate cells for a robot at pose.

        Each cell's utility is the best over the 8 headings (the heat map of a decision); the
        candidates are those decide() weighs (free, reachable, not excluded, not the robot's
        own view, affordable with ``battery`` [m] when given), the cells in C order.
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
        if battery is not None:
            valid &= self.energy(pose, window, float(battery) + ENERGY_SLACK + 1.0) <= (
                float(battery) + ENERGY_SLACK)
        travel, rot = self.costs(pose, window)
        rewards = self.rewards(gain, window)
        util = np.where(valid, self.alpha * rewards - (travel[None] + rot[:, None, None]),
                        -np.inf).max(axis=0)
        a, b = np.nonzero(np.isfinite(util))
        return np.column_stack([a + i0, b + j0]).astype(np.int64), util[a, b]

    def _random_cells(self, pose, window, valid):
        """Return (8, wx, wy) bool: for the random strategy, each cell other than the robot's
        own with a valid candidate, at the heading it is reached with along the straight line
        (nearest principal heading of the direction of travel)."""
        i0, j0, wx, wy = window
        direction, straight = self.travel_directions(pose, window)
        cells = valid.any(axis=0) & (straight >= 1e-9)
        own = self.nav.cell_of(pose[:2]) - (i0, j0)
        if 0 <= own[0] < wx and 0 <= own[1] < wy:
            cells[own[0], own[1]] = False
        out = np.zeros((N_HEADINGS, wx, wy), dtype=bool)
        a, b = np.nonzero(cells)
        out[nearest_headings(direction[a, b]), a, b] = True
        return out

    def _random(self, pose, window, valid, energy, battery, rng):
        """Return (h, a, b): a random candidate of ``valid`` (8, wx, wy) (see the module).

        random_heading: uniform over the valid (cell, heading) pairs, in C order. random: a
        uniform cell among those other than the robot's own with a valid candidate (with a
        battery: an affordable one, reached along the straight line), then the heading of
        arrival, the nearest principal heading to the route's last segment (the straight line
        when no route is planned).
        """
        if self.strategy == 'random_heading':
            pick = int(rng.integers(int(valid.sum())))
            return tuple(int(v[pick]) for v in np.nonzero(valid))
        i0, j0, wx, wy = window
        cells = (self._random_cells(pose, window, valid) & valid).any(axis=0)
        a_all, b_all = np.nonzero(cells)
        if len(a_all) == 0:  # the robot's own cell is all there is: turn on the spot
            pick = int(rng.integers(int(valid.sum())))
            return tuple(int(v[pick]) for v in np.nonzero(valid))
        pick = int(rng.integers(len(a_all)))
        a, b = int(a_all[pick]), int(b_all[pick])
        goal = self.grid.cell_centre(a + i0, b + j0)
        route = self.nav.route(pose[:2], goal)
        direction, _ = self.travel_directions(pose, window)
        h = int(nearest_headings(direction[a, b]))
        if route is not None and len(route) >= 2:
            seg = route[-1] - route[-2]
            if np.hypot(*seg) > 1e-9:
                h = nearest_heading(math.atan2(seg[1], seg[0]))
        return h, a, b


ENERGY_SLACK = 1e-9  # [m] a candidate that costs the battery left to within this is affordable


def nearest_headings(yaw):
    """Return the indices (...) int in Theta of the principal headings nearest to yaw [rad]."""
    return (np.round(wrap(yaw) / (2 * np.pi / N_HEADINGS)).astype(np.int64)) % N_HEADINGS
