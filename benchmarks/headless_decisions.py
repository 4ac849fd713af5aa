#!/usr/bin/env python3
"""A headless episode with the previous paths and with today's, side by side in one process.

The same episode (scene, robots, strategy, seed: the paper's defaults otherwise) is run
alternately with viscover_ros.bench.previous.previous_paths (the whole inverse FFT of every
reward field, every repeated request computed again, exp and log per particle and beam) and
without, --repeat times each, so that both see the same load. Printed per path: the episode's
wall time and CPU time (the process's: less moved by other work on the machine than the wall
clock), the wall time inside the reward fields (RewardEngine.fields) and inside the laser
correction (ParticleFilter.correct), medians in seconds, and whether the two episodes' rows and
metrics are identical (they must be: each shortcut is exact).

    .venv/bin/python benchmarks/headless_decisions.py [--scene maps/piazza] [--robots 4]
        [--strategy coordinated] [--seed 0] [--repeat 3]
"""

import argparse
import contextlib
from pathlib import Path
import statistics
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from viscover_ros.bench.previous import previous_paths
from viscover_ros.core import params as P
from viscover_ros.core.reward import RewardEngine
from viscover_ros.scene.model import Scene
from viscover_ros.sim.episode import run_episode
from viscover_ros.sim.localisation import ParticleFilter

ROOT = Path(__file__).resolve().parents[1]


class Timed:
    """Wraps a method of a class with a wall-clock accumulator [s] while in a ``with`` block."""

    def __init__(self, cls, name):
        self.cls, self.name, self.seconds = cls, name, 0.0

    def __enter__(self):
        inner = self.original = getattr(self.cls, self.name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        setattr(self.cls, self.name, timed)
        return self

    def __exit__(self, *exc):
        setattr(self.cls, self.name, self.original)


def rows(result):
    """Return what the run folder holds of an episode, to compare two episodes by."""
    return (result.metrics, result.observations, result.trajectory, result.curve,
            result.decisions, result.moves)


def once(scene, params, previous):
    """Return ((wall, cpu, fields, laser) [s], rows) of one episode, previous paths or today's."""
    # the previous paths first, so that the timers wrap what runs
    with (previous_paths() if previous else contextlib.nullcontext()), \
            Timed(RewardEngine, 'fields') as f, Timed(ParticleFilter, 'correct') as c:
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_episode(scene, params)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return (wall, cpu, f.seconds, c.seconds), rows(result)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scene', default=str(ROOT / 'maps' / 'piazza'))
    ap.add_argument('--robots', type=int, default=4)
    ap.add_argument('--strategy', default='coordinated')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args()
    scene = Scene.load(args.scene)
    params = P.resolve(overrides={'robots': args.robots, 'strategy': args.strategy,
                                  'seed': args.seed})
    times = {True: [], False: []}
    outputs = {}
    once(scene, params, False)  # warm-up: imports, mask spectra, plans
    for _ in range(args.repeat):
        for previous in (True, False):
            t, out = once(scene, params, previous)
            times[previous].append(t)
            outputs[previous] = out
    identical = repr(outputs[True]) == repr(outputs[False])
    print(f'{Path(args.scene).name}, {args.robots} robots, {args.strategy}, seed {args.seed}: '
          f'medians of {args.repeat} episodes [s]')
    print(f'{"path":10s} {"episode":>8s} {"cpu":>8s} {"fields":>8s} {"laser":>8s}')
    for previous, name in ((True, 'previous'), (False, 'today')):
        med = [statistics.median(t[k] for t in times[previous]) for k in range(4)]
        print(f'{name:10s} ' + ' '.join(f'{m:8.2f}' for m in med))
    print(f'identical rows and metrics: {"yes" if identical else "NO"}')
    return 0 if identical else 1


if __name__ == '__main__':
    sys.exit(main())
