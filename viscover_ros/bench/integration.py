"""Observation integration (eq. 8 + 9): the fast descriptor and fusion beside the baseline's."""

import numpy as np

from viscover_ros.bench.config import MAP_TOL, median_time
from viscover_ros.bench.scenes import plain_grid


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
                               setup=lambda: CoverageController.from_params(scene, params))
    ctrl = CoverageController.from_params(scene, params)
    fuse_all(ctrl)

    origin, size, dims = plain_grid(scene)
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
