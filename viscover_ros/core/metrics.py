"""The figures of a run (SPEC.md, Metrics), and the replay that checks them from the poses.

Beside SPEC's figures, what search and rescue needs (issue 8):
- energy: the battery spent, distance + turn_energy x turning [m]; voxels_per_energy;
- voxels_above_terrain: the observed voxels (F u E) a camera standing on the ground could see,
  i.e. without the voxel centres below the terrain that SPEC's voxel visibility (a cone) counts
  as empty. The ground height of a column is min(0, its lowest scene point): the plane z = 0
  the robots drive on (alignment puts the ground there), lowered where the reconstruction has
  points below it (terrain falling away, as in Dubrovnik); a column without points keeps 0.
  A full voxel always counts (a point was seen in it). The rest of F u E is air: empty space
  seen through, which is information too (nothing stands there);
- voxels_full and mean_coverage (SPEC's) are the surfaces seen and how well.

Each of the three counts (observed F u E, full F, above the terrain) is given per metre driven
(the paper's Fig. 4 divides by the distance), as it stands when the batteries are spent (the
paper's stopping rule: every robot runs until its battery cannot pay for a move, so with the
same battery for every strategy the count itself is the figure of merit) and per metre of
battery spent (energy_m), the count made comparable across batteries and team sizes.

A robot is *wedged* when its bumps (each robot's ``bumps`` in per_robot, when the engine counts
them) reach WEDGED_MIN_BUMPS and exceed WEDGED_BUMP_SHARE of its moves (``wedged``): metrics.json
holds the counts of every move, not their order, so "bumps in a row on one goal" cannot be told
from it, but a share can, and by both engines alike.
"""

import math

import numpy as np

from viscover_ros.core.descriptor import describe
from viscover_ros.core.fusion import CoverageMap
from viscover_ros.core.visibility import Camera, Occluder, PointVisibility

METRICS_VERSION = 3  # 3: terrain_voxels_per_metre, bumps_max, robots_wedged

# A robot is wedged with at least WEDGED_MIN_BUMPS bumps on more than WEDGED_BUMP_SHARE of its
# moves: one that bumps on one move in ten keeps hitting what its map lacks, whatever stuck
# detection gives up; the minimum keeps a robot of few long moves that bumped once from
# counting. Chosen from the bumps of healthy robots and of issue 20's wedged one:
# docs/measurements/2026-12-20-bumps-per-robot.md.
WEDGED_MIN_BUMPS = 10
WEDGED_BUMP_SHARE = 0.1


def ground_heights(scene):
    """Return (nx, ny) float64 [m]: each column's ground height, min(0, lowest point)."""
    g = scene.grid
    nx, ny, _ = g.dims
    low = np.zeros((nx, ny))
    if len(scene.points):
        vi = g.voxel_index(scene.points)
        inside = g.inside(vi)
        np.minimum.at(low, (vi[inside, 0], vi[inside, 1]), scene.points[inside, 2])
    return low


def above_terrain(scene):
    """Return (V,) bool: voxels whose centre lies at or above their column's ground height."""
    g = scene.grid
    nx, ny, nz = g.dims
    zc = g.origin[2] + (np.arange(nz) + 0.5) * g.size
    return (zc[None, None, :] >= ground_heights(scene)[:, :, None]).ravel()


def _num(x, digits=None):
    """Return a JSON-safe float (None for NaN or inf)."""
    x = float(x)
    if not math.isfinite(x):
        return None
    return round(x, digits) if digits is not None else x


def wedged(entry):
    """Return whether the robot of a per_robot ``entry`` (its ``bumps`` and ``moves``) is
    wedged (see the module), or None when its bumps are not known."""
    bumps = entry.get('bumps')
    if bumps is None:
        return None
    return bumps >= WEDGED_MIN_BUMPS and bumps > WEDGED_BUMP_SHARE * entry['moves']


def _per(count, denominator):
    """Return count / denominator, JSON-safe, or None when either is missing or 0 [/m]."""
    if count is None or not denominator:
        return None
    return _num(count / denominator)


def team_metrics(team_map, per_robot, params, extra=None, terrain=None):
    """Return the metrics.json document.

    team_map: the union CoverageMap; per_robot: list of dicts with at least distance_m,
    rotations, rotation_rad, turning_rad, moves, observations; params: effective parameters;
    terrain: (V,) bool above_terrain mask, or None (voxels_above_terrain is then None).
    A robot's ``bumps``, when known, give bumps_max and robots_wedged (None when no robot's
    are).
    """
    observed, full, empty = team_map.counts()
    distance = float(sum(r['distance_m'] for r in per_robot))
    te = float(params.get('turn_energy', 0.0))
    energy = float(sum(r['distance_m'] + te * r['turning_rad'] for r in per_robot))
    above = None
    if terrain is not None:
        above = int(np.count_nonzero(team_map.full | (team_map.seen_empty & terrain)))
    mean_cov = team_map.mean_coverage()
    bumps = [int(r['bumps']) for r in per_robot if r.get('bumps') is not None]
    doc = {
        'metrics_version': METRICS_VERSION,
        'voxels_observed': observed,
        'voxels_full': full,
        'voxels_empty': empty,
        'distance_m': distance,
        'voxels_per_metre': _per(observed, distance),
        'full_voxels_per_metre': _per(full, distance),
        'terrain_voxels_per_metre': _per(above, distance),
        'energy_m': energy,
        'voxels_per_energy': _per(observed, energy),
        'full_voxels_per_energy': _per(full, energy),
        'voxels_above_terrain': above,
        'terrain_voxels_per_energy': _per(above, energy),
        'mean_coverage': _num(mean_cov),
        'coverage_deviation': _num(abs(mean_cov - params['lim_cov'])),
        'rotations': int(sum(r['rotations'] for r in per_robot)),
        'rotations_in_place': int(sum(r.get('rotations_in_place', 0) for r in per_robot)),
        'rotation_rad': float(sum(r['rotation_rad'] for r in per_robot)),
        'turning_rad': float(sum(r['turning_rad'] for r in per_robot)),
        'moves': int(sum(r['moves'] for r in per_robot)),
        # why the robots stopped, what they left, how well they knew where they were
        'robots_battery': sum(1 for r in per_robot if r.get('stopped') == 'battery'),
        'robots_max_steps': sum(1 for r in per_robot if r.get('stopped') == 'max_steps'),
        'battery_left_m': float(sum(r.get('battery_left_m', 0.0) for r in per_robot)),
        'unconverged': int(sum(r.get('unconverged', 0) for r in per_robot)),
        'localisation_error_max_m': float(max([r.get('localisation_error_max_m', 0.0)
                                               for r in per_robot] + [0.0])),
        'localisation_error_mean_m': float(np.mean([r.get('localisation_error_mean_m', 0.0)
                                                    for r in per_robot])) if per_robot else 0.0,
        'heading_error_max_rad': float(max([r.get('heading_error_max_rad', 0.0)
                                            for r in per_robot] + [0.0])),
        'observations': int(sum(r['observations'] for r in per_robot)),
        'bumps_max': max(bumps) if bumps else None,
        'robots_wedged': sum(wedged(r) for r in per_robot if r.get('bumps') is not None)
        if bumps else None,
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
