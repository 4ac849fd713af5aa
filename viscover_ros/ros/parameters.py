"""Node parameters declared from the schema (core/params.py), checked at start and live.

Parameters: each node declares its own (its section of the schema and the shared ones) with a
descriptor that gives the description, unit, range (floating_point_range / integer_range) and
read_only for those that cannot change in a running node. Values from the params file or the
command line are checked against the schema at start (a bad one stops the node with one line,
exit 2); the parameters of the other nodes, which the one flat params file carries too, are
ignored, and a name the schema does not have is refused. Live changes through the parameter
services are checked the same way (type, range, choices, cross-parameter rules, and what the
node itself can apply) and refused with the reason, or applied through the node's
``apply_parameters(changed)``.
"""

import math
import threading

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from viscover_ros.core import params as P
from viscover_ros.ros import rclpy_ext
from viscover_ros.util.errors import ConfigError

EXIT_CONFIG = 2  # a node refused its parameters
INT64_MIN, INT64_MAX = -2**63, 2**63 - 1


def descriptor(p):
    """Return the ParameterDescriptor of schema parameter ``p``: description with unit and
    range, the range machine-readable, read_only unless it may change in a running node."""
    unit = f' [{p.unit}]' if p.unit else ''
    desc = ParameterDescriptor(description=f'{p.description}{unit}; {p.range_text()}',
                               read_only=not p.live)
    if p.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(p.choices)
    elif p.lo is not None or p.hi is not None:
        # ROS ranges are closed; an open end (fov_deg's 0 and 180) is refused by the schema
        # check in the on-set callback, and said so here
        if p.lo_open or p.hi_open:
            desc.additional_constraints = f'range {p.range_text()} (open ends excluded)'
        if p.kind is float:
            desc.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if p.lo is None else float(p.lo),
                to_value=math.inf if p.hi is None else float(p.hi), step=0.0)]
        elif p.kind is int:
            desc.integer_range = [IntegerRange(
                from_value=INT64_MIN if p.lo is None else int(p.lo),
                to_value=INT64_MAX if p.hi is None else int(p.hi), step=1)]
    return desc


class LiveParameters:
    """A node's schema parameters: declared, checked at start, kept true on live changes.

    ``values`` is the dict of current values the node reads. ``check(changed, merged)`` (the
    node's, optional) raises ConfigError for a change the node cannot apply now; ``apply(changed)``
    applies an accepted change.
    """

    def __init__(self, node, section, check=None, apply=None):
        self.node = node
        self.section = section
        self.params = {p.name: p for p in P.section_params(section)}
        self.check = check
        self.apply = apply
        self.lock = threading.Lock()
        # declared already: use_sim_time, start_type_description_service, ...
        builtin = set(node.list_parameters([], 0).names)
        # rclpy keeps every --params-file / -p value for this node (the flat /** file gives it
        # every node's parameters): check ours, ignore the other nodes', refuse unknown names
        # (a misspelt parameter would otherwise leave its default silently in force)
        overrides = rclpy_ext.parameter_overrides(node)
        unknown = sorted(n for n in overrides if n not in P.BY_NAME and n not in builtin
                         and not n.startswith('qos_overrides.'))
        if unknown:
            raise ConfigError(f'unknown parameter {unknown[0]!r} for node {section}')
        self.values = {}
        for name, p in self.params.items():
            value = p.check(overrides[name].value) if name in overrides else p.default
            node.declare_parameter(name, value, descriptor(p), ignore_override=True)
            self.values[name] = value
        P.validate(self.values)
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)

    def _coerce(self, parameters):
        """Turn an integer given for a float parameter into a float (``ros2 param set x 10``)."""
        out = []
        for param in parameters:
            p = self.params.get(param.name)
            if p is not None and p.kind is float and param.type_ == Parameter.Type.INTEGER:
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            out.append(param)
        return out

    def _validate(self, parameters):
        """Refuse, with the reason, a change the schema or the node does not allow."""
        changed = {}
        try:
            for param in parameters:
                p = self.params.get(param.name)
                if p is None:
                    continue
                if not p.live:
                    raise ConfigError(f'parameter {p.name} cannot change in a running node')
                changed[p.name] = p.check(param.value)
            with self.lock:
                merged = {**self.values, **changed}
            P.validate(merged)
            if self.check is not None and changed:
                self.check(changed, merged)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _applied(self, parameters):
        changed = {param.name: self.params[param.name].check(param.value)
                   for param in parameters if param.name in self.params}
        if not changed:
            return
        with self.lock:
            self.values.update(changed)
        self.node.get_logger().info('parameters changed: ' + ', '.join(
            f'{k}={v!r}' for k, v in changed.items()))
        if self.apply is not None:
            try:
                self.apply(changed)
            except Exception as exc:  # a running node never dies on a parameter change
                self.node.get_logger().error(f'applying {sorted(changed)} failed: {exc!r}')


def declare_parameters(node, section, check=None, apply=None):
    """Declare the schema parameters of ``section`` (and /**); return {name: value}, kept
    current on live changes (see LiveParameters). A value of the wrong type or out of range,
    or a name the schema does not have, raises ConfigError naming it."""
    node.live_parameters = LiveParameters(node, section, check, apply)
    return node.live_parameters.values
