"""``viscover launch``: an episode through the real ROS 2 graph, one process per node (or K
robots per process), supervised until every battery is spent or --duration passes."""

import dataclasses
import json
import os
from pathlib import Path
import sys
import threading

from viscover_ros.cli import options
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.util import outputs

HELP = 'run an episode through the real ROS 2 graph'
DESCRIPTION = ('Start every node as its own process (private ROS_DOMAIN_ID, discovery on '
               'localhost), wait for the graph, run until every battery is spent or --duration '
               'passes, stop cleanly.')
STARTUP_TIMEOUT = 60.0  # [s] for the graph to come up
DEFAULT_DOMAINS = 100  # the default ROS_DOMAIN_ID is 1 + pid mod this


def parents():
    return [options.team(),
            options.declared(
                options.Output('--record', 'launch', 'record a rosbag2 (MCAP) folder DIR/bag; '
                               'DIR is the run folder (metrics.json beside the bag)',
                               metavar='DIR'),
                options.Output('--out', 'launch', 'run folder when not recording',
                               metavar='DIR')),
            options.OWN,
            options.domain(f'ROS_DOMAIN_ID, 0 to {options.MAX_DOMAIN_ID} (default: 1 + pid mod '
                           f'{DEFAULT_DOMAINS})'),
            options.parameter_files()]


def add_arguments(parser):
    options.add_param_flag(parser, '--rate')
    parser.add_argument('--duration', type=options.POSITIVE,
                        help='stop after this many wall seconds')
    parser.add_argument('--startup-timeout', type=options.POSITIVE, default=STARTUP_TIMEOUT,
                        help=f'seconds to wait for the graph to come up (default '
                        f'{STARTUP_TIMEOUT:g})')
    options.add_param_flag(parser, '--controller-cpus', metavar='LIST')
    parser.add_argument('--robots-per-process', type=options.number(int, 1), default=1,
                        metavar='K', help='host K robots (simulator and explorer nodes, '
                        "and a decentralised robot's coverage_controller) per process, as a "
                        'component container does (default 1: one process per node)')
    parser.add_argument('--no-respawn', action='store_true',
                        help='do not restart a node that dies (the controllers, the lifecycle '
                             "manager, a decentralised robot's camera, the radio)")
    parser.add_argument('--decentralised', action='store_true',
                        help='no central controller: each robot its own coverage_controller '
                        '(its map, its planner), talking to its peers through radio_sim '
                        '(the same as --set team_mode=decentralised; strategy coordinated or '
                        'coordinated_plus)')
    parser.add_argument('--print-ros2-run', action='store_true',
                        help='start and write nothing: print the shell lines that write the '
                        "run folder's params file, then the graph as `ros2 run viscover_ros "
                        "<node> --ros-args ...` lines, one per process, to start by hand on a "
                        'ROS 2 machine')
    # negatives are refused here, the rest of the range by the schema; bare: the parameter's
    options.add_param_flag(parser, '--foxglove', nargs='?', type=options.number(int, 0),
                           const=options.FROM_PARAMETERS, metavar='PORT')


def main(args):
    from viscover_ros.launch.launcher import Launcher
    from viscover_ros.launch.status import status_from_stats, StatusLine

    params = options.effective_params(args)
    if args.decentralised:
        params['team_mode'] = 'decentralised'
    if params['team_mode'] == 'decentralised':
        from viscover_ros.core.peers import check_strategy

        check_strategy(params)  # a ConfigError: one line, exit status 2
    folder = resolve_scene(params['scene'])
    run_dir = Path(args.record or args.out or
                   f'runs/launch_{params["strategy"]}_{params["robots"]}_{params["seed"]}')
    if not (args.record or args.out):  # the default folder is checked here, not with --out's
        outputs.check_apart(run_dir, options.input_paths(args))
    domain = args.domain_id if args.domain_id is not None else \
        1 + os.getpid() % DEFAULT_DOMAINS
    status = StatusLine(sys.stdout)
    launcher = Launcher(folder, params, run_dir, domain, record=bool(args.record),
                        duration=args.duration, startup_timeout=args.startup_timeout,
                        robots_per_process=args.robots_per_process,
                        respawn=not args.no_respawn, echo=status.echo,
                        on_final=lambda d: _run_figure(
                            folder, d, json.loads((d / 'metrics.json').read_text())),
                        progress=lambda stats, elapsed, storage='': status.update(
                            status_from_stats(stats, params['robots'], params['max_travel'],
                                              elapsed, storage)),
                        foxglove_port=None if args.foxglove is None
                        else params['foxglove_port'], force=args.force)
    if args.print_ros2_run:  # writes nothing: the params file is printed, as a here-document
        launcher.plan()
        lines = launcher.ros2_run_lines()
        heading = [ln for ln in lines if ln.startswith('#')]
        print('\n'.join(heading[:1] + ['# first write the params file (once, in a shell):']
                        + launcher.params_script() + heading[1:]
                        + [ln for ln in lines if not ln.startswith('#')]))
        return 0
    # matplotlib takes seconds to import: do it while the graph runs, not after it
    threading.Thread(target=_import_figures, daemon=True).start()
    try:
        result = launcher.run()
    finally:
        status.close()
    if params['team_mode'] == 'decentralised':
        _report_peers(result, run_dir, params['robots'])
    else:
        _report(result, run_dir, launcher.final_output)
    return result.status


def _report(result, run_dir, figure):
    """Print what the run left: its summary, where its files are, its notes and its error."""
    from viscover_ros.runs.files import summary_lines

    if result.metrics:
        for line in summary_lines(result.metrics):
            print(line)
        print(f'metrics: {run_dir / "metrics.json"}, observations: '
              f'{run_dir / "observations.csv"}' + (f', figure: {figure}' if figure else ''))
    if result.bag is not None:
        print(f'bag: {result.bag} (rosbag2, MCAP storage)')
    print(f'logs: {run_dir / "logs"}')
    for note in result.notes:
        print(f'note: {note}')
    if result.message:
        print(f'viscover launch: {result.message}', file=sys.stderr)


def _report_peers(result, run_dir, robots):
    """Print what a decentralised run left: each robot's map and own tally, its files."""
    from viscover_ros.launch.postrun import final_metrics

    for r in range(robots):
        m = final_metrics(run_dir / f'robot_{r}')
        if m is None:
            print(f'robot {r}: {run_dir / f"robot_{r}" / "metrics.json"} not written')
            continue
        own = next((e for e in m['per_robot'] if e['robot'] == r), {})
        print(f'robot {r}: its map {m["voxels_observed"]} voxels observed (full '
              f'{m["voxels_full"]}); it drove {own.get("distance_m", 0.0):.1f} m, '
              f'{own.get("moves", 0)} moves, {own.get("observations", 0)} observations; '
              f'metrics: {run_dir / f"robot_{r}" / "metrics.json"}')
    _report(dataclasses.replace(result, metrics=None), run_dir, None)


def _import_figures():
    try:
        import viscover_ros.experiments.figures  # noqa: F401
    except ImportError:
        pass


def _run_figure(scene_dir, run_dir, metrics):
    """Write the run's top-down figure; return its path (None if matplotlib is missing)."""
    try:
        from viscover_ros.experiments.figures import run_figure
    except ImportError:
        return None
    return run_figure(scene_dir, run_dir, metrics)
