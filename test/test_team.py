"""The controller's team (core/team.py): who joins, who is lost, on a fake clock.

Liveness is timed by the clock the team is given, so these tests step time by hand: a robot is
lost one tick after robot_timeout of silence and not before, an explorer missing from the graph
once is churn and twice is gone, a robot never heard from is not lost, and a stopped one is
neither lost nor counted among the active robots.
"""

import pytest

from helpers import FakeClock
from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController, TeamFull, UnknownRobot
from viscover_ros.core.team import Team

TIMEOUT = 30.0  # [s] robot_timeout of these tests


@pytest.fixture
def team(piazza):
    ctrl = CoverageController.from_params(piazza, dict(P.resolve(), robots=2,
                                                       strategy='coordinated_plus'))
    return Team(ctrl, FakeClock(100.0), max_robots=3, robot_timeout=TIMEOUT)


def test_robots_join_up_to_max_robots_active_ones(team):
    assert team.join(0) is False  # in the team from the start
    with pytest.raises(UnknownRobot, match='negative'):
        team.join(-1)
    assert team.join(5) is True
    assert team.ctrl.robot_ids == [0, 1, 5] and 5 in team.members
    with pytest.raises(TeamFull, match=r'robot 6 cannot join: 3 robots are active '
                                       r'\(max_robots 3\)'):
        team.join(6)
    # a robot that stops leaves a place; so does a lost one
    assert team.state(0, 'stopped: battery; observations 4') == (True, True)
    assert team.join(6) is True
    team.heard_from(1)
    team.clock.t += TIMEOUT + 1
    assert [r for r, _ in team.check(lambda r: True)] == [1]
    assert team.join(7) is True


def test_a_silent_robot_is_lost_after_robot_timeout_and_back_when_it_talks(team):
    ctrl = team.ctrl
    team.heard_from(0)
    ctrl.observe(0, (0.5, 0.5, 0.0), ctrl.scene.points[:0])
    ctrl.next_goal(0, (0.5, 0.5, 0.0), team.clock())  # a reservation (coordinated_plus)
    assert 0 in ctrl.reservations and 0 in ctrl.positions
    team.clock.t += TIMEOUT
    assert team.check(lambda r: True) == []  # exactly robot_timeout: not yet
    team.clock.t += 0.5
    assert team.check(lambda r: True) == [(0, 'its explorer is silent for 30 s')]
    assert team.lost(0) and ctrl.records[0].lost
    assert 0 not in ctrl.reservations and 0 not in ctrl.positions  # released
    assert team.check(lambda r: True) == []  # lost once
    assert team.heard_from(0) is True and not team.lost(0)  # back
    assert team.heard_from(0) is False


def test_a_robot_never_heard_from_is_not_lost(team):
    team.clock.t += 10 * TIMEOUT
    assert team.check(lambda r: False) == []
    assert not team.lost(0) and not team.lost(1)


def test_an_explorer_missing_twice_in_a_row_has_left_the_graph(team):
    team.state(1, 'running; observations 0')  # its explorer exists
    team.heard_from(1)
    team.heard_from(0)  # robot 0's explorer was never seen: judged by its silence only
    present = {0: False, 1: False}
    assert team.check(present.get) == []  # once: discovery churn
    present[1] = True
    assert team.check(present.get) == []  # seen again: the count starts over
    present[1] = False
    assert team.check(present.get) == []
    assert team.check(present.get) == [(1, 'its explorer left the graph')]
    assert not team.lost(0)


def test_a_stopped_robot_is_not_lost_and_keeps_its_cell(team):
    ctrl = team.ctrl
    team.heard_from(0)
    ctrl.observe(0, (0.5, 0.5, 0.0), ctrl.scene.points[:0])
    ctrl.next_goal(0, (0.5, 0.5, 0.0), team.clock())
    assert team.state(0, 'stopped: max_steps; observations 7') == (True, True)
    assert team.state(0, 'stopped: max_steps; observations 7') == (False, False)  # again
    member = team.members[0]
    assert member.finished and member.stopped_reason() == 'max_steps'
    assert 0 not in ctrl.reservations and 0 in ctrl.positions  # it stands on its cell
    team.clock.t += 10 * TIMEOUT
    assert team.check(lambda r: False) == [] and not team.lost(0)
    assert team.active() == [1]
    assert team.running(0, 8) is False  # a stopped robot's state stays why it stopped


def test_running_notes_the_views_sent_and_configure_takes_live_changes(team):
    assert team.running(1, 3) is True and team.members[1].state == 'running; observations 3'
    assert team.running(1, 3) is False
    team.configure({'robot_timeout': 5.0, 'max_robots': 2, 'alpha': 1.0})
    assert (team.robot_timeout, team.max_robots) == (5.0, 2)
    with pytest.raises(TeamFull):
        team.join(9)
    team.heard_from(1)
    team.clock.t += 5.5
    assert team.check(lambda r: True) == [(1, 'its explorer is silent for 6 s')]


def test_members_round_trip_through_a_checkpoint(team):
    team.state(1, 'stopped: battery; observations 2')
    team.heard_from(1)
    other = Team(team.ctrl, FakeClock(100.0), 3, TIMEOUT)
    other.members[1].load(team.members[1].to_dict())
    assert other.members[1].to_dict() == {'state': 'stopped: battery; observations 2',
                                          'contacted': True, 'explorer_seen': True}
