"""What a coverage controller takes in of each view before it fuses it, and what it drops.

A view (``View``: the values a node converted from its Observation message) is fused only when
it is new (a sender resends what it was not told is held: a robot's step seen before is a
duplicate), stamped no later than FUTURE_STAMP_TOLERANCE ahead, with a finite odometer, with
points that lie in the scene (``scene_points``), and plausible (core.plausibility). A view is
dropped for the first rule it breaks, with a reason and a one-line detail (``Refused``), and
``Drops`` counts the reasons and says when a warning is due (at most one per reason every
WARN_PERIOD). A well-formed cloud with no points (fields x, y, z declared, none given) is a real
view of empty space and is fused; one that declares nothing is dropped as empty.

The clock is any callable that returns seconds. Not thread-safe: ``check`` reads what ``accept``
writes, and the node calls ``accept`` (and ``first_time``) under its lock.
"""

from dataclasses import dataclass
import math

import numpy as np

from viscover_ros.core import plausibility

POINT_MATCH_TOLERANCE = 1e-3  # [m] an indexed point must match the scene point (float32 cloud)
FUTURE_STAMP_TOLERANCE = 60.0  # [s] views stamped further ahead are refused
WARN_PERIOD = 1.0  # [s] between two warnings of the same reason


@dataclass
class View:
    """One observation as converted from its message. robot, step: whose, and its number;
    pose: (x, y, yaw) [m, rad] of the camera; xyz: (M, 3) float64 [m] its points; index: (M,)
    int64, the scene point of each (-1: none given); xyz_declared: its cloud declares fields
    x, y and z; stamp [s] since the epoch; frame, cloud_frame: the header frame_ids of the
    observation and of its cloud; distance [m], turning [rad]: the robot's odometer."""

    robot: int
    step: int
    pose: tuple
    xyz: np.ndarray
    index: np.ndarray
    xyz_declared: bool
    stamp: float
    frame: str
    cloud_frame: str
    distance: float
    turning: float


class Refused(Exception):
    """A view that is not fused: ``reason`` (a short word that counts it) and ``detail``."""

    def __init__(self, reason, detail):
        super().__init__(reason, detail)
        self.reason = reason
        self.detail = detail


class Drops:
    """Dropped views counted by reason; clock: callable returning seconds."""

    def __init__(self, clock, period=WARN_PERIOD):
        self.clock = clock
        self.period = float(period)
        self.counts = {}  # reason -> views dropped for it
        self._warned = {}  # reason -> [s] when its last warning was due

    def count(self, reason):
        """Count a view dropped for ``reason``; return True when a warning of it is due."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        now = self.clock()
        if now - self._warned.get(reason, -math.inf) >= self.period:
            self._warned[reason] = now
            return True
        return False


def scene_points(scene, xyz, index):
    """Return (points (K, 3) float64 [m] to fuse, how many were dropped) of a view's points
    xyz (M, 3) [m] and their scene indices (M,) (-1: none).

    An indexed point must lie where the scene has it (a cloud from another scene is refused
    point by point) and is then the scene's exact float64 point; an unindexed point (a real
    robot's) is used as sent. Points outside the voxel grid are dropped.
    """
    pts = scene.points
    idx_ok = (index >= 0) & (index < len(pts))
    use = xyz.copy()
    if idx_ok.any():
        ref = pts[index[idx_ok]]
        match = np.all(np.abs(ref - xyz[idx_ok]) <= POINT_MATCH_TOLERANCE
                       + 1e-6 * np.abs(ref), axis=1)
        sel = np.flatnonzero(idx_ok)
        use[sel[match]] = ref[match]  # the exact float64 scene point
        idx_ok[sel[~match]] = False
    bad_index = (index >= 0) & ~idx_ok
    # a box test (no voxel indices: the descriptor computes those once, and ignores the
    # rare point a rounding puts on the far boundary)
    lo = scene.grid.origin_array
    hi = lo + scene.grid.extent
    inside = np.all((use >= lo) & (use < hi), axis=1) & ~bad_index
    if inside.all():
        return use, 0
    return use[inside], int(len(use) - inside.sum())


class Intake:
    """The checks of every view a controller is sent (see the module).

    scene: scene.model.Scene; map_frame: the frame everything is in; max_travel [m]: a robot's
    battery (bounds its odometer); run_started [s] since the epoch: the run's first start
    (kept across restarts); clock: callable returning seconds, for the warnings.
    """

    def __init__(self, scene, map_frame, max_travel, run_started, clock):
        self.scene = scene
        self.frame = map_frame
        self.max_travel = float(max_travel)
        self.run_started = run_started
        self.bounds = plausibility.map_bounds(scene.grid)
        self.odometers = plausibility.Odometers()
        self.steps = {}  # robot -> the steps of its views taken in (fused or refused)
        self.drops = Drops(clock)
        self.points_dropped = 0  # points of fused views that were not in the scene

    def track(self, robot):
        """Start taking ``robot``'s views."""
        self.steps.setdefault(robot, set())

    def first_time(self, robot, step):
        """Return True, and note it, when ``robot``'s view ``step`` is new (else: resent)."""
        steps = self.steps[robot]
        if step in steps:
            return False
        steps.add(step)
        return True

    def missed(self):
        """Return how many views never arrived: the gaps in each robot's steps (0, 1, ...)."""
        return sum(max(steps) + 1 - len(steps) for steps in self.steps.values() if steps)

    def check(self, view, now):
        """Return (points (K, 3) [m] to fuse, points dropped) of ``view`` at time ``now`` [s]
        since the epoch; raise Refused with the reason when it is not to be fused."""
        robot = view.robot
        if view.stamp > now + FUTURE_STAMP_TOLERANCE:
            raise Refused('malformed', f'robot {robot}: stamped {view.stamp - now:.0f} s in '
                                       f'the future')
        if not (math.isfinite(view.distance) and math.isfinite(view.turning)):
            raise Refused('malformed', f'robot {robot}: non-finite odometer')
        if len(view.xyz) == 0:
            if not view.xyz_declared:
                raise Refused('empty', f'robot {robot} sent an empty cloud with no fields')
            points, n_bad = view.xyz, 0
        else:
            points, n_bad = scene_points(self.scene, view.xyz, view.index)
            if len(points) == 0:
                raise Refused('outside_scene', f'robot {robot}: no point lies in the scene')
        problem = plausibility.observation_problem(
            view.frame, view.cloud_frame, self.frame, view.pose[:2], view.stamp,
            self.run_started, view.distance, view.turning,
            *self.odometers.neighbours(robot, view.step), self.bounds, self.max_travel)
        if problem is not None:
            raise Refused(problem[0], f'robot {robot}: {problem[1]}')
        return points, n_bad

    def accept(self, view, n_bad):
        """Note that ``view`` is fused, ``n_bad`` of its points dropped (the lock held)."""
        self.odometers.add(view.robot, view.step, view.distance)
        self.points_dropped += n_bad
