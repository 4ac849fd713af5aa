"""The fast path agrees with the plain baseline of benchmarks/baseline.py (issue 3).

On random scenes and random fused maps: the baseline's descriptor and dict fusion give the same
map (n, psi within 1e-9, the same empty set); every candidate's reward from the FFT engine
agrees with the baseline's per-candidate sum to 1e-9 of the largest reward (local grid and
whole map, all 8 headings); and the decision picks the same goal, or one whose utility ties
with the baseline's best within that tolerance. The scenes are off the lattice (origin,
voxel size and camera parameters drawn at random) so that no voxel centre sits on a visibility
boundary, where two correct computations may round to different sides.

The last test runs `viscover bench --quick --json` and checks that every figure is there with
positive numbers and that its own agreement checks hold (timings are never asserted).
"""

import json
import math

import numpy as np
import pytest

from helpers import run_cli
from viscover_ros import bench
from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController
from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED, VoxelGrid
from viscover_ros.core.visibility import PointVisibility
from viscover_ros.scene.model import Scene

TOL = 1e-9  # of the largest reward (issue 3)
SEEDS = (11, 12, 13)


@pytest.fixture(scope='module')
def base():
    return bench.load_baseline()


def random_case(seed, nx=26, ny=22, nz=9, n_points=2500, n_obs=12):
    """Return (scene, params, views): a random scene off the lattice and observations of it.

    views: [(pose (3,), visible points (M, 3))] from random poses in free cells.
    """
    rng = np.random.default_rng(seed)
    size = rng.uniform(0.7, 1.3)
    origin = (-nx * size / 2 + rng.uniform(-0.3, 0.3), -ny * size / 2 + rng.uniform(-0.3, 0.3),
              -1.0 - rng.uniform(0.0, 0.4))
    grid = VoxelGrid(origin, size, (nx, ny, nz))
    lo = np.asarray(origin) + 1e-6
    hi = lo + grid.extent - 2e-6
    # walls (a few boxes' sides) and a scatter on the ground
    pts = [rng.uniform(lo, hi, (n_points // 5, 3)) * [1, 1, 0] + [0, 0, 0.01]]
    for _ in range(5):
        x0, y0 = rng.uniform(lo[:2], hi[:2] - 4.0)
        w, d, h = rng.uniform(2.0, 4.0), rng.uniform(2.0, 4.0), rng.uniform(2.0, 6.0)
        t = rng.uniform(0, 2 * (w + d), n_points // 7)
        x = np.where(t < w, x0 + t, np.where(t < w + d, x0 + w, np.where(
            t < 2 * w + d, x0 + 2 * w + d - t, x0)))
        y = np.where(t < w, y0, np.where(t < w + d, y0 + t - w, np.where(
            t < 2 * w + d, y0 + d, y0 + 2 * (w + d) - t)))
        pts.append(np.column_stack([x, y, rng.uniform(0.0, h, len(t))]))
    points = np.clip(np.vstack(pts), lo, hi)
    cells = np.where(rng.random((nx, ny)) < 0.12, OCCUPIED, FREE).astype(np.int8)
    scene = Scene(points, grid, OccupancyGrid(cells, origin[:2], size), None,
                  {'source': f'random case {seed}', 'metres_per_unit': 1.0})
    params = dict(P.resolve(), fov_deg=float(rng.uniform(28.0, 55.0)),
                  delta_min=float(rng.uniform(0.4, 1.6)), delta_max=float(rng.uniform(6.0, 11.0)),
                  camera_height=float(rng.uniform(0.9, 2.1)), alpha=float(rng.uniform(5, 20)),
                  local_grid_cells=9)
    vis = PointVisibility(points, CoverageController.from_params(scene, params).camera)
    free = np.argwhere(cells == FREE)
    views = []
    for c in free[rng.choice(len(free), n_obs, replace=False)]:
        x, y = grid.cell_centre(c[0], c[1])
        pose = np.array([x + rng.uniform(-0.4, 0.4) * size, y + rng.uniform(-0.4, 0.4) * size,
                         rng.uniform(-math.pi, math.pi)])
        views.append((pose, points[vis.visible(pose)]))
    return scene, params, views


def fuse_both(scene, params, views, base, kind='local'):
    """Return (fast CoverageController, baseline PlainMap, PlainPlanner) after fusing views."""
    q = dict(params, candidates=kind)
    ctrl = CoverageController.from_params(scene, q)
    g = scene.grid
    planner = base.PlainPlanner(g.origin, g.size, g.dims, scene.occupancy.free, q)
    pmap = base.PlainMap(g.n_voxels)
    for pose, pts in views:
        ctrl.observe(0, pose, pts)
        c = planner.camera.centre(pose[0], pose[1])
        psi, empty, _ = base.observe(c, base.axis_of(pose[2]), pts, g.origin, g.size, g.dims,
                                     planner.camera, planner.centres)
        pmap.fuse(psi, empty)
    return ctrl, pmap, planner


def test_the_baseline_penetration_by_hand(base):
    # the unit voxel [0, 1]^3 seen from (-1, 0.5, 0.5) along +x: a point at its centre is half
    # way in; one on its near face is not in at all; one at 3/4 is three quarters in
    origin, size, dims = (0.0, 0.0, 0.0), 1.0, (1, 1, 1)
    c = [-1.0, 0.5, 0.5]
    for x, p in (([0.5, 0.5, 0.5], 0.5), ([0.0, 0.5, 0.5], 0.0), ([0.75, 0.5, 0.5], 0.75),
                 ([0.5, 0.75, 0.5], 0.5)):
        flat, got = base.penetration(c, x, origin, size, dims)
        assert flat == 0 and got == pytest.approx(p, abs=1e-12)
    assert base.penetration(c, [1.5, 0.5, 0.5], origin, size, dims) is None
    cam = base.PlainCamera(fov_deg=30.0, delta_min=1.0, delta_max=30.0, height=1.5)
    rel = np.array([[5.0, 0.0, 0.0], [5.0, 5.0 * math.tan(math.radians(14.9)), 0.0],
                    [5.0, 5.0 * math.tan(math.radians(15.1)), 0.0], [0.5, 0.0, 0.0],
                    [31.0, 0.0, 0.0]])
    assert cam.visible(rel, np.array([1.0, 0.0, 0.0])).tolist() == [True, True, False, False,
                                                                     False]


@pytest.mark.parametrize('seed', SEEDS)
def test_fused_maps_agree(seed, base):
    scene, params, views = random_case(seed)
    ctrl, pmap, _ = fuse_both(scene, params, views, base)
    cmap = ctrl.team
    assert sum(len(v[1]) for v in views) > 200  # the observations see something
    assert np.array_equal(cmap.n.astype(np.int64), pmap.n())
    assert np.max(np.abs(cmap.psi() - pmap.psi())) <= 1e-9
    assert set(np.flatnonzero(cmap.empty).tolist()) == pmap.empty()
    assert cmap.full.sum() > 20 and cmap.empty.sum() > 20
    agree = bench.map_agreement(cmap, pmap)
    assert agree['agree']


def _fast_rewards(ctrl, pose, gain):
    planner = ctrl.planner
    window = planner.window(pose)
    return window, planner.rewards(gain, window)  # in the unit of reward_scale, as the baseline


@pytest.mark.parametrize('kind', ['local', 'map'])
@pytest.mark.parametrize('seed', SEEDS)
def test_every_candidate_reward_agrees(seed, kind, base):
    scene, params, views = random_case(seed)
    ctrl, pmap, planner = fuse_both(scene, params, views, base, kind)
    pose = views[0][0]
    gain = ctrl.team.gain(params['lim_cov'])
    window, fields = _fast_rewards(ctrl, pose, gain)
    i0, j0 = window[:2]
    cands = planner.candidates(pose)
    decision = ctrl.planner.decide(gain, pose)
    assert decision.candidates == len(cands)  # the same candidate set, counted both ways
    if kind == 'map':  # the baseline on a seeded subsample (with all 8 headings of its cells)
        rng = np.random.default_rng(seed)
        cells = sorted({(i, j) for i, j, _ in cands})
        keep = {cells[k] for k in rng.choice(len(cells), min(40, len(cells)), replace=False)}
        cands = [c for c in cands if (c[0], c[1]) in keep]
    largest = 0.0
    worst = 0.0
    for cand in cands:
        i, j, h = cand
        fast = fields[h, i - i0, j - j0]
        plain = planner.reward(gain, cand)
        largest = max(largest, abs(plain))
        worst = max(worst, abs(fast - plain))
    assert largest > 0
    assert worst <= TOL * largest, (worst, largest)
    assert {h for _, _, h in cands} == set(range(8))


@pytest.mark.parametrize('kind', ['local', 'map'])
@pytest.mark.parametrize('seed', SEEDS)
def test_the_chosen_goal_agrees(seed, kind, base):
    # end to end: each side decides on its own fused map
    scene, params, views = random_case(seed, nx=20, ny=18, nz=8, n_obs=10)
    ctrl, pmap, planner = fuse_both(scene, params, views, base, kind)
    pose = views[0][0]
    decision = ctrl.next_goal(0, pose)
    gain = pmap.gain(params['lim_cov'])
    best, best_util, rewards = planner.decide(gain, pose)
    chosen = (decision.cell[0], decision.cell[1], decision.heading)
    largest = max(abs(v) for v in rewards.values())
    utils = [params['alpha'] * r - planner.move_cost(pose, c)[0] for c, r in rewards.items()]
    # the reward tolerance, plus the planner's own tie tolerance (a fraction of |util|)
    tol = TOL * largest * params['alpha'] + TOL * max(1.0, max(abs(u) for u in utils))
    util, rew, _ = planner.utility(gain, pose, chosen)
    assert chosen == best or util >= best_util - tol
    assert abs(rew - decision.reward) <= TOL * largest
    assert abs(util - decision.utility) <= tol + 1e-12 * abs(util)


def test_bench_quick_json(tmp_path):
    out = tmp_path / 'bench.json'
    rc, stdout, _ = run_cli(['bench', '--quick', '--json', out])
    assert rc == 0, stdout[-2000:]
    doc = json.loads(out.read_text())
    figures = {f['key']: f for f in doc['figures']}
    expected = {'integration/piazza', 'decision_local/piazza', 'decision_map/piazza',
                'episode/piazza', 'memory', 'memory_floor'}
    assert expected <= set(figures)
    for f in figures.values():
        assert f['fast'] > 0 and f['baseline'] > 0 and f['ratio'] > 0, f
        assert math.isfinite(f['fast']) and math.isfinite(f['baseline'])
    rec = doc['scenes']['piazza']
    assert rec['integration']['agreement']['agree']
    for kind in ('local', 'map'):
        agree = rec['decision'][kind]['agreement']
        assert agree['rewards_agree'] and agree['goal_agrees'], agree
        assert agree['relative_diff'] <= TOL
        assert agree['same_candidate_count']
        assert rec['decision'][kind]['fast']['candidates'] > 0
    assert doc['all_agree'] is True
    assert 'figure' in stdout and 'met?' in stdout  # the table was printed
