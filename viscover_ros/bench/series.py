"""The synthetic scale series: how each cost grows with the scene, and its plot."""

from pathlib import Path
import time

import numpy as np

from viscover_ros.bench.config import (
    Config,
    SYNTH_LAYERS,
    TARGET_MAP_MS_1E6,
    TARGET_MAP_MS_1E7,
    TARGET_MEMORY_MB,
    TARGET_MEMORY_MB_1E7,
)
from viscover_ros.bench.decisions import bench_decision
from viscover_ros.bench.integration import bench_integration
from viscover_ros.bench.memory import memory_probe
from viscover_ros.bench.scenes import observation_poses, scale_scene
from viscover_ros.util import outputs


def bench_series(params, cfg, base, log):
    """Return one record per synthetic size: how each cost grows with the scene."""
    rows = []
    scfg = Config(repeat=max(2, min(cfg.repeat, 3)), observations=min(cfg.observations, 10),
                  local_sample=min(cfg.local_sample, 30), map_sample=min(cfg.map_sample, 30),
                  baseline_budget=0.0, timing_budget=cfg.timing_budget, seed=cfg.seed)
    for entry in cfg.series:
        n_points, n_voxels = entry[:2]
        layers = entry[2] if len(entry) > 2 else SYNTH_LAYERS
        t = time.perf_counter()
        scene = scale_scene(n_points, n_voxels, cfg.seed, layers=layers)
        build = time.perf_counter() - t
        rng = np.random.default_rng(cfg.seed)
        from viscover_ros.core.visibility import Camera, PointVisibility

        poses = observation_poses(scene, scfg.observations, rng)
        t = time.perf_counter()
        vis = PointVisibility(scene.points, Camera.from_params(params))
        views = [(pose, scene.points[vis.visible(pose)]) for pose in poses]
        visibility = time.perf_counter() - t
        fast_i, plain_i, agree_i, _, _ = bench_integration(scene, params, views, scfg, base)
        row = {'points': n_points, 'voxels': scene.grid.n_voxels, 'dims': list(scene.grid.dims),
               'free_cells': int(scene.occupancy.free.sum()), 'build_s': build,
               'visibility_s_per_obs': visibility / len(views),
               'integration_fast_pts_per_s': fast_i['points_per_s'],
               'integration_baseline_pts_per_s': plain_i['points_per_s'],
               'integration_fast_us_per_obs': fast_i['us_per_observation'],
               'integration_baseline_us_per_obs': plain_i['us_per_observation'],
               'points_per_observation': fast_i['points'] / len(views),
               'maps_agree': agree_i['agree']}
        for kind in ('local', 'map'):
            fast, plain, agree, _ = bench_decision(scene, params, kind, views, scfg, base, rng)
            row.update({f'{kind}_fast_ms': fast['ms'], f'{kind}_baseline_ms': plain['ms'],
                        f'{kind}_candidates': fast['candidates'],
                        f'{kind}_fast_cand_per_s': fast['candidates_per_s'],
                        f'{kind}_baseline_cand_per_s': plain['candidates_per_s'],
                        f'{kind}_agree': agree['rewards_agree'] and agree['goal_agrees'],
                        f'{kind}_cold_ms': fast['cold_ms'], f'{kind}_full_ms': fast['full_ms']})
        mem = {m: memory_probe(m, n_points, n_voxels, scfg.observations, cfg.seed,
                               layers)['peak_mb'] for m in ('fast', 'plain')}
        row.update(memory_fast_mb=mem['fast'], memory_baseline_mb=mem['plain'])
        if row['voxels'] >= 9_000_000:  # the city district of issue 9
            row['targets'] = {f'map <= {TARGET_MAP_MS_1E7:.0f} ms':
                              row['map_fast_ms'] <= TARGET_MAP_MS_1E7,
                              f'memory <= {TARGET_MEMORY_MB_1E7:.0f} MB':
                              mem['fast'] <= TARGET_MEMORY_MB_1E7}
        rows.append(row)
        log(f'[series {n_points:.0e} pts, {row["voxels"]:.1e} vox] integration '
            f'{row["integration_fast_pts_per_s"] / 1e6:.1f} Mpts/s (baseline '
            f'{row["integration_baseline_pts_per_s"] / 1e6:.2f}), local '
            f'{row["local_fast_ms"]:.1f} ms (baseline {row["local_baseline_ms"]:.0f}), map '
            f'{row["map_fast_ms"]:.1f} ms (field recomputed {row["map_full_ms"]:.0f} ms, first '
            f'{row["map_cold_ms"]:.0f} ms; baseline {row["map_baseline_ms"] / 1e3:.0f} s), '
            f'memory {mem["fast"]:.0f} MB (baseline {mem["plain"]:.0f})'
            + (''.join(f'; {k}: {"met" if v else "NOT met"}' for k, v in row['targets'].items())
               if 'targets' in row else ''))
    return rows


def plot_series(rows, out):
    """Write the log-log growth plot of the series as PNG and SVG; return the two paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    vox = [r['voxels'] for r in rows]
    pts = [r['points'] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    for key, label, style in (('map_fast_ms', 'whole map, fast', 'o-'),
                              ('map_baseline_ms', 'whole map, baseline (extrapolated)', 'o--'),
                              ('local_fast_ms', 'local grid 21x21, fast', 's-'),
                              ('local_baseline_ms', 'local grid 21x21, baseline', 's--')):
        ax.loglog(vox, [r[key] for r in rows], style, label=label)
    ax.axhline(TARGET_MAP_MS_1E6, color='grey', lw=0.8, ls=':')
    ax.set(xlabel='voxels', ylabel='ms per decision', title='one next-goal decision')
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.loglog(pts, [r['integration_fast_us_per_obs'] for r in rows], 'o-', label='fast')
    ax.loglog(pts, [r['integration_baseline_us_per_obs'] for r in rows], 'o--',
              label='baseline')
    for r in rows:
        ax.annotate(f'{r["points_per_observation"]:.0f} pts', (r['points'],
                    r['integration_fast_us_per_obs']), fontsize=7, textcoords='offset points',
                    xytext=(4, -10))
    ax.set(xlabel='scene points (= voxels)', ylabel='us per observation',
           title='integration (eq. 8 + 9)')
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.loglog(vox, [r['memory_fast_mb'] for r in rows], 'o-', label='fast')
    ax.loglog(vox, [r['memory_baseline_mb'] for r in rows], 'o--', label='baseline')
    ax.axhline(TARGET_MEMORY_MB, color='grey', lw=0.8, ls=':')
    ax.set(xlabel='voxels (= points)', ylabel='peak resident MB', title='memory')
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    png = out.with_suffix('.png')
    svg = out.with_suffix('.svg')
    mark = outputs.file_mark('bench-plot')  # a later bench may replace these files
    fig.savefig(png, dpi=120, metadata={'Software': mark})
    fig.savefig(svg, metadata={'Creator': mark})
    plt.close(fig)
    return png, svg
