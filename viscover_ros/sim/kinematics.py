"""Speed profiles and limits of a differential-drive robot, and how its follower ends a move."""

from dataclasses import dataclass
import math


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


@dataclass(frozen=True)
class Follower:
    """How a closed-loop move ends and how finely it is controlled (see the module)."""

    xy_tolerance: float = 0.25  # [m]
    yaw_tolerance: float = 0.25  # [rad]
    step: float = 0.5  # [m]

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters xy_goal_tolerance, yaw_goal_tolerance, control_step."""
        return cls(p['xy_goal_tolerance'], p['yaw_goal_tolerance'], p['control_step'])
