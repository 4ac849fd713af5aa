"""Files readers can trust: every CSV file viscover writes names every column in its header.

A headless run (`viscover run` on the piazza) and a sweep (`viscover experiment`, its kept run
folders included) are made once; every CSV file they wrote is read with csv.DictReader, which
puts the values a header does not name under the key None and fills missing ones with None:
neither may occur, and no column may be unnamed or named twice. csv_text, through which every
run file is written, refuses a row of another width than its header.
"""

import csv

import pytest
import yaml

from helpers import REPO, run_cli
from viscover_ros.runs import files as F

PIAZZA = REPO / 'maps' / 'piazza'


def read_csv(path):
    """Return (header, rows as dicts) of a CSV file read with csv.DictReader."""
    with open(path, newline='') as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        return tuple(reader.fieldnames or ()), rows


def check_csv(path):
    """Assert that every row of the CSV file at ``path`` has exactly its header's width and
    that every column is named once; return the header."""
    header, rows = read_csv(path)
    assert header, f'{path}: no header'
    assert all(c.strip() for c in header), f'{path}: an unnamed column in {header}'
    assert len(set(header)) == len(header), f'{path}: a column named twice in {header}'
    for k, row in enumerate(rows, start=2):
        assert None not in row, f'{path}, line {k}: values beyond the header {row[None]}'
        assert None not in row.values(), f'{path}, line {k}: fewer values than the header'
    return header, len(rows)


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    """Return {name of the file: (header, rows)} of every CSV file a headless run and a small
    sweep wrote (run folder files under their own name, the sweep's under results/)."""
    base = tmp_path_factory.mktemp('files')
    run = base / 'run'
    rc, _, err = run_cli(['run', '--scene', PIAZZA, '--robots', 2, '--seed', 3, '--out', run,
                          '--set', 'max_travel=15'])
    assert rc == 0, err
    exp = base / 'exp.yaml'
    exp.write_text(yaml.safe_dump({
        'name': 'files', 'scenes': [{'name': 'piazza', 'bundle': str(PIAZZA)}],
        'robots': [2], 'seeds': 2, 'strategies': ['coordinated', 'random'],
        'params': {'max_travel': 8.0}, 'keep_runs': {'robots': [2], 'seeds': [0]}}))
    results = base / 'results'
    rc, _, err = run_cli(['experiment', exp, '--out', results, '--workers', 1])
    assert rc == 0, err
    out = {}
    for path in sorted(run.glob('*.csv')):
        out[path.name] = check_csv(path)
    for path in sorted(results.rglob('*.csv')):
        name = path.relative_to(results).as_posix()
        out[name] = check_csv(path)
    return out


def test_every_csv_a_run_and_a_sweep_write_names_every_column(written):
    names = set(written)
    for name in ('trajectory.csv', 'observations.csv', 'decisions.csv', 'coverage_curve.csv',
                 'runs.csv', 'curves.csv', 'summary.csv'):
        assert name in names, name
    kept = [n for n in names if n.startswith('runs/')]
    assert {n.rsplit('/', 1)[1] for n in kept} >= {'trajectory.csv', 'observations.csv',
                                                   'decisions.csv', 'coverage_curve.csv'}
    for name, (_, n_rows) in written.items():
        assert n_rows > 0, name


def test_trajectory_names_the_estimate_and_the_energy(written):
    header, _ = written['trajectory.csv']
    assert header == F.TRAJECTORY_HEADER
    assert header[-4:] == ('est_x', 'est_y', 'est_yaw', 'energy_m')


@pytest.mark.parametrize('rows, ok', [
    ([(1, 2.0)], True),
    ([(1, 2.0, 3.0)], False),
    ([(1,)], False),
    ([(1, 2.0), (1, 2.0, 3.0)], False),
])
def test_csv_text_refuses_a_row_of_another_width(rows, ok):
    if ok:
        assert F.csv_text(('a', 'b'), rows) == 'a,b\n1,2.0\n'
        assert F.csv_text(('a', 'b'), rows, with_header=False) == '1,2.0\n'
    else:
        with pytest.raises(ValueError, match='for the 2 columns a,b'):
            F.csv_text(('a', 'b'), rows)
        with pytest.raises(ValueError):
            F.csv_text(('a', 'b'), rows, with_header=False)


# ------------------------------------------------------------------ documented, every column


def files_section():
    """Return the user guide's Files section (from '## Files' to the next '## ')."""
    text = (REPO / 'docs' / 'user-guide.md').read_text()
    start = text.index('\n## Files\n')
    return text[start:text.index('\n## ', start + 1)]


def named(section, column):
    """Return whether ``column`` is named in ``section`` as code (`column`)."""
    return f'`{column}`' in section


def test_every_column_of_every_csv_is_named_in_the_user_guide(written):
    section = files_section()
    missing = []
    for name, (header, _) in sorted(written.items()):
        for column in header:
            stem = column
            if name == 'summary.csv' and column.endswith(('_mean', '_se')):
                stem = column.rsplit('_', 1)[0]  # <metric>_mean and <metric>_se
            if not named(section, stem):
                missing.append(f'{name}: {column}')
    assert not missing, missing


def test_the_graph_runs_files_and_metrics_json_are_named_in_the_user_guide(written, tmp_path):
    import json

    from viscover_ros.experiments.ros_check import COMPARISON_COLUMNS
    from viscover_ros.ros.request_timing import TIMING_HEADER

    section = files_section()
    # the files only `viscover launch` and `--engine ros` write: their headers as constants
    for header in (TIMING_HEADER, F.REQUEST_LOG_HEADER, COMPARISON_COLUMNS, F.PEERS_HEADER):
        assert [c for c in header if not named(section, c)] == []
    rc, _, err = run_cli(['run', '--scene', PIAZZA, '--robots', 1, '--seed', 0, '--out',
                          tmp_path / 'r', '--set', 'max_travel=3'])
    assert rc == 0, err
    m = json.loads((tmp_path / 'r' / 'metrics.json').read_text())
    assert [k for k in m if not named(section, k)] == []
    assert [k for k in m['per_robot'][0] if not named(section, k)] == []
    assert named(section, 'bumps_max') and named(section, 'robots_wedged')
