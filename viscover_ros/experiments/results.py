"""The results files of a sweep: runs.csv and curves.csv, appended row by row, crash-safe.

Each finished run is one line of runs.csv, written with a single ``os.write`` of the complete
line and then ``fsync``: if the sweep is killed, at most the line being written is lost, and a
torn last line (no newline) is cut off when the file is opened again. The curves of a run are
written before its row, so a run whose row is there always has its curve; curve lines of a run
without a row (killed in between) are dropped on resume, and the run is done again.
"""

import csv
import io
import os
from pathlib import Path

import numpy as np

from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

KEY_COLUMNS = ('scene', 'robots', 'strategy', 'variant', 'seed', 'params_hash')
METRIC_COLUMNS = ('voxels_observed', 'voxels_full', 'voxels_empty', 'distance_m',
                  'voxels_per_metre', 'full_voxels_per_metre', 'mean_coverage',
                  'coverage_deviation', 'rotations', 'rotations_in_place', 'rotation_rad',
                  'moves', 'observations', 'bumps', 'stuck', 'sim_time_s',
                  # issue 8: energy, what search and rescue needs, why robots stopped
                  'turning_rad', 'energy_m', 'voxels_per_energy', 'full_voxels_per_energy',
                  'voxels_above_terrain', 'terrain_voxels_per_energy', 'battery_left_m',
                  'robots_battery', 'robots_max_steps', 'unconverged',
                  'localisation_error_max_m', 'localisation_error_mean_m',
                  'heading_error_max_rad',
                  # issue 20: every count per metre driven too, and the wedged robots
                  'terrain_voxels_per_metre', 'bumps_max', 'robots_wedged')
# issue 24: a decentralised team's radio (metrics.json 'peers'; empty for a central team)
PEER_COLUMNS = {'peer_bytes_per_view': 'bytes_per_view', 'peer_view_share': 'view_bytes_share',
                'peer_bytes_sent': 'bytes_sent', 'map_disagreement': 'map_disagreement',
                'meetings_agreed': 'meetings_agreed', 'agreement_s_median': 'agreement_s_median'}
RUN_COLUMNS = (KEY_COLUMNS + ('status',) + METRIC_COLUMNS + ('overlap', 'wall_s', 'error')
               + tuple(PEER_COLUMNS))
CURVE_COLUMNS = KEY_COLUMNS + ('t_s', 'team_distance_m', 'voxels_observed', 'voxels_full')
INT_COLUMNS = {'robots', 'seed', 'voxels_observed', 'voxels_full', 'voxels_empty', 'rotations',
               'rotations_in_place', 'moves', 'observations', 'bumps', 'stuck',
               'voxels_above_terrain', 'robots_battery', 'robots_max_steps', 'unconverged',
               'bumps_max', 'robots_wedged', 'peer_bytes_sent', 'meetings_agreed'}
STR_COLUMNS = {'scene', 'strategy', 'variant', 'params_hash', 'status', 'error', 'engine',
               'launch_status', 'headless_hash'}
STATUS_OK = 'ok'
STATUS_ERROR = 'error'
MAX_ERROR_CHARS = 400

RUNS_FILE = 'runs.csv'
CURVES_FILE = 'curves.csv'


def format_value(v):
    """Return the CSV text of a value: floats in repr (exact round trip), None as empty."""
    if v is None:
        return ''
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    if isinstance(v, str):
        return ' '.join(v.split())  # one line, whatever the message held
    return str(v)


def parse_value(column, text):
    """Return the typed value of a CSV cell of ``column`` (None for an empty number)."""
    if column in STR_COLUMNS:
        return text
    if text == '':
        return None
    if column in INT_COLUMNS:
        return int(text)
    return float(text)


def lines_text(columns, rows):
    """Return CSV lines (no header) of dict rows, each ending with a newline."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    for row in rows:
        w.writerow([format_value(row.get(c)) for c in columns])
    return buf.getvalue()


def row_key(row):
    """Return the run key of a (typed) row."""
    return tuple(row[c] for c in KEY_COLUMNS)


class AppendFile:
    """A CSV file that grows by whole lines. path: Path; columns: the header."""

    def __init__(self, path, columns):
        self.path = Path(path)
        self.columns = tuple(columns)
        self.header = ','.join(self.columns) + '\n'

    def recover(self):
        """Cut a torn last line, write the header if the file is new; return the typed rows."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = self.path.read_bytes() if self.path.exists() else b''
        if data and not data.endswith(b'\n'):
            keep = data.rfind(b'\n') + 1
            with open(self.path, 'r+b') as f:
                f.truncate(keep)
                f.flush()
                os.fsync(f.fileno())
            data = data[:keep]
        if not data:
            atomic.write_text(self.path, self.header)
            return []
        text = data.decode('utf-8')
        first, _, rest = text.partition('\n')
        if first + '\n' != self.header:
            raise ViscoverError(f'{self.path}: written by another version (header {first!r}); '
                                f'use a new --out folder')
        rows = []
        for values in csv.reader(io.StringIO(rest)):
            if len(values) != len(self.columns):
                raise ViscoverError(f'{self.path}: a line has {len(values)} fields, expected '
                                    f'{len(self.columns)}')
            rows.append({c: parse_value(c, v) for c, v in zip(self.columns, values)})
        return rows

    def append(self, rows):
        """Append dict rows with one write of complete lines, then fsync."""
        data = lines_text(self.columns, rows).encode('utf-8')
        if not data:
            return
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, atomic.FILE_MODE)
        try:
            written = os.write(fd, data)
            if written != len(data):  # a regular file only writes short when the disk is full
                raise OSError(f'{self.path}: short write ({written} of {len(data)} bytes)')
            os.fsync(fd)
        finally:
            os.close(fd)

    def rewrite(self, rows):
        """Replace the file by the header and ``rows``, atomically."""
        atomic.write_text(self.path, self.header + lines_text(self.columns, rows))


def read_rows(path, columns=RUN_COLUMNS):
    """Return the typed rows of a runs.csv-like file (a torn last line is ignored, not cut).

    A file of an earlier version, whose header holds the key columns and status and otherwise
    only some of ``columns``, is read too, the columns it lacks as None: so that a report can
    be made of results written before a column was added (appending to it is refused).
    """
    path = Path(path)
    if not path.exists():
        raise ViscoverError(f'{path}: no such file (run `viscover experiment` first)')
    text = path.read_text()
    if text and not text.endswith('\n'):
        text = text[:text.rfind('\n') + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    if tuple(header) != tuple(columns) and not _earlier(header, columns):
        raise ViscoverError(f'{path}: unexpected header {",".join(header)}')
    missing = {c: None for c in columns if c not in header}
    return [{**missing, **{c: parse_value(c, v) for c, v in zip(header, values)}}
            for values in reader]


def _earlier(header, columns):
    """Return whether ``header`` is an earlier version's of ``columns``: the key and status
    columns, then others all among ``columns``, none twice."""
    need = [c for c in KEY_COLUMNS + ('status',) if c in columns]
    return (len(set(header)) == len(header) and set(header) <= set(columns)
            and set(need) <= set(header))
