"""One scene's figures, the whole run, the table and the JSON document."""

from dataclasses import asdict
import json
import math
import os
from pathlib import Path
import platform
import time

import numpy as np

from viscover_ros.bench.config import (
    AGREEMENT_TOL,
    Figure,
    TARGET_INTEGRATION,
    TARGET_LOCAL_SPEEDUP,
    TARGET_MAP_MS_1E6,
    TARGET_MAP_MS_TRAFALGAR,
)
from viscover_ros.bench.decisions import bench_decision
from viscover_ros.bench.episodes import bench_episode, bench_paper_grid, episode_baseline_estimate
from viscover_ros.bench.integration import bench_integration
from viscover_ros.bench.memory import bench_memory
from viscover_ros.bench.scenes import (
    check_scene_spec,
    load_baseline,
    load_scene,
    observation_poses,
)
from viscover_ros.bench.series import bench_series, plot_series
from viscover_ros.util import atomic, outputs


def bench_scene(name, scene, params, cfg, base, log):
    """Return (figures, record) of one scene."""
    rng = np.random.default_rng(cfg.seed)
    from viscover_ros.core.visibility import Camera, PointVisibility

    poses = observation_poses(scene, cfg.observations, rng)
    vis = PointVisibility(scene.points, Camera.from_params(params))
    views = [(pose, scene.points[vis.visible(pose)]) for pose in poses]
    info = {'points': int(len(scene.points)), 'voxels': scene.grid.n_voxels,
            'dims': list(scene.grid.dims), 'free_cells': int(scene.occupancy.free.sum()),
            'source': scene.source}
    log(f'[{name}] {info["points"]} points, {info["voxels"]} voxels {tuple(info["dims"])}, '
        f'{info["free_cells"]} free cells')
    figures = []
    record = {'scene': name, 'info': info}

    fast, plain, agree, _, _ = bench_integration(scene, params, views, cfg, base)
    record['integration'] = {'fast': fast, 'baseline': plain, 'agreement': agree}
    per_obs = fast['points'] / fast['observations']
    ok = fast['points_per_s'] >= TARGET_INTEGRATION
    figures.append(Figure(
        f'integration/{name}', f'integration {name} ({per_obs:.0f} pts/obs)', 'Mpts/s',
        fast['points_per_s'] / 1e6, plain['points_per_s'] / 1e6,
        fast['points_per_s'] / plain['points_per_s'], '>= 5 Mpts/s', ok,
        f'{fast["us_per_observation"]:.0f} us/obs fast, {plain["us_per_observation"]:.0f} us/obs '
        f'baseline; maps agree: {agree["agree"]}'))
    log(f'  integration {fast["points_per_s"] / 1e6:.2f} Mpts/s, baseline '
        f'{plain["points_per_s"] / 1e6:.3f} Mpts/s, maps agree {agree["agree"]}')

    record['decision'] = {}
    for kind in ('local', 'map'):
        fast, plain, agree, note = bench_decision(scene, params, kind, views, cfg, base, rng)
        record['decision'][kind] = {'fast': fast, 'baseline': plain, 'agreement': agree,
                                    'note': note}
        ratio = plain['ms'] / fast['ms']
        if kind == 'local':
            label = f'decision local 21x21x8 {name}'
            target, met = '>= 100x baseline', ratio >= TARGET_LOCAL_SPEEDUP
        else:
            label = f'decision whole map {name}'
            target, met = '', None
            if name == 'trafalgar':
                target, met = '<= 20 ms', fast['ms'] <= TARGET_MAP_MS_TRAFALGAR
            elif scene.grid.n_voxels >= 900_000:
                target, met = '<= 300 ms (1e6 voxels)', fast['ms'] <= TARGET_MAP_MS_1E6
        figures.append(Figure(
            f'decision_{kind}/{name}', f'{label} ({fast["candidates"]} cand.)', 'ms',
            fast['ms'], plain['ms'], ratio, target, met,
            f'{fast["candidates_per_s"]:.3g} cand/s fast (first decision {fast["cold_ms"]:.1f} '
            f'ms), {plain["candidates_per_s"]:.3g} cand/s baseline; {note}; rewards agree: '
            f'{agree["rewards_agree"]} (rel {agree["relative_diff"]:.1e}), goal agrees: '
            f'{agree["goal_agrees"]}'))
        log(f'  decision {kind}: {fast["ms"]:.2f} ms ({fast["candidates"]} cand.), baseline '
            f'{plain["ms"]:.0f} ms{"" if plain["whole"] else " (extrapolated)"}, rewards '
            f'agree {agree["rewards_agree"]} (rel {agree["relative_diff"]:.1e}), goal agrees '
            f'{agree["goal_agrees"]}')

    ep = bench_episode(scene, params, cfg)
    est = episode_baseline_estimate(ep, record['decision']['local']['baseline'],
                                    record['integration']['baseline'],
                                    record['integration']['fast'])
    record['episode'] = {'fast': ep, 'baseline_estimate_s': est}
    figures.append(Figure(
        f'episode/{name}', f'episode {name} (2 robots, coordinated)', 's', ep['seconds'], est,
        est / ep['seconds'], '', None,
        f'{ep["decisions"]} decisions, {ep["observations"]} observations; baseline estimated: '
        f"the same candidates and observations at the baseline's measured rates"))
    log(f'  episode {ep["seconds"]:.3f} s ({ep["decisions"]} decisions), baseline est. '
        f'{est:.1f} s')
    return figures, record


def format_table(figures):
    """Return the table of figures as text."""
    head = ('figure', 'fast', 'baseline', 'ratio', 'target', 'met?')
    rows = []
    for f in figures:
        met = '-' if f.met is None else ('yes' if f.met else 'NO')
        rows.append((f.label, f'{_num(f.fast)} {f.unit}', f'{_num(f.baseline)} {f.unit}',
                     f'{f.ratio:.3g}x', f.target or '-', met))
    widths = [max(len(r[k]) for r in rows + [head]) for k in range(len(head))]
    line = '  '.join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, '  '.join('-' * w for w in widths)]
    out += ['  '.join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return '\n'.join(out)


def _num(x):
    if x == 0 or not math.isfinite(x):
        return f'{x}'
    if abs(x) >= 1e5:
        return f'{x:.3g}'
    digits = max(0, 3 - int(math.floor(math.log10(abs(x)))) - 1)
    return f'{x:.{min(digits, 4)}f}'


def machine_info():
    """Return what the figures were measured on."""
    import scipy

    return {'python': platform.python_version(), 'numpy': np.__version__,
            'scipy': scipy.__version__, 'cpus': os.cpu_count(),
            'affinity': len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity')
            else None, 'machine': platform.machine(), 'system': platform.system()}


def run(scene_specs, params, cfg, json_out=None, series=False, plot=None, paper_grid=False,
        memory=True, log=print, force=False):
    """Run the benchmark; print the table; return the JSON document (dict).

    json_out, plot: output files, replaced only when a previous benchmark wrote them, or with
    ``force`` (util.outputs); both, and every scene, are checked before anything is measured.
    """
    if json_out:
        outputs.check_file(json_out, 'bench', force)
    for path in ([Path(plot).with_suffix('.png'), Path(plot).with_suffix('.svg')]
                 if plot else []):
        outputs.check_file(path, 'bench-plot', force)
    for spec in scene_specs:
        check_scene_spec(spec)
    base = load_baseline()
    figures, records, loaded = [], {}, []
    t_all = time.perf_counter()
    for spec in scene_specs:
        name, scene = load_scene(spec, params)
        loaded.append((name, scene))
        figs, rec = bench_scene(name, scene, params, cfg, base, log)
        figures += figs
        records[name] = rec
    doc = {'written_by': outputs.file_mark('bench'), 'machine': machine_info(),
           'config': asdict(cfg), 'scenes': records}
    if memory:
        figs, rec = bench_memory(cfg, log)
        figures += figs
        doc['memory'] = rec
    if paper_grid:
        paper = [(n, s) for n, s in loaded if not n.startswith('synthetic')]
        fig, rec = bench_paper_grid(paper, params, cfg, records, log)
        figures.append(fig)
        doc['paper_grid'] = rec
    if series:
        rows = bench_series(params, cfg, base, log)
        doc['series'] = rows
        if plot:
            png, svg = plot_series(rows, plot)
            doc['plot'] = [str(png), str(svg)]
            log(f'wrote {png} and {svg}')
    doc['figures'] = [asdict(f) for f in figures]
    doc['agreement'] = {name: {'maps': r['integration']['agreement']['agree'],
                               **{kind: r['decision'][kind]['agreement']['rewards_agree']
                                  and r['decision'][kind]['agreement']['goal_agrees']
                                  for kind in ('local', 'map')}}
                        for name, r in records.items()}
    doc['all_agree'] = all(all(v.values()) for v in doc['agreement'].values())
    doc['wall_s'] = time.perf_counter() - t_all
    log('')
    log(format_table(figures))
    log(f'\nfast and baseline agree on every scene: {doc["all_agree"]} '
        f"(maps; every evaluated candidate's reward within {AGREEMENT_TOL:g} of the largest; "
        f'the chosen goal)')
    if json_out:
        outputs.check_file(json_out, 'bench', force)  # again: it may have appeared meanwhile
        atomic.write_text(json_out, json.dumps(doc, indent=1, default=_json_default))
        log(f'wrote {json_out}')
    return doc


def _json_default(x):
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f'not JSON serialisable: {type(x)}')
