"""`viscover bag play`: a bag written as the recorder writes it (runs.bagwriter, each topic with
the QoS its publisher offered) is played by the CLI in a process of its own into subscribers of
this one, and what they receive is compared with what the bag holds, byte for byte: every
message, in order; the latched /map also to a subscriber that joins late; /clock with the
messages; at --rate 2 in about half the wall time (a generous bound, not a timing test);
--start/--duration pick the bag's messages of that window (with the latched map recorded
before it), --loop plays them again, Ctrl-C ends it with status 130. A bag that cannot be read
is refused in one line before anything is published."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from helpers import run_cli
from ros_helpers import domain_id, requires_ros, ros_context, spin_until

T0 = 10 * 10**9  # [ns] the bag's first message
CHATTER_PERIOD = 100_000_000  # [ns] /chatter every 0.1 s
CHATTER = 30  # messages: 0 .. 2.9 s
COUNT_PERIOD = 250_000_000  # [ns] /count every 0.25 s
COUNT = 12  # messages: 0 .. 2.75 s
MAP_AT = (0, 800_000_000)  # [ns] two versions of the latched /map
SPAN = (CHATTER - 1) * CHATTER_PERIOD / 1e9  # [s] of bag time, first to last message
ROOT = Path(__file__).resolve().parents[1]


def _qos(depth, latched):
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)  # what rmw reports for an infinite duration
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               never, never, QosLiveliness.AUTOMATIC, never, False)


def write_bag(folder):
    """Write the test bag; return {topic: [(stamp, cdr bytes)]} in recorded order."""
    from viscover_ros.runs.bagwriter import mcap_writer
    from viscover_ros.runs.typestore import typestore

    store = typestore()
    String = store.types['std_msgs/msg/String']
    Int32 = store.types['std_msgs/msg/Int32']
    Grid = store.types['nav_msgs/msg/OccupancyGrid']
    Header = store.types['std_msgs/msg/Header']
    Info = store.types['nav_msgs/msg/MapMetaData']
    Time = store.types['builtin_interfaces/msg/Time']
    Pose = store.types['geometry_msgs/msg/Pose']
    Point = store.types['geometry_msgs/msg/Point']
    Quat = store.types['geometry_msgs/msg/Quaternion']
    import numpy as np

    messages = []
    for k, at in enumerate(MAP_AT):
        grid = Grid(Header(Time(10, at), 'map'),
                    Info(Time(10, at), 0.5, 4, 3, Pose(Point(1.0 * k, 0, 0), Quat(0, 0, 0, 1))),
                    np.arange(12, dtype=np.int8) * (k + 1))
        messages.append(('/map', T0 + at, store.serialize_cdr(grid, Grid.__msgtype__)))
    for i in range(CHATTER):
        messages.append(('/chatter', T0 + i * CHATTER_PERIOD + 1000,
                         store.serialize_cdr(String(f'chatter {i}'), String.__msgtype__)))
    for i in range(COUNT):
        messages.append(('/count', T0 + i * COUNT_PERIOD + 2000,
                         store.serialize_cdr(Int32(i), Int32.__msgtype__)))
    messages.sort(key=lambda m: m[1])
    types = {'/map': Grid, '/chatter': String, '/count': Int32}
    with mcap_writer(folder) as w:
        conns = {t: w.add_connection(t, types[t].__msgtype__, typestore=store,
                                     offered_qos_profiles=[_qos(1 if t == '/map' else 10,
                                                                t == '/map')])
                 for t in types}
        for topic, stamp, data in messages:
            w.write(conns[topic], stamp, data)
    out = {t: [] for t in types}
    for topic, stamp, data in messages:
        out[topic].append((stamp, bytes(data)))
    return out


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp('play') / 'bag'
    return folder, write_bag(folder)


def _player(bag_folder, domain, *flags):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    return subprocess.Popen([sys.executable, '-m', 'viscover_ros.cli', 'bag', 'play',
                             str(bag_folder), '--domain-id', str(domain), *map(str, flags)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


class Received:
    """What subscriptions of one node received: {topic: [(wall time, bytes)]}, raw."""

    def __init__(self, node, topics, clock=False):
        from nav_msgs.msg import OccupancyGrid
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Int32, String

        types = {'/map': OccupancyGrid, '/chatter': String, '/count': Int32}
        self.got = {t: [] for t in topics}
        self.clock = []
        self.subs = []
        for topic in topics:
            qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if topic == '/map'
                             else DurabilityPolicy.VOLATILE)
            self.subs.append(node.create_subscription(
                types[topic], topic, lambda data, t=topic: self.got[t].append(
                    (time.monotonic(), bytes(data))), qos, raw=True))
        if clock:
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
            self.subs.append(node.create_subscription(
                Clock, '/clock', lambda msg: self.clock.append(
                    (time.monotonic(), msg.clock.sec * 10**9 + msg.clock.nanosec)), qos))

    def data(self, topic):
        """Return the messages received on ``topic``, as messages."""
        return [_message(topic, d) for _, d in self.got[topic]]


def _message(topic, data):
    """Return the rclpy message of CDR bytes: DDS pads a payload to 4 bytes and says so in
    the encapsulation header, so the bytes received need not equal the bytes published."""
    from nav_msgs.msg import OccupancyGrid
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Int32, String

    types = {'/map': OccupancyGrid, '/chatter': String, '/count': Int32}
    return deserialize_message(data, types[topic])


def _bag(want, topic):
    return [_message(topic, d) for _, d in want[topic]]


def _finish(proc, timeout=60.0):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
    return proc.returncode, out, err


def _play_into(bag, executor, domain, *flags, until=None, timeout=60.0):
    """Play the bag with ``flags`` while spinning ``executor``, Ctrl-C once until() holds;
    return (status, stdout, stderr)."""
    proc = _player(bag, domain, *flags)
    try:
        spin_until(executor, lambda: proc.poll() is not None or bool(until and until()),
                   timeout)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        spin_until(executor, lambda: proc.poll() is not None, 20.0)
        spin_until(executor, lambda: False, 0.3)  # what is still in flight
    finally:
        rc, out, err = _finish(proc)
    return rc, out, err


@pytest.mark.ros
@requires_ros
def test_every_message_arrives_in_order_the_late_subscriber_gets_the_map_and_clock_follows(
        bag):
    folder, want = bag
    domain = domain_id()
    with ros_context(domain) as (ctx, node, executor):
        import rclpy

        rx = Received(node, ['/map', '/chatter', '/count'], clock=True)
        late_node = rclpy.create_node('late_subscriber', context=ctx)
        late = []

        def join_late():
            # once the bag time is past both maps (chatter 15: 1.5 s), a new subscriber joins
            if not late and len(rx.got['/chatter']) >= 15:
                executor.add_node(late_node)
                late.append(Received(late_node, ['/map']))
            return False

        rc, out, err = _play_into(folder, executor, domain, '--wait-for-subscribers',
                                  '--clock', 20, until=join_late)
        executor.remove_node(late_node)
        late_node.destroy_node()
    assert rc == 0, err
    for topic in ('/chatter', '/count', '/map'):
        assert rx.data(topic) == _bag(want, topic), topic
    assert late and late[0].data('/map') == _bag(want, '/map')[-1:]  # depth 1: the last map
    assert f'played {2 + CHATTER + COUNT} messages' in out
    # /clock: from the first message's bag time to the last's, never backwards, and at each
    # message near its stamp (one clock period at rate 1, and some delivery)
    stamps = [c for _, c in rx.clock]
    assert stamps == sorted(stamps) and len(stamps) > 20
    assert stamps[0] == T0 and stamps[-1] == want['/chatter'][-1][0]
    for (t_rx, _), (stamp, _) in zip(rx.got['/chatter'], want['/chatter']):
        before = [c for t, c in rx.clock if t <= t_rx]
        assert before and stamp - 200_000_000 <= before[-1] <= stamp + 60_000_000
    assert 0.7 * SPAN <= _spread(rx.got['/chatter']) <= 1.4 * SPAN  # paced, at rate 1


def _received(folder, *flags, topics=('/map', '/chatter', '/count'), until=None):
    """Play the bag with ``flags`` into subscribers of ``topics``; return (status, stdout,
    Received)."""
    domain = domain_id()
    with ros_context(domain) as (ctx, node, executor):
        rx = Received(node, list(topics))
        rc, out, err = _play_into(folder, executor, domain, '--wait-for-subscribers', *flags,
                                  until=until and (lambda: until(rx)))
    assert rc in (0, 130), err
    return rc, out, rx


@pytest.mark.ros
@requires_ros
def test_rate_2_plays_the_bag_in_about_half_its_time(bag):
    folder, want = bag
    rc, _, rx = _received(folder, '--rate', 2, '--topics', '/chatter', topics=['/chatter'])
    assert rc == 0 and rx.data('/chatter') == _bag(want, '/chatter')
    spread = _spread(rx.got['/chatter'])
    assert 0.7 * SPAN / 2 <= spread <= 1.4 * SPAN / 2, spread  # rate 1 takes SPAN (2.9 s)


@pytest.mark.ros
@requires_ros
def test_start_and_duration_select_the_window_with_the_map_before_it_and_loop_repeats_it(bag):
    folder, want = bag
    lo, hi = T0 + 1_000_000_000, T0 + 1_500_000_000  # --start 1 --duration 0.5
    window = {t: [_message(t, d) for stamp, d in want[t] if lo <= stamp <= hi]
              for t in ('/chatter', '/count')}
    # the map recorded at 0.8 s, before the window, comes first: a late joiner's map
    passes = [_bag(want, '/map')[-1:], window['/chatter'], window['/count']]
    assert [len(p) for p in passes] == [1, 5, 2]

    def two_passes(rx):
        return len(rx.got['/chatter']) >= 2 * len(window['/chatter']) \
            and len(rx.got['/count']) >= 2 * len(window['/count'])

    rc, out, rx = _received(folder, '--start', 1, '--duration', 0.5, '--rate', 4, '--loop',
                            '--delay', 0.2, until=two_passes)
    assert rc == 130  # Ctrl-C, cleanly: no traceback (checked in _received)
    chatter, count = rx.data('/chatter'), rx.data('/count')
    k = len(chatter) // len(window['/chatter'])
    assert k >= 2 and chatter[:k * 5] == window['/chatter'] * k
    assert count[:2 * 2] == window['/count'] * 2
    maps = rx.data('/map')
    assert maps[:2] == passes[0] * 2  # each pass publishes it again


def test_a_bag_that_cannot_be_read_is_refused_in_one_line(tmp_path, bag):
    folder, _ = bag
    rc, out, err = run_cli(['bag', 'play', tmp_path / 'nothing'])
    assert rc == 2 and err.count('\n') == 1 and 'no such bag folder' in err
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = (folder / 'bag.mcap').read_bytes()
    (cut / 'cut.mcap').write_bytes(data[:len(data) // 2])
    rc, out, err = run_cli(['bag', 'play', cut])
    assert rc == 2 and err.count('\n') == 1 and 'viscover bag recover' in err, err
    rc, out, err = run_cli(['bag', 'play', folder, '--topics', '/nope'])
    assert rc == 2 and '--topics /nope: not in the bag' in err, err
    rc, out, err = run_cli(['bag', 'play', folder, '--start', 5])
    assert rc == 2 and 'past the last message of the bag, 2.900 s after its first' in err, err


def _spread(received):
    """Return the wall seconds from the first to the last of ``received``."""
    times = [t for t, _ in received]
    return times[-1] - times[0]
