"""The simulators of one process as a fleet, navigation by direct calls into them, and the
goal a simulator drives (Navigation: its handle, future and playback; settle: its outcome).

A container (ros/container.py) hosts several robots in one process. Their simulators
(nodes/diffdrive_sim.py) form a Fleet: one timer ticks every robot's motion and one /tf message
carries every robot's transforms. An explorer hosted in the same process drives its robot
through InProcessNavigation, which duck-types what the explorer uses of an rclpy ActionClient
(and LocalGoalHandle what it uses of a client's goal handle) while the simulator drives the goal
exactly as through its navigate_to_pose action (test/test_in_process_navigation.py).
"""

from action_msgs.msg import GoalStatus
from nav2_msgs.action import NavigateToPose
from rclpy.node import Node
from rclpy.task import Future
from tf2_msgs.msg import TFMessage

SUCCEEDED, ABORTED, CANCELED = 'succeeded', 'aborted', 'canceled'  # a goal's outcomes


class Navigation:
    """The goal being driven: its action handle (None for a goal_pose goal), the future its
    execute callback awaits, and the playback."""

    def __init__(self, seq, handle, future):
        self.seq = seq
        self.handle = handle
        self.future = future
        self.play = None
        self.start = 0.0  # [s] sim time at the start of the playback
        self.wall_start = 0.0  # [s] wall clock at the start
        self.route_m = 0.0

    def settle(self, outcome, message, code=None):
        """End the goal: (outcome, message) or, with an error code, (outcome, message, code)."""
        settle(self.future, outcome, message, code)


def settle(future, outcome, message, code=None):
    """Complete ``future`` (None: a goal_pose goal, nobody waits) with a goal's outcome."""
    if future is not None and not future.done():
        future.set_result((outcome, message) if code is None else (outcome, message, code))


class LocalGoalHandle:
    """One goal of InProcessNavigation: what the simulator's playback uses of an action's goal
    handle (is_cancel_requested, publish_feedback) and what the explorer uses of a client's
    (accepted, get_result_async, cancel_goal_async)."""

    def __init__(self, feedback_callback):
        self.accepted = False
        self.is_cancel_requested = False
        self._feedback = feedback_callback
        self._result = Future()

    def publish_feedback(self, feedback):
        if self._feedback is not None:
            self._feedback(NavigateToPose.Impl.FeedbackMessage(feedback=feedback))

    def finish(self, outcome, message, code=None):
        """The goal ended: its result as the action's get_result would give it (``code``: the
        error code of an abort, UNKNOWN when None)."""
        result = NavigateToPose.Result(error_msg=message)
        if outcome not in (SUCCEEDED, CANCELED):
            result.error_code = NavigateToPose.Result.UNKNOWN if code is None else code
        status = {SUCCEEDED: GoalStatus.STATUS_SUCCEEDED,
                  CANCELED: GoalStatus.STATUS_CANCELED}.get(outcome, GoalStatus.STATUS_ABORTED)
        self._result.set_result(NavigateToPose.Impl.GetResultService.Response(
            status=status, result=result))

    def get_result_async(self):
        return self._result

    def cancel_goal_async(self):
        """Ask for a cancel: the next tick stops the robot where it is (as the action's
        cancel_callback accepts every cancel)."""
        self.is_cancel_requested = True
        done = Future()
        done.set_result(None)
        return done


class InProcessNavigation:
    """NavigateToPose for an explorer hosted in the simulator's own process (a fleet): the goal,
    its feedback, its result and a cancel are calls into the simulator instead of DDS messages.

    rclpy has no intra-process communication: the action's messages of every goal (the goal and
    result requests and their answers, the status arrays, feedback at update_rate) were a large
    part of a process of simulated robots' Python time (``benchmarks/load.py --profile``; see
    docs/performance.md). The robot drives exactly as through the action
    (DiffDriveSimNode.local_goal: the same acceptance, preemption, playback, feedback and
    outcome; test/test_in_process_navigation.py, test/test_ros_fleet.py), publishes the same
    topics, and keeps serving navigate_to_pose to every other client. Duck-types what
    ExplorerNode uses of ActionClient.
    """

    def __init__(self, sim):
        self.sim = sim

    def server_is_ready(self):
        return True

    def wait_for_server(self, timeout_sec=None):
        return True

    def send_goal_async(self, goal, feedback_callback=None):
        sent = Future()
        sent.set_result(self.sim.local_goal(goal.pose, feedback_callback))
        return sent

    def destroy(self):
        pass


class Fleet:
    """The simulators of one process (a fleet): one timer ticks them all, one /tf message
    carries all their transforms.

    K robots in a process each with its own update_rate timer cost the executor K wake-ups
    (and K rebuilds of its wait set over every entity of the process) per period, and K /tf
    messages: the fleet costs one of each. Every robot keeps its own topics, frames and
    navigate_to_pose action server; what each publishes is what it would publish alone. A
    member is a DiffDriveSimNode: its ``step()`` returns its /tf transforms of now.
    """

    def __init__(self):
        self.sims = []
        self.timer = None
        self.tf_pub = None

    def navigation(self, action):
        """Return an InProcessNavigation to the fleet's simulator serving the fully qualified
        action name ``action`` (remappings applied), or None."""
        sim = next((s for s in self.sims
                    if s.resolve_topic_name('navigate_to_pose') == action), None)
        return None if sim is None else InProcessNavigation(sim)

    def add(self, sim):
        """Tick ``sim`` with the others (the first one's update_rate sets the period), from
        its construction: the fleet's timer is no member's, and ticks the active ones."""
        self.sims.append(sim)
        if self.timer is None:
            self.tf_pub = sim.tf_pub
            # rclpy's Node.create_timer: not a managed member's, which a cleanup destroys
            self.timer = Node.create_timer(sim, 1.0 / sim.params['update_rate'], self.tick)
        return self.timer

    def set_rate(self, rate):
        """A live update_rate change of any member changes the fleet's period."""
        owner = self.sims[0]
        self.timer.cancel()
        Node.destroy_timer(owner, self.timer)
        self.timer = Node.create_timer(owner, 1.0 / rate, self.tick)
        for sim in self.sims:
            sim.timer = self.timer

    def tick(self):
        transforms = []
        for sim in self.sims:
            if sim.is_active:  # a managed member ticks while active (ros/lifecycle.py)
                transforms.extend(sim.step())
        if transforms:
            self.tf_pub.publish(TFMessage(transforms=transforms))
