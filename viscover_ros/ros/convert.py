"""Messages <-> numpy arrays, once, both ways. Everything here is pure conversion and checking.

Bad messages raise MessageError with one line saying what is wrong; nodes count and drop them.
"""

import math

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from viscover_ros.core import transforms as T
from viscover_ros.core.costs import wrap
from viscover_ros.core.grid import OccupancyGrid
from viscover_ros.core.visibility import HEADINGS

QUATERNION_TOLERANCE = 1e-3  # |q| must be within this of 1
HEADING_SNAP = 1e-9  # [rad] yaw this close to a principal heading is that heading exactly
OBS_DTYPE = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('index', '<i4')])
_FIELD_TYPES = {PointField.INT8: 'i1', PointField.UINT8: 'u1', PointField.INT16: 'i2',
                PointField.UINT16: 'u2', PointField.INT32: 'i4', PointField.UINT32: 'u4',
                PointField.FLOAT32: 'f4', PointField.FLOAT64: 'f8'}


class MessageError(ValueError):
    """A message cannot be used (wrong fields, non-finite values, non-unit quaternion, ...)."""


def pose_msg(x, y, yaw, z=0.0):
    """Return a geometry_msgs/Pose for a planar pose (x, y [m], yaw [rad])."""
    p = Pose()
    p.position.x, p.position.y, p.position.z = float(x), float(y), float(z)
    p.orientation.z = math.sin(yaw / 2.0)
    p.orientation.w = math.cos(yaw / 2.0)
    return p


def pose_stamped(x, y, yaw, frame, stamp):
    """Return a PoseStamped of a planar pose."""
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp = stamp
    msg.pose = pose_msg(x, y, yaw)
    return msg


def planar_pose(pose):
    """Return (x, y, yaw) of a geometry_msgs/Pose; raise MessageError if it is not usable."""
    p, q = pose.position, pose.orientation
    vals = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in vals):
        raise MessageError('pose has non-finite values')
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise MessageError(f'pose quaternion is not unit (|q| = {norm:.6g})')
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    # goals and start poses use the headings k pi/4 of Theta; the quaternion round trip can be
    # an ulp off, which would make the ROS graph's decisions differ from the headless runner's
    k = round(yaw / (math.pi / 4))
    if abs(yaw - k * math.pi / 4) < HEADING_SNAP:
        yaw = float(wrap(HEADINGS[k % len(HEADINGS)]))
    return float(p.x), float(p.y), float(yaw)


def points_cloud(xyz, index, frame, stamp):
    """Return a PointCloud2 with fields x, y, z (float32 [m]) and index (int32).

    xyz: (M, 3) float; index: (M,) int, the points' indices in the scene (-1 if none).
    """
    arr = np.zeros(len(xyz), dtype=OBS_DTYPE)
    if len(xyz):
        arr['x'], arr['y'], arr['z'] = np.asarray(xyz, dtype=np.float64).T
        arr['index'] = index
    return structured_cloud(arr, frame, stamp)


def structured_cloud(arr, frame, stamp):
    """Return a PointCloud2 (height 1, dense, little-endian) of a structured array, one
    PointField per field (float32, int32 or uint32)."""
    codes = {v: k for k, v in _FIELD_TYPES.items()}
    msg = PointCloud2()
    msg.header.frame_id = frame
    msg.header.stamp = stamp
    msg.height, msg.width = 1, len(arr)
    msg.fields = [PointField(name=n, offset=arr.dtype.fields[n][1],
                             datatype=codes[arr.dtype.fields[n][0].str[1:]], count=1)
                  for n in arr.dtype.names]
    msg.is_bigendian = False
    msg.point_step = arr.dtype.itemsize
    msg.row_step = msg.point_step * msg.width
    msg.is_dense = True
    msg.data = arr.tobytes()
    return msg


def cloud_fields(msg, required):
    """Return {name: numpy array} of a PointCloud2's fields; raise MessageError if malformed.

    required: field names that must be present (any numeric type, count 1).
    """
    if msg.height * msg.width == 0:
        return {n: np.zeros(0) for n in required}
    if msg.is_bigendian:
        raise MessageError('big-endian point clouds are not supported')
    fields = {f.name: f for f in msg.fields}
    for name in required:
        if name not in fields:
            raise MessageError(f'point cloud lacks field {name!r} (has '
                               f'{", ".join(fields) or "none"})')
    if msg.point_step <= 0 or msg.row_step < msg.point_step * msg.width:
        raise MessageError(f'point cloud has point_step {msg.point_step} and row_step '
                           f'{msg.row_step} for width {msg.width}')
    if len(msg.data) != msg.row_step * msg.height:
        raise MessageError(f'point cloud data holds {len(msg.data)} bytes, expected '
                           f'row_step x height = {msg.row_step * msg.height}')
    names, formats, offsets = [], [], []
    for name in required:
        f = fields[name]
        code = _FIELD_TYPES.get(f.datatype)
        if code is None or f.count != 1:
            raise MessageError(f'point cloud field {name!r} has datatype {f.datatype} and '
                               f'count {f.count}')
        if f.offset + np.dtype(code).itemsize > msg.point_step:
            raise MessageError(f'point cloud field {name!r} at offset {f.offset} does not fit '
                               f'in point_step {msg.point_step}')
        names.append(name)
        formats.append('<' + code)
        offsets.append(f.offset)
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': msg.point_step})
    rows = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.row_step)
    flat = np.ascontiguousarray(rows[:, :msg.point_step * msg.width]).reshape(-1)
    arr = flat.view(dtype)
    return {n: np.asarray(arr[n]) for n in names}


def observation_points(msg):
    """Return (xyz (M, 3) float64 [m], index (M,) int64) of an Observation's cloud.

    The index field is optional (real robots have none: -1). Raises MessageError for a
    malformed cloud or non-finite coordinates.
    """
    has_index = any(f.name == 'index' for f in msg.fields)
    f = cloud_fields(msg, ('x', 'y', 'z', 'index') if has_index else ('x', 'y', 'z'))
    xyz = np.column_stack([f['x'], f['y'], f['z']]).astype(np.float64)
    if not np.isfinite(xyz).all():
        raise MessageError('point cloud has non-finite coordinates')
    index = (f['index'].astype(np.int64) if has_index
             else np.full(len(xyz), -1, dtype=np.int64))
    return xyz, index


def occupancy_msg(occ, frame, stamp):
    """Return a nav_msgs/OccupancyGrid (row-major, x fastest) of a core OccupancyGrid."""
    msg = OccupancyGridMsg()
    msg.header.frame_id = frame
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(occ.resolution)
    msg.info.width, msg.info.height = int(occ.shape[0]), int(occ.shape[1])
    msg.info.origin = pose_msg(occ.origin[0], occ.origin[1], 0.0)
    msg.data = occ.cells.T.astype(np.int8).ravel().tolist()
    return msg


def occupancy_from_msg(msg):
    """Return a core OccupancyGrid of a nav_msgs/OccupancyGrid."""
    w, h = msg.info.width, msg.info.height
    cells = np.asarray(msg.data, dtype=np.int8).reshape(h, w).T.copy()
    o = msg.info.origin.position
    return OccupancyGrid(cells, (o.x, o.y), msg.info.resolution)


def xyz_cloud(xyz, frame, stamp, extra=None):
    """Return a PointCloud2 of float32 x, y, z plus float32 fields in ``extra`` {name: (M,)}.

    A field named ``rgb`` is packed as RViz and Foxglove expect (uint32 0x00RRGGBB read as
    float32).
    """
    extra = extra or {}
    names = ['x', 'y', 'z'] + list(extra)
    dtype = np.dtype([(n, '<f4') for n in names])
    arr = np.zeros(len(xyz), dtype=dtype)
    if len(xyz):
        arr['x'], arr['y'], arr['z'] = np.asarray(xyz, dtype=np.float64).T
        for n, v in extra.items():
            if n == 'rgb':
                arr[n] = np.asarray(v, dtype=np.uint32).view(np.float32)
            else:
                arr[n] = v
    return structured_cloud(arr, frame, stamp)


def coverage_rgb(psi):
    """Return packed 0x00RRGGBB (M,) uint32 of coverage psi in [0, 1]: blue 0, green 0.5, red 1."""
    psi = np.clip(np.asarray(psi, dtype=np.float64), 0.0, 1.0)
    r = np.clip(2.0 * psi - 1.0, 0.0, 1.0)
    b = np.clip(1.0 - 2.0 * psi, 0.0, 1.0)
    g = 1.0 - r - b
    r, g, b = ((255 * c).astype(np.uint32) for c in (r, g, b))
    return (r << 16) | (g << 8) | b


def path_msg(points_xy, yaw_end, frame, stamp):
    """Return a nav_msgs/Path through waypoints (K, 2) [m] (each pose faces the next one)."""
    msg = Path()
    msg.header.frame_id = frame
    msg.header.stamp = stamp
    pts = np.asarray(points_xy, dtype=np.float64)
    for k, (x, y) in enumerate(pts):
        if k + 1 < len(pts):
            yaw = math.atan2(pts[k + 1][1] - y, pts[k + 1][0] - x)
        else:
            yaw = yaw_end
        msg.poses.append(pose_stamped(x, y, yaw, frame, stamp))
    return msg


def duration_msg(seconds):
    """Return a builtin_interfaces/Duration of ``seconds`` (>= 0)."""
    ns = int(round(max(float(seconds), 0.0) * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_msg(ns):
    """Return a builtin_interfaces/Time of integer nanoseconds."""
    return Time(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000)


def stamp_ns(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def transform_msg(t, parent, child, stamp):
    """Return a geometry_msgs/TransformStamped of T_parent_child (4, 4)."""
    msg = TransformStamped()
    msg.header.frame_id = parent
    msg.header.stamp = stamp
    msg.child_frame_id = child
    (x, y, z), (qx, qy, qz, qw) = T.translation_quaternion(t)
    tr, rot = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = float(x), float(y), float(z)
    rot.x, rot.y, rot.z, rot.w = float(qx), float(qy), float(qz), float(qw)
    return msg


def planar_transform_msg(x, y, yaw, parent, child, stamp):
    """Return a geometry_msgs/TransformStamped of a planar T_parent_child (x, y [m], yaw
    [rad]): what transform_msg gives for T.planar(x, y, yaw), without a rotation matrix (the
    simulators publish two per robot at update_rate)."""
    msg = TransformStamped()
    msg.header.frame_id = parent
    msg.header.stamp = stamp
    msg.child_frame_id = child
    tr, rot = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y = float(x), float(y)
    rot.z, rot.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
    return msg


def transform_edges(msg):
    """Return [(parent, child, stamp [ns], T (4, 4))] of a tf2_msgs/TFMessage; raise
    MessageError for a non-finite transform or a non-unit quaternion."""
    out = []
    for ts in msg.transforms:
        tr, q = ts.transform.translation, ts.transform.rotation
        vals = (tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in vals):
            raise MessageError(f'transform {ts.header.frame_id} -> {ts.child_frame_id} has '
                               f'non-finite values')
        norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise MessageError(f'transform {ts.header.frame_id} -> {ts.child_frame_id}: '
                               f'quaternion is not unit (|q| = {norm:.6g})')
        out.append((ts.header.frame_id, ts.child_frame_id, stamp_ns(ts.header.stamp),
                    T.matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))))
    return out


# robot colours of the markers (RGB in [0, 1]); robot i takes PALETTE[i % len]
PALETTE = ((0.90, 0.10, 0.10), (0.10, 0.60, 0.10), (0.10, 0.30, 0.90), (0.90, 0.60, 0.00),
           (0.60, 0.10, 0.80), (0.00, 0.70, 0.70), (0.50, 0.50, 0.50), (0.80, 0.30, 0.50))
HEAT_HEIGHT = 0.05  # [m] thickness of the heat map's cells


def heat_rgb(values):
    """Return (K, 3) colours in [0, 1] of values (K,): blue for the lowest, red the highest."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return np.zeros((0, 3))
    lo, hi = float(v.min()), float(v.max())
    f = (v - lo) / (hi - lo) if hi > lo else np.ones_like(v)
    return np.column_stack([f, 1.0 - np.abs(2.0 * f - 1.0), 1.0 - f])


def _marker(ns, mid, kind, frame, stamp, rgb, alpha=1.0):
    m = Marker()
    m.header.frame_id = frame
    m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = ns, int(mid), kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))
    return m


def _points(xyz):
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in np.asarray(xyz)]


def coverage_markers(robots, cells_xy, utility, cell_size, camera_height, frame, stamp):
    """Return the controller's visualization_msgs/MarkerArray.

    robots: [(id, pose (x, y, yaw) of its last view, goal (x, y, yaw) or None, frustum
    segments (K, 2, 3) [m], state text)]; cells_xy (K, 2) [m] and utility (K,): the last
    decision's candidate cells and their best utilities (None: no decision yet), drawn as a
    heat map of cubes; cell_size [m]. Namespaces: goal, frustum, name, heat; ids are robot ids.
    """
    out = MarkerArray()
    out.markers.append(Marker(action=Marker.DELETEALL))
    for robot, pose, goal, frustum, state in robots:
        rgb = PALETTE[robot % len(PALETTE)]
        if goal is not None:
            m = _marker('goal', robot, Marker.ARROW, frame, stamp, rgb)
            m.pose = pose_msg(goal[0], goal[1], goal[2], camera_height)
            m.scale.x, m.scale.y, m.scale.z = 1.5, 0.25, 0.25
            out.markers.append(m)
        m = _marker('frustum', robot, Marker.LINE_LIST, frame, stamp, rgb, 0.8)
        m.scale.x = 0.05
        m.points = _points(np.asarray(frustum).reshape(-1, 3))
        out.markers.append(m)
        m = _marker('name', robot, Marker.TEXT_VIEW_FACING, frame, stamp, rgb)
        m.pose.position.x, m.pose.position.y = float(pose[0]), float(pose[1])
        m.pose.position.z = float(camera_height) + 1.0
        m.scale.z = 1.0
        m.text = f'robot_{robot} ({state})'
        out.markers.append(m)
    if cells_xy is not None and len(cells_xy):
        m = _marker('heat', 0, Marker.CUBE_LIST, frame, stamp, (1.0, 1.0, 1.0), 0.6)
        m.scale.x = m.scale.y = float(cell_size)
        m.scale.z = HEAT_HEIGHT
        xy = np.asarray(cells_xy, dtype=np.float64)
        m.points = _points(np.column_stack([xy, np.zeros(len(xy))]))
        m.colors = [ColorRGBA(r=float(r), g=float(g), b=float(b), a=0.6)
                    for r, g, b in heat_rgb(utility)]
        out.markers.append(m)
    return out
