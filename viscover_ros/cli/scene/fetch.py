"""``viscover scene fetch``: download a BAL problem (resumable, size checked), then build its
bundle."""

import os
from pathlib import Path
import time

from viscover_ros.cli import options
from viscover_ros.cli.scene.info import print_info
from viscover_ros.util import outputs
from viscover_ros.util.errors import ViscoverError

HELP = 'download a BAL problem, then build its bundle'
DESCRIPTION = ('Download a problem from the BAL site (resumable, size checked), then build the '
               'scene bundle.')
PROGRESS_PERIOD = 1.0  # [s] between two lines of download progress


def parents():
    return [options.OWN,
            options.declared(options.Output('--out', 'scene',
                                            'bundle folder (default maps/DATASET)')),
            options.scale(), options.parameter_files()]


def add_arguments(parser):
    from viscover_ros.scene.fetch import BAL_BASE_URL, DEFAULT_PROBLEMS

    parser.add_argument('dataset', choices=sorted(DEFAULT_PROBLEMS))
    parser.add_argument('--problem', help='problem name, e.g. problem-21-11315-pre (default: '
                        'the smallest of the dataset)')
    parser.add_argument('--cache', default=os.path.join('maps', 'downloads'),
                        help='where downloads are kept (default maps/downloads)')
    parser.add_argument('--base-url', default=BAL_BASE_URL, help=f'default {BAL_BASE_URL}')
    options.add_param_flag(parser, '--voxel-size')


def _printer():
    """Return a download progress callback (done, total bytes) that prints a line at most
    every PROGRESS_PERIOD, and at the end."""
    last = [0.0]

    def progress(done, total):
        now = time.monotonic()
        if now - last[0] > PROGRESS_PERIOD or (total and done == total):
            last[0] = now
            frac = f' of {total} ({100 * done / total:.0f}%)' if total else ''
            print(f'  {done} bytes{frac}', flush=True)
    return progress


def main(args):
    from viscover_ros.scene import fetch
    from viscover_ros.scene.bal import read_bal
    from viscover_ros.scene.model import build_scene

    url = fetch.problem_url(args.dataset, args.problem, args.base_url)
    dest = Path(args.cache) / url.rsplit('/', 1)[1]
    out = Path(args.out or Path('maps') / args.dataset)
    outputs.check(out, 'scene', args.force)  # before the download, not after
    params = options.effective_params(args)
    fresh = not dest.exists()
    if not fresh:
        print(f'{dest}: already downloaded')
    else:
        print(f'downloading {url}')
        fetch.download(url, dest, progress=_printer())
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
    print_info(scene.info())
    return 0
