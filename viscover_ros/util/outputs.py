"""What viscover may replace at an output path: only what it wrote itself, or with --force.

Every output folder viscover writes holds a marker, ``.viscover.json``
(``{"format": 1, "kind": KIND, "written_by": "viscover"}``), put there before anything else.
An existing path is replaced (``run``, ``scene build/synth/fetch``) or continued
(``experiment``) only when it is

- an empty folder, or
- a folder whose marker names the same kind and that holds nothing but the entries that kind
  writes (so a file a user added to a run folder is never deleted with it),

or when ``force`` is given, which replaces a folder of any content. Anything else is refused
with one line naming the folder. A file is never replaced by a folder, and a folder never by a
file, not even with ``force``; nor is the current folder (or one holding it) replaced.

Output files (``bench --json``, ``bench --plot``, ``plot --report``, ``rviz --out``) carry the mark
``viscover-output: KIND`` within their first or last 64 KiB (a JSON key, a closing comment,
image metadata): such a file is replaced, any other only with ``force``.
"""

from dataclasses import dataclass
from fnmatch import fnmatchcase
import os
from pathlib import Path
import shutil

from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError


class OutputError(ViscoverError):
    """An output path holds something viscover may not replace."""


@dataclass(frozen=True)
class Kind:
    """A kind of output folder: its name in the marker, how to call it, what it holds.

    entries: glob patterns of every top-level name viscover writes into it; resume: an
    existing output of this kind is continued (a sweep), not replaced.
    """

    name: str
    title: str
    entries: tuple
    resume: bool = False


VIEWS = ('view.html', 'view_vs_*.html')  # the pages `viscover view RUN` writes into a run
FOLDER_KINDS = {k.name: k for k in (
    Kind('scene', 'scene bundle', ('points.npy', 'cameras.npy', 'scene.yaml', 'map.pgm',
                                   'map.yaml')),
    Kind('run', 'run folder', ('metrics.json', 'observations.csv', 'trajectory.csv',
                               'coverage_curve.csv', 'decisions.csv', 'params.yaml') + VIEWS),
    # robot_*.yaml: the per-robot params files of launches before the flat params file
    Kind('launch', 'launch run folder', ('params.yaml', 'robot_*.yaml', 'robots_*.yaml', 'logs',
                                         'bag', 'metrics.json', 'observations.csv',
                                         'decisions.csv', 'next_goal_timing.csv',
                                         'checkpoint.npz', 'checkpoint.npz.*.table',
                                         'viscover.rviz', 'trajectories.png',
                                         'trajectories.svg') + VIEWS),
    Kind('results', 'results folder', ('runs.csv', 'curves.csv', 'experiment.json',
                                       'sweeps.jsonl', 'runs', 'scenes', 'summary.csv',
                                       'summary.md', 'figures', 'ros', 'ros_runs.csv',
                                       'ros_comparison.csv', 'ros_comparison.md',
                                       'ros_comparison.json'), resume=True),
)}
FILE_KINDS = {'bench': 'benchmark JSON', 'bench-plot': 'benchmark figure',
              'report': 'reproduction report', 'rviz': 'RViz config'}
TEMP_OVERHEAD = 40  # [bytes] a temporary's name adds to its target's (util.atomic)
MARK_PREFIX = 'viscover-output: '
MARK_WINDOW = 65536  # [bytes] where in a file the mark is looked for

CREATE, REPLACE, RESUME = 'create', 'replace', 'resume'


def file_mark(kind):
    """Return the text an output file of ``kind`` carries so that viscover knows it later."""
    assert kind in FILE_KINDS, kind
    return f'{MARK_PREFIX}{kind}'


def _has_mark(path, kind):
    """Return True when the file carries the mark of ``kind`` near its start or its end."""
    try:
        with open(path, 'rb') as f:
            head = f.read(MARK_WINDOW)
            f.seek(max(0, os.fstat(f.fileno()).st_size - MARK_WINDOW))
            tail = f.read(MARK_WINDOW)
    except OSError:
        return False
    mark = file_mark(kind).encode()
    return mark in head or mark in tail


def _holds_cwd(path):
    try:
        cwd = Path.cwd().resolve()
    except OSError:
        return False
    real = path.resolve()
    return real == cwd or real in cwd.parents


def foreign_entries(path, kind):
    """Return the names in folder ``path`` that a ``kind`` output does not write (sorted)."""
    patterns = FOLDER_KINDS[kind].entries + (atomic.MARKER,)
    out = []
    for name in sorted(os.listdir(path)):
        if any(fnmatchcase(name, p) for p in patterns) or atomic.TEMP_RE.match(name):
            continue
        out.append(name)
    return out


def check_writable(path):
    """Raise OutputError when nothing could be written at ``path``: the nearest existing
    folder above it is a file, read-only, not writable by this user, or on a full device."""
    p = Path(os.path.abspath(path))
    base = p if os.path.isdir(p) else p.parent
    while not os.path.lexists(base):
        base = base.parent
    if not base.is_dir():
        raise OutputError(f'{path}: {base} is a file, not a folder')
    try:
        longest = os.pathconf(base, 'PC_NAME_MAX')
    except (OSError, ValueError):
        longest = 255
    for part in p.relative_to(base).parts or (p.name,):
        # a temporary beside it is named .NAME.PID-HOST-XXXXXXXX.tmp
        if len(os.fsencode(part)) + TEMP_OVERHEAD > longest:
            raise OutputError(f'{path}: the name {part[:40]}... is too long ({longest} bytes '
                              f"at most, less {TEMP_OVERHEAD} for viscover's temporaries)")
    if not os.access(base, os.W_OK | os.X_OK):
        try:
            st = os.statvfs(base)
            readonly = bool(st.f_flag & os.ST_RDONLY)
        except OSError:
            readonly = False
        raise OutputError(f'{path}: cannot write in {base} (' +
                          ('read-only file system)' if readonly else 'permission denied)'))
    try:
        st = os.statvfs(base)
    except OSError:
        return
    if st.f_bavail == 0 and st.f_blocks > 0:
        raise OutputError(f'{path}: no space left on the device holding {base}')


def _refuse(path, what, hint='use another path, or --force to replace it'):
    raise OutputError(f'{path}: {what}; {hint}')


def check(path, kind, force=False, in_place=False):
    """Return what writing a ``kind`` output folder at ``path`` does: CREATE, REPLACE or RESUME.

    Raises OutputError (one line naming the path) when the path holds something viscover may
    not replace (see the module docstring). in_place: the output is written where it is (a
    launch, a sweep), so an empty folder, even the current one, is used as it is.
    """
    spec = FOLDER_KINDS[kind]
    if not str(path):
        raise OutputError('the output path is empty')
    p = Path(os.path.abspath(path))
    if not os.path.lexists(p):
        check_writable(p)
        return CREATE
    if p.is_symlink():
        raise OutputError(f'{path}: is a symbolic link; give the folder itself (viscover does '
                          f'not replace links)')
    if not p.is_dir():
        what = 'a file' if p.is_file() else 'not a folder (a device, a pipe, ...)'
        raise OutputError(f'{path}: is {what}; viscover never replaces it with a folder')
    check_writable(p.parent if not in_place else p)
    try:
        empty = not any(os.scandir(p))
    except OSError as exc:
        raise OutputError(f'{path}: cannot read the folder ({exc.strerror})') from None
    found = atomic.read_marker(p)
    if empty and in_place:
        return CREATE
    if os.path.ismount(p):
        raise OutputError(f'{path}: is a mount point, which cannot be replaced; give a folder '
                          f'inside it')
    action = RESUME if spec.resume and found == kind and not force else REPLACE
    if action == REPLACE and _holds_cwd(p):
        raise OutputError(f'{path}: is the current folder (or holds it); viscover does not '
                          f'replace it, use another path')
    if empty or force:
        return action
    if found is None:
        _refuse(path, f'exists and was not written by viscover (no {atomic.MARKER} marker)')
    if found != kind:
        title = FOLDER_KINDS[found].title if found in FOLDER_KINDS else f'{found!r} output'
        _refuse(path, f'is a viscover {title}, not a {spec.title}')
    foreign = foreign_entries(p, kind)
    if foreign:
        more = f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''
        _refuse(path, f'holds {foreign[0]!r}{more}, which viscover did not write there',
                'move it away, or use --force to replace the whole folder')
    return action


def replace_check(kind, force=False):
    """Return the check atomic.folder runs under its lock just before replacing a folder."""
    def run(path):
        check(path, kind, force)
    return run


def claim(path, kind, force=False):
    """Prepare ``path`` for a ``kind`` output written in place (a launch, a sweep); return it.

    A previous output that may be replaced (see ``check``) is moved aside and removed; an
    output to resume is kept. The folder then exists and holds the marker.
    """
    p = Path(os.path.abspath(path))
    action = check(path, kind, force, in_place=True)
    made = atomic.make_parents(p)
    try:
        atomic.clean(p)
        if action == REPLACE and os.path.lexists(p):
            with atomic.parent_lock(p.parent):
                check(path, kind, force, in_place=True)
                old = atomic.old_name(p)
                os.rename(p, old)
            shutil.rmtree(old, ignore_errors=True)
        created = not os.path.lexists(p)
        p.mkdir(exist_ok=True)
        try:
            if atomic.read_marker(p) != kind:
                atomic.write_bytes(p / atomic.MARKER, atomic.marker_text(kind).encode())
        except BaseException:
            if created:
                p.rmdir()  # nothing half-made is left (a full or read-only device)
            raise
    except BaseException:
        atomic.remove_parents(made)
        raise
    return p


def check_file(path, kind, force=False):
    """Check that an output file of ``kind`` may be written at ``path``; return the Path.

    An existing file is replaced when it carries ``file_mark(kind)`` or with ``force``; a
    folder there is refused.
    """
    title = FILE_KINDS[kind]
    if not str(path):
        raise OutputError('the output path is empty')
    p = Path(path)
    if p.is_dir():
        raise OutputError(f'{path}: is a folder; give the name of the {title} file to write')
    if os.path.lexists(p) and not p.is_file():
        raise OutputError(f'{path}: is not a regular file (a device, a pipe, ...)')
    if os.path.lexists(p) and not force and not (not p.is_symlink() and _has_mark(p, kind)):
        _refuse(path, f'exists and is not a {title} viscover wrote')
    check_writable(p)
    return p
