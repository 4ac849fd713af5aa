"""``viscover plot``: the figures of results folders and the reproduction report."""

from viscover_ros.cli import options

HELP = 'draw the figures of results folders and the report'
DESCRIPTION = ('Write the figures of each results folder (PNG and SVG, in RESULTS/figures: Fig. '
               '4, coverage curves, trajectories, the alpha sweep) and the reproduction report.')


def parents():
    return [options.OWN,
            options.declared(options.Output('--report', 'report', 'report to write (default: '
                                            'REPORT.md beside the first folder)',
                                            metavar='FILE'))]


def add_arguments(parser):
    parser.add_argument('results', nargs='+',
                        help='results folders, e.g. results/paper results/alpha')


def main(args):
    from viscover_ros.experiments.commands import plot

    return plot(args.results, report=args.report, force=args.force)
