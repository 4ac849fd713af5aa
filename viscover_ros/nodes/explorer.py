"""explorer: the paper's loop for one robot (run one per robot, in its namespace /robot_<i>).

    observe -> send -> ask for the next goal -> drive -> observe again, until the battery is spent

Calls       observe           std_srvs/Trigger (camera_sim: the first view, at the start pose)
            next_goal         viscover_interfaces/NextGoal (remap to /coverage/next_goal)
Publishes   goal_pose         geometry_msgs/PoseStamped (reliable, transient local) to the sim
            explorer_state    std_msgs/String (transient local): running, or stopped: <why>
Subscribes  nav_status        viscover_interfaces/NavStatus (pose, odometer, arrival)
            observations_sent std_msgs/UInt32 (camera_sim's count of this robot's views)

A goal on which the robot makes no progress for stuck_timeout is abandoned and blacklisted like
an unreachable one. After an arrival the camera simulator observes on its own; the explorer
sends the camera's count of views with every request, so the controller answers with the robot's
own latest view fused. A request that times out (the controller is away) is retried
with exponential backoff; a goal the robot cannot reach is reported in the next request, which
blacklists it. The node exits (status 0) when the robot stops: battery spent or too short for the
next route, no candidate left, max_steps goals, or too many unreachable goals in a row.
"""

import threading
import time

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.task import Future
from rclpy.node import Node
from std_msgs.msg import String, UInt32
from std_srvs.srv import Trigger

from geometry_msgs.msg import PoseStamped
from viscover_interfaces.msg import NavStatus
from viscover_interfaces.srv import NextGoal

from viscover_ros import convert
from viscover_ros.core import atomic
from viscover_ros.runio import csv_text
from viscover_ros.nodes.common import (declare_parameters, LATCHED, matched_all, spin_node,
                                       STATUS, Waiter)

TERMINAL = (NavStatus.SUCCEEDED, NavStatus.ABORTED, NavStatus.REJECTED)
STUCK = object()  # wait_arrival's answer when the robot stopped making progress
MAX_UNREACHABLE = 5  # unreachable goals in a row before the robot gives up
BACKOFF_MAX = 8.0  # [s] longest wait between retries of a request
POLL = 0.5  # [s] how often blocking waits re-check for shutdown
FIRST_CALL_TIMEOUT = 5.0  # [s] the first call to a service (see call_with_retry)


class ExplorerNode(Node):
    """Drives one robot through the coverage loop (in its own thread)."""

    def __init__(self, **kwargs):
        super().__init__('explorer', **kwargs)
        self.params = p = declare_parameters(self, 'explorer')
        self.robot = p['robot_id']
        self.frame = p['map_frame']
        self.group = ReentrantCallbackGroup()
        self.status = None
        self.waiter = Waiter()
        # transient local: a recorder that matched late still gets the goals (the simulator
        # subscribes volatile, so it never replays an old goal)
        self.goal_pub = self.create_publisher(PoseStamped, 'goal_pose', STATUS)
        self.state_pub = self.create_publisher(String, 'explorer_state', LATCHED)
        self.create_subscription(NavStatus, 'nav_status', self.status_callback, STATUS,
                                 callback_group=self.group)
        self.create_subscription(UInt32, 'observations_sent', self.sent_callback, LATCHED,
                                 callback_group=self.group)
        self.observe_client = self.create_client(Trigger, 'observe', callback_group=self.group)
        self.goal_client = self.create_client(NextGoal, 'next_goal', callback_group=self.group)
        self.stopped = threading.Event()
        self.done = Future()  # completed when the robot has stopped: the process may end
        self.reason = ''
        self.sent = 0  # observations the camera says it has published for this robot
        self.calls = []  # (wall time [s], latency [s], answered, attempt) of next_goal calls
        self.answered_once = set()  # clients that got an answer at least once
        self.thread = threading.Thread(target=self.loop, name='explorer', daemon=True)
        self.thread.start()

    def status_callback(self, msg):
        """Keep the latest navigation status."""
        self.status = msg
        self.waiter.notify()

    def sent_callback(self, msg):
        """Keep the camera's count of this robot's observations (it is what the controller must
        have fused before it answers; counting here would miss views of a retried request)."""
        self.sent = max(self.sent, int(msg.data))
        self.waiter.notify()

    def wait_sent(self, at_least, timeout):
        """Wait until the camera has published ``at_least`` observations; False on timeout."""
        deadline = time.monotonic() + timeout
        while self.alive() and time.monotonic() < deadline:
            if self.waiter.wait_for(lambda: self.sent >= at_least, POLL):
                return True
        return self.sent >= at_least

    def publish_state(self, text):
        self.state_pub.publish(String(data=text))
        self.get_logger().info(f'robot {self.robot}: {text}')

    def alive(self):
        return self.context.ok() and not self.stopped.is_set()

    def call(self, client, request, timeout):
        """Call a service and return the response, or None after ``timeout`` or at shutdown."""
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        waited = 0.0
        while waited < timeout and self.alive():
            if done.wait(min(POLL, timeout - waited)):
                return future.result()
            waited += POLL
        client.remove_pending_request(future)
        return None

    def call_with_retry(self, client, request, what):
        """Call until answered, backing off exponentially; None only at shutdown.

        The first call to a service gets a short timeout: DDS may drop the response of a call
        made just after the service was discovered (its response writer not yet matched to this
        client), and that loss should cost seconds, not request_timeout.
        """
        delay = 0.25
        attempt = 0
        first = client not in self.answered_once
        while self.alive():
            if client.wait_for_service(timeout_sec=POLL):
                attempt += 1
                timeout = self.params['request_timeout']
                if first and attempt == 1:
                    timeout = min(timeout, FIRST_CALL_TIMEOUT)
                t0 = time.monotonic()
                resp = self.call(client, request, timeout)
                if client is self.goal_client:
                    self.calls.append((time.time(), time.monotonic() - t0, resp is not None,
                                       attempt))
                if resp is not None:
                    self.answered_once.add(client)
                    return resp
                self.get_logger().warning(f'robot {self.robot}: {what} timed out; retrying in '
                                          f'{delay:.2f} s', throttle_duration_sec=5.0)
            self.stopped.wait(delay)
            delay = min(2 * delay, BACKOFF_MAX)
        return None

    def wait_status(self, predicate):
        """Block until the latest status satisfies predicate; None at shutdown."""
        while self.alive():
            if self.waiter.wait_for(lambda: self.status is not None and predicate(self.status),
                                    POLL):
                return self.status
        return None

    def wait_arrival(self, seq):
        """Return the final status of goal ``seq``; STUCK when the robot does not move for
        stuck_timeout (a frozen robot, a goal that never reached the simulator); None at
        shutdown."""
        last, since = None, time.monotonic()
        while self.alive():
            if self.waiter.wait_for(lambda: self.status is not None and
                                    self.status.goal_seq >= seq and
                                    self.status.status in TERMINAL, POLL):
                return self.status
            s = self.status
            odo = (s.distance_m, s.turning_rad, s.goal_seq)
            if odo != last:
                last, since = odo, time.monotonic()
            elif time.monotonic() - since > self.params['stuck_timeout']:
                return STUCK
        return None

    def stop(self, reason):
        self.reason = reason
        self.publish_state(f'stopped: {reason}; observations {self.sent}')

    def loop(self):
        """The coverage loop; completes ``done`` when the robot stops."""
        try:
            self._loop()
        except Exception as exc:  # a bug must not leave the process hanging
            self.get_logger().error(f'robot {self.robot}: explorer failed: {exc!r}')
            self.reason = f'error: {exc!r}'
        finally:
            self.stopped.set()
            self._write_calls()
            self.done.set_result(self.reason)

    def _write_calls(self):
        if self.params['request_log']:
            atomic.write_text(self.params['request_log'], csv_text(
                ('wall_time_s', 'latency_s', 'answered', 'attempt'), self.calls))

    def _loop(self):
        self.publish_state('running')
        status = self.wait_status(lambda s: True)
        if status is None:
            return
        # goals must reach the simulator (and a recorder) from the first one on
        deadline = self.get_clock().now().nanoseconds + int(self.params['request_timeout'] * 1e9)
        while self.alive() and not matched_all(self, self.goal_pub, 'diffdrive_sim'):
            if self.get_clock().now().nanoseconds > deadline:
                self.get_logger().warning(f'robot {self.robot}: goal_pose not matched yet')
                break
            self.stopped.wait(0.05)
        while self.alive():  # the first view, from the start pose
            resp = self.call_with_retry(self.observe_client, Trigger.Request(), 'observe')
            if resp is None:
                return
            if resp.success:
                break
            self.stopped.wait(POLL)
        self.wait_sent(1, self.params['request_timeout'])
        moves = 0
        unreachable = 0
        failed = None
        eps = 1e-9
        while self.alive():
            status = self.status
            if status.distance_m >= self.params['max_travel'] - eps:
                return self.stop('battery')
            if moves >= self.params['max_steps']:
                return self.stop('max_steps')
            req = NextGoal.Request()
            req.robot_id = self.robot
            # the robot asks from where it believes it is (its localisation estimate)
            req.pose = convert.pose_stamped(*convert.planar_pose(status.estimate), self.frame,
                                            self.get_clock().now().to_msg())
            req.observations_sent = self.sent
            if failed is not None:
                req.previous_goal_failed = True
                req.failed_goal = failed[0]
                req.previous_goal_failure = failed[1]
            resp = self.call_with_retry(self.goal_client, req, 'next_goal')
            if resp is None:
                return
            if not resp.success:
                # the controller refuses a robot whose battery affords no goal (core.planner
                # NO_BATTERY) with a message naming the battery: it stopped by battery
                if 'battery:' in resp.message:
                    return self.stop('battery')
                return self.stop(f'no goal: {resp.message}')
            seq = status.goal_seq + 1
            before = self.sent
            g = resp.goal.pose.position
            self.get_logger().info(f'robot {self.robot}: goal {seq} ({g.x:.1f}, {g.y:.1f}), '
                                   f'utility {resp.utility:.2f}, reward {resp.reward:.2f}, '
                                   f'move cost {resp.move_cost:.2f}')
            self.goal_pub.publish(resp.goal)
            done = self.wait_arrival(seq)
            if done is None:
                return
            if done is STUCK:
                self.get_logger().warning(f'robot {self.robot}: no motion for '
                                          f'{self.params["stuck_timeout"]:.0f} s on goal {seq}: '
                                          f'abandoned')
                unreachable += 1
                if unreachable >= MAX_UNREACHABLE:
                    return self.stop('stuck')
                failed = (resp.goal, f'stuck: no motion for {self.params["stuck_timeout"]} s')
                continue
            if done.status == NavStatus.REJECTED:
                if done.message.startswith('battery'):
                    return self.stop('battery')
                unreachable += 1
                if unreachable >= MAX_UNREACHABLE:
                    return self.stop('unreachable')
                failed = (resp.goal, done.message)
                continue
            unreachable = 0
            failed = None
            moves += 1
            # camera_sim observes on arrival: wait for its count to move on (bounded)
            self.wait_sent(before + 1, self.params['request_timeout'])

    def close(self):
        """Stop the loop thread and wait for it (before the context goes away)."""
        self.stopped.set()
        self.thread.join(timeout=5.0)


def main(args=None):
    """Run the explorer node."""
    return spin_node(ExplorerNode, args, threads=2)


if __name__ == '__main__':
    raise SystemExit(main())
