"""One robot tally for both engines (core/tally.py): hand-computed figures, and the headless
episode's per_robot entries are the tally's fields plus what only the episode knows."""

import math

import pytest

from viscover_ros.core import params as P
from viscover_ros.core.navigation import Navigator
from viscover_ros.core.planner import Decision
from viscover_ros.core.tally import RobotTally
from viscover_ros.sim.episode import run_episode

TALLY_FIELDS = {'robot', 'distance_m', 'rotations', 'rotations_in_place', 'rotation_rad',
                'turning_rad', 'energy_m', 'moves', 'observations', 'battery_left_m'}


def decision(goal, cell, heading):
    return Decision(goal, cell, heading, 1.0, 0.1, 0.5, 2.0, 10)


def test_turns_count_when_the_next_view_arrives(piazza):
    nav = Navigator(piazza.occupancy)
    tally = RobotTally(3)
    here = (0.5, 0.5, 0.1)  # heading index 0
    cell = tuple(int(v) for v in nav.cell_of(here[:2]))
    tally.observed(0.0, 0.0)
    tally.decided(here, decision((2.5, 0.5, math.pi / 2), (cell[0] + 2, cell[1]), 2), nav)
    assert tally.rotations == 0 and tally.pending == (True, False, pytest.approx(
        math.pi / 2 - 0.1))
    tally.observed(2.0, 1.5)
    assert (tally.rotations, tally.rotations_in_place, tally.observations) == (1, 0, 2)
    assert tally.rotation_rad == pytest.approx(math.pi / 2 - 0.1)
    # a turn in place, reached
    tally.decided((2.5, 0.5, math.pi / 2), decision((2.5, 0.5, math.pi), (cell[0] + 2,
                                                                          cell[1]), 4), nav)
    tally.observed(2.0, 3.0)
    assert (tally.rotations, tally.rotations_in_place) == (2, 1)
    # a goal the robot never reached (it stopped on its way): not counted
    tally.decided((2.5, 0.5, math.pi), decision((0.5, 0.5, 0.0), cell, 0), nav)
    tally.cancel()
    tally.observed(2.0, 3.0)
    assert (tally.rotations, tally.moves) == (2, 3)
    entry = tally.entry(max_travel=5.0, turn_energy=0.25)
    assert set(entry) == TALLY_FIELDS
    assert entry['energy_m'] == pytest.approx(2.0 + 0.25 * 3.0)
    assert entry['battery_left_m'] == pytest.approx(5.0 - 2.75)
    assert tally.entry(max_travel=1.0, turn_energy=0.25)['battery_left_m'] == 0.0


def test_a_tally_comes_back_from_its_checkpoint_values():
    tally = RobotTally(1, distance=3.5, turning=0.5, rotations=2, observations=4,
                       pending=(True, False, 0.7))
    saved = tally.to_dict()
    assert 'robot' not in saved
    back = RobotTally(1)
    back.load({**saved, 'pending': list(saved['pending'])})  # as JSON gives it back
    assert back == tally


def test_the_episodes_entries_are_the_tallys(piazza):
    params = P.resolve(overrides={'robots': 2, 'seed': 4, 'max_travel': 25.0})
    result = run_episode(piazza, params)
    for entry in result.metrics['per_robot']:
        rows = [row for row in result.observations if row[0] == entry['robot']]
        assert entry['observations'] == len(rows) and entry['moves'] == len(rows) - 1
        assert entry['distance_m'] == rows[-1][5]  # the odometer at its last view
        assert TALLY_FIELDS <= set(entry)
        assert {'bumps', 'stuck', 'stopped', 'localisation_error_max_m'} <= set(entry)
