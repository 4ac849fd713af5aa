"""The Foxglove bridge's services and parameters for foxglove-sdk clients (foxglove.sdk.v1).

The same calls as the foxglove.websocket.v1 side (ros/foxglove_calls.BridgeCalls): the sdk
calls its handlers from its own threads and wants the answer returned, so each waits for the
ROS answer (at most CALL_TIMEOUT) while the node's executor, in its own thread, takes it.
"""

CALL_TIMEOUT = 30.0  # [s] for a service or parameter call's answer


def sdk_services(calls, request_schema, response_schema):
    """Return foxglove-sdk Services of ``calls``' next_goal services (cdr, ros2msg schemas)."""
    from foxglove import MessageSchema, Schema, Service, ServiceSchema

    def schema(type_name, text):
        return MessageSchema(encoding='cdr', schema=Schema(name=type_name, encoding='ros2msg',
                                                           data=text.encode()))

    def handler(request):
        if request.encoding != 'cdr':
            raise ValueError(f'{request.service_name}: call it in cdr')
        return calls.call(request.service_name, bytes(request.payload)).result(CALL_TIMEOUT)

    return [Service(name, schema=ServiceSchema(
        type_name, request=schema(f'{type_name}_Request', request),
        response=schema(f'{type_name}_Response', response)), handler=handler)
        for name, type_name, request, response in calls.services(request_schema,
                                                                 response_schema)]


def to_sdk(param):
    """Return the foxglove-sdk Parameter of a WebSocket protocol parameter dict."""
    from foxglove import Parameter, ParameterType

    hint = {'float64': ParameterType.Float64, 'float64_array': ParameterType.Float64Array,
            'byte_array': ParameterType.ByteArray}.get(param.get('type'))
    value = param.get('value')
    if hint == ParameterType.Float64 and value is not None:
        value = float(value)
    return Parameter(param['name'], value=value, type=hint)


def from_sdk(param):
    """Return the WebSocket protocol parameter dict of a foxglove-sdk Parameter."""
    from foxglove import ParameterType

    out = {'name': param.name, 'value': param.get_value()}
    if param.type == ParameterType.Float64:
        out['type'] = 'float64'
    return out


class SdkParameters:
    """The listener's parameter callbacks: the controller's, as BridgeCalls reads and sets
    them; a refusal is told as an error status (the sdk sends it to every client)."""

    def __init__(self, calls, server):
        self.calls, self.server = calls, server

    def get(self, names):
        """Return the controller's parameters ``names`` (all when empty) as sdk Parameters."""
        return [to_sdk(p) for p in self.calls.get(list(names)).result(CALL_TIMEOUT)]

    def set(self, parameters):
        """Ask the controller for the change; return the values it holds after it."""
        from foxglove import StatusLevel

        results = self.calls.set([from_sdk(p) for p in parameters]).result(CALL_TIMEOUT)
        for param, why in results:
            if why is not None:
                self.server().publish_status(f'parameter {param["name"]}: refused: {why}',
                                             StatusLevel.Error)
        return [to_sdk(param) for param, _ in results]
