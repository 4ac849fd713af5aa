"""How far the amcl-like estimate is from the truth, against the filter's own spread.

    python benchmarks/localisation.py [--seeds 7 8 9] [--max-travel 250]

For each bundled scene (the piazza, and Trafalgar and Dubrovnik built from ../shared/data/bal
as config/experiments/paper.yaml builds them) and each odometry error model (the default,
Stage's with the alphas as variances; Stage's with the alphas as standard deviations; the
previous model, executed-motion noise with standard deviations), one robot of the `random`
strategy drives a battery of --max-travel metres per seed. At every localisation update (each
control step) the benchmark notes the position and heading error of the estimate and the
particles' spread about it, and prints, per scene and model: the error's median, 95th
percentile and maximum, the spread's median, and the share of updates whose error is within
2 and 3 times the spread (for a filter whose spread is honest, a 2D position error is within
2 sigma about 86 % of the time and within 3 sigma about 99 %).
"""

import argparse
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from viscover_ros.core import params as P
from viscover_ros.core.costs import wrap
from viscover_ros.scene.bal import read_bal
from viscover_ros.scene.model import build_scene, Scene
from viscover_ros.sim import localisation
from viscover_ros.sim.episode import run_episode

ROOT = Path(__file__).resolve().parents[1]
BAL = ROOT.parent / 'shared' / 'data' / 'bal'
MODELS = {
    'stage, variance (default)': {},
    'stage, sd': {'odom_alpha_reading': 'sd'},
    'executed, sd (before)': {'odom_error_model': 'executed', 'odom_alpha_reading': 'sd'},
}


def scenes():
    """Yield (name, Scene) of the bundled scenes that are available."""
    yield 'piazza', Scene.load(ROOT / 'maps' / 'piazza')
    for name, problem in (('trafalgar', 'trafalgar/problem-21-11315-pre.txt.bz2'),
                          ('dubrovnik', 'dubrovnik/problem-16-22106-pre.txt.bz2')):
        path = BAL / problem
        if path.is_file():
            yield name, build_scene(read_bal(path), P.resolve())


def record_updates():
    """Wrap Localiser.update so that every update appends (error xy [m], error yaw [rad],
    spread xy [m], spread yaw [rad]) to the returned list."""
    rows = []
    update = localisation.Localiser.update

    def recording(self, odometry, true_pose):
        update(self, odometry, true_pose)
        if self.filter is not None:
            e = self.estimate - np.asarray(true_pose)
            s = self.filter.spread()
            rows.append((float(np.hypot(e[0], e[1])), abs(float(wrap(e[2]))),
                         float(np.hypot(s[0], s[1])), float(s[2])))

    localisation.Localiser.update = recording
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, nargs='+', default=[7, 8, 9])
    ap.add_argument('--max-travel', type=float, default=250.0)
    args = ap.parse_args(argv)
    rows = record_updates()
    print('| scene | model | updates | position error median / p95 / max [m] | spread median '
          '[m] | within 2 / 3 spreads | heading error median / p95 [rad] | heading within '
          '2 / 3 spreads |')
    print('|---|---|---|---|---|---|---|---|')
    for name, scene in scenes():
        for label, over in MODELS.items():
            rows.clear()
            for seed in args.seeds:
                run_episode(scene, P.resolve(overrides={
                    'robots': 1, 'seed': seed, 'strategy': 'random',
                    'max_travel': args.max_travel, **over}))
            a = np.array(rows)
            err, yaw, sxy, syaw = a.T
            print(f'| {name} | {label} | {len(a)} | {np.median(err):.2f} / '
                  f'{np.percentile(err, 95):.2f} / {err.max():.2f} | {np.median(sxy):.2f} | '
                  f'{np.mean(err <= 2 * sxy):.0%} / {np.mean(err <= 3 * sxy):.0%} | '
                  f'{np.median(yaw):.2f} / {np.percentile(yaw, 95):.2f} | '
                  f'{np.mean(yaw <= 2 * syaw):.0%} / {np.mean(yaw <= 3 * syaw):.0%} |',
                  flush=True)


if __name__ == '__main__':
    main()
