"""Peak resident memory, each measured in a fresh interpreter (bench/probe.py)."""

import json
import os
from pathlib import Path
import subprocess
import sys

from viscover_ros.bench.config import Figure, SYNTH_LAYERS, TARGET_MEMORY_MB
from viscover_ros.bench.scenes import scale_scene
from viscover_ros.util import atomic, procs
from viscover_ros.util.errors import ViscoverError


def memory_probe(mode, n_points, n_voxels, observations, seed=0, layers=SYNTH_LAYERS):
    """Run one memory measurement in a fresh interpreter; return its report (dict).

    mode 'fast': load a scale scene bundle, build a CoverageController, fuse ``observations``
    observations, take one whole-map decision. 'plain': the same with the baseline (dict
    fusion; plain rewards of a few candidates: its peak is per candidate). 'floor': the
    interpreter with numpy and scipy imported, nothing else.
    """
    # a scratch folder (not tempfile's): a bench killed midway leaves one the next removes
    with atomic.scratch_folder('viscover-bench') as tmp:
        if mode != 'floor':
            scale_scene(n_points, n_voxels, seed, layers=layers).save(Path(tmp) / 'scene')
        cmd = [sys.executable, '-m', 'viscover_ros.bench.probe', mode, str(Path(tmp) / 'scene'),
               str(observations), str(seed)]
        # the child imports exactly what this process imports (not whatever the cwd holds)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        # the lifeline ends the probe if this process is killed (procs)
        out = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=tmp,
                             **procs.popen_kwargs(env))
    if out.returncode != 0:
        raise ViscoverError(f'memory probe {mode} failed: {out.stderr.strip()[-400:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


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
