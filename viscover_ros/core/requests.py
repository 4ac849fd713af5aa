"""The next-goal requests waiting for an answer, each until its robot's latest view is in.

A request says how many views its robot has sent (``want``). It is answered once the controller
has processed (fused or dropped) that many of the robot's views, so that its decision sees the
view the robot has just taken; or, when that view does not come, after observation_wait seconds
without it (its ``note`` says so). The requests that are ready together are answered in one
batch (CoverageController.next_goals), in the order they became ready: the same answers as one
after the other. Nothing here blocks: the node's executor goes on taking views and requests
while some wait. The clock is any callable that returns seconds (the node passes a steady ROS
clock, tests a fake one). Not thread-safe: the node calls it under its lock.
"""

from dataclasses import dataclass


@dataclass(eq=False)
class GoalQuery:
    """One request not answered yet. robot: its id; pose: (x, y, yaw) [m, rad] where it
    believes it is; want: its views to be processed first; deadline [s, the queue's clock]:
    answered without waiting further then; ticket: what the caller answers it with (opaque
    here); waited: it had to wait for its view; note: said in the answer (a wait in vain)."""

    robot: int
    pose: tuple
    want: int
    deadline: float
    ticket: object = None
    waited: bool = False
    note: str = ''


class RequestQueue:
    """Requests waiting for their robot's view, and those ready to be answered.

    clock: callable returning seconds; wait [s]: how long a request waits for its view
    (observation_wait); on_ready: callable(query, first), told of each request that becomes
    ready (first: no other was ready), or None.
    """

    def __init__(self, clock, wait, on_ready=None):
        self.clock = clock
        self.wait = float(wait)
        self.on_ready = on_ready
        self.processed = {}  # robot -> its views processed (fused or dropped)
        self.waiting = []  # GoalQuery, in the order they came
        self.ready = []  # GoalQuery, in the order they became ready

    def configure(self, changes):
        """Take a live change of observation_wait ({name: value}, others ignored): requests
        from now on wait that long."""
        self.wait = float(changes.get('observation_wait', self.wait))

    def track(self, robot):
        """Start counting ``robot``'s processed views."""
        self.processed.setdefault(robot, 0)

    def add(self, robot, pose, want, ticket=None):
        """Queue a request of ``robot`` at ``pose`` once ``want`` of its views are processed;
        return its GoalQuery (ready at once when they are)."""
        query = GoalQuery(robot, pose, want, self.clock() + self.wait, ticket)
        if self.processed[robot] >= want:
            self._make_ready(query)
        else:
            query.waited = True
            self.waiting.append(query)
        return query

    def view_processed(self, robot):
        """Count one more processed view of ``robot``; the requests it waited for are ready."""
        self.processed[robot] += 1
        count = self.processed[robot]
        if not any(q.robot == robot and count >= q.want for q in self.waiting):
            return
        keep = []
        for query in self.waiting:
            if query.robot == robot and count >= query.want:
                self._make_ready(query)
            else:
                keep.append(query)
        self.waiting = keep

    def expire(self):
        """Make ready the requests that waited their time in vain (noted in their answer)."""
        if not self.waiting:
            return
        now = self.clock()
        keep = []
        for query in self.waiting:
            if now >= query.deadline:
                query.note = (f' (answered without waiting further for observation '
                              f'{query.want}: {self.processed[query.robot]} processed)')
                self._make_ready(query)
            else:
                keep.append(query)
        self.waiting = keep

    def take(self):
        """Return the ready requests (the next batch to answer), oldest first, and forget
        them."""
        batch, self.ready = self.ready, []
        return batch

    def _make_ready(self, query):
        first = not self.ready
        self.ready.append(query)
        if self.on_ready is not None:
            self.on_ready(query, first)
