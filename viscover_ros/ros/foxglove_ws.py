"""The Foxglove bridge's front WebSocket server: both Foxglove subprotocols on one port.

foxglove-sdk 0.30 accepts only its own subprotocol names (foxglove.sdk.v1, foxglove.sdk.v1.1)
and answers a client that offers only foxglove.websocket.v1 (Lichtblick, older Foxglove apps,
the protocol's published name) with HTTP 400. This module listens on the bridge's public port
(foxglove_host:foxglove_port) and looks at the subprotocol each client offers:

- foxglove.sdk.v1 / foxglove.sdk.v1.1: the connection is relayed, frame by frame, to the
  foxglove-sdk server, which then listens on 127.0.0.1 only, on a port the system picks (what
  current Foxglove apps saw before, unchanged);
- foxglove.websocket.v1: served here by the foxglove-websocket package (0.1.x), the same
  channels (topic, cdr, ros2msg schema) and the same messages, the latched topics' last
  messages sent to every new subscriber as the sdk side does, and the capability clientPublish:
  a client may advertise a channel on the topics ``publishable`` allows (a robot's goal_pose)
  and its messages (cdr, or json) are handed to ``on_publish``; the capabilities services
  (called in cdr through ``call``) and parameters (``parameters``' get and set) when given.

A client offering neither is closed (1002, protocol error) with a reason naming both. The
asyncio loop runs in a thread of its own: ``log`` may be called from any thread (the rclpy
callbacks). foxglove-websocket 0.1.x does not tell its listener which client a message came from,
nor let a server send one client the latched messages: this module (and only this one) reaches
into its private methods, checked against the version it was written for.
"""

import asyncio
import contextvars
from importlib.metadata import version
import json
import threading
import warnings

SDK_SUBPROTOCOLS = ('foxglove.sdk.v1', 'foxglove.sdk.v1.1')
WS_SUBPROTOCOL = 'foxglove.websocket.v1'
WS_PACKAGE_VERSIONS = ('0.1.',)  # foxglove-websocket releases whose private methods are used
START_TIMEOUT = 10.0  # [s] for the server to listen
CLIENT_ENCODINGS = ['cdr', 'json']  # what a client may publish in
SERVICE_TIMEOUT = 30.0  # [s] for a service or parameter call's answer
CLOSE_TIMEOUT = 1.0  # [s] for a client to answer the closing handshake

_client = contextvars.ContextVar('foxglove_ws_client')  # the connection a handler serves


def _package():
    """Return foxglove_websocket.server, refused unless its version is one this module knows."""
    found = version('foxglove-websocket')
    if not found.startswith(WS_PACKAGE_VERSIONS):
        raise RuntimeError(f'foxglove-websocket {found}: this bridge was written for '
                           f'{", ".join(v + "x" for v in WS_PACKAGE_VERSIONS)}')
    with warnings.catch_warnings():  # its websockets.server import is the legacy API
        warnings.simplefilter('ignore', DeprecationWarning)
        from foxglove_websocket import server
    return server


class FrontServer:
    """foxglove.websocket.v1 served here, foxglove.sdk.v1 relayed to ``sdk_port``.

    channels: [(topic, schema name, schema text)], each a cdr channel with a ros2msg schema.
    latched(topic) -> [(data bytes, stamp ns)], the messages a new subscriber gets first.
    publishable(topic, schema name) -> an error text, or None when a client may publish it.
    on_publish(topic, encoding, payload bytes) -> None, called from the server's thread.
    services: [(name, type, request schema, response schema)], ros2msg, called in cdr through
    call(name, request cdr bytes) -> a concurrent.futures.Future of the response's cdr bytes.
    parameters: None, or an object with get(names) and set(params), each returning a
    concurrent.futures.Future of [{'name', 'value'}] (set's: [(parameter, refusal or None)]).
    """

    def __init__(self, name, host, port, sdk_port, channels, latched, publishable, on_publish,
                 logger, services=(), call=None, parameters=None):
        self.name, self.host, self.port, self.sdk_port = name, host, port, sdk_port
        self.channel_list = channels
        self.latched, self.publishable, self.on_publish = latched, publishable, on_publish
        self.logger = logger
        self.service_list, self.call, self.parameters = list(services), call, parameters
        self.service_ids = {}  # service id -> name
        self.ids = {}  # topic -> the foxglove-websocket channel id
        self.topics = {}  # channel id -> topic
        self.loop = None
        self.server = None
        self.error = None
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, name='foxglove_ws', daemon=True)

    def start(self):
        """Listen, or raise RuntimeError (the port in use, ...)."""
        self.thread.start()
        if not self.ready.wait(START_TIMEOUT):
            raise RuntimeError('the WebSocket server did not start')
        if self.error is not None:
            raise RuntimeError(self.error)

    def _run(self):
        asyncio.run(self._main())

    async def _main(self):
        server = _package()
        self.loop = asyncio.get_running_loop()
        self.stopped = self.loop.create_future()
        capabilities = ['clientPublish']
        capabilities += ['services'] if self.service_list else []
        capabilities += ['parameters'] if self.parameters is not None else []
        self.server = _server_class()(self, server, self.host, self.port, self.name,
                                      capabilities=capabilities,
                                      supported_encodings=CLIENT_ENCODINGS, logger=self.logger)
        self.server.set_listener(_Listener(self))
        for name, type_name, request, response in self.service_list:
            sid = await self.server.add_service({
                'name': name, 'type': type_name, 'requestSchema': request,
                'responseSchema': response})
            self.service_ids[sid] = name
        for topic, schema_name, schema in self.channel_list:
            cid = await self.server.add_channel({
                'topic': topic, 'encoding': 'cdr', 'schemaName': schema_name,
                'schema': schema, 'schemaEncoding': 'ros2msg'})
            self.ids[topic], self.topics[cid] = cid, topic
        self.server.start()
        try:
            listening = await self.server.wait_opened()
        except OSError as exc:
            self.error = str(exc)
            self.ready.set()
            return
        self.port = listening.sockets[0].getsockname()[1]
        self.ready.set()
        await self.stopped
        self.server.close()
        await self.server.wait_closed()

    def add_channel(self, topic, schema_name, schema):
        """Advertise one more channel (a robot that joined the team) to the clients connected
        now and to come (any thread)."""
        loop = self.loop
        if loop is None or loop.is_closed() or topic in self.ids:
            return

        async def add():
            cid = await self.server.add_channel({
                'topic': topic, 'encoding': 'cdr', 'schemaName': schema_name,
                'schema': schema, 'schemaEncoding': 'ros2msg'})
            self.ids[topic], self.topics[cid] = cid, topic

        try:
            asyncio.run_coroutine_threadsafe(add(), loop)
        except RuntimeError:  # the loop has just stopped
            pass

    def log(self, topic, data, stamp):
        """Send one serialized message of ``topic`` to its subscribers (any thread)."""
        loop = self.loop
        if loop is not None and topic in self.ids and not loop.is_closed():
            try:
                asyncio.run_coroutine_threadsafe(
                    self.server.send_message(self.ids[topic], stamp, data), loop)
            except RuntimeError:  # the loop has just stopped
                pass

    def close(self):
        """Stop the server and join its thread."""
        if self.loop is not None and self.thread.is_alive():
            self.loop.call_soon_threadsafe(
                lambda: self.stopped.done() or self.stopped.set_result(None))
        self.thread.join(timeout=5.0)


def _server_class():
    """Return the subclass of foxglove-websocket's FoxgloveServer this module serves with."""
    base = _package().FoxgloveServer

    class Server(base):
        """foxglove-websocket's server, listening for both subprotocols, one handler each."""

        def __init__(self, front, package, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.front = front
            self.package = package

        async def _run(self):
            with warnings.catch_warnings():
                warnings.simplefilter('ignore', DeprecationWarning)
                from websockets.server import serve
            try:
                server = await serve(self._dispatch, self.host, self.port,
                                     subprotocols=[*SDK_SUBPROTOCOLS, WS_SUBPROTOCOL],
                                     compression=None, close_timeout=CLOSE_TIMEOUT)
            except OSError as exc:
                self._opened.set_exception(exc)
                return
            self._opened.set_result(server)
            try:
                await server.wait_closed()
            except asyncio.CancelledError:
                server.close()
                await server.wait_closed()

        async def _dispatch(self, connection, path=None):
            if connection.subprotocol == WS_SUBPROTOCOL:
                _client.set(connection)
                return await self._handle_connection(connection, connection.path)
            if connection.subprotocol in SDK_SUBPROTOCOLS:
                return await self.front_relay(connection)
            await connection.close(1002, f'offer the subprotocol {SDK_SUBPROTOCOLS[0]} or '
                                   f'{WS_SUBPROTOCOL}')

        async def front_relay(self, connection):
            """Relay a foxglove.sdk client to the foxglove-sdk server, both ways."""
            from websockets.asyncio.client import connect
            from websockets.exceptions import ConnectionClosed

            url = f'ws://127.0.0.1:{self.front.sdk_port}{connection.path}'
            try:
                async with connect(url, subprotocols=[connection.subprotocol],
                                   compression=None, max_size=None) as inner:
                    async def pump(source, sink):
                        try:
                            async for frame in source:
                                await sink.send(frame)
                        except ConnectionClosed:
                            pass
                    tasks = [asyncio.create_task(pump(connection, inner)),
                             asyncio.create_task(pump(inner, connection))]
                    await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
                    for task in tasks:
                        task.cancel()
            except (OSError, ConnectionClosed) as exc:
                self._logger.warning('foxglove.sdk relay: %s', exc)
            await connection.close()

        async def _handle_client_text_message(self, client, message):
            new = []
            if message.get('op') == 'subscribe':
                new = [s['id'] for s in message.get('subscriptions', ())
                       if s.get('id') not in client.subscriptions]
            await super()._handle_client_text_message(client, message)
            for sid in new:  # the protocol has no latching: a new subscriber gets the last ones
                cid = client.subscriptions.get(sid)
                for data, stamp in self.front.latched(self.front.topics.get(cid)):
                    await self._send_message_data(client.connection, subscription=sid,
                                                  timestamp=stamp, payload=data)

    return Server


class _Listener:
    """Client publishing: a channel the bridge allows, its messages handed to on_publish."""

    def __init__(self, front):
        self.front = front
        self.advertised = {}  # (connection, client channel id) -> (topic, encoding)

    def on_subscribe(self, server, channel_id):
        """The first subscriber of a channel (nothing to do: every topic is followed)."""

    def on_unsubscribe(self, server, channel_id):
        """The last subscriber left (nothing to do)."""

    async def on_client_advertise(self, server, channel):
        connection = _client.get(None)
        topic, encoding = channel.get('topic'), channel.get('encoding')
        problem = self.front.publishable(topic, channel.get('schemaName'))
        if problem is None and encoding not in CLIENT_ENCODINGS:
            problem = f'encoding {encoding!r}: publish in {" or ".join(CLIENT_ENCODINGS)}'
        if problem is not None:
            await self.tell(server, f'{topic}: cannot publish: {problem}')
            return
        self.advertised[(connection, channel['id'])] = (topic, encoding)

    async def on_client_unadvertise(self, server, channel_id):
        self.advertised.pop((_client.get(None), channel_id), None)

    async def on_client_message(self, server, channel_id, payload):
        found = self.advertised.get((_client.get(None), channel_id))
        if found is None:
            return
        topic, encoding = found
        try:
            self.front.on_publish(topic, encoding, bytes(payload))
        except (ValueError, TypeError, KeyError) as exc:
            await self.tell(server, f'{topic}: not published: {exc}')

    async def on_service_request(self, server, service_id, call_id, encoding, payload):
        """Call the service (cdr only: the app encodes the request with requestSchema); the
        answer's bytes go back in the same encoding. A failure is told as a status (the
        package answers nothing then)."""
        name = self.front.service_ids[service_id]
        if encoding != 'cdr':
            raise ValueError(f'{name}: call it in cdr (not {encoding!r})')
        try:
            return await asyncio.wait_for(asyncio.wrap_future(
                self.front.call(name, bytes(payload))), SERVICE_TIMEOUT)
        except TimeoutError:
            raise TimeoutError(f'{name}: no answer within {SERVICE_TIMEOUT:g} s') from None

    async def on_get_parameters(self, server, param_names, request_id):
        """The controller's parameters (all of them for an empty list)."""
        return await asyncio.wait_for(asyncio.wrap_future(
            self.front.parameters.get(list(param_names))), SERVICE_TIMEOUT)

    async def on_set_parameters(self, server, params, request_id):
        """Ask the controller to change them; a refusal is told to this client, and the
        values it keeps are returned (to every subscriber of them too)."""
        results = await asyncio.wait_for(asyncio.wrap_future(
            self.front.parameters.set(list(params))), SERVICE_TIMEOUT)
        for param, why in results:
            if why is not None:
                await self.tell(server, f'parameter {param["name"]}: refused: {why}')
        return [param for param, _ in results]

    async def on_parameters_subscribe(self, server, param_names, subscribe):
        """Subscriptions are kept by the package; values are sent on changes made here."""

    @staticmethod
    async def tell(server, text):
        """Send an error status to the client being served only (send_status tells all)."""
        connection = _client.get(None)
        if connection is not None:
            await server._send_status(connection, server.package.StatusLevel.ERROR, text)


def pose_stamped_from_json(doc, cls):
    """Return a geometry_msgs/PoseStamped (class ``cls``) from the JSON a Foxglove client
    publishes ({header: {stamp: {sec, nsec|nanosec}, frame_id}, pose: {position, orientation}}),
    or raise ValueError."""
    if isinstance(doc, (bytes, str)):
        doc = json.loads(doc)
    if not isinstance(doc, dict):
        raise ValueError('a PoseStamped is a JSON object')
    msg = cls()
    header = doc.get('header') or {}
    stamp = header.get('stamp') or {}
    msg.header.frame_id = str(header.get('frame_id', ''))
    msg.header.stamp.sec = int(stamp.get('sec', 0))
    msg.header.stamp.nanosec = int(stamp.get('nanosec', stamp.get('nsec', 0)))
    pose = doc.get('pose') or {}
    for name in ('x', 'y', 'z'):
        setattr(msg.pose.position, name, float((pose.get('position') or {}).get(name, 0.0)))
    q = pose.get('orientation') or {'w': 1.0}
    for name in ('x', 'y', 'z', 'w'):
        setattr(msg.pose.orientation, name, float(q.get(name, 0.0)))
    return msg
