"""Build the self-contained HTML page of one run, or of two runs side by side.

What a page holds, per run (see assets/viewer.js for how it is drawn):
- the scene points, at most ``max_points`` of them (a seeded uniform subsample: the eye sees
  density, not individual points), quantised to uint16 over their bounding box (< 2 mm on a
  100 m scene);
- the occupancy grid (where robots can drive) as one byte per cell;
- the timeline of sim.timeline: the voxels ever full with the step at which each appears, the
  changes of their coverage psi, and per step |F u E|, |F|, mean psi and the team distance;
- every observation's pose and robot (the camera frustums), each robot's trajectory with, per
  vertex, the step by which it was driven: trajectory.csv (headless runs), the ground truth of the
  bag (ROS runs recorded with --record), or straight lines between the views (neither);
- metrics.json as it is (every key, so metrics added later show up too);
- a decentralised run's team (view.team): each robot's own map as a timeline of its own, and
  the pairs of robots in radio contact at each step.

The arrays are packed into one blob (gzip, base64) that the page inflates with the browser's
DecompressionStream; three.js and the viewer are inlined the same way and loaded as ES modules
from blob: URLs through an import map, so the page works from file:// with no network, and its
Content-Security-Policy forbids any request.
"""

import base64
from dataclasses import dataclass
import gzip
import html
import json
import math
from pathlib import Path
import re

import numpy as np

from viscover_ros.core import params as P
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.scene.model import Scene
from viscover_ros.sim.timeline import build_timeline, MAX_CHANGES, MAX_VOXELS
from viscover_ros.util import atomic, outputs
from viscover_ros.util.errors import ViscoverError
from viscover_ros.view.inputs import check_metrics, csv_lines, ViewError
from viscover_ros.view.packing import Blob, pack_team, pack_timeline, uint_kind
from viscover_ros.view.team import read_team
from viscover_ros.view.trajectories import (
    trajectories_from_bag,
    trajectories_from_csv,
    trajectories_from_views,
)

HERE = Path(__file__).resolve().parent
VENDOR = HERE / 'vendor' / 'three'
ASSETS = HERE / 'assets'
GENERATOR = 'viscover view'  # the page's <meta name="generator">: marks pages viscover wrote
MAX_POINTS = 200_000  # scene points drawn at most
MODULES = {  # import-map name -> file; three.module.js imports its core by a relative name
    'three/core': VENDOR / 'three.core.js',
    'three': VENDOR / 'three.module.js',
    'three/addons/controls/OrbitControls.js': VENDOR / 'OrbitControls.js',
    'viscover/viewer': ASSETS / 'viewer.js',
}
CORE_IMPORT = "from './three.core.js'"  # rewritten to the import-map name 'three/core'


# ------------------------------------------------------------------------------- reading

def read_metrics(folder):
    """Return metrics.json of a run folder as a dict, the fields the page reads checked
    (view.inputs; a ViewError of one line naming the file and the field if bad)."""
    path = Path(folder) / 'metrics.json'
    if not Path(folder).is_dir():
        raise ViewError(f'{folder}: no such run folder')
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        if (Path(folder) / 'robot_0' / 'metrics.json').is_file():
            raise ViewError(f"{path}: missing: a decentralised launch writes each robot's files "
                            f'in {Path(folder) / "robot_<i>"} (view one of them)') from None
        raise ViewError(f'{path}: missing (not a run folder?)') from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ViewError(f'{path}: not valid JSON ({" ".join(str(exc).split())})') from None
    return check_metrics(path, doc)


def read_observations(folder, robots):
    """Return (rows (K, 6) float64: robot, step, x, y, yaw, distance_m) of observations.csv.

    robot: an integer from 0 to robots - 1; step: an integer >= 0; the others finite.
    """
    from viscover_ros.runs.files import OBSERVATIONS_HEADER

    path = Path(folder) / 'observations.csv'
    rows = []
    for line, row in csv_lines(path, OBSERVATIONS_HEADER, 'missing (not a run folder?)'):
        try:
            values = [float(v) for v in row]
        except ValueError:
            values = []
        if len(values) != 6 or not all(map(math.isfinite, values)) \
                or not 0 <= values[0] < robots or values[1] < 0 \
                or not (values[0].is_integer() and values[1].is_integer()):
            raise ViewError(f'{path}, line {line}: expected robot,step,x,y,yaw,'
                            f'distance_m with finite numbers, a robot below {robots} '
                            f'and a step >= 0 (both integers)')
        rows.append(values)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 6)


def find_scene(folder, metrics, scene=None):
    """Return the scene bundle folder of a run: ``scene`` if given, else the one metrics.json
    names (as written, then beside the run folder, then under maps/)."""
    if scene is not None:
        return resolve_scene(scene)
    names = [n for n in (metrics.get('scene'), metrics['params'].get('scene')) if n]
    tried = []
    for name in names:
        candidates = [Path(name), Path(folder).resolve().parent / name]
        for c in candidates:
            if (c / 'scene.yaml').is_file():
                return c
        try:
            return resolve_scene(name)
        except ViscoverError:
            tried.append(str(name))
    raise ViewError(f'{Path(folder) / "metrics.json"}: its scene '
                    f'{" or ".join(tried) or "(none named)"} is not found; give --scene')


def effective_params(metrics):
    """Return the run's parameters: the schema's defaults overridden by metrics.json's."""
    return {**P.defaults(), **{k: v for k, v in metrics['params'].items() if k in P.BY_NAME}}


# ------------------------------------------------------------------------------- packing

def _lut():
    """Return the coverage colour map as 256 x (r, g, b) bytes: the topics' own colours."""
    from viscover_ros.ros.convert import coverage_rgb

    rgb = coverage_rgb(np.linspace(0.0, 1.0, 256))
    return np.stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255], axis=1).ravel().tolist()


def _json_safe(value):
    """Return metrics values with non-finite floats as None (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


@dataclass
class Run:
    """A run folder as the page shows it.

    obs: (K, 6) float64 rows of observations.csv; trajectories: {robot: (xy (T, 2), step (T,))};
    timeline: sim.timeline.Timeline of the replay on ``scene``; team: a decentralised run's
    view.team.TeamView (None: a central run).
    """

    label: str
    metrics: dict
    params: dict
    robots: int
    obs: np.ndarray
    scene_dir: Path
    scene: Scene
    timeline: object
    trajectories: dict
    trajectory_source: str
    notes: list
    team: object = None


def read_run(folder, scene_dir=None, max_voxels=MAX_VOXELS, max_changes=MAX_CHANGES):
    """Read a run folder, replay its observations on its scene; return a Run."""
    folder = Path(folder)
    metrics = read_metrics(folder)
    params = effective_params(metrics)
    robots = int(metrics.get('robots') or params['robots'])
    obs = read_observations(folder, robots)
    scene_dir = find_scene(folder, metrics, scene_dir)
    scene = Scene.load(scene_dir)
    team, notes, described = read_team(folder, metrics, params, scene, obs, robots,
                                       max_voxels, max_changes)
    timeline = build_timeline(scene, params, obs[:, 2:5], max_voxels, max_changes,
                              observations=described)
    observed, full = int(timeline.observed[-1]), int(timeline.full[-1])
    if (observed, full) != (metrics.get('voxels_observed'), metrics.get('voxels_full')):
        notes.append(f'replaying observations.csv on {scene_dir} gives {observed} voxels '
                     f'observed and {full} full, metrics.json says '
                     f'{metrics.get("voxels_observed")} and {metrics.get("voxels_full")}: is '
                     f"this the run's scene?")
    fusion_step = {(int(r), int(s)): k for k, (r, s) in enumerate(obs[:, :2], start=1)}
    source = 'straight lines between the views'
    traj = None
    if (folder / 'trajectory.csv').is_file():
        try:
            traj = trajectories_from_csv(folder / 'trajectory.csv', fusion_step)
            source = 'trajectory.csv'
        except (ViewError, OSError, UnicodeDecodeError) as exc:
            notes.append(f'trajectories: {exc}; drawn as straight lines between the views')
    elif (folder / 'bag' / 'metadata.yaml').is_file():
        try:
            traj = trajectories_from_bag(folder / 'bag', robots, fusion_step)
            source = "the bag's /robot_<i>/ground_truth"
        except ViewError as exc:
            notes.append(f'trajectories: {exc}; drawn as straight lines between the views')
    if traj is None:
        traj = trajectories_from_views(obs, fusion_step)
    return Run(str(folder), metrics, params, robots, obs, Path(scene_dir), scene, timeline,
               traj, source, notes, team)


def pack_run(run, blob, max_points=MAX_POINTS):
    """Pack a Run's arrays into ``blob``; return the run's JSON part (dict)."""
    obs, timeline, scene, metrics, params = run.obs, run.timeline, run.scene, run.metrics, \
        run.params
    # team distance after each step: the sum of each robot's odometer at its latest view
    latest = np.zeros(run.robots)
    team = np.zeros(len(obs) + 1)
    for k, row in enumerate(obs, start=1):
        latest[int(row[0])] = row[5]
        team[k] = latest.sum()
    points = scene.points
    if len(points) > max_points:
        keep = np.sort(np.random.default_rng(0).choice(len(points), max_points, replace=False))
        points = points[keep]
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    quantised = np.rint((points - lo) / span * 65535.0)
    occ = scene.occupancy
    g = scene.grid
    arrays = {
        'points': blob.add(quantised, 'u2', shuffle=True),
        'occupancy': blob.add(occ.cells, 'i1'),
        'obs_pose': blob.add(obs[:, 2:5], 'f4', shuffle=True),
        'obs_robot': blob.add(obs[:, 0], uint_kind(obs[:, 0])),
        'obs_step': blob.add(obs[:, 1], uint_kind(obs[:, 1])),
        'team_distance': blob.add(team, 'f4', shuffle=True),
    }
    timeline_meta, timeline_arrays = pack_timeline(timeline, blob)
    arrays.update(timeline_arrays)
    trajectories = [{'robot': int(r), 'xy': blob.add(xy, 'f4', shuffle=True),
                     'step': blob.add(step, 'u4', shuffle=True)}
                    for r, (xy, step) in sorted(run.trajectories.items())]
    return {
        'label': run.label,
        'kind': 'ros' if metrics.get('engine') == 'ros' else 'headless',
        'metrics': _json_safe({k: v for k, v in metrics.items()
                               if k not in ('per_robot', 'params')}),
        'per_robot': _json_safe(metrics.get('per_robot') or []),
        'params': _json_safe(metrics['params']),
        'robots': run.robots,
        'camera': {'fov_deg': params['fov_deg'], 'delta_min': params['delta_min'],
                   'delta_max': params['delta_max'], 'height': params['camera_height']},
        'lim_cov': params['lim_cov'],
        'scene': {'folder': str(run.scene_dir), 'id': str(run.scene_dir.resolve()),
                  'source': scene.source, 'points_total': int(len(scene.points)),
                  'points_shown': int(len(points)), 'voxel_size': g.size,
                  'origin': list(map(float, g.origin)), 'dims': list(map(int, g.dims)),
                  'points_lo': lo.tolist(), 'points_span': span.tolist(),
                  'occupancy': {'origin': list(map(float, occ.origin)),
                                'resolution': float(occ.resolution),
                                'shape': list(map(int, occ.cells.shape))}},
        'timeline': timeline_meta,
        'trajectory_source': run.trajectory_source,
        'notes': run.notes,
        'arrays': arrays,
        'trajectories': trajectories,
        'team': pack_team(run.team, blob),
    }


def budget_run(scene, metrics, params, steps=2000, robots=16, seed=0):
    """Return a Run that fills every budget: MAX_VOXELS voxels, MAX_CHANGES changes over
    ``steps`` views, 20,000 trajectory vertices per robot (random values, seeded).

    No replay gives such a run on today's scenes; it bounds the page viscover view can write
    for ``scene`` (the size test and benchmarks/view.py use it).
    """
    from viscover_ros.core.fusion import CoverageMap
    from viscover_ros.sim.timeline import Timeline

    rng = np.random.default_rng(seed)
    n = min(MAX_VOXELS, scene.grid.n_voxels)
    voxel = np.sort(rng.choice(scene.grid.n_voxels, n, replace=False))
    first = np.sort(rng.integers(1, steps + 1, n)).astype(np.int32)
    voxel = voxel[np.lexsort((voxel, first))]
    per = np.diff(np.r_[0, np.sort(rng.integers(0, MAX_CHANGES, steps - 1)), MAX_CHANGES])
    slots = np.concatenate([np.sort(rng.choice(n, k, replace=False)) for k in per])
    timeline = Timeline(
        steps, 1, np.asarray(scene.grid.origin, dtype=np.float64), scene.grid.size,
        scene.grid.dims, np.sort(rng.integers(0, scene.grid.n_voxels, steps + 1)),
        np.sort(rng.integers(0, n, steps + 1)), rng.uniform(0.0, 1.0, steps + 1), voxel, first,
        rng.integers(0, 256, n).astype(np.uint8), np.arange(1, steps + 1, dtype=np.int32),
        np.r_[0, np.cumsum(per)], slots.astype(np.int32),
        rng.integers(0, 256, MAX_CHANGES).astype(np.uint8), CoverageMap(1))
    lo, hi = scene.points.min(axis=0), scene.points.max(axis=0)
    obs = np.column_stack([rng.integers(0, robots, steps), np.arange(steps),
                           rng.uniform(lo[0], hi[0], steps), rng.uniform(lo[1], hi[1], steps),
                           rng.uniform(-np.pi, np.pi, steps), np.arange(steps, dtype=np.float64)])
    traj = {r: (rng.uniform(lo[:2], hi[:2], (20000, 2)),
                np.sort(rng.integers(0, steps + 1, 20000))) for r in range(robots)}
    return Run('budget', metrics, params, robots, obs, Path(metrics.get('scene', '.')), scene,
               timeline, traj, 'synthetic', [])


# ----------------------------------------------------------------------------- the page

def _b64gz(data):
    return base64.b64encode(gzip.compress(data, compresslevel=9, mtime=0)).decode('ascii')


def _script_json(obj):
    """Return JSON that is safe inside a <script> element ('<', '>' and '&' escaped)."""
    text = json.dumps(obj, separators=(',', ':'), allow_nan=False)
    return text.replace('<', '\\u003c').replace('>', '\\u003e').replace('&', '\\u0026')


def modules():
    """Return {import-map name: JavaScript text} of three.js and the viewer."""
    out = {}
    for name, path in MODULES.items():
        text = path.read_text(encoding='utf-8')
        if name == 'three':
            if CORE_IMPORT not in text:
                raise ViewError(f'{path}: does not import {CORE_IMPORT} (a new three.js layout?)')
            text = text.replace(CORE_IMPORT, "from 'three/core'")
        out[name] = text
    return out


def build_page(folders, scene=None, max_points=MAX_POINTS, max_voxels=MAX_VOXELS,
               max_changes=MAX_CHANGES):
    """Return (html text, list of run payloads) of the page of one or two run folders.

    scene: a scene bundle for every run (default: the one each metrics.json names).
    """
    return page_of([read_run(f, scene, max_voxels, max_changes) for f in folders], max_points)


def page_of(runs, max_points=MAX_POINTS):
    """Return (html text, list of run payloads) of the page of Runs."""
    blob = Blob()
    folders = [r.label for r in runs]
    runs = [pack_run(r, blob, max_points) for r in runs]
    version = json.loads((VENDOR / 'MANIFEST.json').read_text())['version']
    data = {'version': 1, 'generator': GENERATOR, 'three': version, 'lut': _lut(),
            'runs': runs}
    payload = {'modules': {name: _b64gz(text.encode('utf-8'))
                           for name, text in modules().items()},
               'blob': base64.b64encode(blob.packed()).decode('ascii')}
    title = ' vs '.join(Path(f).name or str(f) for f in folders)
    fields = {'TITLE': html.escape(f'viscover: {title}'), 'GENERATOR': GENERATOR,
              'CSS': (ASSETS / 'viewer.css').read_text(encoding='utf-8'),
              'DATA': _script_json(data), 'PAYLOAD': _script_json(payload)}
    template = (ASSETS / 'page.html').read_text(encoding='utf-8')
    # one pass, so that a value holding '{{...}}' (a folder name, say) is left as it is
    page = re.sub(r'\{\{([A-Z]+)\}\}', lambda m: fields[m.group(1)], template)
    return page, runs


def written_by_viscover(path):
    """Return True when ``path`` is a page `viscover view` wrote (its generator mark)."""
    try:
        with open(path, 'rb') as f:
            head = f.read(4096)
    except OSError:
        return False
    return f'<meta name="generator" content="{GENERATOR}">'.encode() in head


def write_page(text, out):
    """Write the page to ``out`` atomically; refuse to replace a file viscover did not write."""
    out = Path(out)
    if out.is_dir():
        raise ViewError(f'{out}: is a folder (give a file name, e.g. {out / "view.html"})')
    if out.exists() and not out.is_file():  # a device or a pipe: reading it could block
        raise ViewError(f'{out}: is not a regular file; not replacing it (choose another --out)')
    if out.exists() and not written_by_viscover(out):
        raise ViewError(f'{out}: exists and is not a page viscover view wrote; not replacing it '
                        f'(choose another --out)')
    if not out.parent.is_dir():
        raise ViewError(f'{out.parent}: no such folder')
    try:
        atomic.write_text(out, text)
        outputs.record(out)  # a page in a run folder is the run folder's: replaced with it
    except OSError as exc:
        raise ViewError(f'{out}: cannot write ({exc.strerror or exc})') from None
    return out
