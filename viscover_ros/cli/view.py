"""``viscover view``: one self-contained HTML page of a run folder, or of two side by side."""

from pathlib import Path
import time

from viscover_ros.util.errors import ViscoverError

HELP = 'write a self-contained 3D page of a run (or compare two)'
DESCRIPTION = ('Write one HTML page (every script and datum inline: it works offline and from '
               'file://) of a run folder of viscover run or viscover launch: the scene in 3D, '
               "the voxels coloured by coverage, the robots' trajectories and views, a replay "
               'of the observations in fusion order, the coverage curve and the metrics. Two '
               'run folders are shown side by side on a shared distance axis.')


def add_arguments(parser):
    parser.add_argument('runs', nargs='+', metavar='RUN', help='run folder (metrics.json, '
                        'observations.csv); a second one to compare')
    parser.add_argument('--out', metavar='FILE', help='page to write (default RUN/view.html); '
                        'an existing file is replaced only if viscover view wrote it')
    parser.add_argument('--scene', help="scene bundle folder or name (default: the run's, as "
                        'metrics.json names it)')


def main(args):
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
