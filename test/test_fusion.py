"""The fused map (eq. 9) and the per-voxel gain (eq. 13)."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from viscover_ros.core.descriptor import Observation
from viscover_ros.core.fusion import CoverageMap

V = 40  # voxels of the maps below


@st.composite
def observation(draw):
    """A random Observation over V voxels: sorted unique full ids with psi, disjoint empties."""
    ids = draw(st.lists(st.integers(0, V - 1), unique=True, max_size=V))
    n_full = draw(st.integers(0, len(ids)))
    full = np.array(sorted(ids[:n_full]), dtype=np.int64)
    empty = np.array(sorted(ids[n_full:]), dtype=np.int64)
    psi = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n_full, max_size=n_full)),
                   dtype=np.float64)
    return Observation(full, psi, empty, n_full)


def _fused(observations):
    cmap = CoverageMap(V)
    for obs in observations:
        cmap.fuse(obs)
    return cmap


@settings(max_examples=200, deadline=None)
@given(st.lists(observation(), max_size=12), st.randoms(use_true_random=False))
def test_fusion_is_order_independent(observations, random):
    shuffled = list(observations)
    random.shuffle(shuffled)
    a, b = _fused(observations), _fused(shuffled)
    assert a == b
    assert np.array_equal(a.psi(), b.psi())
    assert np.array_equal(a.gain(0.5), b.gain(0.5))
    assert a.counts() == b.counts()
    assert (np.isnan(a.mean_coverage()) and np.isnan(b.mean_coverage())) \
        or a.mean_coverage() == b.mean_coverage()


@settings(max_examples=100, deadline=None)
@given(st.lists(observation(), max_size=10), st.integers(0, 10))
def test_merging_two_halves_equals_fusing_all(observations, cut):
    left, right = _fused(observations[:cut]), _fused(observations[cut:])
    left.merge(right)
    assert left == _fused(observations)


@settings(max_examples=200, deadline=None)
@given(st.lists(observation(), max_size=10))
def test_fused_map_matches_a_plain_reference(observations):
    cmap = _fused(observations)
    n = np.zeros(V, int)
    total = np.zeros(V)
    seen_empty = np.zeros(V, bool)
    for obs in observations:
        for k, p in zip(obs.full, obs.psi):
            n[k] += 1
            total[k] += p
        for k in obs.empty:
            seen_empty[k] = True
    assert np.array_equal(cmap.n, n)
    assert np.array_equal(cmap.full, n > 0)
    assert np.array_equal(cmap.empty, seen_empty & (n == 0))
    psi = np.divide(total, n, out=np.zeros(V), where=n > 0)
    assert cmap.psi() == pytest.approx(psi, abs=1e-9)
    psi_hat = np.where(seen_empty & (n == 0), 0.0, 0.3)
    assert cmap.gain(0.3) == pytest.approx(np.abs(psi_hat - psi) / (n + 1), abs=1e-9)
    observed, full, empty = cmap.counts()
    assert (observed, full, empty) == (int(((n > 0) | seen_empty).sum()), int((n > 0).sum()),
                                       int((seen_empty & (n == 0)).sum()))


def test_gain_hand_computed():
    cmap = CoverageMap(4)
    cmap.fuse(Observation(np.array([0, 1]), np.array([0.5, 0.2]), np.array([2]), 2))
    cmap.fuse(Observation(np.array([1]), np.array([0.6]), np.array([0, 2]), 1))
    # voxel 0: full once, psi 0.5 (seen empty later, still full): |0.5 - 0.5| / 2 = 0
    # voxel 1: full twice, psi (0.2 + 0.6) / 2 = 0.4: |0.5 - 0.4| / 3 = 1/30
    # voxel 2: only ever empty: |0 - 0| / 1 = 0; voxel 3: unseen: |0.5 - 0| / 1 = 0.5
    assert cmap.gain(0.5) == pytest.approx([0.0, 1.0 / 30.0, 0.0, 0.5], abs=1e-9)
    assert cmap.counts() == (3, 2, 1)
    assert cmap.mean_coverage() == pytest.approx(0.45, abs=1e-9)


def test_gain_cache_follows_changes():
    cmap = CoverageMap(3)
    assert list(cmap.gain(0.5)) == [0.5, 0.5, 0.5]
    cmap.fuse(Observation(np.array([1]), np.array([1.0]), np.array([0]), 1))
    assert cmap.gain(0.5) == pytest.approx([0.0, 0.25, 0.5])
    assert cmap.gain(0.8) == pytest.approx([0.0, 0.1, 0.8])


def test_copy_and_checkpoint_round_trip():
    cmap = CoverageMap(5)
    cmap.fuse(Observation(np.array([0, 3]), np.array([0.25, 0.75]), np.array([1]), 4))
    twin = cmap.copy()
    back = CoverageMap.from_arrays({k: np.array(v) for k, v in cmap.to_arrays().items()})
    assert twin == cmap and back == cmap and back.observations == 1
    twin.fuse(Observation(np.array([1]), np.array([0.5]), np.array([], dtype=np.int64), 1))
    assert twin != cmap
    assert cmap.n[1] == 0


def _whole_grid(cmap):
    """counts and mean_coverage computed over the whole grid (the definitions, no cache)."""
    f = cmap.n > 0
    empty = int(np.count_nonzero(cmap.seen_empty & ~f))
    full = int(np.count_nonzero(f))
    mean = (float(np.mean(cmap.sum_fixed[f] / (cmap.n[f].astype(np.float64) * 2**32)))
            if f.any() else float('nan'))
    return (full + empty, full, empty), mean


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(observation(), st.sampled_from(['ask', 'skip', 'merge', 'restore'])),
                max_size=14))
def test_counts_and_mean_coverage_follow_every_change_bit_for_bit(steps):
    """The sets F and E kept up to date from the fusions (CoverageMap._tally) give the same
    counts and the same mean bits as a pass over the grid, whether asked after every fusion,
    after several (repeated ids), or after a merge or a restore (changes it is not told of)."""
    cmap = CoverageMap(V)
    for obs, then in steps:
        cmap.fuse(obs)
        if then == 'merge':
            other = CoverageMap(V)
            other.fuse(obs)
            cmap.merge(other)
        elif then == 'restore':
            cmap = CoverageMap.from_arrays({k: np.array(v) for k, v in cmap.to_arrays().items()})
        if then != 'skip':
            counts, mean = _whole_grid(cmap)
            assert cmap.counts() == counts
            got = cmap.mean_coverage()
            assert (np.isnan(got) and np.isnan(mean)) or got == mean
    counts, mean = _whole_grid(cmap)
    assert cmap.counts() == counts
    assert (np.isnan(cmap.mean_coverage()) and np.isnan(mean)) or cmap.mean_coverage() == mean
