"""Whether an observation or a next-goal request is plausible, before the controller uses it.

A message can be well formed (finite values, a unit quaternion, a valid cloud) and still wrong:
a camera pose at x = 1e30, an odometer that runs backwards, a stamp from 1970, a pose in the
``odom`` frame handed over as if it were ``map``. These pure checks take the values a node
converted from its message once (convert.py) and say what is implausible; the node drops and
counts the message by the returned reason, like every other bad message.

Rules (SPEC.md's contract: everything is in the map frame, odometers count from 0 and only go
up, the robots drive on the map):

- frame: the observation's header and its cloud's header name ``map_frame`` (an empty frame_id
  is not taken as the map frame); a next-goal request's pose names a frame, which the node
  transforms into ``map_frame`` through TF (an empty one is refused, as tf2 refuses an empty
  frame id and nav2's planner then fails the goal: the same rule as diffdrive_sim's
  NavigateToPose);
- pose: the camera's (x, y) lies on the map, the voxel grid's x/y extent, within one cell;
- odometer: ``distance_m`` is at least 0 and at most ODOMETER_SLACK times the battery
  (``max_travel``), never less than an earlier observation's of the same robot nor more than a
  later one's (steps order the observations); ``turning_rad`` is at least 0 and at most
  MAX_TURNING;
- stamp: set (0 is an unset stamp), and not more than STAMP_TOLERANCE before the run began
  (the controller's first start, kept across restarts; the future is checked as malformed).
"""

from bisect import bisect_left, insort

STAMP_TOLERANCE = 60.0  # [s] clock skew and start-up order allowed before the run's start
ODOMETER_SLACK = 2.0  # an odometer beyond this times max_travel is absurd (noise adds a bit)
MAX_TURNING = 1e7  # [rad] about 1.6 million turns: more is not a robot's odometer
ODOMETER_TOLERANCE = 1e-9  # [m] relative, for odometers that must not decrease

FRAME = 'frame'
POSE = 'pose_outside_map'
ODOMETER = 'odometer'
STAMP = 'stamp'
REASONS = (FRAME, POSE, ODOMETER, STAMP)


def map_bounds(grid):
    """Return (x_min, x_max, y_min, y_max) [m] where a robot may be: the voxel grid's x/y
    extent grown by one cell. grid: core.grid.VoxelGrid."""
    ox, oy, _ = grid.origin
    ex, ey, _ = grid.extent
    s = grid.size
    return (ox - s, ox + ex + s, oy - s, oy + ey + s)


def frame_problem(frame, map_frame, what='header'):
    """Return None when ``frame`` is the map frame, else the reason's detail."""
    if frame == map_frame:
        return None
    shown = 'empty' if not frame else repr(frame[:40])
    return f'{what} frame_id is {shown}, expected {map_frame!r}'


def observation_problem(frame, cloud_frame, map_frame, xy, stamp, run_started, distance,
                        turning, before, after, bounds, max_travel):
    """Return None when an observation is plausible, else (reason, detail).

    frame, cloud_frame: the header frame_ids of the observation and of its cloud; xy: the
    camera's (x, y) [m]; stamp, run_started: [s] since the epoch (0: unset); distance [m],
    turning [rad]: its odometer; before, after: the odometers [m] of the same robot's nearest
    earlier and later fused steps (None when there is none); bounds: map_bounds(); max_travel:
    the battery [m]. The values are finite (convert.py checked).
    """
    for f, what in ((frame, 'header'), (cloud_frame, 'cloud')):
        text = frame_problem(f, map_frame, what)
        if text:
            return FRAME, text
    x, y = xy
    x_min, x_max, y_min, y_max = bounds
    if not (x_min <= x <= x_max and y_min <= y <= y_max):
        return POSE, (f'camera at ({x:.6g}, {y:.6g}), outside the map [{x_min:g}, {x_max:g}] x '
                      f'[{y_min:g}, {y_max:g}] m')
    limit = ODOMETER_SLACK * max_travel
    if not 0.0 <= distance <= limit:
        return ODOMETER, (f'distance_m {distance:.6g} is outside [0, {limit:g}] m (twice the '
                          f'battery)')
    if not 0.0 <= turning <= MAX_TURNING:
        return ODOMETER, f'turning_rad {turning:.6g} is outside [0, {MAX_TURNING:g}] rad'
    tol = ODOMETER_TOLERANCE * max(1.0, distance)
    if before is not None and distance < before - tol:
        return ODOMETER, (f'distance_m {distance:.6g} went backwards (an earlier step had '
                          f'{before:.6g})')
    if after is not None and distance > after + tol:
        return ODOMETER, (f"distance_m {distance:.6g} exceeds a later step's {after:.6g}")
    if stamp == 0.0:
        return STAMP, 'the stamp is not set (0)'
    if stamp < run_started - STAMP_TOLERANCE:
        return STAMP, (f'stamped {run_started - stamp:.0f} s before the run began')
    return None


def goal_request_problem(frame, map_frame):
    """Return None when a next-goal request's pose names a frame (``map_frame``, or one the node
    transforms into it through TF), else why not: an empty frame_id, which tf2 cannot look up
    and which is not taken as ``map_frame``."""
    if frame:
        return None
    return (f'pose frame_id is empty: name the frame the pose is in ({map_frame!r}, or any '
            f'frame TF connects to it)')


class Odometers:
    """Each robot's fused odometers by step, to tell an odometer that goes backwards."""

    def __init__(self):
        self._steps = {}  # robot -> sorted steps
        self._values = {}  # robot -> {step: distance [m]}

    def neighbours(self, robot, step):
        """Return (odometer of the nearest earlier step, of the nearest later step) or None."""
        steps = self._steps.get(robot, [])
        values = self._values.get(robot, {})
        k = bisect_left(steps, step)
        before = values[steps[k - 1]] if k > 0 else None
        later = k + 1 if k < len(steps) and steps[k] == step else k
        after = values[steps[later]] if later < len(steps) else None
        return before, after

    def add(self, robot, step, distance):
        """Record the odometer [m] of a fused observation."""
        values = self._values.setdefault(robot, {})
        if step not in values:
            insort(self._steps.setdefault(robot, []), step)
        values[step] = float(distance)

    def __len__(self):
        return sum(len(v) for v in self._values.values())
