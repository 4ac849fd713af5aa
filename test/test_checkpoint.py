"""The controller's checkpoint: its run tables packed incrementally and back exactly.

The observation and decision rows are saved as float64 arrays beside the maps (not as JSON in
the metadata, whose encoding at every checkpoint grew with the run). What comes back must be
the rows that went in: the same numbers, integer columns as int, whatever was appended
between two checkpoints.
"""

import numpy as np
import pytest

from helpers import REPO
from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController
from viscover_ros.core.visibility import Camera, PointVisibility
from viscover_ros.runs import checkpoint
from viscover_ros.scene.model import Scene


def random_rows(rng, n, start=0):
    """Rows like observations.csv: (robot, step, x, y, yaw, distance_m)."""
    return [(int(rng.integers(0, 64)), start + k, *map(float, rng.normal(0, 100, 3)),
             float(rng.uniform(0, 1e4))) for k in range(n)]


def test_table_packs_only_what_was_appended_and_gives_the_rows_back():
    rng = np.random.default_rng(0)
    table = checkpoint.Table(6, ints=(0, 1))
    rows = []
    assert table.array(rows).shape == (0, 6)
    for n in (1, 0, 17, 300):  # appended between checkpoints, sometimes nothing
        before = table.packed
        rows.extend(random_rows(rng, n, len(rows)))
        packed = table.array(rows)
        assert packed.shape == (len(rows), 6)
        assert np.array_equal(packed[:len(before)], before), 'old rows are not converted again'
        back = table.rows(packed)
        assert back == rows
        assert all(type(r[0]) is int and type(r[1]) is int and type(r[2]) is float
                   for r in back)
    # a list that is not the one packed (shorter): packed again from the start
    other = random_rows(rng, 5)
    assert table.rows(table.array(other)) == other


def test_float_columns_keep_every_bit():
    table = checkpoint.Table(3, ints=(0,))
    rows = [(1, 0.1 + 0.2, -1e-300), (2, np.nextafter(1.0, 2.0), 1e300)]
    assert table.rows(table.array(rows)) == rows


@pytest.fixture(scope='module')
def piazza():
    return Scene.load(REPO / 'maps' / 'piazza')


def test_tables_come_back_from_a_written_checkpoint(piazza, tmp_path):
    params = dict(P.resolve(), robots=2)
    ctrl = CoverageController.from_params(piazza, params)
    vis = PointVisibility(piazza.points, Camera.from_params(params))
    pose = np.array([0.5, 0.5, 0.3])
    ctrl.observe(0, pose, piazza.points[vis.visible(pose)])
    rows = random_rows(np.random.default_rng(1), 40)
    identity = {'scene': 'piazza', 'strategy': params['strategy'], 'robots': 2}
    table = checkpoint.Table(6, ints=(0, 1))
    path = tmp_path / 'checkpoint.npz'
    checkpoint.write(path, checkpoint.snapshot(ctrl, identity, {'note': 'x'},
                                               {'rows': table.array(rows)}))
    fresh = CoverageController.from_params(piazza, params)
    extra = checkpoint.load(path, fresh, identity)
    assert extra['note'] == 'x'
    assert table.rows(extra['rows']) == rows
    assert fresh.team == ctrl.team


def test_step_runs_give_the_steps_back_and_older_plain_lists_still_load():
    rng = np.random.default_rng(2)
    for values in (set(), {0}, set(range(290)), {0, 1, 2, 5, 7, 8, 100},
                   set(rng.choice(1000, 300, replace=False).tolist())):
        saved = checkpoint.runs(values)
        assert checkpoint.from_runs(saved) == values
        assert all(a < b for a, b in saved)
        assert all(saved[k][1] < saved[k + 1][0] for k in range(len(saved) - 1))  # disjoint
    assert checkpoint.runs(range(290)) == [[0, 290]]
    assert checkpoint.from_runs([3, 1, 2]) == {1, 2, 3}  # a checkpoint of before the runs


def test_tables_in_append_only_files_written_again_and_again(piazza, tmp_path):
    """With TableFiles a checkpoint appends only the new rows to its tables' files; a load
    gives back the rows its .npz counts (not the rows a cut-short write left after them), a
    fresh TableFiles after a load goes on from there, and a file that is not a table is never
    touched."""
    params = dict(P.resolve(), robots=2)
    ctrl = CoverageController.from_params(piazza, params)
    identity = {'scene': 'piazza', 'strategy': params['strategy'], 'robots': 2}
    rng = np.random.default_rng(3)
    table = checkpoint.Table(6, ints=(0, 1))
    rows = []
    path = tmp_path / 'checkpoint.npz'
    files = checkpoint.TableFiles(path)
    sizes = []
    for n in (5, 0, 40, 3):
        rows.extend(random_rows(rng, n, len(rows)))
        checkpoint.write(path, checkpoint.snapshot(ctrl, identity, {}, {
            'rows': table.array(rows)}), files)
        sizes.append(files.file('rows').stat().st_size)
    assert sizes == [16 + 48 * k for k in (5, 5, 45, 48)]  # only the new rows each time
    with np.load(path) as z:
        assert not any(k.startswith('table_') for k in z.files)  # not in the .npz any more
    # a write cut short after its table's append: the extra rows are not the checkpoint's
    extra_rows = random_rows(rng, 7, len(rows))
    checkpoint.TableFiles(path).append('rows', table.array(rows + extra_rows))
    again = checkpoint.TableFiles(path)
    back = checkpoint.load(path, CoverageController.from_params(piazza, params), identity, again)
    assert table.rows(back['rows']) == rows
    # the restarted controller goes on from the checkpoint's rows, over the cut-off ones
    more = rows + random_rows(rng, 2, len(rows))
    checkpoint.write(path, checkpoint.snapshot(ctrl, identity, {}, {
        'rows': checkpoint.Table(6, ints=(0, 1)).array(more)}), again)
    assert table.rows(checkpoint.load(path, CoverageController.from_params(piazza, params),
                                      identity)['rows']) == more
    # not ours: refused, left as it was
    foreign = tmp_path / 'other.npz'
    theirs = checkpoint.TableFiles(foreign).file('rows')
    theirs.write_bytes(b"somebody else's file")
    with pytest.raises(checkpoint.CheckpointError, match='not a viscover checkpoint table'):
        checkpoint.write(foreign, checkpoint.snapshot(ctrl, identity, {}, {
            'rows': table.array(rows)}), checkpoint.TableFiles(foreign))
    assert theirs.read_bytes() == b"somebody else's file" and not foreign.exists()
    # a table file shorter than its checkpoint counts: refused at load
    files.file('rows').write_bytes(files.file('rows').read_bytes()[:16 + 48])
    with pytest.raises(checkpoint.CheckpointError, match='rows, the checkpoint counts'):
        checkpoint.load(path, CoverageController.from_params(piazza, params), identity)


def test_byte_strings_come_back_bit_for_bit_through_the_append_only_table_files(tmp_path,
                                                                                 piazza):
    """A decentralised robot's views are kept as ByteTable rows in a checkpoint's table files:
    every byte pattern (NaN payloads among the float64 rows they make) comes back as it was,
    each write appends only the new strings' rows, and a restored table goes on appending."""
    params = P.resolve(overrides={'robots': 2})
    ctrl = CoverageController.from_params(piazza, params)
    identity = {'scene': 'piazza', 'strategy': params['strategy'], 'robots': 2}
    rng = np.random.default_rng(5)
    items = []
    table = checkpoint.ByteTable()
    path = tmp_path / 'checkpoint.npz'
    files = checkpoint.TableFiles(path)
    sizes = []
    for n in (3, 0, 20):
        items += [rng.bytes(int(rng.integers(0, 40))) for _ in range(n)]
        items.append(b'\xff' * 8 + b'\x01\x00\x00\x00\x00\x00\xf0\x7f')  # NaN bits
        checkpoint.write(path, checkpoint.snapshot(ctrl, identity, {}, {
            'views': table.array(items)}), files)
        sizes.append(files.file('views').stat().st_size)
    rows = [sum(-(-len(b) // 8) for b in items[:k]) for k in (4, 5, 26)]
    assert sizes == [16 + 8 * r for r in rows]  # each write: the new strings' rows only
    back = checkpoint.load(path, CoverageController.from_params(piazza, params), identity,
                           checkpoint.TableFiles(path))
    assert checkpoint.ByteTable.split(back['views'], [len(b) for b in items]) == items
    with pytest.raises(checkpoint.CheckpointError, match='views table'):
        checkpoint.ByteTable.split(back['views'], [len(b) for b in items] + [9])
