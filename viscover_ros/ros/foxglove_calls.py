"""What the Foxglove bridge calls for its clients: next_goal for a chosen robot, signed, and the
coverage controller's parameters.

Services: /robot_<i>/next_goal (viscover_interfaces/srv/NextGoal) for each robot of the team,
the controller's own service of that robot. The client's request (cdr) is taken with robot_id
set to i and, when its pose has no frame, the robot's localisation estimate from its latched
nav_status (what its explorer asks from); when observations_sent is 0, the robot's last
observations_sent (the controller notes it as the robot's state); with signing on it is
signed afresh with robot i's key (derived from the team key, key_file, as camera_sim signs for
every robot) and its answer taken only when the controller signed it for this very request.
The answer goes back to the client only: the robot's explorer does not drive to it (publish
the goal on goal_pose for that). A request the bridge signs shares robot i's next_goal stream
with its explorer: the controller takes only timestamps that grow, so one of two requests
signed within the same few milliseconds can be refused as a replay (the explorer then asks
again).

Parameters: the controller's (/coverage_controller), read through its get_parameters and
list_parameters services, and changed through set_parameters, validated there as any remote
change is (schema, live, cross-parameter rules), refused with the reason; with signing on the
controller refuses every change through set_parameters (as it refuses `ros2 param set`), so the
bridge asks its set_parameters_signed (viscover_interfaces/srv/SignedSetParameters), signed
with the team key, which the controller checks the same way.
"""

import concurrent.futures
import math

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import UInt32

from viscover_interfaces.msg import NavStatus
from viscover_interfaces.srv import NextGoal, SignedSetParameters
from viscover_ros.ros import signing
from viscover_ros.ros.qos import NEXT_GOAL
from viscover_ros.util import keys

CONTROLLER = '/coverage_controller'
NEXT_GOAL_TYPE = 'viscover_interfaces/srv/NextGoal'
# rcl_interfaces ParameterValue field of each type, and the WebSocket protocol's type hint
VALUE_FIELDS = {
    ParameterType.PARAMETER_BOOL: ('bool_value', None),
    ParameterType.PARAMETER_INTEGER: ('integer_value', None),
    ParameterType.PARAMETER_DOUBLE: ('double_value', 'float64'),
    ParameterType.PARAMETER_STRING: ('string_value', None),
    ParameterType.PARAMETER_BYTE_ARRAY: ('byte_array_value', 'byte_array'),
    ParameterType.PARAMETER_BOOL_ARRAY: ('bool_array_value', None),
    ParameterType.PARAMETER_INTEGER_ARRAY: ('integer_array_value', None),
    ParameterType.PARAMETER_DOUBLE_ARRAY: ('double_array_value', 'float64_array'),
    ParameterType.PARAMETER_STRING_ARRAY: ('string_array_value', None),
}


def next_goal_service(robot):
    """Return the name of robot ``robot``'s own next_goal service at the controller."""
    return f'/robot_{int(robot)}/next_goal'


def to_ws(name, value):
    """Return the WebSocket protocol's parameter {name, value[, type]} of a ParameterValue."""
    field, hint = VALUE_FIELDS.get(value.type, (None, None))
    if field is None:
        return {'name': name, 'value': None}
    v = getattr(value, field)
    v = list(v) if not isinstance(v, (bool, int, float, str)) else v
    if isinstance(v, float) and not math.isfinite(v):
        v = None  # JSON has no inf or NaN
    return {'name': name, 'value': v, **({'type': hint} if hint else {})}


def from_ws(param, known):
    """Return the rcl_interfaces Parameter of a WebSocket protocol parameter; ``known``: the
    ParameterType the controller declared it with (an integer is sent as a double then), or
    None. Raise ValueError for a value no parameter can hold."""
    name, v, hint = param['name'], param.get('value'), param.get('type')
    value = ParameterValue()
    if isinstance(v, bool):
        value.type, value.bool_value = ParameterType.PARAMETER_BOOL, v
    elif isinstance(v, (int, float)) and (hint == 'float64' or isinstance(v, float)
                                          or known == ParameterType.PARAMETER_DOUBLE):
        value.type, value.double_value = ParameterType.PARAMETER_DOUBLE, float(v)
    elif isinstance(v, int):
        value.type, value.integer_value = ParameterType.PARAMETER_INTEGER, v
    elif isinstance(v, str):
        value.type, value.string_value = ParameterType.PARAMETER_STRING, v
    else:
        raise ValueError(f'parameter {name}: {v!r} is not a bool, a number or a text')
    return Parameter(name=name, value=value)


class BridgeCalls:
    """The bridge's service and parameter calls (any thread; answers through futures).

    node: the bridge (an rclpy Node, spun); team: ros.signing.TeamSigning; robots: the team's
    robot ids; latest(topic): the cdr bytes of the last message of a robot's nav_status or
    observations_sent, or None."""

    def __init__(self, node, team, robots, latest):
        self.node, self.team, self.latest = node, team, latest
        self.robots = [int(r) for r in robots if team.holds(r)]
        self.goal_clients = {r: node.create_client(NextGoal, next_goal_service(r),
                                                   qos_profile=NEXT_GOAL)
                             for r in self.robots}
        self.get_client = node.create_client(GetParameters, f'{CONTROLLER}/get_parameters')
        self.list_client = node.create_client(ListParameters, f'{CONTROLLER}/list_parameters')
        self.set_client = (
            node.create_client(SignedSetParameters, f'{CONTROLLER}/set_parameters_signed')
            if team.enabled else
            node.create_client(SetParameters, f'{CONTROLLER}/set_parameters'))
        self.types = {}  # parameter name -> ParameterType, as last read

    def services(self, request_schema, response_schema):
        """Return the FrontServer's services: [(name, type, request, response schema)]."""
        return [(next_goal_service(r), NEXT_GOAL_TYPE, request_schema, response_schema)
                for r in self.robots]

    def call(self, name, payload):
        """Call robot i's next_goal (name /robot_<i>/next_goal) with the client's request."""
        robot = int(name.split('/')[1].split('_')[1])
        request = deserialize_message(payload, NextGoal.Request)
        request.robot_id = robot
        sent = self.latest(f'/robot_{robot}/observations_sent')
        if not request.observations_sent and sent is not None:
            request.observations_sent = deserialize_message(sent, UInt32).data
        if not request.pose.header.frame_id:
            status = self.latest(f'/robot_{robot}/nav_status')
            if status is None:
                raise ValueError(f'{name}: robot {robot} has no nav_status yet: give the pose')
            status = deserialize_message(status, NavStatus)
            request.pose.header.frame_id = 'map'
            request.pose.pose = status.estimate
        self.team.sign(request, robot)
        out = concurrent.futures.Future()

        def answered(future):
            try:
                response = future.result()
            except Exception as exc:  # handed to the client, as it is
                return out.set_exception(exc)
            why = self.team.check(response, signing.ANSWER, robot, signing.mac_of(request))
            if why is not None:
                return out.set_exception(ValueError(
                    f'{name}: answer dropped: {why} (not signed for this request)'))
            out.set_result(serialize_message(response))

        self.goal_clients[robot].call_async(request).add_done_callback(answered)
        return out

    def _call(self, client, request, then):
        """Call ``client`` and return a Future of then(response)."""
        out = concurrent.futures.Future()
        if not client.service_is_ready():
            out.set_exception(RuntimeError(f'{client.srv_name}: the controller is not there'))
            return out

        def done(future):
            try:
                out.set_result(then(future.result()))
            except Exception as exc:  # handed to the client, as it is
                out.set_exception(exc)

        client.call_async(request).add_done_callback(done)
        return out

    def _values(self, names):
        def got(response):
            self.types.update((n, v.type) for n, v in zip(names, response.values))
            return [to_ws(n, v) for n, v in zip(names, response.values)
                    if v.type != ParameterType.PARAMETER_NOT_SET]
        return self._call(self.get_client, GetParameters.Request(names=names), got)

    def get(self, names):
        """Return a Future of the controller's parameters ``names`` (all when empty)."""
        if names:
            return self._values(names)
        out = concurrent.futures.Future()

        def listed(future):
            try:
                inner = self._values(list(future.result()))
                inner.add_done_callback(lambda f: out.set_exception(f.exception())
                                        if f.exception() else out.set_result(f.result()))
            except Exception as exc:  # handed to the client, as it is
                out.set_exception(exc)

        self._call(self.list_client, ListParameters.Request(depth=0),
                   lambda r: list(r.result.names)).add_done_callback(listed)
        return out

    def set(self, params):
        """Return a Future of [(the parameter as the controller holds it after the change,
        its refusal or None)] for the change of ``params`` (WebSocket protocol parameters)."""
        wanted = [from_ws(p, self.types.get(p['name'])) for p in params]
        names = [p.name for p in wanted]
        out = concurrent.futures.Future()

        def changed(future):
            try:
                refusals = future.result()
                now = self._values(names)
            except Exception as exc:  # handed to the client, as it is
                return out.set_exception(exc)

            def read(f):
                if f.exception() is not None:
                    return out.set_exception(f.exception())
                held = {v['name']: v for v in f.result()}
                out.set_result([(held.get(n, {'name': n, 'value': None}), why)
                                for n, why in zip(names, refusals)])
            now.add_done_callback(read)

        if self.team.enabled:
            request = self.team.sign(SignedSetParameters.Request(
                parameters=wanted, node=CONTROLLER), keys.TEAM)
        else:
            request = SetParameters.Request(parameters=wanted)
        self._call(self.set_client, request,
                   lambda r: [None if x.successful else x.reason for x in r.results]
                   ).add_done_callback(changed)
        return out
