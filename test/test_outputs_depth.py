"""Replacing an output folder deletes nothing of the user's, at any depth, not even with --force.

The marker lists every file viscover wrote (size and modification time); a launch run folder
is made here as the launcher makes it (claim, the graph's files, seal) without starting a
graph. Every refusal is checked against a snapshot of the whole tree (bytes, and mtimes).
"""

import json
import os

import pytest

from helpers import REPO, run_cli, tree
from viscover_ros.util import atomic, outputs

PIAZZA = REPO / 'maps' / 'piazza'
RUN = ('run', '--scene', PIAZZA, '--robots', 1, '--set', 'max_travel=3')
PRINT = ('launch', '--scene', PIAZZA, '--robots', 1, '--domain-id', 171, '--print-ros2-run')


def launch_folder(path, seal=True):
    """Make the run folder a finished launch leaves (without a graph); return it."""
    run = outputs.claim(path, 'launch')
    (run / 'logs' / 'ros').mkdir(parents=True)
    (run / 'bag').mkdir()
    for rel, text in {'params.yaml': 'x: 1\n', 'metrics.json': '{}\n',
                      'checkpoint.npz': 'npz', 'logs/coverage_controller.log': 'log\n',
                      'logs/robot_0_requests.csv': 'a,b\n', 'logs/ros/python3_1_2.log': 'rcl',
                      'bag/bag.mcap': 'mcap' * 100, 'bag/metadata.yaml': 'meta\n'}.items():
        (run / rel).write_text(text)
    if seal:
        outputs.seal(run, 'launch')
    return run


def refused(rc, err, *words):
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and 'Traceback' not in err, err
    for w in words:
        assert str(w) in err, (w, err)


USER_FILES = ['bag/notes.txt', 'logs/mine.txt', 'logs/ros/notes.md', 'robot_0.yaml',
              'bag/sub/deep.csv', 'notes/']


@pytest.mark.parametrize('seal', [True, False], ids=['sealed', 'unfinished'])
@pytest.mark.parametrize('rel', USER_FILES)
def test_a_user_file_at_any_depth_keeps_a_launch_folder_even_with_force(tmp_path, rel, seal):
    run = launch_folder(tmp_path / 'L', seal)
    target = run / rel
    if rel.endswith('/'):
        target.mkdir()  # an empty folder of the user's counts too
    else:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text('mine\n')
    before = tree(tmp_path)
    first = rel.split('/sub/')[0] + '/sub/' if '/sub/' in rel else rel
    for force in (False, True):
        with pytest.raises(outputs.OutputError, match='not even with --force') as exc:
            outputs.claim(run, 'launch', force)
        assert repr(first) in str(exc.value)
        assert tree(tmp_path) == before
    for argv in (('launch', '--robots', 1, '--record', run, '--print-ros2-run', '--force'),
                 ('launch', '--robots', 1, '--out', run, '--print-ros2-run')):
        refused(*run_cli(argv)[::2], run, repr(first))
        assert tree(tmp_path) == before


def test_a_file_viscover_wrote_then_edited_is_the_users(tmp_path):
    run = launch_folder(tmp_path / 'L')
    listed = atomic.read_marker_doc(run)['files']['bag/metadata.yaml']
    (run / 'bag' / 'metadata.yaml').write_text('meta\n')  # same size, a later time
    before = tree(tmp_path)
    with pytest.raises(outputs.OutputError, match="'bag/metadata.yaml', which changed since"):
        outputs.claim(run, 'launch', force=True)
    assert tree(tmp_path) == before
    os.utime(run / 'bag' / 'metadata.yaml', ns=(listed[1], listed[1]))
    assert outputs.claim(run, 'launch') == run  # as it was written: viscover's again
    assert sorted(p.name for p in run.iterdir()) == [atomic.MARKER]


def test_seal_lists_what_the_graph_wrote_and_not_a_file_put_there_meanwhile(tmp_path):
    run = launch_folder(tmp_path / 'L', seal=False)
    (run / 'bag' / 'notes.txt').write_text('written while the launch ran\n')
    outputs.seal(run, 'launch')
    doc = atomic.read_marker_doc(run)
    assert doc['complete'] and doc['format'] == 2
    assert sorted(doc['files']) == [
        'bag/bag.mcap', 'bag/metadata.yaml', 'checkpoint.npz', 'logs/coverage_controller.log',
        'logs/robot_0_requests.csv', 'logs/ros/python3_1_2.log', 'metrics.json', 'params.yaml']
    assert doc['files']['bag/bag.mcap'][0] == 400
    assert sorted(doc['folders']) == ['bag', 'logs', 'logs/ros']
    with pytest.raises(outputs.OutputError, match="'bag/notes.txt'"):
        outputs.claim(run, 'launch', force=True)


def test_an_old_marker_without_a_list_trusts_only_the_names_a_launch_writes(tmp_path):
    """The markers of earlier versions (format 1, top-level names only) are read by the
    paths a launch writes, at every depth: bag/notes.txt is not one of them."""
    run = launch_folder(tmp_path / 'L', seal=False)
    atomic.write_marker(run, 'launch')  # format 1, as main wrote it
    assert json.loads((run / atomic.MARKER).read_text())['format'] == 1
    (run / 'bag' / 'notes.txt').write_text('x\n')
    before = tree(tmp_path)
    refused(*run_cli(['launch', '--robots', 1, '--record', run, '--print-ros2-run'])[::2],
            "'bag/notes.txt'")
    assert tree(tmp_path) == before
    (run / 'bag' / 'notes.txt').unlink()
    assert outputs.claim(run, 'launch') == run


def test_print_ros2_run_writes_nothing_onto_an_old_launch_folder(tmp_path, monkeypatch):
    """The issue's repro without the user's file: the old bag, metrics.json and checkpoint
    stay, and nothing appears anywhere (the params file is printed instead)."""
    monkeypatch.chdir(tmp_path)
    run = launch_folder(tmp_path / 'L')
    before = tree(tmp_path)
    rc, out, err = run_cli([*PRINT, '--record', run])
    assert rc == 0, err
    assert tree(tmp_path) == before
    lines = out.splitlines()
    start = lines.index(f"mkdir -p {run} && cat > {run / 'params.yaml'} <<'EOF_VISCOVER_PARAMS'")
    params = '\n'.join(lines[start + 1:lines.index('EOF_VISCOVER_PARAMS')])
    assert f'bag_path: {run / "bag"}' in params and 'robots: 1' in params
    assert [ln.split()[3] for ln in lines if ln.startswith('ros2 run ')] == [
        'recorder', 'coverage_controller', 'camera_sim', 'diffdrive_sim', 'lifecycle_manager',
        'explorer']
    rc, _, err = run_cli([*PRINT, '--out', tmp_path / 'new' / 'deep'])
    assert rc == 0, err
    assert tree(tmp_path) == before, 'a new run folder is not made either'


@pytest.mark.parametrize('argv', [('launch', '--help'), ('run', '--help'), ('--help',),
                                  ('experiment', '--help')])
def test_help_writes_nothing(tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    launch_folder(tmp_path / 'L')
    before = tree(tmp_path)
    rc, out, _ = run_cli(list(argv))
    assert rc == 0 and 'usage:' in out
    assert tree(tmp_path) == before


def test_a_run_folder_with_a_users_subfolder_is_kept_and_its_view_page_is_ours(tmp_path):
    out = tmp_path / 'r'
    assert run_cli([*RUN, '--out', out])[0] == 0
    doc = atomic.read_marker_doc(out)
    assert doc['complete'] and 'metrics.json' in doc['files'] and doc['folders'] == []
    assert run_cli(['view', out])[0] == 0  # writes r/view.html, listed in the marker
    assert 'view.html' in atomic.read_marker_doc(out)['files']
    (out / 'analysis').mkdir()
    (out / 'analysis' / 'fit.py').write_text('print(1)\n')
    before = tree(tmp_path)
    for extra in ((), ('--force',)):
        refused(*run_cli([*RUN, '--out', out, *extra])[::2], "'analysis/'", 'not even')
        assert tree(tmp_path) == before
    (out / 'analysis' / 'fit.py').unlink()
    (out / 'analysis').rmdir()
    rc, _, err = run_cli([*RUN, '--seed', 3, '--out', out])
    assert rc == 0, err
    assert not (out / 'view.html').exists()  # the page went with the run it showed


def _decentralised_launch_folder(path, seal):
    """The run folder a finished 2-robot decentralised launch leaves: each robot's
    robot_<i>/ with its coverage_controller's files and its camera's step record."""
    run = launch_folder(path, seal=False)
    for r in (0, 1):
        own = run / f'robot_{r}'
        own.mkdir()
        for name in ('metrics.json', 'observations.csv', 'decisions.csv',
                     'next_goal_timing.csv', 'checkpoint.npz', 'checkpoint.npz.rows.table',
                     'trajectories.png', 'trajectories.svg', 'camera_step.json'):
            (own / name).write_text(name)
    if seal:
        outputs.seal(run, 'launch')
    return run


@pytest.mark.parametrize('seal', [True, False], ids=['sealed', 'unfinished'])
def test_a_decentralised_launch_folder_is_replaced_and_a_user_file_in_it_is_kept(tmp_path,
                                                                                 seal):
    run = _decentralised_launch_folder(tmp_path / 'L', seal)
    assert outputs.foreign_entries(run) == []
    assert outputs.claim(run, 'launch') == run  # the next launch takes it over
    assert sorted(p.name for p in run.iterdir()) == [atomic.MARKER]
    for rel in ('robot_0/notes.txt', 'robot_1/sub/', 'robot_0.yaml', 'robot_notes/'):
        run = _decentralised_launch_folder(tmp_path / rel.replace('/', '_'), seal)
        target = run / rel
        if rel.endswith('/'):
            target.mkdir()
        else:
            target.write_text('mine\n')
        before = tree(run)
        with pytest.raises(outputs.OutputError, match='not even with --force') as exc:
            outputs.claim(run, 'launch', force=True)
        assert repr(rel) in str(exc.value), str(exc.value)
        assert tree(run) == before
