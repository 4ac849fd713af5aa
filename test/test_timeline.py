"""The replayed timeline of a run (core.timeline): what the viewer shows at every step.

Each step is checked against a fresh replay of the observations up to that step
(core.metrics.replay), and the decimations against the full-resolution timeline aggregated by
plain numpy here.
"""

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.metrics import replay
from viscover_ros.sim.episode import run_episode
from viscover_ros.sim.timeline import build_timeline, quantise


@pytest.fixture(scope='module')
def episode(piazza):
    """A short 2-robot coordinated run on the piazza: (params, poses (K, 3), metrics)."""
    params = P.resolve(overrides={'robots': 2, 'max_travel': 40.0, 'seed': 4})
    result = run_episode(piazza, params)
    poses = np.array([row[2:5] for row in result.observations])
    return params, poses, result.metrics


@pytest.fixture(scope='module')
def timeline(piazza, episode):
    params, poses, _ = episode
    return build_timeline(piazza, params, poses)


def test_every_step_is_the_replay_of_the_views_up_to_it(piazza, episode, timeline):
    params, poses, metrics = episode
    k_all = len(poses)
    assert timeline.steps == k_all >= 6
    assert (timeline.observed[-1], timeline.full[-1]) == (metrics['voxels_observed'],
                                                          metrics['voxels_full'])
    assert timeline.observed[0] == timeline.full[0] == 0
    for k in sorted({1, 2, k_all // 2, k_all - 1, k_all}):
        cmap = replay(piazza, params, poses[:k])
        observed, full, _ = cmap.counts()
        assert (timeline.observed[k], timeline.full[k]) == (observed, full), k
        assert timeline.mean_coverage[k] == pytest.approx(cmap.mean_coverage(), abs=1e-12)
        slots, psi = timeline.psi_at(k)
        # exactly the voxels full after k views are shown, each with its fused psi (uint8)
        assert np.array_equal(np.sort(timeline.voxel[slots]), np.flatnonzero(cmap.n))
        assert np.array_equal(psi, quantise(cmap.psi()[timeline.voxel[slots]]))


def test_voxels_appear_in_order_and_changes_are_real_changes(timeline):
    assert np.all(np.diff(timeline.first) >= 0) and timeline.first[0] >= 1
    assert timeline.level == 1 and len(timeline.frame_end) == timeline.steps  # no decimation
    state = timeline.first_psi.copy()
    for f in range(len(timeline.frame_end)):
        lo, hi = timeline.change_offsets[f], timeline.change_offsets[f + 1]
        slots, values = timeline.change_slot[lo:hi], timeline.change_psi[lo:hi]
        # a change is kept only when it changes what is shown, for a voxel already shown
        assert np.all(state[slots] != values)
        assert np.all(timeline.first[slots] <= timeline.frame_end[f])
        state[slots] = values


def test_merged_voxels_carry_the_mean_psi_and_earliest_step_of_their_children(
        piazza, episode, timeline):
    params, poses, _ = episode
    fine_ids = timeline.voxel
    merged = build_timeline(piazza, params, poses, max_voxels=len(fine_ids) // 4)
    assert merged.level >= 2
    assert len(merged.voxel) <= len(fine_ids) // 4
    level = merged.level
    idx = np.stack(np.unravel_index(fine_ids, piazza.grid.dims), axis=1) // level
    parent = np.ravel_multi_index(idx.T, merged.dims)
    # earliest step of the children, and the mean fused psi of the children at the end
    first = {}
    for p, f in zip(parent, timeline.first):
        first[p] = min(first.get(p, f), f)
    psi = timeline.cmap.psi()[fine_ids]
    mean = {p: psi[parent == p].mean() for p in np.unique(parent)}
    assert sorted(first) == sorted(merged.voxel.tolist())
    assert [first[v] for v in merged.voxel] == merged.first.tolist()
    slots, shown = merged.psi_at(merged.steps)
    assert np.array_equal(shown, quantise([mean[v] for v in merged.voxel[slots]]))
    # the counts of the curve are never merged
    assert np.array_equal(merged.observed, timeline.observed)


def test_frames_group_steps_but_voxels_appear_at_their_exact_step(piazza, defaults):
    # 24 views from a circle around the square's centre, each looking across it: the voxels
    # in the middle are seen again and again, and their psi changes with every view
    angle = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    poses = np.column_stack([8.0 * np.cos(angle), 8.0 * np.sin(angle), angle + np.pi])
    params = defaults
    timeline = build_timeline(piazza, params, poses)
    # one frame for the whole run: at most one change per voxel (its value at the end)
    single = build_timeline(piazza, params, poses, max_changes=0)
    assert len(single.frame_end) == 1 and single.frame_end[0] == single.steps
    assert len(single.change_slot) == len(np.unique(single.change_slot)) <= len(single.voxel)
    budget = (len(single.change_slot) + len(timeline.change_slot)) // 2
    grouped = build_timeline(piazza, params, poses, max_changes=budget)
    assert 1 < len(grouped.frame_end) < grouped.steps
    assert len(grouped.change_slot) <= budget < len(timeline.change_slot)
    assert np.array_equal(grouped.voxel, timeline.voxel)
    assert np.array_equal(grouped.first, timeline.first)
    for k in range(grouped.steps + 1):  # which voxels are shown is exact at every step
        assert np.array_equal(grouped.psi_at(k)[0], timeline.psi_at(k)[0])
    for end in grouped.frame_end:  # colours are exact at the end of every frame
        assert np.array_equal(grouped.psi_at(int(end))[1], timeline.psi_at(int(end))[1])


def test_no_views_gives_an_empty_timeline(piazza, defaults):
    empty = build_timeline(piazza, defaults, np.zeros((0, 3)))
    assert empty.steps == 0 and len(empty.voxel) == 0 and len(empty.change_slot) == 0
    assert empty.observed.tolist() == [0] and np.isnan(empty.mean_coverage[0])
