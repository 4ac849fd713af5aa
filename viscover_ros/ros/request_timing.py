"""Where the time of each next_goal request goes inside the coverage controller.

The explorer measures a call's latency from its side (request sent to response received); the
controller measures, for every request it serves, the phases between the moment its callback
starts and the moment it returns:

    wait_arrival_s  waiting for the robot's awaited observation to reach the observation
                    callback (in transit, or queued behind other observations being fused)
    fusion_s        that observation's callback (conversion, checks, descriptor, fusion),
                    counted from the request's arrival if it had already started
    wake_s          from the end of that fusion to the request's coroutine running again
    lock_s          waiting for the controller's lock (held by a fusion or another decision)
    decision_s      the decision itself (core.controller.CoverageController.next_goal)
    server_s        everything, callback start to return
    service         the service it came through: own (robot_<i>/next_goal) or team
                    (coverage/next_goal)
    inbound_s       from the request's stamp (the explorer stamps its pose when it sends it,
                    the same machine's clock) to its callback: the request in DDS and in the
                    controller's queue (nan when the stamp is not the send time: zero, or
                    after the callback)
    sender_s        the first part of inbound_s: from the stamp to DDS's write of the
                    request (its source timestamp): the explorer's own process (its GIL, its
                    share of the CPU, the request's serialisation)
    queue_s         the last part: from DDS's receipt of the request in the controller's
                    process (its received timestamp) to the callback: the controller's queue
                    (the rest of inbound_s is DDS's delivery); both nan when rmw does not say

The explorer's latency minus server_s is the transport and the executor's queueing (the
request waiting for a thread to take it); minus inbound_s too, what the answer takes to reach
the explorer's thread. Rows are written to ``next_goal_timing.csv`` in the
run folder (``TIMING_HEADER``); benchmarks/load.py joins them with the explorers' request logs
by robot and wall time. Pure Python (no rclpy): the node calls it, a test can too.
"""

import math
import threading
import time

TIMING_FILE = 'next_goal_timing.csv'
TIMING_HEADER = ('robot', 'received_wall_s', 'wait_arrival_s', 'fusion_s', 'wake_s', 'lock_s',
                 'decision_s', 'server_s', 'waited', 'success', 'service', 'inbound_s',
                 'sender_s', 'queue_s')


class RequestTimer:
    """Collects the phase times of next_goal requests (thread-safe; steady clock)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._fusion = {}  # robot -> (start, end) [s, monotonic] of its last observation callback
        self.rows = []  # one tuple per answered request, as TIMING_HEADER

    def observation(self, robot, start, end):
        """Note that an observation callback of ``robot`` ran from ``start`` to ``end`` [s]."""
        with self._lock:
            self._fusion[robot] = (start, end)

    def request(self, robot, service='team', sent=None, written=None, received=None):
        """Return a RequestPhases for a request of ``robot`` whose callback starts now, taken
        on ``service``: 'team' (coverage/next_goal) or 'own' (robot_<i>/next_goal); ``sent``
        [s, wall clock]: when the request was sent (its stamp), if known; ``written`` and
        ``received`` [s, wall clock]: DDS's source and received timestamps, if known."""
        return RequestPhases(self, robot, service, sent, written, received)

    def _add(self, row):
        with self._lock:
            self.rows.append(row)

    def _last_fusion(self, robot):
        with self._lock:
            return self._fusion.get(robot)


class RequestPhases:
    """The clock of one request: call ``ready()`` when its wait is over, ``locked()`` once it
    holds the lock, ``decided()`` after the decision, ``done(success)`` before it returns."""

    def __init__(self, timer, robot, service='team', sent=None, written=None, received=None):
        self.timer = timer
        self.robot = int(robot)
        self.service = service
        self.wall = time.time()
        self.inbound = _span(sent, self.wall)
        known = not math.isnan(self.inbound)
        self.sender = _span(sent, written) if known and written and written <= self.wall \
            else float('nan')
        self.queue = _span(received, self.wall) if known and received and received >= (
            written or sent) else float('nan')
        self.t_in = time.monotonic()
        self.t_ready = self.t_locked = self.t_decided = None
        self.waited = False
        self.fusion = None

    def ready(self, waited):
        """The awaited observation is processed (``waited``: the request had to wait for it)."""
        self.t_ready = time.monotonic()
        self.waited = bool(waited)
        self.fusion = self.timer._last_fusion(self.robot)

    def locked(self):
        self.t_locked = time.monotonic()

    def decided(self):
        self.t_decided = time.monotonic()

    def done(self, success):
        """Record the request's row (its phases, clipped to the request's own time span)."""
        t_out = time.monotonic()
        t_ready = self.t_ready if self.t_ready is not None else self.t_in
        t_locked = self.t_locked if self.t_locked is not None else t_ready
        t_decided = self.t_decided if self.t_decided is not None else t_locked
        arrival = fusion = 0.0
        wake = t_ready - self.t_in  # no wait: only the check that nothing is awaited
        if self.waited:
            arrival, wake = wake, 0.0  # unless its fusion is seen below: a timed-out wait
            if self.fusion is not None and self.t_in <= self.fusion[1] <= t_ready:
                start, end = self.fusion  # its observation was processed during the wait
                arrival = max(0.0, start - self.t_in)
                fusion = end - max(start, self.t_in)
                wake = t_ready - end
        self.timer._add((self.robot, self.wall, arrival, fusion, wake, t_locked - t_ready,
                         t_decided - t_locked, t_out - self.t_in, int(self.waited),
                         int(bool(success)), self.service, self.inbound, self.sender,
                         self.queue))


def _span(start, end):
    """Return end - start [s], nan when ``start`` is unknown (None or 0) or after ``end``."""
    late = None if not start else end - start
    return late if late is not None and late >= 0 else float('nan')
