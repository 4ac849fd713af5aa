"""``viscover experiment``: a sweep of headless episodes (resumable), or its ROS check."""

import os

from viscover_ros.cli import options

HELP = 'run a sweep of headless episodes (resumable)'
DESCRIPTION = ('Run every combination of an experiment file (scenes x robot counts x strategies '
               'x seeds) as headless episodes on a process pool (or a Dask cluster), appending '
               'one row per run to OUT/runs.csv as each finishes; then write OUT/summary.csv and '
               'summary.md. The same command resumes a sweep, skipping finished runs (--force '
               'starts afresh). A scene file that does not exist is an error before any run '
               'starts.')
MIN_MAX_WORKERS = 64  # the most --workers allowed is this, or 4 per core if more


def parents():
    # the file before --out: a usage error names the missing arguments in this order
    return [options.OWN,
            options.declared(options.Output('--out', 'results',
                                            'results folder, e.g. results/paper',
                                            required=True)),
            options.domain('with --engine ros: first ROS_DOMAIN_ID (default: from the pid)')]


def add_arguments(parser):
    parser.add_argument('file', help='experiment file, e.g. config/experiments/paper.yaml')
    most = max(MIN_MAX_WORKERS, 4 * (os.cpu_count() or 1))
    parser.add_argument('--workers', type=options.number(int, 1, most),
                        help='processes of the pool (default: every core)')
    parser.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                        help='run on this Dask distributed scheduler instead of a local pool')
    parser.add_argument('--retry-failed', action='store_true',
                        help='run again the runs recorded as failed (default: keep their error)')
    parser.add_argument('--engine', choices=('headless', 'ros'), default='headless',
                        help='ros: repeat --runs runs through the real ROS 2 graph and compare '
                        'them with the headless runs of the same seeds (default headless)')
    parser.add_argument('--runs', type=options.number(int, 1), metavar='K',
                        help='with --engine ros: how many runs')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def main(args):
    from viscover_ros.experiments.commands import experiment

    return experiment(args.file, args.out, workers=args.workers, scheduler=args.scheduler,
                      retry_failed=args.retry_failed, engine=args.engine, runs=args.runs,
                      progress=not args.no_progress, domain_id=args.domain_id,
                      force=args.force)
