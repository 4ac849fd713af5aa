"""The fused coverage map (eq. 9) and the per-voxel gain of eq. 13.

Per voxel: n_k, the observations in which v_k was full; the sum of those psi_k; and whether it
was ever seen empty. psi^P_k = sum_k / n_k (0 when n_k = 0); F = {n_k > 0};
E = {seen empty and n_k = 0}.

The sums are kept in fixed point (units of 2^-32) in int64, so fusing is exactly
order-independent (integer addition is associative; float addition is not). psi is quantised by
at most 2^-33 ~ 1.2e-10 per observation, far below anything the metrics report.
"""

import numpy as np

FIXED_ONE = 2**32  # fixed-point unit of the psi sums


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
        self._gain = None

    def fuse(self, obs):
        """Fuse one Observation (eq. 9). Its ``full`` ids must be unique (they are, sorted)."""
        self.n[obs.full] += 1
        self.sum_fixed[obs.full] += to_fixed(obs.psi)
        self.seen_empty[obs.empty] = True
        self.observations += 1
        self.version += 1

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

    def gain(self, lim_cov=0.5):
        """Return delta_k (V,) float64 = |psi_hat_k - psi^P_k| / (n_k + 1) (eq. 13).

        psi_hat is 0 on E and lim_cov elsewhere, so an unseen voxel gains lim_cov and one known
        to be empty gains 0. Cached until the map changes.
        """
        key = (self.version, float(lim_cov))
        if self._gain is None or self._gain[0] != key:
            psi_hat = np.where(self.empty, 0.0, lim_cov)
            g = np.abs(psi_hat - self.psi()) / (self.n + 1.0)
            self._gain = (key, g)
        return self._gain[1]

    def counts(self):
        """Return (observed |F u E|, full |F|, empty |E|)."""
        full = int(np.count_nonzero(self.n))
        empty = int(np.count_nonzero(self.empty))
        return full + empty, full, empty

    def mean_coverage(self):
        """Return the mean of psi^P over F (NaN when F is empty)."""
        f = self.n > 0
        if not f.any():
            return float('nan')
        return float(np.mean(self.sum_fixed[f] / (self.n[f].astype(np.float64) * FIXED_ONE)))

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
