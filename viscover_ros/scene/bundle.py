"""The scene bundle: a folder of points.npy, cameras.npy, scene.yaml, map.pgm and map.yaml.

A bundle is what ``viscover scene build`` writes and every run loads: the points [m] in the map
frame, the cameras when the reconstruction had them, the voxel grid and what the scene was built
from (scene.yaml), and the 2D occupancy grid as map_server files. It is written atomically and
read back with every field checked against the others, so a hand-edited or damaged bundle is a
SceneFormatError of one line naming the file and the field, never a run on wrong data.
"""

import math
from pathlib import Path
import tokenize

import numpy as np

from viscover_ros.core.grid import MAX_VOXELS, VoxelGrid
from viscover_ros.scene.map_server import (
    FREE_THRESH,
    image_to_occupancy,
    map_yaml,
    occupancy_to_image,
    OCCUPIED_THRESH,
    read_pgm,
    write_pgm,
)
from viscover_ros.scene.reconstruction import Cameras
from viscover_ros.util import atomic, outputs, yamlio
from viscover_ros.util.errors import SceneError, SceneFormatError

BUNDLE_FILES = ('points.npy', 'scene.yaml', 'map.pgm', 'map.yaml')


def write_bundle(out, points, grid, occupancy, meta, cameras=None, force=False):
    """Write a scene bundle folder atomically: nothing half-written is ever left at ``out``.

    points: (N, 3) float64 [m]; grid: VoxelGrid; occupancy: OccupancyGrid; meta: dict merged into
    scene.yaml (must hold ``metres_per_unit`` and ``source``); cameras: Cameras or None. An
    existing ``out`` is replaced only when it is a previous bundle (util.outputs) or ``force``.
    """
    out = Path(out)
    doc = {**grid.to_dict(), **meta, 'points': int(len(points)),
           'cameras': 0 if cameras is None else int(len(cameras))}
    with atomic.folder(out, 'scene', outputs.replace_check('scene', force)) as tmp:
        np.save(tmp / 'points.npy', np.ascontiguousarray(points, dtype=np.float64),
                allow_pickle=False)
        if cameras is not None:
            np.save(tmp / 'cameras.npy', cameras.as_array(), allow_pickle=False)
        (tmp / 'scene.yaml').write_text(yamlio.dump(doc, sort_keys=False))
        (tmp / 'map.pgm').write_bytes(write_pgm(None, occupancy_to_image(occupancy)))
        (tmp / 'map.yaml').write_text(yamlio.dump(map_yaml(occupancy), sort_keys=False))


NPY_ERRORS = (ValueError, OSError, SyntaxError, TypeError, tokenize.TokenError)


def _load_npy(path, ncols):
    try:
        with open(path, 'rb') as f:
            version = np.lib.format.read_magic(f)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read(f)
    except FileNotFoundError:
        raise SceneFormatError(f'{path}: missing') from None
    except NPY_ERRORS as exc:  # numpy parses the header with tokenize and ast
        raise SceneFormatError(f'{path}: not a .npy array ({" ".join(str(exc).split())})') \
            from None
    if len(shape) != 2 or shape[1] != ncols or dtype.kind != 'f':
        raise SceneFormatError(f'{path}: expected an (N, {ncols}) float array, found {shape} '
                               f'{dtype}')
    need = shape[0] * shape[1] * dtype.itemsize
    if path.stat().st_size < need:
        raise SceneFormatError(f'{path}: truncated: holds fewer than {shape[0]} rows')
    try:
        arr = np.load(path, allow_pickle=False)
    except NPY_ERRORS as exc:
        raise SceneFormatError(f'{path}: cannot load ({" ".join(str(exc).split())})') from None
    arr = np.asarray(arr, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if len(bad):
        raise SceneFormatError(f'{path}: row {int(bad[0])}: non-finite values')
    return arr


def _number(where, field, value, positive=False):
    """Return ``value`` as a finite float, or raise naming the file and field."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or (positive and not value > 0):
        want = 'a positive finite number' if positive else 'a finite number'
        raise SceneFormatError(f'{where}: {field}: expected {want}, found {value!r}'[:300])
    return float(value)


def _numbers(where, field, value, n):
    if not isinstance(value, list) or len(value) != n:
        raise SceneFormatError(f'{where}: {field}: expected a list of {n} numbers, found '
                               f'{value!r}'[:300])
    return [_number(where, f'{field}[{i}]', v) for i, v in enumerate(value)]


def _count(where, field, value, least):
    """Return ``value`` as an int >= least (integral floats such as 22.0 are integers)."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise SceneFormatError(f'{where}: {field}: expected an integer >= {least}, found '
                               f'{value!r}'[:300])
    return value


def _yaml_mapping(path, what):
    try:
        doc = yamlio.load(path, what)
    except yamlio.YamlError as exc:
        raise SceneFormatError(str(exc)) from None
    if not isinstance(doc, dict):
        raise SceneFormatError(f'{path}: expected a mapping, found {type(doc).__name__}')
    return doc


def read_bundle_parts(folder):
    """Read and check a scene bundle folder; return (points, grid, occupancy, meta, cameras).

    Every contradiction is a SceneFormatError of one line naming the file and the field: dims
    that are not positive integers or whose voxel count is too large, non-finite or non-positive
    sizes, a point outside the voxel grid, a point or camera count in scene.yaml that the arrays
    do not have, an occupancy grid whose size, resolution or origin is not the voxel grid's,
    camera axes that are not unit vectors.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SceneFormatError(f'{folder}: no such scene bundle folder')
    for name in BUNDLE_FILES:
        if not (folder / name).is_file():
            raise SceneFormatError(f'{folder / name}: missing (not a scene bundle?)')
    meta, grid = _read_scene_yaml(folder / 'scene.yaml')
    points = _read_points(folder, meta, grid)
    cameras = _read_cameras(folder, meta)
    occ = _read_map(folder, grid)
    return points, grid, occ, meta, cameras


def _read_scene_yaml(sy):
    """Return (the scene.yaml mapping, its VoxelGrid) of the file ``sy``."""
    meta = _yaml_mapping(sy, 'scene.yaml')
    for key in ('voxel_size', 'origin', 'dims', 'metres_per_unit', 'source'):
        if key not in meta:
            raise SceneFormatError(f'{sy}: missing key {key!r}')
    size = _number(sy, 'voxel_size', meta['voxel_size'], positive=True)
    origin = _numbers(sy, 'origin', meta['origin'], 3)
    if not isinstance(meta['dims'], list) or len(meta['dims']) != 3:
        raise SceneFormatError(f'{sy}: dims: expected 3 integers [nx, ny, nz], found '
                               f'{meta["dims"]!r}'[:300])
    dims = [_count(sy, f'dims[{i}]', v, 1) for i, v in enumerate(meta['dims'])]
    if math.prod(dims) > MAX_VOXELS:
        raise SceneFormatError(f'{sy}: dims: {dims} make {math.prod(dims)} voxels, more than '
                               f'{MAX_VOXELS}')
    _number(sy, 'metres_per_unit', meta['metres_per_unit'], positive=True)
    try:
        grid = VoxelGrid(tuple(origin), size, tuple(dims))
    except SceneError as exc:
        raise SceneFormatError(f'{sy}: {exc}') from None
    return meta, grid


def _grid_fields(grid):
    """Return (origin, dims, voxel size) of a VoxelGrid as scene.yaml gives them (lists)."""
    return list(grid.origin), list(grid.dims), grid.size


def _read_points(folder, meta, grid):
    """Return points.npy's (N, 3) float64 [m], each inside ``grid`` and as many as scene.yaml
    says."""
    sy = folder / 'scene.yaml'
    origin, dims, size = _grid_fields(grid)
    points = _load_npy(folder / 'points.npy', 3)
    if len(points) == 0:
        raise SceneFormatError(f'{folder / "points.npy"}: no points (a scene needs at least one)')
    if 'points' in meta and _count(sy, 'points', meta['points'], 0) != len(points):
        raise SceneFormatError(f'{sy}: points: {meta["points"]}, but points.npy holds '
                               f'{len(points)} rows')
    # grid.voxel_index in float: a point at 1e300 must not wrap around in int64
    cell = np.floor((points - grid.origin_array) / grid.size)
    outside = np.flatnonzero(~np.all((cell >= 0) & (cell < np.asarray(dims)), axis=1))
    if len(outside):
        k = int(outside[0])
        raise SceneFormatError(
            f'{folder / "points.npy"}: row {k} {[round(float(v), 3) for v in points[k]]} '
            f'(and {len(outside) - 1} more) lies outside the voxel grid of scene.yaml (origin '
            f'{origin}, dims {dims}, voxel_size {size:g})')
    return points


def _read_cameras(folder, meta):
    """Return the Cameras of cameras.npy (None without one), as many as scene.yaml says."""
    sy = folder / 'scene.yaml'
    cameras = None
    if (folder / 'cameras.npy').is_file():
        cameras = Cameras.from_array(_load_npy(folder / 'cameras.npy', 9))
        for field, axes in (('image-up', cameras.up), ('optical', cameras.forward)):
            bad = np.flatnonzero(np.abs(np.linalg.norm(axes, axis=1) - 1.0) > 1e-6)
            if len(bad):
                raise SceneFormatError(f'{folder / "cameras.npy"}: row {int(bad[0])}: the '
                                       f'{field} axis is not a unit vector')
    n_cameras = 0 if cameras is None else len(cameras)
    if 'cameras' in meta and _count(sy, 'cameras', meta['cameras'], 0) != n_cameras:
        raise SceneFormatError(f'{sy}: cameras: {meta["cameras"]}, but the bundle holds '
                               f'{n_cameras} cameras' + ('' if cameras is not None
                                                         else ' (no cameras.npy)'))
    return cameras


def _read_map(folder, grid):
    """Return the OccupancyGrid of map.yaml and its image, which must cover ``grid``'s
    columns with its cells."""
    origin, dims, size = _grid_fields(grid)
    my = folder / 'map.yaml'
    mdoc = _yaml_mapping(my, 'map.yaml')
    for key in ('image', 'resolution', 'origin'):
        if key not in mdoc:
            raise SceneFormatError(f'{my}: missing key {key!r}')
    res = _number(my, 'resolution', mdoc['resolution'], positive=True)
    morigin = _numbers(my, 'origin', mdoc['origin'], 3)[:2]
    image = mdoc['image']
    if not isinstance(image, str) or not image or Path(image).name != image:
        raise SceneFormatError(f'{my}: image: expected the name of a file beside it, found '
                               f'{image!r}'[:300])
    if mdoc.get('mode', 'trinary') != 'trinary':
        raise SceneFormatError(f'{my}: mode: {mdoc["mode"]!r} is not supported (trinary)')
    negate = _count(my, 'negate', mdoc.get('negate', 0), 0)
    occ_t = _number(my, 'occupied_thresh', mdoc.get('occupied_thresh', OCCUPIED_THRESH))
    free_t = _number(my, 'free_thresh', mdoc.get('free_thresh', FREE_THRESH))
    if negate > 1 or not 0 <= free_t < occ_t <= 1:
        raise SceneFormatError(f'{my}: negate must be 0 or 1 and 0 <= free_thresh < '
                               f'occupied_thresh <= 1 (found {negate}, {free_t}, {occ_t})')
    if not math.isclose(res, size, rel_tol=1e-9):
        raise SceneFormatError(f'{my}: resolution: {res:g}, but the voxel grid of scene.yaml '
                               f'has voxel_size {size:g}')
    tol = 1e-9 * max(1.0, abs(origin[0]), abs(origin[1]))
    if abs(morigin[0] - origin[0]) > tol or abs(morigin[1] - origin[1]) > tol:
        raise SceneFormatError(f'{my}: origin: {morigin}, but the voxel grid of scene.yaml '
                               f'starts at {origin[:2]}')
    img, _ = read_pgm(folder / image)
    if img.shape != (dims[1], dims[0]):
        raise SceneFormatError(
            f'{folder / image}: image is {img.shape[1]} x {img.shape[0]} cells, the voxel '
            f'grid of scene.yaml has {dims[0]} x {dims[1]} columns (dims)')
    return image_to_occupancy(img, morigin, res, negate, occ_t, free_t)
