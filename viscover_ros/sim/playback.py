"""A move played back in time: where the simulated robot is at a time since the move began.

sim.motion's Body.move gives a move as keyframes (true poses, odometry steps, localisation
estimates at the keyframes' times); a simulator that publishes the robot's state at its own
rate asks for the state in between. Each straight segment and each turn in place follows a
trapezoidal velocity profile within the speed and acceleration limits (sim.motion's
profile_position), so the robot is where the headless episode puts it at every keyframe.
"""

import math

import numpy as np

from viscover_ros.core.costs import wrap
from viscover_ros.core.transforms import map_to_odom, planar, planar_pose
from viscover_ros.sim.kinematics import profile_position

SPEED_DT = 1e-3  # [s] of profile over which the reported speeds are differenced


class Playback:
    """A MoveResult played back in time: pose, odometry and speeds at a time since the start.

    result: sim.motion.MoveResult (K keyframes: times (K,) [s], poses and estimates (K, 3),
    travelled (K,) [m] and turned (K,) [rad] since the start, odometry (K - 1, 2) (turn [rad],
    forward [m]) per segment); kin: the kinematic limits (v_max [m/s], a_max [m/s^2], w_max
    [rad/s], alpha_max [rad/s^2]); odom_start: (3,) the odometry pose [m, m, rad] at the
    start.
    """

    def __init__(self, result, kin, odom_start):
        self.result = result
        self.kin = kin
        self.odom = [np.asarray(odom_start, dtype=np.float64)]
        for turn, forward in result.odometry:
            x, y, th = self.odom[-1]
            th = th + turn
            self.odom.append(np.array([x + forward * math.cos(th), y + forward * math.sin(th),
                                       th]))

    def estimate_at(self, t, odom=None):
        """Return what the robot believes at t [s] (3,): the localisation estimate of the last
        keyframe reached, moved on by the odometry since (``odom``: the odometry pose at t, as
        ``at`` gives it; computed when None).

        This is amcl's belief between two filter updates: the correction T_map_odom of the last
        update held, composed with the odometry now (REP 105), so that TF's map -> base_link,
        nav_status's estimate and the action's feedback are the same pose at every instant; at
        a keyframe it is that keyframe's estimate (the dead reckoning of sim.motion's _Trace
        ends where the next keyframe's estimate starts, before the filter corrects it).
        """
        r = self.result
        k = min(max(int(np.searchsorted(r.times, t, side='right')) - 1, 0), len(r.times) - 1)
        if odom is None:
            odom = self.at(max(t, 0.0))[1]
        correction = map_to_odom(r.estimates[k], self.odom[k])
        return np.array(planar_pose(correction @ planar(*odom)))

    @property
    def duration(self):
        """Return the move's duration [s]."""
        return float(self.result.times[-1])

    def at(self, t):
        """Return (true pose (3,), odom pose (3,), travelled [m], turned [rad], v [m/s],
        w [rad/s]) at t [s]."""
        r = self.result
        k = int(np.searchsorted(r.times, t, side='right')) - 1
        if k >= len(r.times) - 1:
            return r.poses[-1], self.odom[-1], r.distance, r.turning, 0.0, 0.0
        a, b = r.poses[k], r.poses[k + 1]
        oa, ob = self.odom[k], self.odom[k + 1]
        dt = t - r.times[k]
        step = math.hypot(b[0] - a[0], b[1] - a[1])
        turned_before = float(r.turned[k])
        if step > 0:  # straight segment
            d = profile_position(dt, step, self.kin.v_max, self.kin.a_max)
            f = d / step
            true = a + f * (b - a)
            odo = oa + f * (ob - oa)
            v = (profile_position(dt + SPEED_DT, step, self.kin.v_max, self.kin.a_max)
                 - d) / SPEED_DT
            return true, odo, r.travelled[k] + d, turned_before, v, 0.0
        cmd = r.odometry[k][0] or float(wrap(b[2] - a[2]))
        angle = math.copysign(float(r.turned[k + 1] - r.turned[k]), cmd)
        d = profile_position(dt, angle, self.kin.w_max, self.kin.alpha_max)
        f = d / abs(angle) if angle else 1.0
        true = np.array([a[0], a[1], a[2] + f * angle])
        odo = np.array([oa[0], oa[1], oa[2] + f * (ob[2] - oa[2])])
        w = math.copysign((profile_position(dt + SPEED_DT, angle, self.kin.w_max,
                                            self.kin.alpha_max) - d) / SPEED_DT, angle)
        return true, odo, r.travelled[k], turned_before + d, 0.0, w
