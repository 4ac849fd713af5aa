"""``viscover rviz``: the RViz 2 display config of a team of N robots."""

import sys

from viscover_ros.cli import options
from viscover_ros.core import params as P
from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

HELP = 'write the RViz 2 config for a team of N robots'
DESCRIPTION = ('Write the RViz 2 display config (map, scene, voxels, TF, markers, each '
               "robot's pose and plan) for robots 0..N-1.")


def parents():
    return [options.OWN, options.declared(options.Output(
        '--out', 'rviz', 'file to write (default: print it); an existing file is replaced only '
        'if viscover rviz wrote it, or with --force', metavar='FILE'))]


def add_arguments(parser):
    # no --params here: the flags' defaults are the schema's
    options.add_param_flag(parser, '--robots', default=P.BY_NAME['robots'].default)
    options.add_param_flag(parser, '--map-frame', default=P.BY_NAME['map_frame'].default)


def main(args):
    from viscover_ros.launch.rviz import rviz_config

    robots = P.BY_NAME['robots'].check(args.robots)
    frame = P.BY_NAME['map_frame'].check(args.map_frame)
    if not frame.strip():
        raise ViscoverError('--map-frame: the frame id is empty')
    text = rviz_config(robots, frame)
    if args.out:
        atomic.write_text(args.out, text)
        print(f'wrote {args.out}: rviz2 -d {args.out}')
    else:
        sys.stdout.write(text)
    return 0
