"""core.metrics.team_metrics on a crafted map and robots: every count under both denominators
(metres driven, battery spent) and at a spent battery, hand-computed; and the wedged rule."""

import math

import numpy as np
import pytest

from viscover_ros.core.fusion import CoverageMap, FIXED_ONE
from viscover_ros.core.metrics import (
    team_metrics,
    wedged,
    WEDGED_BUMP_SHARE,
    WEDGED_MIN_BUMPS,
)

PARAMS = {'turn_energy': 0.25, 'lim_cov': 0.5, 'strategy': 'coordinated', 'seed': 4}


def crafted_map():
    """Return a CoverageMap of 10 voxels: full 0-3 (psi 0.5), seen empty 4-8, unseen 9; and
    the terrain mask: voxels 5 and 6 (seen empty) lie below the terrain."""
    cmap = CoverageMap(10)
    cmap.n[:4] = 1
    cmap.sum_fixed[:4] = FIXED_ONE // 2
    cmap.seen_empty[2:9] = True  # 2 and 3 were full too: they count as full
    terrain = np.ones(10, dtype=bool)
    terrain[[5, 6]] = False
    return cmap, terrain


def robot(k, distance, turning, moves, bumps=None):
    entry = {'robot': k, 'distance_m': distance, 'turning_rad': turning, 'rotations': 1,
             'rotation_rad': 0.5, 'moves': moves, 'observations': moves + 1}
    if bumps is not None:
        entry['bumps'] = bumps
    return entry


def test_every_count_per_metre_driven_at_a_spent_battery_and_per_energy():
    cmap, terrain = crafted_map()
    per_robot = [robot(0, 2.0, 4.0, 20), robot(1, 3.0, 0.0, 30)]
    m = team_metrics(cmap, per_robot, PARAMS, terrain=terrain)
    # observed: F (0-3) u E (4-8) = 9; full 4; above the terrain: 9 - 2 (voxels 5 and 6)
    assert (m['voxels_observed'], m['voxels_full'], m['voxels_above_terrain']) == (9, 4, 7)
    assert m['distance_m'] == 5.0
    assert m['energy_m'] == 2.0 + 0.25 * 4.0 + 3.0  # 6 m of battery
    assert m['voxels_per_metre'] == 9 / 5
    assert m['full_voxels_per_metre'] == 4 / 5
    assert m['terrain_voxels_per_metre'] == 7 / 5
    assert m['voxels_per_energy'] == 9 / 6
    assert m['full_voxels_per_energy'] == 4 / 6
    assert m['terrain_voxels_per_energy'] == 7 / 6
    assert m['mean_coverage'] == 0.5 and m['coverage_deviation'] == 0.0
    # no robot's bumps known: unknown, not 0
    assert m['bumps_max'] is None and m['robots_wedged'] is None


def test_no_distance_and_no_terrain_give_none_not_zero():
    cmap, _ = crafted_map()
    m = team_metrics(cmap, [robot(0, 0.0, 2.0, 3)], PARAMS)
    assert m['voxels_per_metre'] is None and m['terrain_voxels_per_metre'] is None
    assert m['voxels_above_terrain'] is None and m['terrain_voxels_per_energy'] is None
    assert m['voxels_per_energy'] == 9 / 0.5  # turning alone spent 0.5 m of battery


def test_bumps_max_and_wedged_robots_count_only_known_bumps():
    cmap, terrain = crafted_map()
    per_robot = [robot(0, 1.0, 0.0, 100, bumps=12),  # 12 >= 10 and 12 > 0.1 x 100: wedged
                 robot(1, 1.0, 0.0, 100, bumps=10),  # 10 is not more than 0.1 x 100
                 robot(2, 1.0, 0.0, 20, bumps=9),  # 45 % of its moves, but fewer than 10
                 robot(3, 1.0, 0.0, 50)]  # bumps unknown (an engine that does not count)
    m = team_metrics(cmap, per_robot, PARAMS, terrain=terrain)
    assert m['bumps_max'] == 12
    assert m['robots_wedged'] == 1


@pytest.mark.parametrize('bumps, moves, expected', [
    (None, 10, None),
    (0, 0, False),
    (WEDGED_MIN_BUMPS - 1, WEDGED_MIN_BUMPS, False),  # nearly every move, but too few
    (WEDGED_MIN_BUMPS, WEDGED_MIN_BUMPS, True),
    (WEDGED_MIN_BUMPS, math.ceil(WEDGED_MIN_BUMPS / WEDGED_BUMP_SHARE), False),  # the share
    (WEDGED_MIN_BUMPS, math.ceil(WEDGED_MIN_BUMPS / WEDGED_BUMP_SHARE) - 1, True),
    (123, 400, True),  # issue 20's wedged robot, on a few hundred moves
])
def test_the_wedged_rule(bumps, moves, expected):
    entry = {'moves': moves} if bumps is None else {'moves': moves, 'bumps': bumps}
    assert wedged(entry) is expected
