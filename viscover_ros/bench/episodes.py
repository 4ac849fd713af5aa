"""Headless episodes: one per scene, the paper grid, and the baseline's estimated times."""

import time

from viscover_ros.bench.config import (
    Figure,
    median_time,
    PAPER_GRID_REPETITIONS,
    PAPER_GRID_ROBOTS,
    PAPER_GRID_STRATEGIES,
    TARGET_PAPER_GRID_S,
)


def bench_episode(scene, params, cfg):
    """Return the wall time and tallies of a headless episode (2 robots, coordinated)."""
    from viscover_ros.sim.episode import run_episode

    q = dict(params, robots=2, strategy='coordinated', seed=cfg.seed)
    result = None

    def run():
        nonlocal result
        result = run_episode(scene, q)

    t, runs = median_time(run, cfg.repeat, cfg.timing_budget * 2)
    decisions = result.decisions
    return {'seconds': t, 'runs': runs, 'decisions': len(decisions),
            'candidates': int(sum(row[-1] for row in decisions)),
            'observations': len(result.observations)}


def episode_baseline_estimate(ep, local_plain, integ_plain, integ_fast):
    """Return the estimated wall time [s] of the same episode on the baseline."""
    per_cand = local_plain['seconds_per_candidate']
    per_obs = integ_plain['us_per_observation'] * 1e-6
    per_dec = local_plain['setup_ms'] * 1e-3
    return (ep['seconds'] + ep['candidates'] * per_cand + ep['decisions'] * per_dec
            + ep['observations'] * per_obs)


def bench_paper_grid(scenes, params, cfg, records, log, robots=PAPER_GRID_ROBOTS,
                     repetitions=PAPER_GRID_REPETITIONS):
    """Return (figure, record) of the paper grid: scenes x robots x strategies x repetitions."""
    from viscover_ros.sim.episode import run_episode

    total = 0.0
    est = 0.0
    per_scene = {}
    episodes = 0
    for name, scene in scenes:
        rec = records.get(name)
        t_scene = 0.0
        for n in robots:
            for strategy in PAPER_GRID_STRATEGIES:
                for seed in range(repetitions):
                    q = dict(params, robots=n, strategy=strategy, seed=seed)
                    t = time.perf_counter()
                    result = run_episode(scene, q)
                    dt = time.perf_counter() - t
                    t_scene += dt
                    episodes += 1
                    if rec is not None:
                        cands = sum(row[-1] for row in result.decisions)
                        if strategy in ('random', 'random_heading'):
                            cands = len(result.decisions)
                        est += episode_baseline_estimate(
                            {'seconds': dt, 'candidates': cands,
                             'decisions': len(result.decisions),
                             'observations': len(result.observations)},
                            rec['decision']['local']['baseline'],
                            rec['integration']['baseline'], rec['integration']['fast'])
        per_scene[name] = t_scene
        total += t_scene
        log(f'[paper grid] {name}: {t_scene:.1f} s')
    figure = Figure('paper_grid', f'paper grid ({len(scenes)} scenes x {len(robots)} robot '
                    f'counts x 3 strategies x {repetitions})', 's', total, est,
                    est / total if total else float('nan'), '<= 600 s',
                    total <= TARGET_PAPER_GRID_S,
                    f'{episodes} headless episodes, robots {list(robots)}; baseline estimated '
                    f"from each episode's candidates and observations")
    return figure, {'seconds': total, 'per_scene': per_scene, 'episodes': episodes,
                    'baseline_estimate_s': est, 'robots': list(robots)}
