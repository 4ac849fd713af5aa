"""No output may be, hold or lie inside an input of the same command, not even with --force.

The issue's case: `viscover run --scene d/scene --out d --force` deleted the scene it had just
read and the user's d/thesis.txt beside it. Each case is refused with one line naming the
input, and the whole sandbox is unchanged (bytes and mtimes).
"""

import os
from pathlib import Path
import shutil

import pytest

from helpers import crowded_bal, REPO, run_cli, tree
from viscover_ros.util import outputs

PIAZZA = REPO / 'maps' / 'piazza'


@pytest.fixture
def box(tmp_path, monkeypatch):
    """A user's folder d: a scene bundle d/scene, a BAL file, a params file, a thesis."""
    monkeypatch.chdir(tmp_path)
    d = tmp_path / 'd'
    shutil.copytree(PIAZZA, d / 'scene')
    (d / 'square.txt').write_text(crowded_bal())
    (d / 'params.yaml').write_text(f'/**:\n  ros__parameters:\n    scene: {d / "scene"}\n')
    (d / 'thesis.txt').write_text('three years of work\n')
    os.symlink(d, tmp_path / 'link')
    return d


def cases(d):
    run = ('run', '--robots', 1, '--set', 'max_travel=3')
    launch = ('launch', '--robots', 1, '--domain-id', 171, '--print-ros2-run')
    return {
        'run: out holds the scene': ((*run, '--scene', 'd/scene', '--out', 'd'), 'holds'),
        'run: out is the scene': ((*run, '--scene', 'd/scene', '--out', 'd/scene'), 'is'),
        'run: out inside the scene': ((*run, '--scene', 'd/scene', '--out', 'd/scene/r'),
                                      'lies inside'),
        'run: through a link': ((*run, '--scene', 'link/scene', '--out', 'd'), 'holds'),
        'run: the scene of --params': ((*run, '--params', 'd/params.yaml', '--out',
                                        'd/scene/r'), 'lies inside'),
        'launch --print-ros2-run': ((*launch, '--scene', 'd/scene', '--out', 'd'), 'holds'),
        'launch --record': (('launch', '--robots', 1, '--scene', 'd/scene', '--record',
                             'link/scene/x'), 'lies inside'),
        'scene build: out holds the input': (('scene', 'build', 'd/square.txt', '--out', 'd'),
                                             'holds'),
        'bench: json inside the scene': (('bench', '--quick', '--scene', 'd/scene', '--json',
                                          'd/scene/b.json'), 'lies inside'),
        'plot: report is the results': (('plot', 'd', '--report', 'd/thesis.txt'),
                                        'lies inside'),
    }


@pytest.mark.parametrize('case', list(cases(Path('d'))))
def test_force_onto_an_input_deletes_nothing(box, case):
    argv, how = cases(box)[case]
    before = tree(box.parent)
    for extra in ((), ('--force',)):
        rc, _, err = run_cli([*argv, *extra])
        assert rc == 2, err
        assert len(err.splitlines()) == 1 and 'Traceback' not in err, err
        assert f': {how} the input ' in err and 'not even --force' in err, err
        assert tree(box.parent) == before, f'{case} changed the sandbox'
    assert (box / 'thesis.txt').read_text() == 'three years of work\n'


def test_outputs_beside_an_input_are_written(box):
    rc, _, err = run_cli(['run', '--robots', 1, '--set', 'max_travel=3', '--scene', 'd/scene',
                          '--out', 'd_runs/r1'])
    assert rc == 0, err
    assert (box.parent / 'd_runs' / 'r1' / 'metrics.json').is_file()  # d_runs is not d


def test_check_apart_resolves_links_and_ignores_missing_inputs(tmp_path):
    (tmp_path / 'in').mkdir()
    os.symlink(tmp_path / 'in', tmp_path / 'alias')
    with pytest.raises(outputs.OutputError, match='lies inside the input'):
        outputs.check_apart(tmp_path / 'alias' / 'out', [tmp_path / 'in'])
    with pytest.raises(outputs.OutputError, match='holds the input'):
        outputs.check_apart(tmp_path, [tmp_path / 'alias'])
    outputs.check_apart(tmp_path / 'in2', [tmp_path / 'in', tmp_path / 'nope', None, ''])
