"""The memory probe: one measurement in a fresh interpreter, printed as one JSON line.

    python -m viscover_ros.bench.probe fast|plain|floor SCENE_FOLDER OBSERVATIONS SEED
"""

import json
from pathlib import Path
import sys

import numpy as np

from viscover_ros.bench.config import MB
from viscover_ros.bench.decisions import sample_candidates
from viscover_ros.bench.scenes import load_baseline, observation_poses, plain_grid
from viscover_ros.core import params as P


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


def probe_main(mode, folder, observations, seed):
    """Body of the memory probe subprocess; prints one JSON line."""
    import scipy.fft
    import scipy.ndimage
    import scipy.spatial  # noqa: F401

    report = {'mode': mode}
    if mode != 'floor':
        from viscover_ros.core.visibility import Camera, PointVisibility
        from viscover_ros.scene.model import Scene

        scene = Scene.load(folder)
        params = dict(P.resolve(), candidates='map')
        rng = np.random.default_rng(seed)
        poses = observation_poses(scene, observations, rng)
        vis = PointVisibility(scene.points, Camera.from_params(params))
        report.update(points=int(len(scene.points)), voxels=scene.grid.n_voxels)
        if mode == 'fast':
            from viscover_ros.core.controller import CoverageController

            ctrl = CoverageController.from_params(scene, params)
            for pose in poses:
                ctrl.observe(0, pose, scene.points[vis.visible(pose)])
            d = ctrl.next_goal(0, poses[0])
            report['candidates'] = d.candidates
        else:
            base = load_baseline()
            origin, size, dims = plain_grid(scene)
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
            planner.decide(gain, poses[0], sample_candidates(cands, min(5, len(cands)), rng, None))
            report['candidates'] = len(cands)
    report['peak_mb'] = _vm_peak_mb()
    print(json.dumps(report))


if __name__ == '__main__':
    from viscover_ros.util import procs

    procs.watch_from_env()  # exit if the benchmark that started this probe dies
    probe_main(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
