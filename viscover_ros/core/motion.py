"""Differential-drive motion: turn-and-go along a route, odometry noise, bumping, battery.

The noise follows the odometry motion model of Stage and amcl ("diff"): each leg is a turn
rot1, a straight translation trans and (on the last leg) a final turn rot2, and each is
perturbed by Gaussian noise with standard deviation proportional to the motion:

    sd(rot1) = a1 |rot1| + a2 trans,   sd(trans) = a3 trans + a4 (|rot1| + |rot2|),
    sd(rot2) = a1 |rot2| + a2 trans.

The follower is closed-loop (it re-aims at every waypoint from where it really is, as move_base
does with amcl's pose), so errors do not accumulate across legs; they leave the robot near, not
at, its goal. A translation that would touch a non-free cell stops at the last free point (the
bumper), and one that would overdraw the battery stops where the battery runs out.
"""

from dataclasses import dataclass
import math

import numpy as np

BUMP_STEP = 0.1  # fraction of a cell by which a blocked translation backs off
EPS = 1e-12


def wrap(angle):
    """Return angle(s) [rad] wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def profile_time(distance, v_max, a_max):
    """Return the time [s] of a rest-to-rest trapezoidal (or triangular) velocity profile."""
    d = abs(float(distance))
    if d <= 0:
        return 0.0
    if d >= v_max * v_max / a_max:
        return d / v_max + v_max / a_max
    return 2.0 * math.sqrt(d / a_max)


def profile_position(t, distance, v_max, a_max):
    """Return the distance [m] covered at time t [s] by the profile of ``profile_time``."""
    d = abs(float(distance))
    total = profile_time(d, v_max, a_max)
    if t >= total:
        return d
    if t <= 0:
        return 0.0
    if d >= v_max * v_max / a_max:
        ta = v_max / a_max
        if t < ta:
            return 0.5 * a_max * t * t
        if t < total - ta:
            return 0.5 * v_max * ta + v_max * (t - ta)
        rest = total - t
        return d - 0.5 * a_max * rest * rest
    half = total / 2.0
    if t < half:
        return 0.5 * a_max * t * t
    rest = total - t
    return d - 0.5 * a_max * rest * rest


@dataclass(frozen=True)
class OdometryNoise:
    """The four proportional noise factors (see the module docstring)."""

    a1: float = 0.0
    a2: float = 0.0
    a3: float = 0.0
    a4: float = 0.0

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters odom_alpha1..4."""
        return cls(p['odom_alpha1'], p['odom_alpha2'], p['odom_alpha3'], p['odom_alpha4'])

    @property
    def off(self):
        """Return True when every factor is zero."""
        return not (self.a1 or self.a2 or self.a3 or self.a4)

    def sample(self, rot1, trans, rot2, rng):
        """Return the noisy (rot1, trans, rot2) of one commanded leg."""
        if self.off:
            return rot1, trans, rot2
        sd = (self.a1 * abs(rot1) + self.a2 * trans,
              self.a3 * trans + self.a4 * (abs(rot1) + abs(rot2)),
              self.a1 * abs(rot2) + self.a2 * trans)
        e = rng.normal(0.0, 1.0, 3) * sd
        return rot1 + e[0], max(0.0, trans + e[1]), rot2 + e[2]


@dataclass(frozen=True)
class Kinematics:
    """Speed and acceleration limits [m/s, rad/s, m/s^2, rad/s^2]."""

    v_max: float = 1.0
    w_max: float = 1.0
    a_max: float = 1.0
    alpha_max: float = 2.0

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters max_linear_speed etc."""
        return cls(p['max_linear_speed'], p['max_angular_speed'], p['max_linear_accel'],
                   p['max_angular_accel'])

    def turn_time(self, angle):
        """Return the time [s] of an in-place turn by ``angle`` [rad]."""
        return profile_time(angle, self.w_max, self.alpha_max)

    def drive_time(self, distance):
        """Return the time [s] of a straight drive of ``distance`` [m]."""
        return profile_time(distance, self.v_max, self.a_max)


@dataclass
class MoveResult:
    """The outcome of driving a route.

    poses: (K, 3) true poses (x, y, yaw) at each keyframe, start first; between two keyframes
    the robot either turns in place or drives straight. times: (K,) [s] and travelled: (K,) [m]
    since the start of the move; turned: (K,) [rad] turning since the start;
    odometry: (K - 1, 2) what the wheel encoders report for each segment (turn [rad],
    forward [m]): the commanded amounts, scaled to the part executed, so dead reckoning drifts
    from the truth by the noise. distance [m] and turning [rad] actually
    travelled; duration [s]; reached: False when the robot bumped or ran out of battery.
    """

    poses: np.ndarray
    times: np.ndarray
    travelled: np.ndarray
    turned: np.ndarray
    odometry: np.ndarray
    distance: float
    turning: float
    duration: float
    reached: bool
    reason: str = ''

    @property
    def final(self):
        """Return the final true pose (3,)."""
        return self.poses[-1]


def drive(nav, route, start, goal_yaw, noise, kin, rng, battery):
    """Drive ``route`` (K, 2) [m] from pose ``start`` (3,), ending at heading ``goal_yaw``.

    nav: Navigator (collisions); noise: OdometryNoise; kin: Kinematics; rng: Generator (used
    only when noise is on); battery: distance [m] left. Returns a MoveResult.
    """
    x, y, th = float(start[0]), float(start[1]), float(start[2])
    poses, times, travelled, turned, odometry = [(x, y, th)], [0.0], [0.0], [0.0], []
    dist = turn = dur = 0.0
    reached, reason = True, ''

    def turn_by(angle, commanded, target=None):
        nonlocal th, turn, dur
        new = float(wrap(target)) if target is not None else float(wrap(th + angle))
        if new == th:
            return
        th = new
        turn += abs(angle)
        dur += kin.turn_time(angle)
        poses.append((x, y, th))
        times.append(dur)
        travelled.append(dist)
        turned.append(turn)
        odometry.append((commanded, 0.0))

    n_legs = max(len(route) - 1, 1)
    for leg in range(n_legs):
        last = leg == n_legs - 1
        if len(route) > 1:
            wx, wy = route[leg + 1]
            trans = math.hypot(wx - x, wy - y)
            rot1 = float(wrap(math.atan2(wy - y, wx - x) - th)) if trans > EPS else 0.0
        else:
            trans, rot1 = 0.0, 0.0
        rot2 = float(wrap(goal_yaw - (th + rot1))) if last else 0.0
        r1, tr_noisy, r2 = noise.sample(rot1, trans, rot2, rng)
        turn_by(r1, rot1)
        if tr_noisy > 0:
            tr = tr_noisy
            if tr > battery - dist:
                tr = max(0.0, battery - dist)
                reached, reason = False, 'battery'
            ex, ey = x + tr * math.cos(th), y + tr * math.sin(th)
            u = nav.first_blocked((x, y), (ex, ey))
            if u is not None:
                back = BUMP_STEP * nav.res / max(tr, EPS)
                tr = max(0.0, (u - back)) * tr
                while tr > 0 and not nav.segment_free((x, y), (x + tr * math.cos(th),
                                                               y + tr * math.sin(th))):
                    tr = max(0.0, tr - BUMP_STEP * nav.res)
                ex, ey = x + tr * math.cos(th), y + tr * math.sin(th)
                reached, reason = False, 'bumped'
            elif tr == trans:  # no noise: land exactly on the waypoint, free of rounding
                ex, ey = float(wx), float(wy)
            if tr > 0:
                x, y = ex, ey
                dist += tr
                dur += kin.drive_time(tr)
                poses.append((x, y, th))
                times.append(dur)
                travelled.append(dist)
                turned.append(turn)
                odometry.append((0.0, trans * tr / tr_noisy))
        if not reached:
            break
        if last:
            # without noise, end exactly at the goal heading, free of rounding
            turn_by(r2, rot2, goal_yaw if r2 == rot2 else None)
    return MoveResult(np.array(poses), np.array(times), np.array(travelled), np.array(turned),
                      np.array(odometry, dtype=np.float64).reshape(-1, 2), dist, turn, dur,
                      reached, reason)
