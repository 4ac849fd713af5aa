#!/usr/bin/env python3
"""Time and memory of refusing two hostile YAML files, before and after util/yamlio's limits.

The red team's files, both under MAX_BYTES (16 MiB): ``keys.yaml``, 10^6 plain keys of one
mapping (16.0 MB), and ``string.yaml``, a parameters file whose map_frame is one 15 MiB string.
Each is read in a fresh process, twice: 'before' is plain ``yaml.safe_load`` (PyYAML's own
reading, which viscover's loader did in full, and then more, before it looked at sizes), 'after'
is ``viscover_ros.util.yamlio.load`` (limits on the event stream). Printed side by side: the
outcome, the wall time [s] and the peak resident memory [MB] of the process.

    .venv/bin/python benchmarks/parse_limits.py [--keys 1000000] [--skip-before] [--json out]
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, resource, sys, time
path, how = sys.argv[1], sys.argv[2]
t = time.perf_counter()
try:
    if how == 'before':
        import yaml
        with open(path) as f:
            yaml.safe_load(f.read())
    else:
        from viscover_ros.util import yamlio
        yamlio.load(path)
    outcome = 'accepted'
except Exception as exc:
    outcome = 'refused: ' + ' '.join(str(exc).split())[:110]
wall = time.perf_counter() - t
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # [MB] (Linux: KiB)
print(json.dumps({'outcome': outcome, 'wall_s': wall, 'peak_rss_mb': rss}))
"""


def write_files(folder, keys):
    """Write keys.yaml (``keys`` plain keys) and string.yaml (a 15 MiB map_frame)."""
    paths = {'keys.yaml': folder / 'keys.yaml', 'string.yaml': folder / 'string.yaml'}
    with open(paths['keys.yaml'], 'w') as f:
        for i in range(keys):
            f.write(f'k{i:07d}: {i % 100000:05d}\n')
    paths['string.yaml'].write_text('/**:\n  ros__parameters:\n    map_frame: '
                                    + 'a' * (15 * 2**20) + '\n')
    return paths


def measure(path, how):
    """Return {'outcome', 'wall_s', 'peak_rss_mb'} of reading ``path`` in a fresh process."""
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    out = subprocess.run([sys.executable, '-c', CHILD, str(path), how], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--keys', type=int, default=10**6, help='keys of keys.yaml')
    ap.add_argument('--skip-before', action='store_true',
                    help='only the after column (plain safe_load of keys.yaml takes minutes)')
    ap.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    args = ap.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in write_files(Path(tmp), args.keys).items():
            size = path.stat().st_size
            for how in ('before', 'after'):
                if how == 'before' and args.skip_before:
                    continue
                r = measure(path, how)
                results[f'{name} {how}'] = {**r, 'bytes': size}
                print(f'{name:12s} {size / 1e6:5.1f} MB  {how:6s}  {r["wall_s"]:8.2f} s  '
                      f'{r["peak_rss_mb"]:7.0f} MB  {r["outcome"]}', flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
