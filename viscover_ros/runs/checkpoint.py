"""The coverage controller's checkpoint: its whole state in one .npz, written atomically.

Maps are stored sparse (only voxels that were ever observed), so a checkpoint of a large scene
early in a run is small. A checkpoint written by a run of another scene or strategy is refused.
"""

import io
import json
import os
from pathlib import Path
import zipfile

import numpy as np

from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

FORMAT = 1


class CheckpointError(ViscoverError):
    """A checkpoint cannot be read, or belongs to another run."""


def _map_arrays(prefix, cmap):
    touched = np.flatnonzero((cmap.n > 0) | cmap.seen_empty)
    return {f'{prefix}ids': touched, f'{prefix}n': cmap.n[touched],
            f'{prefix}sum': cmap.sum_fixed[touched], f'{prefix}empty': cmap.seen_empty[touched],
            f'{prefix}obs': np.array(cmap.observations)}


def _restore_map(prefix, arrays, cmap):
    ids = arrays[f'{prefix}ids']
    if len(ids) and (ids.min() < 0 or ids.max() >= cmap.n_voxels):
        raise CheckpointError('checkpoint voxel ids do not fit the scene')
    cmap.n[:] = 0
    cmap.sum_fixed[:] = 0
    cmap.seen_empty[:] = False
    cmap.n[ids] = arrays[f'{prefix}n']
    cmap.sum_fixed[ids] = arrays[f'{prefix}sum']
    cmap.seen_empty[ids] = arrays[f'{prefix}empty']
    cmap.observations = int(arrays[f'{prefix}obs'])
    cmap.version += 1


def save(path, ctrl, identity, extra):
    """Write the checkpoint of a CoverageController ``ctrl`` atomically.

    identity: dict that a later load must match (scene, strategy, robots, voxels);
    extra: JSON-serialisable node state (tallies, rows, steps seen, ...).
    """
    write(path, snapshot(ctrl, identity, extra))


class Table:
    """An append-only list of numeric rows (tuples of one width) as one float64 array for a
    checkpoint: only the rows appended since the last call are converted.

    The observation and decision rows grow with the run; encoding them all as JSON at every
    checkpoint made a checkpoint's cost grow with the run, until it was a large share of a
    team's controller's CPU late in a run (see docs/performance.md). Integer columns (robot,
    step, ...) are exact in float64 (below 2**53) and come back as int (``rows``).
    """

    def __init__(self, width, ints=()):
        self.width = width
        self.ints = tuple(ints)  # columns that hold integers
        self.packed = np.zeros((0, width))

    def array(self, rows):
        """Return ``rows`` (a list only ever appended to) as an (N, width) float64 array."""
        n = len(self.packed)
        if len(rows) < n:  # not the list it was: start again
            self.packed, n = np.zeros((0, self.width)), 0
        if len(rows) > n:
            new = np.array(rows[n:], dtype=np.float64).reshape(-1, self.width)
            self.packed = np.concatenate([self.packed, new])
        return self.packed

    def rows(self, array):
        """Return the rows (tuples) of a saved ``array``, integer columns as int."""
        array = np.asarray(array, dtype=np.float64).reshape(-1, self.width)
        cols = [array[:, k].astype(np.int64).tolist() if k in self.ints else array[:, k].tolist()
                for k in range(self.width)]
        return list(zip(*cols))


class ByteTable:
    """An append-only list of byte strings (a decentralised robot's encoded views) as one
    (M, 1) float64 array for a checkpoint's table files: each string padded with zeros to a
    multiple of 8 bytes, so that appending never changes a row written before, and only the
    strings appended since the last call are converted. The float64 values are the bytes' bits:
    they are only ever copied, written and read, never computed with; ``split`` gives the
    strings back from their lengths.
    """

    def __init__(self):
        self.packed = np.zeros((0, 1))
        self.count = 0  # strings in packed

    def array(self, items):
        """Return ``items`` (a list of bytes only ever appended to) as (M, 1) float64."""
        if len(items) < self.count:  # not the list it was: start again
            self.packed, self.count = np.zeros((0, 1)), 0
        if len(items) > self.count:
            new = b''.join(b + bytes(-len(b) % 8) for b in items[self.count:])
            self.packed = np.concatenate([self.packed,
                                          np.frombuffer(new, dtype='<f8').reshape(-1, 1)])
            self.count = len(items)
        return self.packed

    @staticmethod
    def split(array, lengths):
        """Return the byte strings of ``lengths`` (each's length in bytes) from ``array``'s
        rows; CheckpointError when it holds fewer bytes than they need."""
        data = np.ascontiguousarray(array, dtype='<f8').tobytes()
        out, at = [], 0
        for n in lengths:
            if at + n > len(data):
                raise CheckpointError(f'views table: {len(data)} bytes, the index needs more')
            out.append(data[at:at + n])
            at += n + (-n % 8)
        return out


def runs(values):
    """Return a set of ints as sorted [start, end) runs: [[0, 290]] for steps 0..289.

    A robot's observation steps are nearly always one run; as a plain list they were most of a
    large team's checkpoint JSON, encoded at every checkpoint."""
    out = []
    for v in sorted(values):
        if out and out[-1][1] == v:
            out[-1][1] = v + 1
        else:
            out.append([v, v + 1])
    return out


def from_runs(saved):
    """Return the set of ints of ``runs`` output, or of a plain list (older checkpoints)."""
    out = set()
    for item in saved:
        if isinstance(item, list):
            out.update(range(int(item[0]), int(item[1])))
        else:
            out.add(int(item))
    return out


def snapshot(ctrl, identity, extra, tables=None):
    """Return a copy of the state ``save`` writes, for ``write`` to write later (another
    thread may write it while ``ctrl`` goes on; ``extra`` must not change meanwhile).

    tables: {name: (N, k) array} saved beside the maps (see Table); ``load`` returns them in
    its extra dict under their names.
    """
    arrays = _map_arrays('team_', ctrl.team)
    for name, table in (tables or {}).items():
        arrays[f'table_{name}'] = table
    for r, cmap in ctrl.own.items():
        arrays.update(_map_arrays(f'own{r}_', cmap))
    records = {str(r): {'observations': rec.observations, 'requests': rec.requests,
                        'points': rec.points, 'lost': rec.lost,
                        'blacklist': sorted(list(c) for c in rec.blacklist)}
               for r, rec in ctrl.records.items()}
    rngs = {str(r): g.bit_generator.state for r, g in ctrl.rngs.items()}
    meta = {'format': FORMAT, 'identity': identity, 'records': records, 'rngs': rngs,
            'robot_ids': list(ctrl.robot_ids), 'extra': extra}
    return arrays, meta


class TableFiles:
    """A checkpoint's run tables as append-only files beside it (``<checkpoint>.<name>.table``:
    a 16-byte header, the magic and the row width, then float64 rows), so that a checkpoint
    writes only the rows appended since the one before.

    The tables grow with the run: written whole into every .npz they were most of what a
    large team's controller wrote at every checkpoint late in a run, its writer thread holding
    the GIL against the executor's thread (see docs/performance.md).
    The .npz records each table's row count; rows a file holds beyond it (a write cut short
    before its .npz) are cut off by the next append, and ignored by ``load``. A file at that
    place that is not such a table is never touched (CheckpointError).
    """

    MAGIC = b'VSCTBL01'
    HEADER = 16  # bytes: MAGIC, then the width as a little-endian int64

    def __init__(self, path):
        self.path = Path(path)
        self.kept = {}  # name -> rows of its file known to be this run's (a restore, a write)

    def file(self, name):
        return self.path.with_name(f'{self.path.name}.{name}.table')

    def _rows_in(self, f, width, name):
        """Return how many whole rows the open table file ``f`` holds (its header checked)."""
        head = f.read(self.HEADER)
        if len(head) < self.HEADER or head[:8] != self.MAGIC:
            raise CheckpointError(f'{self.file(name)}: not a viscover checkpoint table')
        got = int.from_bytes(head[8:], 'little')
        if got != width:
            raise CheckpointError(f'{self.file(name)}: rows of {got} values, expected {width}')
        return (f.seek(0, 2) - self.HEADER) // (8 * width)

    def append(self, name, packed):
        """Make the file of ``name`` hold the rows of ``packed`` ((N, width) float64): append
        those after what it holds of this run, then fsync."""
        packed = np.ascontiguousarray(packed, dtype='<f8')
        width = packed.shape[1]
        path = self.file(name)
        if not path.exists():
            with open(path, 'xb') as f:
                f.write(self.MAGIC + int(width).to_bytes(8, 'little'))
        with open(path, 'r+b') as f:
            have = min(self._rows_in(f, width, name), self.kept.get(name, 0))
            f.truncate(self.HEADER + have * 8 * width)
            f.seek(0, 2)
            f.write(packed[have:].tobytes())
            f.flush()
            os.fsync(f.fileno())
        self.kept[name] = len(packed)

    def read(self, name, rows, width):
        """Return the first ``rows`` rows of the file of ``name`` ((rows, width) float64)."""
        path = self.file(name)
        try:
            with open(path, 'rb') as f:
                held = self._rows_in(f, width, name)
                if held < rows:
                    raise CheckpointError(f'{path}: {held} rows, the checkpoint counts {rows}')
                f.seek(self.HEADER)
                data = f.read(rows * 8 * width)
        except OSError as exc:
            raise CheckpointError(f'{path}: not readable ({exc.strerror or exc})') from None
        self.kept[name] = rows
        return np.frombuffer(data, dtype='<f8').reshape(rows, width).astype(np.float64)


def write(path, snap, files=None):
    """Write a ``snapshot`` atomically; with ``files`` (TableFiles) its tables go to their
    append-only files first, and the .npz records their row counts."""
    arrays, meta = snap
    if files is not None:
        tables = {k[len('table_'):]: v for k, v in arrays.items() if k.startswith('table_')}
        arrays = {k: v for k, v in arrays.items() if not k.startswith('table_')}
        for name, packed in tables.items():
            files.append(name, packed)
        meta = dict(meta, tables={name: [int(len(t)), int(t.shape[1])]
                                  for name, t in tables.items()})
    arrays = dict(arrays, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic.write_bytes(path, buf.getvalue())


def load(path, ctrl, identity, files=None):
    """Restore ``ctrl`` from the checkpoint at ``path``; return the saved ``extra`` dict, the
    tables in it under their names (read from their files when it has them: ``files``, a
    TableFiles of ``path``)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(arrays.pop('meta').tobytes().decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise CheckpointError(f'{path}: not a readable checkpoint ({exc})') from None
    if meta.get('format') != FORMAT:
        raise CheckpointError(f'{path}: checkpoint format {meta.get("format")}, expected '
                              f'{FORMAT}')
    if meta['identity'] != identity:
        raise CheckpointError(f'{path}: checkpoint of another run ({meta["identity"]}, this '
                              f'run is {identity})')
    files = files or TableFiles(path)
    tables = {name: files.read(name, rows, width)  # before anything of ctrl changes
              for name, (rows, width) in meta.get('tables', {}).items()}
    for r in meta.get('robot_ids', []):
        ctrl.add_robot(r)  # robots that had joined the team
    _restore_map('team_', arrays, ctrl.team)
    for r, cmap in ctrl.own.items():
        _restore_map(f'own{r}_', arrays, cmap)
    for r, rec in ctrl.records.items():
        saved = meta['records'][str(r)]
        rec.observations = saved['observations']
        rec.requests = saved['requests']
        rec.points = saved['points']
        rec.lost = saved['lost']
        rec.blacklist = {tuple(c) for c in saved['blacklist']}
    for r, g in ctrl.rngs.items():
        g.bit_generator.state = meta['rngs'][str(r)]
    extra = meta['extra']
    for key, value in arrays.items():
        if key.startswith('table_'):  # written inside the .npz (without TableFiles)
            extra[key[len('table_'):]] = value
    extra.update(tables)
    return extra
