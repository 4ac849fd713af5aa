"""Rigid transforms and a small transform tree, for frames as tf2 has them (REP 103 and 105).

Poses and transforms are 4 x 4 homogeneous matrices (float64): ``T_a_b`` maps coordinates in
frame b to coordinates in frame a, so ``T_a_c = T_a_b @ T_b_c``. A robot's frames follow nav2's
multi-robot convention: ``map -> robot_<i>/odom -> robot_<i>/base_link -> robot_<i>/camera_link
-> robot_<i>/camera_optical_frame``. The body and camera_link are x forward, y left, z up; the
optical frame is z forward, x right, y down (REP 103's ``_optical`` suffix). As REP 105 has it,
``odom -> base_link`` is the odometry reading and ``map -> odom`` the localiser's correction, so
``map -> base_link`` is where the robot believes it is (map_to_odom); a simulator's truth hangs
from ``map`` under frames of its own.

TransformTree is what a tf2 buffer does, without ROS: the latest transforms of every edge
(dynamic ones with a short history, interpolated in time), looked up along the tree. The nodes
(camera_sim, observation_adapter, the explorer) feed it from /tf and /tf_static.
"""

from collections import deque
import math

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

# camera_link -> optical frame: the optical axes expressed in camera_link (columns): x right =
# -y, y down = -z, z forward = +x
OPTICAL_IN_CAMERA = np.array([[0.0, 0.0, 1.0],
                              [-1.0, 0.0, 0.0],
                              [0.0, -1.0, 0.0]])
HISTORY_NS = 10 * 10**9  # [ns] of dynamic transforms kept per edge (integers: exact stamps)
EXTRAPOLATION_NS = 0  # [ns] a lookup may reach past the newest transform of an edge


class TransformError(LookupError):
    """A transform cannot be looked up (unknown frame, no path, a time outside the history)."""


def matrix(translation, quaternion):
    """Return T (4, 4) from translation (3,) [m] and quaternion (x, y, z, w)."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(np.asarray(quaternion, dtype=np.float64)).as_matrix()
    t[:3, 3] = np.asarray(translation, dtype=np.float64)
    return t


def translation_quaternion(t):
    """Return (translation (3,) [m], quaternion (4,) x, y, z, w) of T (4, 4)."""
    return np.array(t[:3, 3]), Rotation.from_matrix(t[:3, :3]).as_quat()


def planar(x, y, yaw, z=0.0):
    """Return T (4, 4) of a planar pose (x, y [m], yaw [rad]) at height z [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = (x, y, z)
    return t


def planar_pose(t):
    """Return (x, y [m], yaw [rad]) of T (4, 4): its position and the heading of its x axis."""
    return float(t[0, 3]), float(t[1, 3]), math.atan2(t[1, 0], t[0, 0])


def inverse(t):
    """Return the inverse of a rigid T (4, 4)."""
    out = np.eye(4)
    r = t[:3, :3].T
    out[:3, :3] = r
    out[:3, 3] = -r @ t[:3, 3]
    return out


def apply(t, points):
    """Return points (N, 3) [m] mapped by T (4, 4)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return points @ t[:3, :3].T + t[:3, 3]


def camera_mount(camera_height):
    """Return T_base_camera (4, 4): the camera camera_height [m] above the body, looking along
    its heading (SPEC.md: the optical axis is horizontal, along the robot's yaw)."""
    return planar(0.0, 0.0, 0.0, camera_height)


def optical_in_camera():
    """Return T_camera_optical (4, 4): REP 103's optical frame in the camera body frame."""
    t = np.eye(4)
    t[:3, :3] = OPTICAL_IN_CAMERA
    return t


def map_to_odom(estimate, odom_pose):
    """Return T_map_odom (4, 4), the localiser's correction (REP 105; what amcl publishes): the
    estimated pose (x, y [m], yaw [rad]) in map composed with the inverse of the odometry
    reading (x, y, yaw) in odom, so that T_map_odom @ planar(*odom_pose) is the estimate."""
    return planar(*estimate) @ inverse(planar(*odom_pose))


def pose_in(tree, target, frame, pose, stamp_ns=None):
    """Return the planar pose (x, y [m], yaw [rad]) in ``target`` of ``pose`` (x, y, yaw, z)
    given in ``frame``, with the transforms of ``tree`` at stamp_ns [ns] (None: the latest), as
    tf2 transforms a PoseStamped. Raises TransformError as TransformTree.lookup does."""
    return planar_pose(tree.lookup(target, frame, stamp_ns) @ planar(*pose))


class _Edge:
    """One parent -> child transform: static, or a short history of stamped ones."""

    def __init__(self, parent, static):
        self.parent = parent
        self.static = static
        self.stamps = deque()  # [ns], increasing
        self.matrices = deque()

    def add(self, stamp_ns, t):
        if self.static:
            self.stamps, self.matrices = deque([stamp_ns]), deque([t])
            return
        if self.stamps and stamp_ns < self.stamps[-1]:
            return  # out of order (a late message): the history keeps increasing stamps
        if self.stamps and stamp_ns == self.stamps[-1]:
            self.matrices[-1] = t
            return
        self.stamps.append(stamp_ns)
        self.matrices.append(t)
        while self.stamps and stamp_ns - self.stamps[0] > HISTORY_NS:
            self.stamps.popleft()
            self.matrices.popleft()

    def at(self, stamp_ns, name):
        """Return the transform at stamp_ns [ns] (None: the latest), interpolated."""
        if self.static or stamp_ns is None:
            return self.matrices[-1]
        stamps = self.stamps
        if stamp_ns > stamps[-1] + EXTRAPOLATION_NS:
            raise TransformError(f'{self.parent} -> {name}: no transform at '
                                 f'{stamp_ns * 1e-9:.3f} s yet (newest {stamps[-1] * 1e-9:.3f} s)')
        if stamp_ns < stamps[0]:
            raise TransformError(f'{self.parent} -> {name}: {stamp_ns * 1e-9:.3f} s is older '
                                 f'than the history (from {stamps[0] * 1e-9:.3f} s)')
        k = int(np.searchsorted(np.asarray(stamps), stamp_ns, side='left'))
        if k < len(stamps) and stamps[k] == stamp_ns or k == len(stamps):
            return self.matrices[min(k, len(stamps) - 1)]
        t0, t1 = stamps[k - 1], stamps[k]
        a, b = self.matrices[k - 1], self.matrices[k]
        f = (stamp_ns - t0) / (t1 - t0)
        out = np.eye(4)
        out[:3, 3] = (1 - f) * a[:3, 3] + f * b[:3, 3]
        rots = Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]]))
        out[:3, :3] = Slerp([0.0, 1.0], rots)([f]).as_matrix()[0]
        return out

    @property
    def newest(self):
        return self.stamps[-1]


class TransformTree:
    """The frames of /tf and /tf_static: set transforms, look up any pair along the tree."""

    def __init__(self):
        self.edges = {}  # child -> _Edge

    def set(self, parent, child, stamp_ns, t, static=False):
        """Record T_parent_child (4, 4) at stamp_ns [ns]; a child has one parent (the last)."""
        parent, child = parent.lstrip('/'), child.lstrip('/')
        edge = self.edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            edge = self.edges[child] = _Edge(parent, static)
        edge.add(int(stamp_ns), np.asarray(t, dtype=np.float64))

    def frames(self):
        """Return every frame name known."""
        return set(self.edges) | {e.parent for e in self.edges.values()}

    def _chain(self, frame):
        """Return [frame, parent, grandparent, ..., root]."""
        chain = [frame]
        while chain[-1] in self.edges:
            chain.append(self.edges[chain[-1]].parent)
            if len(chain) > 64:
                raise TransformError(f'{frame}: the transform tree has a loop')
        return chain

    def lookup(self, target, source, stamp_ns=None):
        """Return T_target_source (4, 4) at stamp_ns [ns] (None: the latest of every edge).

        Raises TransformError when a frame is unknown, the two are not connected, or an edge
        has no transform at that time (tf2's extrapolation errors).
        """
        target, source = target.lstrip('/'), source.lstrip('/')
        known = self.frames()
        for name in (target, source):
            if name not in known:
                raise TransformError(f'frame {name!r} is unknown (frames: '
                                     f'{", ".join(sorted(known)) or "none"})')
        up, down = self._chain(source), self._chain(target)
        common = next((f for f in up if f in set(down)), None)
        if common is None:
            raise TransformError(f'{source!r} and {target!r} are not connected')
        t_common_source = self._to_root(up, common, stamp_ns)
        t_common_target = self._to_root(down, common, stamp_ns)
        return inverse(t_common_target) @ t_common_source

    def _to_root(self, chain, common, stamp_ns):
        """Return T_common_frame for chain[0] (chain as _chain gives it)."""
        t = np.eye(4)
        for frame in chain[:chain.index(common)]:
            t = self.edges[frame].at(stamp_ns, frame) @ t
        return t

    def newest(self, target, source):
        """Return the newest stamp [ns] at which target <- source can be looked up (the oldest
        of the newest stamps of the dynamic edges between them; None if all are static)."""
        target, source = target.lstrip('/'), source.lstrip('/')
        up, down = self._chain(source), self._chain(target)
        common = next((f for f in up if f in set(down)), None)
        if common is None:
            raise TransformError(f'{source!r} and {target!r} are not connected')
        stamps = [self.edges[f].newest for f in up[:up.index(common)] + down[:down.index(common)]
                  if not self.edges[f].static]
        return min(stamps) if stamps else None


class Odometer:
    """Distance travelled and turning done, integrated from successive poses (x, y, yaw)."""

    def __init__(self):
        self.last = None
        self.distance = 0.0  # [m]
        self.turning = 0.0  # [rad]

    def update(self, x, y, yaw):
        """Add the motion from the previous pose to (x [m], y [m], yaw [rad])."""
        if self.last is not None:
            px, py, pyaw = self.last
            self.distance += math.hypot(x - px, y - py)
            self.turning += abs(math.remainder(yaw - pyaw, 2 * math.pi))
        self.last = (x, y, yaw)
