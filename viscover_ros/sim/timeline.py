"""A run replayed as a timeline: what a viewer needs to show the coverage growing, compactly.

The poses of observations.csv are replayed in fusion order through SPEC.md's visibility,
descriptor and fusion (eq. 3-9, ``metrics.replay_steps``), one observation at a time. Step k
(k = 1..K) is the map after the k-th observation; step 0 is the empty map. The timeline keeps,
exactly for every step: |F u E|, |F| and the mean psi^P over F (the coverage curve), and for
every voxel the first step at which it was full (when it appears). The colour of a voxel is its
fused psi^P, which changes whenever a later view sees it again; those changes are what makes a
timeline big, so three decimations keep it within a budget without changing what the eye tells
apart:

- psi^P is quantised to uint8 (steps of 1/255, finer than any colour map shows), and a change that
  leaves the quantised value as it was is not kept;
- level L (1, 2, 4, ...): when more than ``max_voxels`` voxels are ever full, voxels are merged
  L x L x L; a merged voxel is full once any child is, and its psi is the mean psi^P of its full
  children (so a uniform region keeps its colour);
- frames: when the changes of all steps exceed ``max_changes``, consecutive steps are grouped G
  at a time (G = 2, 4, 8, ...) and a voxel's change is kept once per frame, at its value at the
  frame's end. A voxel still appears at its exact step, with the psi it had then (``first_psi``);
  only re-colourings wait for the end of their frame. One frame for the whole run keeps at most
  one change per drawn voxel, so the changes never exceed max(max_changes, max_voxels).

With the defaults nothing is merged or grouped on the piazza; the 1e6-voxel scene of the
benchmark needs neither either for runs of a few hundred views.
"""

from dataclasses import dataclass

import numpy as np

from viscover_ros.core.fusion import CoverageMap, FIXED_ONE
from viscover_ros.core.metrics import replay_steps

MAX_VOXELS = 400_000  # voxels drawn at most (merged L x L x L above)
MAX_CHANGES = 3_000_000  # psi changes kept at most (steps grouped into frames above)
PSI_LEVELS = 255  # psi quantised to round(psi * 255), uint8


def quantise(psi):
    """Return psi (M,) float64 in [0, 1] as uint8 round(psi * 255)."""
    return np.rint(np.clip(np.asarray(psi, dtype=np.float64), 0.0, 1.0)
                   * PSI_LEVELS).astype(np.uint8)


@dataclass
class Timeline:
    """The replay of K observations over a grid, decimated (see the module docstring).

    steps: K; level: L; origin (3,) [m], size [m] (L times the scene's voxel edge) and dims (3,)
    of the drawn grid; observed, full: (K+1,) int64 |F u E| and |F| after each step;
    mean_coverage: (K+1,) float64 (NaN while F is empty); voxel: (S,) int64 flat ids of the drawn
    voxels ever full, sorted by first step (then id); first: (S,) int32 their first full step
    (1..K); first_psi: (S,) uint8 their quantised psi at that step; frame_end: (G,) int32 the
    last step of each frame (increasing, the last is K); change_offsets: (G+1,) int64 where each
    frame's changes start in change_slot / change_psi: (M,) int32 index into ``voxel`` and (M,)
    uint8 the quantised psi at the frame's end; cmap: the final fused map (full resolution).
    """

    steps: int
    level: int
    origin: np.ndarray
    size: float
    dims: tuple
    observed: np.ndarray
    full: np.ndarray
    mean_coverage: np.ndarray
    voxel: np.ndarray
    first: np.ndarray
    first_psi: np.ndarray
    frame_end: np.ndarray
    change_offsets: np.ndarray
    change_slot: np.ndarray
    change_psi: np.ndarray
    cmap: CoverageMap

    def psi_at(self, step):
        """Return (visible slots (S',) int64, their quantised psi (S',) uint8) at ``step``.

        What a viewer shows after applying every frame that ended by ``step``: the reference
        the page's JavaScript is tested against.
        """
        visible = int(np.searchsorted(self.first, step, side='right'))
        state = self.first_psi.copy()
        frames = int(np.searchsorted(self.frame_end, step, side='right'))
        end = int(self.change_offsets[frames])
        state[self.change_slot[:end]] = self.change_psi[:end]  # later entries win
        return np.arange(visible), state[:visible]


def describe_views(scene, params, poses):
    """Return the core.descriptor.Observation of each pose (K, 3) (x, y, yaw), as the replay
    describes it: a list that several timelines of the same views can share."""
    return list(replay_steps(scene, params, poses, CoverageMap(scene.grid.n_voxels)))


def _fused(cmap, observations):
    """Fuse ``observations`` into ``cmap`` one at a time, yielding each (as replay_steps)."""
    for obs in observations:
        cmap.fuse(obs)
        yield obs


def _fine_log(scene, params, poses, observations=None):
    """Replay ``poses`` (or fuse ``observations``, theirs); return (cmap, counts (K+1, 2)
    int64, mean (K+1,) float64, log).

    log: per step (ids (F,) int64 of the voxels the view saw full, their psi^P before and after
    the step (F,) float64 each, newly full (F,) bool).
    """
    n_voxels = scene.grid.n_voxels
    cmap = CoverageMap(n_voxels)
    observed = np.zeros(n_voxels, dtype=bool)
    fine_psi = np.zeros(n_voxels)
    steps = len(np.asarray(poses).reshape(-1, 3))
    views = (replay_steps(scene, params, poses, cmap) if observations is None
             else _fused(cmap, observations))
    counts = np.zeros((steps + 1, 2), dtype=np.int64)
    mean = np.full(steps + 1, np.nan)
    psi_sum = 0.0  # sum of psi^P over F, kept incrementally (float drift ~1e-15 per step)
    n_observed = n_full = 0
    log = []
    for step, obs in enumerate(views, start=1):
        ids = obs.full
        n = cmap.n[ids]
        psi = cmap.sum_fixed[ids] / (n.astype(np.float64) * FIXED_ONE)
        old = fine_psi[ids]
        fine_psi[ids] = psi
        new = n == 1
        psi_sum += float(np.sum(psi - old))
        n_full += int(np.count_nonzero(new))
        n_observed += int(np.count_nonzero(~observed[ids]))
        n_observed += int(np.count_nonzero(~observed[obs.empty]))
        observed[ids] = True
        observed[obs.empty] = True
        counts[step] = (n_observed, n_full)
        mean[step] = psi_sum / n_full if n_full else np.nan
        log.append((ids, old, psi, new))
    return cmap, counts, mean, log


def _parents(dims, level):
    """Return (a function: flat ids (M,) -> parent flat ids (M,), the merged grid's dims)."""
    dims = np.asarray(dims, dtype=np.int64)
    coarse = -(-dims // level)

    def parent(ids):
        ids = np.asarray(ids, dtype=np.int64)
        iz = ids % dims[2]
        rest = ids // dims[2]
        ix, iy = rest // dims[1], rest % dims[1]
        return ((ix // level) * coarse[1] + iy // level) * coarse[2] + iz // level
    return parent, tuple(int(v) for v in coarse)


def build_timeline(scene, params, poses, max_voxels=MAX_VOXELS, max_changes=MAX_CHANGES,
                   observations=None):
    """Replay observations at poses (K, 3) (x, y, yaw) [m, rad] on ``scene``; return a Timeline.

    params: the run's effective parameters (fov_deg, delta_min, delta_max, camera_height,
    occlusion, ...); max_voxels, max_changes: the decimation budgets (module docstring);
    observations: the K Observations of the poses already described (describe_views), or None.
    """
    grid = scene.grid
    cmap, counts, mean, log = _fine_log(scene, params, poses, observations)
    steps = len(log)
    ever = np.flatnonzero(cmap.n)
    level = 1
    while True:
        parent, dims = _parents(grid.dims, level)
        if len(np.unique(parent(ever))) <= max_voxels or level >= max(grid.dims):
            break
        level *= 2
    n_coarse = int(np.prod(dims))
    # per step, the merged voxels it touched and their quantised psi after it
    coarse_sum = np.zeros(n_coarse)
    coarse_cnt = np.zeros(n_coarse, dtype=np.int64)
    first = np.zeros(n_coarse, dtype=np.int64)
    first_psi = np.zeros(n_coarse, dtype=np.uint8)
    per_step = []
    for step, (ids, old, psi, new) in enumerate(log, start=1):
        par = parent(ids)
        np.add.at(coarse_sum, par, psi - old)
        np.add.at(coarse_cnt, par, new.astype(np.int64))
        up = np.unique(par)
        value = quantise(coarse_sum[up] / coarse_cnt[up])
        born = first[up] == 0
        first[up[born]] = step
        first_psi[up[born]] = value[born]
        per_step.append((up, value))
    order = np.lexsort((np.arange(n_coarse), first))
    order = order[first[order] > 0]
    slot_of = np.full(n_coarse, -1, dtype=np.int64)
    slot_of[order] = np.arange(len(order))
    group = 1
    while True:
        frame_end, offsets, slots, values = _frames(per_step, slot_of, first_psi[order], group)
        if len(slots) <= max_changes or group >= steps:
            break
        group *= 2
    origin = np.asarray(grid.origin, dtype=np.float64)
    return Timeline(steps, level, origin, float(grid.size) * level, dims, counts[:, 0].copy(),
                    counts[:, 1].copy(), mean, order.astype(np.int64),
                    first[order].astype(np.int32), first_psi[order], frame_end, offsets,
                    slots, values, cmap)


def _frames(per_step, slot_of, first_psi, group):
    """Return (frame_end, offsets, slots, values) grouping steps ``group`` at a time.

    A slot's value is kept in a frame only when it differs from the value the viewer shows
    before that frame (its first_psi, or its last kept value).
    """
    steps = len(per_step)
    state = first_psi.copy()
    ends, offsets, slots, values = [], [0], [], []
    for start in range(0, steps, group):
        chunk = per_step[start:start + group]
        ids = np.concatenate([c[0] for c in chunk]) if chunk else np.zeros(0, np.int64)
        val = np.concatenate([c[1] for c in chunk]) if chunk else np.zeros(0, np.uint8)
        # the last value of each id in the frame: unique over the reversed arrays
        _, last = np.unique(ids[::-1], return_index=True)
        pick = len(ids) - 1 - last
        s = slot_of[ids[pick]]
        v = val[pick]
        keep = state[s] != v
        s, v = s[keep], v[keep]
        state[s] = v
        order = np.argsort(s, kind='stable')
        slots.append(s[order].astype(np.int32))
        values.append(v[order])
        ends.append(min(start + group, steps))
        offsets.append(offsets[-1] + int(keep.sum()))
    cat = (np.concatenate(slots) if slots else np.zeros(0, np.int32),
           np.concatenate(values) if values else np.zeros(0, np.uint8))
    return (np.asarray(ends, dtype=np.int32), np.asarray(offsets, dtype=np.int64), *cat)
