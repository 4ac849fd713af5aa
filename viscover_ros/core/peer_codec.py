"""What a decentralised team's robots send each other, as bytes: views, holdings, goals.

A view travels as the pose it was taken from and the ids of the scene points in view, sorted,
delta-coded and deflated (zlib): every robot holds the scene, so a peer rebuilds the points and
describes the view exactly as its taker did (eq. 8; the same floats, so the same fused map).
Against the Observation camera_sim publishes (16 bytes a point: x, y, z float32 and the index
int32, in a PointCloud2) it is about 5 % (docs/measurements/2026-12-21-peers.md). A view whose
points are not the scene's (a real robot's features) travels as its descriptor instead: the
ids of its full voxels with their psi in the fusion's fixed point, and its empty voxels, also
delta-coded and deflated, and exact (about 2.7 times the ids' bytes on the piazza).

A holding summary says which views a robot holds: per robot that took them, the ranges of
their steps. A goal (intent) says where a robot committed to go, as coordinated_plus's
reservations do, and the cell it planned from.
"""

from dataclasses import dataclass
import struct
import zlib

import numpy as np

from viscover_ros.core.descriptor import Observation
from viscover_ros.core.fusion import FIXED_ONE, to_fixed

# robot, step, form, then (point ids, 0, 0) or (full voxels, empty voxels, points), x, y, yaw,
# stamp, distance, turning
VIEW_HEADER = struct.Struct('<HIBIII6d')
IDS, DESCRIPTOR = 0, 1  # the forms of a view
# robot, after, has a goal, goal x, y, yaw, stamp, order, goal cell x, y, position cell x, y
INTENT = struct.Struct('<HIB5d4i')
SUMMARY_ROBOT = struct.Struct('<HH')  # robot, its ranges
RANGE = struct.Struct('<II')  # first step, last step + 1
# camera_sim's Observation: its point cloud's bytes per point, and what else the message holds
# (header, ids, pose, odometer, the PointCloud2's fields, map_frame 'map'); test_peers checks
# both against a serialised message
RAW_POINT_BYTES = 16
RAW_OVERHEAD_BYTES = 276
ZLIB_LEVEL = 6


@dataclass(frozen=True)
class PeerView:
    """One robot's view as its peers get it. robot, step: who took it, its number; pose (x, y,
    yaw) [m, rad]; stamp [s]; distance [m], turning [rad]: its odometer; ids: (M,) int64 sorted
    indices of the scene points in view, or None when it travels as obs, its Observation."""

    robot: int
    step: int
    pose: tuple
    stamp: float
    distance: float
    turning: float
    ids: np.ndarray | None
    obs: Observation | None = None

    @property
    def key(self):
        """Return (robot, step), what the view is known by."""
        return (self.robot, self.step)


@dataclass(frozen=True)
class Intent:
    """The goal ``robot`` committed to after its view ``after``: goal (x, y, yaw) or None
    (none now), ``cell`` its cell; stamp [s]; position: the cell it planned from (None: not
    known); order: the decision's number within that event (later ones replace earlier)."""

    robot: int
    after: int
    goal: tuple | None
    cell: tuple | None
    stamp: float
    position: tuple | None
    order: int = 0


def view_for_peers(robot, step, pose, stamp, distance, turning, obs, index, points):
    """Return the PeerView of a view described as ``obs`` (an Observation): as the ids of its
    scene points when every one of its ``points`` (their number) is a scene point, given in
    order by ``index`` (M,) (a simulated camera's), else as its descriptor (a real robot's
    features, index -1, or points dropped on the way in)."""
    index = np.asarray(index, dtype=np.int64)
    scene_ids = (len(index) == int(points) and bool((index >= 0).all())
                 and bool((np.diff(index) > 0).all()))
    return PeerView(int(robot), int(step), tuple(float(v) for v in pose), float(stamp),
                    float(distance), float(turning), index if scene_ids else None,
                    None if scene_ids else obs)


def _deltas(ids):
    return np.diff(np.asarray(ids, dtype=np.int64), prepend=0).astype('<u4').tobytes()


def encode_view(view):
    """Return the bytes of a PeerView (as point ids, or as its descriptor when ids is None)."""
    if view.ids is not None:
        form, counts = IDS, (len(view.ids), 0, 0)
        body = _deltas(view.ids)
    else:
        obs = view.obs
        form, counts = DESCRIPTOR, (len(obs.full), len(obs.empty), int(obs.points))
        body = (_deltas(obs.full) + to_fixed(obs.psi).astype('<u8').tobytes()
                + _deltas(obs.empty))
    head = VIEW_HEADER.pack(view.robot, view.step, form, *counts, *view.pose, view.stamp,
                            view.distance, view.turning)
    return head + zlib.compress(body, ZLIB_LEVEL)


def decode_view(data):
    """Return the PeerView of bytes from ``encode_view``; ValueError when they are damaged."""
    if len(data) < VIEW_HEADER.size:
        raise ValueError(f'a view of {len(data)} bytes is shorter than its header')
    robot, step, form, a, b, c, x, y, yaw, stamp, distance, turning = \
        VIEW_HEADER.unpack_from(data)
    try:
        raw = zlib.decompress(data[VIEW_HEADER.size:])
    except zlib.error as exc:
        raise ValueError(f'view {robot}/{step}: its body does not inflate ({exc})') from None
    pose = (x, y, yaw)
    if form == IDS:
        if len(raw) != 4 * a:
            raise ValueError(f'view {robot}/{step}: {len(raw) // 4} point ids, its header '
                             f'says {a}')
        ids = np.cumsum(np.frombuffer(raw, dtype='<u4').astype(np.int64))
        return PeerView(robot, step, pose, stamp, distance, turning, ids)
    if form != DESCRIPTOR or len(raw) != 12 * a + 4 * b:
        raise ValueError(f'view {robot}/{step}: form {form} of {len(raw)} bytes does not '
                         f'match its header')
    full = np.cumsum(np.frombuffer(raw[:4 * a], dtype='<u4').astype(np.int64))
    fixed = np.frombuffer(raw[4 * a:12 * a], dtype='<u8').astype(np.float64)
    empty = np.cumsum(np.frombuffer(raw[12 * a:], dtype='<u4').astype(np.int64))
    obs = Observation(full, fixed / FIXED_ONE, empty, c)
    return PeerView(robot, step, pose, stamp, distance, turning, None, obs)


def raw_size(points):
    """Return the bytes of camera_sim's Observation of ``points`` points."""
    return RAW_OVERHEAD_BYTES + RAW_POINT_BYTES * int(points)


def encode_summary(holds):
    """Return the bytes of a holding summary {robot: set of steps}."""
    parts = []
    for robot in sorted(holds):
        steps = np.array(sorted(holds[robot]), dtype=np.int64)
        if not len(steps):
            continue
        breaks = np.flatnonzero(np.diff(steps) != 1) + 1
        firsts = steps[np.r_[0, breaks]]
        lasts = steps[np.r_[breaks - 1, len(steps) - 1]] + 1
        parts.append(SUMMARY_ROBOT.pack(robot, len(firsts)))
        parts += [RANGE.pack(int(a), int(b)) for a, b in zip(firsts, lasts)]
    return b''.join(parts)


def decode_summary(data):
    """Return {robot: set of steps} from ``encode_summary``'s bytes."""
    out, at = {}, 0
    while at < len(data):
        robot, n = SUMMARY_ROBOT.unpack_from(data, at)
        at += SUMMARY_ROBOT.size
        steps = set()
        for _ in range(n):
            a, b = RANGE.unpack_from(data, at)
            at += RANGE.size
            steps.update(range(a, b))
        out[robot] = steps
    return out


def encode_intent(intent):
    """Return the bytes of an Intent."""
    goal = intent.goal if intent.goal is not None else (0.0, 0.0, 0.0)
    cell = intent.cell if intent.cell is not None else (0, 0)
    pos = intent.position if intent.position is not None else (-1, -1)
    return INTENT.pack(intent.robot, intent.after, intent.goal is not None, *goal,
                       intent.stamp, float(intent.order), *cell, *pos)


def decode_intent(data):
    """Return the Intent of ``encode_intent``'s bytes."""
    robot, after, has, gx, gy, gyaw, stamp, order, cx, cy, px, py = INTENT.unpack(data)
    return Intent(robot, after, (gx, gy, gyaw) if has else None, (cx, cy) if has else None,
                  stamp, (px, py) if px >= 0 else None, int(order))
