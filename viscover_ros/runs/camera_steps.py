"""A camera's record of each robot's next view step: STEP_DIR/robot_<i>/camera_step.json.

A robot's views are known by (robot, step) everywhere downstream: its coverage node drops a
step it holds as a duplicate, and the peers' summaries list held steps per robot. A camera that
is restarted must therefore go on from the step after the last one it may have sent, never
from 0. It writes ``{"format": 1, "written_by": "viscover camera_sim", "robot": i,
"next_step": n}`` atomically (a temporary file in the same folder, fsync, rename:
util.atomic) before it sends step n - 1, and reads it back when it starts serving the robot.

A file at that path that this module did not write (not JSON, or without its marks) is never
replaced: ``read`` raises StepFileError and the camera does not serve the robot.
"""

import json
from pathlib import Path

from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

FORMAT = 1
WRITTEN_BY = 'viscover camera_sim'
FILE_NAME = 'camera_step.json'


class StepFileError(ViscoverError):
    """A step file that cannot be read, or is not the camera's."""


def path(step_dir, robot):
    """Return the step file of ``robot`` under ``step_dir``."""
    return Path(step_dir) / f'robot_{int(robot)}' / FILE_NAME


def read(step_dir, robot):
    """Return ``robot``'s next step as recorded under ``step_dir`` (0 when there is no file).

    Raise StepFileError when the file exists and is not one ``write`` wrote for that robot.
    """
    where = path(step_dir, robot)
    try:
        text = where.read_text(encoding='utf-8')
    except FileNotFoundError:
        return 0
    except (OSError, UnicodeDecodeError) as exc:
        raise StepFileError(f'{where}: not readable ({exc})') from None
    try:
        doc = json.loads(text)
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or doc.get('written_by') != WRITTEN_BY \
            or doc.get('format') != FORMAT:
        raise StepFileError(f'{where}: not a camera step file viscover wrote; left as it is')
    step = doc.get('next_step')
    if doc.get('robot') != int(robot) or not isinstance(step, int) or isinstance(step, bool) \
            or step < 0:
        raise StepFileError(f"{where}: not robot {robot}'s next step (robot "
                            f'{doc.get("robot")!r}, next_step {step!r}); left as it is')
    return step


def write(step_dir, robot, next_step):
    """Record ``next_step`` as ``robot``'s next step under ``step_dir`` (atomically; its
    folder is made when missing). Raise OSError when it cannot be written."""
    atomic.write_json(path(step_dir, robot), {'format': FORMAT, 'written_by': WRITTEN_BY,
                                              'robot': int(robot),
                                              'next_step': int(next_step)})
