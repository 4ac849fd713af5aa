"""A scene_build parameter given for a run on an existing bundle (scene/built.py): a differing
value given on the command line is refused, an equal one passes, and what a run records is the
bundle's value, not the default or a parameters file's."""

import dataclasses
import math

import pytest

from helpers import REPO, run_cli
from viscover_ros.core import params as P
from viscover_ros.core.grid import VoxelGrid
from viscover_ros.experiments.plan import load_experiment
from viscover_ros.scene.built import as_built, BUILD_PARAMS, built_with
from viscover_ros.util.errors import ConfigError, ViscoverError

PIAZZA = REPO / 'maps' / 'piazza'
# a valid value of each scene_build parameter that is not the piazza's
OTHER = {'voxel_size': 1e-06, 'grid_offset': 0.5, 'obstacle_min_z': 0.1,
         'obstacle_max_z': 3.0, 'occupied_threshold': 2, 'inflate_radius': 0.5,
         'outlier_neighbors': 10, 'outlier_std_ratio': 3.0, 'crop_percentile': 90.0,
         'ground_percentile': 10.0}


def test_every_scene_build_parameter_is_covered():
    assert set(BUILD_PARAMS) == set(OTHER) == {
        p.name for p in P.PARAMS if p.section == P.SCENE_BUILD}
    for name, value in OTHER.items():
        assert P.BY_NAME[name].check(value) == value


def test_the_piazza_records_every_one(piazza):
    fixed = built_with(piazza)
    assert set(fixed) == set(BUILD_PARAMS)
    assert fixed['voxel_size'] == 1.0 and fixed['grid_offset'] == 0.0  # from its grid's origin
    assert fixed['obstacle_min_z'] == 0.3 and fixed['occupied_threshold'] == 1


@pytest.mark.parametrize('name', sorted(OTHER))
def test_a_differing_value_on_the_command_line_is_refused(tmp_path, name):
    rc, out, err = run_cli(['run', '--scene', PIAZZA, '--out', tmp_path / 'run',
                            '--set', f'{name}={OTHER[name]}'])
    lines = err.strip().splitlines()
    assert rc != 0 and len(lines) == 1, (rc, err)
    assert f'parameter {name}: {OTHER[name]!r}' in lines[0] and str(PIAZZA) in lines[0]
    assert 'was built with' in lines[0]
    assert not (tmp_path / 'run').exists()


@pytest.mark.parametrize('name', sorted(OTHER))
def test_an_equal_value_passes_and_every_value_is_recorded_as_built(piazza, name):
    fixed = built_with(piazza)
    values = P.resolve(overrides={name: fixed[name]})
    assert as_built(piazza, values, {name}, PIAZZA) == values
    # not given on the command line (a default, a parameters file): the bundle's value
    values = P.resolve(overrides={name: OTHER[name]})
    assert as_built(piazza, values, set(), PIAZZA)[name] == fixed[name]


def _with(scene, build=None, origin=None, size=None):
    g = scene.grid
    grid = VoxelGrid(tuple(origin or g.origin), size or g.size, tuple(g.dims))
    meta = {k: v for k, v in scene.meta.items() if k != 'build'}
    if build is not None:
        meta['build'] = build
    return dataclasses.replace(scene, grid=grid, meta=meta)


def test_a_half_metre_bundle_records_its_voxel_size_and_offset(piazza):
    half = _with(piazza, build={'voxel_size': 0.5}, origin=(-49.75, -38.75, -0.75), size=0.5)
    got = as_built(half, P.defaults(), set(), 'half')
    assert got['voxel_size'] == 0.5 and math.isclose(got['grid_offset'], 0.5)
    with pytest.raises(ConfigError, match=r'^parameter voxel_size: 1\.0 m given, but the scene '
                                          r'bundle half was built with 0\.5 m; '):
        as_built(half, P.defaults(), {'voxel_size'}, 'half')


def test_a_parameter_the_bundle_does_not_record_cannot_be_given(piazza):
    bare = _with(piazza, build={})
    assert set(built_with(bare)) == {'voxel_size', 'grid_offset'}
    assert as_built(bare, P.defaults(), set(), 'bare')['obstacle_min_z'] == 0.3
    with pytest.raises(ConfigError, match='^parameter obstacle_min_z: the scene bundle bare does '
                                          'not record'):
        as_built(bare, P.defaults(), {'obstacle_min_z'}, 'bare')


@pytest.mark.parametrize('where', ['params', 'strategy', 'sweep'])
@pytest.mark.parametrize('name', sorted(OTHER))
def test_an_experiment_refuses_them_outside_a_build(tmp_path, where, name):
    value = OTHER[name]
    strategy = (f'[{{name: coordinated, params: {{{name}: {value}}}}}]' if where == 'strategy'
                else '[{name: coordinated}]')
    extra = {'params': f'params: {{{name}: {value}}}\n',
             'sweep': f'sweep: {{{name}: [{value}]}}\n', 'strategy': ''}[where]
    path = tmp_path / 'e.yaml'
    path.write_text(f'scenes: [{{name: piazza, bundle: {PIAZZA}}}]\nrobots: [1]\nseeds: 1\n'
                    f'strategies: {strategy}\n{extra}')
    with pytest.raises(ViscoverError) as info:
        load_experiment(path)
    message = str(info.value)
    assert f'{name} is fixed when a scene is built' in message and '\n' not in message
