"""The report's sections beside the claims: the setup, the sweep's timing, Table I with its
noise, batteries and localisation, robustness (bumps and wedged robots), the ROS check.

Each returns the Markdown lines of its section (report.write_report puts them in order), and
the number formats here (fmt, pct, pct0, fmt_param) are the whole report's.
"""

from dataclasses import dataclass, field
import json
import math
from pathlib import Path

import numpy as np

from viscover_ros.core import params as P
from viscover_ros.core.metrics import WEDGED_BUMP_SHARE, WEDGED_MIN_BUMPS
from viscover_ros.experiments import results as R
from viscover_ros.experiments.claims import cell_values, plan_param, strategy_names
from viscover_ros.experiments.stats import mean_se
from viscover_ros.experiments.summary import groups, ok_values, table_i_robots

SETUP_PARAMS = ('alpha', 'reward_scale', 'fov_deg', 'delta_min', 'delta_max', 'camera_height',
                'max_travel', 'turn_energy', 'max_steps', 'local_grid_cells', 'candidates',
                'move_cost', 'lim_cov', 'rotation_cost', 'odom_alpha1', 'odom_alpha2',
                'odom_alpha3', 'odom_alpha4', 'localisation', 'particles', 'laser_beams',
                'laser_max_range', 'control_step', 'xy_goal_tolerance', 'yaw_goal_tolerance',
                'start_area', 'start_area_radius', 'occlusion', 'stuck_moves', 'progress_timeout',
                'stuck_blacklist_radius', 'voxel_size')


@dataclass
class Claim:
    """One claim rendered: its verdict, a one-sentence summary, and the lines that back it."""

    title: str
    verdict: str
    summary: str
    lines: list = field(default_factory=list)



def fmt(x, digits=2):
    """Return ``x`` with ``digits`` decimals, or n/a when it is missing or not finite."""
    return 'n/a' if x is None or not math.isfinite(x) else f'{x:.{digits}f}'


def pct0(x):
    """Return a share as a whole percentage ('12 %'), or n/a."""
    return 'n/a' if x is None or not math.isfinite(x) else f'{100 * x:.0f} %'


def pct(x):
    """Return a relative difference in per cent with its sign and one decimal, or n/a."""
    return 'n/a' if x is None or not math.isfinite(x) else f'{100 * x:+.1f}'


def fmt_param(v):
    """Return a parameter's value as the report prints it (floats in %g, booleans in lower
    case)."""
    return f'{v:g}' if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else v


def setup_lines(plan, rows):
    """Return the lines describing scenes, parameters and counts."""
    lines = [f'Experiment `{plan["file"]}`: {len(plan["keys"])} runs = {len(plan["scenes"])} '
             f'scenes x robots {plan["robots"]} x strategies '
             f'{", ".join(strategy_names(plan))} x {len(plan["variants"])} variant(s) x seeds '
             f'{plan["seeds"][0]}..{plan["seeds"][-1]}; '
             f'{sum(r["status"] == R.STATUS_OK for r in rows)} finished, '
             f'{sum(r["status"] != R.STATUS_OK for r in rows)} failed.', '',
             '| scene | source | points | free cells | extent [m] | metres per unit | note |',
             '|---|---|---|---|---|---|---|']
    for s in plan['scenes']:
        info = s['info']
        ext = ' x '.join(f'{x:.0f}' for x in info['extent_m'][:2])
        lines.append(f'| {s["name"]} | {Path(s["input"]).name} | {info["points"]} | '
                     f'{info["free_cells"]} | {ext} | {info["metres_per_unit"]:.4g} | '
                     f'{" ".join(s["note"].split())} |')
    lines += ['', f'Engine code digest {plan.get("code", "?")} (viscover_ros/core; git '
              f'{plan.get("git") or "n/a"}): it is part of every run key, so results of other '
              f'code are never mixed in.']
    checks = [(s['name'], scale_check(s['bundle'])) for s in plan['scenes']
              if s['kind'] == 'bal' and Path(s['bundle']).is_dir()]
    checks = [(n, c) for n, c in checks if c is not None]
    if checks:
        lines += ['', 'What the scale of each reconstruction implies, to judge it by (in metres): '
                  + '; '.join(f'{n}: the cameras stand within {c[0]} m, a median {c[1]:.0f} m '
                              f'from the points, and 95 % of the points lie below {c[2]:.0f} m'
                              for n, c in checks) + '.']
    effective = P.resolve(overrides=plan['params'])
    lines += ['', 'Parameters of every run (schema defaults unless the experiment file says '
              'otherwise): ' + ', '.join(f'{k} = {fmt_param(effective[k])}'
                                         for k in SETUP_PARAMS) + '.',
              'Per strategy: ' + '; '.join(
                  f'{s["name"]} (strategy {s["strategy"]}'
                  + (', ' + ', '.join(f'{k} = {fmt_param(x)}' for k, x in s['params'].items())
                     if s['params'] else '') + ')' for s in plan['strategies']) + '.']
    return lines


def scale_check(bundle):
    """Return (cameras' spread [m], median camera-to-point distance [m], 95th percentile point
    height [m]) of a bundle with cameras, or None: what a scale must make plausible."""
    from viscover_ros.scene.model import Scene

    scene = Scene.load(bundle)
    if scene.cameras is None or len(scene.cameras) == 0:
        return None
    c = scene.cameras.centres
    pts = scene.points[::max(1, len(scene.points) // 5000)]
    d = np.linalg.norm(pts[None, :, :] - c[:, None, :], axis=2)
    spread = np.ptp(c[:, :2], axis=0)
    return (f'{spread[0]:.1f} x {spread[1]:.1f}', float(np.median(d)),
            float(np.percentile(scene.points[:, 2], 95)))


PAPER_STRATEGIES = ('coordinated', 'uncoordinated', 'random')


def sweep_timing(folder, plan, rows=None):
    """Return lines on the measured wall time of the folder's sweeps (and, given the rows,
    the share of the paper's three strategies in it)."""
    from viscover_ros.experiments.runner import read_sweeps

    sweeps = read_sweeps(folder)
    full = [s for s in sweeps if s['runs_skipped'] == 0 and not s['aborted']
            and s['runs_done'] == s['runs_total']]
    if full:
        s = full[-1]
        out = [f'The full sweep of {s["runs_total"]} runs took {s["wall_s"]:.1f} s of wall '
               f'time ({s["engine"]} of {s["workers"]} workers, {s["cpu_count"]} cores on '
               f'{s["host"]}, started {s["started"]}), scenes built included.']
        ok = [r for r in rows or [] if r['status'] == R.STATUS_OK and r['wall_s']]
        paper = [r for r in ok if r['strategy'] in PAPER_STRATEGIES]
        total = sum(r['wall_s'] for r in ok)
        if paper and len(paper) < len(ok) and total:
            share = sum(r['wall_s'] for r in paper) / total
            out.append(f"The {len(paper)} runs of the paper's three strategies take "
                       f"{100 * share:.0f} % of the runs' compute time, so about "
                       f'{share * s["wall_s"]:.0f} s of wall time on this pool (the issue\'s '
                       f'target: 360 runs in under 10 minutes on 2 cores).')
        return out
    if sweeps:
        total = sum(s['wall_s'] for s in sweeps)
        return [f'The sweep ran in {len(sweeps)} invocations (resumed) taking {total:.1f} s of '
                f'wall time in all; no single invocation ran it from the start.']
    return ['No sweep timing recorded.']


def ros_lines(folder):
    """Return the ROS check section lines of a folder (empty without one)."""
    from viscover_ros.experiments.ros_check import COMPARISON, comparison_lines

    path = Path(folder) / f'{COMPARISON}.json'
    if not path.is_file():
        return []
    doc = json.loads(path.read_text())
    return ([f'{len(doc["seeds"])} runs ({doc["scene"]}, {doc["robots"]} robots, '
             f'{doc["strategy"]}, seeds {doc["seeds"]}) went through the ROS 2 graph (every '
             f'node its own process, private ROS_DOMAIN_ID, sim_rate {doc["sim_rate"]:g}) and '
             f'are compared with the headless runs of the same seeds:', '']
            + comparison_lines(doc['metrics'])
            + ['', 'The graph is not expected to reproduce the headless runs exactly: the same '
               "seed gives the same start poses and noise streams, but the robots' requests "
               'interleave by wall-clock timing rather than by simulated arrival time, so the '
               'decisions part ways early and the runs diverge; what should agree is the '
               'scale of the metrics.'])


def table_i_lines(plan, rows, offset=None):
    """Return lines of Table I with its noise: the deviation and the mean coverage, mean and
    standard error over the seeds, and (given an offset folder's (plan, rows)) the same cells
    with the voxel lattice shifted by half a voxel."""
    n = table_i_robots(plan)
    names = [o for o in ('coordinated', 'uncoordinated', 'random', 'random_heading')
             if o in strategy_names(plan)]
    v = plan['variants'][0]
    by = groups(rows)
    oby = groups(offset[1]) if offset is not None else {}
    ov = offset[0]['variants'][0] if offset is not None else None
    head = '| scene | strategy | deviation | mean coverage | s.e. of the mean coverage |'
    rule = '|---|---|---|---|---|'
    if offset is not None:
        head += ' deviation, lattice shifted by half a voxel | change |'
        rule += '---|---|'
    lines = [head, rule]
    changes = []
    for sc in plan['scenes']:
        for st in names:
            dev = mean_se(cell_values(by, sc['name'], n, st, v, 'coverage_deviation'))
            cov = mean_se(cell_values(by, sc['name'], n, st, v, 'mean_coverage'))
            row = (f'| {sc["name"]} | {st} | {fmt(dev[1], 4)} ± {fmt(dev[2], 4)} | '
                   f'{fmt(cov[1], 4)} ± {fmt(cov[2], 4)} | {fmt(cov[2], 4)} |')
            if offset is not None:
                odev = mean_se(ok_values(oby.get((sc['name'], n, st, ov), []),
                                         'coverage_deviation'))
                change = (odev[1] - dev[1]) / dev[1] if dev[1] else math.nan
                if st == 'coordinated' and math.isfinite(change):
                    changes.append(abs(change))
                row += f' {fmt(odev[1], 4)} ± {fmt(odev[2], 4)} | {pct(change)} % |'
            lines.append(row)
    lines += ['', 'A deviation comparable to the standard error of the mean coverage, and one '
              'that moves when the lattice moves by half a voxel, is sampling noise, not a '
              'property of the strategy.']
    if changes:
        lines.append(f"Shifting the lattice changes coordinated's deviation by "
                     f'{100 * min(changes):.0f} to {100 * max(changes):.0f} % across the '
                     f'scenes.')
    return lines


def battery_lines(plan, rows):
    """Return lines on how the batteries were spent and how well the robots were localised."""
    lines = ['| strategy | robots | battery left per robot [m], mean (max) | stopped by '
             'max_steps | energy on turning | localisation error, mean (max) [m] | heading '
             'error max [rad] | moves not converged | bumps per run |',
             '|---|---|---|---|---|---|---|---|---|']
    te = plan_param(plan, 'turn_energy')
    for st in strategy_names(plan):
        rs = [r for r in rows if r['strategy'] == st and r['status'] == R.STATUS_OK]
        if not rs:
            continue
        robots = sum(r['robots'] for r in rs)
        left = [r['battery_left_m'] / r['robots'] for r in rs]
        turning = sum(te * r['turning_rad'] for r in rs) / max(sum(r['energy_m'] for r in rs),
                                                                1e-12)
        lines.append(f'| {st} | {robots} | {fmt(np.mean(left))} ({fmt(max(left))}) | '
                     f'{sum(r["robots_max_steps"] for r in rs)} | {pct0(turning)} | '
                     f'{fmt(np.mean([r["localisation_error_mean_m"] for r in rs]))} '
                     f'({fmt(max(r["localisation_error_max_m"] for r in rs))}) | '
                     f'{fmt(max(r["heading_error_max_rad"] for r in rs))} | '
                     f'{sum(r["unconverged"] for r in rs)} | '
                     f'{fmt(np.mean([r["bumps"] for r in rs]))} |')
    lines += ['', 'Battery left: what a robot had when no goal it could afford was left (a '
              'robot whose battery ran out during its last move has 0). Localisation error: '
              'the distance between the true pose and the estimate at the end of each move.']
    return lines


def robustness_lines(plan, rows):
    """Return lines on failed runs, bumps per robot, wedged robots and stuck detections per
    strategy (bumps an engine does not count are unknown, not 0)."""
    lines = ['| strategy | runs | failed | bumps per robot (mean) | most bumps of a robot | runs '
             'with a wedged robot | stuck detections | runs with one |',
             '|---|---|---|---|---|---|---|---|']
    for st in strategy_names(plan):
        rs = [r for r in rows if r['strategy'] == st]
        ok = [r for r in rs if r['status'] == R.STATUS_OK]
        per_robot = [r['bumps'] / r['robots'] for r in ok if r['bumps'] is not None]
        most = [r['bumps_max'] for r in ok if r.get('bumps_max') is not None]
        known = [r for r in ok if r.get('robots_wedged') is not None]
        wedged = (f'{sum(1 for r in known if r["robots_wedged"])} of {len(known)}' if known
                  else 'unknown')
        lines.append(f'| {st} | {len(rs)} | {len(rs) - len(ok)} | '
                     f'{fmt(mean_se(per_robot)[1])} | {max(most) if most else "unknown"} | '
                     f'{wedged} | {sum(r["stuck"] or 0 for r in ok)} | '
                     f'{sum(1 for r in ok if r["stuck"])} |')
    lines += ['', f'A robot is wedged when it bumps at least {WEDGED_MIN_BUMPS} times, on more '
              f'than {100 * WEDGED_BUMP_SHARE:.0f} % of its moves (core.metrics.wedged; why '
              'these: docs/measurements/2026-12-20-bumps-per-robot.md). "unknown": the runs do '
              "not say (an engine that does not count a robot's bumps, or results written "
              'before they were counted).']
    return lines


def decision_scale(folder, strategy='coordinated'):
    """Return (median reward, median move cost [m], decisions) over the kept runs' decisions.csv
    of ``strategy`` in a results folder, or None without any."""
    import csv

    from viscover_ros.experiments.runner import RUNS_DIR

    rewards, costs = [], []
    runs = Path(folder) / RUNS_DIR
    if not runs.is_dir():
        return None
    for run in sorted(r for r in runs.iterdir() if not r.name.startswith('.')):  # no .tmp
        path = run / 'decisions.csv'
        metrics = run / 'metrics.json'
        if not path.is_file() or not metrics.is_file():
            continue
        if json.loads(metrics.read_text())['strategy'] != strategy:
            continue
        with open(path, newline='') as f:
            for row in csv.DictReader(f):
                rewards.append(float(row['reward']))
                costs.append(float(row['move_cost']))
    if not rewards:
        return None
    return float(np.median(rewards)), float(np.median(costs)), len(rewards)
