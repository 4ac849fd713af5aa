"""The ``viscover`` command: parses its arguments, then calls one function.

Errors a user can fix print one line and exit with status 2, on every subcommand: bad files
and parameters (ViscoverError), destinations that are read-only, full, busy or missing
(OSError), inputs that ask for more memory than there is; so do usage errors. Every output a
command writes is declared with its parser (``_add_output``) and checked in ``main`` before the
command runs (core.outputs: only viscover's own outputs are replaced, or any with --force).
``VISCOVER_TRACEBACK=1`` shows the traceback behind such a line.
"""

import argparse
import math
import os
from pathlib import Path
import sys
import time

from viscover_ros.core import params as P
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.util import atomic, outputs, yamlio
from viscover_ros.util.errors import ViscoverError

EXIT_USAGE = 2
FOXGLOVE_FROM_PARAMS = -1  # --foxglove with no PORT: the parameter foxglove_port's
MAX_MESSAGE = 2000  # [characters] of an error line
MAX_DOMAIN_ID = 232  # Fast DDS maps domains 0..232 to ports (the only RMW of the wheels)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (and exit status 2)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f'{self.prog}: error: {" ".join(message.split())} '
                              f'(see {self.prog} --help)\n')


def number(kind=float, lo=None, hi=None, lo_open=False):
    """Return an argparse type reading a number by the rule of --set (core.yamlio: 1e6, 1e-9,
    .5 and 010 are numbers; an integer may be written 1e3), finite and within [lo, hi]
    (lo excluded when lo_open)."""
    def parse(text):
        value = yamlio.scalar(text)
        if isinstance(value, float) and kind is int and math.isfinite(value) \
                and value.is_integer():
            value = int(value)
        ok = not isinstance(value, bool) and isinstance(value, (int, float) if kind is float
                                                        else int)
        ok = ok and math.isfinite(value)
        ok = ok and (lo is None or (value > lo if lo_open else value >= lo))
        ok = ok and (hi is None or value <= hi)
        if not ok:
            what = 'an integer' if kind is int else 'a finite number'
            bounds = [f'> {lo:g}' if lo_open else f'>= {lo:g}'] if lo is not None else []
            bounds += [f'<= {hi:g}'] if hi is not None else []
            raise argparse.ArgumentTypeError(
                f'expected {what}{" " + " and ".join(bounds) if bounds else ""}, got '
                f'{text[:60]!r}')
        return kind(value)
    parse.__name__ = 'integer' if kind is int else 'number'
    return parse


def _add_output(p, flag, kind, help, required=False, metavar=None, force=True):
    """Declare an output of a subcommand: ``flag`` (a folder or file of ``kind``, see
    core.outputs), checked by main() before the command runs; adds --force once."""
    p.add_argument(flag, required=required, help=help, metavar=metavar)
    declared = p.get_default('outputs') or ()
    p.set_defaults(outputs=declared + ((flag.lstrip('-').replace('-', '_'), kind),))
    if force and not any('--force' in a.option_strings for a in p._actions):
        p.add_argument('--force', action='store_true',
                       help='replace what is at the output path even if viscover did not '
                       'write it (never a file by a folder)')


def _output_paths(kind, value):
    if not str(value):
        raise outputs.OutputError('the output path is empty')
    if kind == 'bench-plot':
        return [Path(value).with_suffix('.png'), Path(value).with_suffix('.svg')]
    return [Path(value)]


def check_outputs(args):
    """Refuse, before any work, an output path that holds what viscover may not replace."""
    for attr, kind in getattr(args, 'outputs', ()):
        value = getattr(args, attr, None)
        if value is None:
            continue
        for path in _output_paths(kind, value):
            if kind in outputs.FOLDER_KINDS:
                outputs.check(path, kind, args.force,
                              in_place=kind in ('launch', 'results'))
            else:
                outputs.check_file(path, kind, args.force)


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
    from viscover_ros.scene.model import build_scene
    from viscover_ros.scene.readers import read_reconstruction

    up = None
    if args.up:
        try:
            up = [number()(v) for v in args.up.split(',')]
            assert len(up) == 3 and any(up)
        except (argparse.ArgumentTypeError, AssertionError):
            raise ViscoverError(f'--up {args.up[:60]!r}: expected three finite numbers x,y,z, '
                                f'not all zero') from None
    params = effective_params(args, {'voxel_size': args.voxel_size})
    t = time.perf_counter()
    recon = read_reconstruction(args.input)
    if recon.cameras is None and (up is None or args.metres_per_unit is None):
        print(f'{args.input}: no cameras: assuming up = {up or "+z"} and '
              f'{args.metres_per_unit or 1.0} m per unit (pass --up and --metres-per-unit)')
    scene = build_scene(recon, params, args.metres_per_unit, up)
    scene.save(args.out, force=args.force)
    print(f'wrote {args.out} in {time.perf_counter() - t:.1f} s')
    _print_info(scene.info())
    return 0


def _print_info(info):
    width = max(len(k) for k in info)
    for k, v in info.items():
        print(f'  {k:<{width}}  {v}')


def cmd_scene_info(args):
    from viscover_ros.scene.model import Scene

    folder = resolve_scene(args.name)
    scene = Scene.load(folder)
    print(folder)
    _print_info(scene.info())
    return 0


def cmd_scene_synth(args):
    from viscover_ros.scene.model import synth_scene

    params = effective_params(args, {'voxel_size': args.voxel_size})
    scene = synth_scene(args.seed, params)
    scene.save(args.out, force=args.force)
    print(f'wrote {args.out}')
    _print_info(scene.info())
    return 0


def cmd_scene_fetch(args):
    from viscover_ros.scene import fetch
    from viscover_ros.scene.model import build_scene
    from viscover_ros.scene.readers import read_bal

    url = fetch.problem_url(args.dataset, args.problem, args.base_url)
    cache = Path(args.cache)
    dest = cache / url.rsplit('/', 1)[1]
    out = Path(args.out or Path('maps') / args.dataset)
    outputs.check(out, 'scene', args.force)  # before the download, not after
    params = effective_params(args, {'voxel_size': args.voxel_size})
    fresh = not dest.exists()
    if not fresh:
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
    except ViscoverError as exc:
        if not fresh:  # not ours to delete: a file that was there before
            raise ViscoverError(f'{exc} (delete it to download it again)') from None
        dest.unlink()  # so that the next attempt downloads it again
        raise
    scene = build_scene(recon, params, args.metres_per_unit)
    scene.save(out, force=args.force)
    print(f'wrote {out}')
    _print_info(scene.info())
    return 0


# ----------------------------------------------------------------------------- run, params

def cmd_run(args):
    from viscover_ros.runs.files import summary_lines, write_run
    from viscover_ros.scene.model import Scene
    from viscover_ros.sim.episode import run_episode

    params = effective_params(args, {'robots': args.robots, 'strategy': args.strategy,
                                     'seed': args.seed, 'scene': args.scene})
    folder = resolve_scene(params['scene'])
    scene = Scene.load(folder)
    t = time.perf_counter()
    result = run_episode(scene, params)
    wall = time.perf_counter() - t
    result.metrics['scene'] = str(folder)
    write_run(args.out, result, force=args.force)
    for line in summary_lines(result.metrics):
        print(line)
    print(f'wrote {args.out}/metrics.json, observations.csv, trajectory.csv, '
          f'coverage_curve.csv, decisions.csv ({wall:.2f} s)')
    return 0


def cmd_launch(args):
    import json
    import threading

    from viscover_ros.launch.launcher import Launcher
    from viscover_ros.launch.status import status_from_stats, StatusLine
    from viscover_ros.runs.files import summary_lines

    foxglove = args.foxglove if args.foxglove != FOXGLOVE_FROM_PARAMS else None
    params = effective_params(args, {'robots': args.robots, 'strategy': args.strategy,
                                     'seed': args.seed, 'scene': args.scene,
                                     'sim_rate': args.rate, 'foxglove_port': foxglove,
                                     'cpu_affinity': args.controller_cpus})
    folder = resolve_scene(params['scene'])
    run_dir = Path(args.record or args.out or
                   f'runs/launch_{params["strategy"]}_{params["robots"]}_{params["seed"]}')
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 100
    status = StatusLine(sys.stdout)
    launcher = Launcher(folder, params, run_dir, domain, record=bool(args.record),
                        duration=args.duration, startup_timeout=args.startup_timeout,
                        robots_per_process=args.robots_per_process,
                        respawn=not args.no_respawn, echo=status.echo,
                        on_final=lambda d: _run_figure(
                            folder, d, json.loads((d / 'metrics.json').read_text())),
                        progress=lambda stats, elapsed: status.update(status_from_stats(
                            stats, params['robots'], params['max_travel'], elapsed)),
                        foxglove_port=None if args.foxglove is None
                        else params['foxglove_port'], force=args.force)
    if args.print_ros2_run:
        launcher.prepare()
        print('\n'.join(launcher.ros2_run_lines()))
        return 0
    # matplotlib takes seconds to import: do it while the graph runs, not after it
    threading.Thread(target=_import_figures, daemon=True).start()
    try:
        result = launcher.run()
    finally:
        status.close()
    if result.metrics:
        for line in summary_lines(result.metrics):
            print(line)
        figure = launcher.final_output
        print(f'metrics: {run_dir / "metrics.json"}, observations: '
              f'{run_dir / "observations.csv"}' + (f', figure: {figure}' if figure else ''))
    if result.bag is not None:
        print(f'bag: {result.bag} (rosbag2, MCAP storage)')
    print(f'logs: {run_dir / "logs"}')
    for note in result.notes:
        print(f'note: {note}')
    if result.message:
        print(f'viscover launch: {result.message}', file=sys.stderr)
    return result.status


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


def cmd_view(args):
    from viscover_ros.view.page import build_page, write_page

    runs = [Path(r) for r in args.runs]
    if len(runs) > 2:
        raise ViscoverError(f'viscover view: one run folder, or two to compare (got {len(runs)})')
    out = Path(args.out) if args.out else runs[0] / (
        'view.html' if len(runs) == 1 else f'view_vs_{runs[1].resolve().name}.html')
    t = time.perf_counter()
    page, payloads = build_page(runs, args.scene)
    write_page(page, out)
    for run in payloads:
        tl, sc = run['timeline'], run['scene']
        print(f'{run["label"]}: {tl["steps"]} views, {tl["voxels"]} voxels ever full'
              + (f' (merged {tl["level"]}^3)' if tl['level'] > 1 else '')
              + f', {sc["points_shown"]} of {sc["points_total"]} points, trajectories from '
              f'{run["trajectory_source"]}')
        for note in run['notes']:
            print(f'note: {note}')
    print(f'wrote {out} ({len(page.encode()) / 1e6:.1f} MB, {time.perf_counter() - t:.1f} s): '
          f'open it in a browser (it needs no network)')
    return 0


def cmd_bench(args):
    from viscover_ros import bench

    cfg = bench.Config.quick() if args.quick else bench.Config()
    if args.repeat is not None:
        if args.repeat < 1:
            raise ViscoverError('--repeat must be at least 1')
        cfg.repeat = args.repeat
    specs = args.scene or bench.default_scenes(args.quick)
    doc = bench.run(specs, effective_params(args), cfg, args.json,
                    args.series or bool(args.plot), args.plot, args.paper_grid,
                    force=args.force)
    return 0 if doc['all_agree'] else 1


def cmd_bag(args):
    from viscover_ros.runs import bags as bagtools

    if args.bag_command == 'recover':
        print(bagtools.recover(args.bag)['line'])
        return 0
    for topic, (msgtype, count) in bagtools.info(args.bag).items():
        print(f'{count:8d}  {topic}  [{msgtype}]')
    return 0


def cmd_experiment(args):
    from viscover_ros.experiments.commands import experiment

    return experiment(args.file, args.out, workers=args.workers, scheduler=args.scheduler,
                      retry_failed=args.retry_failed, engine=args.engine, runs=args.runs,
                      progress=not args.no_progress, domain_id=args.domain_id,
                      force=args.force)


def cmd_plot(args):
    from viscover_ros.experiments.commands import plot

    return plot(args.results, report=args.report, force=args.force)


def cmd_rviz(args):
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


def cmd_params(args):
    if args.format == 'yaml':
        sys.stdout.write(P.render_yaml())
    else:
        print(P.markdown_table())
    return 0


def build_parser():
    """Return the argparse parser of ``viscover`` and every subcommand."""
    parser = Parser(
        prog='viscover', description='Visual coverage of 3D scenes by a team of ground robots '
        '(SSRR 2013, reproduced and extended).')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    count = number(int)  # read here, range-checked by the parameter schema
    real = number(float)
    positive = number(float, 0.0, lo_open=True)

    scene = sub.add_parser('scene', help='build, inspect, synthesise or fetch scene bundles',
                           description='Scene bundles: points, voxel grid, cameras, '
                           'occupancy grid (map_server PGM + YAML).')
    ssub = scene.add_subparsers(dest='scene_command', required=True, metavar='SUBCOMMAND')
    b = ssub.add_parser('build', help='build a bundle from BAL, PLY/PCD or COLMAP points3D.txt',
                        description='Read a reconstruction, align it to the metric z-up map '
                        'frame, remove outliers, voxelise, derive the occupancy grid, write '
                        'the bundle.')
    b.add_argument('input', help='BAL .txt/.txt.bz2, .ply, .pcd or COLMAP points3D.txt')
    _add_output(b, '--out', 'scene', 'bundle folder to write (e.g. maps/NAME)', required=True)
    b.add_argument('--metres-per-unit', type=positive,
                   help='scale (default: from camera height)')
    b.add_argument('--voxel-size', type=real, help='voxel edge [m] (default: parameters)')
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
    _add_output(s, '--out', 'scene', 'bundle folder to write', required=True)
    s.add_argument('--seed', type=number(int, 0, 2**31 - 1), default=0,
                   help='generator seed (default 0)')
    s.add_argument('--voxel-size', type=real, help='voxel edge [m] (default: parameters)')
    _add_param_options(s)
    s.set_defaults(func=cmd_scene_synth)

    from viscover_ros.scene.fetch import BAL_BASE_URL, DEFAULT_PROBLEMS
    f = ssub.add_parser('fetch', help='download a BAL problem, then build its bundle',
                        description='Download a problem from the BAL site (resumable, size '
                        'checked), then build the scene bundle.')
    f.add_argument('dataset', choices=sorted(DEFAULT_PROBLEMS))
    f.add_argument('--problem', help='problem name, e.g. problem-21-11315-pre (default: the '
                   'smallest of the dataset)')
    _add_output(f, '--out', 'scene', 'bundle folder (default maps/DATASET)')
    f.add_argument('--cache', default=os.path.join('maps', 'downloads'),
                   help='where downloads are kept (default maps/downloads)')
    f.add_argument('--base-url', default=BAL_BASE_URL, help=f'default {BAL_BASE_URL}')
    f.add_argument('--metres-per-unit', type=positive,
                   help='scale (default: from camera height)')
    f.add_argument('--voxel-size', type=real, help='voxel edge [m] (default: parameters)')
    _add_param_options(f)
    f.set_defaults(func=cmd_scene_fetch)

    r = sub.add_parser('run', help='run one headless episode',
                       description='Run one headless multi-robot episode and write its run '
                       'folder (metrics.json, observations.csv, trajectory.csv, ...).')
    r.add_argument('--scene', help='bundle folder or name (default: parameter scene)')
    r.add_argument('--robots', type=count, help='team size (default: parameter robots)')
    r.add_argument('--strategy', choices=P.STRATEGIES, help='default: parameter strategy')
    r.add_argument('--seed', type=count, help='default: parameter seed')
    _add_output(r, '--out', 'run', 'run folder to write', required=True)
    _add_param_options(r)
    r.set_defaults(func=cmd_run)

    la = sub.add_parser('launch', help='run an episode through the real ROS 2 graph',
                        description='Start every node as its own process (private '
                        'ROS_DOMAIN_ID, discovery on localhost), wait for the graph, run until '
                        'every battery is spent or --duration passes, stop cleanly.')
    la.add_argument('--scene', help='bundle folder or name (default: parameter scene)')
    la.add_argument('--robots', type=count, help='team size (default: parameter robots)')
    la.add_argument('--strategy', choices=P.STRATEGIES, help='default: parameter strategy')
    la.add_argument('--seed', type=count, help='default: parameter seed')
    _add_output(la, '--record', 'launch', 'record a rosbag2 (MCAP) folder DIR/bag; DIR is the '
                'run folder (metrics.json beside the bag)', metavar='DIR')
    _add_output(la, '--out', 'launch', 'run folder when not recording', metavar='DIR')
    la.add_argument('--rate', type=real, help='simulation speed factor (default: parameter '
                    'sim_rate)')
    la.add_argument('--duration', type=positive, help='stop after this many wall seconds')
    la.add_argument('--domain-id', type=number(int, 0, MAX_DOMAIN_ID),
                    help=f'ROS_DOMAIN_ID, 0 to {MAX_DOMAIN_ID} (default: 1 + pid mod 100)')
    la.add_argument('--startup-timeout', type=positive, default=60.0,
                    help='seconds to wait for the graph to come up (default 60)')
    la.add_argument('--controller-cpus', metavar='LIST',
                    help='run the coverage controller on these CPUs (as taskset -c: 1, 0,2-3) '
                         'and every other process of the graph on the others (parameter '
                         'cpu_affinity)')
    la.add_argument('--robots-per-process', type=number(int, 1), default=1, metavar='K',
                    help='host K robots (simulator and explorer nodes) per process, as a '
                    'component container does (default 1: one process per node)')
    la.add_argument('--no-respawn', action='store_true',
                    help='do not restart the controller when it dies')
    la.add_argument('--print-ros2-run', action='store_true',
                    help="start nothing: write the run folder's params file and print the "
                    'graph as `ros2 run viscover_ros <node> --ros-args ...` lines, one per '
                    'process, to start by hand on a ROS 2 machine')
    # the range is the parameter foxglove_port's; negatives are refused here (-1 is the const)
    la.add_argument('--foxglove', nargs='?', type=number(int, 0), const=FOXGLOVE_FROM_PARAMS,
                    metavar='PORT', help='serve the live topics to the Foxglove app at '
                    'ws://localhost:PORT (default: parameter foxglove_port, 8765; binds '
                    '127.0.0.1 unless --set foxglove_host=...); layout: '
                    'config/foxglove-layout.json')
    _add_param_options(la)
    la.set_defaults(func=cmd_launch)

    v = sub.add_parser('view', help='write a self-contained 3D page of a run (or compare two)',
                       description='Write one HTML page (every script and datum inline: it '
                       'works offline and from file://) of a run folder of viscover run or '
                       'viscover launch: the scene in 3D, the voxels coloured by coverage, the '
                       "robots' trajectories and views, a replay of the observations in fusion "
                       'order, the coverage curve and the metrics. Two run folders are shown '
                       'side by side on a shared distance axis.')
    v.add_argument('runs', nargs='+', metavar='RUN', help='run folder (metrics.json, '
                   'observations.csv); a second one to compare')
    v.add_argument('--out', metavar='FILE', help='page to write (default RUN/view.html); an '
                   'existing file is replaced only if viscover view wrote it')
    v.add_argument('--scene', help="scene bundle folder or name (default: the run's, as "
                   'metrics.json names it)')
    v.set_defaults(func=cmd_view)

    b = sub.add_parser('bench', help='measure the fast path beside a plain baseline',
                       description='Benchmark observation integration, next-goal decisions '
                       '(local grid and whole map), headless episodes and peak memory, each '
                       'beside the plain SPEC.md baseline of benchmarks/baseline.py measured '
                       'in the same run; check that both agree. Prints a table (medians of '
                       'repeats); exits 1 if fast and baseline disagree.')
    b.add_argument('--scene', action='append', metavar='SCENE',
                   help='bundle folder or name, trafalgar, dubrovnik (built from the BAL '
                   'problems), a BAL file, or synthetic:POINTS[,VOXELS]; repeatable (default: '
                   'maps/piazza, trafalgar, dubrovnik, synthetic:1e6)')
    _add_output(b, '--json', 'bench', 'write every figure and check as JSON', metavar='OUT')
    b.add_argument('--repeat', type=number(int, 1, 10**6),
                   help='timed runs per figure, median (default 5; 2 with --quick)')
    b.add_argument('--quick', action='store_true',
                   help='a short configuration for CI (piazza, small samples, a 1e5 memory '
                   'scene)')
    b.add_argument('--series', action='store_true',
                   help='add the synthetic scale series (1e4 .. 1e7 voxels; 1e7 is a city '
                   'district, 1000 x 1000 x 10)')
    _add_output(b, '--plot', 'bench-plot', 'plot the series log-log to OUT.png and OUT.svg '
                '(implies --series)', metavar='OUT.png')
    b.add_argument('--paper-grid', action='store_true',
                   help='also time the paper grid: 3 scenes x 4 robot counts x 3 strategies '
                   'x 10 repetitions, headless')
    _add_param_options(b)
    b.set_defaults(func=cmd_bench)

    bg = sub.add_parser('bag', help='inspect or repair a recorded rosbag2 (MCAP) folder',
                        description='Inspect a recorded bag, or repair one whose recorder was '
                        'killed (no metadata.yaml, a truncated MCAP).')
    bsub = bg.add_subparsers(dest='bag_command', required=True, metavar='SUBCOMMAND')
    for name, text in (('info', 'print the topics, types and message counts'),
                       ('recover', 'rewrite a truncated bag from its complete chunks, keeping '
                        'the original as BAG.mcap.truncated (then .truncated.1, ...)')):
        bp = bsub.add_parser(name, help=text, description=text)
        bp.add_argument('bag', help='rosbag2 folder (or its .mcap file)')
        bp.set_defaults(func=cmd_bag)

    ex = sub.add_parser('experiment', help='run a sweep of headless episodes (resumable)',
                        description='Run every combination of an experiment file (scenes x '
                        'robot counts x strategies x seeds) as headless episodes on a process '
                        'pool (or a Dask cluster), appending one row per run to OUT/runs.csv '
                        'as each finishes; then write OUT/summary.csv and summary.md. The same '
                        'command resumes a sweep, skipping finished runs (--force starts '
                        'afresh). A scene file that does not exist is an error before any run '
                        'starts.')
    ex.add_argument('file', help='experiment file, e.g. config/experiments/paper.yaml')
    _add_output(ex, '--out', 'results', 'results folder, e.g. results/paper', required=True)
    ex.add_argument('--workers', type=number(int, 1, max(64, 4 * (os.cpu_count() or 1))),
                    help='processes of the pool (default: every core)')
    ex.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                    help='run on this Dask distributed scheduler instead of a local pool')
    ex.add_argument('--retry-failed', action='store_true',
                    help='run again the runs recorded as failed (default: keep their error)')
    ex.add_argument('--engine', choices=('headless', 'ros'), default='headless',
                    help='ros: repeat --runs runs through the real ROS 2 graph and compare '
                    'them with the headless runs of the same seeds (default headless)')
    ex.add_argument('--runs', type=number(int, 1), metavar='K',
                    help='with --engine ros: how many runs')
    ex.add_argument('--domain-id', type=number(int, 0, MAX_DOMAIN_ID),
                    help='with --engine ros: first ROS_DOMAIN_ID (default: from the pid)')
    ex.add_argument('--no-progress', action='store_true', help='no progress bar')
    ex.set_defaults(func=cmd_experiment)

    pl = sub.add_parser('plot', help='draw the figures of results folders and the report',
                        description='Write the figures of each results folder (PNG and SVG, '
                        'in RESULTS/figures: Fig. 4, coverage curves, trajectories, the alpha '
                        'sweep) and the reproduction report.')
    pl.add_argument('results', nargs='+', help='results folders, e.g. results/paper '
                    'results/alpha')
    _add_output(pl, '--report', 'report', 'report to write (default: REPORT.md beside the '
                'first folder)', metavar='FILE')
    pl.set_defaults(func=cmd_plot)

    rv = sub.add_parser('rviz', help='write the RViz 2 config for a team of N robots',
                        description='Write the RViz 2 display config (map, scene, voxels, TF, '
                        "markers, each robot's pose and plan) for robots 0..N-1.")
    rv.add_argument('--robots', type=count, default=P.BY_NAME['robots'].default,
                    help='team size (default: parameter robots)')
    rv.add_argument('--map-frame', default=P.BY_NAME['map_frame'].default,
                    help='fixed frame (default: parameter map_frame)')
    _add_output(rv, '--out', 'rviz', 'file to write (default: print it); an existing file is '
                'replaced only if viscover rviz wrote it, or with --force', metavar='FILE')
    rv.set_defaults(func=cmd_rviz)

    pp = sub.add_parser('params', help='print every parameter with its default, unit, range',
                        description='Print the parameter schema.')
    pp.add_argument('--format', choices=('markdown', 'yaml'), default='markdown')
    pp.set_defaults(func=cmd_params)
    return parser


def _message(exc):
    """Return the one line an exception is reported as (``path: what``)."""
    if isinstance(exc, OSError) and not isinstance(exc, ViscoverError):
        where = ' -> '.join(_readable(f) for f in (exc.filename, exc.filename2)
                            if f is not None)
        what = exc.strerror or type(exc).__name__
        text = f'{where}: {what}' if where else str(exc) or what
    elif isinstance(exc, MemoryError):
        text = ('out of memory: the input or the parameters ask for more than this machine '
                'has')
    elif isinstance(exc, RecursionError):
        text = 'an input is nested too deeply to be read'
    else:
        text = str(exc)
    text = ' '.join(text.split())
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE] + ' ...'


def _readable(name):
    """Return a path with viscover's temporary names (.NAME.PID-HOST-XXXX.tmp) shown as NAME."""
    parts = [atomic.TEMP_RE.match(part) for part in Path(os.fsdecode(name)).parts]
    return str(Path(*[m['name'] if m else part for m, part in
                      zip(parts, Path(os.fsdecode(name)).parts)]))


def main(argv=None):
    """Run the ``viscover`` command; return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        check_outputs(args)
        return args.func(args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader of our output went away (`viscover ... | head`)
        sys.stderr.close()
        return 0
    except (ViscoverError, OSError, MemoryError, RecursionError) as exc:
        if os.environ.get('VISCOVER_TRACEBACK') and not isinstance(exc, ViscoverError):
            raise
        print(f'viscover: error: {_message(exc)}', file=sys.stderr)
        return EXIT_USAGE


if __name__ == '__main__':
    sys.exit(main())
