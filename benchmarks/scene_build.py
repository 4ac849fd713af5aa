#!/usr/bin/env python3
"""Time ``viscover scene build`` of a city-district point cloud, through the real CLI.

The cloud is a synthetic city district (viscover_ros.bench.scale_scene: box buildings with
their walls sampled, a tenth of the points on the ground; default 5 million points over about
1 km x 1 km, 10 m high) written as a binary PLY with open3d, with some noise and strays so that
the outlier removal has work to do. ``viscover scene build CLOUD.ply --out BUNDLE --up 0,0,1
--metres-per-unit 1`` then runs in a fresh process; its wall time and peak resident memory are
printed, and with ``--profile FILE`` py-spy samples it (raw collapsed stacks in FILE, and the
share of samples per stage printed).

    .venv/bin/python benchmarks/scene_build.py [--points 5e6] [--profile prof.txt] [--json out]
"""

import argparse
import collections
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from viscover_ros.bench import scale_scene  # noqa: E402

TARGET_S = 60.0  # [s] issue 9: a 5-million-point cloud built in at most this
STAGES = (  # py-spy frames naming each stage of a build, checked in order on each stack
    ('read the cloud (open3d)', ('read_point_cloud', 'read_ply', 'read_reconstruction')),
    ('outlier removal (open3d)', ('remove_outliers',)),
    ('occupancy footprint (hull)', ('footprint_mask',)),
    ('occupancy counts', ('build_occupancy',)),
    ('alignment', ('align (viscover_ros/scene/align.py',)),
    ('write the bundle', ('write_bundle', 'save (viscover_ros/scene/model.py')),
    ('scene info', ('info (viscover_ros/scene/model.py',)),
    ('crop, grid', ('finish_scene',)),
    ('imports', ('<module>',)),
)


def city_cloud(n_points, seed, path):
    """Write a city-district cloud of ``n_points`` points as a binary PLY; return its figures."""
    import open3d as o3d

    scene = scale_scene(int(n_points), 2 * int(n_points), seed, layers=10)
    rng = np.random.default_rng(seed)
    pts = scene.points + rng.normal(0.0, 0.02, scene.points.shape)  # [m] reconstruction noise
    strays = rng.uniform(pts.min(axis=0) - 50.0, pts.max(axis=0) + 50.0, (len(pts) // 1000, 3))
    pts = np.vstack([pts, strays])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    o3d.io.write_point_cloud(str(path), cloud, write_ascii=False)
    return {'points': int(len(pts)), 'strays': int(len(strays)),
            'extent_m': [float(v) for v in pts.max(axis=0) - pts.min(axis=0)],
            'bytes': path.stat().st_size}


def summarise(path):
    """Return {stage: share of samples} of a py-spy raw profile."""
    counts = collections.Counter()
    for line in Path(path).read_text(errors='replace').splitlines():
        stack, _, n = line.rpartition(' ')
        if not n.isdigit():
            continue
        stage = 'other'
        for name, needles in STAGES:
            if any(x in stack for x in needles):
                stage = name
                break
        counts[stage] += int(n)
    total = sum(counts.values())
    return {'samples': total, **{k: v / total for k, v in counts.most_common()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--points', type=float, default=5e6)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--profile', metavar='FILE', help='py-spy raw stacks of the build here')
    ap.add_argument('--json', help='write the figures here')
    args = ap.parse_args(argv)
    out = {'target_s': TARGET_S, 'load_average_start': os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix='viscover_build_') as work:
        work = Path(work)
        ply = work / 'district.ply'
        t = time.perf_counter()
        out['cloud'] = city_cloud(args.points, args.seed, ply)
        print(f'wrote {out["cloud"]["points"]} points ({out["cloud"]["bytes"] / 2**20:.0f} MB '
              f'PLY) in {time.perf_counter() - t:.1f} s')
        cmd = [sys.executable, '-m', 'viscover_ros.cli', 'scene', 'build', str(ply), '--out',
               str(work / 'bundle'), '--up', '0,0,1', '--metres-per-unit', '1']
        if args.profile:
            spy = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
            cmd = [spy, 'record', '--rate', '50', '--format', 'raw', '--output',
                   str(args.profile), '--'] + cmd
        t = time.perf_counter()
        done = subprocess.run(['/usr/bin/time', '-f', 'peak_kb=%M'] + cmd, capture_output=True,
                              text=True, cwd=ROOT)
        wall = time.perf_counter() - t
        if done.returncode != 0:
            print(done.stdout[-2000:], done.stderr[-2000:], file=sys.stderr)
            return 1
        peak = [line for line in done.stderr.splitlines() if line.startswith('peak_kb=')]
        out['build_s'] = wall
        out['peak_mb'] = int(peak[-1].split('=')[1]) / 1024 if peak else None
        out['cli_output'] = done.stdout.strip().splitlines()
        print('\n'.join(out['cli_output']))
        print(f'scene build: {wall:.1f} s wall (target <= {TARGET_S:.0f} s: '
              f'{"met" if wall <= TARGET_S else "NOT met"}), peak memory '
              f'{out["peak_mb"]:.0f} MB')
        if args.profile:
            out['profile'] = summarise(args.profile)
            for k, v in out['profile'].items():
                if k != 'samples':
                    print(f'  {100 * v:5.1f}%  {k}')
    out['load_average_end'] = os.getloadavg()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
