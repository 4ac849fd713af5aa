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

``--series`` adds synthetic scenes of growing size (1e4 .. 1e7 voxels) and ``--plot`` draws
how each cost grows (log-log, PNG and SVG).

The parts, each importing only those below it (and the core), never the CLI:

    config       what is measured and how much (Config), the targets, Figure, median_time
    scenes       the scenes (BAL problems, bundles, synthetic scale scenes), the baseline module
    integration  observation integration (eq. 8 + 9) and the maps' agreement
    decisions    one decision, local grid and whole map, and the rewards' and goals' agreement
    episodes     headless episodes and the paper grid
    memory       peak memory, each in a fresh interpreter running ``probe``
    series       the scale series and its plot
    report       one scene's figures, the whole run (``run``), the table and the JSON

``viscover bench`` (viscover_ros/cli/bench.py) parses the command line and calls ``run``.
"""

from viscover_ros.bench.config import Config, Figure
from viscover_ros.bench.decisions import bench_decision, decision_agreement
from viscover_ros.bench.episodes import bench_episode, bench_paper_grid
from viscover_ros.bench.integration import bench_integration, map_agreement
from viscover_ros.bench.memory import bench_memory, memory_probe
from viscover_ros.bench.report import bench_scene, format_table, machine_info, run
from viscover_ros.bench.scenes import (
                                       bal_dir,
                                       default_scenes,
                                       load_baseline,
                                       load_scene,
                                       observation_poses,
                                       scale_scene,
)
from viscover_ros.bench.series import bench_series, plot_series

__all__ = ['Config', 'Figure', 'bal_dir', 'bench_decision', 'bench_episode', 'bench_integration',
           'bench_memory', 'bench_paper_grid', 'bench_scene', 'bench_series', 'decision_agreement',
           'default_scenes', 'format_table', 'load_baseline', 'load_scene', 'machine_info',
           'map_agreement', 'memory_probe', 'observation_poses', 'plot_series', 'run',
           'scale_scene']
