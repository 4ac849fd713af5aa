"""What the benchmark measures and how much, its targets, and how it times things."""

from dataclasses import dataclass, field
import statistics
import time

AGREEMENT_TOL = 1e-9  # rewards agree to this fraction of the largest reward
MAP_TOL = 1e-9  # fused psi agree to this (the fast sums are fixed point, 2^-33 per observation)
PAPER_LOCAL_CELLS = 21  # the paper's local grid side [cells]
BAL_PROBLEMS = {'trafalgar': 'trafalgar/problem-21-11315-pre.txt.bz2',
                'dubrovnik': 'dubrovnik/problem-16-22106-pre.txt.bz2'}
DEFAULT_SCENES = ('piazza', 'trafalgar', 'dubrovnik', 'synthetic:1e6')
QUICK_SCENES = ('piazza',)
# (points, voxels, layers) of the scale series; the last is a city district: about 1 km x 1 km
# of 1 m voxels, 10 layers
SERIES = ((10_000, 10_000, 20), (100_000, 100_000, 20), (1_000_000, 1_000_000, 20),
          (4_000_000, 4_000_000, 20), (10_000_000, 10_000_000, 10))
QUICK_SERIES = ((10_000, 10_000, 20), (100_000, 100_000, 20))
MEMORY_SCENE = (1_000_000, 1_000_000)  # (points, voxels) of the memory figure
QUICK_MEMORY_SCENE = (100_000, 100_000)
PAPER_GRID_STRATEGIES = ('coordinated', 'uncoordinated', 'random')
PAPER_GRID_ROBOTS = (1, 2, 3, 4)  # as config/experiments/paper.yaml
PAPER_GRID_REPETITIONS = 10
SYNTH_LAYERS = 20  # voxel layers of the synthetic scale scenes by default (z from -1 m to 19 m)
SYNTH_BUILDING_COVER = 0.2  # share of the ground under buildings
MB = 2**20

TARGET_MAP_MS_TRAFALGAR = 20.0  # whole-map decision on Trafalgar [ms]
TARGET_MAP_MS_1E6 = 300.0  # whole-map decision on a 1e6-voxel scene [ms]
TARGET_MAP_MS_1E7 = 500.0  # whole-map decision on a 1e7-voxel scene (a city district) [ms]
TARGET_MEMORY_MB_1E7 = 1536.0  # peak resident memory of the 1e7-voxel series scene [MB]
TARGET_LOCAL_SPEEDUP = 100.0  # local-grid decision, times faster than the baseline
TARGET_INTEGRATION = 5e6  # visible points per second
TARGET_MEMORY_MB = 300.0  # peak resident memory of the 1e6-voxel, 1e6-point scene [MB]
TARGET_PAPER_GRID_S = 600.0  # the paper grid of issue 4, headless [s]


@dataclass
class Config:
    """How much work each measurement does."""

    repeat: int = 5  # timed runs of each fast figure (median)
    observations: int = 20  # observations fused per scene
    local_sample: int = 300  # baseline candidates timed when the local grid is too slow whole
    map_sample: int = 200  # baseline candidates timed for the whole map
    baseline_budget: float = 30.0  # run a baseline decision whole when it takes less [s]
    timing_budget: float = 20.0  # stop repeating a measurement after this long [s]
    memory_scene: tuple = MEMORY_SCENE
    memory_observations: int = 30
    series: tuple = SERIES
    seed: int = 0

    @classmethod
    def quick(cls):
        """Return the short configuration for CI (a few seconds)."""
        return cls(repeat=2, observations=6, local_sample=40, map_sample=20,
                   baseline_budget=0.0, timing_budget=3.0, memory_scene=QUICK_MEMORY_SCENE,
                   memory_observations=10, series=QUICK_SERIES)


@dataclass
class Figure:
    """One row of the table. ratio > 1 means the fast path is better by that factor."""

    key: str
    label: str
    unit: str
    fast: float
    baseline: float
    ratio: float
    target: str = ''
    met: bool | None = None
    note: str = ''
    extra: dict = field(default_factory=dict)


def median_time(fn, repeat, budget, setup=None):
    """Return (median [s], all runs [s]) of ``fn()`` run ``repeat`` times (at least once).

    setup: called before each run, untimed; its result is passed to fn. Stops early once the
    runs have taken ``budget`` seconds.
    """
    runs = []
    spent = 0.0
    for _ in range(max(1, repeat)):
        arg = setup() if setup is not None else None
        t = time.perf_counter()
        fn(arg) if setup is not None else fn()
        dt = time.perf_counter() - t
        runs.append(dt)
        spent += dt
        if spent > budget:
            break
    return statistics.median(runs), runs
