"""The figures of a run (SPEC.md, Metrics), and the replay that checks them from the poses."""

import math

import numpy as np

from viscover_ros.core.descriptor import describe
from viscover_ros.core.fusion import CoverageMap
from viscover_ros.core.visibility import Camera, Occluder, PointVisibility

METRICS_VERSION = 1


def _num(x, digits=None):
    """Return a JSON-safe float (None for NaN or inf)."""
    x = float(x)
    if not math.isfinite(x):
        return None
    return round(x, digits) if digits is not None else x


def team_metrics(team_map, per_robot, params, extra=None):
    """Return the metrics.json document.

    team_map: the union CoverageMap; per_robot: list of dicts with at least distance_m,
    rotations, rotation_rad, turning_rad, moves, observations; params: effective parameters.
    """
    observed, full, empty = team_map.counts()
    distance = float(sum(r['distance_m'] for r in per_robot))
    mean_cov = team_map.mean_coverage()
    doc = {
        'metrics_version': METRICS_VERSION,
        'voxels_observed': observed,
        'voxels_full': full,
        'voxels_empty': empty,
        'distance_m': distance,
        'voxels_per_metre': _num(observed / distance) if distance > 0 else None,
        'full_voxels_per_metre': _num(full / distance) if distance > 0 else None,
        'mean_coverage': _num(mean_cov),
        'coverage_deviation': _num(abs(mean_cov - params['lim_cov'])),
        'rotations': int(sum(r['rotations'] for r in per_robot)),
        'rotations_in_place': int(sum(r.get('rotations_in_place', 0) for r in per_robot)),
        'rotation_rad': float(sum(r['rotation_rad'] for r in per_robot)),
        'turning_rad': float(sum(r['turning_rad'] for r in per_robot)),
        'moves': int(sum(r['moves'] for r in per_robot)),
        'observations': int(sum(r['observations'] for r in per_robot)),
        'robots': len(per_robot),
        'strategy': params['strategy'],
        'seed': int(params['seed']),
        'per_robot': per_robot,
        'params': dict(sorted(params.items())),
    }
    if extra:
        doc.update(extra)
    return doc


def replay(scene, params, poses):
    """Fuse observations taken at poses (K, 3) (x, y, yaw) in order; return the CoverageMap.

    This is SPEC.md's check of observations.csv: visibility and eq. 8-9 from the poses alone.
    """
    cmap = CoverageMap(scene.grid.n_voxels)
    for _ in replay_steps(scene, params, poses, cmap):
        pass
    return cmap


def replay_steps(scene, params, poses, cmap):
    """Fuse the observations at poses (K, 3) (x, y, yaw) into ``cmap`` one at a time.

    Yield each core.descriptor.Observation right after it was fused, so that a caller can read
    the map after every step (the viewer's timeline does).
    """
    camera = Camera.from_params(params)
    occluder = None
    if params['occlusion']:
        occluder = Occluder(scene.grid, scene.point_voxels(), int(params['occlusion_min_points']))
    vis = PointVisibility(scene.points, camera, occluder)
    for pose in np.asarray(poses, dtype=np.float64).reshape(-1, 3):
        idx = vis.visible(pose)
        obs = describe(camera.centre(pose), camera.axis(pose[2]), scene.points[idx],
                       scene.grid, camera, occluder)
        cmap.fuse(obs)
        yield obs
