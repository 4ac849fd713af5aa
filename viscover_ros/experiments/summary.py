"""summary.csv and summary.md of a results folder: mean and standard error per group.

A group is (scene, robots, strategy, variant): the 10 repetitions (seeds) of one cell of the
paper's Fig. 4. Only rows of the folder's current plan (experiment.json) count; failed runs are
counted, not averaged. Neither file depends on the order of runs.csv's rows (which a resumed
sweep appends in another order): the rows are taken in the order of their keys, and the means
and standard errors are order-free sums (experiments.stats.mean_se). summary.md holds Fig. 4 as
a table (voxels observed per metre, mean ± s.e.), the paper's Table I (average coverage
deviation from LimCov = 0.5, 2 robots), and the mean coverage, rotations and failures.
"""

from pathlib import Path

from viscover_ros.experiments import results as R
from viscover_ros.experiments.plan import load_plan
from viscover_ros.experiments.stats import mean_se
from viscover_ros.util import atomic

SUMMARY_METRICS = ('voxels_per_metre', 'full_voxels_per_metre', 'voxels_observed',
                   'voxels_full', 'distance_m', 'mean_coverage', 'coverage_deviation',
                   'rotations', 'rotations_in_place', 'rotation_rad', 'moves', 'overlap',
                   'bumps', 'stuck', 'wall_s', 'turning_rad', 'energy_m', 'voxels_per_energy',
                   'voxels_above_terrain', 'terrain_voxels_per_energy', 'battery_left_m',
                   'localisation_error_mean_m',
                   # issue 20: every count of experiments.measures, and the wedged robots
                   'full_voxels_per_energy', 'terrain_voxels_per_metre', 'bumps_max',
                   'robots_wedged')
GROUP_COLUMNS = ('scene', 'robots', 'strategy', 'variant')
SUMMARY_COLUMNS = GROUP_COLUMNS + ('n', 'errors') + tuple(
    f'{m}_{s}' for m in SUMMARY_METRICS for s in ('mean', 'se'))
TABLE_I_ROBOTS = 2  # the paper's Table I is for two robots
# The paper's Table I (average occupancy deviation from LimCov = 0.5, 2 robots), for reference;
# only Trafalgar Square is a scene of both (from a different, larger reconstruction).
PAPER_TABLE_I = {'Piazza Bra': {'random': 0.00015, 'uncoordinated': 0.00977,
                                'coordinated': 0.01351},
                 'Trafalgar Square': {'random': 0.0206, 'uncoordinated': 0.00244,
                                      'coordinated': 0.01163},
                 'Piazza San Marco': {'random': 0.0544, 'uncoordinated': 0.02842,
                                      'coordinated': 0.02651}}
SUMMARY_CSV = 'summary.csv'
SUMMARY_MD = 'summary.md'


def plan_rows(out, plan=None):
    """Return (plan, rows of runs.csv that belong to the plan, count of other rows)."""
    plan = plan or load_plan(out)
    keys = {tuple(k) for k in plan['keys']}
    rows = R.read_rows(Path(out) / R.RUNS_FILE)
    mine = sorted((r for r in rows if R.row_key(r) in keys), key=_sort_key)
    return plan, mine, len(rows) - len(mine)


def _sort_key(row):
    """Return a run's key as a sortable tuple (its columns as text: a key is unique anyway)."""
    return tuple(str(v) for v in R.row_key(row))


def group_order(plan):
    """Return the groups of a plan in its order: scenes, robots, strategies, variants."""
    return [(s['name'], n, st['name'], v) for s in plan['scenes'] for n in plan['robots']
            for st in plan['strategies'] for v in plan['variants']]


def groups(rows):
    """Return {(scene, robots, strategy, variant): [rows]}."""
    out = {}
    for r in rows:
        out.setdefault(tuple(r[c] for c in GROUP_COLUMNS), []).append(r)
    return out


def ok_values(rows, metric):
    """Return the metric's values over the ok rows (None values dropped)."""
    return [r[metric] for r in rows if r['status'] == R.STATUS_OK and r[metric] is not None]


def summarise(plan, rows):
    """Return the summary rows (dicts of SUMMARY_COLUMNS), one per group of the plan."""
    by = groups(rows)
    out = []
    for g in group_order(plan):
        rs = by.get(g, [])
        row = dict(zip(GROUP_COLUMNS, g))
        row['n'] = sum(1 for r in rs if r['status'] == R.STATUS_OK)
        row['errors'] = sum(1 for r in rs if r['status'] != R.STATUS_OK)
        for m in SUMMARY_METRICS:
            _, mean, se = mean_se(ok_values(rs, m))
            row[f'{m}_mean'], row[f'{m}_se'] = mean, se
        out.append(row)
    return out


def _pm(mean, se, digits=2):
    if mean != mean:  # NaN
        return 'n/a'
    if se != se:
        return f'{mean:.{digits}f}'
    return f'{mean:.{digits}f} ± {se:.{digits}f}'


def column_labels(plan):
    """Return [(strategy, variant, label)] of the table columns."""
    strategies = [s['name'] for s in plan['strategies']]
    variants = plan['variants']
    out = []
    for st in strategies:
        for v in variants:
            if len(variants) == 1:
                label = st
            elif len(strategies) == 1:
                label = v
            else:
                label = f'{st} {v}'
            out.append((st, v, label))
    return out


def metric_table(plan, summary, metric, digits=2, robots=None):
    """Return Markdown lines: rows (scene, robots), columns the strategies (and variants)."""
    cols = column_labels(plan)
    by = {tuple(r[c] for c in GROUP_COLUMNS): r for r in summary}
    lines = ['| scene | robots | ' + ' | '.join(c[2] for c in cols) + ' |',
             '|---|---|' + '---|' * len(cols)]
    for s in plan['scenes']:
        for n in plan['robots'] if robots is None else [robots]:
            cells = []
            for st, v, _ in cols:
                r = by.get((s['name'], n, st, v))
                cells.append('n/a' if r is None else _pm(r[f'{metric}_mean'],
                                                         r[f'{metric}_se'], digits))
            lines.append(f'| {s["name"]} | {n} | ' + ' | '.join(cells) + ' |')
    return lines


def table_i_robots(plan):
    """Return the team size of Table I (2, or the nearest the plan has)."""
    return min(plan['robots'], key=lambda n: (abs(n - TABLE_I_ROBOTS), n))


def write_summary(out):
    """Write summary.csv and summary.md of a results folder; return their paths."""
    out = Path(out)
    plan, rows, stale = plan_rows(out)
    summary = summarise(plan, rows)
    atomic.write_text(out / SUMMARY_CSV, ','.join(SUMMARY_COLUMNS) + '\n'
                      + R.lines_text(SUMMARY_COLUMNS, summary))
    n_ok = sum(1 for r in rows if r['status'] == R.STATUS_OK)
    errors = [r for r in rows if r['status'] != R.STATUS_OK]
    n_planned = len(plan['keys'])
    lines = [f'# {plan["name"]}: summary', '',
             f'{n_ok} runs ok, {len(errors)} failed, {n_planned - n_ok - len(errors)} not run '
             f'(of {n_planned}); mean ± standard error over the seeds {plan["seeds"]}.'
             + (f' {stale} rows of runs.csv belong to another plan and are ignored.'
                if stale else ''), '',
             "## Voxels observed per metre (the paper's Fig. 4)", '']
    lines += metric_table(plan, summary, 'voxels_per_metre')
    lines += ['', '## Voxels observed per metre of battery (driving and turning)', '']
    lines += metric_table(plan, summary, 'voxels_per_energy')
    t1 = table_i_robots(plan)
    lines += ['', f"## Average coverage deviation from LimCov = 0.5, {t1} robots (the paper's "
              f'Table I)', '']
    lines += metric_table(plan, summary, 'coverage_deviation', 4, robots=t1)
    lines += ['', "The paper's Table I, for reference (its scenes; only Trafalgar Square is "
              'shared, from a larger reconstruction):', '',
              '| map | random | uncoordinated | coordinated |', '|---|---|---|---|']
    for name, v in PAPER_TABLE_I.items():
        lines.append(f'| {name} | {v["random"]} | {v["uncoordinated"]} | {v["coordinated"]} |')
    lines += ['', '## Mean coverage (mean psi over full voxels)', '']
    lines += metric_table(plan, summary, 'mean_coverage', 4)
    lines += ['', '## Rotations (moves that change the principal heading)', '']
    lines += metric_table(plan, summary, 'rotations', 1)
    lines += ['', '## Voxels observed at a spent battery (team, union map)', '']
    lines += metric_table(plan, summary, 'voxels_observed', 0)
    lines += ['', "## Overlap (share of the robots' voxels that another robot saw too)", '']
    lines += metric_table(plan, summary, 'overlap', 3)
    if errors:
        lines += ['', '## Failed runs', '']
        for r in errors:
            lines.append(f'- {r["scene"]} {r["strategy"]} {r["variant"]} robots {r["robots"]} '
                         f'seed {r["seed"]}: {r["error"]}')
    atomic.write_text(out / SUMMARY_MD, '\n'.join(lines) + '\n')
    return out / SUMMARY_CSV, out / SUMMARY_MD
