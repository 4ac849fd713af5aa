"""The fields of a run folder's metrics.json that viscover view reads, each checked for its type.

metrics.json is a file a user may hand-edit, truncate or take from another version; the viewer
reads some of its fields (the scene to show, the team size, the parameters of the replay, the
counts it checks the replay against, the per-robot table) and shows the rest as they are. A
field of the wrong type is a ViewError of one line naming the file and the field, never a
traceback. A field that is absent (or null) falls back as the page says: the scene to --scene
or the parameters', the team size to the parameters', the counts to no check.
"""

import csv
import math

from viscover_ros.core import params as P
from viscover_ros.util.errors import ConfigError, ViscoverError

MAX_ROBOTS = int(P.BY_NAME['robots'].hi)  # a team of the schema's size at most


class ViewError(ViscoverError):
    """A run folder cannot be shown (missing or unreadable files, no scene)."""


def _shown(value):
    """Return a value as an error message quotes it (type and at most 60 characters)."""
    text = repr(value)
    return f'{type(value).__name__} {text if len(text) <= 60 else text[:57] + "..."}'


def _is_int(value):
    return isinstance(value, int) and not isinstance(value, bool)


def _optional_text(path, doc, field):
    value = doc.get(field)
    if value is not None and not isinstance(value, str):
        raise ViewError(f'{path}: {field}: expected a string, found {_shown(value)}')


def _optional_count(path, doc, field, lo=0, hi=None):
    value = doc.get(field)
    if value is None:
        return
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = doc[field] = int(value)  # 22.0 is 22, as the bundle reader takes it
    if not _is_int(value) or value < lo or (hi is not None and value > hi):
        top = f' to {hi}' if hi is not None else ''
        raise ViewError(f'{path}: {field}: expected an integer from {lo}{top}, found '
                        f'{_shown(value)}')


def check_metrics(path, doc):
    """Return metrics.json's document ``doc`` with the fields the viewer reads checked.

    path: the file, as errors name it. params: a mapping whose entries that are parameters of
    the schema are checked by it (the others are shown as they are); scene, engine: strings;
    robots: an integer from 1 to MAX_ROBOTS; voxels_observed, voxels_full: integers >= 0;
    per_robot: a list of mappings. Each may be absent or null. Raises ViewError (one line).
    """
    if not isinstance(doc, dict):
        raise ViewError(f'{path}: expected a mapping of metrics, found {type(doc).__name__}')
    params = doc.get('params')
    if not isinstance(params, dict):
        raise ViewError(f'{path}: params: expected a mapping of parameter: value, found '
                        f'{_shown(params)}' if 'params' in doc else
                        f'{path}: expected a metrics document with "params"')
    known = {k: v for k, v in params.items() if k in P.BY_NAME}
    try:
        P.validate(known)
    except ConfigError as exc:
        raise ViewError(f'{path}: params: {exc}') from None
    for field in ('scene', 'engine'):
        _optional_text(path, doc, field)
    _optional_count(path, doc, 'robots', 1, MAX_ROBOTS)
    for field in ('voxels_observed', 'voxels_full'):
        _optional_count(path, doc, field)
    per_robot = doc.get('per_robot')
    if per_robot is not None:
        if not isinstance(per_robot, list):
            raise ViewError(f'{path}: per_robot: expected a list of mappings, found '
                            f'{_shown(per_robot)}')
        for i, row in enumerate(per_robot):
            if not isinstance(row, dict):
                raise ViewError(f'{path}: per_robot[{i}]: expected a mapping, found '
                                f'{_shown(row)}')
    return doc


def csv_lines(path, header, missing='missing'):
    """Yield (line number, row) of the CSV file ``path`` after its header, which must be
    ``header``; ViewError of one line naming the file when it is missing (``missing`` says
    what that means), unreadable or headed otherwise. Rows are checked by the caller."""
    try:
        with open(path, newline='') as f:
            reader = csv.reader(f)
            got = next(reader, None)
            if got is None or tuple(got) != tuple(header):
                raise ViewError(f'{path}: expected the header {",".join(header)}')
            yield from enumerate(reader, start=2)
    except FileNotFoundError:
        raise ViewError(f'{path}: {missing}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ViewError(f'{path}: cannot read ({exc})') from None
