"""Messages <-> numpy arrays, once, both ways. Everything here is pure conversion and checking.

Bad messages raise MessageError with one line saying what is wrong; nodes count and drop them.
"""

import math

import numpy as np

from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg, Path
from sensor_msgs.msg import PointCloud2, PointField

from viscover_ros.core.grid import OccupancyGrid
from viscover_ros.core.motion import wrap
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
