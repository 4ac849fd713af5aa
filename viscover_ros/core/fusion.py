"""The fused coverage map (eq. 9) and the per-voxel gain of eq. 13.

Per voxel: n_k, the observations in which v_k was full; the sum of those psi_k; and whether it
was ever seen empty. psi^P_k = sum_k / n_k (0 when n_k = 0); F = {n_k > 0};
E = {seen empty and n_k = 0}.

The sums are kept in fixed point (units of 2^-32) in int64, so fusing is exactly
order-independent (integer addition is associative; float addition is not). psi is quantised by
at most 2^-33 ~ 1.2e-10 per observation, far below anything the metrics report.
"""

from collections import deque

import numpy as np

FIXED_ONE = 2**32  # fixed-point unit of the psi sums
INCREMENTAL_SHARE = 0.25  # update the cached gain in place while fewer voxels than this changed
CHANGE_LOG = 64  # fusions remembered by changed_since (derived fields update from them)
AREA, QUALITY = 'area', 'quality'  # the roles of a robot: what its gain rewards (``gain``)


def to_fixed(psi):
    """Return psi (K,) float64 in [0, 1] as int64 fixed point."""
    return np.rint(np.asarray(psi, dtype=np.float64) * FIXED_ONE).astype(np.int64)


class CoverageMap:
    """The fused map of a set of observations over a grid of ``n_voxels`` voxels."""

    def __init__(self, n_voxels):
        self.n_voxels = int(n_voxels)
        self.n = np.zeros(self.n_voxels, dtype=np.int32)
        self.sum_fixed = np.zeros(self.n_voxels, dtype=np.int64)
        self.seen_empty = np.zeros(self.n_voxels, dtype=bool)
        self.observations = 0
        self.version = 0  # bumped by every change; caches of derived fields key on it
        self._gain = None  # (lim_cov, version, (V,) float64) of the last gain computed
        self._quality = None  # the same, of the QUALITY role's gain
        self._touched = []  # voxel ids fused since then ...
        self._touched_count = 0
        self._touched_version = -1  # ... a complete account up to this version
        self._changes = deque(maxlen=CHANGE_LOG)  # (version after, voxel ids) of recent fusions
        self._sets = None  # (version, F's sorted ids, (V,) bool F, (V,) bool E, |E|): _tally

    def fuse(self, obs):
        """Fuse one Observation (eq. 9). Its ``full`` ids must be unique (they are, sorted)."""
        tracked = self._touched_version == self.version
        self.n[obs.full] += 1
        self.sum_fixed[obs.full] += to_fixed(obs.psi)
        self.seen_empty[obs.empty] = True
        self.observations += 1
        self.version += 1
        if tracked:
            self._touched += [obs.full, obs.empty]
            self._touched_count += len(obs.full) + len(obs.empty)
            self._touched_version = self.version
        self._changes.append((self.version, obs.full, obs.empty))

    def changed_since(self, version):
        """Return the voxel ids (K,) int64 whose n, psi or emptiness may differ from ``version``.

        Only fusions are remembered (the last CHANGE_LOG of them); None when the change from
        ``version`` is not known (too old, a merge, a restore): the caller recomputes all.
        The ids may repeat.
        """
        if version == self.version:
            return np.zeros(0, dtype=np.int64)
        if version > self.version or not self._changes or self._changes[0][0] > version + 1:
            return None
        parts = []
        expect = version + 1
        for v, full, empty in self._changes:
            if v <= version:
                continue
            if v != expect:
                return None  # a change that was not a fusion happened in between
            parts += [full, empty]
            expect += 1
        if expect != self.version + 1:
            return None
        return np.concatenate(parts).astype(np.int64, copy=False)

    def merge(self, other):
        """Fuse every observation of another map into this one (the union of two teams' maps)."""
        self.n += other.n
        self.sum_fixed += other.sum_fixed
        self.seen_empty |= other.seen_empty
        self.observations += other.observations
        self.version += 1

    def copy(self):
        """Return an independent copy."""
        out = CoverageMap(self.n_voxels)
        out.n[:] = self.n
        out.sum_fixed[:] = self.sum_fixed
        out.seen_empty[:] = self.seen_empty
        out.observations = self.observations
        out.version = self.version
        return out

    def __eq__(self, other):
        return (isinstance(other, CoverageMap) and self.n_voxels == other.n_voxels
                and np.array_equal(self.n, other.n)
                and np.array_equal(self.sum_fixed, other.sum_fixed)
                and np.array_equal(self.seen_empty, other.seen_empty))

    @property
    def full(self):
        """Return (V,) bool, the set F."""
        return self.n > 0

    @property
    def empty(self):
        """Return (V,) bool, the set E (a voxel that was ever full counts as full)."""
        return self.seen_empty & (self.n == 0)

    def psi(self):
        """Return psi^P (V,) float64 (0 outside F)."""
        out = np.zeros(self.n_voxels, dtype=np.float64)
        f = self.n > 0
        out[f] = self.sum_fixed[f] / (self.n[f].astype(np.float64) * FIXED_ONE)
        return out

    def gain(self, lim_cov=0.5, role=AREA):
        """Return delta_k (V,) float64 = |psi_hat_k - psi^P_k| / (n_k + 1) (eq. 13).

        role: AREA (eq. 13 as it stands) or QUALITY (the gain of the full voxels only: views
        that bring the coverage of surfaces already seen towards lim_cov, such as surfaces
        seen from one side; unseen voxels gain 0), the roles of a mixed team.

        psi_hat is 0 on E and lim_cov elsewhere, so an unseen voxel gains lim_cov and one known
        to be empty gains 0. Cached until the map changes; after a few fusions only the voxels
        they touched are recomputed (into a fresh array: one handed out is never changed), so
        a decision after each observation does not pay for the whole grid. Any other change
        (merge, or the arrays edited with a version bump) recomputes everything.
        """
        lim = float(lim_cov)
        if role == QUALITY:
            return self._quality_gain(lim)
        cached = self._gain
        if cached is not None and cached[0] == lim:
            if cached[1] == self.version:
                return cached[2]
            if (self._touched_version == self.version
                    and self._touched_count <= INCREMENTAL_SHARE * self.n_voxels):
                g = cached[2].copy()
                if self._touched_count:
                    ids = np.concatenate(self._touched)
                    g[ids] = _gain_of(self.n[ids], self.sum_fixed[ids], self.seen_empty[ids], lim)
                self._remember(lim, g)
                return g
        g = _gain_of(self.n, self.sum_fixed, self.seen_empty, lim)
        self._remember(lim, g)
        return g

    def _quality_gain(self, lim):
        """Return the QUALITY gain: eq. 13's on the full voxels, 0 elsewhere (cached)."""
        cached = self._quality
        if cached is not None and cached[:2] == (lim, self.version):
            return cached[2]
        g = self.gain(lim).copy()
        g[self.n == 0] = 0.0
        self._quality = (lim, self.version, g)
        return g

    def _remember(self, lim, g):
        self._gain = (lim, self.version, g)
        self._touched = []
        self._touched_count = 0
        self._touched_version = self.version

    def counts(self):
        """Return (observed |F u E|, full |F|, empty |E|)."""
        full, _, _, empty = self._tally()
        return len(full) + empty, len(full), empty

    def mean_coverage(self):
        """Return the mean of psi^P over F (NaN when F is empty).

        The mean of the same values in the same (voxel id) order as over the mask ``n > 0``,
        so the same bits, from F's ids kept up to date instead of a pass over the grid.
        """
        full = self._tally()[0]
        if not len(full):
            return float('nan')
        return float(np.mean(self.sum_fixed[full] / (self.n[full].astype(np.float64)
                                                     * FIXED_ONE)))

    def _tally(self):
        """Return (F's sorted ids (F,) int64, F (V,) bool, E (V,) bool, |E|) of this version.

        An episode asks after every fusion; a fusion changes only its own voxels (n only
        grows, seen_empty only becomes True), so the sets are updated at those voxels
        (changed_since) and computed over the whole grid only when the change is not known.
        """
        sets = self._sets
        if sets is not None and sets[0] == self.version:
            return sets[1:]
        changed = None if sets is None else self.changed_since(sets[0])
        if changed is None:
            is_full = self.n > 0
            is_empty = self.seen_empty & ~is_full
            full = np.flatnonzero(is_full)
            empty = int(np.count_nonzero(is_empty))
        else:
            _, full, is_full, is_empty, empty = sets
            # one fusion's ids are unique (its full and empty voxels are disjoint sets)
            ids = changed if sets[0] == self.version - 1 else np.unique(changed)
            now_full = self.n[ids] > 0
            new = ids[now_full & ~is_full[ids]]
            if len(new):
                is_full[new] = True
                full = np.insert(full, np.searchsorted(full, new), new)
            now_empty = self.seen_empty[ids] & ~now_full
            empty += int(np.count_nonzero(now_empty)) - int(np.count_nonzero(is_empty[ids]))
            is_empty[ids] = now_empty
        self._sets = (self.version, full, is_full, is_empty, empty)
        return self._sets[1:]

    def to_arrays(self):
        """Return the state as a dict of arrays (for checkpoints)."""
        return {'n': self.n, 'sum_fixed': self.sum_fixed, 'seen_empty': self.seen_empty,
                'observations': np.array(self.observations, dtype=np.int64)}

    @classmethod
    def from_arrays(cls, arrays):
        """Rebuild a map from ``to_arrays`` output."""
        out = cls(len(arrays['n']))
        out.n[:] = arrays['n']
        out.sum_fixed[:] = arrays['sum_fixed']
        out.seen_empty[:] = arrays['seen_empty']
        out.observations = int(arrays['observations'])
        out.version = 1
        return out


def _gain_of(n, sum_fixed, seen_empty, lim_cov):
    """Return delta_k of voxels with these n (K,), sums (K,) and seen-empty flags (K,).

    The one formula of eq. 13, so that a full and an incremental update agree bit for bit;
    worked in place, as it runs over every voxel of large grids.
    """
    nf = n.astype(np.float64)
    out = nf * FIXED_ONE
    with np.errstate(divide='ignore', invalid='ignore'):
        np.divide(sum_fixed, out, out=out)  # psi^P, NaN where n = 0
    unseen = n == 0
    out[unseen] = 0.0
    # |psi_hat - psi| with psi_hat = lim_cov, then 0 on E (where psi is 0): no (V,) psi_hat
    np.subtract(float(lim_cov), out, out=out)
    np.abs(out, out=out)
    np.logical_and(unseen, seen_empty, out=unseen)
    out[unseen] = 0.0
    nf += 1.0
    out /= nf
    return out
