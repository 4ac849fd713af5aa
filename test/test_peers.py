"""The decentralised team (core/peers.py, core/radio.py, core/peer_codec.py).

The two differential tests pin the mode between its ends: with a radio that reaches everyone
at once and loses nothing, every robot's map is the central team map when it decides, so the
team makes the central team's decisions, moves and views exactly (coordinated, and
coordinated_plus with the goals shared as intents); with range 0 every robot is alone and the
team is uncoordinated's, exactly. Between them: robots that were apart catch up when they meet,
an old view relayed late does not undo a newer goal, the radio's range, walls, loss, latency
and bandwidth do what they say, and what travels decodes to what was sent.
"""

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.fusion import CoverageMap, to_fixed
from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED
from viscover_ros.core.peer_codec import (
    decode_intent,
    decode_summary,
    decode_view,
    encode_intent,
    encode_summary,
    encode_view,
    Intent,
    PeerView,
    raw_size,
)
from viscover_ros.core.peers import Message, PeerAgent, PeerTeam
from viscover_ros.core.radio import Radio, RadioConfig
from viscover_ros.sim.episode import run_episode
from viscover_ros.util.errors import ConfigError

UNLIMITED = 1e6  # [m] beyond every scene


def _params(**over):
    return P.resolve(None, {'robots': 3, 'seed': 7, **over})


def _same_run(a, b):
    assert a.decisions == b.decisions
    assert a.moves == b.moves
    assert a.observations == b.observations
    assert a.curve == b.curve


@pytest.mark.parametrize('scene_name,seed,roles', [('piazza', 7, 'area'), ('piazza', 11, 'area'),
                                                 ('trafalgar', 7, 'area'),
                                                 ('piazza', 7, 'area,quality')])
@pytest.mark.parametrize('strategy', ['coordinated', 'coordinated_plus'])
def test_an_unlimited_radio_decides_as_the_central_controller(request, scene_name, strategy,
                                                              seed, roles):
    scene = request.getfixturevalue(scene_name)
    central = run_episode(scene, _params(strategy=strategy, seed=seed, roles=roles))
    peers = run_episode(scene, _params(strategy=strategy, seed=seed, roles=roles,
                                       team_mode='decentralised', radio_range=UNLIMITED))
    _same_run(central, peers)
    assert len(central.decisions) > 20
    figures = peers.metrics['peers']
    assert figures['map_disagreement'] == 0.0 and figures['views_relayed'] == 0
    assert figures['views'] == len(central.observations)
    # every robot's own map is the team's
    for rb in peers.controller.robot_ids:
        assert figures['per_robot'][rb]['voxels_observed'] == central.metrics['voxels_observed']


@pytest.mark.parametrize('strategy', ['coordinated', 'coordinated_plus'])
@pytest.mark.parametrize('seed', [7, 11])
def test_a_radio_that_reaches_nobody_is_uncoordinated(piazza, strategy, seed):
    alone = run_episode(piazza, _params(strategy='uncoordinated', seed=seed))
    peers = run_episode(piazza, _params(strategy=strategy, seed=seed,
                                        team_mode='decentralised', radio_range=0.0))
    _same_run(alone, peers)
    assert peers.metrics['peers']['bytes_sent'] == 0


def test_a_short_radio_decides_differently_and_its_maps_disagree(piazza):
    central = run_episode(piazza, _params(strategy='coordinated'))
    peers = run_episode(piazza, _params(strategy='coordinated', team_mode='decentralised',
                                        radio_range=10.0))
    assert central.decisions != peers.decisions
    figures = peers.metrics['peers']
    assert 0.0 < figures['map_disagreement'] < 1.0
    assert figures['meetings_agreed'] > 0


def test_a_lossy_radio_is_deterministic_and_robots_catch_up(piazza):
    params = _params(strategy='coordinated_plus', team_mode='decentralised',
                     radio_range=UNLIMITED, radio_loss=0.3)
    a, b = run_episode(piazza, params), run_episode(piazza, params)
    _same_run(a, b)
    assert a.metrics['peers'] == b.metrics['peers']
    figures = a.metrics['peers']
    assert figures['deliveries_lost'] > 0 and figures['views_relayed'] > 0
    # a lost view reaches its peers later, from its taker or another robot
    held = [r['views_held'] for r in figures['per_robot']]
    assert min(held) >= 0.9 * figures['views']


def test_the_decentralised_mode_refuses_strategies_without_a_shared_map(piazza):
    with pytest.raises(ConfigError, match='team_mode decentralised decides with coordinated '
                                          'or coordinated_plus.*not random'):
        run_episode(piazza, _params(strategy='random', team_mode='decentralised'))


class _Walk:
    """Positions under the test's control: {robot: (x, y)}, changed by hand."""

    def __init__(self, where):
        self.where = {r: np.asarray(p, dtype=np.float64) for r, p in where.items()}

    def __call__(self, t):
        return dict(self.where)


def _view_of(piazza, team, robot, pose, t):
    from viscover_ros.core.visibility import PointVisibility

    ctrl = team.robots[robot].ctrl
    vis = PointVisibility(piazza.points, ctrl.camera, ctrl.occluder)
    idx = vis.visible(np.asarray(pose, dtype=np.float64))
    return team.observe(robot, np.asarray(pose, dtype=np.float64), idx, piazza.points[idx], t,
                        0.0, 0.0)


def test_robots_that_meet_again_catch_up_on_what_each_missed(piazza):
    centre = piazza.occupancy.cell_centre(np.argwhere(piazza.occupancy.free)[0])
    walk = _Walk({0: centre, 1: centre + [100.0, 0.0], 2: centre + [0.0, 100.0]})
    team = PeerTeam(piazza, _params(team_mode='decentralised', radio_range=6.0), 3, walk)
    for k in range(3):  # apart: each robot hears nobody
        for r in range(3):
            _view_of(piazza, team, r, (*walk.where[r], 0.5 * k), float(k))
    assert all(len(team.robots[r].hold) == 3 for r in range(3))
    walk.where[1] = centre + [5.0, 0.0]  # robot 1 comes into robot 0's range, 2 stays away
    _view_of(piazza, team, 1, (*walk.where[1], 0.0), 3.0)
    team.deliver(3.0)
    assert set(team.robots[0].hold) == set(team.robots[1].hold) and len(team.robots[0].hold) == 7
    assert team.robots[0].ctrl.team == team.robots[1].ctrl.team
    assert len(team.robots[2].hold) == 3
    walk.where[2] = centre - [5.0, 0.0]  # robot 2 meets robot 0 only: 1's views come through 0
    _view_of(piazza, team, 2, (*walk.where[2], 0.0), 4.0)
    team.deliver(4.0)
    assert team.robots[0].ctrl.team == team.robots[2].ctrl.team
    assert len(team.robots[2].hold) == 11 and len(team.robots[1].hold) == 7
    assert team.robots[0].views_relayed == 4  # robot 1's views, to robot 2
    # robot 2's views reach robot 1 through robot 0 when robot 1 is heard from again
    _view_of(piazza, team, 1, (*walk.where[1], 1.0), 5.0)
    team.deliver(5.0)
    maps = [team.robots[r].ctrl.team for r in range(3)]
    assert len(team.robots[1].hold) == 12 and maps[0] == maps[1]
    assert team.robots[0].views_relayed == 8
    figures = team.finish(5.0)
    # a meeting is over once both hold what either held then: 0 and 1, 0 and 2, 0 and 1 again
    assert figures['meetings_open'] == 0 and figures['meetings_agreed'] == 3
    assert figures['agreement_s_max'] == 0.0  # no latency


def test_a_robot_that_holds_nothing_is_sent_what_it_lacks(piazza):
    from viscover_ros.core.peers import Message, PeerAgent

    centre = piazza.occupancy.cell_centre(np.argwhere(piazza.occupancy.free)[0])
    walk = _Walk({0: centre, 1: centre + [100.0, 0.0]})
    team = PeerTeam(piazza, _params(robots=2, team_mode='decentralised', radio_range=5.0), 2,
                    walk)
    _view_of(piazza, team, 0, (*walk.where[0], 0.0), 0.0)
    fresh = PeerAgent(1, team.robots[1].ctrl, piazza, False)  # a node restarted empty
    # its empty summary says it holds nothing (not that it sent none): robot 0 sends it all
    reply = team.robots[0].receive(Message('summary', 1, (), fresh.summary()), 1.0)
    assert reply is not None and len(reply.views) == 1 and fresh.summary() == b''
    assert team.robots[0].receive(Message('intent', 1), 1.5) is None  # an intent has none


def test_an_agent_saved_and_loaded_holds_the_same_views(piazza):
    import base64
    import json

    from viscover_ros.core.peers import PeerAgent

    centre = piazza.occupancy.cell_centre(np.argwhere(piazza.occupancy.free)[0])
    walk = _Walk({0: centre, 1: centre + [1.0, 0.0]})
    team = PeerTeam(piazza, _params(robots=2, team_mode='decentralised'), 2, walk)
    for k in range(2):
        for r in range(2):
            _view_of(piazza, team, r, (*walk.where[r], 0.7 * k), float(k))
    team.deliver(2.0)
    me = team.robots[1]
    back = PeerAgent(1, me.ctrl, piazza, False)
    back.load(json.loads(json.dumps(me.to_dict())), [(k, me.hold[k]) for k in me.taken])
    assert back.hold == me.hold and back.summary() == me.summary() and len(back.hold) == 4
    assert back.taken == me.taken  # in the order taken: a checkpoint appends after them
    assert back.latest == me.latest and back.step == me.step == 1
    # a checkpoint of before (its views in the JSON, base64) is read too
    older = PeerAgent(1, me.ctrl, piazza, False)
    older.load({**me.to_dict(), 'hold': [[r, s, base64.b64encode(d).decode()]
                                         for (r, s), d in sorted(me.hold.items())]})
    assert older.hold == me.hold


def test_an_old_view_relayed_late_does_not_undo_a_newer_goal(piazza):
    walk = _Walk({0: (0.0, 0.0), 1: (1.0, 0.0)})
    team = PeerTeam(piazza, _params(robots=2, strategy='coordinated_plus',
                                    team_mode='decentralised', radio_range=UNLIMITED), 2, walk)
    me = team.robots[1]
    goal = (2.5, 3.5, 0.0)
    newer = Intent(0, 5, goal, (2, 3), 10.0, (0, 0), 1)
    me.receive(Message('intent', 0, intent=encode_intent(newer)), 10.0)
    assert me.ctrl.reservations[0].cell == (2, 3)
    old = PeerView(0, 4, (0.5, 0.5, 0.0), 9.0, 1.0, 0.0, np.arange(5))
    me.receive(Message('sync', 0, (encode_view(old),)), 11.0)
    assert me.ctrl.reservations[0].cell == (2, 3)  # still held
    assert me.ctrl.team.observations == 1  # but the view is fused
    view = PeerView(0, 6, (0.5, 0.5, 0.0), 12.0, 2.0, 0.0, np.arange(5, 9))
    me.receive(Message('view', 0, (encode_view(view),)), 12.0)
    assert 0 not in me.ctrl.reservations  # its next view ends it, as the central one does


def test_views_summaries_and_intents_decode_to_what_was_sent(piazza):
    result = run_episode(piazza, _params(robots=1, max_travel=30.0))
    rng = np.random.default_rng(3)
    for ids in (np.zeros(0, dtype=np.int64), np.array([0]),
                np.sort(rng.choice(len(piazza.points), 4000, replace=False))):
        view = PeerView(2, 17, (1.25, -3.5, 0.785), 12.5, 40.0, 3.0, ids)
        back = decode_view(encode_view(view))
        assert back.key == view.key and back.pose == view.pose and back.stamp == view.stamp
        assert (back.distance, back.turning) == (40.0, 3.0)
        assert np.array_equal(back.ids, ids) and back.ids.dtype == np.int64
    holds = {0: {0, 1, 2, 5, 7, 8}, 3: {4}, 1: set()}
    assert decode_summary(encode_summary(holds)) == {0: {0, 1, 2, 5, 7, 8}, 3: {4}}
    for intent in (Intent(1, 4, (2.5, 3.5, 1.5708), (2, 3), 9.5, (4, 5), 2),
                   Intent(1, 4, None, None, 9.5, None, 3)):
        assert decode_intent(encode_intent(intent)) == intent
    data = encode_view(PeerView(0, 1, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, np.arange(50)))
    obs = result.controller.describe(np.array([1.25, -3.5, 0.785]), piazza.points[ids])
    back = decode_view(encode_view(PeerView(2, 18, (1.25, -3.5, 0.785), 1.0, 0.0, 0.0, None,
                                            obs)))
    assert back.ids is None and back.obs.points == obs.points > 0
    assert np.array_equal(back.obs.full, obs.full)
    assert np.array_equal(back.obs.empty, obs.empty)
    # exact where it counts: psi travels in the fusion's fixed point, so both fuse alike
    assert np.array_equal(to_fixed(back.obs.psi), to_fixed(obs.psi))
    a, b = CoverageMap(piazza.grid.n_voxels), CoverageMap(piazza.grid.n_voxels)
    a.fuse(obs)
    b.fuse(back.obs)
    assert a == b
    with pytest.raises(ValueError, match='inflate'):
        decode_view(data[:-3])
    with pytest.raises(ValueError, match='shorter than its header'):
        decode_view(data[:10])
    assert len(result.observations) > 3


def test_a_view_travels_as_ids_only_when_every_point_is_the_scenes_in_order():
    from viscover_ros.core.descriptor import Observation
    from viscover_ros.core.peer_codec import view_for_peers

    obs = Observation(np.array([3]), np.array([0.5]), np.zeros(0, dtype=np.int64), 3)
    args = (1, 4, (1.0, 2.0, 0.5), 9.0, 3.0, 0.1, obs)
    ids = view_for_peers(*args, np.array([2, 5, 7]), 3)
    assert np.array_equal(ids.ids, [2, 5, 7]) and ids.obs is None and ids.pose == (1.0, 2.0, 0.5)
    for index, points in (([2, -1, 7], 3), ([2, 5, 7], 2), ([5, 2, 7], 3)):
        # a feature without a scene point, a point dropped, an index out of order
        view = view_for_peers(*args, np.array(index), points)
        assert view.ids is None and view.obs is obs


def test_a_view_travels_in_a_few_percent_of_the_observation(piazza):
    peers = run_episode(piazza, _params(team_mode='decentralised', radio_range=UNLIMITED))
    figures = peers.metrics['peers']
    assert figures['raw_view_bytes_mean'] > 1000
    assert figures['bytes_per_view'] <= 0.10 * figures['raw_view_bytes_mean']


@pytest.mark.ros
def test_the_raw_size_is_that_of_camera_sims_observation():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    from viscover_interfaces.msg import Observation
    from viscover_ros.ros import convert

    for n in (0, 7, 500):
        msg = Observation()
        msg.header.frame_id = 'map'
        msg.robot_id, msg.step = 3, 10
        msg.camera_pose = convert.pose_msg(1.0, 2.0, 0.5)
        msg.points = convert.points_cloud(np.zeros((n, 3)), np.arange(n), 'map', Time())
        assert len(serialize_message(msg)) == raw_size(n)


def _grid():
    cells = np.full((20, 20), FREE, dtype=np.int8)
    cells[10, 5:15] = OCCUPIED  # a wall across x = 10 m
    return OccupancyGrid(cells, (0.0, 0.0), 1.0)


def test_the_radio_reaches_within_its_range_and_walls_block_it():
    rngs = {0: np.random.default_rng(0), 1: np.random.default_rng(1)}
    radio = Radio(RadioConfig(8.0), _grid(), rngs)
    assert radio.hears((5.0, 10.0), (12.9, 10.0)) and not radio.hears((5.0, 10.0), (13.1, 10.0))
    walls = Radio(RadioConfig(8.0, blocking=True), _grid(), rngs)
    assert not walls.hears((7.0, 10.0), (13.0, 10.0))  # through the wall
    assert walls.hears((7.0, 2.0), (13.0, 2.0))  # past its end
    assert not Radio(RadioConfig(0.0), _grid(), rngs).hears((1.0, 1.0), (1.0, 1.0))


def test_the_radio_queues_behind_its_bandwidth_adds_latency_and_loses_at_its_rate():
    where = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (2.0, 0.0)}
    rngs = {r: np.random.default_rng(r) for r in where}
    radio = Radio(RadioConfig(10.0, latency=0.5, bandwidth=1000.0), _grid(), rngs)
    first = radio.send(0, where, 500, 1.0)
    second = radio.send(0, where, 1000, 1.2)  # waits for the first to be sent
    assert [d.arrival for d in first] == [2.0, 2.0] and [d.receiver for d in first] == [1, 2]
    assert [d.arrival for d in second] == [3.0, 3.0]
    lossy = Radio(RadioConfig(10.0, loss=0.3), _grid(),
                  {r: np.random.default_rng(r) for r in where})
    got = sum(len(lossy.send(0, where, 10, float(k))) for k in range(2000))
    assert got + lossy.lost == 4000
    assert 0.27 < lossy.lost / 4000 < 0.33
    assert radio.send(0, {0: (0.0, 0.0), 1: (50.0, 0.0)}, 10, 5.0) == []


def test_a_summary_equal_to_the_robots_own_gets_the_reply_a_full_comparison_gives():
    """receive() answers a summary equal to the robot's own without comparing holdings (the
    heartbeats of robots that agree, most of a team's peer traffic): for random holdings, its
    reply (the sync's views, or none) and what it records of the peer are _compare's."""
    rng = np.random.default_rng(3)
    for trial in range(200):
        mine = {r: set(rng.choice(12, rng.integers(0, 6), replace=False).tolist())
                for r in range(3)}
        theirs = mine if trial % 2 else {
            r: set(rng.choice(12, rng.integers(0, 6), replace=False).tolist()) for r in range(3)}
        fast, full = PeerAgent(0, None, None, False), PeerAgent(0, None, None, False)
        for agent in (fast, full):
            for r, steps in mine.items():
                for s in steps:
                    agent.add((r, s), f'{r}:{s}'.encode())
        message = Message('summary', 1, (), encode_summary(theirs))
        reply = fast.receive(message, 100.0)
        expected = full._compare(1, decode_summary(message.summary), 100.0)
        assert (reply is None) == (expected is None)
        if reply is not None:
            assert reply.views == expected.views and reply.summary == expected.summary
        assert fast.known[1] == full.known[1] == decode_summary(message.summary)
        assert fast.pushed == full.pushed and fast.asked == full.asked
