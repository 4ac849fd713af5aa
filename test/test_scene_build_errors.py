"""Bad input for `viscover scene build`: one clear line, exit status 2, nothing written.

Each case checks that the message names the file (and the line or offset where one applies)
and what is wrong, that the output folder does not exist afterwards, and that no temporary
folder is left beside it.
"""

import bz2
import re
import subprocess
import sys

import pytest

from helpers import crowded_bal, REPO, run_cli, tiny_bal

# tiny_bal's layout: line 1 header; lines 2-5 the 4 observations; lines 6-23 the 2 cameras'
# 9 values; lines 24-41 the 6 points' coordinates, one per line
FIRST_POINT_LINE = 24


@pytest.fixture
def good(rng):
    return tiny_bal(rng)[0]


def _lines(text):
    return text.rstrip('\n').split('\n')


CASES = {
    'truncated': ('problem.txt', lambda t: t[:len(t) // 2].encode(),
                  [r'truncated']),
    'truncated_bz2': ('problem.txt.bz2', lambda t: bz2.compress(t.encode())[:200],
                      [r'truncated bz2 stream']),
    'too_many_declared': ('problem.txt', lambda t: t.replace('2 6 4', '2 7 4', 1).encode(),
                          [r'line 41: expected 39 camera and point values', r'found 36']),
    'too_few_declared': ('problem.txt', lambda t: t.replace('2 6 4', '2 5 4', 1).encode(),
                         [r'line 39: 3 values beyond the 2 cameras and 5 points',
                          r'counts disagree']),
    'nan': ('problem.txt',
            lambda t: '\n'.join(v if i != FIRST_POINT_LINE + 6 else 'nan'
                                for i, v in enumerate(_lines(t), start=1)).encode(),
            [rf'line {FIRST_POINT_LINE + 6}: non-finite value \'nan\'']),
    'inf': ('problem.txt',
            lambda t: '\n'.join(v if i != FIRST_POINT_LINE else '-inf'
                                for i, v in enumerate(_lines(t), start=1)).encode(),
            [rf'line {FIRST_POINT_LINE}: non-finite value \'-inf\'']),
    'not_a_number': ('problem.txt',
                     lambda t: '\n'.join(v if i != 9 else '1.5.2'
                                         for i, v in enumerate(_lines(t), start=1)).encode(),
                     [r"line 9: '1.5.2' is not a number"]),
    'empty': ('problem.txt', lambda t: b'', [r'empty file']),
    'blank': ('problem.txt', lambda t: b'  \n\n', [r'empty file']),
    'binary': ('problem.txt', lambda t: b'2 6 4\n' + bytes(range(256)),
               [r'offset 6: binary data']),
    'not_bz2': ('problem.txt.bz2', lambda t: t.encode(), [r'not a valid bz2 file']),
    'bad_header': ('problem.txt', lambda t: b'two six four\n' + t.encode(),
                   [r'line 1: header counts must be integers']),
    'unknown_extension': ('problem.xyz', lambda t: t.encode(),
                          [r"unknown extension '\.xyz'"]),
}


def _assert_nothing_written(tmp_path, out, inputs):
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(inputs)


@pytest.mark.parametrize('case', sorted(CASES))
def test_bad_input_gives_one_line(case, good, tmp_path):
    name, make, patterns = CASES[case]
    path = tmp_path / name
    path.write_bytes(make(good))
    out = tmp_path / 'scene'
    rc, stdout, stderr = run_cli(['scene', 'build', path, '--out', out])
    assert rc == 2
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f'viscover: error: {path}: ')
    for pattern in patterns:
        assert re.search(pattern, lines[0]), (pattern, lines[0])
    assert 'Traceback' not in stderr + stdout
    _assert_nothing_written(tmp_path, out, [name])


def test_the_unmutated_input_builds(good, tmp_path):
    """The mutations above start from a file that works (so each error is the mutation's)."""
    path = tmp_path / 'problem.txt'
    path.write_text(crowded_bal())
    rc, stdout, stderr = run_cli(['scene', 'build', path, '--out', tmp_path / 'scene'])
    assert rc == 0, stderr
    assert (tmp_path / 'scene' / 'points.npy').is_file()
    tiny = tmp_path / 'tiny.txt'
    tiny.write_text(good)
    from viscover_ros.scene.bal import read_bal
    recon = read_bal(tiny)
    assert recon.points.shape == (6, 3) and len(recon.cameras) == 2


def test_no_free_cell(tmp_path):
    path = tmp_path / 'crowded.txt'
    path.write_text(crowded_bal())
    out = tmp_path / 'scene'
    rc, _, stderr = run_cli(['scene', 'build', path, '--out', out,
                             '--set', 'occupied_threshold=0', '--set', 'outlier_neighbors=0'])
    assert rc == 2
    assert len(stderr.splitlines()) == 1
    assert f'{path}: the scene leaves no free cell' in stderr
    assert 'occupied_threshold 0' in stderr
    _assert_nothing_written(tmp_path, out, ['crowded.txt'])


def test_tiny_cloud_without_cameras(tmp_path):
    # three points a centimetre apart and no camera: the footprint holds no cell centre
    path = tmp_path / 'tiny.txt'
    path.write_text('0 3 0\n0.11\n0.12\n0.5\n0.12\n0.11\n0.6\n0.115\n0.115\n0.7\n')
    out = tmp_path / 'scene'
    rc, stdout, stderr = run_cli(['scene', 'build', path, '--out', out])
    assert rc == 2
    assert len(stderr.splitlines()) == 1
    assert f'{path}: the scene leaves no free cell' in stderr
    assert 'no cameras' in stdout  # the assumption about up and scale is said out loud
    _assert_nothing_written(tmp_path, out, ['tiny.txt'])


def test_an_existing_bundle_survives_a_failed_build(good, tmp_path):
    path = tmp_path / 'crowded.txt'
    path.write_text(crowded_bal())
    out = tmp_path / 'scene'
    assert run_cli(['scene', 'build', path, '--out', out])[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = tmp_path / 'bad.txt'
    bad.write_text(good[:len(good) // 2])
    assert run_cli(['scene', 'build', bad, '--out', out])[0] == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bad.txt', 'crowded.txt', 'scene']


def test_bad_parameter(tmp_path, good):
    path = tmp_path / 'problem.txt'
    path.write_text(good)
    rc, _, stderr = run_cli(['scene', 'build', path, '--out', tmp_path / 'scene',
                             '--set', 'voxel_size=-1'])
    assert rc == 2
    assert 'voxel_size' in stderr and '(0, inf)' in stderr
    assert len(stderr.splitlines()) == 1


@pytest.mark.parametrize('content, expected', [
    ('truncated', 'truncated'),
    ('crowded', 'no free cell'),
])
def test_exit_status_and_stderr_of_the_command(tmp_path, good, content, expected):
    path = tmp_path / 'problem.txt'
    path.write_text(good[:len(good) // 2] if content == 'truncated' else crowded_bal())
    out = tmp_path / 'scene'
    proc = subprocess.run([sys.executable, '-m', 'viscover_ros.cli', 'scene', 'build', str(path),
                           '--out', str(out), '--set', 'occupied_threshold=0'],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count('\n') == 1 and proc.stderr.endswith('\n')
    assert proc.stderr.startswith(f'viscover: error: {path}: ')
    assert expected in proc.stderr
    assert 'Traceback' not in proc.stderr
    _assert_nothing_written(tmp_path, out, ['problem.txt'])


def test_malformed_point_cloud_gives_one_line_from_the_command(tmp_path):
    """In a child process, so that anything a C++ parser prints on fd 2 shows too."""
    path = tmp_path / 'cloud.ply'
    path.write_text('ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n'
                    'property float y\nproperty float z\nend_header\n0 0 0\n1 0\n0 1 0.5\n')
    out = tmp_path / 'scene'
    proc = subprocess.run([sys.executable, '-m', 'viscover_ros.cli', 'scene', 'build', str(path),
                           '--out', str(out)], capture_output=True, text=True, cwd=REPO,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr == (f'viscover: error: {path}: line 9: expected 3 values for vertex 1, '
                           f'found 2\n')
    _assert_nothing_written(tmp_path, out, ['cloud.ply'])
