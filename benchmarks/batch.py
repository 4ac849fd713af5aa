#!/usr/bin/env python3
"""When does one whole-map reward field per map version beat each robot's own window?

K robots' requests wait on the same fused map (a team whose requests arrive together). They are
answered by CoverageController.next_goals three ways, side by side on identical controllers:

    windows  each request's reward field computed for its own local window (whole_map=False:
             what answering them one at a time does)
    whole    one whole-map field, cropped for each request; in coordinated_plus updated around
             the reservations between consecutive robots (whole_map=True)
    policy   as the controller chooses per request from the estimated costs and the number of
             requests still waiting (whole_map=None, the default)

Each timed batch follows one new fusion per robot (a new map version, as after a round of
observations). All three give the same goals (checked). Milliseconds per batch, medians.

    .venv/bin/python benchmarks/batch.py [--scene piazza --scene synthetic:1e6] [--robots 1 16]
"""

import argparse
from pathlib import Path
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from viscover_ros.bench import load_scene, observation_poses
from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController, GoalRequest
from viscover_ros.core.visibility import Camera, PointVisibility

MODES = (('windows', False), ('whole', True), ('policy', None))


def measure(scene, strategy, k, rounds, seed=0):
    """Return {mode: median ms per batch of k requests} and whether the goals agreed."""
    params = dict(P.resolve(), strategy=strategy, robots=k, seed=seed,
                  move_cost='path' if strategy == 'coordinated_plus' else 'straight')
    rng = np.random.default_rng(seed)
    poses = observation_poses(scene, k * (rounds + 1), rng)
    vis = PointVisibility(scene.points, Camera.from_params(params))
    views = [scene.points[vis.visible(p)] for p in poses]
    ctrls = {name: CoverageController.from_params(scene, params) for name, _ in MODES}
    times = {name: [] for name, _ in MODES}
    agree = True
    for rnd in range(rounds + 1):
        base = rnd * k
        reqs = [GoalRequest(r, poses[base + r], float(rnd)) for r in range(k)]
        answers = {}
        for name, whole in MODES:
            ctrl = ctrls[name]
            for r in range(k):
                ctrl.observe(r, poses[base + r], views[base + r], float(rnd))
            t = time.perf_counter()
            answers[name] = ctrl.next_goals(reqs, whole_map=whole)
            if rnd:  # the first round builds the mask spectra: not timed
                times[name].append(1e3 * (time.perf_counter() - t))
        cells = {name: [None if d is None else (d.cell, d.heading) for d in ans]
                 for name, ans in answers.items()}
        agree &= cells['windows'] == cells['whole'] == cells['policy']
    return {name: statistics.median(v) for name, v in times.items()}, agree


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--scene', action='append', help='as viscover bench --scene (default: '
                    'piazza and synthetic:1e6)')
    ap.add_argument('--robots', type=int, nargs='+', default=[1, 2, 4, 8, 16, 64])
    ap.add_argument('--rounds', type=int, default=3, help='timed batches per figure')
    args = ap.parse_args(argv)
    params = P.resolve()
    print(f'{"scene":<24} {"strategy":<17} {"K":>3} {"windows ms":>11} {"whole ms":>9} '
          f'{"policy ms":>10} {"same goals":>10}')
    for spec in args.scene or ['piazza', 'synthetic:1e6']:
        name, scene = load_scene(spec, params)
        for strategy in ('coordinated', 'coordinated_plus'):
            for k in args.robots:
                ms, agree = measure(scene, strategy, k, args.rounds)
                print(f'{name:<24} {strategy:<17} {k:>3} {ms["windows"]:11.1f} '
                      f'{ms["whole"]:9.1f} {ms["policy"]:10.1f} {str(agree):>10}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
