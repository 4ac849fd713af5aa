"""Localisation: the pose a robot believes it has, as amcl estimates it (Monte Carlo).

The paper's robots navigated with amcl (adaptive Monte Carlo localisation) and move_base; this
module is the amcl part. ``ParticleFilter`` is MCL with amcl's two models:

- motion: the odometry model "diff" (Thrun et al., Probabilistic Robotics, table 5.6), the same
  function the simulator draws the executed motion from (sim.odometry.OdometryNoise), so the
  filter's noise model matches the robot's;
- sensor: amcl's likelihood field. A beam of range z from particle pose p ends at e; with d the
  distance from e to the nearest obstacle surface (a distance transform of the occupied cells'
  boundaries at a quarter of a cell, clipped at LIKELIHOOD_MAX_DIST; the boundary and not the
  whole cell, because with 1 m cells an end point deep inside an obstacle is as wrong as one in
  free space), the beam's likelihood is q = Z_HIT exp(-d^2 / (2 sigma_hit^2)) + Z_RAND /
  max_range. The particle's weight is multiplied by exp(LIKELIHOOD_TEMPER sum log q): the
  product over beams, tempered because neighbouring beams are not independent. amcl sums
  q^3 instead; on these maps (1 m cells, obstacles a cell or more thick) that sum hardly told a
  particle at the truth from one a metre off, and the filter drifted where the tempered
  product holds (see docs/performance.md). Beams with no return are skipped, as amcl skips
  max-range readings.

After each update the particles are resampled (systematic, low variance; amcl resamples every
update by default) and the estimate is their mean (circular mean for the heading). A filter
whose particles have all gathered at a wrong pose would stay there (a robot wedged against a
wall, whose estimate looks elsewhere, drove into it a thousand times in the first sweep), so
the filter recovers as amcl does (augmented MCL, its recovery_alpha_slow/fast): it follows the
short- and long-term averages of the per-beam likelihood, and when the short-term one falls
below the long-term one, that share of the resampled particles (1 - fast / slow) is drawn
afresh, around the estimate (RECOVERY_SD) rather than over the whole map as amcl does, since a
robot here never loses its whole bearings.

``Rangefinder`` is the simulated laser (a scanning laser of LASER_FOV, like a Hokuyo UTM-30LX):
it marches each beam through the world's occupancy grid at a quarter of a cell and returns the
range to the first occupied cell, plus Gaussian noise of LASER_RANGE_SD. Unknown cells (outside
the scene's footprint) and the grid's edge reflect nothing: no structure is invented where the
reconstruction has none, so in wide open areas the filter leans on the odometry alone.

``Localiser`` is what a robot carries: mode ``amcl`` (this filter), or ``exact`` (the estimate
is the true pose; also used whenever the odometry noise is off, as there is nothing to correct).
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy import ndimage

from viscover_ros.core.grid import OCCUPIED

FIELD_SUBDIV = 4  # the likelihood field and the ray march work at 1/4 of a map cell
LASER_FOV = math.radians(270.0)  # [rad] the scanning laser's field of view
LASER_RANGE_SD = 0.03  # [m] range noise of the simulated laser
LIKELIHOOD_MAX_DIST = 2.0  # [m] amcl laser_likelihood_max_dist
Z_HIT = 0.95  # amcl laser_z_hit
Z_RAND = 0.05  # amcl laser_z_rand
LIKELIHOOD_TEMPER = 0.3  # the beams' log-likelihoods are summed and scaled by this
RECOVERY_ALPHA_SLOW = 0.001  # amcl recovery_alpha_slow: the long-term average likelihood ...
RECOVERY_ALPHA_FAST = 0.1  # ... and recovery_alpha_fast, the short-term one (amcl's values)
RECOVERY_SD = (1.0, math.pi / 2)  # [m, rad] spread of the particles drawn in afresh
EXACT, AMCL = 'exact', 'amcl'


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def _fine_occupied(occupancy):
    """Return (occupied (FIELD_SUBDIV nx, FIELD_SUBDIV ny) bool, origin (2,), step [m])."""
    occ = np.asarray(occupancy.cells) == OCCUPIED
    fine = np.repeat(np.repeat(occ, FIELD_SUBDIV, axis=0), FIELD_SUBDIV, axis=1)
    return fine, np.asarray(occupancy.origin, dtype=np.float64), \
        float(occupancy.resolution) / FIELD_SUBDIV


class LikelihoodField:
    """Distance [m] from any point to the nearest occupied cell of a map (amcl's field)."""

    def __init__(self, occupancy, max_dist=LIKELIHOOD_MAX_DIST):
        fine, self.origin, self.step = _fine_occupied(occupancy)
        self.max_dist = float(max_dist)
        # the surfaces: occupied sub-cells next to a non-occupied one (a beam ends there, and
        # an end point deep inside a 1 m obstacle cell is as wrong as one in free space)
        surface = fine & ~ndimage.binary_erosion(fine, border_value=0)
        if surface.any():
            dist = ndimage.distance_transform_edt(~surface) * self.step
        else:
            dist = np.full(fine.shape, self.max_dist)
        self.dist = np.minimum(dist, self.max_dist)
        # a border of max_dist all round: clipped indices off the map land on it
        self._padded = np.pad(self.dist, 1, constant_values=self.max_dist)
        self._flat = self._padded.ravel()
        self._hi = np.array(self._padded.shape) - 1
        self._log_q = {}  # (sigma_hit, max_range) -> log q of every sub-cell (log_likelihood)

    def distance(self, xy):
        """Return the distance (...) [m] of points xy (..., 2) [m]; max_dist off the map."""
        xy = np.asarray(xy, dtype=np.float64)
        return self._flat[self.index(xy[..., 0], xy[..., 1])]

    def index(self, x, y):
        """Return the sub-cell (...) int64 of points (x, y) (...) [m], into ``log_likelihood``'s
        table (off the map: a border sub-cell, at max_dist)."""
        ix = np.clip(np.floor((x - self.origin[0]) / self.step) + 1, 0, self._hi[0])
        iy = np.clip(np.floor((y - self.origin[1]) / self.step) + 1, 0, self._hi[1])
        return ix.astype(np.int64) * self._padded.shape[1] + iy.astype(np.int64)

    def log_likelihood(self, sigma_hit, max_range):
        """Return log q (S,) float64 of a beam ending in each sub-cell (the module's q).

        A beam's q depends on its end point only through the sub-cell's distance, so the
        filter looks log q up instead of taking exp and log for every particle and beam; the
        same elementwise formula on the same distances gives the same bits.
        """
        key = (float(sigma_hit), float(max_range))
        if key not in self._log_q:
            d = self._flat
            q = Z_HIT * np.exp(-d * d / (2.0 * key[0] ** 2)) + Z_RAND / key[1]
            self._log_q[key] = np.log(q)
        return self._log_q[key]


class Rangefinder:
    """A simulated planar laser: ``beams`` beams over LASER_FOV, range ``max_range`` [m].

    occupancy: the grid it sees (the world); only occupied cells reflect.
    """

    def __init__(self, occupancy, beams, max_range):
        self.occupied, self.origin, step = _fine_occupied(occupancy)
        self.max_range = float(max_range)
        n = int(beams)
        self.angles = (np.linspace(-LASER_FOV / 2, LASER_FOV / 2, n) if n > 1
                       else np.zeros(1))
        self.samples = np.arange(1, int(math.ceil(self.max_range / step)) + 1) * step
        self.step = step
        self.shape = np.array(self.occupied.shape)

    def scan(self, pose, rng):
        """Return ranges (B,) [m] from the true pose (x, y, yaw); inf for no return."""
        theta = pose[2] + self.angles
        px = pose[0] + self.samples[:, None] * np.cos(theta)[None, :]
        py = pose[1] + self.samples[:, None] * np.sin(theta)[None, :]
        ix = np.floor((px - self.origin[0]) / self.step).astype(np.int64)
        iy = np.floor((py - self.origin[1]) / self.step).astype(np.int64)
        inside = (ix >= 0) & (ix < self.shape[0]) & (iy >= 0) & (iy < self.shape[1])
        hit = np.zeros(ix.shape, dtype=bool)
        hit[inside] = self.occupied[ix[inside], iy[inside]]
        has = hit.any(axis=0)
        first = np.argmax(hit, axis=0)
        # the beam entered the occupied sub-cell between the last free sample and this one
        ranges = np.where(has, self.samples[first] - self.step / 2, np.inf)
        noise = rng.normal(0.0, LASER_RANGE_SD, len(ranges))
        return np.where(has, np.maximum(ranges + noise, 0.0), np.inf)


class ParticleFilter:
    """Monte Carlo localisation (see the module docstring).

    field: LikelihoodField of the robot's map; laser: Rangefinder (its beam angles and range);
    noise: sim.odometry.OdometryNoise; n: particles; pose: the initial pose (3,); sd_xy [m],
    sd_yaw [rad]: the initial spread; sigma_hit [m]: the sensor model's std; rng: Generator.
    """

    def __init__(self, field, laser, noise, n, pose, sd_xy, sd_yaw, sigma_hit, rng):
        self.field = field
        self.laser = laser
        self.noise = noise
        self.sigma_hit = float(sigma_hit)
        self.reset(pose, sd_xy, sd_yaw, n, rng)

    def reset(self, pose, sd_xy, sd_yaw, n=None, rng=None):
        """Draw the particles around pose (3,) with these stds (n particles, default as now)."""
        n = len(self.particles) if n is None else int(n)
        pose = np.asarray(pose, dtype=np.float64)
        spread = np.array([sd_xy, sd_xy, sd_yaw], dtype=np.float64)
        self.particles = pose + rng.normal(0.0, 1.0, (n, 3)) * spread
        self.particles[:, 2] = _wrap(self.particles[:, 2])
        self.weights = np.full(n, 1.0 / n)
        self._estimate = pose.copy()
        self.w_slow = self.w_fast = 0.0  # the averages of the per-beam likelihood

    def predict(self, rot1, trans, rot2, rng):
        """Move every particle by the odometry (rot1 [rad], trans [m], rot2 [rad]) with noise."""
        p = self.particles
        r1, tr, r2 = self.noise.sample_many(rot1, trans, rot2, rng, len(p))
        p[:, 2] += r1
        p[:, 0] += tr * np.cos(p[:, 2])
        p[:, 1] += tr * np.sin(p[:, 2])
        p[:, 2] = _wrap(p[:, 2] + r2)

    def correct(self, ranges):
        """Weigh the particles by a scan (B,) [m] (inf: no return) and resample later."""
        ok = np.isfinite(ranges)
        if not ok.any():
            return
        z = ranges[ok]
        ang = self.laser.angles[ok]
        p = self.particles
        theta = p[:, 2:3] + ang[None, :]
        cell = self.field.index(p[:, 0:1] + z[None, :] * np.cos(theta),
                                p[:, 1:2] + z[None, :] * np.sin(theta))
        log_q = self.field.log_likelihood(self.sigma_hit, self.laser.max_range)[cell]
        lw = LIKELIHOOD_TEMPER * np.sum(log_q, axis=1)
        top = float(lw.max())
        # the geometric mean over the beams of the likelihood of the average particle
        log_avg = top + math.log(float(self.weights @ np.exp(lw - top)))
        avg = math.exp(log_avg / (LIKELIHOOD_TEMPER * len(z)))
        if self.w_slow == 0.0:
            self.w_slow = self.w_fast = avg
        else:
            self.w_slow += RECOVERY_ALPHA_SLOW * (avg - self.w_slow)
            self.w_fast += RECOVERY_ALPHA_FAST * (avg - self.w_fast)
        w = self.weights * np.exp(lw - top)
        total = w.sum()
        self.weights = w / total if total > 0 else np.full(len(w), 1.0 / len(w))

    def resample(self, rng):
        """Systematic resampling, with recovery (see the module); the weights become uniform."""
        n = len(self.particles)
        positions = (rng.random() + np.arange(n)) / n
        cum = np.cumsum(self.weights)
        cum[-1] = 1.0
        idx = np.searchsorted(cum, positions)
        self.particles = self.particles[idx]
        self.weights = np.full(n, 1.0 / n)
        fresh = 1.0 - self.w_fast / self.w_slow if self.w_slow > 0 else 0.0
        if fresh > 0:
            new = rng.random(n) < fresh
            k = int(new.sum())
            if k:
                spread = np.array([RECOVERY_SD[0], RECOVERY_SD[0], RECOVERY_SD[1]])
                drawn = self._estimate + rng.normal(0.0, 1.0, (k, 3)) * spread
                drawn[:, 2] = _wrap(drawn[:, 2])
                self.particles[new] = drawn

    def update_estimate(self):
        """Recompute the estimate: weighted mean position and circular mean heading."""
        w = self.weights
        p = self.particles
        yaw = math.atan2(float(w @ np.sin(p[:, 2])), float(w @ np.cos(p[:, 2])))
        self._estimate = np.array([float(w @ p[:, 0]), float(w @ p[:, 1]), yaw])

    @property
    def estimate(self):
        """Return the estimate (3,) (x, y, yaw)."""
        return self._estimate.copy()

    def spread(self):
        """Return the particles' std (3,) [m, m, rad] about the estimate."""
        d = self.particles - self._estimate
        d[:, 2] = _wrap(d[:, 2])
        return np.sqrt(self.weights @ (d * d))


@dataclass(frozen=True)
class LocaliserConfig:
    """amcl's settings, each field the parameter of its name: particles; laser_beams (per
    update); laser_max_range [m]; laser_sigma_hit [m], the sensor model's std; and the spread
    of the initial estimate around the start, initial_pose_sd_xy [m] and initial_pose_sd_yaw
    [rad]."""

    particles: int
    laser_beams: int
    laser_max_range: float
    laser_sigma_hit: float
    initial_pose_sd_xy: float
    initial_pose_sd_yaw: float

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters (those of the fields)."""
        return cls(int(p['particles']), int(p['laser_beams']), float(p['laser_max_range']),
                   float(p['laser_sigma_hit']), float(p['initial_pose_sd_xy']),
                   float(p['initial_pose_sd_yaw']))


class Localiser:
    """What one robot believes its pose is.

    mode: 'amcl' or 'exact'; true_pose: (3,) the start; with amcl, also occupancy (the robot's
    map), world (the grid its laser sees), noise (OdometryNoise), config (LocaliserConfig) and
    rng (the robot's localisation stream: the initial spread, the filter, the laser).
    """

    def __init__(self, mode, true_pose, occupancy=None, world=None, noise=None, config=None,
                 rng=None):
        self.mode = mode
        self.rng = rng
        self.filter = None
        self._estimate = np.asarray(true_pose, dtype=np.float64).copy()
        self.initial_sd = ((config.initial_pose_sd_xy, config.initial_pose_sd_yaw)
                           if config is not None else (0.0, 0.0))
        if mode == AMCL:
            self.laser = Rangefinder(world if world is not None else occupancy,
                                     config.laser_beams, config.laser_max_range)
            self.filter = ParticleFilter(
                LikelihoodField(occupancy), self.laser, noise, config.particles, true_pose,
                config.initial_pose_sd_xy, config.initial_pose_sd_yaw, config.laser_sigma_hit,
                rng)
            self._estimate = self.filter.estimate

    @property
    def estimate(self):
        """Return the estimated pose (3,) (x, y, yaw)."""
        return self._estimate.copy()

    def update(self, odometry, true_pose):
        """Take one motion (rot1, trans, rot2) of the odometry and a scan from the true pose."""
        if self.filter is None:
            self._estimate = np.asarray(true_pose, dtype=np.float64).copy()
            return
        self.filter.predict(*odometry, self.rng)
        self.filter.correct(self.laser.scan(true_pose, self.rng))
        self.filter.update_estimate()
        self.filter.resample(self.rng)
        self._estimate = self.filter.estimate

    def clear(self):
        """Spread the filter's particles again about the estimate, by the initial spread (a
        bumped robot's recovery, as nav2 clears its costmaps: what the filter had converged on
        may be what drove it into the obstacle). Nothing to clear without a filter."""
        if self.filter is not None:
            self.relocate(self._estimate, self.initial_sd)

    def relocate(self, pose, sd=(0.0, 0.0)):
        """Start again from ``pose`` (3,) with spread sd (xy [m], yaw [rad]) (a preemption)."""
        if self.filter is None:
            self._estimate = np.asarray(pose, dtype=np.float64).copy()
            return
        self.filter.reset(pose, sd[0], sd[1], rng=self.rng)
        self._estimate = self.filter.estimate
