"""The ``viscover`` command: parses its arguments, then calls one function.

Errors a user can fix (bad files, bad parameters) print one line and exit with status 2.
"""

import argparse
import os
from pathlib import Path
import sys
import time

from viscover_ros.core import params as P
from viscover_ros.core.errors import ViscoverError

EXIT_USAGE = 2


def package_root():
    """Return the folder holding config/ and maps/ (the source tree or the installed share)."""
    here = Path(__file__).resolve().parent.parent
    if (here / 'config').is_dir():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('viscover_ros'))
    except (ImportError, LookupError, ValueError):
        return here


def resolve_scene(name):
    """Return the bundle folder for a path or a name under maps/ (cwd first, then the package)."""
    p = Path(name)
    if p.is_dir():
        return p
    for base in (Path.cwd() / 'maps', package_root() / 'maps'):
        if (base / name).is_dir():
            return base / name
    hint = ''
    if Path(name).name == 'piazza':
        hint = ' (make it with: viscover scene synth --out maps/piazza --seed 0)'
    raise ViscoverError(f'{name}: no such scene bundle{hint}')


def effective_params(args, extra=None):
    """Return the run's parameters: schema defaults, --params file, then flags and --set."""
    overrides = dict(P.parse_override(s) for s in (getattr(args, 'set', None) or []))
    for name, value in (extra or {}).items():
        if value is not None:
            overrides[name] = value
    return P.resolve(getattr(args, 'params', None), overrides)


def _add_param_options(p):
    p.add_argument('--params', metavar='FILE',
                   help='parameters file (keyed by node name, then ros__parameters)')
    p.add_argument('--set', action='append', metavar='NAME=VALUE', default=[],
                   help='override one parameter (repeatable); see `viscover params`')


# --------------------------------------------------------------------------- scene commands

def cmd_scene_build(args):
    from viscover_ros.core.scene import build_scene
    from viscover_ros.core.scene_io import read_reconstruction

    up = None
    if args.up:
        try:
            up = [float(v) for v in args.up.split(',')]
            assert len(up) == 3
        except (ValueError, AssertionError):
            raise ViscoverError(f'--up {args.up!r}: expected three numbers x,y,z') from None
    params = effective_params(args, {'voxel_size': args.voxel_size})
    t = time.perf_counter()
    recon = read_reconstruction(args.input)
    if recon.cameras is None and (up is None or args.metres_per_unit is None):
        print(f'{args.input}: no cameras: assuming up = {up or "+z"} and '
              f'{args.metres_per_unit or 1.0} m per unit (pass --up and --metres-per-unit)')
    scene = build_scene(recon, params, args.metres_per_unit, up)
    scene.save(args.out)
    print(f'wrote {args.out} in {time.perf_counter() - t:.1f} s')
    _print_info(scene.info())
    return 0


def _print_info(info):
    width = max(len(k) for k in info)
    for k, v in info.items():
        print(f'  {k:<{width}}  {v}')


def cmd_scene_info(args):
    from viscover_ros.core.scene import Scene

    folder = resolve_scene(args.name)
    scene = Scene.load(folder)
    print(folder)
    _print_info(scene.info())
    return 0


def cmd_scene_synth(args):
    from viscover_ros.core.scene import synth_scene

    params = effective_params(args, {'voxel_size': args.voxel_size})
    scene = synth_scene(args.seed, params)
    scene.save(args.out)
    print(f'wrote {args.out}')
    _print_info(scene.info())
    return 0


def cmd_scene_fetch(args):
    from viscover_ros import fetch
    from viscover_ros.core.scene import build_scene
    from viscover_ros.core.scene_io import read_bal

    url = fetch.problem_url(args.dataset, args.problem, args.base_url)
    cache = Path(args.cache)
    dest = cache / url.rsplit('/', 1)[1]
    if dest.exists():
        print(f'{dest}: already downloaded')
    else:
        print(f'downloading {url}')
        last = [0.0]

        def progress(done, total):
            now = time.monotonic()
            if now - last[0] > 1.0 or (total and done == total):
                last[0] = now
                frac = f' of {total} ({100 * done / total:.0f}%)' if total else ''
                print(f'  {done} bytes{frac}', flush=True)

        fetch.download(url, dest, progress=progress)
    try:
        recon = read_bal(dest)  # a corrupt download is caught here, before anything is written
    except ViscoverError:
        dest.unlink()  # so that the next attempt downloads it again
        raise
    out = Path(args.out or Path('maps') / args.dataset)
    params = effective_params(args, {'voxel_size': args.voxel_size})
    scene = build_scene(recon, params, args.metres_per_unit)
    scene.save(out)
    print(f'wrote {out}')
    _print_info(scene.info())
    return 0


# ----------------------------------------------------------------------------- run, params

def cmd_run(args):
    from viscover_ros.core.episode import run_episode
    from viscover_ros.core.scene import Scene
    from viscover_ros.runio import summary_lines, write_run

    params = effective_params(args, {'robots': args.robots, 'strategy': args.strategy,
                                     'seed': args.seed, 'scene': args.scene})
    folder = resolve_scene(params['scene'])
    scene = Scene.load(folder)
    t = time.perf_counter()
    result = run_episode(scene, params)
    wall = time.perf_counter() - t
    result.metrics['scene'] = str(folder)
    write_run(args.out, result)
    for line in summary_lines(result.metrics):
        print(line)
    print(f'wrote {args.out}/metrics.json, observations.csv, trajectory.csv, '
          f'coverage_curve.csv, decisions.csv ({wall:.2f} s)')
    return 0


def cmd_params(args):
    if args.format == 'yaml':
        sys.stdout.write(P.render_yaml())
    else:
        print(P.markdown_table())
    return 0


def build_parser():
    """Return the argparse parser of ``viscover`` and every subcommand."""
    parser = argparse.ArgumentParser(
        prog='viscover', description='Visual coverage of 3D scenes by a team of ground robots '
        '(SSRR 2013, reproduced and extended).')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    scene = sub.add_parser('scene', help='build, inspect, synthesise or fetch scene bundles',
                           description='Scene bundles: points, voxel grid, cameras, '
                           'occupancy grid (map_server PGM + YAML).')
    ssub = scene.add_subparsers(dest='scene_command', required=True, metavar='SUBCOMMAND')
    b = ssub.add_parser('build', help='build a bundle from BAL, PLY/PCD or COLMAP points3D.txt',
                        description='Read a reconstruction, align it to the metric z-up map '
                        'frame, remove outliers, voxelise, derive the occupancy grid, write '
                        'the bundle.')
    b.add_argument('input', help='BAL .txt/.txt.bz2, .ply, .pcd or COLMAP points3D.txt')
    b.add_argument('--out', required=True, help='bundle folder to write (e.g. maps/NAME)')
    b.add_argument('--metres-per-unit', type=float, help='scale (default: from camera height)')
    b.add_argument('--voxel-size', type=float, help='voxel edge [m] (default: parameters)')
    b.add_argument('--up', help='up axis x,y,z in the input frame (default: from the cameras)')
    _add_param_options(b)
    b.set_defaults(func=cmd_scene_build)

    i = ssub.add_parser('info', help="print a bundle's figures",
                        description='Print points, voxels, extent, free cells, metres per unit.')
    i.add_argument('name', help='bundle folder, or a name under maps/')
    i.set_defaults(func=cmd_scene_info)

    s = ssub.add_parser('synth', help='generate the synthetic piazza (the embedded default)',
                        description='Generate a synthetic city square, deterministic for a '
                        'seed.')
    s.add_argument('--out', required=True, help='bundle folder to write')
    s.add_argument('--seed', type=int, default=0, help='generator seed (default 0)')
    s.add_argument('--voxel-size', type=float, help='voxel edge [m] (default: parameters)')
    _add_param_options(s)
    s.set_defaults(func=cmd_scene_synth)

    from viscover_ros.fetch import BAL_BASE_URL, DEFAULT_PROBLEMS
    f = ssub.add_parser('fetch', help='download a BAL problem, then build its bundle',
                        description='Download a problem from the BAL site (resumable, size '
                        'checked), then build the scene bundle.')
    f.add_argument('dataset', choices=sorted(DEFAULT_PROBLEMS))
    f.add_argument('--problem', help='problem name, e.g. problem-21-11315-pre (default: the '
                   'smallest of the dataset)')
    f.add_argument('--out', help='bundle folder (default maps/DATASET)')
    f.add_argument('--cache', default=os.path.join('maps', 'downloads'),
                   help='where downloads are kept (default maps/downloads)')
    f.add_argument('--base-url', default=BAL_BASE_URL, help=f'default {BAL_BASE_URL}')
    f.add_argument('--metres-per-unit', type=float, help='scale (default: from camera height)')
    f.add_argument('--voxel-size', type=float, help='voxel edge [m] (default: parameters)')
    _add_param_options(f)
    f.set_defaults(func=cmd_scene_fetch)

    r = sub.add_parser('run', help='run one headless episode',
                       description='Run one headless multi-robot episode and write its run '
                       'folder (metrics.json, observations.csv, trajectory.csv, ...).')
    r.add_argument('--scene', help='bundle folder or name (default: parameter scene)')
    r.add_argument('--robots', type=int, help='team size (default: parameter robots)')
    r.add_argument('--strategy', choices=P.STRATEGIES, help='default: parameter strategy')
    r.add_argument('--seed', type=int, help='default: parameter seed')
    r.add_argument('--out', required=True, help='run folder to write')
    _add_param_options(r)
    r.set_defaults(func=cmd_run)

    pp = sub.add_parser('params', help='print every parameter with its default, unit, range',
                        description='Print the parameter schema.')
    pp.add_argument('--format', choices=('markdown', 'yaml'), default='markdown')
    pp.set_defaults(func=cmd_params)
    return parser


def main(argv=None):
    """Run the ``viscover`` command; return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ViscoverError as exc:
        print(f'viscover: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
