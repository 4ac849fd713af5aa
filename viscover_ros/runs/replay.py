"""Which recorded message is played when: the part of a bag that --start and --duration select,
the latched messages a subscriber joining at that moment would have held, the QoS each topic is
offered with again, and bag time paced onto the wall clock at --rate (pure; no rclpy:
ros/player.py publishes).

Times follow ``ros2 bag play``: --start is seconds of bag time from the bag's first message
(its --start-offset), --duration seconds of bag time from there (its --playback-duration), and a
message recorded at bag time t is published at wall time t0 + (t - window start) / rate, t0
being when the window's playback began (again at every --loop). /clock shows the bag time the
playback has reached.

One departure, on purpose: with --start, the last ``depth`` messages of every transient-local
(latched) topic recorded before the window are published first, at its start, because a
subscriber that joined the live run at that moment would have received them (the map, the
robots' last states); ros2 bag play skips them, and RViz then shows no map.
"""

from collections import deque
from dataclasses import dataclass
import math

from viscover_ros.util.errors import ViscoverError

NS = 1_000_000_000  # [ns] per second
DEFAULT_DEPTH = 10  # rosbag2's publisher history when the recorded offers disagree or are unknown
RELIABLE, BEST_EFFORT = 'reliable', 'best_effort'
VOLATILE, TRANSIENT_LOCAL = 'volatile', 'transient_local'
KEEP_LAST, KEEP_ALL = 'keep_last', 'keep_all'


class ReplayError(ViscoverError):
    """A replay that cannot be made as asked (a window outside the bag, an unknown topic)."""


@dataclass(frozen=True)
class Window:
    """The bag time a replay plays, in [ns] since the epoch: first (the bag's first message),
    lo and hi (the first and last instants played, both included)."""

    first: int
    lo: int
    hi: int

    @property
    def seconds(self):
        """Return (start, end) of the window in seconds from the bag's first message."""
        return (self.lo - self.first) / NS, (self.hi - self.first) / NS

    def __contains__(self, stamp):
        return self.lo <= stamp <= self.hi


def window(first, last, start=0.0, duration=None):
    """Return the Window of a bag whose messages span [first, last] (ns) that --start
    ``start`` [s] and --duration ``duration`` [s, None: to the end] select; raise ReplayError
    when --start is past the bag's last message."""
    if start < 0 or (duration is not None and duration <= 0):
        raise ReplayError(f'--start {start:g} and --duration {duration}: expected start >= 0 '
                          f'and duration > 0')
    lo = first + round(start * NS)
    if lo > last:
        raise ReplayError(f'--start {start:g} s: past the last message of the bag, '
                          f'{(last - first) / NS:.3f} s after its first')
    hi = last if duration is None else min(last, lo + round(duration * NS))
    return Window(first, lo, hi)


def held(messages, depths, lo):
    """Return what a subscriber joining at bag time ``lo`` would receive of latched topics: of
    ``messages`` [(topic, stamp [ns], payload)] in recorded order, for each topic of ``depths``
    ({topic: history depth, None: keep all}) its last ``depth`` messages before ``lo``; all of
    them in recorded order."""
    last = {topic: deque(maxlen=depth) for topic, depth in depths.items()}
    for k, message in enumerate(messages):
        if message[0] in last and message[1] < lo:
            last[message[0]].append((k, message))
    return [message for _, message in sorted((item for q in last.values() for item in q),
                                             key=lambda item: item[0])]


@dataclass(frozen=True)
class Offer:
    """The QoS a topic is offered with again: reliability, durability, history, depth (the
    policies that decide whether and what a subscriber receives; deadline, lifespan and
    liveliness are left at their defaults, the most compatible, and a lifespan would expire a
    replayed latched message at once since its age counts from the recording)."""

    reliability: str = RELIABLE
    durability: str = VOLATILE
    history: str = KEEP_LAST
    depth: int = DEFAULT_DEPTH
    agreed: bool = True  # False: the recorded offers disagreed; rosbag2's default is used

    @property
    def latched(self):
        """Return True for a transient-local topic (late subscribers receive its history)."""
        return self.durability == TRANSIENT_LOCAL


def offer(profiles):
    """Return the Offer of a topic given its publishers' recorded profiles [(reliability,
    durability, history, depth)], names as in Offer (None: unknown): the recorded one when
    every publisher offered the same reliability and durability (history and depth as the first
    one's, the depth the largest), else rosbag2's default (reliable, volatile, keep last 10)
    marked not agreed, as ros2 bag play adapts its offer to the recorded offers."""
    if not profiles:
        return Offer()
    kinds = {(r, d) for r, d, _, _ in profiles}
    reliability, durability = profiles[0][:2]
    if len(kinds) > 1 or reliability not in (RELIABLE, BEST_EFFORT) \
            or durability not in (VOLATILE, TRANSIENT_LOCAL):
        return Offer(agreed=len(kinds) == 1)
    history = profiles[0][2] if profiles[0][2] in (KEEP_LAST, KEEP_ALL) else KEEP_LAST
    depths = [int(p[3]) for p in profiles if p[3] and int(p[3]) > 0]
    return Offer(reliability, durability, history, max(depths) if depths else DEFAULT_DEPTH)


class Pacer:
    """Bag time onto the wall clock: bag time t [ns] is due ``(t - lo) / rate`` seconds after
    ``restart()``; before the first restart nothing is due and the bag time stays at lo.
    now: a steady clock [s] (injected; time.monotonic in the player)."""

    def __init__(self, lo, rate, now):
        if not rate > 0:
            raise ReplayError(f'--rate {rate}: expected a number > 0')
        self.lo = int(lo)
        self.rate = float(rate)
        self.now = now
        self.t0 = None  # [s] on now's clock when the window's start is due

    def restart(self, delay=0.0):
        """Start the window again (the first pass, each --loop), its start due in ``delay``
        seconds."""
        self.t0 = self.now() + delay

    def due_in(self, stamp):
        """Return the seconds until bag time ``stamp`` [ns] is due (<= 0: due or late)."""
        if self.t0 is None:
            return math.inf
        return self.t0 + (stamp - self.lo) / NS / self.rate - self.now()

    def bag_time(self, hi=None):
        """Return the bag time [ns] the playback has reached: lo until the pass starts, at
        most ``hi``."""
        if self.t0 is None:
            return self.lo
        t = max(self.lo, self.lo + round((self.now() - self.t0) * self.rate * NS))
        return t if hi is None else min(t, int(hi))
