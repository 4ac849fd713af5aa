"""Playing a recorded bag back into a live graph (``viscover bag play``), as ``ros2 bag play``
does: RViz, Foxglove or a user's node see the run again.

Publishes, from a node ``viscover_player``: every recorded topic (or those of ``topics``), each
with its recorded message type and the QoS its publishers offered (metadata.yaml's
offered_qos_profiles, adapted as rosbag2 does: runs.replay.offer), so a transient-local topic
such as /map reaches subscribers that join late; the recorded CDR bytes as they are
(``Publisher.publish(bytes)``, no conversion), paced by their recorded timestamps at ``rate``
(runs.replay.Pacer); with ``clock_hz``, /clock (rosgraph_msgs/Clock, best effort, depth 1: what
rclpy's and rclcpp's time sources subscribe with) at that rate [Hz of wall time], showing the
bag time played, for nodes run with use_sim_time. ``start``/``duration`` select part of the bag
(runs.replay.window) and the latched messages recorded before it are published first
(runs.replay.held); ``loop`` plays the window again until Ctrl-C; ``delay`` [s] waits before
each pass, for discovery (a volatile topic's subscriber not matched yet misses what is
published); ``wait_for_subscribers`` waits first until every played topic has a subscriber and
every subscriber discovered is matched (rosbag's --wait-for-subscribers: for tests that must
lose nothing). At the end it waits up to ACK_TIMEOUT for reliable subscribers to acknowledge
everything (ros2 bag play's --wait-for-all-acked), so the last messages are not lost with the
process.

Signed team messages (views, states, requests) are replayed with their recorded signatures: a
viewer takes them, but a live controller of a team refuses them as replays (their counters are
old), which is what signing is for; play a bag into a graph that is not running the team.

The message classes come from the installed interface packages (``pkg.msg.Type``), as ros2
bag needs them too: rclpy has no runtime-typed messages.
"""

from dataclasses import dataclass, field
import importlib
import time

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from viscover_ros.runs import replay
from viscover_ros.util.interrupts import GATE

NODE_NAME = 'viscover_player'
CLOCK_TOPIC = '/clock'
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # rclcpp::ClockQoS
ACK_TIMEOUT = 2.0  # [s] in all, at the end, for reliable subscribers to have every message
MAX_SLEEP = 0.05  # [s] between two looks at the clock (a Ctrl-C is taken within it)

_RELIABILITY = {replay.RELIABLE: ReliabilityPolicy.RELIABLE,
                replay.BEST_EFFORT: ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {replay.VOLATILE: DurabilityPolicy.VOLATILE,
               replay.TRANSIENT_LOCAL: DurabilityPolicy.TRANSIENT_LOCAL}
_HISTORY = {replay.KEEP_LAST: HistoryPolicy.KEEP_LAST, replay.KEEP_ALL: HistoryPolicy.KEEP_ALL}


def message_class(msgtype):
    """Return the Python class of a message type 'pkg/msg/Type'; raise ReplayError when no
    installed package provides it."""
    pkg, _, name = msgtype.rpartition('/msg/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError, ValueError):
        raise replay.ReplayError(f'{msgtype}: no Python message class installed (source the '
                                 f'workspace that builds {pkg or msgtype})') from None


def qos_profile(offer):
    """Return the rclpy QoSProfile of a runs.replay.Offer."""
    return QoSProfile(history=_HISTORY[offer.history], depth=offer.depth,
                      reliability=_RELIABILITY[offer.reliability],
                      durability=_DURABILITY[offer.durability])


def _recorded(qos):
    """Return (reliability, durability, history, depth) of a rosbags Qos (names of replay)."""
    return (qos.reliability.name.lower(), qos.durability.name.lower(),
            qos.history.name.lower(), int(qos.depth))


@dataclass
class Topic:
    """A topic to play: name, msgtype, its bag connections and the Offer it is played with."""

    name: str
    msgtype: str
    connections: list = field(default_factory=list)
    offer: replay.Offer = field(default_factory=replay.Offer)


def bag_topics(connections, only=None):
    """Return {topic: Topic} of a bag's rosbags connections (of ``only``'s topics when given);
    raise ReplayError for a topic of ``only`` the bag lacks or a topic of two types."""
    topics = {}
    for c in connections:
        if only and c.topic not in only:
            continue
        t = topics.setdefault(c.topic, Topic(c.topic, c.msgtype))
        if c.msgtype != t.msgtype:
            raise replay.ReplayError(f'{c.topic}: recorded as {t.msgtype} and {c.msgtype}')
        t.connections.append(c)
    missing = sorted(set(only or ()) - set(topics))
    if missing:
        have = sorted({c.topic for c in connections})
        raise replay.ReplayError(f'--topics {" ".join(missing)}: not in the bag (it holds '
                                 f'{", ".join(have) or "no topic"})')
    for t in topics.values():
        offered = [_recorded(q) for c in t.connections
                   for q in (getattr(c.ext, 'offered_qos_profiles', None) or [])]
        t.offer = replay.offer(offered)
    return topics


def _matched(node, pubs):
    """Return True when every publisher of ``pubs`` has matched a subscription, and every
    subscription the graph shows on its topic (discovery and matching are separate events)."""
    with GATE.deferred():
        return all(pub.get_subscription_count() >= max(
            1, len(node.get_subscriptions_info_by_topic(pub.topic_name))) for pub in pubs)


class Player:
    """Plays one bag (see the module docstring); ``run()`` returns a report dict.

    bag: a folder or .mcap file that runs.bags.check accepts; rate: playback speed (2: twice
    as fast); start, duration [s of bag time]; loop; clock_hz [Hz] or None; delay [s] before
    each pass; wait_for_subscribers: before the first pass; domain_id: None for ROS_DOMAIN_ID;
    echo: where the lines go; now, sleep: a steady clock [s] and a sleep, injected for tests.
    """

    def __init__(self, bag, topics=None, rate=1.0, start=0.0, duration=None, loop=False,
                 clock_hz=None, delay=0.0, wait_for_subscribers=False, domain_id=None,
                 echo=print, now=time.monotonic, sleep=time.sleep):
        if clock_hz is not None and not clock_hz > 0:
            raise replay.ReplayError(f'--clock {clock_hz}: expected a rate > 0 [Hz]')
        self.bag, self.only, self.rate = bag, topics, rate
        self.start, self.duration, self.loop = start, duration, loop
        self.clock_hz, self.delay, self.domain_id = clock_hz, delay, domain_id
        self.wait_for_subscribers = wait_for_subscribers
        self.echo, self.now, self.sleep = echo, now, sleep
        self._clock_pub = None
        self._next_clock = 0.0

    def run(self):
        """Play the bag (every pass with loop, until Ctrl-C); return {'messages', 'passes',
        'seconds', 'window'}."""
        from rosbags.highlevel import AnyReader

        from viscover_ros.runs import bags
        from viscover_ros.runs.typestore import typestore

        path = bags.check(self.bag)  # one line naming what is wrong with a bag it cannot read
        with AnyReader([path], default_typestore=typestore()) as reader:
            topics = bag_topics(reader.connections, self.only)
            classes = {t.name: message_class(t.msgtype) for t in topics.values()}
            win = replay.window(reader.start_time, reader.end_time - 1, self.start,
                                self.duration)
            pacer = replay.Pacer(win.lo, self.rate, self.now)
            ctx = Context()
            rclpy.init(context=ctx, domain_id=self.domain_id)
            node = None
            try:
                node = Node(NODE_NAME, context=ctx)
                return self._play(reader, node, topics, classes, win, pacer)
            finally:
                with GATE.deferred():
                    if node is not None:
                        node.destroy_node()
                    rclpy.try_shutdown(context=ctx)

    def _play(self, reader, node, topics, classes, win, pacer):
        with GATE.deferred():
            pubs = {t.name: node.create_publisher(classes[t.name], t.name,
                                                  qos_profile(t.offer))
                    for t in topics.values()}
            if self.clock_hz:
                from rosgraph_msgs.msg import Clock

                self._clock_msg = Clock
                self._clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        for t in topics.values():
            if not t.offer.agreed:
                self.echo(f'note: {t.name}: its publishers offered different QoS; played '
                          f'reliable, volatile (as ros2 bag play does)')
        latched = [c for t in topics.values() if t.offer.latched for c in t.connections]
        depths = {t.name: (None if t.offer.history == replay.KEEP_ALL else t.offer.depth)
                  for t in topics.values() if t.offer.latched}
        conns = [c for t in topics.values() for c in t.connections]
        a, b = win.seconds
        self.echo(f'playing {self.bag}: {len(topics)} topics, bag time {a:.3f} to {b:.3f} s at '
                  f'rate {self.rate:g}' + (', looping' if self.loop else '')
                  + (f', /clock at {self.clock_hz:g} Hz' if self.clock_hz else '')
                  + '; Ctrl-C stops')
        if self.wait_for_subscribers:
            self.echo('waiting for a subscriber on every topic (Ctrl-C stops)')
            self._wait(pacer, win, lambda: 0.0 if _matched(node, pubs.values()) else 1.0)
        began = self.now()
        sent = passes = 0
        while True:
            prelude = replay.held(((c.topic, stamp, raw) for c, stamp, raw in
                                   reader.messages(latched, stop=win.lo)), depths, win.lo) \
                if latched and win.lo > win.first else []
            pacer.restart(self.delay)
            self._wait(pacer, win, lambda: pacer.due_in(win.lo))
            for topic, _, raw in prelude:
                self._publish(pubs[topic], raw)
                sent += 1
            for c, stamp, raw in reader.messages(conns, start=win.lo, stop=win.hi + 1):
                self._wait(pacer, win, lambda s=stamp: pacer.due_in(s))
                self._publish(pubs[c.topic], raw)
                sent += 1
            self._wait(pacer, win, lambda: pacer.due_in(win.hi))
            passes += 1
            if not self.loop:
                break
        self._tick(pacer, win, force=True)
        deadline = self.now() + ACK_TIMEOUT  # for all of them together, not each
        with GATE.deferred():
            for pub in pubs.values():  # the last messages reach who is there before we go
                left = deadline - self.now()
                if left <= 0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                    break
        seconds = self.now() - began
        self.echo(f'played {sent} messages in {seconds:.3f} s')
        return {'messages': sent, 'passes': passes, 'seconds': seconds, 'window': win}

    def _publish(self, pub, raw):
        with GATE.deferred():
            pub.publish(bytes(raw))

    def _tick(self, pacer, win, force=False):
        """Publish /clock when its period has passed (or ``force``); return the seconds to the
        next tick (None without a clock)."""
        if self._clock_pub is None:
            return None
        now = self.now()
        if force or now >= self._next_clock:
            t = max(pacer.bag_time(win.hi), win.lo)
            msg = self._clock_msg()
            msg.clock.sec, msg.clock.nanosec = divmod(t, replay.NS)
            with GATE.deferred():
                self._clock_pub.publish(msg)
            self._next_clock = max(self._next_clock + 1.0 / self.clock_hz, now)
        return self._next_clock - now

    def _wait(self, pacer, win, left):
        """Sleep until left() <= 0, publishing /clock meanwhile."""
        while True:
            to_tick = self._tick(pacer, win)
            remaining = left()
            if remaining <= 0:
                return
            self.sleep(min(remaining, MAX_SLEEP, to_tick if to_tick is not None
                           else MAX_SLEEP))
