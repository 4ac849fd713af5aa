"""Differential-drive motion: following a route to a goal, odometry noise, bumping, battery.

The odometry error (its model, and how the alphas are read) is sim/odometry.py's; the speed
profiles and limits are sim/kinematics.py's.

``Body`` is one robot: its true pose, its Localiser (sim.localisation) and how it moves, by
``localisation``:
- ``amcl`` and ``exact`` (closed loop, as move_base does on amcl's pose): the follower works on
  the estimate only. It aims at the next waypoint, drives at most ``control_step`` metres,
  and repeats (each step is one noisy motion and one localisation update); a waypoint counts
  as passed within xy_goal_tolerance; at the goal it turns until the estimated heading is
  within yaw_goal_tolerance, and goes back if a turn's slip took it out of the xy tolerance
  (a target behind and within one step is reached by reversing, not by turning round). A
  move that does not converge within MAX_STEPS_PER_METRE steps per metre of route (plus
  MIN_STEPS) ends unreached ('tolerance'); one that bumps backs away BACKUP metres (a robot
  whose route, planned from an estimate a few centimetres off, grazes an obstacle's corner
  would otherwise bump into it again on every goal) and ends unreached ('bumped'). With the
  noise off the estimate is the truth, every leg is one step and lands exactly on its
  waypoint.
- ``open_loop``: turn, drive, turn once per route leg with the noise of the whole leg, re-aimed
  at each waypoint from the true pose (the model before closed loop: the arrival heading then
  carries all of the final turn's and the legs' noise).

A translation that would touch a non-free cell stops at the last free point (the bumper), and a
motion that would overdraw the battery stops where the battery runs out. The battery counts
energy in metres: the distance driven plus turn_energy times the angle turned (core.params).
"""

from dataclasses import dataclass
import math

import numpy as np

from viscover_ros.core.costs import energy_used, wrap
from viscover_ros.core.navigation import SNAP_CELLS
from viscover_ros.sim.kinematics import Follower, Kinematics
from viscover_ros.sim.localisation import AMCL, EXACT, Localiser, LocaliserConfig
from viscover_ros.sim.odometry import moved_and_read, OdometryNoise

BUMP_STEP = 0.1  # fraction of a cell by which a blocked translation backs off
EPS = 1e-12
OPEN_LOOP = 'open_loop'
MAX_STEPS_PER_METRE = 8  # closed loop: control steps allowed per metre of route ...
MIN_STEPS = 60  # ... plus this many, before a move is given up as not converging
TURN_STEP = math.pi / 6  # [rad] closed loop: the largest turn of one control step (amcl's
# update_min_a: the filter follows a turn, so a half turn's noise cannot flip the estimate)
BACKUP = 0.25  # [m] closed loop: after a bump the robot backs away this far (nav2's BackUp
# recovery), so that its next route does not start against the obstacle's corner
# Recovery after bumped moves in a row (nav2's recovery sequence: back up, spin, clear; a goal is
# given up by the stuck monitor, core.stuck, after stuck_moves moves without progress): the
# sequence runs over consecutive bumped moves whatever their goals, since a robot that bumps on
# goal after goal is mislocalised rather than blocked; the k-th bumped move in a row backs up
# min(k, RECOVERY_LEVELS) x BACKUP; from the second on the robot also spins in place, a quarter
# turn (nav2's default spin_dist) and from the third a full turn, so the laser sees the
# surroundings from every side and the filter re-converges; from the third the filter is first
# cleared (its particles spread again about the estimate, as a fresh initial pose).
RECOVERY_LEVELS = 3
RECOVERY_SPIN = {1: 0.0, 2: math.pi / 2, 3: 2 * math.pi}  # [rad] by recovery level
REACHED, BUMPED, BATTERY, TOLERANCE = '', 'bumped', 'battery', 'tolerance'


@dataclass
class MoveResult:
    """The outcome of driving a route.

    poses: (K, 3) true poses (x, y, yaw) at each keyframe, start first; between two keyframes
    the robot either turns in place or drives straight. estimates: (K, 3) the robot's estimate
    at each keyframe (it changes after each control step). times: (K,) [s] and travelled: (K,)
    [m] since the start of the move; turned: (K,) [rad] turning since the start;
    odometry: (K - 1, 2) what the wheel encoders report for each segment (turn [rad],
    forward [m]): the commanded amounts, scaled to the part executed, so dead reckoning drifts
    from the truth by the noise. distance [m] and turning [rad] actually travelled; energy [m]
    spent (distance + turn_energy x turning); duration [s]; steps: control steps; reached:
    False when the robot bumped, ran out of battery or did not converge (reason says which).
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
    estimates: np.ndarray | None = None
    energy: float = 0.0
    steps: int = 0

    @property
    def final(self):
        """Return the final true pose (3,)."""
        return self.poses[-1]

    @property
    def final_estimate(self):
        """Return the robot's estimate (3,) at the end of the move."""
        return self.poses[-1] if self.estimates is None else self.estimates[-1]


class _Trace:
    """The keyframes of one move being executed, with the battery and the bumper."""

    def __init__(self, nav, start, estimate, kin, battery, turn_energy, stage=False):
        self.nav, self.kin, self.stage = nav, kin, stage
        self.battery, self.turn_energy = float(battery), float(turn_energy)
        self.x, self.y, self.th = float(start[0]), float(start[1]), float(start[2])
        self.est = np.asarray(estimate, dtype=np.float64).copy()
        self.poses, self.estimates = [(self.x, self.y, self.th)], [tuple(self.est)]
        self.times, self.travelled, self.turned, self.odometry = [0.0], [0.0], [0.0], []
        self.dist = self.turn = self.dur = 0.0
        self.reason = REACHED

    @property
    def pose(self):
        return np.array([self.x, self.y, self.th])

    def left(self):
        """Return the battery [m] left."""
        return self.battery - energy_used(self.dist, self.turn, self.turn_energy)

    def _key(self, commanded_turn, commanded_forward):
        # between localisation updates the estimate follows the odometry (dead reckoning)
        e = self.est
        e[2] = float(wrap(e[2] + commanded_turn))
        e[0] += commanded_forward * math.cos(e[2])
        e[1] += commanded_forward * math.sin(e[2])
        self.poses.append((self.x, self.y, self.th))
        self.estimates.append(tuple(self.est))
        self.times.append(self.dur)
        self.travelled.append(self.dist)
        self.turned.append(self.turn)
        self.odometry.append((commanded_turn, commanded_forward))

    def read_only(self, turn, forward):
        """Note an odometry reading of ``turn`` [rad] and ``forward`` [m] while the body did not
        move (the Stage model: a turn's reported slip, a final turn's reported drift)."""
        if turn or forward:
            self._key(turn, forward)

    def rotate(self, angle, commanded, target=None):
        """Turn in place by ``angle`` [rad] (to ``target`` exactly when given) where the
        odometry reads ``commanded``; False when the battery ran out."""
        if self.stage and angle == 0 and target is None:
            self.read_only(commanded, 0.0)
            return True
        requested = angle
        if self.turn_energy > 0 and abs(angle) * self.turn_energy > self.left() + EPS:
            angle = math.copysign(max(self.left(), 0.0) / self.turn_energy, angle)
            target, self.reason = None, BATTERY
        new = float(wrap(target)) if target is not None else float(wrap(self.th + angle))
        if new != self.th:
            self.th = new
            self.turn += abs(angle)
            self.dur += self.kin.turn_time(angle)
            self._key(commanded * (angle / requested) if requested else 0.0, 0.0)
        return self.reason != BATTERY

    def translate(self, tr, commanded, to=None):
        """Drive ``tr`` [m] straight along the heading (negative: reversing), landing on ``to``
        (x, y) exactly when given, where the odometry reads ``commanded``; False when it
        bumped or the battery ran out. A slip (commanded 0: a turn in place that slid) that
        meets an obstacle stops at it without counting as a bump."""
        if tr == 0:
            if self.stage:
                self.read_only(0.0, commanded)
            return True
        requested = tr
        if abs(tr) > self.left():
            tr, to, self.reason = math.copysign(max(self.left(), 0.0), tr), None, BATTERY
        c, s = math.cos(self.th), math.sin(self.th)
        ex, ey = self.x + tr * c, self.y + tr * s
        nav = self.nav
        u = nav.first_blocked((self.x, self.y), (ex, ey))
        if u is not None:
            back = BUMP_STEP * nav.res / max(abs(tr), EPS)
            tr = max(0.0, (u - back)) * tr
            while tr and not nav.segment_free((self.x, self.y), (self.x + tr * c,
                                                                  self.y + tr * s)):
                tr = math.copysign(max(0.0, abs(tr) - BUMP_STEP * nav.res), tr)
            ex, ey, to = self.x + tr * c, self.y + tr * s, None
            if commanded or self.stage:
                self.reason = BUMPED
        if to is not None:  # no noise: land exactly on the waypoint, free of rounding
            ex, ey = float(to[0]), float(to[1])
        if tr:
            self.x, self.y = ex, ey
            self.dist += abs(tr)
            self.dur += self.kin.drive_time(tr)
            self._key(0.0, commanded * (tr / requested))
        return self.reason == REACHED

    def result(self, steps=0):
        reached = self.reason == REACHED
        return MoveResult(np.array(self.poses), np.array(self.times), np.array(self.travelled),
                          np.array(self.turned),
                          np.array(self.odometry, dtype=np.float64).reshape(-1, 2), self.dist,
                          self.turn, self.dur, reached, self.reason,
                          np.array(self.estimates), energy_used(self.dist, self.turn,
                                                                self.turn_energy), steps)


def drive(nav, route, start, goal_yaw, noise, kin, rng, battery, turn_energy=0.0):
    """Drive ``route`` (K, 2) [m] open loop from pose ``start`` (3,), ending at ``goal_yaw``.

    Turn, drive, turn per leg, each leg one draw of the noise, re-aimed at each waypoint from
    the true pose. nav: Navigator (collisions); noise: OdometryNoise; kin: Kinematics; rng:
    Generator (used only when noise is on); battery: energy [m] left. Returns a MoveResult.
    """
    tr_ = _Trace(nav, start, start, kin, battery, turn_energy, noise.stage)
    n_legs = max(len(route) - 1, 1)
    for leg in range(n_legs):
        last = leg == n_legs - 1
        if len(route) > 1:
            wx, wy = route[leg + 1]
            trans = math.hypot(wx - tr_.x, wy - tr_.y)
            rot1 = (float(wrap(math.atan2(wy - tr_.y, wx - tr_.x) - tr_.th)) if trans > EPS
                    else 0.0)
        else:
            wx = wy = None
            trans, rot1 = 0.0, 0.0
        rot2 = float(wrap(goal_yaw - (tr_.th + rot1))) if last else 0.0
        r1, tr_noisy, r2 = noise.sample(rot1, trans, rot2, rng)
        if not tr_.rotate(*moved_and_read(noise, rot1, r1)):
            break
        if trans == 0:
            tr_noisy = 0.0  # the open-loop model: no slip without a commanded translation
        moved, read = moved_and_read(noise, trans, tr_noisy)
        ok = tr_.translate(moved, read, (wx, wy) if moved == trans and wx is not None else None)
        tr_.est = tr_.pose
        if not ok:
            break
        if last:
            # without noise (or moving as commanded), end exactly at the goal heading
            moved, read = moved_and_read(noise, rot2, r2)
            tr_.rotate(moved, read, goal_yaw if moved == rot2 else None)
    tr_.est = tr_.pose
    tr_.estimates = [tuple(p) for p in tr_.poses]
    return tr_.result()


def follow(nav, route, goal_yaw, truth, localiser, noise, kin, follower, rng, battery,
           turn_energy=0.0, recovery=1):
    """Follow ``route`` (K, 2) [m] closed loop to (route[-1], goal_yaw); return a MoveResult.

    The robot starts at ``truth`` (3,) and believes it is at ``localiser.estimate``; every
    control step is decided on the estimate, executed with noise (``rng``: the motion stream)
    and followed by ``localiser.update`` (see the module docstring). battery: energy [m] left;
    recovery: the level (1 .. RECOVERY_LEVELS) of the recovery a bump in this move sets off.
    """
    tr_ = _Trace(nav, truth, localiser.estimate, kin, battery, turn_energy, noise.stage)
    targets = [np.asarray(w, dtype=np.float64) for w in (route[1:] if len(route) > 1
                                                         else route)]
    exact = noise.off  # nothing perturbs the motion: legs in one step, landing exactly
    step_len = math.inf if exact else follower.step
    xy_tol = 0.0 if exact else follower.xy_tolerance
    length = float(np.linalg.norm(np.diff(np.asarray(route, dtype=np.float64), axis=0),
                                  axis=1).sum()) if len(route) > 1 else 0.0
    budget = int(MAX_STEPS_PER_METRE * length) + MIN_STEPS
    k = steps = 0
    while steps < budget:
        est = tr_.est
        tx, ty = targets[k]
        final = k == len(targets) - 1
        dist = math.hypot(tx - est[0], ty - est[1])
        to = target = None
        if dist <= xy_tol:
            if not final:
                k += 1
                continue
            err = float(wrap(goal_yaw - est[2]))
            if exact:
                target = goal_yaw
            elif abs(err) <= follower.yaw_tolerance:
                return tr_.result(steps)
            rot1, trans = err, 0.0
        else:
            err = float(wrap(math.atan2(ty - est[1], tx - est[0]) - est[2]))
            trans = min(dist, step_len)
            if abs(err) > math.pi / 2 and dist <= follower.step:
                rot1, trans = float(wrap(err + math.pi)), -trans  # a short way back: reverse
            else:
                rot1 = err
            if not exact and abs(rot1) > TURN_STEP:
                trans = 0.0  # turn towards it first, a step at a time
            if exact and trans == dist:
                to = (tx, ty)
        if not exact and abs(rot1) > TURN_STEP:
            rot1 = math.copysign(TURN_STEP, rot1)
        r1, t, r2 = noise.sample(rot1, trans, 0.0, rng)
        steps += 1
        first = len(tr_.odometry)
        ok = (tr_.rotate(*moved_and_read(noise, rot1, r1), target)
              and tr_.translate(*moved_and_read(noise, trans, t), to)
              and tr_.rotate(*moved_and_read(noise, 0.0, r2)))
        rows = np.array(tr_.odometry[first:], dtype=np.float64).reshape(-1, 2)
        _settle(tr_, localiser, (float(rows[:1, 0].sum()), float(rows[:, 1].sum()),
                                 float(rows[1:, 0].sum())))
        if tr_.reason == BUMPED:
            _recover(tr_, localiser, noise, rng, recovery)
        if not ok or (exact and target is not None):
            break
    else:
        tr_.reason = TOLERANCE
    return tr_.result(steps)


def _recover(trace, localiser, noise, rng, level):
    """After a bump: back up ``level`` x BACKUP metres (a noisy control step of its own), then
    from level 2 spin RECOVERY_SPIN[level] in place in steps of TURN_STEP (each a control step
    and a localisation update), having first cleared the filter at level 3; as far as the
    battery allows. Without a filter the level is 1. The move stays 'bumped'."""
    # the escalation is there to re-localise: a robot that knows where it is (no filter) and
    # bumps into what the map lacks only backs away, as on the first bump
    level = max(1, min(int(level), RECOVERY_LEVELS)) if localiser.filter is not None else 1
    back = -BACKUP * level
    _, t, r2 = noise.sample(0.0, back, 0.0, rng)
    trace.reason = REACHED
    first = len(trace.odometry)
    ok = (trace.translate(*moved_and_read(noise, back, t))
          and trace.rotate(*moved_and_read(noise, 0.0, r2)))
    rows = np.array(trace.odometry[first:], dtype=np.float64).reshape(-1, 2)
    if len(rows):
        _settle(trace, localiser, (0.0, float(rows[:, 1].sum()), 0.0))
    if level >= RECOVERY_LEVELS:
        localiser.clear()
        trace.est = localiser.estimate
    spin = RECOVERY_SPIN[level]
    while ok and spin > EPS:
        step = min(TURN_STEP, spin)
        spin -= step
        r1, t, r2 = noise.sample(step, 0.0, 0.0, rng)
        first = len(trace.odometry)
        ok = (trace.rotate(*moved_and_read(noise, step, r1))
              and trace.translate(*moved_and_read(noise, 0.0, t))
              and trace.rotate(*moved_and_read(noise, 0.0, r2)))
        rows = np.array(trace.odometry[first:], dtype=np.float64).reshape(-1, 2)
        _settle(trace, localiser, (float(rows[:1, 0].sum()), float(rows[:, 1].sum()),
                                   float(rows[1:, 0].sum())))
    trace.reason = BUMPED if trace.reason != BATTERY else BATTERY


def _settle(trace, localiser, odometry):
    """Update the localisation after a control step and note the new estimate."""
    localiser.update(odometry, trace.pose)
    trace.est = localiser.estimate
    if trace.estimates:
        trace.estimates[-1] = tuple(trace.est)


class Body:
    """One simulated robot: true pose, localisation, noise, kinematics, battery accounting.

    nav: the Navigator it collides with (the world); occupancy: the map its localisation
    uses (the scene's); params: effective parameters; rng: its motion noise stream; loc_rng:
    its localisation stream; pose: the start pose (3,). ``move`` is what the headless episode
    and the ROS simulator (nodes/diffdrive_sim.py) both call, so the same seed gives the same
    motion in both.
    """

    def __init__(self, nav, occupancy, params, rng, loc_rng, pose):
        self.nav = nav
        self.noise = OdometryNoise.from_params(params)
        self.kin = Kinematics.from_params(params)
        self.follower = Follower.from_params(params)
        self.turn_energy = float(params['turn_energy'])
        self.mode = params['localisation']
        self.rng = rng
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        amcl = self.mode == AMCL and not self.noise.off
        self.localiser = Localiser(AMCL if amcl else EXACT, self.pose, occupancy, nav.occ,
                                   self.noise, LocaliserConfig.from_params(params), loc_rng)
        self.initial_sd = (float(params['initial_pose_sd_xy']),
                           float(params['initial_pose_sd_yaw']))
        self.bumps_in_a_row = 0  # bumped moves in a row: the next recovery's level - 1

    def configure(self, params):
        """Take live parameter changes, from the next move on: the odometry noise (also the
        filter's motion model), the speed limits and the goal tolerances. The localisation's
        mode, particles and laser stay as built (a robot whose noise was off at the start keeps
        the exact estimate)."""
        self.noise = OdometryNoise.from_params(params)
        self.kin = Kinematics.from_params(params)
        self.follower = Follower.from_params(params)
        if self.localiser.filter is not None:
            self.localiser.filter.noise = self.noise

    @property
    def estimate(self):
        """Return what the robot believes its pose is (3,)."""
        return self.localiser.estimate

    def route_to(self, nav, goal_xy):
        """Return the route (K, 2) [m] on the map ``nav`` from where the robot believes it is
        to ``goal_xy``, or None (Navigator.route_from; the estimate may be just off the free
        map)."""
        return nav.route_from(self.estimate[:2], goal_xy, SNAP_CELLS)

    def move(self, route, goal_yaw, battery):
        """Drive ``route`` (K, 2) [m] to heading ``goal_yaw`` [rad] with ``battery`` [m] left;
        update the true pose and the estimate; return the MoveResult."""
        if self.mode == OPEN_LOOP:
            res = drive(self.nav, route, self.pose, goal_yaw, self.noise, self.kin, self.rng,
                        battery, self.turn_energy)
            self.localiser.relocate(res.final)
        else:
            res = follow(self.nav, route, goal_yaw, self.pose, self.localiser, self.noise,
                         self.kin, self.follower, self.rng, battery, self.turn_energy,
                         self.bumps_in_a_row + 1)
            self.bumps_in_a_row = self.bumps_in_a_row + 1 if res.reason == BUMPED else 0
        self.pose = res.final.copy()
        return res

    def stop_at(self, pose, estimate):
        """Put the robot at ``pose`` (3,) believing ``estimate`` (3,): a preempted move."""
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        self.localiser.relocate(estimate, self.initial_sd)
