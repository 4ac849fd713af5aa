"""Every live parameter reaches the component the schema names (Param.applies), and only it.

On a running core controller, each parameter that reaches it is changed: one that names the
planner builds a new planner that holds the new value, one that names the controller leaves
the planner as it was. On a running coverage_controller node (in process, a private context),
each live parameter it declares is set through its parameter services, and the test looks at
every component of the node before and after: the one the schema names (and, for a planner
parameter that the controller reads too, the controller) holds the new value, and no other
changed.
"""

from dataclasses import fields, replace

import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros
from viscover_ros.core import params as P
from viscover_ros.core.controller import ControllerConfig, CoverageController, LIVE
from viscover_ros.core.schema import Applies

CONTROLLER_FIELDS = {f.name for f in fields(ControllerConfig)}


def another_value(p, current):
    """Return a value of ``p`` other than ``current`` that the schema (and a running
    controller) accepts."""
    if p.choices:
        value = next(c for c in p.choices if c not in (current, 'uncoordinated'))
    elif p.kind is bool:
        value = not current
    elif p.kind is int:
        value = current + 2  # odd stays odd (local_grid_cells)
    else:
        value = (current + p.hi) / 2 if p.hi is not None else current * 2 + 1
    assert P.validate({p.name: value}) == {p.name: value}
    return value


@pytest.mark.parametrize('name', [p.name for p in P.PARAMS if p.applies in LIVE])
def test_a_change_reaches_the_core_component_the_schema_names(piazza, name):
    p = P.BY_NAME[name]
    ctrl = CoverageController.from_params(piazza, P.resolve())
    planner, config = ctrl.planner, ctrl.config
    value = another_value(p, getattr(config.planner, name, getattr(config, name, None)))
    ctrl.reconfigure({name: value})
    if p.applies is Applies.PLANNER:
        assert ctrl.planner is not planner and getattr(ctrl.planner.config, name) == value
        assert ctrl.planner.nav is planner.nav  # its routes' caches are kept
    else:
        assert ctrl.planner is planner and getattr(ctrl.config, name) == value
    if name in CONTROLLER_FIELDS:
        assert getattr(ctrl.config, name) == value
    # nothing else changed
    assert replace(ctrl.config, planner=config.planner,
                   **({name: getattr(config, name)} if name in CONTROLLER_FIELDS else {})
                   ) == config
    assert replace(ctrl.config.planner, **({name: getattr(config.planner, name)}
                                           if p.applies is Applies.PLANNER else {})
                   ) == config.planner


@pytest.mark.parametrize('name', [p.name for p in P.PARAMS if p.live and p.applies not in LIVE]
                         + ['seed', 'occlusion'])
def test_the_core_controller_refuses_what_does_not_reach_it(piazza, name):
    ctrl = CoverageController.from_params(piazza, P.resolve())
    with pytest.raises(ValueError, match=f'parameter {name} does not change'):
        ctrl.reconfigure({name: P.BY_NAME[name].default})


def components(node):
    """Return {Applies: what that component of a controller node holds now}."""
    ctrl = node.ctrl
    return {Applies.PLANNER: (id(ctrl.planner), ctrl.planner.config),
            Applies.CONTROLLER: replace(ctrl.config, planner=None),
            Applies.TEAM: (node.team.max_robots, node.team.robot_timeout),
            Applies.REQUESTS: node.queue.wait,
            Applies.CHECKPOINTS: (node.durability.every, node.durability.period),
            Applies.NODE: (id(node.stats_timer), node.stats_timer.timer_period_ns)}


def holds(node, name, value):
    """Return True when the component the schema names for ``name`` holds ``value``."""
    applies = P.BY_NAME[name].applies
    if applies is Applies.PLANNER:
        return getattr(node.ctrl.planner.config, name) == value
    if applies is Applies.CONTROLLER:
        return getattr(node.ctrl.config, name) == value
    if applies is Applies.TEAM:
        return getattr(node.team, name) == value
    if applies is Applies.REQUESTS:
        return node.queue.wait == value
    if applies is Applies.CHECKPOINTS:
        return getattr(node.durability, name.removeprefix('checkpoint_')) == value
    if applies is Applies.NODE:
        return node.stats_timer.timer_period_ns == round(value * 1e9)
    return True  # another node's component (SENDERS): nothing of the controller's


@pytest.fixture(scope='module')
def controller_node():
    """A coverage_controller node in a private context (not spun: set_parameters runs its
    callbacks in the caller's thread)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from viscover_ros.ros.nodes.coverage_controller import CoverageControllerNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    node = CoverageControllerNode(context=ctx, parameter_overrides=[
        Parameter('scene', value=str(PIAZZA)), Parameter('robots', value=2),
        Parameter('signing', value=False)])  # signed: no remote change at all (below)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.mark.ros
@requires_ros
def test_every_live_parameter_of_the_node_reaches_its_component_and_only_it(controller_node):
    from rclpy.parameter import Parameter

    node = controller_node
    live = [p for p in node.live_parameters.params.values() if p.live]
    assert {p.applies for p in live} >= {Applies.PLANNER, Applies.CONTROLLER, Applies.TEAM,
                                         Applies.REQUESTS, Applies.CHECKPOINTS, Applies.NODE}
    for p in live:
        value = another_value(p, node.params[p.name])
        before = components(node)
        result = node.set_parameters([Parameter(p.name, value=value)])[0]
        assert result.successful, (p.name, result.reason)
        after = components(node)
        changed = {a for a in before if before[a] != after[a]}
        want = set() if p.applies is Applies.SENDERS else {p.applies}
        if p.applies is Applies.PLANNER and p.name in CONTROLLER_FIELDS:
            want.add(Applies.CONTROLLER)  # strategy, lim_cov: the controller reads them too
        assert changed == want, p.name
        assert holds(node, p.name, value), p.name
        assert node.params[p.name] == value


@pytest.mark.ros
@requires_ros
@pytest.mark.parametrize('kind', ['camera_sim', 'observation_adapter'])
def test_a_live_change_of_the_senders_reaches_the_observation_sender(kind):
    """observation_resend (Applies.SENDERS) reaches the running sender of both kinds of node
    that send observations, not only the value read at start."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from viscover_ros.ros.nodes.camera_sim import CameraSimNode
    from viscover_ros.ros.nodes.observation_adapter import ObservationAdapterNode

    senders = [p.name for p in P.PARAMS if p.applies is Applies.SENDERS]
    assert senders == ['observation_resend']
    cls = CameraSimNode if kind == 'camera_sim' else ObservationAdapterNode
    overrides = [Parameter('scene', value=str(PIAZZA))] if kind == 'camera_sim' else []
    overrides.append(Parameter('signing', value=False))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    node = cls(context=ctx, parameter_overrides=overrides)
    try:
        before = node.sender.resend_after
        result = node.set_parameters([Parameter('observation_resend', value=before * 3)])[0]
        assert result.successful, result.reason
        assert node.sender.resend_after == before * 3 != before
        refused = node.set_parameters([Parameter('observation_resend', value=-1.0)])[0]
        assert not refused.successful and node.sender.resend_after == before * 3
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.mark.ros
@requires_ros
def test_with_signing_on_the_controller_takes_no_parameter_change_from_outside(tmp_path):
    """A set_parameters request carries no signature: with signing on, every change is
    refused with the reason and none reaches the controller."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ros_helpers import team_keys
    from viscover_ros.ros.nodes.coverage_controller import CoverageControllerNode

    key, _ = team_keys(tmp_path / 'keys')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    node = CoverageControllerNode(context=ctx, parameter_overrides=[
        Parameter('scene', value=str(PIAZZA)), Parameter('robots', value=2),
        Parameter('key_file', value=str(key))])
    try:
        for name, value in (('alpha', 3.0), ('strategy', 'random'), ('robot_timeout', 1.0),
                            ('max_robots', 200)):
            before = node.params[name]
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and 'signing is on' in result.reason, name
            assert node.params[name] == before
        assert node.ctrl.config.planner.alpha == 15.0 and node.ctrl.strategy == 'coordinated'
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)

