"""The odometry error of a simulated robot: where it goes and how the alphas make it.

The error follows the odometry motion model of amcl ("diff": Thrun et al., Probabilistic
Robotics, table 5.6): a motion is a turn rot1, a straight translation trans and a final turn rot2,
each perturbed by Gaussian noise whose spread grows with the motion. How the four alphas make
that spread is ``odom_alpha_reading``:

    variance (default; nav2's amcl and ROS 1 amcl's diff-corrected, the paper's "variance"):
        sd(rot1) = sqrt(a1 rot1^2 + a2 trans^2),
        sd(trans) = sqrt(a3 trans^2 + a4 (rot1^2 + rot2^2))
    sd (viscover before the Stage model): the alphas as standard-deviation factors,
        sd(rot1) = a1 |rot1| + a2 |trans|,
        sd(trans) = a3 |trans| + a4 (|rot1| + |rot2|)
    ros1_diff (ROS 1 amcl's original diff model, a known bug of its time): the variance
        expression itself taken as the standard deviation, sd(rot1) = a1 rot1^2 + a2 trans^2, ...

(rot2 as rot1.) Where the error goes is ``odom_error_model``:

    stage (default; Stage 2D, which the paper used): the body moves exactly as commanded (until it
        hits something) and the odometry *reading* carries the error, so a turn in place turns
        the robot and moves it nowhere while the odometer may report a slip; the estimate
        (dead reckoning, or the amcl-like filter with the same model and the laser) drifts and
        is corrected.
    executed (viscover before): the body executes the noisy motion and the odometry reports the
        commanded one, so a turn in place displaces the robot and the follower drives back.

With the noise off both are the same exact motion.
"""

from dataclasses import dataclass
import math

import numpy as np

from viscover_ros.core.params import ALPHA_READINGS, ERROR_MODELS

STAGE, EXECUTED = ERROR_MODELS  # odom_error_model: where the odometry error goes
VARIANCE, SD, ROS1_DIFF = ALPHA_READINGS  # odom_alpha_reading: how the alphas are read


@dataclass(frozen=True)
class OdometryNoise:
    """The four noise factors, how they are read and where the error goes (see the module
    docstring): reading is one of ALPHA_READINGS, model one of ERROR_MODELS."""

    a1: float = 0.0
    a2: float = 0.0
    a3: float = 0.0
    a4: float = 0.0
    reading: str = VARIANCE
    model: str = STAGE

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters odom_alpha1..4, odom_alpha_reading and
        odom_error_model."""
        return cls(p['odom_alpha1'], p['odom_alpha2'], p['odom_alpha3'], p['odom_alpha4'],
                   p['odom_alpha_reading'], p['odom_error_model'])

    @property
    def stage(self):
        """Return True when the body moves as commanded and the reading carries the error."""
        return self.model == STAGE

    @property
    def off(self):
        """Return True when every factor is zero."""
        return not (self.a1 or self.a2 or self.a3 or self.a4)

    def sds(self, rot1, trans, rot2):
        """Return the standard deviations (3,) [rad, m, rad] of (rot1, trans, rot2) for one
        motion (rot1, rot2 [rad], trans [m]), by the reading of the alphas."""
        t, r1, r2 = abs(trans), abs(rot1), abs(rot2)
        if self.reading == SD:
            return (self.a1 * r1 + self.a2 * t, self.a3 * t + self.a4 * (r1 + r2),
                    self.a1 * r2 + self.a2 * t)
        var = (self.a1 * r1 * r1 + self.a2 * t * t,
               self.a3 * t * t + self.a4 * (r1 * r1 + r2 * r2),
               self.a1 * r2 * r2 + self.a2 * t * t)
        if self.reading == ROS1_DIFF:
            return var
        return tuple(math.sqrt(v) for v in var)

    def sample(self, rot1, trans, rot2, rng):
        """Return the noisy (rot1, trans, rot2) of one commanded motion (one draw of 3).

        A translation keeps its direction (forward or reversing) and never changes sign; a turn
        in place slips forward or back by the translation noise.
        """
        if self.off:
            return rot1, trans, rot2
        e = rng.normal(0.0, 1.0, 3) * self.sds(rot1, trans, rot2)
        tr = math.copysign(max(0.0, abs(trans) + e[1]), trans) if trans else float(e[1])
        return rot1 + e[0], tr, rot2 + e[2]

    def sample_many(self, rot1, trans, rot2, rng, n):
        """Return n noisy draws (3 arrays (n,)) of one motion (a particle filter's prediction)."""
        e = rng.normal(0.0, 1.0, (n, 3)) * self.sds(rot1, trans, rot2)
        if trans:
            tr = np.copysign(np.maximum(0.0, abs(trans) + e[:, 1]), trans)
        else:
            tr = e[:, 1]
        return rot1 + e[:, 0], tr, rot2 + e[:, 2]


def moved_and_read(noise, commanded, noisy):
    """Return (what the body does, what the odometry reads) of one commanded motion component
    and its noisy draw, by the error model: Stage moves as commanded and reads the noise."""
    return (commanded, noisy) if noise.stage else (noisy, commanded)
