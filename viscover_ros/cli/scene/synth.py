"""``viscover scene synth``: the synthetic piazza, deterministic for a seed."""

from viscover_ros.cli import options
from viscover_ros.cli.scene.info import print_info
from viscover_ros.core import params as P

HELP = 'generate the synthetic piazza (the embedded default)'
DESCRIPTION = 'Generate a synthetic city square, deterministic for a seed.'
SEED = P.BY_NAME['seed']  # the generator's seed takes the parameter's range, checked at once


def parents():
    return [options.declared(options.Output('--out', 'scene', 'bundle folder to write',
                                            required=True)),
            options.OWN, options.parameter_files()]


def add_arguments(parser):
    parser.add_argument('--seed', type=options.number(int, SEED.lo, SEED.hi), default=0,
                        help='generator seed (default 0)')
    options.add_param_flag(parser, '--voxel-size')


def main(args):
    from viscover_ros.scene.model import synth_scene

    params = options.effective_params(args)
    scene = synth_scene(args.seed, params)
    scene.save(args.out, force=args.force)
    print(f'wrote {args.out}')
    print_info(scene.info())
    return 0
