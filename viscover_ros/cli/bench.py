"""``viscover bench``: the fast path measured beside the plain SPEC.md baseline (bench.run)."""

from viscover_ros.cli import options
from viscover_ros.util.errors import ViscoverError

HELP = 'measure the fast path beside a plain baseline'
DESCRIPTION = ('Benchmark observation integration, next-goal decisions (local grid and whole '
               'map), headless episodes and peak memory, each beside the plain SPEC.md baseline '
               'of benchmarks/baseline.py measured in the same run; check that both agree. '
               'Prints a table (medians of repeats); exits 1 if fast and baseline disagree.')
MAX_REPEAT = 10**6


def parents():
    return [options.declared(
                options.Output('--json', 'bench', 'write every figure and check as JSON',
                               metavar='OUT'),
                options.Output('--plot', 'bench-plot', 'plot the series log-log to OUT.png and '
                               'OUT.svg (implies --series)', metavar='OUT.png')),
            options.OWN, options.parameter_files()]


def add_arguments(parser):
    parser.add_argument('--scene', action='append', metavar='SCENE',
                        help='bundle folder or name, trafalgar, dubrovnik (built from the BAL '
                        'problems), a BAL file, or synthetic:POINTS[,VOXELS]; repeatable '
                        '(default: maps/piazza, trafalgar, dubrovnik, synthetic:1e6)')
    parser.add_argument('--repeat', type=options.number(int, 1, MAX_REPEAT),
                        help='timed runs per figure, median (default 5; 2 with --quick)')
    parser.add_argument('--quick', action='store_true',
                        help='a short configuration for CI (piazza, small samples, a 1e5 '
                        'memory scene)')
    parser.add_argument('--series', action='store_true',
                        help='add the synthetic scale series (1e4 .. 1e7 voxels; 1e7 is a city '
                        'district, 1000 x 1000 x 10)')
    parser.add_argument('--paper-grid', action='store_true',
                        help='also time the paper grid: 3 scenes x 4 robot counts x 3 '
                        'strategies x 10 repetitions, headless')


def main(args):
    from viscover_ros import bench

    cfg = bench.Config.quick() if args.quick else bench.Config()
    if args.repeat is not None:
        if args.repeat < 1:
            raise ViscoverError('--repeat must be at least 1')
        cfg.repeat = args.repeat
    specs = args.scene or bench.default_scenes(args.quick)
    doc = bench.run(specs, options.effective_params(args), cfg, args.json,
                    args.series or bool(args.plot), args.plot, args.paper_grid,
                    force=args.force)
    return 0 if doc['all_agree'] else 1
