"""Roles (issue F, item 5): area robots reward eq. 13's gain, quality robots only the coverage
of voxels already seen; a mixed team plans each robot on its own role's gain."""

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.controller import ControllerConfig, CoverageController
from viscover_ros.core.descriptor import Observation
from viscover_ros.core.fusion import AREA, CoverageMap, QUALITY
from viscover_ros.core.visibility import Camera, PointVisibility
from viscover_ros.sim.episode import run_episode
from viscover_ros.util.errors import ConfigError


def test_the_quality_gain_is_the_area_gain_of_full_voxels_only():
    m = CoverageMap(4)  # voxel 0 unseen, 1 empty, 2 full (psi 0.2, once), 3 full (0.9, twice)
    m.fuse(Observation(np.array([2, 3]), np.array([0.2, 0.9]), np.array([1]), 5))
    m.fuse(Observation(np.array([3]), np.array([0.9]), np.array([], dtype=np.int64), 2))
    area = m.gain(0.5)
    assert np.allclose(area, [0.5, 0.0, 0.3 / 2, 0.4 / 3])
    assert np.allclose(m.gain(0.5, QUALITY), [0.0, 0.0, 0.3 / 2, 0.4 / 3])
    assert m.gain(0.5, AREA) is area  # the same cached array
    m.fuse(Observation(np.array([0]), np.array([0.5]), np.array([], dtype=np.int64), 1))
    assert np.allclose(m.gain(0.5, QUALITY), [0.0, 0.0, 0.3 / 2, 0.4 / 3])  # 0 is covered now


def test_roles_are_taken_in_turn_and_a_bad_one_is_refused():
    cfg = ControllerConfig.from_params(P.resolve(None, {'roles': 'area, quality'}))
    assert [cfg.role_of(r) for r in range(5)] == [AREA, QUALITY, AREA, QUALITY, AREA]
    with pytest.raises(ConfigError, match="parameter roles: 'qualty' is not a role"):
        P.resolve(None, {'roles': 'area,qualty'})


@pytest.mark.parametrize('strategy', ['coordinated', 'coordinated_plus', 'uncoordinated'])
def test_a_mixed_team_plans_each_robot_on_its_roles_gain(piazza, strategy):
    params = P.resolve(None, {'robots': 2, 'roles': 'area,quality', 'strategy': strategy})
    ctrl = CoverageController.from_params(piazza, params)
    vis = PointVisibility(piazza.points, Camera.from_params(params))
    free = np.argwhere(piazza.occupancy.free)
    for r in range(2):
        x, y = piazza.grid.cell_centre(*free[100 * r])
        pose = np.array([x, y, 0.0])
        ctrl.observe(r, pose, piazza.points[vis.visible(pose)])
    for r in range(2):
        own = ctrl.team if strategy != 'uncoordinated' else ctrl.own[r]
        area, quality = own.gain(0.5), own.gain(0.5, QUALITY)
        gain = ctrl.gain_for(r)
        unseen = own.n == 0
        assert np.array_equal(gain, area if r == 0 else quality)
        assert (area[unseen] > 0).any() and not quality[unseen].any()


def test_a_quality_team_decides_otherwise_than_an_area_team(piazza):
    area = run_episode(piazza, P.resolve(None, {'robots': 2, 'seed': 3}))
    quality = run_episode(piazza, P.resolve(None, {'robots': 2, 'seed': 3,
                                                    'roles': 'quality'}))
    mixed = run_episode(piazza, P.resolve(None, {'robots': 2, 'seed': 3,
                                                  'roles': 'area,quality'}))
    assert area.decisions != quality.decisions != mixed.decisions
    # the area robot of the mixed team decides as in the area team until the quality robot's
    # first view changes the map it plans on: their first decisions agree
    assert [d for d in mixed.decisions if d[0] == 0][0] == \
        [d for d in area.decisions if d[0] == 0][0]
