"""Atomic file and folder writes: a reader sees the old version or the new one, never half.

Everything viscover writes (scene bundles, metrics, checkpoints, results) goes through here:
write to a temporary name beside the target, flush and fsync, then rename over the target.

Temporary names say who made them: ``.NAME.<pid>-<host>-<random>.tmp`` (and ``.old`` for a
replaced folder on its way out), where ``host`` is a short digest of the machine's name. A
writer killed midway (SIGKILL, power loss) leaves such an entry; the next write to the same
target removes the entries whose writer is gone (same host, pid no longer running, and for a
folder: empty or holding viscover's marker), and puts a replaced folder back when its
successor never arrived. Nothing else is ever touched.

Folders are swapped under an exclusive lock on their parent folder (flock), with an atomic
exchange (renameat2 RENAME_EXCHANGE) where the file system has one: two writers of the same
target are serialised, the target is never missing in between, and an old folder is removed
only once a new one is in place.
"""

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
from pathlib import Path
import re
import shutil
import socket
import tempfile

MARKER = '.viscover.json'  # written into every folder viscover makes (see util.outputs)
MARKER_FORMAT = 1


def _read_umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# mkstemp and mkdtemp create private (0600 / 0700) entries; what we rename into place gets the
# permissions an ordinary open() or mkdir() would give. Read once, at import, because setting
# the umask to read it is not thread-safe.
_UMASK = _read_umask()
FILE_MODE = 0o666 & ~_UMASK
FOLDER_MODE = 0o777 & ~_UMASK

HOST = hashlib.sha1(socket.gethostname().encode('utf-8', 'replace')).hexdigest()[:6]
# .NAME.PID-HOST-RANDOM.tmp|old; RANDOM is mkstemp's 8 characters (or token_hex)
TEMP_RE = re.compile(r'^\.(?P<name>.+)\.(?P<pid>[0-9]+)-(?P<host>[0-9a-f]{6})-'
                     r'(?P<rand>[a-z0-9_]{8})\.(?P<what>tmp|old)$')
_cleaned = set()  # targets whose leftovers this process has already looked for


def temp_prefix(path):
    """Return the prefix of this process's temporary names beside ``path``."""
    return f'.{Path(path).name}.{os.getpid()}-{HOST}-'


def writer_alive(pid):
    """Return True when process ``pid`` of this machine is running (or cannot be probed)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _is_marked(folder):
    try:
        return not any(os.scandir(folder)) or (Path(folder) / MARKER).is_file()
    except OSError:
        return False


def leftovers(path):
    """Return [(entry, 'tmp' or 'old')] beside ``path`` left by dead viscover writers.

    Only entries whose name matches TEMP_RE for ``path``'s name, made on this machine by a
    process that no longer runs, and (for folders) empty or holding the marker.
    """
    path = Path(path)
    out = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return out
    for entry in entries:
        m = TEMP_RE.match(entry.name)
        if m is None or m['name'] != path.name or m['host'] != HOST:
            continue
        if writer_alive(int(m['pid'])):
            continue
        if entry.is_dir(follow_symlinks=False) and m['what'] == 'tmp' \
                and not _is_marked(entry.path):
            continue
        out.append((Path(entry.path), m['what']))
    return out


def _remove(entry):
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            entry.unlink()


def clean(path, force=False):
    """Remove the leftovers of killed writers of ``path``; restore a lost folder; return them.

    A replaced folder (``.old``) whose successor never arrived goes back to ``path``; every
    other leftover is removed. Done once per process and target unless ``force``.
    """
    path = Path(os.path.abspath(path))
    if path in _cleaned and not force:
        return []
    _cleaned.add(path)
    found = leftovers(path)
    if not found:
        return []
    with parent_lock(path.parent):
        found = leftovers(path)  # again, under the lock
        for entry, what in sorted(found, key=lambda f: f[1] != 'old'):
            if what == 'old' and not os.path.lexists(path):
                os.rename(entry, path)  # the swap was killed between its two renames
            else:
                _remove(entry)
    if found:
        _fsync_dir(path.parent)
    return [e for e, _ in found]


@contextlib.contextmanager
def parent_lock(folder):
    """Hold an exclusive flock on ``folder`` (a no-op where the file system refuses it)."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass  # e.g. some network file systems: no lock, the renames stay atomic
        yield
    finally:
        os.close(fd)  # releases the lock


def _fsync_dir(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def make_parents(path):
    """Create the missing folders above ``path``; return them, deepest first (to undo)."""
    made = []
    parent = Path(os.path.abspath(path)).parent
    while not os.path.lexists(parent):
        made.append(parent)
        parent = parent.parent
    for folder in reversed(made):
        try:
            folder.mkdir()
        except FileExistsError:
            pass
        except BaseException:
            remove_parents(made)
            raise
    return made


def remove_parents(made):
    """Remove the folders make_parents created, if they are still empty."""
    for folder in made:
        try:
            folder.rmdir()
        except OSError:
            break


def write_bytes(path, data):
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename).

    On failure (a full or read-only disk, ...) nothing is left: no temporary, and none of the
    folders it had to create.
    """
    path = Path(path)
    made = make_parents(path)
    try:
        clean(path)
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path), suffix='.tmp', dir=path.parent)
    except BaseException as exc:
        remove_parents(made)
        if isinstance(exc, OSError) and exc.filename is None:
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        remove_parents(made)
        if isinstance(exc, OSError) and exc.filename is None:
            # a write or fsync that failed (ENOSPC, EIO) names no file: name the target, so
            # that the one line a user sees says which file could not be written
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    _fsync_dir(path.parent)


def write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode('utf-8'))


def write_json(path, obj):
    """Write ``obj`` as indented, key-sorted JSON atomically (byte-stable for equal input)."""
    write_text(path, json.dumps(obj, indent=2, sort_keys=True) + '\n')


MARKER_LIMIT = 64 << 20  # [bytes] read of a marker at most (its file list grows with the folder)


def manifest(folder):
    """Return ({relative path: [size, mtime_ns]}, [relative folder]) of everything under
    ``folder`` that viscover wrote there: every regular file and folder at every depth, less
    the marker, viscover's temporaries, and folders that hold a marker of their own (nested
    outputs, which list their own). Paths are POSIX, relative to ``folder``, sorted.

    Size and modification time, not a digest: a digest would read every byte of a bag of
    hundreds of MB once when the list is made and again whenever the folder is to be replaced,
    while any write through the file system changes the time (see util.outputs).
    """
    files, folders = {}, []
    root = Path(folder)

    def walk(path, rel):
        for entry in sorted(os.scandir(path), key=lambda e: e.name):
            if TEMP_RE.match(entry.name) or (not rel and entry.name == MARKER):
                continue
            name = f'{rel}{entry.name}'
            if entry.is_dir(follow_symlinks=False):
                if (Path(entry.path) / MARKER).is_file():
                    continue
                folders.append(name)
                walk(entry.path, name + '/')
            elif entry.is_file(follow_symlinks=False):
                st = entry.stat(follow_symlinks=False)
                files[name] = [st.st_size, st.st_mtime_ns]
    walk(root, '')
    return files, folders


def marker_text(kind, complete=None, files=None, folders=None):
    """Return the content of the marker of a folder of ``kind`` (byte-stable).

    complete: None for the plain marker (no file list); False while viscover is still writing
    into the folder (a launch, a sweep: what may be there is known by name only); True once
    ``files`` ({path: [size, mtime_ns]}) and ``folders`` list all it wrote (manifest()).
    """
    doc = {'format': MARKER_FORMAT, 'kind': kind, 'written_by': 'viscover'}
    if complete is not None:
        doc.update(format=2, complete=bool(complete), files=files or {},
                   folders=folders or [])
    return json.dumps(doc, sort_keys=True, separators=(',', ':') if files else None) + '\n'


def write_marker(folder, kind, complete=None):
    """Write the marker saying that viscover wrote ``folder`` as a ``kind`` output; with
    ``complete`` True it lists everything the folder holds now (manifest())."""
    files, folders = manifest(folder) if complete else (None, None)
    write_bytes(Path(folder) / MARKER, marker_text(kind, complete, files, folders).encode())


def read_marker_doc(folder):
    """Return the marker of ``folder`` as a dict, or None (no marker, or not ours)."""
    path = Path(folder) / MARKER
    if not path.is_file() or path.is_symlink():  # a pipe would block the read
        return None
    try:
        with open(path, 'rb') as f:
            doc = json.loads(f.read(MARKER_LIMIT))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get('written_by') != 'viscover' \
            or not isinstance(doc.get('kind'), str):
        return None
    return doc


def read_marker(folder):
    """Return the kind recorded in ``folder``'s marker, or None (no marker, or not ours)."""
    doc = read_marker_doc(folder)
    return None if doc is None else doc['kind']


# renameat2(2) flags; glibc >= 2.28 has the wrapper
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
try:
    _renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    _renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                           ctypes.c_uint)
except (AttributeError, OSError):
    _renameat2 = None


def exchange(a, b):
    """Swap the entries at paths ``a`` and ``b`` in one step; return False if unsupported."""
    if _renameat2 is None:
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def exchange_supported(folder):
    """Return True when the file system holding ``folder`` swaps two entries atomically."""
    a = tempfile.mkdtemp(prefix=temp_prefix(Path(folder) / 'x'), suffix='.tmp', dir=folder)
    b = tempfile.mkdtemp(prefix=temp_prefix(Path(folder) / 'x'), suffix='.tmp', dir=folder)
    try:
        return exchange(a, b)
    except OSError:
        return False
    finally:
        os.rmdir(a)
        os.rmdir(b)


def _fsync_tree(folder):
    for root, _, files in os.walk(folder):
        for name in files:
            with open(os.path.join(root, name), 'rb') as f:
                os.fsync(f.fileno())


def old_name(path):
    """Return a fresh name for a folder at ``path`` replaced by this process."""
    path = Path(path)
    return path.parent / f'{temp_prefix(path)}{os.urandom(4).hex()}.old'


def swap_into_place(tmp, path, check=None):
    """Put the folder ``tmp`` at ``path`` (replacing what is there); return the replaced one.

    Under the parent's lock: ``check(path)`` may raise to refuse; the old folder is exchanged
    with the new one atomically (or, without RENAME_EXCHANGE, renamed aside then restored if
    the second rename fails) and renamed to ``.NAME....old``, which the caller removes.
    """
    tmp, path = Path(tmp), Path(path)
    with parent_lock(path.parent):
        if check is not None:
            check(path)
        old = None
        if os.path.lexists(path):
            if path.is_symlink() or not path.is_dir():
                raise FileExistsError(errno.EEXIST, 'exists and is not a folder', str(path))
            old = old_name(path)
            if exchange(tmp, path):
                os.rename(tmp, old)
            else:
                os.rename(path, old)
                try:
                    os.rename(tmp, path)
                except BaseException:
                    os.rename(old, path)
                    raise
        else:
            os.rename(tmp, path)
        _fsync_dir(path.parent)
    return old


@contextlib.contextmanager
def folder(path, kind=None, check=None):
    """Yield a temporary folder; on success it replaces ``path`` in one step.

    kind: when given, the folder gets viscover's marker for outputs of that kind (util.outputs);
    check: callable(path), called under the parent's lock just before the swap, that raises to
    refuse replacing what is at ``path`` then (util.outputs.replace_check). On an exception the
    temporary folder, and any parent folder it had to create, is removed and ``path`` is left
    as it was. The replaced folder is removed only after the new one is in place.
    """
    path = Path(os.path.abspath(path))
    made = make_parents(path)
    try:
        clean(path)
        tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(path), suffix='.tmp', dir=path.parent))
    except BaseException:
        remove_parents(made)
        raise
    try:
        os.chmod(tmp, FOLDER_MODE)
        if kind is not None:
            write_marker(tmp, kind, complete=False)
        yield tmp
        if kind is not None:  # the marker lists every file written: only those are replaced
            write_marker(tmp, kind, complete=True)
        _fsync_tree(tmp)
        old = swap_into_place(tmp, path, check)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        remove_parents(made)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def scratch_folder(name, base=None):
    """Yield a private working folder ``.NAME.PID-HOST-RANDOM.tmp`` in ``base`` (default: the
    system's temporary folder), removed at the end; leftovers of killed users are cleaned first.
    """
    base = Path(base or tempfile.gettempdir())
    target = base / name
    clean(target, force=True)  # rare enough to look every time
    tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(target), suffix='.tmp', dir=base))
    try:
        (tmp / MARKER).write_text(marker_text('scratch'))
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
