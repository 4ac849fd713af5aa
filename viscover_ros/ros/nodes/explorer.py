"""explorer: the paper's loop for one robot (run one per robot, in its namespace /robot_<i>).

    observe -> send -> ask for the next goal -> drive -> observe again, until the battery is spent

Calls       observe           viscover_interfaces/srv/Observe (camera_sim, or the robot's
                              observation_adapter): a view now; the answer gives the pose it was
                              taken from, the robot's localisation estimate then (what it asks
                              its next goal from), the odometer and how many views were sent
            next_goal         viscover_interfaces/srv/NextGoal: the robot's own at the
                              controller (/robot_<i>/next_goal), whose answers reach this robot
                              alone; /coverage/next_goal (the team's) while the own one is not
                              there (a robot that joins: its first request makes it)
            navigate_to_pose  nav2_msgs/action/NavigateToPose (diffdrive_sim, or a real robot's
                              nav2 bt_navigator), as nav2_simple_commander drives it: a goal,
                              its feedback, its result; cancelled when the explorer stops. A
                              simulator hosted in the same process (a fleet container) is
                              driven by direct calls instead, the same goal, feedback, result
                              and cancel (in_process_navigation; ros/fleet.py InProcessNavigation)
Serves      stop              viscover_interfaces/srv/Stop: stop the robot, saying why
Publishes   explorer_state    viscover_interfaces/ExplorerState (reliable, transient local),
                              repeated every
                              heartbeat_period unless a next_goal request went out within it
                              (either is the controller's sign that this explorer lives):
                              "running; observations N", then "stopped: <why>; observations N"

After a navigation that succeeded (or that was aborted after the robot moved, as a bump leaves
it), the explorer asks for a view and sends the count of views with its next request, so the
controller answers with the robot's own latest view fused. A goal that navigate_to_pose rejects
or aborts, or on which the robot makes no progress for stuck_timeout (it is then cancelled), is
reported as failed in the next request, which blacklists it. A request that times out (the
controller is away) is retried with exponential backoff. The node ends (status 0) when the robot
stops: battery spent (driving and turning, turn_energy) or too short for any goal, no candidate
left, max_steps goals, too many failed goals in a row, or a stop request (the stop service,
SIGINT, SIGTERM); its last explorer_state says why, once the coverage controller has it
(bounded wait).

With signing on (the default; key_file: this robot's key) its requests and states are signed
and an answer is taken only when the controller signed it for this very request (another is
treated as no answer: the request is sent again); a stop request must be signed with this
robot's key (the launcher's are) or it is refused (ros/signing.py).
"""

import math
import threading
import time

from action_msgs.msg import GoalStatus
from nav2_msgs.action import NavigateToPose
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.task import Future

from viscover_interfaces.msg import ExplorerState
from viscover_interfaces.srv import NextGoal, Observe, Stop
from viscover_ros.core.costs import energy_used
from viscover_ros.ros import convert, signing
from viscover_ros.ros.graph import matched_all, ViscoverNode
from viscover_ros.ros.lifecycle import INACTIVE
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.qos import LATCHED, NEXT_GOAL
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.storage import StorageReport
from viscover_ros.runs.files import csv_text, REQUEST_LOG_HEADER
from viscover_ros.util import atomic
from viscover_ros.util.errors import ConfigError

MAX_FAILED = 5  # failed goals in a row before the robot gives up
BACKOFF_MAX = 8.0  # [s] longest wait between retries of a request
POLL = 0.5  # [s] how often blocking waits re-check for a stop
INACTIVE_RETRY = 0.5  # [s] between two requests to a controller that is not active
FIRST_CALL_TIMEOUT = 5.0  # [s] the first call to a service (see call_with_retry)
FINAL_ACK_TIMEOUT = 10.0  # [s] at most this long for the controller to take the last state
DISCOVERY_GRACE = 3.0  # [s] a robot stopped before it met the controller waits this for it
TEAM_NEXT_GOAL = '/coverage/next_goal'  # the team's next_goal service (see ready_client)
READY_TRUST = 1.0  # [s] a service that answered this recently is called without a graph query
CANCEL_TIMEOUT = 3.0  # [s] for a cancelled goal's result
MOVED = 1e-6  # [m, rad] feedback poses this far from the start: the robot moved
EPS = 1e-9  # [m]
SUCCEEDED, FAILED, STOPPING = 'succeeded', 'failed', 'stopping'
IN_PROCESS = 'drives the simulator in its process by direct calls (in_process_navigation)'


def heartbeat_due(now, last_request, period):
    """Return whether explorer_state is to be repeated at ``now`` [s]: not when a next_goal
    request went out within the last ``period`` [s] (``last_request``, -inf for none).

    The controller takes a request as a sign of life too, and each carries the count of views
    sent; at 64 robots the heartbeats were a share of the robots' processes' Python time worth
    saving (benchmarks/load.py --profile: docs/measurements/2026-12-16-team-scale-phase-3.md),
    each also taken by the controller, the launcher and the recorder.
    """
    return now - last_request >= period


def trusted(now, answered, window=READY_TRUST):
    """Return whether a service whose last answer came at ``answered`` [s, steady clock; None
    for never] is called at ``now`` [s] without asking the graph whether it is there: within
    ``window`` [s] of that answer."""
    return answered is not None and now - answered < window


class ExplorerNode(ViscoverNode):
    """Drives one robot through the coverage loop (in its own thread)."""

    def __init__(self, fleet=None, **kwargs):
        super().__init__('explorer', **kwargs)
        self.fleet = fleet  # the simulators of this process (a container), if any
        self.local_nav = None  # an InProcessNavigation to this robot's simulator
        self.params = p = declare_parameters(self, 'explorer', apply=self.apply_parameters)
        self.robot = p['robot_id']
        self.frame = p['map_frame']
        self.signing = signing.TeamSigning.from_params(p)
        if not self.signing.holds(self.robot):
            raise ConfigError(f'{p["key_file"]}: holds no key of robot {self.robot}')
        self.group = ReentrantCallbackGroup()
        self.state = 'running; observations 0'
        self.state_pub = self.create_publisher(ExplorerState, 'explorer_state', LATCHED)
        # request_log not written: said (signed with the robot's key), not fatal
        self.storage = StorageReport(self, self.signing, self.robot)
        self.observe_client = self.create_client(Observe, 'observe', callback_group=self.group)
        self.goal_client = self.create_client(NextGoal, 'next_goal', qos_profile=NEXT_GOAL,
                                              callback_group=self.group)
        self.team_client = self.create_client(NextGoal, TEAM_NEXT_GOAL, qos_profile=NEXT_GOAL,
                                              callback_group=self.group)
        self.goal_clients = (self.goal_client, self.team_client)  # the first one there
        self.nav = ActionClient(self, NavigateToPose, 'navigate_to_pose',
                                callback_group=self.group)
        self.create_service(Stop, 'stop', self.stop_callback, callback_group=self.group)
        self.heartbeat = self.create_timer(p['heartbeat_period'], self.heartbeat_callback,
                                           callback_group=self.group)
        self.stop_requested = threading.Event()
        self.stop_reason = ''
        self.done = Future()  # completed when the robot has stopped: the process may end
        self.reason = ''
        self.sent = 0  # views of this robot published so far (the observer says)
        self.calls = []  # next_goal calls, as REQUEST_LOG_HEADER
        self.answered_once = set()  # clients that got an answer at least once
        self.answered_at = {}  # client: [s, steady clock] its last answer
        self.feedback = None  # (time [s, steady clock], pose (x, y, yaw)) of the last change
        self.active_goal = None  # the ClientGoalHandle being driven
        self.controller_seen = False  # the controller has followed explorer_state
        self.last_request = -math.inf  # [s, steady clock] the last next_goal request sent
        self.thread = threading.Thread(target=self.loop, name='explorer', daemon=True)
        self.thread.start()

    # ---------------------------------------------------------------- state and stopping

    def apply_parameters(self, changed):
        if 'heartbeat_period' in changed:
            self.heartbeat.cancel()
            self.destroy_timer(self.heartbeat)
            self.heartbeat = self.create_timer(changed['heartbeat_period'],
                                               self.heartbeat_callback,
                                               callback_group=self.group)

    def heartbeat_callback(self):
        """Repeat explorer_state, unless a next_goal request (the controller's other sign of
        life, carrying the count of views) went out within the last heartbeat_period."""
        if heartbeat_due(time.monotonic(), self.last_request, self.params['heartbeat_period']):
            self.send_state()
        if not self.controller_seen and matched_all(self, self.state_pub, 'coverage_controller'):
            self.controller_seen = True

    def send_state(self):
        """Publish explorer_state (signed)."""
        self.state_pub.publish(self.signing.sign(
            ExplorerState(robot_id=self.robot, state=self.state), self.robot))

    def publish_state(self, text):
        self.state = text
        self.send_state()
        self.get_logger().info(f'robot {self.robot}: {text}')

    def stop_callback(self, request, response):
        """Stop: cancel the goal, say why; the node ends once the controller has heard it.
        A request not signed with this robot's key is refused."""
        why = self.signing.check(request, signing.STOP, self.robot)
        if why is None and int(request.robot_id) != self.robot:
            why = f'robot_id {request.robot_id}'
        if why is not None:
            self.get_logger().warning(f'robot {self.robot}: stop request refused: {why}',
                                      throttle_duration_sec=5.0)
            response.success = False
            response.message = f'refused: {why} (signed team traffic)'
            return response
        self.request_stop(request.reason or 'stop requested')
        response.success = True
        response.message = f'robot {self.robot} stopping: {self.stop_reason}'
        return response

    def request_stop(self, reason):
        """Ask the loop to stop for ``reason`` (the stop service, SIGINT, SIGTERM)."""
        if not self.stop_requested.is_set():
            self.stop_reason = reason
            self.stop_requested.set()

    def alive(self):
        return self.context.ok() and not self.stop_requested.is_set()

    # ---------------------------------------------------------------- calls

    def wait_future(self, future, timeout):
        """Return True once ``future`` is done, False after ``timeout`` or at a stop request."""
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        end = time.monotonic() + timeout
        while self.alive():
            left = end - time.monotonic()
            if left <= 0:
                return False
            if done.wait(min(POLL, left)):
                return True
        return future.done()

    def call(self, client, request, timeout):
        """Call a service and return the response, or None after ``timeout`` or at a stop.
        A NextGoal request is signed afresh for each call, and its answer taken only when the
        controller signed it for this request."""
        signed = isinstance(request, NextGoal.Request)
        if signed:
            self.signing.sign(request, self.robot)
        future = client.call_async(request)
        if not self.wait_future(future, timeout):
            client.remove_pending_request(future)
            return None
        resp = future.result()
        why = self.signing.check(resp, signing.ANSWER, self.robot, signing.mac_of(request)) \
            if signed else None
        if why is not None:
            self.get_logger().warning(f'robot {self.robot}: next_goal answer dropped: {why} '
                                      f'(not signed by the controller for this request)',
                                      throttle_duration_sec=5.0)
            return None
        return resp

    def ready_client(self, clients, timeout=POLL):
        """Return the first of ``clients`` if its service is there within ``timeout``, else the
        first of the others whose service is (None if none is).

        A first client that answered within READY_TRUST is taken without asking the graph:
        with 64 robots in the graph the two queries per goal (rmw's graph cache, under its lock)
        were a large share of a robots process's Python time (benchmarks/load.py --profile:
        docs/measurements/2026-12-16-team-scale-phase-6.md).
        A service gone since is found by the call's timeout: a call that went unanswered ends
        its client's trust, and the graph is asked again.
        """
        if trusted(time.monotonic(), self.answered_at.get(clients[0])):
            return clients[0]
        # one graph query when the service is there (wait_for_service makes two)
        if clients[0].service_is_ready() or clients[0].wait_for_service(timeout_sec=timeout):
            return clients[0]
        return next((c for c in clients[1:] if c.service_is_ready()), None)

    def call_with_retry(self, clients, request, what):
        """Call the first of ``clients`` (one, or a tuple in order of preference) whose service
        is there until answered, backing off exponentially; None only at a stop.

        The first call to a service gets a short timeout: DDS may drop the response of a call
        made just after the service was discovered (its response writer not yet matched to this
        client), and that loss should cost seconds, not request_timeout.
        """
        clients = clients if isinstance(clients, tuple) else (clients,)
        delay = 0.25
        attempt = 0
        while self.alive():
            client = self.ready_client(clients)
            if client is not None:
                attempt += 1
                timeout = self.params['request_timeout']
                if client not in self.answered_once and attempt == 1:
                    timeout = min(timeout, FIRST_CALL_TIMEOUT)
                t0 = time.monotonic()
                if clients is self.goal_clients:
                    self.last_request = t0
                resp = self.call(client, request, timeout)
                if resp is None and not self.alive():
                    return None  # cut short by a stop: neither timed out nor lost
                if clients is self.goal_clients:
                    self.calls.append((time.time(), time.monotonic() - t0, resp is not None,
                                       attempt))
                if resp is not None:
                    self.answered_once.add(client)
                    self.answered_at[client] = time.monotonic()
                    return resp
                self.answered_at.pop(client, None)
                self.get_logger().warning(f'robot {self.robot}: {what} timed out; retrying in '
                                          f'{delay:.2f} s', throttle_duration_sec=5.0)
            self.stop_requested.wait(delay)
            delay = min(2 * delay, BACKOFF_MAX)
        return None

    def observe(self):
        """Take a view now; return the Observe response (None at a stop)."""
        while self.alive():
            resp = self.call_with_retry(self.observe_client, Observe.Request(), 'observe')
            if resp is None:
                return None
            if resp.success:
                self.sent = max(self.sent, int(resp.observations_sent))
                self.state = f'running; observations {self.sent}'
                return resp
            self.get_logger().info(f'robot {self.robot}: observe: {resp.message}',
                                   throttle_duration_sec=5.0)
            self.stop_requested.wait(POLL)
        return None

    # ---------------------------------------------------------------- navigation

    def feedback_callback(self, msg):
        try:
            pose = convert.planar_pose(msg.feedback.current_pose.pose)
        except convert.MessageError:
            return
        last = self.feedback
        if last is None or _moved(last[1], pose):
            self.feedback = (time.monotonic(), pose)

    def navigation(self):
        """Return what drives the robot: the simulator hosted in this process (a fleet) through
        direct calls when in_process_navigation allows, else the navigate_to_pose client."""
        if self.local_nav is None and self.fleet is not None and \
                self.params['in_process_navigation']:
            self.local_nav = self.fleet.navigation(self.resolve_topic_name('navigate_to_pose'))
            if self.local_nav is not None:
                self.get_logger().info(f'robot {self.robot}: {IN_PROCESS}')
        return self.local_nav or self.nav

    def navigate(self, goal, start):
        """Drive to PoseStamped ``goal`` through navigate_to_pose, from pose ``start``.

        Returns (outcome, message, moved): outcome SUCCEEDED, FAILED (rejected, aborted, or
        cancelled for no progress within stuck_timeout) or STOPPING (a stop request: the goal
        was cancelled); moved tells whether the robot left ``start``.
        """
        nav = self.navigation()
        while self.alive() and not (nav.server_is_ready() or
                                    nav.wait_for_server(timeout_sec=POLL)):
            self.get_logger().info(f'robot {self.robot}: waiting for navigate_to_pose',
                                   throttle_duration_sec=10.0)
        if not self.alive():
            return STOPPING, 'stopped', False
        request = NavigateToPose.Goal()
        request.pose = goal
        self.feedback = (time.monotonic(), start)
        sent = nav.send_goal_async(request, feedback_callback=self.feedback_callback)
        if not self.wait_future(sent, self.params['request_timeout']):
            return (STOPPING, 'stopped', False) if not self.alive() else (
                FAILED, 'navigate_to_pose did not answer the goal', False)
        handle = sent.result()
        if not handle.accepted:
            return FAILED, 'rejected by navigate_to_pose', False
        self.active_goal = handle
        result = handle.get_result_async()
        outcome = None
        while outcome is None:
            if self.wait_future(result, POLL):
                break
            if not self.alive():
                outcome = STOPPING, 'stopped'
            elif time.monotonic() - self.feedback[0] > self.params['stuck_timeout']:
                self.get_logger().warning(f'robot {self.robot}: no motion for '
                                          f'{self.params["stuck_timeout"]:.0f} s: goal cancelled')
                outcome = FAILED, f'stuck: no motion for {self.params["stuck_timeout"]} s'
        if outcome is not None:
            self.cancel_goal()
        self.active_goal = None
        moved = _moved(start, self.feedback[1])
        if outcome is not None:
            return outcome[0], outcome[1], moved
        res = result.result()
        if res.status == GoalStatus.STATUS_SUCCEEDED:
            return SUCCEEDED, '', moved
        kind = {GoalStatus.STATUS_ABORTED: 'aborted',
                GoalStatus.STATUS_CANCELED: 'cancelled'}.get(res.status, f'status {res.status}')
        return FAILED, res.result.error_msg or kind, moved

    def cancel_goal(self):
        """Cancel the goal being driven and wait (bounded) for it to end."""
        handle = self.active_goal
        if handle is None:
            return
        future = handle.cancel_goal_async()
        end = time.monotonic() + CANCEL_TIMEOUT
        while not future.done() and time.monotonic() < end and self.context.ok():
            time.sleep(0.02)
        result = handle.get_result_async()
        while not result.done() and time.monotonic() < end and self.context.ok():
            time.sleep(0.02)

    # ---------------------------------------------------------------- the loop

    def loop(self):
        """The coverage loop; completes ``done`` when the robot stops."""
        reason = None
        try:
            reason = self._loop()
        except Exception as exc:  # a bug must not leave the process hanging
            self.get_logger().error(f'robot {self.robot}: explorer failed: {exc!r}')
            reason = f'error: {exc!r}'
        finally:
            try:
                if reason is None:
                    reason = self.stop_reason or 'shutdown'
                self.cancel_goal()
                self.finish(reason)
            except Exception as exc:  # the context went away first: nothing more to say
                self.get_logger().warning(f'robot {self.robot}: final state not sent: {exc!r}')
            self._write_calls()
            self.reason = reason
            self.done.set_result(reason)

    def finish(self, reason):
        """Publish the last state, and tell the coverage controller (bounded).

        The last next_goal request carries ``stopped``: its answer confirms that the controller
        has the reason (and has checkpointed it), so a controller restarting meanwhile learns
        that the robot stopped rather than finding its explorer gone. A robot stopped before
        it has met the controller (still in discovery: a run interrupted at its start) tells it
        too if the controller's service appears within DISCOVERY_GRACE; a controller that is
        not there at all (an explorer started alone), or that has left the graph (a graph
        stopped controller-first), is not waited for: the robot stops at once, its last state
        saying why, and a warning that the stop is not confirmed.
        """
        self.publish_state(f'stopped: {reason}; observations {self.sent}')
        if not self.answered_once.intersection(self.goal_clients) and not self.controller_seen \
                and self.ready_client(self.goal_clients, DISCOVERY_GRACE) is None:
            return
        req = NextGoal.Request(robot_id=self.robot, observations_sent=self.sent,
                               stopped=reason)
        req.pose.header.frame_id = self.frame
        req.pose.pose.orientation.w = 1.0
        end = time.monotonic() + min(self.params['request_timeout'], FINAL_ACK_TIMEOUT)
        delay = 0.25
        while self.context.ok() and time.monotonic() < end:
            # the graph, not the trust of a recent answer (ready_client): a controller gone
            # would cost each explorer request_timeout here for an answer that cannot come
            if not any(c.service_is_ready() for c in self.goal_clients):
                self.get_logger().warning(
                    f'robot {self.robot}: stopped ({reason}); the coverage controller is not in '
                    f'the graph, so the stop is not confirmed')
                return
            client = self.ready_client(self.goal_clients)
            if client is not None:
                future = client.call_async(self.signing.sign(req, self.robot))
                done = threading.Event()
                future.add_done_callback(lambda _: done.set())
                if done.wait(max(min(FIRST_CALL_TIMEOUT, end - time.monotonic()), 0.0)):
                    return
                client.remove_pending_request(future)
            time.sleep(delay)
            delay = min(2 * delay, BACKOFF_MAX)
        self.get_logger().warning(f'robot {self.robot}: the controller did not confirm that '
                                  f'it has the stop')

    def _write_calls(self):
        path = self.params['request_log']
        if path:
            try:
                atomic.write_text(path, csv_text(REQUEST_LOG_HEADER, self.calls))
            except OSError as exc:  # a full disk must not take the robot down
                self.storage.failed(exc, path, 'request log not written; the robot goes on')

    def _loop(self):
        """Return why the robot stopped, or None when asked to stop."""
        self.publish_state(self.state)
        view = self.observe()  # the first view, from the start pose
        moves = failures = 0
        failed = None
        while view is not None and self.alive():
            spent = energy_used(view.distance_m, view.turning_rad, self.params['turn_energy'])
            if spent >= self.params['max_travel'] - EPS:
                return 'battery'
            if moves >= self.params['max_steps']:
                return 'max_steps'
            pose = convert.planar_pose(view.estimate.pose)
            req = NextGoal.Request()
            req.robot_id = self.robot
            # the robot asks from where it believes it is (its localisation estimate)
            req.pose = convert.pose_stamped(*pose, self.frame, self.get_clock().now().to_msg())
            req.observations_sent = self.sent
            if failed is not None:
                req.previous_goal_failed = True
                req.failed_goal = failed[0]
                req.previous_goal_failure = failed[1]
            resp = self.call_with_retry(self.goal_clients, req, 'next_goal')
            if resp is None:
                return None
            if not resp.success and resp.message.startswith(INACTIVE):
                # a controller brought up but not active yet, or paused (lifecycle): ask again
                self.get_logger().info(f'robot {self.robot}: next_goal: {resp.message}; '
                                       f'asking again', throttle_duration_sec=5.0)
                self.stop_requested.wait(INACTIVE_RETRY)
                continue
            if not resp.success:
                # the controller refuses a robot whose battery affords no goal (core.planner
                # NO_BATTERY) with a message naming the battery: it stopped by battery
                if 'battery:' in resp.message:
                    return 'battery'
                if 'no_gain:' in resp.message:  # core.planner NO_GAIN (negative_utility: stop)
                    return 'no_gain'
                return f'no goal: {resp.message}'
            g = resp.goal.pose.position
            # debug: a line per goal cost a robots process measurably (rclpy's logger walks the
            # stack: docs/measurements/2026-12-16-team-scale-phase-5.md); every goal is in the
            # run's decisions.csv
            self.get_logger().debug(f'robot {self.robot}: goal ({g.x:.1f}, {g.y:.1f}), '
                                   f'utility {resp.utility:.2f}, reward {resp.reward:.2f}, '
                                   f'move cost {resp.move_cost:.2f}')
            outcome, message, moved = self.navigate(resp.goal, pose)
            if outcome == STOPPING:
                return None
            if outcome == SUCCEEDED:
                failures, failed = 0, None
            elif message.startswith('battery'):
                return 'battery'
            else:
                self.get_logger().info(f'robot {self.robot}: goal failed: {message}')
                failures += 1
                if failures >= MAX_FAILED:
                    return 'stuck' if message.startswith('stuck') else 'unreachable'
                failed = (resp.goal, message)
            if outcome == SUCCEEDED or moved:
                moves += 1
                view = self.observe()
        return None

    def close(self):
        """Stop the loop thread and wait for it (before the context goes away)."""
        self.request_stop(self.stop_reason or 'shutdown')
        self.thread.join(timeout=FINAL_ACK_TIMEOUT)

    def teardown(self):
        """Destroy the action client (spin_nodes, under its teardown watchdog)."""
        self.nav.destroy()


def _moved(a, b):
    """Return True when planar poses a and b (x, y, yaw) differ by more than MOVED."""
    return (math.hypot(a[0] - b[0], a[1] - b[1]) > MOVED
            or abs(math.remainder(a[2] - b[2], 2 * math.pi)) > MOVED)


def main(args=None):
    """Run the explorer node."""
    return spin_node(ExplorerNode, args, threads=3)


if __name__ == '__main__':
    raise SystemExit(main())
