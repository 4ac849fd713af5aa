"""Atomic writes: a writer killed midway leaves the old content (or nothing), never half.

The children below are killed with SIGKILL, which no handler can intercept; the tests wait for
a marker or a temporary file to appear (with a timeout) before killing.
"""

import os
import signal
import stat
import subprocess
import sys
import textwrap

import pytest

from helpers import REPO, wait_for
from viscover_ros.util import atomic

BIG = 64 * 2**20  # [bytes]


def _child(code):
    return subprocess.Popen([sys.executable, '-c', textwrap.dedent(code)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _kill_when(proc, condition, timeout=60.0, period=0.005):
    """Wait for condition() (or the child's end), SIGKILL the child; return (met, stderr)."""
    try:
        met = wait_for(lambda: condition() or proc.poll() is not None, timeout, period)
        met = met and proc.poll() is None
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=30)
    return met, err.decode()


def _temporaries(folder, name):
    return [p for p in folder.iterdir() if p.name.startswith(f'.{name}.')]


def test_write_bytes_killed_before_the_rename_leaves_the_old_file(tmp_path):
    target = tmp_path / 'metrics.json'
    target.write_bytes(b'old')
    marker = tmp_path / 'marker'
    # the child blocks inside write_bytes after writing everything but before the rename
    proc = _child(f"""
        import os, signal
        from viscover_ros.util import atomic
        real = os.fsync
        def fsync(fd):
            real(fd)
            open({str(marker)!r}, 'w').close()
            signal.pause()  # blocked here until the test kills it
        os.fsync = fsync
        atomic.write_bytes({str(target)!r}, b'n' * {BIG})
    """)
    met, err = _kill_when(proc, marker.exists)
    assert met and proc.returncode == -signal.SIGKILL, err
    tmp = _temporaries(tmp_path, 'metrics.json')
    assert len(tmp) == 1 and tmp[0].stat().st_size == BIG  # written, never renamed
    assert target.read_bytes() == b'old'


def test_write_bytes_killed_while_writing_is_old_or_new(tmp_path):
    target = tmp_path / 'points.bin'
    old, new = b'o' * 1000, b'n' * BIG
    target.write_bytes(old)
    proc = _child(f"""
        from viscover_ros.util import atomic
        atomic.write_bytes({str(target)!r}, b'n' * {BIG})
    """)
    # kill as soon as the temporary file shows up (while the data goes in)
    met, err = _kill_when(proc, lambda: _temporaries(tmp_path, 'points.bin'), period=0.0005)
    content = target.read_bytes()
    if met:
        assert content == old or content == new
    else:  # the child finished first: then it must have succeeded
        assert proc.returncode == 0, err
        assert content == new


def test_folder_killed_midway_leaves_no_target(tmp_path):
    target = tmp_path / 'scene'
    marker = tmp_path / 'marker'
    proc = _child(f"""
        import signal
        from viscover_ros.util import atomic
        with atomic.folder({str(target)!r}) as tmp:
            (tmp / 'points.npy').write_bytes(b'x' * 1000)
            open({str(marker)!r}, 'w').close()
            signal.pause()  # blocked here until the test kills it
    """)
    met, err = _kill_when(proc, marker.exists)
    assert met, err
    assert not target.exists()
    leftovers = _temporaries(tmp_path, 'scene')
    assert len(leftovers) == 1 and leftovers[0].name.endswith('.tmp')


def test_folder_killed_midway_leaves_the_old_folder(tmp_path):
    target = tmp_path / 'run'
    target.mkdir()
    (target / 'metrics.json').write_text('old')
    marker = tmp_path / 'marker'
    proc = _child(f"""
        import signal
        from viscover_ros.util import atomic
        with atomic.folder({str(target)!r}) as tmp:
            (tmp / 'metrics.json').write_text('new')
            (tmp / 'observations.csv').write_text('robot,step')
            open({str(marker)!r}, 'w').close()
            signal.pause()  # blocked here until the test kills it
    """)
    met, err = _kill_when(proc, marker.exists)
    assert met, err
    assert sorted(p.name for p in target.iterdir()) == ['metrics.json']
    assert (target / 'metrics.json').read_text() == 'old'


def test_folder_exception_leaves_everything_as_it_was(tmp_path):
    target = tmp_path / 'run'
    target.mkdir()
    (target / 'a').write_text('old')
    with pytest.raises(RuntimeError):
        with atomic.folder(target) as tmp:
            (tmp / 'a').write_text('new')
            raise RuntimeError('boom')
    assert (target / 'a').read_text() == 'old'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']


def test_folder_replaces_the_old_one_completely(tmp_path):
    target = tmp_path / 'run'
    target.mkdir()
    (target / 'stale').write_text('old')
    with atomic.folder(target) as tmp:
        (tmp / 'fresh').write_text('new')
    assert sorted(p.name for p in target.iterdir()) == ['fresh']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']


def test_write_bytes_failure_leaves_no_temporary(tmp_path):
    target = tmp_path / 'x.bin'
    target.write_bytes(b'old')
    with pytest.raises(TypeError):
        atomic.write_bytes(target, 'not bytes')
    assert target.read_bytes() == b'old'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['x.bin']


def test_written_files_and_folders_get_ordinary_permissions(tmp_path):
    """mkstemp / mkdtemp make private entries; what is renamed into place follows the umask
    like open() and mkdir() do (a bundle folder of mode 0700 could not be shared)."""
    umask = os.umask(0o022)
    os.umask(umask)
    atomic.write_bytes(tmp_path / 'f', b'x')
    with atomic.folder(tmp_path / 'd') as tmp:
        (tmp / 'g').write_text('y')
    assert stat.S_IMODE((tmp_path / 'f').stat().st_mode) == 0o666 & ~umask
    assert stat.S_IMODE((tmp_path / 'd').stat().st_mode) == 0o777 & ~umask
    atomic.write_json(tmp_path / 'm.json', {'b': 1, 'a': [1.5, None]})
    assert (tmp_path / 'm.json').read_text() == \
        '{\n  "a": [\n    1.5,\n    null\n  ],\n  "b": 1\n}\n'
