"""A camera's record of each robot's next view step and of the views it sent that are not yet
acknowledged: STEP_DIR/robot_<i>/camera_step.json.

A robot's views are known by (robot, step) everywhere downstream: its coverage node drops a
step it holds as a duplicate, and the peers' summaries list held steps per robot. A camera that
is restarted must therefore go on from the step after the last one it may have sent, never
from 0, and send again the views it had sent that the coverage node never acknowledged (the
sender's buffer dies with the process; a view sent must never be lost). It writes
``{"format": 2, "written_by": "viscover camera_sim", "robot": i, "next_step": n,
"pending": [view, ...]}`` atomically (a temporary file in the same folder, fsync, rename:
util.atomic) before it sends step n - 1, again when acknowledgements remove views, and reads
it back when it starts serving the robot.

A pending view (``PendingView``) is what rebuilds the same Observation exactly: its step, the
robot's true pose (x, y, yaw) [m, rad] the camera saw from (the visible points are the
visibility model's deterministic function of it), the odometer (distance_m [m], turning_rad
[rad]), the header stamp (integer nanoseconds) and frame_id, and the cloud's point count and
CRC-32 (of PointCloud2.data), by which a camera whose scene or camera parameters changed
knows that its rebuilt view is not the one it sent. JSON keeps every float64 exactly (Python
writes the shortest repr that reads back the same bits). Format 1 files (no pending views)
are still read, as having none.

A file at that path that this module did not write (not JSON, or without its marks) is never
replaced: ``read`` raises StepFileError and the camera does not serve the robot.
"""

from dataclasses import dataclass
import json
import math
from pathlib import Path

from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

FORMAT = 2
FORMATS = (1, 2)  # read; format 1: next_step only
WRITTEN_BY = 'viscover camera_sim'
FILE_NAME = 'camera_step.json'


class StepFileError(ViscoverError):
    """A step file that cannot be read, or is not the camera's."""


@dataclass(frozen=True)
class PendingView:
    """A view sent and not yet acknowledged, as recorded (see the module).

    step: the robot's view counter; pose: (x, y, yaw) [m, rad] float, the true pose seen from;
    distance [m], turning [rad]: the odometer; stamp: the header stamp [ns since the epoch];
    frame: the header frame_id; points: how many points the cloud holds; crc32: of its data.
    """

    step: int
    pose: tuple
    distance: float
    turning: float
    stamp: int
    frame: str
    points: int
    crc32: int

    def to_doc(self):
        """Return the JSON document of this view."""
        return {'step': int(self.step), 'pose': [float(v) for v in self.pose],
                'distance_m': float(self.distance), 'turning_rad': float(self.turning),
                'stamp_ns': int(self.stamp), 'frame': str(self.frame),
                'points': int(self.points), 'crc32': int(self.crc32)}

    @classmethod
    def from_doc(cls, doc):
        """Return the view of a JSON document; raise ValueError when it is not one."""
        if not isinstance(doc, dict):
            raise ValueError('not an object')
        ints = {k: doc.get(k) for k in ('step', 'stamp_ns', 'points', 'crc32')}
        for k, v in ints.items():
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f'{k} {v!r}')
        pose = doc.get('pose')
        if not isinstance(pose, list) or len(pose) != 3 or not all(_real(v) for v in pose):
            raise ValueError(f'pose {pose!r}')
        floats = [doc.get('distance_m'), doc.get('turning_rad')]
        # an odometer may be written as NaN or Infinity (what the robot reported; the coverage
        # node refuses such a view, and acknowledges it)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in floats):
            raise ValueError(f'odometer {floats!r}')
        if not isinstance(doc.get('frame'), str):
            raise ValueError(f'frame {doc.get("frame")!r}')
        return cls(ints['step'], tuple(float(v) for v in pose), float(floats[0]),
                   float(floats[1]), ints['stamp_ns'], doc['frame'], ints['points'],
                   ints['crc32'])


def _real(v):
    """Return True when ``v`` is a finite JSON number."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def path(step_dir, robot):
    """Return the step file of ``robot`` under ``step_dir``."""
    return Path(step_dir) / f'robot_{int(robot)}' / FILE_NAME


def read_record(step_dir, robot):
    """Return (next step, [PendingView] by step) of ``robot`` as recorded under ``step_dir``
    ((0, []) when there is no file; a format 1 file has no pending views).

    Raise StepFileError when the file exists and is not one ``write`` wrote for that robot.
    """
    where = path(step_dir, robot)
    try:
        text = where.read_text(encoding='utf-8')
    except FileNotFoundError:
        return 0, []
    except (OSError, UnicodeDecodeError) as exc:
        raise StepFileError(f'{where}: not readable ({exc})') from None
    try:
        doc = json.loads(text)
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or doc.get('written_by') != WRITTEN_BY \
            or doc.get('format') not in FORMATS:
        raise StepFileError(f'{where}: not a camera step file viscover wrote; left as it is')
    step = doc.get('next_step')
    if doc.get('robot') != int(robot) or not isinstance(step, int) or isinstance(step, bool) \
            or step < 0:
        raise StepFileError(f"{where}: not robot {robot}'s next step (robot "
                            f'{doc.get("robot")!r}, next_step {step!r}); left as it is')
    docs = doc.get('pending', []) if doc['format'] >= 2 else []
    if not isinstance(docs, list):
        raise StepFileError(f'{where}: pending is not a list; left as it is')
    try:
        pending = sorted((PendingView.from_doc(d) for d in docs), key=lambda v: v.step)
    except ValueError as exc:
        raise StepFileError(f'{where}: a pending view is not one ({exc}); left as it is') \
            from None
    if any(v.step >= step for v in pending) or len({v.step for v in pending}) < len(pending):
        raise StepFileError(f'{where}: pending steps {[v.step for v in pending]} are not '
                            f'distinct steps below next_step {step}; left as it is')
    return step, pending


def read(step_dir, robot):
    """Return ``robot``'s next step as recorded under ``step_dir`` (0 when there is no file).

    Raise StepFileError when the file exists and is not one ``write`` wrote for that robot.
    """
    return read_record(step_dir, robot)[0]


def write(step_dir, robot, next_step, pending=()):
    """Record ``next_step`` as ``robot``'s next step under ``step_dir``, with its views sent
    and not acknowledged (``pending``: PendingView), atomically; its folder is made when
    missing. Raise OSError when it cannot be written."""
    atomic.write_json(path(step_dir, robot), {
        'format': FORMAT, 'written_by': WRITTEN_BY, 'robot': int(robot),
        'next_step': int(next_step),
        'pending': [v.to_doc() for v in sorted(pending, key=lambda v: v.step)]})
