"""Outputs: viscover replaces only what it wrote (--force replaces another kind of viscover's
outputs, never a user's file, nor a file by a folder), two writers racing for one folder lose
nothing, and a killed write leaves leftovers that the next write to the same place removes (and
only those).

The race and the kills use real processes (SIGKILL cannot be caught); everything else calls the
CLI in-process.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap

import pytest

from helpers import crowded_bal, REPO, run_cli, wait_for
from viscover_ros.util import atomic, outputs

PIAZZA = REPO / 'maps' / 'piazza'
RUN = ('run', '--scene', PIAZZA, '--robots', 1, '--set', 'max_travel=3')


def snapshot(folder):
    """Return {relative path: bytes, or None for a folder} of everything under ``folder``."""
    folder = Path(folder)
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs:
            out[str(Path(root, name).relative_to(folder))] = None
        for name in files:
            p = Path(root, name)
            out[str(p.relative_to(folder))] = p.read_bytes()
    return out


def user_folder(path):
    """Make a folder as a user would have it: a file and a subfolder."""
    (path / 'sub').mkdir(parents=True)
    (path / 'thesis.txt').write_text('three years of work\n')
    (path / 'sub' / 'data.csv').write_text('1,2,3\n')
    return path


def one_line_error(rc, stderr, *words):
    assert rc == 2, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1 and 'Traceback' not in stderr, stderr
    for w in words:
        assert str(w) in lines[0], (w, lines[0])


# ----------------------------------------------------------------- what may be replaced

def test_a_previous_run_folder_is_replaced_and_marked(tmp_path):
    out = tmp_path / 'r'
    assert run_cli([*RUN, '--out', out])[0] == 0
    assert atomic.read_marker(out) == 'run'
    first = (out / 'metrics.json').read_bytes()
    rc, _, err = run_cli([*RUN, '--seed', 5, '--out', out])
    assert rc == 0, err
    assert (out / 'metrics.json').read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ['r']  # nothing left beside it


@pytest.mark.parametrize('argv, kind', [
    ((*RUN, '--out'), 'run'),
    (('scene', 'build', 'square.txt', '--out'), 'scene'),
])
def test_a_users_folder_is_refused_untouched_even_with_force(tmp_path, argv, kind,
                                                              monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'square.txt').write_text(crowded_bal())
    out = user_folder(tmp_path / 'mine')
    before = snapshot(out)
    rc, _, err = run_cli([*argv, out])
    one_line_error(rc, err, out, 'not written by viscover', 'not even with --force')
    assert snapshot(out) == before
    rc, _, err = run_cli([*argv, out, '--force'])
    one_line_error(rc, err, out, "'sub/' and 1 more", 'did not write', 'not even with --force')
    assert snapshot(out) == before
    (out / 'sub' / 'data.csv').unlink()
    (out / 'sub').rmdir()
    rc, _, err = run_cli([*argv, out, '--force'])
    one_line_error(rc, err, out, "'thesis.txt'", 'did not write')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['mine', 'square.txt']


def test_a_file_is_never_replaced_by_a_folder(tmp_path):
    target = tmp_path / 'notes'
    target.write_text('my notes\n')
    for extra in ((), ('--force',)):
        rc, _, err = run_cli([*RUN, '--out', target, *extra])
        one_line_error(rc, err, target, 'is a file')
        assert target.read_text() == 'my notes\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['notes']


def test_a_file_a_user_added_keeps_the_folder_from_being_replaced(tmp_path):
    out = tmp_path / 'r'
    assert run_cli([*RUN, '--out', out])[0] == 0
    (out / 'my_analysis.ipynb').write_text('{}')
    before = snapshot(out)
    rc, _, err = run_cli([*RUN, '--out', out])
    one_line_error(rc, err, out, "'my_analysis.ipynb'", 'did not write')
    assert snapshot(out) == before


def test_another_kind_of_output_is_refused(tmp_path):
    out = tmp_path / 'r'
    assert run_cli([*RUN, '--out', out])[0] == 0
    before = snapshot(out)
    (tmp_path / 'square.txt').write_text(crowded_bal())
    rc, _, err = run_cli(['scene', 'build', tmp_path / 'square.txt', '--out', out])
    one_line_error(rc, err, out, 'run folder, not a scene bundle')
    assert snapshot(out) == before


def test_the_current_folder_and_links_are_refused(tmp_path, monkeypatch):
    out = tmp_path / 'r'
    assert run_cli([*RUN, '--out', out])[0] == 0
    monkeypatch.chdir(out)
    before = snapshot(out)
    rc, _, err = run_cli([*RUN, '--out', '.'])
    one_line_error(rc, err, 'current folder')
    rc, _, err = run_cli([*RUN, '--out', tmp_path])
    one_line_error(rc, err, 'current folder')
    assert snapshot(out) == before
    monkeypatch.chdir(tmp_path)
    os.symlink(out, tmp_path / 'link')
    rc, _, err = run_cli([*RUN, '--out', 'link', '--force'])
    one_line_error(rc, err, 'link', 'symbolic link')
    assert snapshot(out) == before


def test_an_empty_folder_is_used(tmp_path):
    (tmp_path / 'empty').mkdir()
    assert run_cli([*RUN, '--out', tmp_path / 'empty'])[0] == 0
    assert atomic.read_marker(tmp_path / 'empty') == 'run'


def test_claim_replaces_a_previous_launch_folder_and_refuses_others(tmp_path):
    """What `viscover launch` does with its run folder, before any node starts."""
    run = outputs.claim(tmp_path / 'launch', 'launch')
    (run / 'logs').mkdir()
    (run / 'params.yaml').write_text('x')
    again = outputs.claim(tmp_path / 'launch', 'launch')
    assert sorted(p.name for p in again.iterdir()) == [atomic.MARKER]
    with pytest.raises(outputs.OutputError, match='launch run folder, not a run folder'):
        outputs.claim(tmp_path / 'launch', 'run')
    mine = user_folder(tmp_path / 'mine')
    before = snapshot(mine)
    with pytest.raises(outputs.OutputError, match='not written by viscover'):
        outputs.claim(mine, 'launch')
    assert snapshot(mine) == before
    results = outputs.claim(tmp_path / 'res', 'results')
    (results / 'runs.csv').write_text('header\n')
    assert (outputs.claim(results, 'results') / 'runs.csv').read_text() == 'header\n'  # resume
    outputs.claim(results, 'results', force=True)
    assert not (results / 'runs.csv').exists()  # --force starts afresh
    assert sorted(p.name for p in tmp_path.iterdir()) == ['launch', 'mine', 'res']


def test_output_files_are_replaced_only_when_marked(tmp_path):
    mine = tmp_path / 'results.json'
    mine.write_text('{"mine": true}')
    with pytest.raises(outputs.OutputError, match='not a benchmark JSON viscover wrote'):
        outputs.check_file(mine, 'bench')
    assert outputs.check_file(mine, 'bench', force=True) == mine
    ours = tmp_path / 'bench.json'
    ours.write_text(json.dumps({'written_by': outputs.file_mark('bench'), 'x': 1}))
    assert outputs.check_file(ours, 'bench') == ours
    report = tmp_path / 'REPORT.md'
    report.write_text('# report\n' + 'x' * 200_000 + f'\n<!-- {outputs.file_mark("report")} -->\n')
    assert outputs.check_file(report, 'report') == report  # the mark closes the file
    with pytest.raises(outputs.OutputError, match='not a reproduction report'):
        outputs.check_file(ours, 'report')
    with pytest.raises(outputs.OutputError, match='is a folder'):
        outputs.check_file(tmp_path, 'bench', force=True)


def test_bench_refuses_a_users_json_before_measuring(tmp_path):
    mine = tmp_path / 'figures.json'
    mine.write_text('{"mine": true}')
    rc, out, err = run_cli(['bench', '--quick', '--scene', PIAZZA, '--json', mine])
    one_line_error(rc, err, mine, 'not a benchmark JSON')
    assert out == '' and mine.read_text() == '{"mine": true}'


def test_bench_plots_carry_their_mark(tmp_path):
    from viscover_ros.bench import plot_series

    rows = [{'points': n, 'voxels': n, 'map_fast_ms': 1.0, 'map_baseline_ms': 9.0,
             'local_fast_ms': 1.0, 'local_baseline_ms': 5.0, 'points_per_observation': 100,
             'integration_fast_us_per_obs': 10.0, 'integration_baseline_us_per_obs': 90.0,
             'memory_fast_mb': 80.0, 'memory_baseline_mb': 90.0} for n in (1e4, 1e5)]
    png, svg = plot_series(rows, tmp_path / 'series.png')
    for path in (png, svg):
        assert outputs.check_file(path, 'bench-plot') == path


# ------------------------------------------------------------------------------ races

WRITER = """
import sys
from viscover_ros.util import atomic, outputs
target, token, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
for i in range(n):
    with atomic.folder(target, 'run', outputs.replace_check('run')) as tmp:
        for name in ('metrics.json', 'observations.csv', 'trajectory.csv'):
            (tmp / name).write_text(f'{token} {i}\\n' * 2000)
"""

READER = """
import os, sys
from pathlib import Path
target, stop = sys.argv[1], Path(sys.argv[2])
seen = missing = mixed = 0
while not stop.exists():
    try:
        fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)  # one version of the folder
    except FileNotFoundError:
        missing += 1  # the target missing: the moment a writer could lose it
        continue
    try:
        texts = set()
        for name in ('metrics.json', 'observations.csv', 'trajectory.csv'):
            with open(name, opener=lambda path, flags: os.open(path, flags, dir_fd=fd)) as f:
                texts.add(f.read())
    except FileNotFoundError:
        continue  # an old version, being removed after its successor arrived
    finally:
        os.close(fd)
    seen += 1
    mixed += len(texts) != 1  # files of two different writes in one folder
print(seen, missing, mixed)
"""


def test_racing_writers_never_lose_the_folder(tmp_path):
    """Three processes replace the same folder 40 times each while a fourth reads it: the
    reader always finds a complete folder of one write, and nothing is left beside it."""
    target = tmp_path / 'run'
    code = [sys.executable, '-c', textwrap.dedent(WRITER), str(target)]
    subprocess.run([*code, 'first', '1'], check=True, cwd=REPO, timeout=60)
    stop = tmp_path / 'stop'
    reader = subprocess.Popen([sys.executable, '-c', textwrap.dedent(READER), str(target),
                               str(stop)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    writers = [subprocess.Popen([*code, f'w{k}', '40'], cwd=REPO, stderr=subprocess.PIPE,
                                text=True) for k in range(3)]
    errors = [w.communicate(timeout=120)[1] for w in writers]
    stop.touch()
    seen, missing, mixed = map(int, reader.communicate(timeout=60)[0].split())
    assert [w.returncode for w in writers] == [0, 0, 0], errors
    assert seen > 0 and mixed == 0
    if atomic.exchange_supported(tmp_path):
        assert missing == 0  # RENAME_EXCHANGE: the target is never missing, not even briefly
    text = (target / 'metrics.json').read_text()
    assert text.splitlines()[0].endswith(' 39') and text.startswith('w')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run', 'stop']


# ------------------------------------------------------------------ killed writes

def _child(code):
    return subprocess.Popen([sys.executable, '-c', textwrap.dedent(code)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _kill_when(proc, condition, timeout=60.0):
    try:
        met = wait_for(lambda: condition() or proc.poll() is not None, timeout)
        assert met and proc.poll() is None, proc.communicate()[1]
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL


def _hidden(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.name.startswith('.'))


def test_a_run_killed_while_writing_leaves_what_the_next_run_removes(tmp_path):
    out = tmp_path / 'r'
    marker = tmp_path / 'marker'
    proc = _child(f"""
        import signal
        from pathlib import Path
        from viscover_ros.runs import files as runio
        from viscover_ros.util import atomic
        real = atomic.swap_into_place
        def blocked(tmp, path, check=None):
            Path({str(marker)!r}).touch()
            signal.pause()  # killed here: every file written, nothing renamed
        atomic.swap_into_place = blocked
        from viscover_ros import cli
        cli.main(['run', '--scene', {str(PIAZZA)!r}, '--robots', '1', '--set',
                  'max_travel=3', '--out', {str(out)!r}])
    """)
    _kill_when(proc, marker.exists)
    marker.unlink()
    left = list(_hidden(tmp_path))
    assert len(left) == 1 and atomic.TEMP_RE.match(left[0])['what'] == 'tmp', left
    assert not out.exists()
    rc, _, err = run_cli([*RUN, '--out', out])
    assert rc == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['r']
    assert atomic.read_marker(out) == 'run'


def test_a_swap_killed_between_its_renames_gives_the_old_folder_back(tmp_path):
    """Without RENAME_EXCHANGE the old folder is renamed aside first; a kill right then leaves
    the target missing, and the next write (or clean) puts the old folder back first."""
    out = tmp_path / 'r'
    assert run_cli([*RUN, '--out', out])[0] == 0
    before = snapshot(out)
    marker = tmp_path / 'marker'
    proc = _child(f"""
        import os, signal
        from pathlib import Path
        from viscover_ros.util import atomic, outputs
        atomic.exchange = lambda a, b: False
        real = os.rename
        def rename(a, b):
            real(a, b)
            if str(b).endswith('.old'):
                Path({str(marker)!r}).touch()
                signal.pause()  # killed between the two renames
        os.rename = rename
        with atomic.folder({str(out)!r}, 'run', outputs.replace_check('run')) as tmp:
            (tmp / 'metrics.json').write_text('new')
    """)
    _kill_when(proc, marker.exists)
    marker.unlink()
    assert not out.exists()
    whats = sorted(atomic.TEMP_RE.match(n)['what'] for n in _hidden(tmp_path))
    assert whats == ['old', 'tmp']
    atomic.clean(out, force=True)
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['r']


def test_a_file_write_killed_leaves_a_temporary_the_next_write_removes(tmp_path):
    target = tmp_path / 'metrics.json'
    marker = tmp_path / 'marker'
    proc = _child(f"""
        import os, signal
        from pathlib import Path
        from viscover_ros.util import atomic
        def fsync(fd):
            Path({str(marker)!r}).touch()
            signal.pause()
        os.fsync = fsync
        atomic.write_text({str(target)!r}, 'half')
    """)
    _kill_when(proc, marker.exists)
    marker.unlink()
    assert len(_hidden(tmp_path)) == 1
    atomic.write_text(target, 'whole')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['metrics.json']
    assert target.read_text() == 'whole'


def test_only_dead_writers_leftovers_are_removed(tmp_path):
    """A live writer's temporary, another machine's, a user's look-alike and an unmarked
    folder of the right name all stay."""
    target = tmp_path / 'r'
    marker = tmp_path / 'marker'
    proc = _child(f"""
        import signal
        from pathlib import Path
        from viscover_ros.util import atomic
        with atomic.folder({str(target)!r}, 'run') as tmp:
            Path({str(marker)!r}).touch()
            signal.pause()
    """)
    try:
        assert wait_for(marker.exists, 60)
        live = _hidden(tmp_path)
        assert len(live) == 1
        dead = 2**22 + 12345  # above the default pid_max: no such process
        others = [f'.r.{dead}-ffffff-abcdefgh.tmp',  # another host
                  '.r.notes.tmp',  # a user's file
                  f'.r.{dead}-{atomic.HOST}-abcdefgh.old.bak']  # not the pattern
        for name in others:
            (tmp_path / name).write_text('keep')
        unmarked = tmp_path / f'.r.{dead}-{atomic.HOST}-unmarked.tmp'
        unmarked.mkdir()
        (unmarked / 'data').write_text('keep')
        gone = tmp_path / f'.r.{dead}-{atomic.HOST}-deadwrit.tmp'
        gone.write_text('leftover')
        atomic.clean(target, force=True)
        assert _hidden(tmp_path) == sorted(live + others + [unmarked.name])
    finally:
        proc.kill()
        proc.communicate(timeout=30)
