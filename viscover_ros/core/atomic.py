"""Atomic file and folder writes: a reader sees the old version or the new one, never half.

Everything viscover writes (scene bundles, metrics, checkpoints, results) goes through here:
write to a temporary name beside the target, flush and fsync, then rename over the target.
"""

import contextlib
import json
import os
from pathlib import Path
import shutil
import tempfile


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


def write_bytes(path, data):
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode('utf-8'))


def write_json(path, obj):
    """Write ``obj`` as indented, key-sorted JSON atomically (byte-stable for equal input)."""
    write_text(path, json.dumps(obj, indent=2, sort_keys=True) + '\n')


@contextlib.contextmanager
def folder(path):
    """Yield a temporary folder; on success it replaces ``path`` in one rename.

    On an exception the temporary folder is removed and ``path`` is left as it was. An existing
    ``path`` is moved aside first and removed only after the new folder is in place.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent))
    try:
        os.chmod(tmp, FOLDER_MODE)
        yield tmp
        for child in tmp.iterdir():
            if child.is_file():
                with open(child, 'rb') as f:
                    os.fsync(f.fileno())
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', suffix='.old', dir=path.parent))
            old.rmdir()
            os.replace(path, old)
        os.replace(tmp, path)
        _fsync_dir(path.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
