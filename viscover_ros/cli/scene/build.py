"""``viscover scene build``: a bundle from a reconstruction (BAL, PLY/PCD, COLMAP)."""

import argparse
import time

from viscover_ros.cli import options
from viscover_ros.cli.scene.info import print_info
from viscover_ros.util.errors import ViscoverError

HELP = 'build a bundle from BAL, PLY/PCD or COLMAP points3D.txt'
DESCRIPTION = ('Read a reconstruction, align it to the metric z-up map frame, remove outliers, '
               'voxelise, derive the occupancy grid, write the bundle.')


def parents():
    # the input before --out: a usage error names the missing arguments in this order
    return [options.OWN,
            options.declared(options.Output('--out', 'scene',
                                            'bundle folder to write (e.g. maps/NAME)',
                                            required=True)),
            options.scale(), options.parameter_files()]


def add_arguments(parser):
    parser.add_argument('input', help='BAL .txt/.txt.bz2, .ply, .pcd or COLMAP points3D.txt')
    options.add_param_flag(parser, '--voxel-size')
    parser.add_argument('--up',
                        help='up axis x,y,z in the input frame (default: from the cameras)')


def _up_axis(text):
    """Return the --up axis [x, y, z] (not all zero), or None when not given."""
    if not text:
        return None
    try:
        up = [options.number()(v) for v in text.split(',')]
        assert len(up) == 3 and any(up)
    except (argparse.ArgumentTypeError, AssertionError):
        raise ViscoverError(f'--up {text[:60]!r}: expected three finite numbers x,y,z, '
                            f'not all zero') from None
    return up


def main(args):
    from viscover_ros.scene.model import build_scene
    from viscover_ros.scene.readers import read_reconstruction

    up = _up_axis(args.up)
    params = options.effective_params(args)
    t = time.perf_counter()
    recon = read_reconstruction(args.input)
    if recon.cameras is None and (up is None or args.metres_per_unit is None):
        print(f'{args.input}: no cameras: assuming up = {up or "+z"} and '
              f'{args.metres_per_unit or 1.0} m per unit (pass --up and --metres-per-unit)')
    scene = build_scene(recon, params, args.metres_per_unit, up)
    scene.save(args.out, force=args.force)
    print(f'wrote {args.out} in {time.perf_counter() - t:.1f} s')
    print_info(scene.info())
    return 0
