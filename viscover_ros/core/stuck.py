"""Stuck detection: a robot that makes no progress towards its goal gives the goal up.

explore_lite's users asked for it most (its ``progress_timeout``): a goal the robot keeps
failing to reach (a bump against rubble the map does not show, a doorway narrower than the
robot) would otherwise eat the battery. A ProgressMonitor follows one robot's current goal; the
goal counts as the same while the controller keeps handing out the same cell. After each move
that did not reach it, the robot made progress when its straight-line distance to the goal
fell by at least ``min_progress`` below the best so far. The robot is stuck after
``stuck_moves`` moves in a row without progress, or when no progress was made for
``progress_timeout`` seconds (of the clock the caller passes: simulated time in the headless
episode); either test is off when its limit is 0. The caller then blacklists the goal's cell
and the cells around it (``cells_near``; CoverageController.blacklist) and asks for a new goal.
Cells around it too, because what blocks one goal usually blocks its neighbours: a region walled
off by rubble would otherwise be tried cell by cell, three moves each.
"""

from dataclasses import dataclass
import math

import numpy as np

MIN_PROGRESS = 0.25  # [m] a smaller gain in distance to the goal is no progress


@dataclass
class ProgressMonitor:
    """Follows one robot's goal. stuck_moves: moves [count]; progress_timeout: [s]."""

    stuck_moves: int = 3
    progress_timeout: float = 60.0
    min_progress: float = MIN_PROGRESS
    cell: tuple | None = None
    best: float = math.inf
    since: float = 0.0
    misses: int = 0

    @classmethod
    def from_params(cls, params):
        """Build from effective parameters stuck_moves and progress_timeout."""
        return cls(int(params['stuck_moves']), float(params['progress_timeout']))

    def goal(self, cell, distance, now):
        """Note the goal just handed out: cell (ix, iy), distance to it [m], time [s].

        A new cell starts a fresh count; the same cell again (handed out after a failed move)
        keeps counting, so that re-planning does not hide a robot that is stuck.
        """
        cell = (int(cell[0]), int(cell[1]))
        if cell != self.cell:
            self.cell, self.best, self.since, self.misses = cell, float(distance), now, 0

    def arrived(self, reached, distance, now):
        """Note the end of a move; return True when the robot is stuck on its goal.

        reached: the move ended at the goal (the goal is then done); distance: straight-line
        distance [m] from where the robot stopped to the goal; now: time [s].
        """
        if self.cell is None:
            return False
        if reached:
            self.clear()
            return False
        if distance < self.best - self.min_progress:
            self.best, self.since, self.misses = float(distance), now, 0
        else:
            self.misses += 1
        return ((self.stuck_moves > 0 and self.misses >= self.stuck_moves)
                or (self.progress_timeout > 0 and now - self.since >= self.progress_timeout))

    def clear(self):
        """Forget the goal (reached, or given up and blacklisted)."""
        self.cell, self.best, self.since, self.misses = None, math.inf, 0.0, 0


def cells_near(cell, radius, shape):
    """Return the cells (ix, iy) of a grid of ``shape`` whose centres lie within ``radius``
    cells of ``cell``'s centre (``cell`` itself always), in C order."""
    r = int(math.floor(max(float(radius), 0.0)))
    ci, cj = int(cell[0]), int(cell[1])
    di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing='ij')
    keep = di * di + dj * dj <= float(radius) ** 2 + 1e-9
    i, j = ci + di[keep], cj + dj[keep]
    inside = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
    out = [(int(a), int(b)) for a, b in zip(i[inside], j[inside])]
    return out if (ci, cj) in out else [(ci, cj)] + out
