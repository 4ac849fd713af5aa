"""What metrics.json says of one robot, kept as its views arrive: one tally for both engines.

The headless episode (sim/episode.py) and the controller node (ros/nodes/coverage_controller.py)
each keep a RobotTally per robot and build metrics.json's per_robot entries with ``entry``, so
the two engines give the same fields, computed the same way; each adds only what it alone knows
(the episode its collisions and localisation errors, the node whether a robot was lost).

A goal's turn is counted when the robot's next view arrives, the sign that it went there: a
robot that stops or is lost on its way has not turned (``cancel``). In the episode every goal is
driven before the next view, so counting at the view or at the decision gives the same sums.
"""

from dataclasses import asdict, dataclass

from viscover_ros.core.costs import energy_used, wrap
from viscover_ros.core.planner import nearest_heading


@dataclass
class RobotTally:
    """One robot's figures. distance [m] and turning [rad]: its odometer at its last view;
    rotations: goals that changed its principal heading, rotations_in_place: those of them in
    the cell it stood in, rotation_rad [rad]: the heading changes summed; observations: its
    views; pending: (turned, in_place, rotation [rad]) of the goal it is driving to, or None."""

    robot: int
    distance: float = 0.0
    turning: float = 0.0
    rotations: int = 0
    rotations_in_place: int = 0
    rotation_rad: float = 0.0
    observations: int = 0
    pending: tuple | None = None

    @property
    def moves(self):
        """Return the moves it made: each view after its first ends one."""
        return max(0, self.observations - 1)

    def decided(self, pose, decision, nav):
        """Note the goal ``decision`` (core.planner.Decision) given to the robot at ``pose``
        (x, y, yaw) [m, rad], where it believes it is; nav: the map's Navigator (its cells)."""
        turned = nearest_heading(pose[2]) != decision.heading
        in_place = turned and tuple(nav.cell_of(pose[:2])) == decision.cell
        self.pending = (turned, in_place, abs(float(wrap(decision.goal[2] - pose[2]))))

    def cancel(self):
        """Forget the goal it was driving to (it stopped, or was lost, on its way)."""
        self.pending = None

    def observed(self, distance, turning):
        """Count a view taken with the odometer at ``distance`` [m] and ``turning`` [rad]: the
        goal it drove to, if any, is reached."""
        if self.pending is not None:
            turned, in_place, rotation = self.pending
            self.rotations += int(turned)
            self.rotations_in_place += int(in_place)
            self.rotation_rad += rotation
            self.pending = None
        self.observations += 1
        self.distance = float(distance)
        self.turning = float(turning)

    def entry(self, max_travel, turn_energy):
        """Return the robot's per_robot entry of metrics.json, the fields both engines give;
        max_travel: its battery [m]; turn_energy: what a radian of turning spends [m/rad]."""
        energy = energy_used(self.distance, self.turning, turn_energy)
        return {'robot': self.robot, 'distance_m': self.distance, 'rotations': self.rotations,
                'rotations_in_place': self.rotations_in_place,
                'rotation_rad': self.rotation_rad, 'turning_rad': self.turning,
                'energy_m': energy, 'moves': self.moves, 'observations': self.observations,
                'battery_left_m': max(0.0, max_travel - energy)}

    def to_dict(self):
        """Return the tally as JSON-ready values (a checkpoint's), without the robot id."""
        out = asdict(self)
        del out['robot']
        return out

    def load(self, saved):
        """Take the values of ``to_dict`` back (a checkpoint's; pending as a tuple again)."""
        for key in ('distance', 'turning', 'rotations', 'rotations_in_place', 'rotation_rad',
                    'observations'):
            setattr(self, key, saved[key])
        pending = saved.get('pending')
        self.pending = None if pending is None else tuple(pending)
