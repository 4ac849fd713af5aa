"""Batched next-goal answers and whole-map reward fields kept up to date (issue 9).

A batch (CoverageController.next_goals) must give exactly the answers of next_goal called on
each request in turn, reservations included, whichever way its reward fields are had (each
window's own, or crops of one whole-map field updated between robots). A whole-map field
updated after a reservation or a fusion must equal the one recomputed from scratch within
1e-9 of its largest reward. The scenes use a short delta_max so that an update box is much
smaller than the map and the update path is really taken (the tests check it was).
"""

import numpy as np
import pytest

from helpers import REPO
from viscover_ros.core import params as P
from viscover_ros.core.controller import CoverageController, GoalRequest
from viscover_ros.core.fusion import CoverageMap
from viscover_ros.core.visibility import Camera, PointVisibility
from viscover_ros.scene.model import Scene

TOL = 1e-9  # of the largest reward (issue 9)
ROBOTS = 6


@pytest.fixture(scope='module')
def piazza():
    return Scene.load(REPO / 'maps' / 'piazza')


def start_poses(scene, k, rng):
    free = np.argwhere(scene.occupancy.free)
    cells = free[rng.choice(len(free), k, replace=False)]
    x, y = scene.grid.cell_centre(cells[:, 0], cells[:, 1])
    return [np.array([x[i] + rng.uniform(-0.3, 0.3), y[i] + rng.uniform(-0.3, 0.3),
                      rng.uniform(-np.pi, np.pi)]) for i in range(k)]


def controller(scene, strategy, candidates, seed=3, roles='area'):
    """Return (controller, poses, views): a team that has observed from random free poses."""
    params = dict(P.resolve(), strategy=strategy, candidates=candidates, robots=ROBOTS,
                  delta_max=9.5, move_cost='path' if strategy == 'coordinated_plus'
                  else 'straight', roles=roles)
    ctrl = CoverageController.from_params(scene, params)
    rng = np.random.default_rng(seed)
    vis = PointVisibility(scene.points, Camera.from_params(params))
    poses = start_poses(scene, ROBOTS, rng)
    for r, pose in enumerate(poses):
        ctrl.observe(r, pose, scene.points[vis.visible(pose)])
    return ctrl, poses, vis


def same_decisions(a, b, scale):
    assert len(a) == len(b)
    for da, db in zip(a, b):
        assert (da is None) == (db is None)
        if da is None:
            continue
        assert (da.cell, da.heading, da.candidates) == (db.cell, db.heading, db.candidates)
        assert abs(da.reward - db.reward) <= TOL * scale
        assert abs(da.utility - db.utility) <= TOL * scale * 20 + 1e-12


@pytest.mark.parametrize('candidates', ['local', 'map'])
@pytest.mark.parametrize('strategy', ['coordinated', 'coordinated_plus'])
def test_batched_answers_equal_answers_in_order(piazza, strategy, candidates):
    ctrl_a, poses, vis = controller(piazza, strategy, candidates)
    ctrl_b, _, _ = controller(piazza, strategy, candidates)
    ctrl_c, _, _ = controller(piazza, strategy, candidates)
    now = 1.0
    for _ in range(3):  # rounds: fusions between batches, reservations from the last one
        reqs = [GoalRequest(r, poses[r], now) for r in range(ROBOTS)]
        one_by_one = [ctrl_a.next_goal(r.robot, r.pose, r.now) for r in reqs]
        batched = ctrl_b.next_goals(reqs, whole_map=True)  # crops of one field, updated
        chosen = ctrl_c.next_goals(reqs)  # as the cost estimates decide
        scale = max(d.reward for d in one_by_one if d is not None)
        same_decisions(one_by_one, batched, scale)
        same_decisions(one_by_one, chosen, scale)
        for ctrl in (ctrl_b, ctrl_c):
            assert {r: v.cell for r, v in ctrl.reservations.items()} == \
                {r: v.cell for r, v in ctrl_a.reservations.items()}
        # every robot drives to its goal and observes there: a new map version
        now += 10.0
        for r, d in enumerate(one_by_one):
            poses[r] = np.array(d.goal)
            for ctrl in (ctrl_a, ctrl_b, ctrl_c):
                ctrl.observe(r, poses[r], piazza.points[vis.visible(poses[r])], now)
        if strategy == 'coordinated_plus':
            # the next round starts with some reservations outstanding (observations late)
            for r in range(0, ROBOTS, 2):
                for ctrl in (ctrl_a, ctrl_b, ctrl_c):
                    ctrl.next_goal(r, poses[r], now)
    fields = ctrl_b.planner.fields
    assert fields.stats['crop'] > 0 and fields.stats['whole'] >= 1
    if strategy == 'coordinated_plus':
        assert fields.stats['update'] > 0  # the reservations' changes were updates, not redone
    if strategy == 'coordinated':
        assert fields.stats['whole'] + fields.stats['update'] == 3  # one per map version


@pytest.mark.parametrize('strategy', ['coordinated', 'coordinated_plus'])
def test_a_mixed_team_batched_answers_equal_answers_in_order(piazza, strategy):
    """Robots of two roles plan on two gains: a whole-map field of one is never updated into
    the other's (the field's basis holds the role)."""
    ctrls = [controller(piazza, strategy, 'local', roles='area,quality') for _ in range(2)]
    (ctrl_a, poses, _), (ctrl_b, _, _) = ctrls
    reqs = [GoalRequest(r, poses[r], 1.0) for r in range(ROBOTS)]
    one_by_one = [ctrl_a.next_goal(r.robot, r.pose, r.now) for r in reqs]
    batched = ctrl_b.next_goals(reqs, whole_map=True)
    same_decisions(one_by_one, batched, max(d.reward for d in one_by_one if d is not None))
    assert ctrl_b.planner.fields.stats['crop'] == ROBOTS


def test_a_batch_with_an_unknown_robot_answers_nothing(piazza):
    ctrl, poses, _ = controller(piazza, 'coordinated_plus', 'local')
    with pytest.raises(KeyError):
        ctrl.next_goals([(0, poses[0], 0.0), (99, poses[1], 0.0)])
    assert ctrl.records[0].requests == 0 and not ctrl.reservations
    with pytest.raises(KeyError):  # the streamed batch checks them all before the first too
        ctrl.iter_next_goals([(0, poses[0], 0.0), (99, poses[1], 0.0)])
    assert ctrl.records[0].requests == 0 and not ctrl.reservations


def test_a_streamed_batch_gives_each_answer_before_the_next_is_decided(piazza):
    """The node sends each answer of a batch as soon as it is decided (iter_next_goals): the
    same answers as next_goals, the second robot not yet decided when the first is out."""
    ctrl_a, poses, _ = controller(piazza, 'coordinated_plus', 'local')
    ctrl_b, _, _ = controller(piazza, 'coordinated_plus', 'local')
    reqs = [(r, poses[r], 0.0) for r in range(ROBOTS)]
    stream = ctrl_a.iter_next_goals(reqs)
    first = next(stream)
    assert ctrl_a.records[0].requests == 1 and ctrl_a.records[1].requests == 0
    streamed = [first, *stream]
    same_decisions(streamed, ctrl_b.next_goals(reqs), 1.0)


def _relative(field, reference):
    return float(np.max(np.abs(field - reference))) / float(np.max(np.abs(reference)))


def test_a_field_updated_after_a_reservation_equals_one_recomputed(piazza):
    ctrl, poses, vis = controller(piazza, 'coordinated_plus', 'map')
    fields = ctrl.planner.fields
    engine = ctrl.planner.engine
    whole = fields.whole
    g0 = ctrl.gain_for(0)
    fields.prepare(g0)
    assert fields.stats['whole'] == 1
    # robot 1 gets a goal: its reservation discounts the gain for robot 0 on its view
    decision = ctrl.next_goal(1, poses[1])
    res = ctrl.reservations[1]
    assert len(res.voxels) > 50
    g1 = ctrl.gain_for(0)
    changed = np.flatnonzero(g1 != g0)
    assert len(changed) > 0 and np.isin(changed, res.voxels).all()  # only the reserved view
    before = fields.stats['update']
    fields.prepare(g1, res.voxels)
    assert fields.stats['update'] == before + 1  # updated, not recomputed
    reference = engine.fields(g1, whole)
    assert _relative(fields.crop(whole), reference) <= TOL
    # the change is confined to one stencil radius around the reserved view
    diff = np.abs(reference - engine.fields(g0, whole)).max(axis=0)
    cols = np.unique(res.voxels // piazza.grid.dims[2])
    ci, cj = cols // piazza.grid.dims[1], cols % piazza.grid.dims[1]
    r = engine.stencils.radius
    far = np.ones(diff.shape, dtype=bool)
    far[max(ci.min() - r, 0):ci.max() + r + 1, max(cj.min() - r, 0):cj.max() + r + 1] = False
    largest = float(np.abs(reference).max())
    assert diff[far].max(initial=0.0) <= TOL * largest  # FFT rounding only
    assert diff[~far].max() > 1e-3 * largest  # and a real change near the view
    assert decision is not None


def test_a_field_follows_fusions_and_dropped_reservations(piazza):
    ctrl, poses, vis = controller(piazza, 'coordinated_plus', 'map', seed=5)
    fields = ctrl.planner.fields
    engine = ctrl.planner.engine
    rng = np.random.default_rng(7)
    ctrl.next_goals([(r, poses[r], 0.0) for r in range(ROBOTS)], whole_map=True)
    for step in range(12):
        r = int(rng.integers(ROBOTS))
        kind = step % 3
        if kind == 0 and r in ctrl.reservations:  # the goal is given up: reservation dropped
            ctrl.blacklist(r, ctrl.reservations[r].cell)
        elif kind == 1 and r in ctrl.reservations:  # it arrives and observes: a fusion
            x, y = piazza.grid.cell_centre(*ctrl.reservations[r].cell)
            poses[r] = np.array([x, y, rng.uniform(-np.pi, np.pi)])
            ctrl.observe(r, poses[r], piazza.points[vis.visible(poses[r])], float(step))
        else:  # a new goal: a reservation added
            ctrl.next_goal(r, poses[r], float(step))
        robot = int(rng.integers(ROBOTS))
        gain, basis = ctrl._planning_gain(robot, float(step))
        fields.prepare(gain, ctrl._changes_from(basis))
        ctrl._field_basis = basis
        assert _relative(fields.crop(fields.whole), engine.fields(gain, fields.whole)) <= TOL
    assert fields.stats['update'] >= 8


def test_changed_since_names_every_voxel_that_changed(piazza):
    ctrl, poses, vis = controller(piazza, 'coordinated', 'local')
    team = ctrl.team
    v0 = team.version
    g0 = team.gain(0.5).copy()
    rng = np.random.default_rng(1)
    for pose in start_poses(piazza, 4, rng):
        ctrl.observe(0, pose, piazza.points[vis.visible(pose)])
    changed = team.changed_since(v0)
    g1 = team.gain(0.5)
    moved = np.flatnonzero(g1 != g0)
    assert len(moved) > 0 and np.isin(moved, changed).all()
    assert len(team.changed_since(team.version)) == 0
    other = CoverageMap(team.n_voxels)
    team.merge(other)
    assert team.changed_since(v0) is None  # a merge is not a logged fusion: recompute
    assert team.changed_since(team.version + 1) is None
