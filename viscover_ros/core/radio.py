"""The radio between the robots of a decentralised team: who hears whom, when, and what is lost.

A message is broadcast by one robot to the peers it reaches at the moment it is sent: those
within ``range_m`` of it (true positions), and, with ``blocking``, with no occupied cell of the
map on the straight line between the two. Each receiver loses it with probability ``loss``,
drawn from the sender's own random stream (STREAM_RADIO), receiver by receiver in id order, so
a run is deterministic for its seed. The sender's radio sends one message at a time at
``bandwidth`` bytes a second (0: no limit), the next queueing behind it; a message arrives
``latency`` seconds after its last byte was sent. A broadcast costs its sender one
transmission, whatever the number of receivers.

On real robots the network is the radio; this is what the headless runner and the radio
simulator put in its place.
"""

from dataclasses import dataclass

import numpy as np

from viscover_ros.core.grid import OCCUPIED

LINE_STEP = 0.5  # [cells] between two samples of the line of sight


@dataclass(frozen=True)
class RadioConfig:
    """range_m [m]; blocking: occupied cells block the line of sight; loss: per receiver, in
    [0, 1); latency [s]; bandwidth [bytes/s] (0: unlimited). Fields named after the radio_*
    parameters."""

    range_m: float
    blocking: bool = False
    loss: float = 0.0
    latency: float = 0.0
    bandwidth: float = 0.0

    @classmethod
    def from_params(cls, p):
        """Build from effective parameters (radio_range, radio_blocking, ...)."""
        return cls(float(p['radio_range']), bool(p['radio_blocking']), float(p['radio_loss']),
                   float(p['radio_latency']), float(p['radio_bandwidth']))


@dataclass(frozen=True)
class Delivery:
    """One message on its way: ``receiver`` gets it at ``arrival`` [s]."""

    receiver: int
    arrival: float


class Radio:
    """The communication model of the module docstring.

    config: RadioConfig; occupancy: core.grid.OccupancyGrid (its occupied cells block with
    ``blocking``); rngs: {robot: numpy Generator} of each sender's losses.
    """

    def __init__(self, config, occupancy, rngs):
        self.config = config
        self.occupancy = occupancy
        self.rngs = rngs
        self.free_at = dict.fromkeys(rngs, 0.0)  # [s] when each robot's radio is free again
        self.lost = 0  # deliveries lost so far

    def hears(self, a, b):
        """Return True when robots at planar positions a and b (2,) [m] reach each other."""
        a = np.asarray(a[:2], dtype=np.float64)
        b = np.asarray(b[:2], dtype=np.float64)
        d = float(np.hypot(*(b - a)))
        if d > self.config.range_m or self.config.range_m <= 0.0:
            return False
        return not (self.config.blocking and self.blocked(a, b))

    def blocked(self, a, b):
        """Return True when an occupied cell lies on the segment from a to b (2,) [m]."""
        occ = self.occupancy
        steps = max(2, int(np.ceil(np.hypot(*(b - a)) / (occ.resolution * LINE_STEP))) + 1)
        u = np.linspace(0.0, 1.0, steps)[:, None]
        cells = occ.cell_of(a + u * (b - a))
        ok = occ.in_bounds(cells)
        cells = cells[ok]
        return bool((occ.cells[cells[:, 0], cells[:, 1]] == OCCUPIED).any())

    def send(self, sender, receivers, nbytes, now):
        """Send ``nbytes`` from ``sender`` at ``now`` [s] to ``receivers`` {robot: (x, y) [m]}
        (the sender's position under its own id); return the Deliveries of those that hear it
        and do not lose it, in receiver order. Nothing is sent (the radio stays free) when no
        peer is in reach."""
        here = receivers[sender]
        reach = [r for r in sorted(receivers) if r != sender and self.hears(here, receivers[r])]
        if not reach:
            return []
        cfg = self.config
        start = max(float(now), self.free_at[sender])
        done = start + (nbytes / cfg.bandwidth if cfg.bandwidth > 0.0 else 0.0)
        self.free_at[sender] = done
        out = []
        for r in reach:
            if cfg.loss > 0.0 and self.rngs[sender].random() < cfg.loss:
                self.lost += 1
                continue
            out.append(Delivery(r, done + cfg.latency))
        return out
