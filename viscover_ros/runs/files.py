"""Run folders: metrics.json, observations.csv, trajectory.csv and friends, written atomically.

Every CSV file of a run is written through ``csv_text``, which refuses a row whose width is not
its header's: a header that names fewer columns than the rows hold (trajectory.csv's lacked
est_x, est_y, est_yaw and energy_m, so csv.DictReader and pandas dropped them) cannot be
written again. docs/user-guide.md's Files section names every column (test/test_run_files.py).
"""

import csv
import io
import json
from pathlib import Path

from viscover_ros.core import params as P
from viscover_ros.util import atomic, outputs, yamlio

OBSERVATIONS_HEADER = ('robot', 'step', 'x', 'y', 'yaw', 'distance_m')
TRAJECTORY_HEADER = ('robot', 'step', 't_s', 'x', 'y', 'yaw', 'distance_m', 'est_x', 'est_y',
                     'est_yaw', 'energy_m')
CURVE_HEADER = ('t_s', 'team_distance_m', 'voxels_observed', 'voxels_full', 'mean_coverage')
# logs/robot_<i>_requests.csv of a launch, one row per next_goal call of robot i's explorer:
# its end [s, wall clock], its latency [s], whether it was answered, its attempt (from 1)
REQUEST_LOG_HEADER = ('wall_time_s', 'latency_s', 'answered', 'attempt')
DECISIONS_HEADER = ('robot', 'step', 't_s', 'goal_x', 'goal_y', 'goal_yaw', 'utility', 'reward',
                    'move_cost', 'candidates')
# peers.csv of a decentralised headless run, one row per view a robot came to hold (its own when
# taken, a peer's when it arrived), in that order: the view is observations.csv's (view_robot,
# view_step); team_step: the views the team had taken by then (that robot's map holds it from
# the replay's step team_step on)
PEERS_HEADER = ('robot', 'view_robot', 'view_step', 't_s', 'team_step')


def csv_text(header, rows, with_header=True):
    """Return CSV text of ``rows`` under ``header`` (floats in repr, so that values round-trip
    exactly); with_header False: the rows only, to append to a file that has the header.

    Raises ValueError when a row's width is not the header's (the file would misname columns).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    if with_header:
        w.writerow(header)
    for k, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f'row {k} has {len(row)} values for the {len(header)} columns '
                             f'{",".join(header)}')
        w.writerow([repr(float(v)) if isinstance(v, float) else v for v in row])
    return buf.getvalue()


def write_run(out, result, force=False):
    """Write an EpisodeResult as a run folder, atomically (all files or none).

    An existing ``out`` is replaced only when it is a previous run folder, or with ``force``
    (util.outputs).
    """
    out = Path(out)
    with atomic.folder(out, 'run', outputs.replace_check('run', force)) as tmp:
        write_metrics_files(tmp, result.metrics, result.observations)
        (tmp / 'trajectory.csv').write_text(csv_text(TRAJECTORY_HEADER, result.trajectory))
        (tmp / 'coverage_curve.csv').write_text(csv_text(CURVE_HEADER, result.curve))
        (tmp / 'decisions.csv').write_text(csv_text(DECISIONS_HEADER, result.decisions))
        held = getattr(result, 'peers_held', None)
        if held is not None:  # a decentralised team: what each robot's map held, and when
            (tmp / 'peers.csv').write_text(csv_text(PEERS_HEADER, held))
    return out


def write_metrics_files(folder, metrics, observations):
    """Write metrics.json, observations.csv and params.yaml into ``folder`` (not atomic alone)."""
    folder = Path(folder)
    (folder / 'metrics.json').write_text(json.dumps(metrics, indent=2, sort_keys=True) + '\n')
    (folder / 'observations.csv').write_text(csv_text(OBSERVATIONS_HEADER, observations))
    effective = {k: v for k, v in metrics['params'].items() if k in P.BY_NAME}
    (folder / 'params.yaml').write_text(P.render_yaml(effective))


def read_observations(path):
    """Return the rows of an observations.csv as (robot, step, x, y, yaw, distance_m) tuples."""
    with open(path, newline='') as f:
        r = csv.reader(f)
        header = next(r)
        if tuple(header) != OBSERVATIONS_HEADER:
            raise ValueError(f'{path}: unexpected header {header}')
        return [(int(a), int(b), float(c), float(d), float(e), float(g))
                for a, b, c, d, e, g in r]


def _rounded(x, digits=4):
    return 'n/a' if x is None else round(x, digits)


def summary_lines(metrics):
    """Return a short human summary of a metrics document."""
    m = metrics
    vpm = m['voxels_per_metre']
    lines = [
        f"strategy {m['strategy']}, {m['robots']} robots, seed {m['seed']}",
        f"voxels observed {m['voxels_observed']} (full {m['voxels_full']}, empty "
        f"{m['voxels_empty']}) over {m['distance_m']:.1f} m: "
        f"{'n/a' if vpm is None else f'{vpm:.2f}'} voxels per metre",
        f"mean coverage {_rounded(m['mean_coverage'])} (deviation from LimCov "
        f"{_rounded(m['coverage_deviation'])}), {m['rotations']} rotations, {m['moves']} moves, "
        f"{m['observations']} observations",
    ]
    for r in m['per_robot']:
        lines.append(f"  robot {r['robot']}: {r['distance_m']:.1f} m, {r['moves']} moves, "
                     f"{r['rotations']} rotations, {r['observations']} observations; "
                     + (f"stopped: {r['stopped']}" if r.get('stopped') else
                        'lost' if r.get('lost') else ''))
    return lines


def load_yaml(path):
    """Return a YAML document from a file, read as every user and bundle file is (util.yamlio:
    bounded, YAML 1.2 numbers; a YamlError of one line when it cannot be)."""
    return yamlio.load(Path(path))
