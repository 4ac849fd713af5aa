"""Every field viscover view reads from a run folder's files is type-checked (view/inputs.py,
view/page.py): a wrong type is one line naming the file and the field, exit 2, no page."""

import json

import pytest

from helpers import REPO, run_cli
from viscover_ros.core import params as P
from viscover_ros.runs.files import write_run
from viscover_ros.sim.episode import run_episode
from viscover_ros.view import inputs
from viscover_ros.view import page as V

PIAZZA = REPO / 'maps' / 'piazza'


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory, piazza):
    params = P.resolve(overrides={'robots': 2, 'max_travel': 15.0, 'seed': 1,
                                  'scene': str(PIAZZA)})
    result = run_episode(piazza, params)
    result.metrics['scene'] = str(PIAZZA)
    out = tmp_path_factory.mktemp('view_inputs') / 'run'
    write_run(out, result)
    return out


# field: wrong values (several types each), the words the error has
WRONG = {
    'scene': ([['x'], 3, {'a': 1}, True], 'scene: expected a string'),
    'engine': ([['ros'], 1.5], 'engine: expected a string'),
    'robots': (['two', [2], 2.5, 0, -1, 1000, True, {'n': 2}], 'robots: expected an integer'),
    'voxels_observed': (['12', [1], -3, 1.5, False], 'voxels_observed: expected an integer'),
    'voxels_full': (['12', {'x': 1}, -1], 'voxels_full: expected an integer'),
    'per_robot': (['robots', 3, {'robot': 0}], 'per_robot: expected a list'),
    'params': (['p', [1, 2], 7, None], 'params: expected a mapping'),
}
CASES = [(f, v, w) for f, (values, w) in WRONG.items() for v in values]
# a parameter of the replay, of the wrong type or out of its range
PARAMS = [('fov_deg', 'wide'), ('fov_deg', [30]), ('fov_deg', 400.0), ('robots', 'two'),
          ('delta_max', None), ('lim_cov', {'x': 1}), ('scene', ['x']), ('camera_height', -1.0),
          ('map_frame', '/map')]


def _bad_folder(run_dir, tmp_path, change):
    bad = tmp_path / 'bad'
    bad.mkdir()
    for name in ('metrics.json', 'observations.csv'):
        (bad / name).write_bytes((run_dir / name).read_bytes())
    doc = json.loads((bad / 'metrics.json').read_text())
    change(doc)
    (bad / 'metrics.json').write_text(json.dumps(doc))
    return bad


def _refused(folder, words):
    rc, out, err = run_cli(['view', folder])
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and 'Traceback' not in err, (rc, err)
    assert lines[0].startswith(f'{folder / "metrics.json"}: ') or \
        f'{folder / "metrics.json"}: ' in lines[0], lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not list(folder.rglob('*.html'))
    return lines[0]


@pytest.mark.parametrize('field, value, words', CASES,
                         ids=[f'{f}={v!r}'[:40] for f, v, _ in CASES])
def test_a_wrong_type_of_a_field_is_one_line_naming_the_file_and_field(run_dir, tmp_path,
                                                                       field, value, words):
    def change(doc):
        doc[field] = value

    bad = _bad_folder(run_dir, tmp_path, change)
    _refused(bad, [words])


@pytest.mark.parametrize('name, value', PARAMS, ids=[f'{n}={v!r}' for n, v in PARAMS])
def test_a_bad_parameter_in_metrics_is_one_line_naming_it(run_dir, tmp_path, name, value):
    def change(doc):
        doc['params'][name] = value

    bad = _bad_folder(run_dir, tmp_path, change)
    _refused(bad, ['params: ', f'parameter {name}: '])


def test_a_per_robot_row_that_is_not_a_mapping(run_dir, tmp_path):
    def change(doc):
        doc['per_robot'][1] = 'robot 1'

    _refused(_bad_folder(run_dir, tmp_path, change), ['per_robot[1]: expected a mapping'])


@pytest.mark.parametrize('row, line', [('0,-1,1,2,3,4', 2), ('0.5,0,1,2,3,4', 2),
                                       ('0,1.5,1,2,3,4', 2)])
def test_observation_robots_and_steps_are_integers(run_dir, tmp_path, row, line):
    bad = _bad_folder(run_dir, tmp_path, lambda doc: None)
    header = (bad / 'observations.csv').read_text().splitlines()[0]
    (bad / 'observations.csv').write_text(f'{header}\n{row}\n')
    rc, _, err = run_cli(['view', bad])
    assert rc == 2 and len(err.strip().splitlines()) == 1 and 'Traceback' not in err, err
    assert f'observations.csv, line {line}: ' in err and 'integers' in err


def test_a_trajectory_with_a_non_finite_point_falls_back_to_the_views(run_dir, tmp_path):
    bad = _bad_folder(run_dir, tmp_path, lambda doc: None)
    rows = (run_dir / 'trajectory.csv').read_text().splitlines()
    cols = rows[0].split(',')
    cells = rows[1].split(',')
    cells[cols.index('x')] = 'inf'
    (bad / 'trajectory.csv').write_text('\n'.join([rows[0], ','.join(cells)] + rows[2:]) + '\n')
    run = V.read_run(bad)
    assert run.trajectory_source == 'straight lines between the views'
    assert any('trajectory.csv, line 2' in n for n in run.notes)


def test_absent_and_null_fields_fall_back(run_dir, tmp_path):
    def change(doc):
        for field in ('engine', 'voxels_observed', 'voxels_full', 'per_robot'):
            doc.pop(field, None)
        doc['robots'] = None

    bad = _bad_folder(run_dir, tmp_path, change)
    run = V.read_run(bad)
    assert run.robots == 2 and run.notes  # the counts differ from none: said in a note


def test_integral_floats_are_counts(tmp_path):
    doc = inputs.check_metrics(tmp_path / 'metrics.json', {'params': {}, 'robots': 2.0})
    assert doc['robots'] == 2 and type(doc['robots']) is int
