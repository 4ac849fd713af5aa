"""Plausibility of observations and next-goal requests (core/plausibility.py): well-formed but
wrong values are refused with a reason, plausible ones pass."""

import math

import pytest

from viscover_ros.core import plausibility as PL
from viscover_ros.core.grid import VoxelGrid

GRID = VoxelGrid((-50.0, -39.0, -1.0), 1.0, (100, 78, 22))  # the piazza's
BOUNDS = PL.map_bounds(GRID)
START = 1_800_000_000.0  # [s] the run's start (2027)
GOOD = dict(frame='map', cloud_frame='map', map_frame='map', xy=(3.0, -4.0), stamp=START + 5,
            run_started=START, distance=12.5, turning=3.0, before=10.0, after=None,
            bounds=BOUNDS, max_travel=100.0)


def problem(**changes):
    return PL.observation_problem(**{**GOOD, **changes})


def test_a_plausible_observation_passes():
    assert problem() is None
    assert problem(before=None) is None  # a robot's first observation
    assert problem(distance=10.0, turning=0.0) is None  # a turn in place: the same odometer
    assert problem(xy=(-50.5, 38.9)) is None  # on the map's edge cell
    assert problem(stamp=START - 30) is None  # clock skew within the tolerance


@pytest.mark.parametrize('changes, reason, words', [
    ({'xy': (1e30, 0.0)}, PL.POSE, ['1e+30', 'outside the map']),
    ({'xy': (1e300, 0.0)}, PL.POSE, ['1e+300']),
    ({'xy': (0.0, -1e300)}, PL.POSE, ['-1e+300']),
    ({'xy': (51.5, 0.0)}, PL.POSE, ['51.5']),  # beyond the grid plus one cell
    ({'xy': (0.0, -41.0)}, PL.POSE, ['-41']),
    ({'distance': -1000.0, 'before': None}, PL.ODOMETER, ['-1000']),
    ({'distance': 1e300}, PL.ODOMETER, ['1e+300', 'twice the battery']),
    ({'distance': 200.5}, PL.ODOMETER, ['200.5']),
    ({'distance': 9.0}, PL.ODOMETER, ['backwards', '10']),  # below an earlier step's
    ({'distance': 11.0, 'before': 5.0, 'after': 10.5}, PL.ODOMETER, ["later step's 10.5"]),
    ({'turning': -0.5}, PL.ODOMETER, ['turning_rad']),
    ({'turning': 1e300}, PL.ODOMETER, ['turning_rad']),
    ({'stamp': 0.0}, PL.STAMP, ['not set']),
    ({'stamp': 1.0}, PL.STAMP, ['before the run began']),  # 1970
    ({'stamp': START - 61}, PL.STAMP, ['61 s before']),
    ({'frame': 'odom'}, PL.FRAME, ["header frame_id is 'odom'", "'map'"]),
    ({'frame': ''}, PL.FRAME, ['header frame_id is empty']),
    ({'cloud_frame': 'base_link'}, PL.FRAME, ["cloud frame_id is 'base_link'"]),
    ({'frame': 'Map'}, PL.FRAME, ["'Map'"]),
])
def test_implausible_observations_are_refused_with_a_reason(changes, reason, words):
    got = problem(**changes)
    assert got is not None and got[0] == reason, got
    assert '\n' not in got[1]
    for w in words:
        assert w in got[1], (w, got[1])


def test_the_map_frame_is_a_parameter():
    assert problem(frame='world', cloud_frame='world', map_frame='world') is None
    assert problem(map_frame='world')[0] == PL.FRAME


def test_goal_requests_name_a_frame_and_an_empty_one_is_refused():
    # a named frame is the node's to transform through TF (it refuses what TF cannot connect)
    for frame in ('map', 'odom', 'robot_0/odom', 'world'):
        assert PL.goal_request_problem(frame, 'map') is None
    text = PL.goal_request_problem('', 'map')
    assert text.startswith('pose frame_id is empty') and "'map'" in text


def test_odometers_give_the_neighbouring_steps():
    odo = PL.Odometers()
    assert odo.neighbours(0, 5) == (None, None)
    for step, dist in ((0, 0.0), (1, 2.0), (3, 7.5), (4, 9.0)):
        odo.add(0, step, dist)
    odo.add(1, 0, 100.0)  # another robot's never count
    assert odo.neighbours(0, 2) == (2.0, 7.5)  # a step that arrives late, in between
    assert odo.neighbours(0, 3) == (2.0, 9.0)  # the step itself is not its own neighbour
    assert odo.neighbours(0, 9) == (9.0, None)
    assert odo.neighbours(0, -1) == (None, 0.0)
    assert odo.neighbours(1, 1) == (100.0, None)
    assert len(odo) == 5


def test_bounds_are_the_grid_grown_by_one_cell():
    x0, x1, y0, y1 = BOUNDS
    assert (x0, x1, y0, y1) == (-51.0, 51.0, -40.0, 40.0)
    assert all(math.isfinite(v) for v in BOUNDS)
