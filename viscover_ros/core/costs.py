"""What a move costs: the battery it spends and the heading change it makes (SPEC eq. 13).

Shared by the planner (the move cost of a candidate), the controller (a robot's battery left)
and the simulated robot (the battery a drive spends), so it lives in the core.
"""

import numpy as np


def energy_used(distance, turning, turn_energy):
    """Return the battery [m] spent driving ``distance`` [m] and turning ``turning`` [rad]."""
    return float(distance) + float(turn_energy) * float(turning)


def wrap(angle):
    """Return angle(s) [rad] wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi
