"""What the controller takes in of a view (core/intake.py): the points it fuses, the first rule
a bad view breaks, the duplicates and the gaps, the warnings at most once a period."""

import math

import numpy as np
import pytest

from helpers import FakeClock
from viscover_ros.core import plausibility as PL
from viscover_ros.core.intake import Drops, Intake, Refused, scene_points, View
from viscover_ros.core.visibility import Camera, PointVisibility

START = 1_800_000_000.0  # [s] the run's start
POSE = (0.5, 0.5, 0.3)


@pytest.fixture
def intake(piazza):
    out = Intake(piazza, 'map', 100.0, START, FakeClock())
    out.track(0)
    return out


def view(piazza, **changes):
    """A plausible view of robot 0 from POSE: the visible scene points, as float32 sent."""
    idx = PointVisibility(piazza.points, Camera()).visible(POSE)
    xyz = piazza.points[idx].astype(np.float32).astype(np.float64)
    values = dict(robot=0, step=0, pose=POSE, xyz=xyz, index=idx.astype(np.int64),
                  xyz_declared=True, stamp=START + 5, frame='map', cloud_frame='map',
                  distance=1.0, turning=0.5)
    return View(**{**values, **changes})


def test_indexed_points_become_the_scene_points_and_strangers_are_dropped(piazza):
    idx = np.array([3, 10, 200, -1, -1])
    xyz = piazza.points[[3, 10, 200, 0, 0]].astype(np.float32).astype(np.float64)
    xyz[2] += 0.01  # beyond POINT_MATCH_TOLERANCE: another scene's point
    xyz[3] = piazza.points[7] + 0.2  # unindexed (a real robot's): used as sent
    xyz[4] = (1e4, 0.0, 0.0)  # unindexed, off the grid
    points, dropped = scene_points(piazza, xyz, idx)
    assert dropped == 2
    assert np.array_equal(points[:2], piazza.points[[3, 10]])  # the exact float64 points
    assert np.array_equal(points[2], piazza.points[7] + 0.2)


def test_a_plausible_view_is_fused(piazza, intake):
    v = view(piazza)
    points, dropped = intake.check(v, START + 6)
    assert dropped == 0 and len(points) == len(v.xyz) > 10
    intake.accept(v, dropped)
    assert intake.odometers.neighbours(0, 1) == (1.0, None)
    # a cloud that declares x, y, z with no points is a view of empty space
    points, dropped = intake.check(view(piazza, step=1, xyz=np.zeros((0, 3)),
                                        index=np.zeros(0, np.int64)), START + 6)
    assert len(points) == 0 and dropped == 0


@pytest.mark.parametrize('changes, reason, words', [
    ({'stamp': START + 6 + 61}, 'malformed', ['robot 0: stamped 61 s in the future']),
    ({'distance': math.nan}, 'malformed', ['non-finite odometer']),
    ({'turning': math.inf}, 'malformed', ['non-finite odometer']),
    ({'xyz': np.zeros((0, 3)), 'index': np.zeros(0, np.int64), 'xyz_declared': False},
     'empty', ['robot 0 sent an empty cloud with no fields']),
    ({'xyz': np.full((3, 3), 1e4), 'index': np.full(3, -1)}, 'outside_scene',
     ['no point lies in the scene']),
    ({'frame': 'odom'}, PL.FRAME, ["robot 0: header frame_id is 'odom'"]),
    ({'pose': (1e30, 0.0, 0.0)}, PL.POSE, ['1e+30']),
    ({'stamp': 1.0}, PL.STAMP, ['before the run began']),
])
def test_a_bad_view_is_refused_for_the_first_rule_it_breaks(piazza, intake, changes, reason,
                                                            words):
    with pytest.raises(Refused) as info:
        intake.check(view(piazza, **changes), START + 6)
    assert info.value.reason == reason
    for w in words:
        assert w in info.value.detail, (w, info.value.detail)


def test_an_odometer_that_runs_backwards_is_implausible(piazza, intake):
    intake.accept(view(piazza, step=3, distance=10.0), 0)
    with pytest.raises(Refused) as info:
        intake.check(view(piazza, step=4, distance=9.0), START + 6)
    assert info.value.reason == PL.ODOMETER


def test_duplicates_and_gaps(intake):
    assert intake.first_time(0, 0) and intake.first_time(0, 2)
    assert not intake.first_time(0, 2)
    intake.track(1)
    assert intake.first_time(1, 4)
    assert intake.missed() == 1 + 4  # robot 0 lacks step 1, robot 1 steps 0..3


def test_drops_are_counted_and_warned_of_once_a_period():
    clock = FakeClock()
    drops = Drops(clock, period=1.0)
    assert drops.count('duplicate') is True
    assert drops.count('duplicate') is False
    assert drops.count('malformed') is True  # each reason has its own period
    clock.t = 0.99
    assert drops.count('duplicate') is False
    clock.t = 1.0
    assert drops.count('duplicate') is True
    assert drops.counts == {'duplicate': 4, 'malformed': 1}
