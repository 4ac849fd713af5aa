"""Rewards of candidate views (eq. 10-13): the FFT engine against SPEC.md's plain sum.

The reference below is written from SPEC.md alone: for a candidate at a cell centre with the
camera at camera_height, sum delta_k = |psi_hat_k - psi^P_k| / (n_k + 1) (psi_hat 0 on E,
LimCov elsewhere) over the voxels whose centres are within fov/2 of the axis (arccos) and
strictly between delta_min and delta_max. The parameters are off the voxel lattice (delta_max
12.37, origin -20.3, ...) so that no voxel centre sits on a boundary, where the two
computations could round to different sides; the test checks that premise too.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from viscover_ros.core.fusion import CoverageMap, FIXED_ONE
from viscover_ros.core.grid import VoxelGrid
from viscover_ros.core.reward import RewardEngine
from viscover_ros.core.visibility import Camera

FOV, DMIN, DMAX, HEIGHT, LIM = 37.7, 1.13, 12.37, 1.43, 0.5
GRID = VoxelGrid((-20.3, -15.7, -2.35), 0.9, (30, 26, 9))
CAM = Camera(fov_deg=FOV, delta_min=DMIN, delta_max=DMAX, height=HEIGHT)


@pytest.fixture(scope='module')
def engine():
    return RewardEngine(GRID, CAM)


def random_map(rng, n_voxels):
    """Return a CoverageMap with random counts, psi sums and empty flags."""
    arrays = {
        'n': rng.choice([0, 0, 0, 1, 2, 3], n_voxels).astype(np.int32),
        'seen_empty': rng.random(n_voxels) < 0.4,
        'observations': np.array(7),
    }
    arrays['sum_fixed'] = np.rint(rng.random(n_voxels) * arrays['n'] * FIXED_ONE).astype(np.int64)
    return CoverageMap.from_arrays(arrays)


def plain_rewards(cmap, grid, cell, lim_cov=LIM):
    """Return the rewards (8,) of a candidate at ``cell`` and each heading k pi / 4, and the
    smallest distance of any voxel centre to a visibility boundary (angle [rad] or range [m])."""
    s = grid.size
    ox, oy, oz = grid.origin
    cx, cy = ox + (cell[0] + 0.5) * s, oy + (cell[1] + 0.5) * s
    axes = [(math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)) for k in range(8)]
    half = math.radians(FOV) / 2
    rewards = [0.0] * 8
    margin = math.inf
    nx, ny, nz = grid.dims
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                v = (i * ny + j) * nz + k
                rx = ox + (i + 0.5) * s - cx
                ry = oy + (j + 0.5) * s - cy
                rz = oz + (k + 0.5) * s - HEIGHT
                dist = math.sqrt(rx * rx + ry * ry + rz * rz)
                margin = min(margin, abs(dist - DMIN), abs(dist - DMAX))
                if not DMIN < dist < DMAX:
                    continue
                n = int(cmap.n[v])
                psi = cmap.sum_fixed[v] / (n * FIXED_ONE) if n else 0.0
                in_e = bool(cmap.seen_empty[v]) and n == 0
                psi_hat = 0.0 if in_e else lim_cov
                delta = abs(psi_hat - psi) / (n + 1)
                for h, (ax, ay) in enumerate(axes):
                    cos = max(-1.0, min(1.0, (rx * ax + ry * ay) / dist))
                    angle = math.acos(cos)
                    margin = min(margin, abs(angle - half))
                    if angle < half:
                        rewards[h] += delta
    return np.array(rewards), margin


def test_fields_equal_the_plain_sum(engine, rng):
    cmap = random_map(rng, GRID.n_voxels)
    gain = cmap.gain(LIM)
    fields = engine.fields(gain)
    assert fields.shape == (8,) + GRID.dims[:2]
    cells = [(0, 0), (29, 25), (14, 13), (3, 22)] + \
        [tuple(int(v) for v in rng.integers(0, [30, 26])) for _ in range(6)]
    for cell in cells:
        expected, margin = plain_rewards(cmap, GRID, cell)
        assert margin > 1e-7, 'test premise: no voxel centre on a visibility boundary'
        assert expected.max() > 1.0  # the candidate sees something worth comparing
        tol = 1e-9 * expected.max()
        assert np.abs(fields[:, cell[0], cell[1]] - expected).max() <= tol, cell
        for h in range(8):
            assert abs(engine.reward_at(gain, cell, h) - expected[h]) <= tol, (cell, h)


def test_a_window_gives_the_same_rewards(engine, rng):
    gain = random_map(rng, GRID.n_voxels).gain(LIM)
    whole = engine.fields(gain)
    # a window hanging over the grid's corner: its in-grid cells match the whole-grid field
    window = (-5, 18, 13, 13)
    part = engine.fields(gain, window)
    assert part.shape == (8, 13, 13)
    i0, j0, wx, wy = window
    sub = whole[:, max(i0, 0):i0 + wx, j0:min(j0 + wy, GRID.dims[1])]
    got = part[:, -i0:, :GRID.dims[1] - j0]
    assert np.abs(got - sub).max() <= 1e-9 * whole.max()


@st.composite
def candidate_and_voxel(draw):
    """A candidate (cell, heading) and one voxel its camera sees (from the plain definition)."""
    h = draw(st.integers(0, 7))
    cell = (draw(st.integers(0, 29)), draw(st.integers(0, 25)))
    s = GRID.size
    c = np.array([GRID.origin[0] + (cell[0] + 0.5) * s, GRID.origin[1] + (cell[1] + 0.5) * s,
                  HEIGHT])
    centres = GRID.centres(np.arange(GRID.n_voxels))
    rel = centres - c
    dist = np.linalg.norm(rel, axis=1)
    axis = np.array([math.cos(h * math.pi / 4), math.sin(h * math.pi / 4), 0.0])
    angle = np.arccos(np.clip(rel @ axis / dist, -1, 1))
    seen = np.flatnonzero((angle < math.radians(FOV) / 2) & (dist > DMIN) & (dist < DMAX))
    if len(seen) == 0:
        return cell, h, None
    return cell, h, int(seen[draw(st.integers(0, len(seen) - 1))])


@settings(max_examples=60, deadline=None)
@given(candidate_and_voxel(), st.floats(0.05, 1.0), st.integers(0, 2**32 - 1))
def test_unseen_voxel_adds_lim_cov_and_empty_voxel_adds_nothing(engine, cv, lim_cov, seed):
    cell, h, voxel = cv
    cmap = random_map(np.random.default_rng(seed), GRID.n_voxels)
    if voxel is None:
        return
    cmap.n[voxel] = 0
    cmap.sum_fixed[voxel] = 0
    cmap.seen_empty[voxel] = False
    cmap.version += 1
    unseen = cmap.gain(lim_cov).copy()
    assert unseen[voxel] == lim_cov
    cmap.seen_empty[voxel] = True
    cmap.version += 1
    empty = cmap.gain(lim_cov).copy()
    assert empty[voxel] == 0.0
    assert np.array_equal(np.delete(unseen, voxel), np.delete(empty, voxel))
    r_unseen = engine.reward_at(unseen, cell, h)
    r_empty = engine.reward_at(empty, cell, h)
    assert r_unseen - r_empty == pytest.approx(lim_cov, rel=1e-12, abs=1e-12)
    f_unseen = engine.fields(unseen)[h, cell[0], cell[1]]
    f_empty = engine.fields(empty)[h, cell[0], cell[1]]
    assert f_unseen - f_empty == pytest.approx(lim_cov, abs=1e-9 * max(1.0, f_unseen))
    # alone on a map of known-empty voxels, it is the whole reward
    alone = np.zeros(GRID.n_voxels)
    alone[voxel] = lim_cov
    assert engine.reward_at(alone, cell, h) == lim_cov
    assert engine.reward_at(np.zeros(GRID.n_voxels), cell, h) == 0.0


def test_a_voxel_out_of_view_adds_nothing(engine):
    # voxel (0, 0, 0) from a candidate at the far corner (29, 25): 34 m away, beyond delta_max
    gain = np.zeros(GRID.n_voxels)
    gain[0] = 0.5
    assert np.abs(engine.fields(gain)[:, 29, 25]).max() < 1e-12
    assert all(engine.reward_at(gain, (29, 25), h) == 0.0 for h in range(8))


def test_default_parameters_on_the_lattice(piazza, defaults, rng):
    """With the defaults the camera height and voxel centres share the lattice; still equal."""
    cam = Camera.from_params(defaults)
    eng = RewardEngine(piazza.grid, cam)
    cmap = random_map(rng, piazza.grid.n_voxels)
    gain = cmap.gain(defaults['lim_cov'])
    window = (40, 30, 9, 9)
    fields = eng.fields(gain, window)
    centres = piazza.grid.centres(np.arange(piazza.grid.n_voxels))
    for _ in range(3):
        a, b = (int(v) for v in rng.integers(0, 9, 2))
        cell = (window[0] + a, window[1] + b)
        x, y = piazza.grid.cell_centre(*cell)
        rel = centres - np.array([x, y, cam.height])
        dist = np.linalg.norm(rel, axis=1)
        for h in range(8):
            axis = np.array([math.cos(h * math.pi / 4), math.sin(h * math.pi / 4), 0.0])
            with np.errstate(invalid='ignore'):  # the voxel around the camera: 0 / 0
                angle = np.degrees(np.arccos(np.clip(rel @ axis / dist, -1, 1)))
            seen = (angle < cam.fov_deg / 2) & (dist > cam.delta_min) & (dist < cam.delta_max)
            expected = gain[seen].sum()
            assert fields[h, a, b] == pytest.approx(expected, abs=1e-9 * max(1, expected))
