"""When every candidate's utility is negative, nothing is worth its move.

The paper's greedy rule (eq. 14: the argmax of alpha * rew - moveCost) has no answer for that
case; with alpha 0 every candidate is negative and a robot that takes the argmax turns in place
until its battery is gone. negative_utility 'stop' (the default) ends the robot's run with stop
reason no_gain (staying put, utility 0, beats every move); 'move' takes the argmax regardless,
as before. docs/design.md lists it among the departures from SPEC.md.
"""

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController
from viscover_ros.core.planner import Decision, NO_GAIN, NoGoal
from viscover_ros.sim.episode import run_episode, start_poses


def _first_decision(piazza, **over):
    params = P.resolve(overrides={'robots': 1, **over})
    ctrl = CoverageController.from_params(piazza, params, 1)
    pose = start_poses(piazza, 1, 10.0, 3)[0]
    ctrl.observe(0, pose, piazza.points[:0], 0.0)
    return ctrl.next_goal(0, pose, 0.0), ctrl.record(0).refusal


def test_with_alpha_0_the_robot_gets_no_goal_and_the_reason(piazza):
    decision, refusal = _first_decision(piazza, alpha=0.0)
    assert decision is None
    assert isinstance(refusal, NoGoal) and refusal.reason == NO_GAIN and refusal.utility < 0


def test_move_takes_the_best_negative_utility_as_before(piazza):
    decision, refusal = _first_decision(piazza, alpha=0.0, negative_utility='move')
    assert isinstance(decision, Decision) and refusal is None
    assert decision.utility == pytest.approx(-decision.move_cost) and decision.utility < 0
    # the candidate 'stop' refuses is the one 'move' takes: the same best utility
    assert _first_decision(piazza, alpha=0.0)[1].utility == pytest.approx(decision.utility)


def test_a_positive_best_is_the_same_goal_under_both_rules(piazza):
    stop, _ = _first_decision(piazza)
    move, _ = _first_decision(piazza, negative_utility='move')
    assert stop.utility > 0 and stop == move


@pytest.mark.parametrize('rule', ['stop', 'move'])
def test_an_alpha_0_episode(piazza, rule):
    res = run_episode(piazza, P.resolve(overrides={'robots': 2, 'seed': 2, 'alpha': 0.0,
                                                   'max_travel': 20.0,
                                                   'negative_utility': rule}))
    robots = res.metrics['per_robot']
    if rule == 'stop':
        assert [r['stopped'] for r in robots] == [NO_GAIN, NO_GAIN]
        assert res.metrics['distance_m'] == 0 and all(r['moves'] == 0 for r in robots)
    else:  # the argmax regardless: the robots spend their batteries on the cheapest moves
        assert all(r['stopped'] == 'battery' and r['moves'] > 5 for r in robots)
        assert np.mean([r['turning_rad'] for r in robots]) > 0


def test_the_random_strategies_are_not_concerned(piazza):
    decision, _ = _first_decision(piazza, alpha=0.0, strategy='random')
    assert isinstance(decision, Decision)
