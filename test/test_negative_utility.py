"""When every candidate's utility is negative, nothing is worth its move.

The paper's greedy rule (eq. 14: the argmax of alpha * rew - moveCost) has no answer for that
case; with alpha 0 every candidate is negative and a robot that takes the argmax turns in place
until its battery is gone. negative_utility (docs/design.md, departure 16):
- 'move' (the default, the paper's greedy rule): the local argmax regardless of its sign;
- 'stop': weigh the whole map, take its best if it is worth its move, else stop (no_gain);
- 'reward': the same, but instead of stopping take the candidate of the most reward on the
  map, cost aside, while any has some.
"""

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController
from viscover_ros.core.planner import Decision, NO_GAIN, NoGoal
from viscover_ros.sim.episode import run_episode, start_poses


def _controller(piazza, **over):
    params = P.resolve(overrides={'robots': 1, **over})
    ctrl = CoverageController.from_params(piazza, params, 1)
    pose = start_poses(piazza, 1, 10.0, 3)[0]
    ctrl.observe(0, pose, piazza.points[:0], 0.0)
    return ctrl, pose


def _first_decision(piazza, **over):
    ctrl, pose = _controller(piazza, **over)
    return ctrl.next_goal(0, pose, 0.0), ctrl.record(0).refusal


def test_stop_with_alpha_0_gives_no_goal_and_the_reason(piazza):
    decision, refusal = _first_decision(piazza, alpha=0.0, negative_utility='stop')
    assert decision is None
    assert isinstance(refusal, NoGoal) and refusal.reason == NO_GAIN and refusal.utility < 0


def test_move_takes_the_best_negative_utility_as_before(piazza):
    decision, refusal = _first_decision(piazza, alpha=0.0, negative_utility='move')
    assert isinstance(decision, Decision) and refusal is None
    assert decision.utility == pytest.approx(-decision.move_cost) and decision.utility < 0
    # the candidate 'stop' refuses is the one 'move' takes: the same best utility
    stopped = _first_decision(piazza, alpha=0.0, negative_utility='stop')[1]
    assert stopped.utility == pytest.approx(decision.utility)


def test_reward_takes_the_candidate_of_the_most_reward_on_the_map(piazza):
    ctrl, pose = _controller(piazza, alpha=0.0, negative_utility='reward')
    decision = ctrl.next_goal(0, pose, 0.0)
    assert isinstance(decision, Decision) and decision.reward > 0 and decision.utility < 0
    # by hand: the most reward of any affordable candidate on the whole map
    planner = ctrl.planner
    whole = (0, 0) + tuple(int(n) for n in planner.grid.dims[:2])
    rewards = planner.rewards(ctrl.gain_for(0), whole)
    valid = planner.valid_cells(pose, whole)
    best = np.where(valid[None], rewards, -np.inf).max()
    assert decision.reward == pytest.approx(best)
    moved = _first_decision(piazza, alpha=0.0, negative_utility='move')[0]
    assert decision.reward > moved.reward  # not the cheapest move: where there is most to see


def test_a_positive_best_is_the_same_goal_under_every_rule(piazza):
    goals = [_first_decision(piazza, negative_utility=rule)[0] for rule in P.NEGATIVE_UTILITY]
    assert goals[0].utility > 0 and all(g == goals[0] for g in goals)


@pytest.mark.parametrize('rule', P.NEGATIVE_UTILITY)
def test_an_alpha_0_episode(piazza, rule):
    res = run_episode(piazza, P.resolve(overrides={'robots': 2, 'seed': 2, 'alpha': 0.0,
                                                   'max_travel': 20.0,
                                                   'negative_utility': rule}))
    robots = res.metrics['per_robot']
    if rule == 'stop':  # nothing is worth a move at alpha 0: the robots end their runs at once
        assert [r['stopped'] for r in robots] == [NO_GAIN, NO_GAIN]
        assert res.metrics['distance_m'] == 0 and all(r['moves'] == 0 for r in robots)
        return
    # 'move' turns in place on the cheapest moves, 'reward' drives to where there is most to
    # see; both spend their batteries
    assert all(r['stopped'] == 'battery' and r['moves'] >= 2 for r in robots)
    if rule == 'reward':
        spin = run_episode(piazza, P.resolve(overrides={
            'robots': 2, 'seed': 2, 'alpha': 0.0, 'max_travel': 20.0,
            'negative_utility': 'move'}))
        assert res.metrics['distance_m'] > 2 * spin.metrics['distance_m']
        assert res.metrics['moves'] < spin.metrics['moves']


def test_the_random_strategies_are_not_concerned(piazza):
    decision, _ = _first_decision(piazza, alpha=0.0, strategy='random',
                                  negative_utility='stop')
    assert isinstance(decision, Decision)
