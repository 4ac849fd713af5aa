"""``viscover params``: the parameter schema, as docs/ros-interface.md's table or as the params
file."""

import sys

from viscover_ros.core import params as P

HELP = 'print every parameter with its default, unit, range'
DESCRIPTION = 'Print the parameter schema.'


def add_arguments(parser):
    parser.add_argument('--format', choices=('markdown', 'yaml'), default='markdown')


def main(args):
    if args.format == 'yaml':
        sys.stdout.write(P.render_yaml())
    else:
        print(P.markdown_table())
    return 0
