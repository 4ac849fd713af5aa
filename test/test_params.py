"""The parameter schema, the generated config/viscover.yaml, and what is refused."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
import yaml

from helpers import REPO, run_cli
from viscover_ros.core import params as P
from viscover_ros.util.errors import ConfigError

CONFIG = REPO / 'config' / 'viscover.yaml'


def test_config_file_is_generated_from_the_schema():
    assert CONFIG.read_text() == P.render_yaml()


def test_config_file_loads_to_the_defaults():
    assert P.load_yaml(CONFIG) == P.defaults()
    assert P.resolve(CONFIG) == P.defaults()
    # the comments carry units and ranges; the values are the document's
    assert yaml.safe_load(P.render_yaml()) == P.to_yaml_document()


def test_params_command_prints_the_file():
    rc, out, _ = run_cli(['params', '--format', 'yaml'])
    assert rc == 0 and out == P.render_yaml()
    rc, out, _ = run_cli(['params'])
    assert rc == 0
    for p in P.PARAMS:
        assert f'| `{p.name}` |' in out


def test_rendered_non_defaults_round_trip(tmp_path):
    values = {'fov_deg': 47.5, 'robots': 7, 'strategy': 'random', 'occlusion': True,
              'checkpoint': 'a b: c', 'voxel_size': 0.25, 'scene': '123'}
    path = tmp_path / 'p.yaml'
    path.write_text(P.render_yaml(values))
    loaded = P.load_yaml(path)
    for name, value in values.items():
        assert loaded[name] == value and type(loaded[name]) is type(value), name


def _refused(values, *fragments):
    with pytest.raises(ConfigError) as info:
        P.validate(values)
    msg = str(info.value)
    for fragment in fragments:
        assert fragment in msg, (fragment, msg)
    return msg


def test_unknown_parameter():
    _refused({'fov': 30.0}, "unknown parameter 'fov'")
    with pytest.raises(ConfigError, match="unknown parameter 'bogus'"):
        P.parse_override('bogus=1')


@pytest.mark.parametrize('name, value, fragments', [
    ('fov_deg', 'wide', ['fov_deg', '(0, 180)']),
    ('fov_deg', True, ['fov_deg', '(0, 180)']),
    ('robots', 2.5, ['robots', '[1, 256]']),
    ('robots', '2', ['robots', '[1, 256]']),
    ('occlusion', 'yes', ['occlusion', 'true or false']),
    ('strategy', 'greedy', ['strategy', 'coordinated, uncoordinated, random']),
    ('scene', 3, ['scene', 'string']),
])
def test_wrong_type(name, value, fragments):
    _refused({name: value}, *fragments)


def test_negative_voxel_size():
    _refused({'voxel_size': -1.0}, 'voxel_size', '(0, inf)', '[m]')
    _refused({'voxel_size': 0.0}, 'voxel_size', '(0, inf)')


@pytest.mark.parametrize('fov', [0.0, 180.0, -5.0, 200.0, math.inf, math.nan])
def test_fov_outside_the_open_interval(fov):
    _refused({'fov_deg': fov}, 'fov_deg', *(['(0, 180)'] if math.isfinite(fov) else []))


@pytest.mark.parametrize('fov', [0.001, 30, 179.999])
def test_fov_inside_the_open_interval(fov):
    assert P.validate({'fov_deg': fov}) == {'fov_deg': float(fov)}


def test_cross_parameter_rules():
    _refused({'delta_min': 30.0}, 'delta_min', 'delta_max')
    _refused({'local_grid_cells': 20}, 'local_grid_cells', 'odd')
    _refused({'obstacle_min_z': 3.0}, 'obstacle_min_z')


NUMERIC = [p for p in P.PARAMS if p.kind in (int, float) and (p.lo is not None or
                                                              p.hi is not None)]


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(NUMERIC), st.floats(1e-6, 1e3), st.booleans())
def test_values_beyond_a_bound_are_refused_with_the_range(param, beyond, low_side):
    bound = param.lo if low_side else param.hi
    if bound is None:
        return
    step = max(1.0, beyond) if param.kind is int else beyond
    value = bound - step if low_side else bound + step
    if param.kind is int:
        value = int(value)
    with pytest.raises(ConfigError) as info:
        param.check(value)
    assert param.name in str(info.value)
    assert param.range_text() in str(info.value)
    # ... and the bound itself is allowed exactly when the interval is closed there
    open_ = param.lo_open if low_side else param.hi_open
    if open_:
        with pytest.raises(ConfigError):
            param.check(param.kind(bound))
    else:
        assert param.check(param.kind(bound)) == bound


def _doc_file(tmp_path, doc):
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _key_of(doc, name):
    return next(k for k, block in doc.items() if name in block['ros__parameters'])


def _per_node_document(values=None):
    """Return the older params-file layout: one section per node, /** for the shared ones."""
    values = {**P.defaults(), **(values or {})}
    doc = {}
    for p in P.PARAMS:
        doc.setdefault(P.section_key(p.section), {'ros__parameters': {}})
        doc[P.section_key(p.section)]['ros__parameters'][p.name] = values[p.name]
    return doc


def test_the_file_is_one_flat_section_that_both_layouts_load_from(tmp_path):
    doc = P.to_yaml_document()
    assert list(doc) == ['/**'] and set(doc['/**']['ros__parameters']) == set(P.BY_NAME)
    values = {'strategy': 'random', 'start_x': 3.5, 'voxel_size': 0.5, 'fov_deg': 40.0}
    old = _doc_file(tmp_path, _per_node_document(values))
    flat = tmp_path / 'flat.yaml'
    flat.write_text(P.render_yaml(values))
    assert P.load_yaml(old) == P.load_yaml(flat) == {**P.defaults(), **values}


def test_parameter_in_the_wrong_section(tmp_path):
    doc = _per_node_document()
    doc['/**/coverage_controller']['ros__parameters']['start_x'] = 1.0
    with pytest.raises(ConfigError) as info:
        P.load_yaml(_doc_file(tmp_path, doc))
    msg = str(info.value)
    assert "'start_x'" in msg and 'belongs in section' in msg and "'diffdrive_sim'" in msg


def test_unknown_section_and_unknown_name_in_a_file(tmp_path):
    with pytest.raises(ConfigError, match="unknown section 'planner'"):
        P.load_yaml(_doc_file(tmp_path, {'planner': {'ros__parameters': {'alpha': 1.0}}}))
    for doc in (P.to_yaml_document(), _per_node_document()):
        doc[_key_of(doc, 'strategy')]['ros__parameters']['alpah'] = 1.0
        with pytest.raises(ConfigError, match="unknown parameter 'alpah'"):
            P.load_yaml(_doc_file(tmp_path, doc))


def test_bad_value_in_a_file_names_the_file(tmp_path):
    doc = P.to_yaml_document()
    doc[_key_of(doc, 'fov_deg')]['ros__parameters']['fov_deg'] = 190.0
    path = _doc_file(tmp_path, doc)
    with pytest.raises(ConfigError) as info:
        P.load_yaml(path)
    assert str(path) in str(info.value) and 'fov_deg' in str(info.value)
    assert '(0, 180)' in str(info.value)


def test_overrides_on_the_command_line(tmp_path):
    rc, _, err = run_cli(['run', '--out', tmp_path / 'r', '--set', 'fov_deg=200'])
    assert rc == 2
    assert 'fov_deg' in err and '(0, 180)' in err and len(err.splitlines()) == 1
    assert not (tmp_path / 'r').exists()
    name, value = P.parse_override('fov_deg=45')
    assert (name, value) == ('fov_deg', 45.0)
    assert P.parse_override('scene=42') == ('scene', '42')  # a string stays the text given
    assert P.parse_override('occlusion=true') == ('occlusion', True)


def test_a_live_parameter_names_the_component_it_reaches():
    """live is applies: a parameter that may change in a running node says where the change
    goes (test_live_params.py checks that it goes there), and every component is named."""
    from dataclasses import fields

    from viscover_ros.core.controller import ControllerConfig
    from viscover_ros.core.planner import PlannerConfig
    from viscover_ros.core.schema import Applies

    assert all(p.live == (p.applies is not None) for p in P.PARAMS)
    assert {p.applies for p in P.PARAMS if p.live} == set(Applies)
    # what a configuration of the core is built from and a change may reach there
    planner = {f.name for f in fields(PlannerConfig)}
    controller = {f.name for f in fields(ControllerConfig)}
    for p in P.PARAMS:
        if p.applies is Applies.PLANNER:
            assert p.name in planner, p.name
        elif p.applies is Applies.CONTROLLER:
            assert p.name in controller and p.name not in planner, p.name
        elif p.name in planner | controller:
            assert not p.live, f'{p.name} is live but reaches neither the planner nor the ' \
                               f'controller'
