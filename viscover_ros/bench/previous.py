"""The headless episode's paths as they were before they were made cheaper, to compare against.

Three exact shortcuts (docs/measurements/2026-12-20-headless-decisions.md) must leave every
episode bit for bit as it was; ``previous_paths`` puts the previous code back for the time of a
``with`` block, so that a test and a benchmark can run the same episode both ways in one
process:

- core.reward: the whole 2D inverse FFT of each heading's field, of which a window then reads
  its rows (now: the real inverse only on those rows, ``reward._irfft2_rows``);
- core.fields: every request's window computed afresh (now: a request repeated on the same gain
  and window gets the last field back, ``RewardFields.keep_last``);
- sim.localisation: exp and log of the likelihood for every particle and beam (now: log q
  looked up per sub-cell of the likelihood field, ``LikelihoodField.log_likelihood``).
"""

from contextlib import contextmanager
import math

import numpy as np
from scipy import fft as sfft

from viscover_ros.core import fields, reward
from viscover_ros.sim import localisation as loc


def whole_inverse_rows(spec, shape, rows):
    """Return rows ``rows`` of the whole irfft2 (H, W, shape[1]): the inverse before."""
    return sfft.irfft2(spec, s=shape, axes=(1, 2), workers=-1)[:, rows]


def plain_correct(self, ranges):
    """ParticleFilter.correct as it was: the likelihood of every end point computed."""
    ok = np.isfinite(ranges)
    if not ok.any():
        return
    z = ranges[ok]
    ang = self.laser.angles[ok]
    p = self.particles
    theta = p[:, 2:3] + ang[None, :]
    ends = np.stack([p[:, 0:1] + z[None, :] * np.cos(theta),
                     p[:, 1:2] + z[None, :] * np.sin(theta)], axis=-1)
    d = self.field.distance(ends)
    q = (loc.Z_HIT * np.exp(-d * d / (2.0 * self.sigma_hit ** 2))
         + loc.Z_RAND / self.laser.max_range)
    lw = loc.LIKELIHOOD_TEMPER * np.sum(np.log(q), axis=1)
    top = float(lw.max())
    log_avg = top + math.log(float(self.weights @ np.exp(lw - top)))
    avg = math.exp(log_avg / (loc.LIKELIHOOD_TEMPER * len(z)))
    if self.w_slow == 0.0:
        self.w_slow = self.w_fast = avg
    else:
        self.w_slow += loc.RECOVERY_ALPHA_SLOW * (avg - self.w_slow)
        self.w_fast += loc.RECOVERY_ALPHA_FAST * (avg - self.w_fast)
    w = self.weights * np.exp(lw - top)
    total = w.sum()
    self.weights = w / total if total > 0 else np.full(len(w), 1.0 / len(w))


PATHS = ('inverse', 'repeat', 'laser')  # what previous_paths can put back


@contextmanager
def previous_paths(which=PATHS):
    """Within the block, run the previous code of each path named in ``which`` (see PATHS)."""
    saved = (reward._irfft2_rows, fields.RewardFields.keep_last, loc.ParticleFilter.correct)
    try:
        if 'inverse' in which:
            reward._irfft2_rows = whole_inverse_rows
        if 'repeat' in which:
            fields.RewardFields.keep_last = False
        if 'laser' in which:
            loc.ParticleFilter.correct = plain_correct
        yield
    finally:
        (reward._irfft2_rows, fields.RewardFields.keep_last,
         loc.ParticleFilter.correct) = saved
