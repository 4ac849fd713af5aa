"""Signing and checking the team's messages, after MAVLink 2's message signing.

MAVLink 2 signs each packet with a secret key shared by the link: a 48-bit timestamp in units of
10 us since 2015-01-01 that grows with every packet a sender signs, and SHA-256 over the key,
the packet and the timestamp; a receiver refuses a packet whose signature does not verify and
one whose timestamp is not newer than the last it took from that sender and stream (a replay).
viscover keeps that scheme with HMAC-SHA-256 (the standard library's hmac, full 32 bytes) over
the message's bytes (the ROS layer passes a message's CDR serialisation with its signature
zeroed) and the timestamp, and one key per robot (util/keys.py derives it from the team's):

- a ``Signer`` stamps and signs what one node sends under one key: ``stamp`` returns a
  timestamp above every one it returned before (the wall clock, or the last one + 1) and
  ``mac(data, timestamp)`` the HMAC;
- a ``Verifier`` checks what arrives: the key of the robot the message names (``keys``, a
  callable robot -> key or None), the HMAC, and its timestamp against the last one taken on
  the same (stream, robot) and against the wall clock (one older than ``window`` seconds is
  refused as stale: a replay to a node that restarted and lost its last timestamps). It
  returns None for a message to take, or the reason it is refused, one of REASONS. The last
  timestamps move only for messages that verify: a forger cannot push a robot's stream ahead.

Clocks are callables returning seconds since the epoch (time.time by default), so tests run on
a fake one. Thread-safe: a node signs and checks from several threads.
"""

import hashlib
import hmac
import threading
import time

MAVLINK_EPOCH = 1420070400.0  # [s since 1970] 2015-01-01 00:00:00 UTC, MAVLink 2's zero
TICKS = 100_000  # timestamp units per second (10 us)
MAC_BYTES = 32  # HMAC-SHA-256
NO_MAC = bytes(MAC_BYTES)
DEFAULT_WINDOW = 60.0  # [s] signed messages older than this are stale

UNSIGNED = 'unsigned'  # no signature at all (timestamp and mac zero)
UNKNOWN_KEY = 'unknown_key'  # no key for the robot it names
BAD_SIGNATURE = 'bad_signature'  # the HMAC does not verify: forged, or changed on its way
REPLAYED = 'replayed'  # a timestamp not above the last one taken from that sender and stream
STALE = 'stale'  # signed longer than window seconds ago
REASONS = (UNSIGNED, UNKNOWN_KEY, BAD_SIGNATURE, REPLAYED, STALE)


def ticks(seconds):
    """Return the MAVLink 2 timestamp (10 us ticks since 2015) of ``seconds`` since 1970."""
    return max(int((seconds - MAVLINK_EPOCH) * TICKS), 0)


def mac(key, data, timestamp):
    """Return HMAC-SHA-256 (32 bytes) under ``key`` of ``timestamp`` and ``data``: bytes, or a
    tuple of buffers (bytes, memoryview, array) taken in order, each prefixed with its length
    (so that no two tuples give the same input)."""
    h = hmac.new(key, digestmod=hashlib.sha256)
    h.update(int(timestamp).to_bytes(8, 'little'))
    for part in (data,) if isinstance(data, (bytes, bytearray)) else data:
        view = memoryview(part).cast('B')
        h.update(len(view).to_bytes(8, 'little'))
        h.update(view)
    return h.digest()


class Signer:
    """Stamps and signs what one node sends under ``key`` (bytes); clock: seconds since 1970."""

    def __init__(self, key, clock=time.time):
        self.key = bytes(key)
        self.clock = clock
        self.last = 0
        self.lock = threading.Lock()

    def stamp(self):
        """Return a timestamp above every one this signer returned before."""
        with self.lock:
            self.last = max(ticks(self.clock()), self.last + 1)
            return self.last

    def mac(self, data, timestamp):
        """Return the HMAC of ``data`` (as ``mac`` takes it) signed at ``timestamp``."""
        return mac(self.key, data, timestamp)


class Verifier:
    """Checks signed messages (see the module).

    keys: callable robot -> its key (bytes) or None when it has none here; window [s]: older
    signatures are stale; clock: seconds since 1970.
    """

    def __init__(self, keys, window=DEFAULT_WINDOW, clock=time.time):
        self.keys = keys
        self.window = float(window)
        self.clock = clock
        self.last = {}  # (stream, robot) -> the last timestamp taken
        self.lock = threading.Lock()

    def check(self, stream, robot, timestamp, signature, data):
        """Return None when the message of ``robot`` on ``stream`` with ``timestamp`` (int) and
        ``signature`` (32 bytes) over ``data`` (as ``mac`` takes it) is to be taken (its
        timestamp then becomes the stream's last), else the reason it is refused (one of
        REASONS)."""
        signature = bytes(signature)
        if not timestamp and signature == NO_MAC:
            return UNSIGNED
        key = self.keys(robot)
        if key is None:
            return UNKNOWN_KEY
        if not hmac.compare_digest(mac(key, data, timestamp), signature):
            return BAD_SIGNATURE
        with self.lock:
            if timestamp <= self.last.get((stream, robot), 0):
                return REPLAYED
            if timestamp < ticks(self.clock() - self.window):
                return STALE
            self.last[(stream, robot)] = int(timestamp)
        return None
