"""A coverage controller's team: who is in it, and who is alive, on an injected clock.

Robots 0..robots-1 are in the team from the start; a robot with another id joins on its first
view or request, up to max_robots active robots (neither lost nor stopped). A robot is lost
when its explorer is silent for robot_timeout (no heartbeat, no request), or when its explorer,
once seen, is missing from the graph at two checks in a row (one miss is discovery churn, or the
last state of a robot that just finished still on its way); it is back when its explorer talks
again. A robot that stops says why (explorer_state 'stopped: ...'): it is stopped, not lost. A
robot never heard from is not lost, just not started.

Whether a robot is lost is the core controller's ``RobotRecord.lost`` (a checkpoint keeps it,
and metrics.json reports it); the team decides it and keeps the controller's reservations in
step: a lost robot's reservation and cell are released (CoverageController.release), a stopped
robot's reservation only (``retire``: it stands on its cell). The clock is any callable that
returns seconds (the node passes a steady ROS clock, tests a fake one), so liveness is tested
without waiting. It is what a robot that keeps its own map needs of its peers too. Not
thread-safe: the node calls it under its lock.
"""

from dataclasses import dataclass

from viscover_ros.core.controller import TeamFull

STOPPED = 'stopped'  # the prefix of the explorer_state of a robot that stopped
ABSENT_CHECKS = 2  # checks in a row without its explorer in the graph that make a robot lost


@dataclass
class Member:
    """What the team knows of one robot's explorer. state: its last explorer_state; heard
    [s, the team's clock]: its last sign of life; contacted: heard from at least once;
    explorer_seen: its explorer_state arrived (the explorer exists); absent_checks: liveness
    checks in a row that did not find its explorer in the graph."""

    state: str = ''
    heard: float = 0.0
    contacted: bool = False
    explorer_seen: bool = False
    absent_checks: int = 0

    @property
    def finished(self):
        """Return True once its explorer said that it stopped."""
        return self.state.startswith(STOPPED)

    def stopped_reason(self):
        """Return why it stopped ('battery', 'max_steps', ...), or '' while it has not."""
        return self.state[len(STOPPED) + 2:].split(';')[0] if self.finished else ''

    def to_dict(self):
        """Return what a checkpoint keeps of it (JSON-ready)."""
        return {'state': self.state, 'contacted': self.contacted,
                'explorer_seen': self.explorer_seen}

    def load(self, saved):
        """Take the values of ``to_dict`` back."""
        self.state = saved['state']
        self.contacted = saved['contacted']
        self.explorer_seen = saved['explorer_seen']


class Team:
    """The members of a CoverageController's team and their liveness (see the module).

    ctrl: core.controller.CoverageController; clock: callable returning seconds; max_robots:
    the most active robots; robot_timeout [s]: the silence that makes a robot lost.
    """

    def __init__(self, ctrl, clock, max_robots, robot_timeout):
        self.ctrl = ctrl
        self.clock = clock
        self.max_robots = int(max_robots)
        self.robot_timeout = float(robot_timeout)
        self.members = {}
        for robot in ctrl.robot_ids:
            self.track(robot)

    def configure(self, changes):
        """Take live changes of max_robots and robot_timeout ({name: value}, others ignored)."""
        self.max_robots = int(changes.get('max_robots', self.max_robots))
        self.robot_timeout = float(changes.get('robot_timeout', self.robot_timeout))

    def track(self, robot):
        """Start following ``robot``, a member of the controller's team; return its Member."""
        if robot not in self.members:
            self.members[robot] = Member(heard=self.clock())
        return self.members[robot]

    def lost(self, robot):
        """Return True when ``robot`` is lost."""
        return self.ctrl.records[robot].lost

    def active(self):
        """Return the robots neither lost nor stopped, in the order they joined."""
        return [r for r in self.ctrl.robot_ids
                if not self.lost(r) and not self.members[r].finished]

    def join(self, robot):
        """Make sure ``robot`` (int) is in the team; return True when it joins now. Raise
        UnknownRobot (a negative id) or TeamFull (max_robots are active) with the reason."""
        if robot in self.ctrl.records:
            return False
        active = len(self.active())
        if active >= self.max_robots:
            raise TeamFull(f'robot {robot} cannot join: {active} robots are active '
                           f'(max_robots {self.max_robots})')
        self.ctrl.add_robot(robot)
        self.track(robot)
        return True

    def heard_from(self, robot):
        """Note a sign of life of ``robot``'s explorer (its heartbeat or a request); return
        True when the robot was lost and is back."""
        member, rec = self.members[robot], self.ctrl.records[robot]
        member.heard = self.clock()
        member.contacted = True
        member.absent_checks = 0
        if rec.lost and not member.finished:
            rec.lost = False
            return True
        return False

    def state(self, robot, text):
        """Take ``robot``'s explorer_state ``text``; return (changed, stopping): whether its
        state is new, and whether it says now that the robot stopped (it is then released
        from its reservation, and is stopped, not lost). Not a sign of life by itself: call
        heard_from too."""
        member = self.members[robot]
        stopping = text.startswith(STOPPED) and not member.finished
        member.explorer_seen = True
        changed = text != member.state
        member.state = text
        if stopping:
            self.ctrl.records[robot].lost = False  # it said why it stopped
            self.ctrl.retire(robot)
        return changed, stopping

    def running(self, robot, sent):
        """Note from a request that ``robot`` runs and has sent ``sent`` views (its explorer
        repeats its state only when it has not asked for a goal within a heartbeat); return
        True when its state changed."""
        member = self.members[robot]
        text = f'running; observations {sent}'
        if member.finished or member.state == text:
            return False
        member.state = text
        return True

    def check(self, present):
        """Mark lost the robots whose explorer went silent or left the graph; return [(robot,
        why)] of those lost now. present: callable(robot) -> bool, whether the robot's
        explorer is in the graph (asked only of robots whose explorer was seen)."""
        now = self.clock()
        lost = []
        for r in self.ctrl.robot_ids:
            member = self.members[r]
            if self.lost(r) or member.finished or not member.contacted:
                continue  # a robot that never showed up is not lost, just not started
            silent = now - member.heard > self.robot_timeout
            absent = member.explorer_seen and not present(r)
            member.absent_checks = member.absent_checks + 1 if absent else 0
            if silent or member.absent_checks >= ABSENT_CHECKS:
                self.ctrl.release(r)
                lost.append((r, f'its explorer is silent for {now - member.heard:.0f} s'
                             if silent else 'its explorer left the graph'))
        return lost
