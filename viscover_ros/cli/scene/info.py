"""``viscover scene info``: print a bundle's figures (and how the other scene verbs show them)."""

from viscover_ros.scene.lookup import resolve_scene

HELP = "print a bundle's figures"
DESCRIPTION = 'Print points, voxels, extent, free cells, metres per unit.'


def add_arguments(parser):
    parser.add_argument('name', help='bundle folder, or a name under maps/')


def print_info(info):
    """Print a bundle's figures (Scene.info(): {name: value}), one a line, names aligned."""
    width = max(len(k) for k in info)
    for k, v in info.items():
        print(f'  {k:<{width}}  {v}')


def main(args):
    from viscover_ros.scene.model import Scene

    folder = resolve_scene(args.name)
    scene = Scene.load(folder)
    print(folder)
    print_info(scene.info())
    return 0
