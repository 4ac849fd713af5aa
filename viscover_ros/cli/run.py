"""``viscover run``: one headless multi-robot episode and its run folder."""

import time

from viscover_ros.cli import options
from viscover_ros.scene.lookup import resolve_scene

HELP = 'run one headless episode'
DESCRIPTION = ('Run one headless multi-robot episode and write its run folder (metrics.json, '
               'observations.csv, trajectory.csv, ...).')


def parents():
    return [options.team(),
            options.declared(options.Output('--out', 'run', 'run folder to write',
                                            required=True)),
            options.parameter_files()]


def main(args):
    from viscover_ros.runs.files import summary_lines, write_run
    from viscover_ros.scene.built import as_built
    from viscover_ros.scene.model import Scene
    from viscover_ros.sim.episode import run_episode

    params = options.effective_params(args)
    folder = resolve_scene(params['scene'])
    scene = Scene.load(folder)
    # the bundle's voxel size and build settings are what the run uses, and what it records
    params = as_built(scene, params, options.command_line_names(args), folder)
    t = time.perf_counter()
    result = run_episode(scene, params)
    wall = time.perf_counter() - t
    result.metrics['scene'] = str(folder)
    write_run(args.out, result, force=args.force)
    for line in summary_lines(result.metrics):
        print(line)
    peers = ', peers.csv' if result.peers_held is not None else ''
    print(f'wrote {args.out}/metrics.json, observations.csv, trajectory.csv, '
          f'coverage_curve.csv, decisions.csv{peers} ({wall:.2f} s)')
    return 0
