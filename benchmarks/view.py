#!/usr/bin/env python3
"""The pages of viscover view: size, build time, and load and seek times in headless Chromium.

Three runs: the piazza (2 coordinated robots, 100 m batteries, seed 0), the benchmark's
synthetic 1e6-voxel town (4 robots, 100 m, seed 1), and the budget case (page.budget_run: every
decimation budget used on the town, the largest page viscover view writes). Each beside its
baseline, measured in the same run:

- size: the same content written plainly (every array as JSON numbers, all the points at mm
  precision, three.js as base64 data: URLs in the import map);
- load: from navigation to the first frame drawn, against a page of the same modules whose
  viewer only draws an empty scene (the floor: decoding three.js and starting WebGL).

Chromium renders with SwiftShader (WebGL on the CPU: there is no GPU here), so frame times are
far above a desktop's; they compare the pages with each other, not with a user's machine.

    .venv/bin/python benchmarks/view.py [--no-browser] [--json out.json]
"""

import argparse
import base64
import gzip
import json
from pathlib import Path
import re
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from viscover_ros.core import params as P  # noqa: E402
from viscover_ros.runs.files import write_run  # noqa: E402
from viscover_ros.scene.model import Scene  # noqa: E402
from viscover_ros.sim.episode import run_episode  # noqa: E402
from viscover_ros.view import page as V  # noqa: E402

EMPTY_VIEWER = """import * as THREE from 'three';
export function start() {
  const r = new THREE.WebGLRenderer({antialias: true});
  r.setSize(innerWidth, innerHeight); document.body.append(r.domElement);
  r.render(new THREE.Scene(), new THREE.PerspectiveCamera());
  const times = window.viscoverTimes || {};
  requestAnimationFrame(() => requestAnimationFrame(() => {
    times.drawn = performance.now();
    window.viscover = {ready: true, times};
  }));
}
"""


def make_runs(work):
    """Write the piazza and town run folders under ``work``; return [(name, folder)]."""
    from viscover_ros.bench import scale_scene

    out = []
    piazza = Scene.load(ROOT / 'maps' / 'piazza')
    town = scale_scene(1_000_000, 1_000_000)
    town.save(work / 'town')
    for name, scene, folder, robots, seed in (('piazza', piazza, ROOT / 'maps' / 'piazza', 2, 0),
                                              ('1e6 town', town, work / 'town', 4, 1)):
        params = P.resolve(overrides={'robots': robots, 'seed': seed, 'max_travel': 100.0,
                                      'scene': str(folder)})
        result = run_episode(scene, params)
        result.metrics['scene'] = str(folder)
        run = work / name.replace(' ', '_')
        write_run(run, result)
        out.append((name, run))
    return out


def plain_size(run):
    """Return the bytes of the run's content written plainly (the size baseline)."""
    tl = run.timeline
    doc = {'points': np.round(run.scene.points, 3).tolist(), 'obs': run.obs.tolist(),
           'observed': tl.observed.tolist(), 'full': tl.full.tolist(),
           'mean_coverage': [None if np.isnan(v) else v for v in tl.mean_coverage.tolist()],
           'voxel': tl.voxel.tolist(), 'first': tl.first.tolist(),
           'first_psi': (tl.first_psi / 255).round(4).tolist(),
           'changes': [[tl.change_slot[a:b].tolist(), (tl.change_psi[a:b] / 255).round(4).tolist()]
                       for a, b in zip(tl.change_offsets[:-1], tl.change_offsets[1:])],
           'trajectories': {r: [xy.round(3).tolist(), s.tolist()]
                            for r, (xy, s) in run.trajectories.items()},
           'metrics': run.metrics}
    modules = sum(len('data:text/javascript;base64,') + len(base64.b64encode(t.encode()))
                  for t in V.modules().values())
    return len(json.dumps(doc).encode()) + modules


def empty_page(page):
    """Return ``page`` with its viewer replaced by one that draws an empty scene."""
    payload_re = re.compile(r'(<script id="viscover-payload" type="application/json">)(.*?)'
                            r'(</script>)', re.S)
    payload = json.loads(payload_re.search(page).group(2))
    payload['modules']['viscover/viewer'] = base64.b64encode(
        gzip.compress(EMPTY_VIEWER.encode(), mtime=0)).decode()
    payload['blob'] = base64.b64encode(gzip.compress(b'', mtime=0)).decode()
    return payload_re.sub(lambda m: m.group(1) + V._script_json(payload) + m.group(3), page)


def measure_browser(path, browser):
    """Return (load to first frame [s], seek to step 1 [s], seek to the end [s])."""
    browser.open(path, timeout=600)
    drawn = browser.evaluate('window.viscover.times.drawn') / 1000.0
    seeks = []
    for target in ('1', 'Number(window.viscover.slider.max)'):
        if browser.evaluate('!!window.viscover.seek'):
            t = time.monotonic()
            browser.evaluate(f'window.viscover.seek({target})')
            browser.frame()
            seeks.append(time.monotonic() - t)
    return drawn, *(seeks or [float('nan'), float('nan')])


def main(argv=None):
    """Measure every page; print the table; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--no-browser', action='store_true', help='sizes and build times only')
    parser.add_argument('--json', metavar='OUT', help='write the figures as JSON')
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix='viscover-view-bench-') as tmp:
        work = Path(tmp)
        runs = make_runs(work)
        cases = []
        for name, folder in runs:
            t = time.perf_counter()
            run = V.read_run(folder)
            page, _ = V.page_of([run])
            cases.append((name, run, page, time.perf_counter() - t))
        town = cases[1][1]
        t = time.perf_counter()
        budget = V.budget_run(town.scene, town.metrics, town.params)
        cases.append(('1e6 town, every budget', budget, V.page_of([budget])[0],
                      time.perf_counter() - t))
        browser = None
        if not args.no_browser:
            from viscover_ros.view.chromium import Browser
            browser = Browser(command_timeout=900.0).__enter__()
        try:
            for name, run, page, build in cases:
                path = work / f'{len(rows)}.html'
                path.write_text(page)
                row = {'case': name, 'views': run.timeline.steps,
                       'voxels': int(len(run.timeline.voxel)),
                       'changes': int(len(run.timeline.change_slot)),
                       'points': int(min(len(run.scene.points), V.MAX_POINTS)),
                       'size_mb': len(page.encode()) / 1e6,
                       'plain_mb': plain_size(run) / 1e6, 'build_s': build}
                if browser is not None:
                    row['load_s'], row['seek_1_s'], row['seek_end_s'] = \
                        measure_browser(path, browser)
                    empty = work / f'{len(rows)}_empty.html'
                    empty.write_text(empty_page(page))
                    row['empty_load_s'] = measure_browser(empty, browser)[0]
                rows.append(row)
        finally:
            if browser is not None:
                browser.close()
    head = ('| page | views | voxels drawn | psi changes | points | size / plain [MB] | build [s]'
            + (' | load / empty page [s] | seek to step 1, to the end [s]' if rows and
               'load_s' in rows[0] else '') + ' |')
    print(head)
    print('|' + '---|' * (head.count('|') - 1))
    for r in rows:
        line = (f"| {r['case']} | {r['views']} | {r['voxels']:,} | {r['changes']:,} | "
                f"{r['points']:,} | {r['size_mb']:.1f} / {r['plain_mb']:.1f} | {r['build_s']:.1f}")
        if 'load_s' in r:
            line += (f" | {r['load_s']:.1f} / {r['empty_load_s']:.1f} | {r['seek_1_s']:.2f}, "
                     f"{r['seek_end_s']:.2f}")
        print(line + ' |')
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
