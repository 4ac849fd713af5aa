"""Stuck robots and blacklisted goals: the progress monitor, and a corridor walled off by rubble.

The corridor is built for real: a map (what the robots and the controller know) with a long free
corridor, and a world in which a wall of rubble, absent from the map, cuts it in two. Goals
beyond the rubble look reachable and attractive; a robot sent there bumps into it again and
again without getting closer, until it is found stuck and gives that area up.
"""

import math

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED, VoxelGrid
from viscover_ros.core.stuck import cells_near, ProgressMonitor
from viscover_ros.scene.model import Scene
from viscover_ros.sim.episode import run_episode

NX, NY = 40, 9  # corridor cells (1 m)
RUBBLE_X = 22  # the column of the world's wall the map does not show
START = (18.5, 4.5, 0.0)  # facing the rubble
BATTERY = 90.0  # [m] (every bump costs the drive to the rubble and a back-up)


def test_progress_monitor_counts_moves_without_progress():
    m = ProgressMonitor(stuck_moves=3, progress_timeout=0.0)
    m.goal((5, 5), 10.0, now=0.0)
    assert not m.arrived(False, 9.9, 1.0)  # 0.1 m closer: less than MIN_PROGRESS
    assert not m.arrived(False, 9.0, 2.0)  # 1 m closer: progress, the count starts again
    assert m.misses == 0 and m.best == 9.0
    m.goal((5, 5), 9.0, now=2.0)  # the same goal again: still counting
    assert not m.arrived(False, 9.2, 3.0)
    assert not m.arrived(False, 8.9, 4.0)
    assert m.arrived(False, 9.0, 5.0)  # third move in a row without progress: stuck
    m.goal((6, 5), 9.0, now=5.0)  # another goal starts afresh
    assert m.misses == 0 and not m.arrived(False, 9.0, 6.0)
    assert not m.arrived(True, 0.1, 7.0) and m.cell is None  # reached: done with it
    assert not m.arrived(False, 5.0, 8.0)  # no goal followed: never stuck


def test_progress_monitor_times_out_without_progress():
    m = ProgressMonitor(stuck_moves=0, progress_timeout=30.0)
    m.goal((1, 2), 20.0, now=100.0)
    assert not m.arrived(False, 12.0, 110.0)  # progress at t = 110
    assert not m.arrived(False, 12.0, 139.0)  # 29 s without progress
    assert m.arrived(False, 11.9, 140.0)  # 30 s: stuck


def test_progress_monitor_disabled():
    m = ProgressMonitor(stuck_moves=0, progress_timeout=0.0)
    m.goal((1, 2), 20.0, now=0.0)
    assert not any(m.arrived(False, 20.0, t) for t in range(1, 1000, 10))


@pytest.mark.parametrize('radius, expected', [
    (0.0, [(3, 3)]),
    (1.0, [(2, 3), (3, 2), (3, 3), (3, 4), (4, 3)]),
    (1.5, [(2, 2), (2, 3), (2, 4), (3, 2), (3, 3), (3, 4), (4, 2), (4, 3), (4, 4)]),
])
def test_cells_near(radius, expected):
    assert cells_near((3, 3), radius, (10, 10)) == expected


def test_cells_near_is_clipped_to_the_grid():
    assert cells_near((0, 0), 1.0, (10, 10)) == [(0, 0), (0, 1), (1, 0)]


def corridor(rng):
    """Return (scene, world): a corridor with facades, and the same with rubble across it."""
    pts = []
    for y in (0.5, NY - 0.5):  # facades along both sides, 0 to 6 m high
        n = 4000
        pts.append(np.column_stack([rng.uniform(0.01, NX - 0.01, n),
                                    np.clip(y + rng.normal(0.0, 0.05, n), 0.01, NY - 0.01),
                                    rng.uniform(0.0, 6.0, n)]))
    for x in (0.5, NX - 0.5):  # and at both ends
        n = 500
        pts.append(np.column_stack([np.full(n, x), rng.uniform(0.01, NY - 0.01, n),
                                    rng.uniform(0.0, 6.0, n)]))
    grid = VoxelGrid((0.0, 0.0, 0.0), 1.0, (NX, NY, 7))
    cells = np.full((NX, NY), FREE, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCCUPIED
    scene = Scene(np.vstack(pts), grid, OccupancyGrid(cells, (0.0, 0.0), 1.0), None,
                  {'source': 'corridor', 'metres_per_unit': 1.0})
    rubble = cells.copy()
    rubble[RUBBLE_X, :] = OCCUPIED
    return scene, OccupancyGrid(rubble, (0.0, 0.0), 1.0)


@pytest.fixture(scope='module')
def corridor_runs():
    scene, world = corridor(np.random.default_rng(2013))
    out = {}
    for name, overrides in (('detect', {}), ('off', {'stuck_moves': 0, 'progress_timeout': 0.0}),
                            ('timeout', {'stuck_moves': 0, 'progress_timeout': 5.0})):
        # the plain reward (1 m voxels: a new view is worth hundreds of metres at alpha 15)
        # makes the rich views beyond the rubble worth any detour, which is what is tested
        # here; max_steps 200 bounds the run without detection, which bumps without end; and
        # the robot knows where it is (localisation exact): a laser that sees rubble the map
        # lacks, in a corridor that looks the same both ways, misleads the particle filter
        # into the mirror image, as it would amcl (docs/design.md, Limitations)
        params = P.resolve(overrides={'robots': 1, 'seed': 0, 'max_travel': BATTERY,
                                      'reward_scale': 'voxels', 'max_steps': 200,
                                      'localisation': 'exact', **overrides})
        out[name] = run_episode(scene, params, starts=np.array([START]), world=world)
    return scene, world, out


def test_the_rubble_is_not_on_the_map(corridor_runs):
    scene, world, _ = corridor_runs
    assert scene.occupancy.cells[RUBBLE_X, 4] == FREE and world.cells[RUBBLE_X, 4] == OCCUPIED


def test_without_detection_the_robot_bumps_until_its_battery_is_spent(corridor_runs):
    """(Every bump costs the drive up to the rubble and the back-up after it.)"""
    _, _, runs = corridor_runs
    r = runs['off']
    robot = r.metrics['per_robot'][0]
    assert robot['stopped'] in ('battery', 'max_steps') and robot['stuck'] == 0
    assert robot['bumps'] >= 0.9 * robot['moves']  # nearly every move ends at the rubble
    assert max(row[3] for row in r.trajectory) < RUBBLE_X  # never past it (it is real)


@pytest.mark.parametrize('name', ['detect', 'timeout'])
def test_a_stuck_robot_gives_the_goal_up_and_explores_the_rest(corridor_runs, name):
    _, _, runs = corridor_runs
    r, off = runs[name], runs['off']
    robot = r.metrics['per_robot'][0]
    assert robot['stuck'] >= 1 and r.metrics['stuck'] == robot['stuck']
    assert robot['stopped'] == 'battery'  # it went on exploring until the battery ran out
    assert robot['bumps'] < 0.5 * off.metrics['per_robot'][0]['bumps']
    assert max(row[3] for row in r.trajectory) < RUBBLE_X
    blacklist = r.controller.records[0].blacklist
    # what it gave up is at the rubble or beyond (radius 2 m around goals beyond it)
    assert blacklist and min(c[0] for c in blacklist) >= RUBBLE_X - 2
    assert r.metrics['voxels_observed'] > off.metrics['voxels_observed']


def scene_cell(decision):
    """Return the cell (ix, iy) of a decisions row's goal (1 m cells from the origin)."""
    return (int(math.floor(decision[3])), int(math.floor(decision[4])))


def test_goals_beyond_the_rubble_stop_once_blacklisted(corridor_runs):
    _, _, runs = corridor_runs
    r = runs['detect']
    blacklist = r.controller.records[0].blacklist
    # the rubble's own column is as unreachable as what lies beyond it
    beyond = [k for k, row in enumerate(r.decisions) if scene_cell(row)[0] >= RUBBLE_X]
    assert beyond, 'the robot was never tempted beyond the rubble'
    # after the last goal beyond the rubble, the robot explores its own side only
    assert len(r.decisions) - 1 - beyond[-1] >= 5
    assert all(scene_cell(row) not in blacklist for row in r.decisions[beyond[-1] + 1:])


def test_the_world_defaults_to_the_map(piazza):
    params = P.resolve(overrides={'robots': 2, 'seed': 4, 'max_travel': 30.0})
    a = run_episode(piazza, params)
    b = run_episode(piazza, params, world=piazza.occupancy)
    assert a.observations == b.observations and a.metrics == b.metrics
