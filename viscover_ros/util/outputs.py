"""What viscover may replace at an output path: only what it wrote itself, at every depth.

Every output folder viscover writes holds a marker, ``.viscover.json``, put there before
anything else: ``{"format": 2, "kind": KIND, "written_by": "viscover", "complete": C,
"files": {PATH: [SIZE, MTIME_NS]}, "folders": [PATH]}``. Once the output is written
(``complete`` true) the marker lists every file and folder viscover wrote in it, at every
depth: a scene bundle or a run folder when it is swapped into place (util.atomic.folder), a
launch run folder when the launcher has stopped its graph, a results folder when its sweep
ends (``seal``); a page ``viscover view`` adds to a run folder is added to it (``record``).
While viscover is still writing into a folder (``complete`` false: a launch under way, or one
whose launcher was killed; a sweep) and in the markers of earlier versions (format 1, no
list), only the paths the kind writes, by name (``Kind.written``: ``bag/*.mcap``, not
``bag/*``), count as viscover's. A subfolder with a marker of its own (a run folder under a
results folder's ``runs/``) is judged by its own marker.

An existing path is replaced (``run``, ``scene build/synth/fetch``, ``launch``) or continued
(``experiment``) only when it is an empty folder, or a folder whose marker names the same
kind and whose every entry, at every depth, viscover wrote: listed with the size and the
modification time it has now (a file a user edited in place has another time), or written
by name while the marker is not complete. ``force`` replaces a viscover output of another
kind, or a sweep's results afresh; it never deletes what viscover did not write: a folder
holding anything else (a user's ``bag/notes.txt``, a ``robot_0.yaml`` no launch listed, an
edited ``metrics.json``) is refused, with or without ``force``, with one line naming the first
such path. A file is never replaced by a folder, nor a folder by a file; nor is the current
folder (or one holding it); nor an output that is, holds or lies inside an input of the same
command (``check_apart``).

Why size and modification time, not a digest: see util.atomic.manifest.

Output files (``bench --json``, ``bench --plot``, ``plot --report``, ``rviz --out``) carry the mark
``viscover-output: KIND`` within their first or last 64 KiB (a JSON key, a closing comment,
image metadata): such a file is replaced, any other only with ``force`` (the user named that
file as the output), and never an input of the command.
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

    written: glob patterns (one per path segment, ``*`` never crosses a ``/``) of every path
    viscover writes into it, at every depth, folders included; nested: patterns of the
    subfolders that are outputs of their own (with their own marker); resume: an existing
    output of this kind is continued (a sweep), not replaced.
    """

    name: str
    title: str
    written: tuple
    nested: tuple = ()
    resume: bool = False


VIEWS = ('view.html', 'view_vs_*.html')  # the pages `viscover view RUN` writes into a run
# a decentralised launch's robot_<i>/: that robot's coverage_controller's files and its
# camera's step record (a pattern ending in '/' names folders only: robot_0.yaml is no robot's)
ROBOT_FOLDERS = ('robot_[0-9]*/',) + tuple(
    f'robot_[0-9]*/{name}' for name in (
        'metrics.json', 'observations.csv', 'decisions.csv', 'next_goal_timing.csv',
        'checkpoint.npz', 'checkpoint.npz.*.table', 'trajectories.png', 'trajectories.svg',
        'camera_step.json'))
FOLDER_KINDS = {k.name: k for k in (
    Kind('scene', 'scene bundle', ('points.npy', 'cameras.npy', 'scene.yaml', 'map.pgm',
                                   'map.yaml')),
    Kind('run', 'run folder', ('metrics.json', 'observations.csv', 'trajectory.csv',
                               'coverage_curve.csv', 'decisions.csv', 'params.yaml',
                               'peers.csv') + VIEWS),
    # the launcher's files, the controller's, the explorers' request logs, rcl's logs (the
    # launcher points ROS_LOG_DIR at logs/ros) and the recorder's bag
    Kind('launch', 'launch run folder', ('params.yaml', 'robots_*.yaml', 'metrics.json',
                                         'observations.csv', 'decisions.csv',
                                         'next_goal_timing.csv', 'checkpoint.npz',
                                         'checkpoint.npz.*.table', 'viscover.rviz',
                                         'trajectories.png', 'trajectories.svg', 'logs',
                                         'logs/*.log', 'logs/robot_*_requests.csv', 'logs/ros',
                                         'logs/ros/*.log', 'bag', 'bag/*.mcap',
                                         'bag/metadata.yaml', 'bag/*.mcap.truncated*',
                                         'bag/*.mcap.damaged*', 'bag/metadata.yaml.*', 'keys',
                                         'keys/team.key', 'keys/robot_*.key')
         + VIEWS + ROBOT_FOLDERS),
    Kind('results', 'results folder', ('runs.csv', 'curves.csv', 'experiment.json',
                                       'sweeps.jsonl', 'runs', 'scenes', 'summary.csv',
                                       'summary.md', 'figures', 'figures/*.png',
                                       'figures/*.svg', 'figures/trajectories',
                                       'figures/trajectories/*.png',
                                       'figures/trajectories/*.svg', 'ros', 'ros/*.launch.log',
                                       'ros_runs.csv', 'ros_comparison.csv',
                                       'ros_comparison.md', 'ros_comparison.json'),
         nested=('runs/*', 'scenes/*', 'ros/*'), resume=True),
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


def _named(rel, patterns):
    """Return True when the POSIX path ``rel`` matches one of ``patterns`` segment by segment."""
    parts = rel.split('/')
    for pattern in patterns:
        segments = pattern.split('/')
        if len(segments) == len(parts) and all(map(fnmatchcase, parts, segments)):
            return True
    return False


def _unchanged(entry, listed):
    """Return True when ``entry`` is the regular file the marker lists as [size, mtime_ns]."""
    if not entry.is_file(follow_symlinks=False) or not isinstance(listed, list):
        return False
    st = entry.stat(follow_symlinks=False)
    return listed == [st.st_size, st.st_mtime_ns]


def foreign_entries(path):
    """Return [(relative path, why)] of what viscover did not write in folder ``path``, in
    the order of a sorted walk, at every depth (see the module docstring); why: 'unlisted',
    'changed' (listed by the marker with another size or time) or 'unreadable'. In a folder
    without a marker everything is foreign."""
    out = []

    def judge(folder, doc, prefix):
        spec = FOLDER_KINDS.get(doc['kind']) if doc else None
        complete = bool(doc and doc.get('complete') and isinstance(doc.get('files'), dict))
        files = doc.get('files', {}) if complete else {}
        listed_folders = set(doc.get('folders', ())) if complete else set()
        named = spec.written if spec and not complete else ()
        nested = spec.nested if spec else ()

        def walk(where, rel):
            try:
                entries = sorted(os.scandir(where), key=lambda e: e.name)
            except OSError:
                out.append((prefix + rel.rstrip('/'), 'unreadable'))
                return
            for entry in entries:
                name = rel + entry.name
                if (not rel and entry.name == atomic.MARKER) or atomic.TEMP_RE.match(entry.name):
                    continue
                if entry.is_dir(follow_symlinks=False):
                    inner = atomic.read_marker_doc(entry.path)
                    if inner is not None and _named(name, nested):
                        judge(entry.path, inner, f'{prefix}{name}/')
                    elif (name in listed_folders or _named(name, named)
                          or _named(name + '/', named)):
                        walk(entry.path, name + '/')
                    else:
                        out.append((prefix + name + '/', 'unlisted'))
                elif name in files:
                    if not _unchanged(entry, files[name]):
                        out.append((prefix + name, 'changed'))
                elif not (named and entry.is_file(follow_symlinks=False)
                          and _named(name, named)):
                    out.append((prefix + name, 'unlisted'))
        walk(folder, '')

    judge(path, atomic.read_marker_doc(path), '')
    return out


def _refuse_foreign(path, foreign):
    first, why = foreign[0]
    more = f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''
    what = ('which changed since viscover wrote it' if why == 'changed' else
            'which viscover cannot read' if why == 'unreadable' else
            'which viscover did not write there')
    raise OutputError(f'{path}: holds {first!r}{more}, {what}; move it away (viscover deletes '
                      f'nothing it did not write, not even with --force)')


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
    if empty:
        return action
    if found is None and not force:
        _refuse(path, f'exists and was not written by viscover (no {atomic.MARKER} marker)',
                'use another path (viscover deletes nothing it did not write, not even with '
                '--force)')
    if found is not None and found != kind and not force:
        title = FOLDER_KINDS[found].title if found in FOLDER_KINDS else f'{found!r} output'
        _refuse(path, f'is a viscover {title}, not a {spec.title}')
    if action == RESUME:
        return action  # nothing is deleted
    foreign = foreign_entries(p)
    if foreign:
        _refuse_foreign(path, foreign)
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
            # not complete: what the kind writes by name counts as viscover's until seal()
            atomic.write_bytes(p / atomic.MARKER, atomic.marker_text(kind, False).encode())
        except BaseException:
            if created:
                p.rmdir()  # nothing half-made is left (a full or read-only device)
            raise
    except BaseException:
        atomic.remove_parents(made)
        raise
    return p


def seal(path, kind):
    """Write into the marker of the ``kind`` output folder ``path`` every file and folder
    viscover wrote in it (call it once its writers have stopped): what the kind writes, by
    name, that is there now; anything else (a file a user put there meanwhile) stays
    unlisted, so it stays the user's."""
    path = Path(path)
    with atomic.parent_lock(path):
        doc = atomic.read_marker_doc(path)
        if doc is None or doc.get('kind') != kind:
            return
        foreign = [rel for rel, _ in foreign_entries(path)]
        files, folders = atomic.manifest(path)

        def ours(rel):
            return not any(rel == f.rstrip('/') or rel.startswith(f.rstrip('/') + '/')
                           for f in foreign)
        files = {rel: v for rel, v in files.items() if ours(rel)}
        folders = [rel for rel in folders if ours(rel)]
        atomic.write_bytes(path / atomic.MARKER,
                           atomic.marker_text(kind, True, files, folders).encode())


def record(path):
    """Add the file ``path``, just written, to the list of its folder's complete marker (a
    page `viscover view` writes into a run folder); a folder without one is left as it is."""
    folder = Path(path).parent
    with atomic.parent_lock(folder):
        doc = atomic.read_marker_doc(folder)
        if doc is None or not doc.get('complete') or not isinstance(doc.get('files'), dict):
            return
        st = os.stat(path, follow_symlinks=False)
        files = {**doc['files'], Path(path).name: [st.st_size, st.st_mtime_ns]}
        atomic.write_bytes(folder / atomic.MARKER, atomic.marker_text(
            doc['kind'], True, files, doc.get('folders')).encode())


def _real(path):
    return Path(os.path.realpath(os.path.abspath(path)))


def check_apart(output, inputs):
    """Raise OutputError when the output path is, holds or lies inside one of ``inputs`` (paths
    that exist; symbolic links resolved): writing it could replace what the command reads.
    Not even --force lifts this."""
    out = _real(output)
    for item in inputs:
        if item is None or not str(item) or not os.path.lexists(item):
            continue
        inp = _real(item)
        if out == inp:
            what = 'is'
        elif inp in out.parents:
            what = 'lies inside'
        elif out in inp.parents:
            what = 'holds'
        else:
            continue
        raise OutputError(f'{output}: {what} the input {item}; write the output elsewhere '
                          f'(not even --force replaces an input)')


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
