"""viscover launch --foxglove: the live Foxglove WebSocket server, tested with clients that
speak the Foxglove protocol (v1: serverInfo, advertise, subscribe, binary message data), one
under each subprotocol name the bridge serves on its one port (foxglove.sdk.v1, foxglove-sdk's,
and foxglove.websocket.v1, the protocol's published name, which Lichtblick offers), the second
one also publishing a robot's goal (clientPublish), and the Foxglove layouts it ships (a
decentralised team's bridge serves what its layout names). The same recorded run is then shown
by viscover view, its trajectories read from the bag, in headless Chromium.
"""

import json
import socket
import struct
import subprocess
import sys
import time

import psutil
import pytest

from helpers import REPO, run_cli
from ros_helpers import domain_id, PIAZZA, requires_ros, wait_for

SUBPROTOCOL = 'foxglove.sdk.v1'
WS_SUBPROTOCOL = 'foxglove.websocket.v1'
MESSAGE_DATA = 0x01  # opcode of a binary message from the server
CLIENT_MESSAGE_DATA = 0x01  # opcode of a binary message from a client (clientPublish)
SERVICE_CALL = 0x02  # opcode of a client's service call request (and of the server's response)
SERVICE_RESPONSE = 0x03
WANTED = ('/map', '/scene/points', '/coverage/stats', '/coverage/voxels', '/observations',
          '/robot_0/ground_truth', '/robot_1/nav_status', '/tf', '/tf_static',
          '/coverage/markers')


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class FoxgloveClient:
    """A minimal Foxglove WebSocket protocol client (text ops as JSON, binary message data)."""

    def __init__(self, port, timeout=60.0, subprotocol=SUBPROTOCOL):
        import websocket

        self.ws = None

        def connected():  # the server listens once the bridge is up
            try:
                self.ws = websocket.create_connection(f'ws://127.0.0.1:{port}',
                                                      subprotocols=[subprotocol], timeout=30)
            except (OSError, websocket.WebSocketException):
                return False
            return True

        assert wait_for(connected, timeout, 0.2), f'no Foxglove server on port {port}'
        assert self.ws.getsubprotocol() == subprotocol
        self.info = json.loads(self.ws.recv())
        self.channels = {}
        self.subscriptions = {}
        self.statuses = []
        self.services = {}

    def advertised(self, topics, timeout=60.0):
        """Read advertise messages until every topic is advertised; return {topic: channel}."""
        deadline = time.monotonic() + timeout
        while not set(topics) <= set(self.channels) and time.monotonic() < deadline:
            msg = self.ws.recv()
            if isinstance(msg, str):
                doc = json.loads(msg)
                if doc['op'] == 'advertise':
                    self.channels.update({c['topic']: c for c in doc['channels']})
                self.text(doc)
        return self.channels

    def until(self, found, timeout=30.0):
        """Return the first message (text ones as JSON) for which found(msg) holds, or None;
        the status messages seen meanwhile are kept."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.ws.recv()
            if isinstance(msg, str):
                msg = json.loads(msg)
                self.text(msg)
            if found(msg):
                return msg
        return None

    def call(self, name, payload, call_id=1, timeout=30.0):
        """Call a service in cdr; return the response's payload bytes, or None."""
        service = self.services[name]
        self.ws.send_binary(struct.pack('<BIII', SERVICE_CALL, service['id'], call_id, 3)
                            + b'cdr' + bytes(payload))
        msg = self.until(lambda m: isinstance(m, bytes) and m[0] == SERVICE_RESPONSE
                         and struct.unpack_from('<BIII', m)[2] == call_id, timeout)
        return None if msg is None else msg[13 + struct.unpack_from('<BIII', msg)[3]:]

    def publish(self, channel_id, topic, schema_name, payload, encoding='json'):
        """Advertise a client channel (once) and publish one message on it."""
        self.ws.send(json.dumps({'op': 'advertise', 'channels': [{
            'id': channel_id, 'topic': topic, 'encoding': encoding,
            'schemaName': schema_name}]}))
        self.ws.send_binary(struct.pack('<BI', CLIENT_MESSAGE_DATA, channel_id) + payload)

    def subscribe(self, topics):
        subs = []
        for topic in topics:
            sid = len(self.subscriptions) + 1
            self.subscriptions[sid] = self.channels[topic]
            subs.append({'id': sid, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def messages(self, want, timeout=90.0):
        """Return {topic: [payload bytes]} once every topic of ``want`` has delivered one
        (``want`` a dict: {topic: how many})."""
        want = want if isinstance(want, dict) else dict.fromkeys(want, 1)
        got = {}
        deadline = time.monotonic() + timeout
        while any(len(got.get(t, ())) < n for t, n in want.items()) \
                and time.monotonic() < deadline:
            msg = self.ws.recv()
            if isinstance(msg, bytes) and msg[0] == MESSAGE_DATA:
                _, sid, _stamp = struct.unpack_from('<BIQ', msg)
                got.setdefault(self.subscriptions[sid]['topic'], []).append(msg[13:])
            elif isinstance(msg, str):
                self.text(json.loads(msg))
        return got

    def text(self, doc):
        """Keep what a text message says besides advertise: statuses, services."""
        if doc['op'] == 'status':
            self.statuses.append(doc)
        elif doc['op'] == 'advertiseServices':
            self.services.update({v['name']: v for v in doc['services']})

    def first(self, topic, condition, timeout=60.0):
        """Return the first payload of ``topic`` for which condition(payload) holds, or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for payload in self.messages({topic: 1}, timeout=deadline - time.monotonic()).get(
                    topic, ()):
                if condition(payload):
                    return payload
        return None

    def close(self):
        self.ws.close()


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """A 2-robot launch with --foxglove and --record; a client connects while it runs.

    Yields (run folder, port, completed stdout, return code, what the clients saw).
    """
    run = tmp_path_factory.mktemp('foxglove') / 'run'
    port = free_port()
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--robots', '2', '--seed', '1', '--rate', '25', '--domain-id', str(domain_id()),
            '--set', 'max_travel=40.0', '--record', str(run), '--foxglove', str(port),
            '--duration', '150']
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen = {}
    try:
        first = FoxgloveClient(port)
        seen['info'] = first.info
        seen['channels'] = dict(first.advertised(WANTED))
        first.subscribe(WANTED)
        seen['messages'] = first.messages(WANTED)
        from viscover_ros.runs.typestore import typestore
        seen['sdk_goal'] = publish_goal(first, 1, typestore(),
                                        seen['messages']['/robot_1/nav_status'][-1])
        # alpha 16, near the default 15: the run it changes goes on as long (alpha 123 made the
        # robots spend their batteries before the websocket client asked for a goal)
        seen['sdk'] = calls_and_parameters(first, 0, typestore(), 16.0)
        seen['ws'] = ws_protocol_client(port)
        # a second app connecting later still gets the map, published once long before, and
        # the camera mount of each robot (/tf_static: one latched message per publisher)
        second = FoxgloveClient(port)
        second.advertised(['/map', '/tf_static'])
        second.subscribe(['/map', '/tf_static'])
        seen['late'] = second.messages({'/map': 1, '/tf_static': 2}, timeout=30)
        first.close()
        second.close()
    finally:
        out = _finish(proc, run, 240)
    return run, port, out, proc.returncode, seen


def publish_goal(client, robot, store, status):
    """Publish, in json, a goal for ``robot`` at its own pose (from its nav_status ``status``,
    cdr: reachable); return (the goal {x, y}, the robot's first nav_status with that goal, or
    None)."""
    topic = f'/robot_{robot}/nav_status'
    status = store.deserialize_cdr(status, 'viscover_interfaces/msg/NavStatus')
    goal = {'x': round(status.pose.position.x, 3), 'y': round(status.pose.position.y, 3)}
    doc = {'header': {'stamp': {'sec': 0, 'nsec': 0}, 'frame_id': 'map'},
           'pose': {'position': {**goal, 'z': 0.0},
                    'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}}
    client.publish(1, f'/robot_{robot}/goal_pose', 'geometry_msgs/msg/PoseStamped',
                   json.dumps(doc).encode())

    def ours(payload):
        g = store.deserialize_cdr(payload, 'viscover_interfaces/msg/NavStatus').goal.pose
        return abs(g.position.x - goal['x']) < 1e-9 and abs(g.position.y - goal['y']) < 1e-9

    found = client.first(topic, ours, timeout=30)
    return goal, None if found is None else store.deserialize_cdr(
        found, 'viscover_interfaces/msg/NavStatus')


def calls_and_parameters(client, robot, store, alpha):
    """Call robot ``robot``'s next_goal from its own pose (the bridge fills it in: no frame
    given), signed by the bridge with that robot's key; read the controller's alpha and
    strategy and ask for ``alpha``. Return what came back."""
    from viscover_ros.runs.typestore import service_schemas

    seen = {'services': dict(client.services)}
    request_type = 'viscover_interfaces/msg/NextGoal_Request'
    service_schemas(store, 'NextGoal')
    request = store.types[request_type](**{
        name: _zero(store, kind) for name, kind in store.get_msgdef(request_type).fields})
    request.robot_id = 7  # the service is the robot's own: the bridge names the robot
    answer = client.call(f'/robot_{robot}/next_goal',
                         store.serialize_cdr(request, request_type))
    seen['answer'] = None if answer is None else store.deserialize_cdr(
        answer, 'viscover_interfaces/msg/NextGoal_Response')
    client.ws.send(json.dumps({'op': 'getParameters', 'parameterNames': ['alpha', 'strategy'],
                               'id': 'get'}))
    seen['params'] = client.until(lambda m: isinstance(m, dict) and m.get('id') == 'get')
    client.ws.send(json.dumps({'op': 'setParameters', 'id': 'set', 'parameters': [
        {'name': 'alpha', 'value': alpha, 'type': 'float64'}]}))
    seen['set'] = client.until(lambda m: isinstance(m, dict) and m.get('id') == 'set')
    seen['refusal'] = [s['message'] for s in client.statuses if 'refused' in s['message']]
    if not seen['refusal']:  # the status may come after the answer
        msg = client.until(lambda m: isinstance(m, dict) and m.get('op') == 'status', 5)
        seen['refusal'] = [msg['message']] if msg else []
    return seen


def ws_protocol_client(port):
    """A client offering only foxglove.websocket.v1 on the same port: what it is told and
    receives, and what becomes of the goal it publishes for robot_0 (its own pose, so that it
    is reachable), in json, and of a goal on a topic it may not publish; the answer of robot
    1's next_goal it calls; the controller's parameters it reads, and its change of alpha."""
    from viscover_ros.runs.typestore import typestore

    store = typestore()
    seen = {}
    client = FoxgloveClient(port, subprotocol=WS_SUBPROTOCOL)
    seen['info'] = client.info
    topics = ['/map', '/tf_static', '/coverage/stats', '/robot_0/nav_status']
    seen['channels'] = dict(client.advertised(topics))
    client.subscribe(topics)
    seen['messages'] = client.messages({'/map': 1, '/tf_static': 2, '/coverage/stats': 2,
                                        '/robot_0/nav_status': 1})
    seen['goal'], seen['taken'] = publish_goal(client, 0, store,
                                               seen['messages']['/robot_0/nav_status'][-1])
    client.publish(2, '/coverage/stats', 'geometry_msgs/msg/PoseStamped', b'{}')
    seen.update(calls_and_parameters(client, 1, store, -5.0))
    seen['statuses'] = client.statuses
    client.close()
    return seen


def _zero(store, kind):
    """Return the zero value of a rosbags field kind (a nested message built the same way)."""
    node, what = kind
    if node == 1:  # a base type
        return '' if what[0] == 'string' else (False if what[0] == 'bool' else 0)
    if node == 2:
        return store.types[what](**{n: _zero(store, k) for n, k in
                                    store.get_msgdef(what).fields})
    import numpy
    length = what[1] if node == 3 else 0  # a fixed array (the signature's mac), a sequence
    return numpy.zeros(length, dtype=numpy.uint8)


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
def test_channels_are_advertised_with_ros2msg_schemas(live):
    from viscover_ros.ros.topics import recorded_topics
    from viscover_ros.runs.typestore import typestore

    run, port, out, rc, seen = live
    assert rc == 0, out[-3000:]
    assert f'Foxglove: connect the app to ws://localhost:{port} (layout: ' \
        'config/foxglove-layout.json)' in out
    assert seen['info']['op'] == 'serverInfo' and seen['info']['name'] == 'viscover'
    store = typestore()
    channels = seen['channels']
    for topic, type_name in recorded_topics(2):
        if topic not in WANTED:
            continue
        c = channels[topic]
        assert c['encoding'] == 'cdr' and c['schemaEncoding'] == 'ros2msg'
        assert c['schemaName'] == type_name
        assert c['schema'] == store.generate_msgdef(type_name, ros_version=2)[0]
    assert 'MSG: viscover_interfaces/RobotStats' in channels['/coverage/stats']['schema']


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
def test_a_subscription_delivers_messages_that_decode(live, piazza):
    from viscover_ros.runs.typestore import typestore

    run, _, out, rc, seen = live
    store = typestore()
    got = seen['messages']
    assert set(WANTED) <= set(got), f'no message on {set(WANTED) - set(got)}'

    def decode(topic, k=0):
        return store.deserialize_cdr(got[topic][k], seen['channels'][topic]['schemaName'])

    grid = decode('/map')
    assert (grid.info.width, grid.info.height) == piazza.occupancy.cells.shape
    assert grid.header.frame_id == 'map'
    assert decode('/scene/points').width == len(piazza.points)
    stats = [decode('/coverage/stats', k) for k in range(len(got['/coverage/stats']))]
    assert [s.strategy for s in stats][-1] == 'coordinated' and len(stats[-1].robots) == 2
    assert [s.voxels_observed for s in stats] == sorted(s.voxels_observed for s in stats)
    odom = decode('/robot_0/ground_truth')
    assert odom.header.frame_id == 'map' and abs(odom.pose.pose.orientation.w) <= 1.0
    assert decode('/observations').robot_id in (0, 1)
    assert decode('/robot_1/nav_status').goal_seq >= 0
    late = seen['late']['/map']
    assert store.deserialize_cdr(late[0], 'nav_msgs/msg/OccupancyGrid').info.width == \
        grid.info.width
    # TF and the markers are served too (launcher.recorded_topics): every robot's frames
    frames = {t.child_frame_id for k in range(len(got['/tf']))
              for t in decode('/tf', k).transforms}
    assert {'robot_0/base_link', 'robot_1/base_link'} <= frames, frames
    mounts = {t.child_frame_id for m in seen['late']['/tf_static']
              for t in store.deserialize_cdr(m, 'tf2_msgs/msg/TFMessage').transforms}
    assert {'robot_0/camera_link', 'robot_1/camera_link'} <= mounts, mounts
    markers = decode('/coverage/markers').markers
    assert markers and markers[0].action == 3, 'the markers start with DELETEALL (3)'
    # the run itself was not disturbed: the metrics are the replay of its views, as always
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['observations'] >= 4 and (run / 'logs' / 'foxglove_bridge.log').exists()
    # and the status line was shown while it ran (stdout is a pipe: plain lines)
    assert 'battery spent' in out and 'voxels observed' in out and '\r' not in out


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
def test_a_foxglove_websocket_v1_client_is_served_the_same_channels(live):
    """Lichtblick's subprotocol on the same port: the same channels, schemas and messages,
    the latched ones (the map, each robot's camera mount) sent to it on subscribing."""
    from viscover_ros.runs.typestore import typestore

    _, _, out, rc, seen = live
    ws = seen['ws']
    assert rc == 0, out[-3000:]
    assert ws['info']['op'] == 'serverInfo' and ws['info']['name'] == 'viscover'
    assert 'clientPublish' in ws['info']['capabilities']
    assert set(ws['info']['supportedEncodings']) == {'cdr', 'json'}
    for topic, c in ws['channels'].items():
        sdk = seen['channels'][topic]
        assert {k: c[k] for k in ('topic', 'encoding', 'schemaName', 'schema')} == \
            {k: sdk[k] for k in ('topic', 'encoding', 'schemaName', 'schema')}
        assert c['schemaEncoding'] == 'ros2msg'
    store = typestore()
    grid = store.deserialize_cdr(ws['messages']['/map'][0], 'nav_msgs/msg/OccupancyGrid')
    assert grid.header.frame_id == 'map' and grid.info.width > 0
    stats = [store.deserialize_cdr(m, 'viscover_interfaces/msg/CoverageStats')
             for m in ws['messages']['/coverage/stats']]
    assert len(stats[-1].robots) == 2
    mounts = {t.child_frame_id for m in ws['messages']['/tf_static']
              for t in store.deserialize_cdr(m, 'tf2_msgs/msg/TFMessage').transforms}
    assert {'robot_0/camera_link', 'robot_1/camera_link'} <= mounts, mounts


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
def test_a_client_publishes_a_goal_pose_that_the_robot_takes(live):
    """clientPublish: the goal a client of either subprotocol publishes in json on
    /robot_<i>/goal_pose reaches diffdrive_sim (its nav_status carries that goal); a topic other
    than a robot's goal_pose is refused with a status message naming what may be published."""
    run, _, out, rc, seen = live
    ws = seen['ws']
    taken = ws['taken']
    assert taken is not None, f'robot_0 never showed the goal {ws["goal"]}: {ws["statuses"]}'
    assert taken.goal.header.frame_id == 'map'
    # and through foxglove.sdk.v1 too (the sdk server's own clientPublish), for robot 1
    assert 'clientPublish' in seen['info']['capabilities']
    goal, taken = seen['sdk_goal']
    assert taken is not None, f'robot_1 never showed the goal {goal}'
    assert any('/coverage/stats: cannot publish' in s['message'] and '/robot_0/goal_pose'
               in s['message'] for s in ws['statuses']), ws['statuses']
    log = (run / 'logs' / 'foxglove_bridge.log').read_text()
    assert '/robot_0/goal_pose: a goal from a Foxglove client (json)' in log
    assert '/robot_1/goal_pose: a goal from a Foxglove client (json)' in log


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('subprotocol', [WS_SUBPROTOCOL, SUBPROTOCOL])
def test_a_client_calls_next_goal_for_a_robot_signed_by_the_bridge(live, subprotocol):
    """services: one /robot_<i>/next_goal per robot, with the NextGoal schemas; the call
    (robot 1's under foxglove.websocket.v1, robot 0's under foxglove.sdk.v1) is answered by the
    controller, its answer signed for the bridge's signed request (else the bridge would have
    dropped it), from the robot's own pose."""
    seen = live[4]
    info, got = (seen['ws']['info'], seen['ws']) if subprotocol == WS_SUBPROTOCOL else \
        (seen['info'], seen['sdk'])
    assert 'services' in info['capabilities']
    assert set(got['services']) == {'/robot_0/next_goal', '/robot_1/next_goal'}
    service = got['services']['/robot_1/next_goal']
    assert service['type'] == 'viscover_interfaces/srv/NextGoal'
    request = service.get('requestSchema') or service['request']['schema']
    response = service.get('responseSchema') or service['response']['schema']
    assert request.startswith('uint32 robot_id\n')
    assert 'MSG: viscover_interfaces/Signature' in response
    answer = got['answer']
    assert answer is not None, 'no answer'
    assert answer.success, answer.message
    assert answer.goal.header.frame_id == 'map' and answer.candidates > 0
    assert any(answer.signature.mac), 'the controller signed its answer'


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('subprotocol', [WS_SUBPROTOCOL, SUBPROTOCOL])
def test_the_controller_parameters_are_read_and_changed_signed_by_the_bridge(live, subprotocol):
    """parameters: the controller's live values (alpha a float64); with signing on (the
    default) the bridge asks the controller's set_parameters_signed, signed with the team key:
    the sdk client's alpha 16 is taken, the websocket client's -5 (below the schema's range,
    asked after it) refused by the controller with its reason, 16 kept."""
    from viscover_ros.core import params as P

    seen = live[4]
    info, got = (seen['ws']['info'], seen['ws']) if subprotocol == WS_SUBPROTOCOL else \
        (seen['info'], seen['sdk'])
    assert 'parameters' in info['capabilities']
    values = {p['name']: p for p in got['params']['parameters']}
    assert values['alpha']['type'] == 'float64'
    assert values['strategy']['value'] == 'coordinated'
    kept = {p['name']: p['value'] for p in got['set']['parameters']}
    assert kept == {'alpha': 16.0}
    if subprotocol == SUBPROTOCOL:
        assert values['alpha']['value'] == P.BY_NAME['alpha'].default != 16.0
        assert not got['refusal'], got['refusal']
    else:
        assert values['alpha']['value'] == 16.0, 'read after the sdk client changed it'
        assert any('parameter alpha: refused: ' in m and 'signing is on' not in m
                   for m in got['refusal']), got['refusal']


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
def test_viscover_view_of_the_ros_run_draws_the_bag_trajectories(live, tmp_path):
    from browser_helpers import chromium_or_skip
    from viscover_ros.view.chromium import Browser

    run, _, out, rc, _ = live
    assert rc == 0
    page = tmp_path / 'ros.html'
    code, stdout, err = run_cli(['view', run, '--out', page])
    assert code == 0, err
    assert "trajectories from the bag's /robot_<i>/ground_truth" in stdout
    assert 'note:' not in stdout  # the replay gives back metrics.json
    with Browser(chromium_or_skip()) as browser:
        browser.open(page)
        assert browser.evaluate('window.viscover.error || null') is None
        assert browser.errors() == []
        assert 'ROS 2 graph' in browser.evaluate('document.querySelector("header").textContent')
        vertices = browser.evaluate('window.viscover.views[0].paths.map(p => p.step.length)')
        assert len(vertices) == 2 and min(vertices) > 5  # dense ground truth, not the views


def _panels(mosaic):
    """Return the panel ids a layout's mosaic tree places."""
    if isinstance(mosaic, str):
        return {mosaic}
    return _panels(mosaic['first']) | _panels(mosaic['second'])


def _field_exists(store, types, path):
    """Assert that the message path ``path`` (/topic.field.field) names a topic of ``types``
    and fields of its message definitions (a sequence of messages: its element's)."""
    topic, _, fields = path.partition('.')
    assert topic in types, f'{path}: no topic {topic} in the graph'
    msgtype = types[topic]
    for name in fields.split('.'):
        assert msgtype is not None, f'{path}: {name} of a field that is not a message'
        defs = {f[0]: f[1] for f in store.get_msgdef(msgtype).fields}
        assert name in defs, f'{path}: {msgtype} has no field {name}'
        kind = defs[name]
        # nested messages: (NODETYPE, name) or a sequence of them
        msgtype = kind[1] if kind[0] == 2 else (kind[1][0][1] if kind[0] == 4 else None)


@requires_ros
@pytest.mark.parametrize('decentralised', [False, True], ids=['central', 'decentralised'])
def test_the_layout_names_only_topics_and_fields_the_graph_has(decentralised):
    """config/foxglove-layout.json is the module's output and names the central graph's
    topics and fields; config/foxglove-layout-decentralised.json the decentralised graph's
    (recorded_topics(n, True): what its bridge serves), none of the central controller's."""
    from viscover_ros.launch import foxglove_layout as L
    from viscover_ros.ros.topics import recorded_topics, SHARED_TOPICS
    from viscover_ros.runs.typestore import typestore

    name = L.FILES[decentralised]
    text = (REPO / name).read_text()
    flag = ' --decentralised' if decentralised else ''
    assert text == L.render(decentralised=decentralised), \
        f'regenerate: python -m viscover_ros.launch.foxglove_layout{flag} > {name}'
    doc = json.loads(text)
    types = dict(recorded_topics(L.LAYOUT_ROBOTS, decentralised))
    store = typestore()
    config = doc['configById']
    kinds = {k.split('!')[0] for k in config}
    assert _panels(doc['layout']) == set(config), 'every panel is placed, and only those'
    topics = config['3D!viscover']['topics']
    for topic in topics:
        assert topic in types, topic
    paths = [p['value'] for k, c in config.items() if 'paths' in c for p in c['paths']]
    for path in paths:
        _field_exists(store, types, path)
    named = set(topics) | {p.partition('.')[0] for p in paths}
    if not decentralised:
        assert {'3D', 'Plot', 'Table', 'StateTransitions'} <= kinds
        _field_exists(store, types, config['Table!robots']['topicPath'])
        assert '/coverage/stats.voxels_observed' in paths
        assert '/coverage/stats.mean_coverage' in paths
        return
    assert {'3D', 'Plot', 'DiagnosticStatusPanel', 'StateTransitions'} <= kinds
    # no central controller: none of its topics (they are served, but nothing publishes them)
    central = {t for t, _ in SHARED_TOPICS} - {'/tf', '/tf_static', '/observations'}
    assert not named & central, named & central
    # each robot's own voxels, toggled per robot: robot 0's shown, the others' hidden
    for r in range(L.LAYOUT_ROBOTS):
        voxels = topics[f'/robot_{r}/coverage/voxels']
        assert voxels['visible'] == (r == 0) and voxels['colorField'] == 'rgb'
        assert topics[f'/robot_{r}/ground_truth']['color'] == L.ROBOT_COLOURS[r]
        assert topics[f'/robot_{r}/plan']['visible']
    # one series per robot, in its colour, from its own stats
    for panel, field in (('Plot!voxels', 'voxels_observed'), ('Plot!coverage', 'mean_coverage')):
        series = config[panel]['paths']
        assert [p['value'] for p in series] == [f'/robot_{r}/coverage/stats.{field}'
                                                for r in range(L.LAYOUT_ROBOTS)]
        assert [p['color'] for p in series] == list(L.ROBOT_COLOURS[:L.LAYOUT_ROBOTS])
    # the radio's status, as radio_sim names it
    radio = config['DiagnosticStatusPanel!radio']
    assert types[radio['topicToRender']] == 'diagnostic_msgs/msg/DiagnosticArray'
    assert radio['selectedName'] == radio['selectedHardwareId'] == radio_status()
    peers = [p['value'] for p in config['StateTransitions!peers']['paths']]
    assert peers == [f'/robot_{r}/peers/out.kind' for r in range(L.PEER_PANEL_ROBOTS)]


def radio_status():
    """Return the name of the one DiagnosticStatus radio_sim publishes (its diagnostics
    callback on a stand-in node), checking that it has the values the docs name."""
    from types import SimpleNamespace

    from rclpy.clock import Clock

    from viscover_ros.ros.nodes.radio_sim import RadioSimNode

    sent = []
    node = SimpleNamespace(where={0: (0.0, 0.0)}, ins={0: None, 1: None}, delivered=3,
                           dropped=1, queue=[()], radio=SimpleNamespace(lost=2),
                           get_clock=Clock, diagnostics=SimpleNamespace(publish=sent.append))
    RadioSimNode.diagnostics_callback(node)
    (status,) = sent[0].status
    assert status.name == status.hardware_id and status.message == '1 of 2 robots located'
    assert {v.key: v.value for v in status.values} == {
        'located': '1', 'delivered': '3', 'lost': '2', 'dropped': '1', 'queued': '1'}
    return status.name


@requires_ros
@pytest.mark.ros
@pytest.mark.slow
def test_a_decentralised_bridge_serves_what_its_layout_names(tmp_path):
    """A 2-robot decentralised launch with --foxglove: the launcher names the decentralised
    layout, and its bridge advertises every topic that layout names for robots 0 and 1 (each
    robot's voxels, markers, stats and peer messages, radio_sim's /diagnostics) with the
    graph's type; the radio's status arrives under the name the layout's panel selects."""
    from viscover_ros.launch import foxglove_layout as L
    from viscover_ros.ros.topics import recorded_topics, ROBOT_TOPIC
    from viscover_ros.runs.typestore import typestore

    run, port = tmp_path / 'run', free_port()
    argv = [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
            '--robots', '2', '--seed', '1', '--rate', '25', '--domain-id', str(domain_id()),
            '--decentralised', '--set', 'max_travel=10.0', '--out', str(run),
            '--foxglove', str(port), '--duration', '20']
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        client = FoxgloveClient(port)
        config = L.layout(decentralised=True)['configById']
        named = set(config['3D!viscover']['topics']) | {config['DiagnosticStatusPanel!radio'][
            'topicToRender']} | {p['value'].partition('.')[0] for c in config.values()
                                 for p in c.get('paths', ())}
        wanted = sorted(t for t in named if (m := ROBOT_TOPIC.fullmatch(t)) is None
                        or int(m.group(1)) < 2)  # the shared topics and robot 0's and 1's
        channels = client.advertised(wanted)
        client.subscribe(['/diagnostics'])
        got = client.messages(['/diagnostics'], timeout=30)
        client.close()
    finally:
        out = _finish(proc, run, 120)
    assert proc.returncode == 0, out[-3000:]
    assert L.connect_line(port, decentralised=True) in out
    types = dict(recorded_topics(2, decentralised=True))
    assert set(wanted) <= set(channels), sorted(set(wanted) - set(channels))
    for topic in wanted:
        assert channels[topic]['schemaName'] == types[topic], topic
    status = typestore().deserialize_cdr(got['/diagnostics'][0],
                                         'diagnostic_msgs/msg/DiagnosticArray').status
    assert [s.name for s in status] == [config['DiagnosticStatusPanel!radio']['selectedName']]


def test_the_launcher_names_the_layout_of_the_team_it_runs():
    from viscover_ros.launch import foxglove_layout as L

    assert L.connect_line(8765) == ('Foxglove: connect the app to ws://localhost:8765 '
                                    '(layout: config/foxglove-layout.json)')
    assert L.connect_line(9000, decentralised=True).endswith(
        '(layout: config/foxglove-layout-decentralised.json)')
    for decentralised in (False, True):
        assert (REPO / L.FILES[decentralised]).is_file()


@requires_ros
def test_a_port_in_use_is_refused_before_anything_starts(tmp_path):
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        port = busy.getsockname()[1]
        run = tmp_path / 'run'
        rc, _, err = run_cli(['launch', '--scene', PIAZZA, '--out', run, '--foxglove', port,
                              '--domain-id', domain_id()])
    assert rc == 2 and f'--foxglove {port}: cannot listen on 127.0.0.1:{port}' in err
    assert 'Traceback' not in err and not run.exists()
    # a port outside 1..65535 is refused by the parameter schema, naming it
    rc, _, err = run_cli(['launch', '--scene', PIAZZA, '--out', run, '--foxglove', '70000'])
    assert rc == 2 and 'foxglove_port' in err and not run.exists()


@requires_ros
def test_the_printed_graph_has_the_bridge_and_its_port(tmp_path):
    """launch --print-ros2-run with --foxglove: the bridge is one more `ros2 run` line, after
    the camera (stopped with the recorder, last), and its port is in the params file."""
    import shlex


    run = tmp_path / 'run'
    port = free_port()
    rc, out, err = run_cli(['launch', '--scene', PIAZZA, '--robots', '2', '--record', run,
                            '--foxglove', port, '--print-ros2-run'])
    assert rc == 0, err
    lines = [ln for ln in out.splitlines() if ln.startswith('ros2 run ')]
    assert [shlex.split(ln)[3] for ln in lines] == [
        'recorder', 'coverage_controller', 'camera_sim', 'foxglove_bridge', 'diffdrive_sim',
        'diffdrive_sim', 'lifecycle_manager', 'explorer', 'explorer']
    printed = out.splitlines()  # the params file is printed as a here-document
    params = printed[printed.index('EOF_VISCOVER_PARAMS') - 1::-1]
    assert f'    foxglove_port: {port}' in '\n'.join(params)
    assert not run.exists(), 'nothing was started, nothing written'


@requires_ros
@pytest.mark.ros
def test_a_robot_that_joins_later_is_advertised_within_a_second(tmp_path):
    """A bridge for a team of 1 serves the topics of a robot that appears later (robot 4, not
    in its count): the channel is advertised to a client already connected within about a
    second of the publisher (DISCOVERY_PERIOD 0.1 s plus discovery), and its messages flow."""
    import threading

    from nav_msgs.msg import Odometry

    from ros_helpers import Processes, ros_context

    domain, port = domain_id(), free_port()
    procs = Processes(domain, tmp_path)
    try:
        bridge = procs.start('viscover_ros.ros.nodes.foxglove_bridge', '-p', 'robots:=1',
                             '-p', f'foxglove_port:={port}')
        client = FoxgloveClient(port)
        client.advertised(['/robot_0/odom'])
        assert '/robot_4/odom' not in client.channels
        with ros_context(domain) as (_, node, ex):
            pub = node.create_publisher(Odometry, '/robot_4/odom', 10)
            appeared = time.monotonic()
            done = threading.Event()

            def publish():
                while not done.wait(0.05):
                    msg = Odometry()
                    msg.header.frame_id = 'odom'
                    msg.pose.pose.position.x = 4.5
                    pub.publish(msg)

            worker = threading.Thread(target=publish, daemon=True)
            worker.start()
            try:
                channel = client.advertised(['/robot_4/odom'], timeout=10)['/robot_4/odom']
                delay = time.monotonic() - appeared
                assert channel['schemaName'] == 'nav_msgs/msg/Odometry'
                assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
                # a second on a quiet machine; the bound allows for two loaded cores
                assert delay < 2.0, f'advertised {delay:.2f} s after the publisher appeared'
                client.subscribe(['/robot_4/odom'])
                got = client.messages(['/robot_4/odom'], timeout=10)
            finally:
                done.set()
                worker.join()
        client.close()
        assert got.get('/robot_4/odom'), 'no message of the joined robot forwarded'
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(got['/robot_4/odom'][0], Odometry)
        assert msg.header.frame_id == 'odom' and msg.pose.pose.position.x == 4.5
        print(f'advertised {delay:.3f} s after the publisher appeared')
        assert bridge.poll() is None
    finally:
        procs.close()


def _finish(proc, run, timeout):
    """Return the launcher's output once it has ended (killed after ``timeout`` s); assert that
    no process of the run folder ``run`` is left behind."""
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    leftovers = [p for p in psutil.process_iter(['cmdline'])
                 if str(run) in ' '.join(p.info['cmdline'] or [])]
    assert not leftovers, f'processes left behind: {[p.info["cmdline"] for p in leftovers]}'
    return out
