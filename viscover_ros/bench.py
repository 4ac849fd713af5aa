"""`viscover bench`: the fast path's figures, each beside a plain baseline run alongside.

The baseline is benchmarks/baseline.py, a straightforward implementation of SPEC.md (per
candidate, every voxel centre tested against the view cone with arccos; a Python loop per
point for the descriptor; a dict per voxel for the fusion). For every scene the benchmark
measures

1. observation integration: visible points per second through the descriptor (eq. 8) and the
   fusion (eq. 9), on observations taken from random free poses of the scene;
2. one next-goal decision on the paper's local grid (21 x 21 cells x 8 headings) and on the
   whole map (every free cell x 8 headings), each right after a new observation was fused:
   milliseconds per decision and candidates per second;
3. one headless episode (2 robots, coordinated): wall time;

and, in a fresh subprocess each, 4. the peak resident memory of a 1e6-voxel, 1e6-point scene.
Figures are medians of repeated runs (time.perf_counter). A baseline too slow to run whole is
timed on a seeded random sample of candidates (always including the fast path's choice), and
its decision time is extrapolated from its candidates per second; the table says so. Every run
also checks that both sides agree: the fused maps (n, psi, E), every evaluated candidate's
reward (to 1e-9 of the largest reward) and the chosen goal (the same, or tied within that
tolerance). Timings are printed, never judged by a test.

``--series`` adds synthetic scenes of growing size (1e4 .. 4e6 points and voxels) and
``--plot`` draws how each cost grows (log-log, PNG and SVG).
"""

from dataclasses import asdict, dataclass, field
import importlib.util
import json
import math
import os
from pathlib import Path
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

from viscover_ros import procs
from viscover_ros.core import atomic, outputs, params as P
from viscover_ros.core.errors import ViscoverError
from viscover_ros.core.grid import FREE, OCCUPIED, OccupancyGrid, VoxelGrid

AGREEMENT_TOL = 1e-9  # rewards agree to this fraction of the largest reward
MAP_TOL = 1e-9  # fused psi agree to this (the fast sums are fixed point, 2^-33 per observation)
PAPER_LOCAL_CELLS = 21  # the paper's local grid side [cells]
BAL_PROBLEMS = {'trafalgar': 'trafalgar/problem-21-11315-pre.txt.bz2',
                'dubrovnik': 'dubrovnik/problem-16-22106-pre.txt.bz2'}
DEFAULT_SCENES = ('piazza', 'trafalgar', 'dubrovnik', 'synthetic:1e6')
QUICK_SCENES = ('piazza',)
SERIES = ((10_000, 10_000), (100_000, 100_000), (1_000_000, 1_000_000), (4_000_000, 4_000_000))
QUICK_SERIES = ((10_000, 10_000), (100_000, 100_000))
MEMORY_SCENE = (1_000_000, 1_000_000)  # (points, voxels) of the memory figure
QUICK_MEMORY_SCENE = (100_000, 100_000)
PAPER_GRID_STRATEGIES = ('coordinated', 'uncoordinated', 'random')
PAPER_GRID_ROBOTS = (1, 2, 3, 4)  # as config/experiments/paper.yaml
PAPER_GRID_REPETITIONS = 10
SYNTH_LAYERS = 20  # voxel layers of the synthetic scale scenes (z from -1 m to 19 m)
SYNTH_BUILDING_COVER = 0.2  # share of the ground under buildings
MB = 2**20

TARGET_MAP_MS_TRAFALGAR = 20.0  # whole-map decision on Trafalgar [ms]
TARGET_MAP_MS_1E6 = 300.0  # whole-map decision on a 1e6-voxel scene [ms]
TARGET_LOCAL_SPEEDUP = 100.0  # local-grid decision, times faster than the baseline
TARGET_INTEGRATION = 5e6  # visible points per second
TARGET_MEMORY_MB = 300.0  # peak resident memory of the 1e6-voxel, 1e6-point scene [MB]
TARGET_PAPER_GRID_S = 600.0  # the paper grid of issue 4, headless [s]


@dataclass
class Config:
    """How much work each measurement does."""

    repeat: int = 5  # timed runs of each fast figure (median)
    observations: int = 20  # observations fused per scene
    local_sample: int = 300  # baseline candidates timed when the local grid is too slow whole
    map_sample: int = 200  # baseline candidates timed for the whole map
    baseline_budget: float = 30.0  # run a baseline decision whole when it takes less [s]
    timing_budget: float = 20.0  # stop repeating a measurement after this long [s]
    memory_scene: tuple = MEMORY_SCENE
    memory_observations: int = 30
    series: tuple = SERIES
    seed: int = 0

    @classmethod
    def quick(cls):
        """Return the short configuration for CI (a few seconds)."""
        return cls(repeat=2, observations=6, local_sample=40, map_sample=20,
                   baseline_budget=0.0, timing_budget=3.0, memory_scene=QUICK_MEMORY_SCENE,
                   memory_observations=10, series=QUICK_SERIES)


@dataclass
class Figure:
    """One row of the table. ratio > 1 means the fast path is better by that factor."""

    key: str
    label: str
    unit: str
    fast: float
    baseline: float
    ratio: float
    target: str = ''
    met: bool | None = None
    note: str = ''
    extra: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------ plumbing

def load_baseline():
    """Return the benchmarks/baseline.py module (the source tree's; it is not installed)."""
    from viscover_ros.resources import package_root

    candidates = [package_root() / 'benchmarks' / 'baseline.py',
                  Path(__file__).resolve().parent.parent / 'benchmarks' / 'baseline.py']
    for path in candidates:
        if path.is_file():
            spec = importlib.util.spec_from_file_location('viscover_benchmarks_baseline', path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    raise ViscoverError('benchmarks/baseline.py not found: run viscover bench from the source '
                        'tree')


def bal_dir():
    """Return the folder of the BAL problems (VISCOVER_BAL_DIR, else ../shared/data/bal)."""
    from viscover_ros.resources import package_root

    env = os.environ.get('VISCOVER_BAL_DIR')
    if env:
        return Path(env)
    return package_root().parent / 'shared' / 'data' / 'bal'


def median_time(fn, repeat, budget, setup=None):
    """Return (median [s], all runs [s]) of ``fn()`` run ``repeat`` times (at least once).

    setup: called before each run, untimed; its result is passed to fn. Stops early once the
    runs have taken ``budget`` seconds.
    """
    runs = []
    spent = 0.0
    for _ in range(max(1, repeat)):
        arg = setup() if setup is not None else None
        t = time.perf_counter()
        fn(arg) if setup is not None else fn()
        dt = time.perf_counter() - t
        runs.append(dt)
        spent += dt
        if spent > budget:
            break
    return statistics.median(runs), runs


def _vm_peak_mb():
    """Return this process's peak resident memory [MB] (VmHWM, else ru_maxrss)."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) * 1024 / MB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / MB


# -------------------------------------------------------------------------------- scenes

def scale_scene(n_points, n_voxels, seed=0, voxel_size=1.0):
    """Return a synthetic Scene of about ``n_voxels`` voxels and exactly ``n_points`` points.

    A square town: SYNTH_LAYERS voxel layers over a square of side sqrt(n_voxels / layers)
    cells, box buildings (4 m to 14 m wide, 4 m to 17 m high) covering about a fifth of the
    ground with their points on the walls, and a tenth of the points scattered on the ground.
    The occupancy grid is derived as SPEC.md says (more than one point in the 0.3 m to 2 m band
    of a column is an obstacle); every other cell is free. Built without open3d, in seconds.
    """
    rng = np.random.default_rng(seed)
    side = max(8, int(round(math.sqrt(n_voxels / SYNTH_LAYERS))))
    ext = side * voxel_size
    origin = (-ext / 2.0, -ext / 2.0, -1.0)
    grid = VoxelGrid(origin, voxel_size, (side, side, SYNTH_LAYERS))
    n_ground = n_points // 10
    n_walls = n_points - n_ground
    n_build = max(1, int(SYNTH_BUILDING_COVER * ext * ext / 81.0))
    size = rng.uniform(4.0, 14.0, (n_build, 2))
    height = rng.uniform(4.0, 17.0, n_build)
    corner = rng.uniform(origin[0], origin[0] + max(ext - 14.0, 1.0), (n_build, 2))
    perimeter = 2.0 * size.sum(axis=1)
    counts = rng.multinomial(n_walls, perimeter * height / (perimeter * height).sum())
    owner = np.repeat(np.arange(n_build), counts)
    t = rng.uniform(0.0, 1.0, n_walls) * perimeter[owner]  # position along the perimeter
    w, d = size[owner, 0], size[owner, 1]
    x = np.select([t < w, t < w + d, t < 2 * w + d],
                  [t, w, 2 * w + d - t], 0.0) + corner[owner, 0]
    y = np.select([t < w, t < w + d, t < 2 * w + d],
                  [0.0, t - w, d], perimeter[owner] - t) + corner[owner, 1]
    z = rng.uniform(0.0, 1.0, n_walls) * height[owner]
    points = np.empty((n_points, 3))
    points[:n_walls, 0] = x
    points[:n_walls, 1] = y
    points[:n_walls, 2] = z
    points[n_walls:, :2] = rng.uniform(origin[0], origin[0] + ext, (n_ground, 2))
    points[n_walls:, 2] = 0.0
    lo = np.asarray(origin) + 1e-6
    hi = np.asarray(origin) + grid.extent - 1e-6
    np.clip(points, lo, hi, out=points)
    band = points[(points[:, 2] >= 0.3) & (points[:, 2] <= 2.0), :2]
    cell = grid.cell_of(band)
    per_cell = np.bincount(cell[:, 0] * side + cell[:, 1], minlength=side * side)
    cells = np.where(per_cell.reshape(side, side) > 1, OCCUPIED, FREE).astype(np.int8)
    from viscover_ros.core.scene import Scene

    return Scene(points, grid, OccupancyGrid(cells, origin[:2], voxel_size), None,
                 {'source': f'synthetic scale scene, {n_points} points, {grid.n_voxels} voxels,'
                            f' seed {seed}', 'metres_per_unit': 1.0})


MAX_SYNTH_POINTS = 10**8  # a synthetic scale scene's points (24 bytes each)


def _parse_count(text, lo, hi):
    value = float(text)  # ValueError for text that is not a number
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(text)
    return int(value)


def check_scene_spec(spec):
    """Raise ViscoverError (one line) for a --scene value that load_scene could not load.

    Done for every value before the benchmark starts, so that a mistyped last scene does not
    cost the time of measuring the first ones.
    """
    if spec in BAL_PROBLEMS:
        path = bal_dir() / BAL_PROBLEMS[spec]
        if not path.is_file():
            raise ViscoverError(f'{path}: no such BAL problem (set VISCOVER_BAL_DIR)')
    elif spec.startswith('synthetic:'):
        synthetic_sizes(spec)
    elif spec.endswith(('.txt', '.txt.bz2')) and Path(spec).is_file():
        from viscover_ros.core.scene_io import read_bal

        read_bal(spec)  # the reader's checks, before any measurement
    else:
        from viscover_ros.core.scene import Scene
        from viscover_ros.resources import resolve_scene

        Scene.load(resolve_scene(spec))  # the bundle's checks, before any measurement


def synthetic_sizes(spec):
    """Return (points, voxels) of ``synthetic:POINTS[,VOXELS]``, within what fits in memory."""
    from viscover_ros.core.grid import MAX_VOXELS

    sizes = spec.split(':', 1)[1].split(',')
    try:
        if len(sizes) > 2:
            raise ValueError(spec)
        n_points = _parse_count(sizes[0], 10, MAX_SYNTH_POINTS)
        n_voxels = _parse_count(sizes[1], 64, MAX_VOXELS) if len(sizes) > 1 else n_points
        if n_voxels < 64:
            raise ValueError(spec)
    except ValueError:
        raise ViscoverError(f'--scene {spec[:80]!r}: expected synthetic:POINTS[,VOXELS] with '
                            f'10 to {MAX_SYNTH_POINTS:.0e} points and 64 to {MAX_VOXELS} '
                            f'voxels') from None
    return n_points, n_voxels


def load_scene(spec, params):
    """Return (name, Scene) for a bench --scene value.

    spec: ``trafalgar`` or ``dubrovnik`` (built in memory from the BAL problem), a BAL file,
    ``synthetic:POINTS[,VOXELS]`` (a scale scene), or a bundle folder or name under maps/.
    """
    from viscover_ros.core.scene import build_scene, Scene
    from viscover_ros.core.scene_io import read_bal

    if spec in BAL_PROBLEMS:
        path = bal_dir() / BAL_PROBLEMS[spec]
        if not path.is_file():
            raise ViscoverError(f'{path}: no such BAL problem (set VISCOVER_BAL_DIR)')
        return spec, build_scene(read_bal(path), params)
    if spec.startswith('synthetic:'):
        n_points, n_voxels = synthetic_sizes(spec)
        return f'synthetic {n_points:.0e} pts {n_voxels:.0e} vox'.replace('+0', ''), \
            scale_scene(n_points, n_voxels)
    if spec.endswith(('.txt', '.txt.bz2')) and Path(spec).is_file():
        return Path(spec).name.split('.')[0], build_scene(read_bal(spec), params)
    from viscover_ros.resources import resolve_scene

    folder = resolve_scene(spec)
    return folder.name, Scene.load(folder)


def default_scenes(quick):
    """Return the default --scene values (the BAL scenes only when their files are there)."""
    specs = QUICK_SCENES if quick else DEFAULT_SCENES
    return [s for s in specs if s not in BAL_PROBLEMS or (bal_dir() / BAL_PROBLEMS[s]).is_file()]


def observation_poses(scene, k, rng):
    """Return (k, 3) poses (x, y, yaw): random points of free cells of the largest free area.

    Positions are anywhere in the cell and yaws any angle, as robots under odometry noise
    stand; the first pose is where decisions are taken.
    """
    from viscover_ros.core.navigation import Navigator

    nav = Navigator(scene.occupancy)
    if nav.n_components == 0:
        raise ViscoverError(f'{scene.source}: no free cell')
    labels = nav.labels[nav.free]
    cells = np.argwhere(nav.labels == np.bincount(labels).argmax())
    pick = cells[rng.integers(len(cells), size=k)]
    x, y = scene.grid.cell_centre(pick[:, 0], pick[:, 1])
    jitter = rng.uniform(-0.4, 0.4, (k, 2)) * scene.grid.size
    yaw = rng.uniform(-math.pi, math.pi, k)
    return np.column_stack([x + jitter[:, 0], y + jitter[:, 1], yaw])


def _plain_grid(scene):
    g = scene.grid
    return g.origin, g.size, g.dims


# ------------------------------------------------------------------------- measurements

def bench_integration(scene, params, views, cfg, base):
    """Return (fast, baseline, agreement, controller, plain map) of fusing ``views``.

    views: [(pose (3,), visible points (M, 3))]; each side fuses all of them in order, the
    fast one through CoverageController.observe (eq. 8 descriptor, eq. 9 fusion).
    """
    from viscover_ros.core.controller import CoverageController

    points = sum(len(v[1]) for v in views)

    def fuse_all(ctrl):
        for pose, pts in views:
            ctrl.observe(0, pose, pts)

    t_fast, runs = median_time(fuse_all, cfg.repeat, cfg.timing_budget,
                               setup=lambda: CoverageController(scene, params))
    ctrl = CoverageController(scene, params)
    fuse_all(ctrl)

    origin, size, dims = _plain_grid(scene)
    cam = base.PlainCamera.from_params(params)
    centres = base.voxel_centres(origin, size, dims)

    def plain_all(pmap):
        for pose, pts in views:
            c = cam.centre(pose[0], pose[1])
            psi, empty, _ = base.observe(c, base.axis_of(pose[2]), pts, origin, size, dims, cam,
                                         centres)
            pmap.fuse(psi, empty)

    n_voxels = scene.grid.n_voxels
    t_base, base_runs = median_time(plain_all, max(1, cfg.repeat // 2), cfg.timing_budget,
                                    setup=lambda: base.PlainMap(n_voxels))
    pmap = base.PlainMap(n_voxels)
    plain_all(pmap)
    agree = map_agreement(ctrl.team, pmap)
    fast = {'seconds': t_fast, 'runs': runs, 'points': points, 'observations': len(views),
            'points_per_s': points / t_fast, 'us_per_observation': 1e6 * t_fast / len(views)}
    plain = {'seconds': t_base, 'runs': base_runs, 'points_per_s': points / t_base,
             'us_per_observation': 1e6 * t_base / len(views)}
    return fast, plain, agree, ctrl, pmap


def map_agreement(cmap, pmap):
    """Return a dict comparing the fast CoverageMap with the baseline's PlainMap."""
    n_plain = pmap.n()
    same_n = bool(np.array_equal(cmap.n.astype(np.int64), n_plain))
    psi_diff = float(np.max(np.abs(cmap.psi() - pmap.psi()), initial=0.0))
    empty_fast = set(np.flatnonzero(cmap.empty).tolist())
    same_empty = empty_fast == pmap.empty()
    return {'same_n': same_n, 'max_psi_diff': psi_diff, 'same_empty': same_empty,
            'agree': same_n and same_empty and psi_diff <= MAP_TOL}


def bench_decision(scene, params, kind, views, cfg, base, rng):
    """Return the fast and baseline figures of one decision (kind 'local' or 'map')."""
    from viscover_ros.core.controller import CoverageController

    q = dict(params, candidates=kind, local_grid_cells=PAPER_LOCAL_CELLS)
    ctrl = CoverageController(scene, q)
    origin, size, dims = _plain_grid(scene)
    cam = base.PlainCamera.from_params(q)
    pmap = base.PlainMap(scene.grid.n_voxels)
    planner = base.PlainPlanner(origin, size, dims, scene.occupancy.free, q)

    def fuse(k):
        pose, pts = views[k % len(views)]
        ctrl.observe(0, pose, pts)
        psi, empty, _ = base.observe(cam.centre(pose[0], pose[1]), base.axis_of(pose[2]), pts,
                                     origin, size, dims, cam, planner.centres)
        pmap.fuse(psi, empty)

    for k in range(len(views)):
        fuse(k)
    pose = views[0][0]
    # a decision follows a fusion (as in an episode), so each timed run has one new
    # observation in the map: the gain is brought up to date inside the timed call
    step = iter(range(len(views), 10**9))
    decision = None

    def decide(_):
        nonlocal decision
        decision = ctrl.next_goal(0, pose)

    # the first decision of a controller also computes the cached mask spectra of its window
    # shape: reported as the cold time, left out of the median (a controller lives long)
    t0 = time.perf_counter()
    decide(None)
    cold = time.perf_counter() - t0
    t_fast, runs = median_time(decide, cfg.repeat, cfg.timing_budget,
                               setup=lambda: fuse(next(step)))
    if decision is None:
        raise ViscoverError(f'{scene.source}: no candidate from the decision pose')
    fast = {'ms': 1e3 * t_fast, 'runs': runs, 'cold_ms': 1e3 * cold,
            'candidates': decision.candidates,
            'candidates_per_s': decision.candidates / t_fast,
            'goal': [decision.cell[0], decision.cell[1], decision.heading]}

    # the baseline: the same map (its own fusion), its own candidates, per-candidate rewards
    t0 = time.perf_counter()
    gain = pmap.gain(float(q['lim_cov']))
    cands = planner.candidates(pose)
    t_setup = time.perf_counter() - t0
    chosen = (decision.cell[0], decision.cell[1], decision.heading)
    pilot = _sample(cands, min(20, len(cands)), rng, chosen)
    t0 = time.perf_counter()
    planner.decide(gain, pose, pilot)
    per_cand = (time.perf_counter() - t0) / len(pilot)
    whole = kind == 'local' and per_cand * len(cands) <= cfg.baseline_budget
    if whole:
        t0 = time.perf_counter()
        best, best_util, rewards = planner.decide(gain, pose)
        t_base = time.perf_counter() - t0 + t_setup
        evaluated = len(cands)
        note = 'baseline run whole'
    else:
        sample_n = cfg.local_sample if kind == 'local' else cfg.map_sample
        sample = _sample(cands, min(sample_n, len(cands)), rng, chosen)
        t0 = time.perf_counter()
        best, best_util, rewards = planner.decide(gain, pose, sample)
        per_cand = (time.perf_counter() - t0) / len(sample)
        t_base = t_setup + per_cand * len(cands)
        evaluated = len(sample)
        note = (f'baseline timed on {len(sample)} of {len(cands)} candidates (seeded sample '
                f'with the fast choice), decision time extrapolated')
    plain = {'ms': 1e3 * t_base, 'candidates': len(cands), 'evaluated': evaluated,
             'candidates_per_s': evaluated / max(t_base - t_setup, 1e-12) if whole
             else 1.0 / per_cand, 'seconds_per_candidate': (t_base - t_setup) / len(cands),
             'setup_ms': 1e3 * t_setup, 'whole': whole,
             'goal': list(best) if best is not None else None}
    agree = decision_agreement(ctrl, q, pose, decision, planner, gain, rewards, best, best_util,
                               whole, len(cands))
    return fast, plain, agree, note


def _sample(cands, k, rng, must):
    """Return k candidates drawn without replacement (seeded), ``must`` among them if valid."""
    idx = rng.choice(len(cands), size=k, replace=False)
    out = [cands[i] for i in sorted(idx)]
    if must in cands and must not in out:
        out[-1] = must
    return out


def decision_agreement(ctrl, q, pose, decision, planner, gain, rewards, best, best_util, whole,
                       n_cands):
    """Compare every baseline-evaluated candidate's reward with the fast path's, and the goal."""
    fast_gain = ctrl.gain_for(0)
    engine = ctrl.planner.engine
    window = ctrl.planner.window(np.asarray(pose))
    i0, j0 = window[0], window[1]
    fields = engine.fields(fast_gain, window)
    valid = ctrl.planner.valid_cells(np.asarray(pose), window)
    largest = float(np.max(np.abs(fields[:, valid]), initial=0.0)) if valid.any() else 0.0
    worst = 0.0
    for (i, j, h), rew in rewards.items():
        worst = max(worst, abs(fields[h, i - i0, j - j0] - rew))
    rel = worst / largest if largest > 0 else worst
    # the reward tolerance, plus the planner's tie tolerance (a fraction of the largest |util|)
    utils = [float(q['alpha']) * rew - planner.move_cost(pose, c)[0] for c, rew in rewards.items()]
    tol_util = AGREEMENT_TOL * (largest * float(q['alpha'])
                                + max([1.0] + [abs(u) for u in utils]))
    chosen = (decision.cell[0], decision.cell[1], decision.heading)
    same = best == chosen
    if chosen in rewards:
        util_chosen, _, _ = planner.utility(gain, pose, chosen)
        tied = util_chosen >= best_util - tol_util
    else:
        tied = False
    return {'max_reward_diff': worst, 'largest_reward': largest, 'relative_diff': rel,
            'rewards_agree': rel <= AGREEMENT_TOL, 'same_goal': bool(same),
            'goal_agrees': bool(same or tied), 'candidates_compared': len(rewards),
            'candidates_fast': int(decision.candidates), 'candidates_baseline': int(n_cands),
            'same_candidate_count': int(decision.candidates) == int(n_cands), 'whole': whole}


def bench_episode(scene, params, cfg):
    """Return the wall time and tallies of a headless episode (2 robots, coordinated)."""
    from viscover_ros.core.episode import run_episode

    q = dict(params, robots=2, strategy='coordinated', seed=cfg.seed)
    result = None

    def run():
        nonlocal result
        result = run_episode(scene, q)

    t, runs = median_time(run, cfg.repeat, cfg.timing_budget * 2)
    decisions = result.decisions
    return {'seconds': t, 'runs': runs, 'decisions': len(decisions),
            'candidates': int(sum(row[-1] for row in decisions)),
            'observations': len(result.observations)}


def episode_baseline_estimate(ep, local_plain, integ_plain, integ_fast):
    """Return the estimated wall time [s] of the same episode on the baseline."""
    per_cand = local_plain['seconds_per_candidate']
    per_obs = integ_plain['us_per_observation'] * 1e-6
    per_dec = local_plain['setup_ms'] * 1e-3
    return (ep['seconds'] + ep['candidates'] * per_cand + ep['decisions'] * per_dec
            + ep['observations'] * per_obs)


def bench_scene(name, scene, params, cfg, base, log):
    """Return (figures, record) of one scene."""
    rng = np.random.default_rng(cfg.seed)
    from viscover_ros.core.visibility import Camera, PointVisibility

    poses = observation_poses(scene, cfg.observations, rng)
    vis = PointVisibility(scene.points, Camera.from_params(params))
    views = [(pose, scene.points[vis.visible(pose)]) for pose in poses]
    info = {'points': int(len(scene.points)), 'voxels': scene.grid.n_voxels,
            'dims': list(scene.grid.dims), 'free_cells': int(scene.occupancy.free.sum()),
            'source': scene.source}
    log(f'[{name}] {info["points"]} points, {info["voxels"]} voxels {tuple(info["dims"])}, '
        f'{info["free_cells"]} free cells')
    figures = []
    record = {'scene': name, 'info': info}

    fast, plain, agree, _, _ = bench_integration(scene, params, views, cfg, base)
    record['integration'] = {'fast': fast, 'baseline': plain, 'agreement': agree}
    per_obs = fast['points'] / fast['observations']
    ok = fast['points_per_s'] >= TARGET_INTEGRATION
    figures.append(Figure(
        f'integration/{name}', f'integration {name} ({per_obs:.0f} pts/obs)', 'Mpts/s',
        fast['points_per_s'] / 1e6, plain['points_per_s'] / 1e6,
        fast['points_per_s'] / plain['points_per_s'], '>= 5 Mpts/s', ok,
        f'{fast["us_per_observation"]:.0f} us/obs fast, {plain["us_per_observation"]:.0f} us/obs '
        f'baseline; maps agree: {agree["agree"]}'))
    log(f'  integration {fast["points_per_s"] / 1e6:.2f} Mpts/s, baseline '
        f'{plain["points_per_s"] / 1e6:.3f} Mpts/s, maps agree {agree["agree"]}')

    record['decision'] = {}
    for kind in ('local', 'map'):
        fast, plain, agree, note = bench_decision(scene, params, kind, views, cfg, base, rng)
        record['decision'][kind] = {'fast': fast, 'baseline': plain, 'agreement': agree,
                                    'note': note}
        ratio = plain['ms'] / fast['ms']
        if kind == 'local':
            label = f'decision local 21x21x8 {name}'
            target, met = '>= 100x baseline', ratio >= TARGET_LOCAL_SPEEDUP
        else:
            label = f'decision whole map {name}'
            target, met = '', None
            if name == 'trafalgar':
                target, met = '<= 20 ms', fast['ms'] <= TARGET_MAP_MS_TRAFALGAR
            elif scene.grid.n_voxels >= 900_000:
                target, met = '<= 300 ms (1e6 voxels)', fast['ms'] <= TARGET_MAP_MS_1E6
        figures.append(Figure(
            f'decision_{kind}/{name}', f'{label} ({fast["candidates"]} cand.)', 'ms',
            fast['ms'], plain['ms'], ratio, target, met,
            f'{fast["candidates_per_s"]:.3g} cand/s fast (first decision {fast["cold_ms"]:.1f} '
            f'ms), {plain["candidates_per_s"]:.3g} cand/s baseline; {note}; rewards agree: '
            f'{agree["rewards_agree"]} (rel {agree["relative_diff"]:.1e}), goal agrees: '
            f'{agree["goal_agrees"]}'))
        log(f'  decision {kind}: {fast["ms"]:.2f} ms ({fast["candidates"]} cand.), baseline '
            f'{plain["ms"]:.0f} ms{"" if plain["whole"] else " (extrapolated)"}, rewards '
            f'agree {agree["rewards_agree"]} (rel {agree["relative_diff"]:.1e}), goal agrees '
            f'{agree["goal_agrees"]}')

    ep = bench_episode(scene, params, cfg)
    est = episode_baseline_estimate(ep, record['decision']['local']['baseline'],
                                    record['integration']['baseline'],
                                    record['integration']['fast'])
    record['episode'] = {'fast': ep, 'baseline_estimate_s': est}
    figures.append(Figure(
        f'episode/{name}', f'episode {name} (2 robots, coordinated)', 's', ep['seconds'], est,
        est / ep['seconds'], '', None,
        f'{ep["decisions"]} decisions, {ep["observations"]} observations; baseline estimated: '
        f'the same candidates and observations at the baseline\'s measured rates'))
    log(f'  episode {ep["seconds"]:.3f} s ({ep["decisions"]} decisions), baseline est. '
        f'{est:.1f} s')
    return figures, record


# ------------------------------------------------------------------------------- memory

def memory_probe(mode, n_points, n_voxels, observations, seed=0):
    """Run one memory measurement in a fresh interpreter; return its report (dict).

    mode 'fast': load a scale scene bundle, build a CoverageController, fuse ``observations``
    observations, take one whole-map decision. 'plain': the same with the baseline (dict
    fusion; plain rewards of a few candidates: its peak is per candidate). 'floor': the
    interpreter with numpy and scipy imported, nothing else.
    """
    # a scratch folder (not tempfile's): a bench killed midway leaves one the next removes
    with atomic.scratch_folder('viscover-bench') as tmp:
        if mode != 'floor':
            scale_scene(n_points, n_voxels, seed).save(Path(tmp) / 'scene')
        cmd = [sys.executable, '-m', 'viscover_ros.bench', '--probe', mode, str(Path(tmp) /
               'scene'), str(observations), str(seed)]
        # the child imports exactly what this process imports (not whatever the cwd holds)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        # the lifeline ends the probe if this process is killed (procs)
        out = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=tmp,
                             **procs.popen_kwargs(env))
    if out.returncode != 0:
        raise ViscoverError(f'memory probe {mode} failed: {out.stderr.strip()[-400:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def _probe_main(mode, folder, observations, seed):
    """Body of the memory probe subprocess; prints one JSON line."""
    import scipy.fft  # noqa: F401  (the floor holds what every mode imports)
    import scipy.ndimage  # noqa: F401
    import scipy.spatial  # noqa: F401

    report = {'mode': mode}
    if mode != 'floor':
        from viscover_ros.core.scene import Scene
        from viscover_ros.core.visibility import Camera, PointVisibility

        scene = Scene.load(folder)
        params = dict(P.resolve(), candidates='map')
        rng = np.random.default_rng(seed)
        poses = observation_poses(scene, observations, rng)
        vis = PointVisibility(scene.points, Camera.from_params(params))
        report.update(points=int(len(scene.points)), voxels=scene.grid.n_voxels)
        if mode == 'fast':
            from viscover_ros.core.controller import CoverageController

            ctrl = CoverageController(scene, params)
            for pose in poses:
                ctrl.observe(0, pose, scene.points[vis.visible(pose)])
            d = ctrl.next_goal(0, poses[0])
            report['candidates'] = d.candidates
        else:
            base = load_baseline()
            origin, size, dims = _plain_grid(scene)
            planner = base.PlainPlanner(origin, size, dims, scene.occupancy.free, params)
            cam = planner.camera
            pmap = base.PlainMap(scene.grid.n_voxels)
            for pose in poses:
                psi, empty, _ = base.observe(cam.centre(pose[0], pose[1]), base.axis_of(pose[2]),
                                             scene.points[vis.visible(pose)], origin, size, dims,
                                             cam, planner.centres)
                pmap.fuse(psi, empty)
            gain = pmap.gain(float(params['lim_cov']))
            cands = planner.candidates(poses[0])
            planner.decide(gain, poses[0], _sample(cands, min(5, len(cands)), rng, None))
            report['candidates'] = len(cands)
    report['peak_mb'] = _vm_peak_mb()
    print(json.dumps(report))


def bench_memory(cfg, log):
    """Return (figures, record) of the peak-memory measurements."""
    n_points, n_voxels = cfg.memory_scene
    reports = {m: memory_probe(m, n_points, n_voxels, cfg.memory_observations, cfg.seed)
               for m in ('fast', 'plain', 'floor')}
    fast, plain, floor = (reports[m]['peak_mb'] for m in ('fast', 'plain', 'floor'))
    size = f'{n_points:.0e} pts, {reports["fast"]["voxels"]:.2e} vox'.replace('+0', '')
    is_target = n_points >= 1_000_000 and n_voxels >= 1_000_000
    figures = [
        Figure('memory', f'peak memory {size}', 'MB', fast, plain, plain / fast,
               '<= 300 MB' if is_target else '', (fast <= TARGET_MEMORY_MB) if is_target
               else None, f'fresh process each: load bundle, controller, '
               f'{cfg.memory_observations} observations, one whole-map decision; baseline: '
               f'the same with the dict fusion and plain rewards; floor (python + numpy + '
               f'scipy) {floor:.0f} MB'),
        Figure('memory_floor', 'memory floor (python + numpy + scipy)', 'MB', floor, floor,
               1.0, '', None, 'what every process pays before any scene is loaded'),
    ]
    log(f'[memory] fast {fast:.0f} MB, baseline {plain:.0f} MB, floor {floor:.0f} MB')
    return figures, reports


# ------------------------------------------------------------------------------- series

def bench_series(params, cfg, base, log):
    """Return one record per synthetic size: how each cost grows with the scene."""
    rows = []
    scfg = Config(repeat=max(2, min(cfg.repeat, 3)), observations=min(cfg.observations, 10),
                  local_sample=min(cfg.local_sample, 30), map_sample=min(cfg.map_sample, 30),
                  baseline_budget=0.0, timing_budget=cfg.timing_budget, seed=cfg.seed)
    for n_points, n_voxels in cfg.series:
        t = time.perf_counter()
        scene = scale_scene(n_points, n_voxels, cfg.seed)
        build = time.perf_counter() - t
        rng = np.random.default_rng(cfg.seed)
        from viscover_ros.core.visibility import Camera, PointVisibility

        poses = observation_poses(scene, scfg.observations, rng)
        t = time.perf_counter()
        vis = PointVisibility(scene.points, Camera.from_params(params))
        views = [(pose, scene.points[vis.visible(pose)]) for pose in poses]
        visibility = time.perf_counter() - t
        fast_i, plain_i, agree_i, _, _ = bench_integration(scene, params, views, scfg, base)
        row = {'points': n_points, 'voxels': scene.grid.n_voxels,
               'free_cells': int(scene.occupancy.free.sum()), 'build_s': build,
               'visibility_s_per_obs': visibility / len(views),
               'integration_fast_pts_per_s': fast_i['points_per_s'],
               'integration_baseline_pts_per_s': plain_i['points_per_s'],
               'integration_fast_us_per_obs': fast_i['us_per_observation'],
               'integration_baseline_us_per_obs': plain_i['us_per_observation'],
               'points_per_observation': fast_i['points'] / len(views),
               'maps_agree': agree_i['agree']}
        for kind in ('local', 'map'):
            fast, plain, agree, _ = bench_decision(scene, params, kind, views, scfg, base, rng)
            row.update({f'{kind}_fast_ms': fast['ms'], f'{kind}_baseline_ms': plain['ms'],
                        f'{kind}_candidates': fast['candidates'],
                        f'{kind}_fast_cand_per_s': fast['candidates_per_s'],
                        f'{kind}_baseline_cand_per_s': plain['candidates_per_s'],
                        f'{kind}_agree': agree['rewards_agree'] and agree['goal_agrees']})
        mem = {m: memory_probe(m, n_points, n_voxels, scfg.observations, cfg.seed)['peak_mb']
               for m in ('fast', 'plain')}
        row.update(memory_fast_mb=mem['fast'], memory_baseline_mb=mem['plain'])
        rows.append(row)
        log(f'[series {n_points:.0e} pts, {row["voxels"]:.1e} vox] integration '
            f'{row["integration_fast_pts_per_s"] / 1e6:.1f} Mpts/s (baseline '
            f'{row["integration_baseline_pts_per_s"] / 1e6:.2f}), local '
            f'{row["local_fast_ms"]:.1f} ms (baseline {row["local_baseline_ms"]:.0f}), map '
            f'{row["map_fast_ms"]:.1f} ms (baseline {row["map_baseline_ms"] / 1e3:.0f} s), '
            f'memory {mem["fast"]:.0f} MB (baseline {mem["plain"]:.0f})')
    return rows


def plot_series(rows, out):
    """Write the log-log growth plot of the series as PNG and SVG; return the two paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    vox = [r['voxels'] for r in rows]
    pts = [r['points'] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    for key, label, style in (('map_fast_ms', 'whole map, fast', 'o-'),
                              ('map_baseline_ms', 'whole map, baseline (extrapolated)', 'o--'),
                              ('local_fast_ms', 'local grid 21x21, fast', 's-'),
                              ('local_baseline_ms', 'local grid 21x21, baseline', 's--')):
        ax.loglog(vox, [r[key] for r in rows], style, label=label)
    ax.axhline(TARGET_MAP_MS_1E6, color='grey', lw=0.8, ls=':')
    ax.set(xlabel='voxels', ylabel='ms per decision', title='one next-goal decision')
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.loglog(pts, [r['integration_fast_us_per_obs'] for r in rows], 'o-', label='fast')
    ax.loglog(pts, [r['integration_baseline_us_per_obs'] for r in rows], 'o--',
              label='baseline')
    for r in rows:
        ax.annotate(f'{r["points_per_observation"]:.0f} pts', (r['points'],
                    r['integration_fast_us_per_obs']), fontsize=7, textcoords='offset points',
                    xytext=(4, -10))
    ax.set(xlabel='scene points (= voxels)', ylabel='us per observation',
           title='integration (eq. 8 + 9)')
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.loglog(vox, [r['memory_fast_mb'] for r in rows], 'o-', label='fast')
    ax.loglog(vox, [r['memory_baseline_mb'] for r in rows], 'o--', label='baseline')
    ax.axhline(TARGET_MEMORY_MB, color='grey', lw=0.8, ls=':')
    ax.set(xlabel='voxels (= points)', ylabel='peak resident MB', title='memory')
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    png = out.with_suffix('.png')
    svg = out.with_suffix('.svg')
    mark = outputs.file_mark('bench-plot')  # a later bench may replace these files
    fig.savefig(png, dpi=120, metadata={'Software': mark})
    fig.savefig(svg, metadata={'Creator': mark})
    plt.close(fig)
    return png, svg


# ---------------------------------------------------------------------------- paper grid

def bench_paper_grid(scenes, params, cfg, records, log, robots=PAPER_GRID_ROBOTS,
                     repetitions=PAPER_GRID_REPETITIONS):
    """Return (figure, record) of the paper grid: scenes x robots x strategies x repetitions."""
    from viscover_ros.core.episode import run_episode

    total = 0.0
    est = 0.0
    per_scene = {}
    episodes = 0
    for name, scene in scenes:
        rec = records.get(name)
        t_scene = 0.0
        for n in robots:
            for strategy in PAPER_GRID_STRATEGIES:
                for seed in range(repetitions):
                    q = dict(params, robots=n, strategy=strategy, seed=seed)
                    t = time.perf_counter()
                    result = run_episode(scene, q)
                    dt = time.perf_counter() - t
                    t_scene += dt
                    episodes += 1
                    if rec is not None:
                        cands = sum(row[-1] for row in result.decisions)
                        if strategy == 'random':
                            cands = len(result.decisions)
                        est += episode_baseline_estimate(
                            {'seconds': dt, 'candidates': cands,
                             'decisions': len(result.decisions),
                             'observations': len(result.observations)},
                            rec['decision']['local']['baseline'],
                            rec['integration']['baseline'], rec['integration']['fast'])
        per_scene[name] = t_scene
        total += t_scene
        log(f'[paper grid] {name}: {t_scene:.1f} s')
    figure = Figure('paper_grid', f'paper grid ({len(scenes)} scenes x {len(robots)} robot '
                    f'counts x 3 strategies x {repetitions})', 's', total, est,
                    est / total if total else float('nan'), '<= 600 s',
                    total <= TARGET_PAPER_GRID_S,
                    f'{episodes} headless episodes, robots {list(robots)}; baseline estimated '
                    f'from each episode\'s candidates and observations')
    return figure, {'seconds': total, 'per_scene': per_scene, 'episodes': episodes,
                    'baseline_estimate_s': est, 'robots': list(robots)}


# -------------------------------------------------------------------------------- output

def format_table(figures):
    """Return the table of figures as text."""
    head = ('figure', 'fast', 'baseline', 'ratio', 'target', 'met?')
    rows = []
    for f in figures:
        met = '-' if f.met is None else ('yes' if f.met else 'NO')
        rows.append((f.label, f'{_num(f.fast)} {f.unit}', f'{_num(f.baseline)} {f.unit}',
                     f'{f.ratio:.3g}x', f.target or '-', met))
    widths = [max(len(r[k]) for r in rows + [head]) for k in range(len(head))]
    line = '  '.join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, '  '.join('-' * w for w in widths)]
    out += ['  '.join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return '\n'.join(out)


def _num(x):
    if x == 0 or not math.isfinite(x):
        return f'{x}'
    if abs(x) >= 1e5:
        return f'{x:.3g}'
    digits = max(0, 3 - int(math.floor(math.log10(abs(x)))) - 1)
    return f'{x:.{min(digits, 4)}f}'


def machine_info():
    """Return what the figures were measured on."""
    import scipy

    return {'python': platform.python_version(), 'numpy': np.__version__,
            'scipy': scipy.__version__, 'cpus': os.cpu_count(),
            'affinity': len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity')
            else None, 'machine': platform.machine(), 'system': platform.system()}


def run(scene_specs, params, cfg, json_out=None, series=False, plot=None, paper_grid=False,
        memory=True, log=print, force=False):
    """Run the benchmark; print the table; return the JSON document (dict).

    json_out, plot: output files, replaced only when a previous benchmark wrote them, or with
    ``force`` (core.outputs); both are checked before anything is measured.
    """
    if json_out:
        outputs.check_file(json_out, 'bench', force)
    for path in ([Path(plot).with_suffix('.png'), Path(plot).with_suffix('.svg')]
                 if plot else []):
        outputs.check_file(path, 'bench-plot', force)
    for spec in scene_specs:
        check_scene_spec(spec)
    base = load_baseline()
    figures, records, loaded = [], {}, []
    t_all = time.perf_counter()
    for spec in scene_specs:
        name, scene = load_scene(spec, params)
        loaded.append((name, scene))
        figs, rec = bench_scene(name, scene, params, cfg, base, log)
        figures += figs
        records[name] = rec
    doc = {'written_by': outputs.file_mark('bench'), 'machine': machine_info(),
           'config': asdict(cfg), 'scenes': records}
    if memory:
        figs, rec = bench_memory(cfg, log)
        figures += figs
        doc['memory'] = rec
    if paper_grid:
        paper = [(n, s) for n, s in loaded if not n.startswith('synthetic')]
        fig, rec = bench_paper_grid(paper, params, cfg, records, log)
        figures.append(fig)
        doc['paper_grid'] = rec
    if series:
        rows = bench_series(params, cfg, base, log)
        doc['series'] = rows
        if plot:
            png, svg = plot_series(rows, plot)
            doc['plot'] = [str(png), str(svg)]
            log(f'wrote {png} and {svg}')
    doc['figures'] = [asdict(f) for f in figures]
    doc['agreement'] = {name: {'maps': r['integration']['agreement']['agree'],
                               **{kind: r['decision'][kind]['agreement']['rewards_agree']
                                  and r['decision'][kind]['agreement']['goal_agrees']
                                  for kind in ('local', 'map')}}
                        for name, r in records.items()}
    doc['all_agree'] = all(all(v.values()) for v in doc['agreement'].values())
    doc['wall_s'] = time.perf_counter() - t_all
    log('')
    log(format_table(figures))
    log(f'\nfast and baseline agree on every scene: {doc["all_agree"]} '
        f'(maps; every evaluated candidate\'s reward within {AGREEMENT_TOL:g} of the largest; '
        f'the chosen goal)')
    if json_out:
        outputs.check_file(json_out, 'bench', force)  # again: it may have appeared meanwhile
        atomic.write_text(json_out, json.dumps(doc, indent=1, default=_json_default))
        log(f'wrote {json_out}')
    return doc


def _json_default(x):
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f'not JSON serialisable: {type(x)}')


def cmd_bench(args):
    """Run ``viscover bench`` from parsed arguments; return the exit status."""
    from viscover_ros.cli import effective_params

    cfg = Config.quick() if args.quick else Config()
    if args.repeat is not None:
        if args.repeat < 1:
            raise ViscoverError('--repeat must be at least 1')
        cfg.repeat = args.repeat
    params = effective_params(args)
    specs = args.scene or default_scenes(args.quick)
    doc = run(specs, params, cfg, args.json, args.series or bool(args.plot), args.plot,
              args.paper_grid, force=args.force)
    return 0 if doc['all_agree'] else 1


def main(argv=None):
    """Run ``viscover bench`` with ``argv`` (the memory probe when it starts with --probe)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['--probe']:
        procs.watch_from_env()  # exit if the benchmark that started this probe dies
        _probe_main(argv[1], argv[2], int(argv[3]), int(argv[4]))
        return 0
    from viscover_ros import cli

    return cli.main(['bench'] + argv)


if __name__ == '__main__':
    sys.exit(main())
