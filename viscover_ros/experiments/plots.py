"""The figures of a results folder (matplotlib; each written as PNG and SVG in RESULTS/figures).

- fig4_voxels_per_metre: the paper's Fig. 4, voxels observed per metre, bars (mean) with
  standard-error whiskers, grouped by scene and team size, one colour per strategy; the same
  per metre of battery (fig4_voxels_per_energy) and at a spent battery (fig4_voxels_observed);
- fig4_measures: Fig. 4 under every measure (experiments.measures), one panel each: rows the
  counts (observed, full, above the terrain), columns per metre driven, at a spent battery and
  per metre of battery;
- coverage_curves: voxels observed against team distance travelled, mean with a band of one
  standard error, per strategy (a run that has stopped keeps its final count);
- gain_<strategy>: the relative difference to the coordinated strategy with its Welch 95 %
  interval, per scene and team size, one panel per measure (laid out as fig4_measures);
- trajectories/NAME: the top-down figure of each kept run (figures.run_figure), and
  fig6_SCENE: coordinated beside random over the first moves, as the paper's Figs. 5 and 6;
- alpha_voxels_per_metre: voxels per metre against alpha (an experiment with a sweep on alpha).
"""

import csv
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from viscover_ros.core import params as P
from viscover_ros.experiments import results as R
from viscover_ros.experiments.measures import MEASURES
from viscover_ros.experiments.stats import mean_se, welch
from viscover_ros.experiments.summary import column_labels, groups, ok_values, plan_rows

FIGURES_DIR = 'figures'
BASELINE = 'coordinated'
FIG6_MOVES = 5  # moves per robot drawn in the Fig. 6 comparison (the paper shows five)
CURVE_POINTS = 200
DPI = 120


def _colours(names):
    cmap = plt.get_cmap('tab10')
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def _save(fig, path):
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path.with_suffix('.png'), dpi=DPI)
    fig.savefig(path.with_suffix('.svg'))
    plt.close(fig)
    return [path.with_suffix('.png'), path.with_suffix('.svg')]


FIG4_METRICS = (('voxels_per_metre', 'voxels observed per metre', 'fig4_voxels_per_metre'),
                ('voxels_per_energy', 'voxels observed per metre of battery (driving and '
                 'turning)', 'fig4_voxels_per_energy'),
                ('voxels_observed', 'voxels observed at a spent battery',
                 'fig4_voxels_observed'))
GRID = 3  # fig4_measures and gain_<strategy>: MEASURES as 3 counts x 3 ways, in their order


def fig4(plan, rows, out, metric='voxels_per_metre'):
    """Write Fig. 4 (voxels observed per metre, or another metric of FIG4_METRICS); return the
    files."""
    _, what, name = next(m for m in FIG4_METRICS if m[0] == metric)
    cols = column_labels(plan)
    colours = _colours([c[2] for c in cols])
    by = groups(rows)
    scenes = [s['name'] for s in plan['scenes']]
    robots = plan['robots']
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.8), squeeze=False)
    width = 0.8 / len(cols)
    for ax, scene in zip(axes[0], scenes):
        for k, (st, v, label) in enumerate(cols):
            stats_ = [mean_se(ok_values(by.get((scene, n, st, v), []), metric))
                      for n in robots]
            means = [s[1] for s in stats_]
            errs = [0.0 if s[2] != s[2] else s[2] for s in stats_]
            x = np.arange(len(robots)) - 0.4 + width * (k + 0.5)
            ax.bar(x, means, width, yerr=errs, capsize=2.5, color=colours[label], label=label,
                   error_kw={'elinewidth': 0.9})
        ax.set_xticks(np.arange(len(robots)), [str(n) for n in robots])
        ax.set_xlabel('robots')
        ax.set_title(scene)
        ax.grid(axis='y', alpha=0.3)
    axes[0][0].set_ylabel(what)
    axes[0][-1].legend(fontsize=8)
    fig.suptitle(f'{what[0].upper() + what[1:]} (mean, whiskers: standard error, '
                 f'{len(plan["seeds"])} seeds)', fontsize=10)
    fig.tight_layout()
    return _save(fig, out / name)


def read_curves(out):
    """Return {run key: (K, 2) array of (team distance [m], voxels observed)}."""
    curves = {}
    with open(Path(out) / R.CURVES_FILE, newline='') as f:
        for row in csv.DictReader(f):
            key = (row['scene'], int(row['robots']), row['strategy'], row['variant'],
                   int(row['seed']), row['params_hash'])
            curves.setdefault(key, []).append((float(row['team_distance_m']),
                                               float(row['voxels_observed'])))
    return {k: np.asarray(v) for k, v in curves.items()}


def step_at(curve, grid):
    """Return the voxels observed (len(grid),) at each team distance of grid (a step function:
    the count after the last observation at or below that distance; the final count after)."""
    order = np.argsort(curve[:, 0], kind='stable')
    d, v = curve[order, 0], np.maximum.accumulate(curve[order, 1])
    idx = np.searchsorted(d, grid, side='right') - 1
    return np.where(idx >= 0, v[np.clip(idx, 0, None)], 0.0)


def coverage_curves(plan, rows, out):
    """Write the coverage curves (observed voxels against team distance); return the files."""
    curves = read_curves(out.parent)  # out: RESULTS/figures
    cols = column_labels(plan)
    colours = _colours([c[2] for c in cols])
    by = groups(rows)
    scenes = [s['name'] for s in plan['scenes']]
    robots = plan['robots']
    fig, axes = plt.subplots(len(scenes), len(robots), figsize=(3.3 * len(robots),
                                                                2.8 * len(scenes)),
                             squeeze=False)
    for i, scene in enumerate(scenes):
        for j, n in enumerate(robots):
            ax = axes[i][j]
            for st, v, label in cols:
                runs = [r for r in by.get((scene, n, st, v), []) if r['status'] == R.STATUS_OK]
                cs = [curves[R.row_key(r)] for r in runs if R.row_key(r) in curves]
                if not cs:
                    continue
                top = max(c[:, 0].max() for c in cs)
                grid = np.linspace(0.0, top, CURVE_POINTS)
                ys = np.array([step_at(c, grid) for c in cs])
                mean = ys.mean(axis=0)
                se = ys.std(axis=0, ddof=1) / np.sqrt(len(ys)) if len(ys) > 1 else 0 * mean
                ax.plot(grid, mean, color=colours[label], lw=1.2, label=label)
                ax.fill_between(grid, mean - se, mean + se, color=colours[label], alpha=0.25,
                                lw=0)
            ax.set_title(f'{scene}, {n} robot{"s" if n > 1 else ""}', fontsize=9)
            ax.grid(alpha=0.3)
            if i == len(scenes) - 1:
                ax.set_xlabel('team distance travelled [m]')
            if j == 0:
                ax.set_ylabel('voxels observed')
    axes[0][0].legend(fontsize=7)
    fig.suptitle('Coverage against distance (mean, band: ± 1 standard error)', fontsize=10)
    fig.tight_layout()
    return _save(fig, out / 'coverage_curves')


def _measure_axes(title, n_cells):
    """Return (figure, axes in the order of MEASURES) of a GRID x GRID panel figure whose panels
    show ``n_cells`` (scene, robots) cells each."""
    fig, axes = plt.subplots(GRID, GRID, squeeze=False,
                             figsize=(5.0 * GRID, max(3.3, 1.2 + 0.22 * n_cells) * GRID))
    fig.suptitle(title, fontsize=10)
    return fig, [ax for row in axes for ax in row]


def fig4_measures(plan, rows, out):
    """Write Fig. 4 under every measure, one panel each (bars: mean, whiskers: standard error,
    grouped by scene and team size); return the files."""
    cols = column_labels(plan)
    colours = _colours([c[2] for c in cols])
    by = groups(rows)
    cells = [(s['name'], n) for s in plan['scenes'] for n in plan['robots']]
    fig, axes = _measure_axes(f'Fig. 4 under every measure (mean, whiskers: standard error, '
                              f'{len(plan["seeds"])} seeds)', len(cells))
    width = 0.8 / len(cols)
    for ax, m in zip(axes, MEASURES):
        for k, (st, v, label) in enumerate(cols):
            stats_ = [mean_se(ok_values(by.get((sc, n, st, v), []), m.key)) for sc, n in cells]
            x = np.arange(len(cells)) - 0.4 + width * (k + 0.5)
            ax.bar(x, [s[1] for s in stats_], width, color=colours[label], label=label,
                   yerr=[0.0 if s[2] != s[2] else s[2] for s in stats_], capsize=2,
                   error_kw={'elinewidth': 0.8})
        ax.set_xticks(np.arange(len(cells)), [f'{sc}, {n}' for sc, n in cells], fontsize=7)
        ax.set_title(m.what, fontsize=9)
        ax.grid(axis='y', alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.supxlabel('scene, robots', fontsize=9)
    fig.tight_layout()
    return _save(fig, out / 'fig4_measures')


def gain_figure(plan, rows, out, strategy, baseline=BASELINE):
    """Write the relative difference of ``strategy`` to ``baseline`` with its Welch 95 %
    interval, per scene and team size, one panel per measure; return the files."""
    by = groups(rows)
    variant = plan['variants'][0]
    cells = [(s['name'], n) for s in plan['scenes'] for n in plan['robots']]
    y = np.arange(len(cells))[::-1]
    fig, axes = _measure_axes(f'{strategy} - {baseline}, relative to {baseline} (Welch 95 % '
                              f'interval)', len(cells))
    for ax, m in zip(axes, MEASURES):
        tests = [welch(ok_values(by.get((sc, n, strategy, variant), []), m.key),
                       ok_values(by.get((sc, n, baseline, variant), []), m.key))
                 for sc, n in cells]
        d = 100 * np.array([c.relative for c in tests])
        lo = 100 * np.array([c.relative_lo if c.relative_lo == c.relative_lo else c.relative
                             for c in tests])
        hi = 100 * np.array([c.relative_hi if c.relative_hi == c.relative_hi else c.relative
                             for c in tests])
        ax.errorbar(d, y, xerr=[np.nan_to_num(d - lo), np.nan_to_num(hi - d)], fmt='o', ms=4,
                    capsize=3, color='tab:blue')
        ax.axvline(0.0, color='k', lw=0.8)
        ax.set_yticks(y, [f'{sc}, {n}' for sc, n in cells], fontsize=7)
        ax.set_title(m.what, fontsize=9)
        ax.set_xlabel('relative difference [%]', fontsize=8)
        ax.grid(axis='x', alpha=0.3)
    fig.tight_layout()
    return _save(fig, out / f'gain_{strategy}')


def _read_rows(path):
    with open(path, newline='') as f:
        return list(csv.DictReader(f))


def first_moves(run_dir, moves):
    """Return (observations rows, {robot: (K, 2) path}) of a run folder up to ``moves`` moves."""
    from viscover_ros.runs.files import read_observations

    obs = [o for o in read_observations(Path(run_dir) / 'observations.csv') if o[1] <= moves]
    paths = {}
    for row in _read_rows(Path(run_dir) / 'trajectory.csv'):
        if int(row['step']) <= moves:
            paths.setdefault(int(row['robot']), []).append((float(row['x']), float(row['y'])))
    return obs, {r: np.asarray(p) for r, p in paths.items()}


def trajectory_figures(plan, out):
    """Write the figure of every kept run and the Fig. 6 comparisons; return the files."""
    import json

    from viscover_ros.experiments.figures import draw_run, run_figure
    from viscover_ros.experiments.runner import RUNS_DIR
    from viscover_ros.scene.model import Scene

    files = []
    runs_dir = out.parent / RUNS_DIR
    bundles = {s['name']: s['bundle'] for s in plan['scenes']}
    kept = {}
    (out / 'trajectories').mkdir(parents=True, exist_ok=True)
    if runs_dir.is_dir():
        # hidden entries are viscover's temporaries (util.atomic), never runs
        for run_dir in sorted(p for p in runs_dir.iterdir()
                              if p.is_dir() and not p.name.startswith('.')):
            metrics_path = run_dir / 'metrics.json'
            if not metrics_path.is_file():
                continue
            metrics = json.loads(metrics_path.read_text())
            scene = next((s for s in bundles if run_dir.name.startswith(s + '_')), None)
            if scene is None:
                continue
            png = run_figure(bundles[scene], run_dir, metrics,
                             out / 'trajectories' / f'{run_dir.name}.png')
            if png is not None:
                files += [png, png.with_suffix('.svg')]
            kept[(scene, metrics['strategy'], metrics['robots'], metrics['seed'],
                  run_dir.name)] = (run_dir, metrics)
    for s in plan['scenes']:
        pick = {}
        for (scene, _, _, _, name), value in sorted(kept.items()):
            label = name[len(scene) + 1:].rsplit('_r', 1)[0]
            if scene == s['name'] and label in ('coordinated', 'random'):
                pick.setdefault(label, value)
        if len(pick) < 2:
            continue
        scene = Scene.load(bundles[s['name']])
        fig, axes = plt.subplots(1, 2, figsize=(14, 6.2))
        for ax, label in zip(axes, ('coordinated', 'random')):
            run_dir, metrics = pick[label]
            params = {**P.defaults(), **{k: v for k, v in metrics['params'].items()
                                         if k in P.BY_NAME}}
            obs, paths = first_moves(run_dir, FIG6_MOVES)
            draw_run(ax, scene, params, obs, paths,
                     f'{label}, {metrics["robots"]} robots, seed {metrics["seed"]}: first '
                     f'{FIG6_MOVES} moves of each robot')
        fig.tight_layout()
        files += _save(fig, out / f'fig6_{s["name"]}_coordinated_vs_random')
    return files


def alpha_figure(plan, rows, out):
    """Write voxels per metre and voxels observed against alpha, per scene and team size, and
    voxels per metre averaged over them (each divided by its best); return the files."""
    by = groups(rows)
    alphas = [float(a) for a in plan['sweep']['alpha']]
    if len(plan['sweep']) != 1:
        return []
    fig, (ax, ax1, ax2) = plt.subplots(1, 3, figsize=(16, 4.4))
    norm_lines = []
    for s in plan['scenes']:
        for n in plan['robots']:
            for st in plan['strategies']:
                cell = [by.get((s['name'], n, st['name'], v), []) for v in plan['variants']]
                vpm = [mean_se(ok_values(c, 'voxels_per_metre')) for c in cell]
                obs = [mean_se(ok_values(c, 'voxels_observed')) for c in cell]
                m = np.array([x[1] for x in vpm])
                e = np.array([0.0 if x[2] != x[2] else x[2] for x in vpm])
                label = f'{s["name"]}, {n} robot{"s" if n > 1 else ""}'
                if len(plan['strategies']) > 1:
                    label += f', {st["name"]}'
                line = ax.errorbar(alphas, m, yerr=e, marker='o', ms=3, capsize=2, lw=1.0,
                                   label=label)
                colour = line[0].get_color()
                ax1.errorbar(alphas, [x[1] for x in obs],
                             yerr=[0.0 if x[2] != x[2] else x[2] for x in obs], marker='o',
                             ms=3, capsize=2, lw=1.0, color=colour, label=label)
                if np.isfinite(m).any():
                    k = int(np.nanargmax(m))
                    ax.plot(alphas[k], m[k], '*', ms=11, color=colour)
                    norm_lines.append(m / np.nanmax(m))
    for a in (ax, ax1):
        a.set_xscale('symlog', linthresh=0.1)  # alpha = 0 is in the sweep
        a.set_xlabel('alpha (metres of travel an all-new view is worth)')
        a.grid(alpha=0.3, which='both')
        a.axvline(15.0, color='tab:gray', ls='--', lw=0.8)
    ax.set_ylabel('voxels observed per metre')
    ax.set_title('voxels per metre, mean ± s.e. (star: best alpha)', fontsize=9)
    ax1.set_ylabel('voxels observed (team)')
    ax1.set_title('voxels observed within the battery, mean ± s.e.', fontsize=9)
    ax1.legend(fontsize=7)
    if norm_lines:
        avg = np.nanmean(np.array(norm_lines), axis=0)
        ax2.plot(alphas, avg, 'o-', color='k')
        k = int(np.nanargmax(avg))
        ax2.plot(alphas[k], avg[k], '*', ms=14, color='tab:red',
                 label=f'best on average: alpha = {alphas[k]:g}')
        ax2.axvline(15.0, color='tab:gray', ls='--', lw=0.8, label='the paper: alpha = 15')
        ax2.set_xscale('symlog', linthresh=0.1)
        ax2.set_xlabel('alpha')
        ax2.set_ylabel('voxels per metre / best of its scene and team')
        ax2.set_title('averaged over scenes and team sizes', fontsize=9)
        ax2.grid(alpha=0.3, which='both')
        ax2.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out / 'alpha_voxels_per_metre')


def write_figures(results):
    """Write every figure of a results folder; return the list of files written."""
    results = Path(results)
    plan, rows, _ = plan_rows(results)
    out = results / FIGURES_DIR
    files = []
    if 'alpha' in plan.get('sweep', {}):
        files += alpha_figure(plan, rows, out)
    if len(plan['variants']) == 1:
        files += fig4(plan, rows, out)
        if any(r.get('voxels_per_energy') is not None for r in rows):
            files += fig4(plan, rows, out, 'voxels_per_energy')
        files += fig4(plan, rows, out, 'voxels_observed')
        files += fig4_measures(plan, rows, out)
        names = [s['name'] for s in plan['strategies']]
        if BASELINE in names:
            for name in names:
                if name != BASELINE and name not in ('uncoordinated', 'random',
                                                     'random_heading'):
                    files += gain_figure(plan, rows, out, name)
        files += trajectory_figures(plan, out)
    if (results / R.CURVES_FILE).is_file():
        files += coverage_curves(plan, rows, out)
    return files
