"""The scenes the benchmark runs on: the BAL problems, bundles, synthetic scale scenes."""

import importlib.util
import math
import os
from pathlib import Path

import numpy as np

from viscover_ros.bench.config import (
    BAL_PROBLEMS,
    DEFAULT_SCENES,
    QUICK_SCENES,
    SYNTH_BUILDING_COVER,
    SYNTH_LAYERS,
)
from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED, VoxelGrid
from viscover_ros.util.errors import ViscoverError


def load_baseline():
    """Return the benchmarks/baseline.py module (the source tree's; it is not installed)."""
    from viscover_ros.scene.lookup import package_root

    candidates = [package_root() / 'benchmarks' / 'baseline.py',
                  Path(__file__).resolve().parents[2] / 'benchmarks' / 'baseline.py']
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
    from viscover_ros.scene.lookup import package_root

    env = os.environ.get('VISCOVER_BAL_DIR')
    if env:
        return Path(env)
    return package_root().parent / 'shared' / 'data' / 'bal'


def scale_scene(n_points, n_voxels, seed=0, voxel_size=1.0, layers=SYNTH_LAYERS):
    """Return a synthetic Scene of about ``n_voxels`` voxels and exactly ``n_points`` points.

    A square town: ``layers`` voxel layers (z from -1 m) over a square of side
    sqrt(n_voxels / layers) cells, box buildings (4 m to 14 m wide, 4 m to 17 m high, or at
    most layers - 3 m) covering about a fifth of the ground with their points on the walls, and
    a tenth of the points scattered on the ground.
    The occupancy grid is derived as SPEC.md says (more than one point in the 0.3 m to 2 m band
    of a column is an obstacle); every other cell is free. Built without open3d, in seconds.
    """
    rng = np.random.default_rng(seed)
    side = max(8, int(round(math.sqrt(n_voxels / layers))))
    ext = side * voxel_size
    origin = (-ext / 2.0, -ext / 2.0, -1.0)
    grid = VoxelGrid(origin, voxel_size, (side, side, layers))
    n_ground = n_points // 10
    n_walls = n_points - n_ground
    n_build = max(1, int(SYNTH_BUILDING_COVER * ext * ext / 81.0))
    size = rng.uniform(4.0, 14.0, (n_build, 2))
    top = min(17.0, layers - 3.0)  # [m] the tallest building stays inside the grid
    height = rng.uniform(min(4.0, top / 2), top, n_build)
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
    from viscover_ros.scene.model import Scene

    return Scene(points, grid, OccupancyGrid(cells, origin[:2], voxel_size), None,
                 {'source': f'synthetic scale scene, {n_points} points, {grid.n_voxels} voxels,'
                            f' seed {seed}', 'metres_per_unit': 1.0})


MAX_SYNTH_POINTS = 10**8  # a synthetic scale scene's points (24 bytes each)


def _parse_count(text, lo, hi):
    value = float(text)  # ValueError for text that is not a number
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(text)
    return int(value)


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
        from viscover_ros.scene.bal import read_bal

        read_bal(spec)  # the reader's checks, before any measurement
    else:
        from viscover_ros.scene.lookup import resolve_scene
        from viscover_ros.scene.model import Scene

        Scene.load(resolve_scene(spec))  # the bundle's checks, before any measurement


def load_scene(spec, params):
    """Return (name, Scene) for a bench --scene value.

    spec: ``trafalgar`` or ``dubrovnik`` (built in memory from the BAL problem), a BAL file,
    ``synthetic:POINTS[,VOXELS]`` (a scale scene), or a bundle folder or name under maps/.
    """
    from viscover_ros.scene.bal import read_bal
    from viscover_ros.scene.model import build_scene, Scene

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
    from viscover_ros.scene.lookup import resolve_scene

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


def plain_grid(scene):
    g = scene.grid
    return g.origin, g.size, g.dims
