#!/usr/bin/env python3
"""Where a headless episode's time goes: one episode under cProfile, summed into its parts.

Each line is the cumulative time of the functions named (the episode; its decisions, of which
the reward fields and their transforms; the motion, of which the particle filter; the
observations), in seconds and as a share of the episode. It imports only what every commit
since 2026-12-13 has, so the same command profiles an older checkout given on PYTHONPATH.

    PYTHONPATH=. .venv/bin/python benchmarks/episode_profile.py [--scene maps/piazza]
        [--robots 4] [--strategy coordinated] [--seed 0] [--out episode.prof]
"""

import argparse
import cProfile
from pathlib import Path
import pstats

from viscover_ros.core import params as P
from viscover_ros.scene.model import Scene
from viscover_ros.sim.episode import run_episode

ROOT = Path(__file__).resolve().parents[1]
# (label, file the function is in or None for a C function, function names)
PARTS = (
    ('episode', 'sim/episode.py', ('run_episode',)),
    ('decisions (CoverageController._answer)', 'core/controller.py', ('_answer',)),
    ('  reward fields (RewardEngine.fields)', 'core/reward.py', ('fields',)),
    ('    forward transform (pocketfft r2c)', None, ('pypocketfft.r2c',)),
    ('    inverse transform (pocketfft c2c, c2r)', None, ('pypocketfft.c2c', 'pypocketfft.c2r')),
    ('    products over layers (einsum)', None, ('c_einsum',)),
    ('motion (Body.follow)', 'sim/motion.py', ('follow',)),
    ('  particle filter (Localiser.update)', 'sim/localisation.py', ('update',)),
    ('    laser correction (ParticleFilter.correct)', 'sim/localisation.py', ('correct',)),
    ('    simulated laser (Rangefinder.scan)', 'sim/localisation.py', ('scan',)),
    ('observations (Episode.observe)', 'sim/episode.py', ('observe',)),
    ('  camera visibility (PointVisibility.visible)', 'core/visibility.py', ('visible',)),
    ('  coverage curve (CoverageMap.mean_coverage)', 'core/fusion.py', ('mean_coverage',)),
)


def parts(stats):
    """Return [(label, seconds)] of PARTS from a pstats.Stats."""
    out = []
    for label, path, names in PARTS:
        total = 0.0
        for (filename, _, func), (_, _, _, cumulative, _) in stats.stats.items():
            if path is None:
                hit = any(n in func for n in names)
            else:
                hit = filename.endswith(path) and func in names
                # visibility.py has a Camera.visible too, called inside PointVisibility.visible
                if hit and path == 'core/visibility.py':
                    hit = cumulative == max(c for (f, _, fn), (_, _, _, c, _)
                                            in stats.stats.items()
                                            if f.endswith(path) and fn in names)
            if hit:
                total += cumulative
        out.append((label, total))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scene', default=str(ROOT / 'maps' / 'piazza'))
    ap.add_argument('--robots', type=int, default=4)
    ap.add_argument('--strategy', default='coordinated')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', default=None, help='also write the raw profile here')
    args = ap.parse_args()
    scene = Scene.load(args.scene)
    params = P.resolve(overrides={'robots': args.robots, 'strategy': args.strategy,
                                  'seed': args.seed})
    prof = cProfile.Profile()
    prof.runcall(run_episode, scene, params)
    if args.out:
        prof.dump_stats(args.out)
    rows = parts(pstats.Stats(prof))
    episode = rows[0][1]
    for label, seconds in rows:
        print(f'{label:48s} {seconds:7.2f} s {100 * seconds / episode:5.0f} %')


if __name__ == '__main__':
    main()
