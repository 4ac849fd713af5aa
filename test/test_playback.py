"""sim.playback.Playback: a move of two keyframe segments (2 m straight, then a quarter turn
left in place) played back by hand-computed trapezoidal profiles (v_max 1 m/s, a_max 1 m/s^2:
the 2 m take 3 s, 1 m by t = 1.5 s, 0.5 m by t = 1 s; w_max 1 rad/s, alpha_max 2 rad/s^2: the
turn of pi/2 takes pi/2 + 0.5 s), with the odometry drifting by the noise the keyframes say."""

import math

import numpy as np
import pytest

from viscover_ros.sim.kinematics import Kinematics
from viscover_ros.sim.motion import MoveResult
from viscover_ros.sim.playback import Playback

KIN = Kinematics(v_max=1.0, w_max=1.0, a_max=1.0, alpha_max=2.0)
T_DRIVE = 3.0  # [s] 2 m: 1 s up to 1 m/s, 1 s at it, 1 s down
T_TURN = math.pi / 2 + 0.5  # [s] pi/2 rad: 0.5 s up to 1 rad/s, at it, 0.5 s down


@pytest.fixture
def play():
    poses = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.0, math.pi / 2]])
    result = MoveResult(
        poses=poses, times=np.array([0.0, T_DRIVE, T_DRIVE + T_TURN]),
        travelled=np.array([0.0, 2.0, 2.0]), turned=np.array([0.0, 0.0, math.pi / 2]),
        # the encoders report 1.9 m: dead reckoning falls 0.1 m short of the truth
        odometry=np.array([[0.0, 1.9], [math.pi / 2, 0.0]]), distance=2.0,
        turning=math.pi / 2, duration=T_DRIVE + T_TURN, reached=True,
        estimates=poses + np.array([0.01, 0.0, 0.0]))
    return Playback(result, KIN, odom_start=(10.0, 5.0, 0.0))


def test_the_odometry_is_integrated_from_its_start(play):
    np.testing.assert_allclose(play.odom[1], [11.9, 5.0, 0.0])
    np.testing.assert_allclose(play.odom[2], [11.9, 5.0, math.pi / 2])
    assert play.duration == pytest.approx(T_DRIVE + T_TURN)


def test_a_straight_segment_follows_its_trapezoid(play):
    true, odo, travelled, turned, v, w = play.at(1.5)  # half way: 1 m, at full speed
    np.testing.assert_allclose(true, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(odo, [10.95, 5.0, 0.0])
    assert (travelled, turned, w) == (pytest.approx(1.0), 0.0, 0.0)
    assert v == pytest.approx(1.0, abs=1e-6)
    true, _, travelled, _, v, _ = play.at(0.5)  # accelerating: 0.125 m at 0.5 m/s
    assert true[0] == pytest.approx(0.125) and travelled == pytest.approx(0.125)
    assert v == pytest.approx(0.5, abs=1e-3)


def test_a_turn_in_place_follows_its_trapezoid_and_the_end_is_the_last_keyframe(play):
    true, odo, travelled, turned, v, w = play.at(T_DRIVE + T_TURN / 2)  # half the turn
    np.testing.assert_allclose(true, [2.0, 0.0, math.pi / 4])
    np.testing.assert_allclose(odo, [11.9, 5.0, math.pi / 4])
    assert (travelled, v) == (pytest.approx(2.0), 0.0)
    assert turned == pytest.approx(math.pi / 4) and w == pytest.approx(1.0, abs=1e-6)
    true, odo, travelled, turned, v, w = play.at(100.0)
    np.testing.assert_allclose(true, [2.0, 0.0, math.pi / 2])
    assert (travelled, turned, v, w) == (2.0, math.pi / 2, 0.0, 0.0)


def test_the_estimate_is_the_last_keyframes_moved_on_by_the_odometry(play):
    """amcl between updates: the last keyframe's estimate plus the odometry since."""
    np.testing.assert_allclose(play.estimate_at(-1.0), [0.01, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(play.estimate_at(0.0), [0.01, 0.0, 0.0], atol=1e-12)
    # half way the odometry has read 0.95 m (its 1.9 m over the segment)
    np.testing.assert_allclose(play.estimate_at(1.5), [0.96, 0.0, 0.0], atol=1e-12)
    # just before the keyframe: dead reckoning (1.91 m); at it, the keyframe's estimate (2.01)
    np.testing.assert_allclose(play.estimate_at(T_DRIVE - 1e-9), [1.91, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(play.estimate_at(T_DRIVE), [2.01, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(play.estimate_at(T_DRIVE + T_TURN / 2),
                               [2.01, 0.0, math.pi / 4], atol=1e-12)
    np.testing.assert_allclose(play.estimate_at(100.0), [2.01, 0.0, math.pi / 2], atol=1e-12)
    _, odo, *_ = play.at(1.5)
    np.testing.assert_allclose(play.estimate_at(1.5, odo), play.estimate_at(1.5))
