"""Rewards of every candidate view at once (eq. 12), by FFT correlation with heading stencils.

A candidate sits at an occupancy cell centre with the camera at ``camera_height``, and voxel
centres lie on the same lattice, so the voxel offsets visible from a candidate depend only on its
heading: one stencil per heading (8), one 2D mask per voxel layer. The reward of every cell for
heading h is then

    rew_h(i, j) = sum_k sum_(dx, dy) M_hk(dx, dy) * gain(i + dx, j + dy, k),

a 2D correlation per layer summed over layers, computed with real FFTs. The mask spectra depend
only on the window's shape and are cached; the stencil of heading h + 180 deg is the point
reflection of heading h's, so 4 spectra serve 8 headings (a correlation and a convolution of the
same spectra). The result equals the plain per-voxel sum to ~1e-12 relative (float64 FFTs); a
test checks it against the plain loop of SPEC.md.

Points on the lattice make voxel-centre offsets (dx s, dy s, z_k - h) exact multiples of s, while
a plain loop subtracts world coordinates; a voxel centre exactly on the cone's or a range's
boundary can therefore fall on different sides in the two. That needs parameters tuned to the
lattice (delta_max an exact lattice distance, say) and does not occur with the defaults.
"""

import math

import numpy as np
from scipy import fft as sfft

from viscover_ros.core.visibility import HEADINGS, N_HEADINGS


class Stencils:
    """Heading stencils: masks (8, L, 2R + 1, 2R + 1) bool over cell offsets, for the L layers
    that any heading can see. ``layers`` (L,) int are those layers' z indices; R = ceil(delta_max
    / s) cells."""

    def __init__(self, grid, camera):
        s = grid.size
        self.radius = r = int(math.ceil(camera.delta_max / s))
        d = np.arange(-r, r + 1) * s
        dx, dy = np.meshgrid(d, d, indexing='ij')
        zrel = grid.origin[2] + (np.arange(grid.dims[2]) + 0.5) * s - camera.height
        masks = np.zeros((N_HEADINGS, grid.dims[2], 2 * r + 1, 2 * r + 1), dtype=bool)
        flat_xy = np.stack([dx.ravel(), dy.ravel()], axis=1)
        for k, z in enumerate(zrel):
            if abs(z) >= camera.delta_max:
                continue
            rel = np.column_stack([flat_xy, np.full(len(flat_xy), z)])
            for h, yaw in enumerate(HEADINGS):
                masks[h, k] = camera.visible(rel, camera.axis(yaw)).reshape(dx.shape)
        used = masks.any(axis=(0, 2, 3))
        self.layers = np.flatnonzero(used)
        self.masks = masks[:, used]

    def offsets(self, h):
        """Return the (K, 3) int64 (dx, dy, k) visible from heading h (k a grid layer index)."""
        a, b, c = np.nonzero(self.masks[h])
        r = self.radius
        return np.stack([b - r, c - r, self.layers[a]], axis=1)

    @property
    def size(self):
        """Return the number of visible voxel offsets per heading (8,)."""
        return self.masks.sum(axis=(1, 2, 3))


class RewardEngine:
    """Computes rew(n_i) for every cell of a window and all 8 headings in one pass."""

    def __init__(self, grid, camera):
        self.grid = grid
        self.camera = camera
        self.stencils = Stencils(grid, camera)
        self._spectra = {}

    def _mask_spectra(self, shape):
        """Return (re, im) (4, L, Q) float64 of rfft2 of headings 0..3's masks, cached by shape."""
        if shape not in self._spectra:
            n_layers = len(self.stencils.layers)
            spec_shape = (shape[0], shape[1] // 2 + 1)
            q = spec_shape[0] * spec_shape[1]
            re = np.empty((N_HEADINGS // 2, n_layers, q))
            im = np.empty((N_HEADINGS // 2, n_layers, q))
            for h in range(N_HEADINGS // 2):  # one heading at a time: no (4, L, Q) complex copy
                m = self.stencils.masks[h].astype(np.float64)
                spec = sfft.rfft2(m, s=shape, axes=(1, 2), workers=-1).reshape(n_layers, q)
                re[h] = spec.real
                im[h] = spec.imag
            self._spectra[shape] = (re, im, spec_shape)
        return self._spectra[shape]

    def new_view_reward(self, lim_cov):
        """Return what a view of nothing but unseen voxels is worth in eq. 12: lim_cov times
        the mean number of voxels in view over the 8 headings (float).

        The 8 stencils differ slightly in size (the lattice cuts a cone along an axis and along
        a diagonal differently: 1,492 and 1,504 voxels on the piazza), so one mean serves all
        headings: dividing by it is a change of unit that leaves every decision as it was with
        alpha divided by the same number, and an all-new view is worth 1 within that spread.
        """
        return float(lim_cov) * float(np.mean(self.stencils.size))

    def cache_bytes(self):
        """Return the memory held by cached mask spectra [bytes]."""
        return sum(re.nbytes + im.nbytes for re, im, _ in self._spectra.values())

    def fields(self, gain, window=None, support=None):
        """Return rewards (8, wx, wy) float64 for the cells of ``window`` = (i0, j0, wx, wy).

        gain: (V,) float64, the per-voxel delta_k of eq. 13 (flat, C-order over the grid dims).
        window None means the whole grid. Cells of the window outside the grid get rewards too
        (of a camera placed there); callers only read free cells. support: cells
        (a0, a1, b0, b1) outside whose columns [a0, a1) x [b0, b1) the gain is zero (a sparse
        change of gain, core.fields), or None; only that block is transformed.

        Only the gains inside the grid are transformed, and the transform is circular: it
        needs no zero padding beyond what keeps wrapped-around terms on zeros, which is one
        stencil radius on a side where the grid ends (the whole map: nx + R, not nx + 2R).
        """
        nx, ny, nz = self.grid.dims
        if window is None:
            window = (0, 0, nx, ny)
        i0, j0, wx, wy = (int(v) for v in window)
        r = self.stencils.radius
        layers = self.stencils.layers
        out = np.zeros((N_HEADINGS, wx, wy))
        if len(layers) == 0:
            return out
        # the grid cells whose gains reach the window: [a0, a1) x [b0, b1)
        a0, a1, b0, b1 = self._data_block(window, support)
        if a1 <= a0 or b1 <= b0:
            return out
        shape = self._fft_shape(window, support)
        g3 = np.asarray(gain, dtype=np.float64).reshape(nx, ny, nz)
        l0, l1 = int(layers[0]), int(layers[-1]) + 1
        if l1 - l0 == len(layers):  # the visible layers are a contiguous range (they are)
            block = g3[a0:a1, b0:b1, l0:l1]
        else:
            block = g3[a0:a1, b0:b1][:, :, layers]
        crop = np.ascontiguousarray(np.moveaxis(block, 2, 0))
        mre, mim, spec_shape = self._mask_spectra(shape)
        gs = sfft.rfft2(crop, s=shape, axes=(1, 2), workers=-1).reshape(len(layers), -1)
        del crop
        gre = np.ascontiguousarray(gs.real)  # einsum runs faster on contiguous operands
        gim = np.ascontiguousarray(gs.imag)
        del gs
        # sum over layers of G * X (convolution) and G * conj(X) (correlation), in real parts
        p1 = np.einsum('kq,hkq->hq', gre, mre)
        p2 = np.einsum('kq,hkq->hq', gim, mim)
        p3 = np.einsum('kq,hkq->hq', gre, mim)
        p4 = np.einsum('kq,hkq->hq', gim, mre)
        del gre, gim
        ci, cj = np.arange(i0, i0 + wx), np.arange(j0, j0 + wy)
        # cell i reads the correlation at i - R - a0 and the convolution at i + R - a0 (mod S)
        corr = ((p1 + p2) + 1j * (p4 - p3)).reshape((4,) + spec_shape)
        xs, ys = (ci - r - a0) % shape[0], (cj - r - b0) % shape[1]
        out[:4] = _irfft2_rows(corr, shape, xs)[:, :, ys]
        del corr
        conv = ((p1 - p2) + 1j * (p3 + p4)).reshape((4,) + spec_shape)
        xs, ys = (ci + r - a0) % shape[0], (cj + r - b0) % shape[1]
        out[4:] = _irfft2_rows(conv, shape, xs)[:, :, ys]
        return out

    def _data_block(self, window, support=None):
        """Return (a0, a1, b0, b1): the grid columns whose gains reach ``window``."""
        nx, ny = self.grid.dims[:2]
        i0, j0, wx, wy = (int(v) for v in window)
        r = self.stencils.radius
        a0, a1 = max(i0 - r, 0), min(i0 + wx + r, nx)
        b0, b1 = max(j0 - r, 0), min(j0 + wy + r, ny)
        if support is not None:
            a0, a1 = max(a0, int(support[0])), min(a1, int(support[1]))
            b0, b1 = max(b0, int(support[2])), min(b1, int(support[3]))
        return a0, a1, b0, b1

    def _fft_shape(self, window, support=None):
        """Return the (2,) circular FFT shape of ``fields(gain, window, support)``.

        Sparse changes (a support given) come in every size; their transforms are rounded up
        to a square power of two, so that a handful of cached mask spectra serve them all.
        """
        i0, j0, wx, wy = (int(v) for v in window)
        a0, a1, b0, b1 = self._data_block(window, support)
        r = self.stencils.radius
        shape = (_circular_size(i0, wx, r, a0, a1), _circular_size(j0, wy, r, b0, b1))
        if support is not None:
            side = 1 << (max(shape) - 1).bit_length()
            shape = (side, side)
        return shape

    def cost(self, window, support=None):
        """Return the relative cost of ``fields(gain, window, support)`` (no unit).

        The FFT size times the layers times its log: the transforms and the products over
        layers, which dominate, both scale with it. Used to choose between ways of getting the
        same field (core.fields), never reported as a time.
        """
        i0, j0, wx, wy = (int(v) for v in window)
        a0, a1, b0, b1 = self._data_block(window, support)
        if a1 <= a0 or b1 <= b0 or wx <= 0 or wy <= 0:
            return 0.0
        s0, s1 = self._fft_shape(window, support)
        size = s0 * s1
        return float(size * max(1, len(self.stencils.layers)) * math.log2(max(size, 2)))

    def reward_at(self, gain, cell, h):
        """Return rew of one candidate (cell (i, j), heading index h) by summing its stencil."""
        off = self.stencils.offsets(h)
        idx = off + np.array([cell[0], cell[1], 0])
        ok = self.grid.inside(idx)
        return float(np.asarray(gain)[self.grid.flat(idx[ok])].sum())


def _irfft2_rows(spec, shape, rows):
    """Return rows ``rows`` (W,) of irfft2(spec, s=shape, axes=(1, 2)): (H, W, shape[1]) float64.

    spec: (H, shape[0], shape[1] // 2 + 1) complex128. pocketfft's 2D inverse is a complex
    inverse along axis 1, unscaled, then a real inverse along axis 2 whose output it multiplies
    by 1 / (S0 S1) (computed in long double, rounded to double). Doing the same steps here, the
    real inverse only on the rows a window reads (21 of 81 on the piazza), gives those rows bit
    for bit (test/test_headless_shortcuts.py) for less work
    (docs/measurements/2026-12-20-headless-decisions.md).
    """
    tmp = sfft.ifft(spec, axis=1, norm='forward', workers=-1)[:, rows]
    out = sfft.irfft(tmp, n=shape[1], axis=2, norm='forward', workers=-1)
    out *= _inverse_scale(shape[0] * shape[1])
    return out


def _inverse_scale(n):
    """Return pocketfft's backward scale for n points: 1 / n in long double, as float64."""
    return np.float64(np.longdouble(1) / np.longdouble(n))


def _circular_size(i0, w, r, a0, a1):
    """Return the FFT length for window cells [i0, i0 + w) over grid data [a0, a1), radius r.

    Terms reach data indices i - a0 + [-r, r]. Those past the right end must not wrap
    (length >= i0 + w + r - a0), and those left of the data, r - (i0 - a0) at most, wrap onto
    the zeros after it (length >= a1 - a0 + that). The length may be below the stencil's
    2r + 1: rfft2 then crops the masks, and every offset it drops reaches past the data.
    """
    left = max(r - (i0 - a0), 0)
    need = max(i0 + w + r - a0, a1 - a0 + left)
    return sfft.next_fast_len(need, real=True)
