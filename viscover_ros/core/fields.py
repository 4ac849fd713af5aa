"""Reward fields for decisions: per window, or cropped from one whole-map field kept up to date.

The planner asks a RewardFields for the rewards (8, wx, wy) of its candidate window. By default
they are computed for that window alone (core.reward, one FFT correlation of the window plus a
stencil radius). When several requests wait on the same fused map (the controller answers them
in a batch), one whole-map field serves them all: each robot's rewards are then a crop of it.

The whole-map field is of one gain array (``prepare``). When the next gain differs from it
only on known voxels (the voxels of the views fused since, or of reservations added or
dropped), the field is updated there instead of recomputed: rewards are linear in the gain, so

    field(g') = field(g) + field(g' - g),

and g' - g is zero outside those voxels, so its field is non-zero only within one stencil
radius of them. The changed voxels are split into clusters of nearby columns and each
cluster's field is computed over its own box (RewardEngine.fields with ``support``). The
update is used when its estimated cost (RewardEngine.cost) is below a whole recomputation;
after FULL_EVERY updates the field is recomputed from scratch, which bounds the FFT rounding
that updates add up (each adds ~1e-13 of the largest reward).

A gain array handed in is taken as never changed afterwards (CoverageMap.gain and
CoverageController.gain_for hand out fresh arrays); the field is recognised by the identity of
its gain array, which it keeps referenced.

The last window's field is kept too, keyed by that identity and the window: a request asked
again on the same gain and window (a goal whose route could not be planned, blacklisted and
asked for again; negative_utility ``reward`` weighing the whole map twice) gets the same
array back instead of the same FFT again. Nothing coarser is exact: a robot's own view, fused
just before its request, changes gains within a stencil radius of it, so every cell of its
next window depends on a changed voxel, and an update by linearity (as for the whole-map
field) differs from a recomputation in the last bits (docs/measurements/
2026-12-20-headless-decisions.md counts the repeats of a run).
"""

import numpy as np
from scipy import ndimage

FULL_EVERY = 64  # updates of the whole-map field before it is recomputed from scratch
UPDATE_SHARE = 0.8  # update instead of recompute while the update costs less than this share


class RewardFields:
    """Provides reward fields (8, wx, wy) float64 to a Planner; see the module docstring.

    engine: core.reward.RewardEngine. ``stats`` counts how each field was obtained.
    """

    keep_last = True  # hand a repeated request the last window's field (off: computed again)

    def __init__(self, engine):
        self.engine = engine
        self.grid = engine.grid
        nx, ny = self.grid.dims[:2]
        self.whole = (0, 0, nx, ny)
        self._gain = None  # the gain the whole-map field is of (kept: identity test)
        self._field = None  # (8, nx, ny) float64
        self._updates = 0
        self._scratch = None  # (V,) float64 zeros, for sparse gain changes
        self._least = None  # cost of the smallest update (least_update_cost)
        self._last = None  # (gain, window, (8, wx, wy) read-only field) of the last window
        self.stats = {'window': 0, 'crop': 0, 'whole': 0, 'update': 0, 'repeat': 0}

    def __call__(self, gain, window):
        """Return rewards (8, wx, wy) of ``window`` (i0, j0, wx, wy) for per-voxel ``gain``.

        The array may be the one handed out for the same gain and window before: read only.
        """
        if self._field is not None and gain is self._gain:
            self.stats['crop'] += 1
            return self.crop(window)
        window = tuple(int(v) for v in window)
        last = self._last
        if self.keep_last and last is not None and last[0] is gain and last[1] == window:
            self.stats['repeat'] += 1
            return last[2]
        self.stats['window'] += 1
        field = self.engine.fields(gain, window)
        field.flags.writeable = False  # handed out again on a repeat: nobody may write it
        self._last = (gain, window, field)
        return field

    def crop(self, window):
        """Return the window (8, wx, wy) of the whole-map field (zeros outside the grid)."""
        i0, j0, wx, wy = (int(v) for v in window)
        nx, ny = self.whole[2:]
        if (i0, j0, wx, wy) == self.whole:
            view = self._field.view()
            view.flags.writeable = False  # the cached field itself: read it, never write it
            return view
        out = np.zeros((self._field.shape[0], wx, wy))
        sa, ea = max(i0, 0), min(i0 + wx, nx)
        sb, eb = max(j0, 0), min(j0 + wy, ny)
        if sa < ea and sb < eb:
            out[:, sa - i0:ea - i0, sb - j0:eb - j0] = self._field[:, sa:ea, sb:eb]
        return out

    def holds(self, gain):
        """Return True when the whole-map field is that of ``gain``."""
        return self._field is not None and gain is self._gain

    def whole_cost(self):
        """Return the relative cost of computing the whole-map field."""
        return self.engine.cost(self.whole)

    def window_cost(self, window):
        """Return the relative cost of computing the field of ``window`` alone."""
        return self.engine.cost(window)

    def update_cost(self, changed):
        """Return the relative cost of updating the field for gains changed at ``changed``
        (flat voxel ids), or inf when there is no field to update or the change is unknown."""
        if self._field is None or changed is None:
            return float('inf')
        if self.least_update_cost() >= UPDATE_SHARE * self.whole_cost():
            return float('inf')  # even one column's change would not pay: skip the clusters
        return self.change_cost(changed)

    def least_update_cost(self):
        """Return the relative cost of the smallest update (one column changed)."""
        if self._least is None:
            r = self.engine.stencils.radius
            nx, ny = self.whole[2:]
            i, j = nx // 2, ny // 2
            w0, w1, v0, v1 = max(i - r, 0), min(i + 1 + r, nx), max(j - r, 0), min(j + 1 + r, ny)
            self._least = self.engine.cost((w0, v0, w1 - w0, v1 - v0), (i, i + 1, j, j + 1))
        return self._least

    def change_cost(self, changed):
        """Return the relative cost of the fields of a gain change at ``changed`` voxel ids."""
        return sum(self.engine.cost(w, s) for w, s, _ in self._clusters(changed))

    def prepare_cost(self, changed):
        """Return the relative cost of ``prepare`` for a gain changed at ``changed`` (or None)."""
        return min(self.whole_cost(), self.update_cost(changed))

    def prepare(self, gain, changed=None):
        """Make the whole-map field that of ``gain``.

        changed: flat voxel ids (K,) outside which ``gain`` equals the gain the field is of now
        (they may repeat), or None when that is not known: the field is then recomputed.
        """
        if self.holds(gain):
            return self._field
        gain = np.asarray(gain, dtype=np.float64)
        if (changed is not None and self._updates < FULL_EVERY
                and self.update_cost(changed) < UPDATE_SHARE * self.whole_cost()):
            self._update(gain, np.asarray(changed, dtype=np.int64))
        else:
            self._field = self.engine.fields(gain, self.whole)
            self._updates = 0
            self.stats['whole'] += 1
        self._gain = gain
        return self._field

    def forget(self):
        """Drop the whole-map field (its memory: 8 x nx x ny float64) and the last window's."""
        self._gain = self._field = None
        self._last = None

    def _update(self, gain, changed):
        ids = np.unique(changed)
        delta = gain[ids] - self._gain[ids]
        keep = delta != 0.0
        ids, delta = ids[keep], delta[keep]
        if len(ids):
            if self._scratch is None:
                self._scratch = np.zeros(self.grid.n_voxels)
            scratch = self._scratch
            for window, support, sel in self._clusters(ids):
                part = ids[sel]
                scratch[part] = delta[sel]  # only this cluster's change: boxes may overlap
                try:
                    i0, j0, wx, wy = window
                    self._field[:, i0:i0 + wx, j0:j0 + wy] += self.engine.fields(
                        scratch, window, support)
                finally:
                    scratch[part] = 0.0
        self._updates += 1
        self.stats['update'] += 1

    def _clusters(self, changed):
        """Return [(window, support, selection)] covering every column of ``changed``.

        changed: flat voxel ids (K,). Columns are grouped by connected components after a
        dilation by half a stencil radius (nearby changes share one box); each group's support
        is its bounding box, its window that box grown by the stencil radius (clipped to the
        grid), and selection (K,) bool the ids of its columns.
        """
        nx, ny, nz = self.grid.dims
        r = self.engine.stencils.radius
        changed = np.asarray(changed, dtype=np.int64)
        if len(changed) == 0:
            return []
        col_of = changed // nz
        cols, inverse = np.unique(col_of, return_inverse=True)
        ci, cj = cols // ny, cols % ny
        lo_i, lo_j = int(ci.min()), int(cj.min())
        mask = np.zeros((int(ci.max()) + 1 - lo_i, int(cj.max()) + 1 - lo_j), dtype=bool)
        mask[ci - lo_i, cj - lo_j] = True
        grow = max(1, r // 2)
        grown = ndimage.binary_dilation(np.pad(mask, grow), iterations=grow,
                                        structure=np.ones((3, 3), dtype=bool))
        labels = ndimage.label(grown)[0][grow:-grow, grow:-grow]
        col_label = labels[ci - lo_i, cj - lo_j]  # (C,) >= 1
        out = []
        for k, sl in enumerate(ndimage.find_objects(np.where(mask, labels, 0)), start=1):
            if sl is None:
                continue
            a0, a1 = lo_i + sl[0].start, lo_i + sl[0].stop
            b0, b1 = lo_j + sl[1].start, lo_j + sl[1].stop
            w0, w1 = max(a0 - r, 0), min(a1 + r, nx)
            v0, v1 = max(b0 - r, 0), min(b1 + r, ny)
            out.append(((w0, v0, w1 - w0, v1 - v0), (a0, a1, b0, b1),
                        col_label[inverse] == k))
        return out
