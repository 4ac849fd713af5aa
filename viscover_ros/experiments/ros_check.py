"""The ROS check of a sweep: repeat K of its runs through the real ROS 2 graph and compare.

The runs are chosen deterministically from the experiment file's ``ros`` block (default: the
first scene, 2 robots, coordinated): its first K seeds. Each goes through launcher.Launcher
with its own ROS_DOMAIN_ID and the run's effective parameters, only ``sim_rate`` raised so that
a run takes seconds. The headless run of the same key (from runs.csv, else run here) is the
reference. They are not expected to agree exactly: in the graph the robots' requests
interleave by wall-clock timing, not by simulated arrival time, so with odometry noise on the
two engines take different decisions from the first tie on; the comparison reports the mean
absolute and relative differences per metric.

Writes OUT/ros_runs.csv (runs.csv's columns; the key is the headless run's), OUT/ros/NAME (the
run folders and launcher logs), OUT/ros_comparison.csv, .md and .json.
"""

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import time

from viscover_ros.experiments import results as R
from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

ROS_RUNS_FILE = 'ros_runs.csv'
COMPARISON_COLUMNS = ('metric', 'runs', 'headless_mean', 'ros_mean', 'mean_abs_diff',
                      'mean_rel_diff', 'max_rel_diff')  # ros_comparison.csv
ROS_DIR = 'ros'
COMPARISON = 'ros_comparison'
COMPARE_METRICS = ('voxels_observed', 'voxels_full', 'distance_m', 'voxels_per_metre',
                   'mean_coverage', 'coverage_deviation', 'rotations', 'moves', 'observations')
RUN_TIMEOUT = 600.0  # [s] wall clock: a graph run longer than this is stopped
MAX_DOMAIN = 232  # highest ROS_DOMAIN_ID Fast DDS maps to ports by default


@dataclass
class RosReport:
    """Outcome of a ROS check: ok when every chosen run went through; lines to print."""

    ok: bool
    lines: list = field(default_factory=list)
    comparison: list = field(default_factory=list)


def choose_runs(exp, runs, k):
    """Return the K runs of the ROS check (the ros block's cell, its first K seeds)."""
    cfg = exp.ros
    variant = exp.variants()[0][0]
    cell = sorted((r for r in runs if r.scene == cfg['scene'] and r.robots == cfg['robots']
                   and r.strategy == cfg['strategy'] and r.variant == variant),
                  key=lambda r: r.seed)
    if not 1 <= k <= len(cell):
        raise ViscoverError(f'--runs {k}: the ROS check repeats 1 to {len(cell)} runs '
                            f'({cfg["scene"]}, {cfg["robots"]} robots, {cfg["strategy"]})')
    return cell[:k]


def _metric_row(run, metrics, status, wall, error=''):
    row = dict(zip(R.KEY_COLUMNS, run.key))
    row.update({c: (metrics or {}).get(c) for c in R.METRIC_COLUMNS})
    row.update(status=status, wall_s=wall, error=error)
    return row


def compare(headless, ros):
    """Return the comparison rows: per metric, means and mean absolute / relative differences.

    headless, ros: {seed: row} (only the seeds present in both count).
    """
    seeds = sorted(set(headless) & set(ros))
    out = []
    for m in COMPARE_METRICS:
        pairs = [(headless[s][m], ros[s][m]) for s in seeds
                 if headless[s][m] is not None and ros[s][m] is not None]
        if not pairs:
            continue
        h = [a for a, _ in pairs]
        r = [b for _, b in pairs]
        absd = [abs(b - a) for a, b in pairs]
        rel = [abs(b - a) / abs(a) for a, b in pairs if a != 0]
        out.append({'metric': m, 'runs': len(pairs), 'headless_mean': sum(h) / len(h),
                    'ros_mean': sum(r) / len(r), 'mean_abs_diff': sum(absd) / len(absd),
                    'mean_rel_diff': sum(rel) / len(rel) if rel else math.nan,
                    'max_rel_diff': max(rel) if rel else math.nan})
    return out


def run_ros_check(experiment_file, out, k, domain_id=None, progress=True, log=print,
                  force=False):
    """Run K runs of the sweep through the ROS 2 graph; write the comparison; return a report."""
    from viscover_ros.experiments.runner import prepare, run_task
    from viscover_ros.launch.launcher import Launcher

    exp, scenes, runs, _ = prepare(experiment_file, out, log, force)
    out = Path(out)
    chosen = choose_runs(exp, runs, k)
    rate = float(exp.ros['sim_rate'])
    ros_file = R.AppendFile(out / ROS_RUNS_FILE, R.RUN_COLUMNS)
    done = {R.row_key(r): r for r in ros_file.recover() if r['status'] == R.STATUS_OK}
    headless_rows = {}
    if (out / R.RUNS_FILE).exists():
        headless_rows = {R.row_key(r): r for r in R.read_rows(out / R.RUNS_FILE)
                         if r['status'] == R.STATUS_OK}
    base = domain_id if domain_id is not None else 100 + os.getpid() % 100
    headless, ros, failed = {}, {}, []
    for i, run in enumerate(chosen):
        ref = headless_rows.get(run.key)
        if ref is None:  # the headless sweep has not run it (yet): run it here
            ref = run_task({'key': dict(zip(R.KEY_COLUMNS, run.key)), 'params': run.params,
                            'scene_dir': str(scenes[run.scene][0])})['row']
        headless[run.seed] = ref
        if run.key in done:
            ros[run.seed] = done[run.key]
            continue
        run_dir = out / ROS_DIR / run.name
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        logfile = out / ROS_DIR / f'{run.name}.launch.log'
        domain = (base - 1 + i) % MAX_DOMAIN + 1
        log(f'[ros {i + 1}/{len(chosen)}] {run.name}: ROS_DOMAIN_ID {domain}, sim_rate {rate:g}')
        t = time.perf_counter()
        with open(logfile, 'w') as f:
            launcher = Launcher(scenes[run.scene][0], {**run.params, 'sim_rate': rate},
                                run_dir, domain, duration=RUN_TIMEOUT,
                                echo=lambda text: print(text, file=f, flush=True),
                                force=True)  # OUT/ros is ours (a results folder)
            result = launcher.run()
        wall = time.perf_counter() - t
        ok = result.status == 0 and bool(result.metrics) and not result.timed_out
        error = '' if ok else (result.message
                               or ('timed out' if result.timed_out else 'no metrics'))
        row = _metric_row(run, result.metrics, R.STATUS_OK if ok else R.STATUS_ERROR, wall,
                          error)
        ros_file.append([row])
        log(f'  {"done" if ok else "FAILED: " + row["error"]} in {wall:.1f} s '
            f'(log {logfile})')
        if ok:
            ros[run.seed] = row
        else:
            failed.append(run.name)
    comparison = compare(headless, ros)
    write_comparison(out, comparison, exp, rate, sorted(ros))
    lines = [f'ROS check: {len(ros)} of {len(chosen)} runs through the graph '
             f'({exp.ros["scene"]}, {exp.ros["robots"]} robots, {exp.ros["strategy"]}, seeds '
             f'{[r.seed for r in chosen]}, sim_rate {rate:g})']
    lines += comparison_lines(comparison)
    if failed:
        lines.append(f'failed: {", ".join(failed)} (see {out / ROS_DIR})')
    lines.append(f'written: {out / ROS_RUNS_FILE}, {out / (COMPARISON + ".md")}')
    return RosReport(not failed, lines, comparison)


def comparison_lines(comparison):
    """Return the comparison as Markdown table lines."""
    lines = ['| metric | runs | headless mean | ROS mean | mean abs. difference | mean rel. '
             'difference | max rel. difference |', '|---|---|---|---|---|---|---|']
    for c in comparison:
        lines.append(f'| {c["metric"]} | {c["runs"]} | {c["headless_mean"]:.4g} | '
                     f'{c["ros_mean"]:.4g} | {c["mean_abs_diff"]:.4g} | '
                     f'{100 * c["mean_rel_diff"]:.1f} % | {100 * c["max_rel_diff"]:.1f} % |')
    return lines


def write_comparison(out, comparison, exp, rate, seeds):
    """Write ros_comparison.csv, .md and .json."""
    out = Path(out)
    cols = COMPARISON_COLUMNS
    text = ','.join(cols) + '\n' + ''.join(
        ','.join(R.format_value(c[k]) for k in cols) + '\n' for c in comparison)
    atomic.write_text(out / f'{COMPARISON}.csv', text)
    doc = {'scene': exp.ros['scene'], 'robots': exp.ros['robots'],
           'strategy': exp.ros['strategy'], 'sim_rate': rate, 'seeds': seeds,
           'metrics': comparison}
    atomic.write_json(out / f'{COMPARISON}.json', doc)
    md = [f'# Headless vs ROS 2 graph: {exp.ros["scene"]}, {exp.ros["robots"]} robots, '
          f'{exp.ros["strategy"]}, seeds {seeds}, sim_rate {rate:g}', '']
    md += comparison_lines(comparison)
    md += ['', "The same seeds give the same start poses and noise streams; the robots' "
           'requests interleave by wall-clock timing in the graph, so the runs diverge.']
    atomic.write_text(out / f'{COMPARISON}.md', '\n'.join(md) + '\n')
