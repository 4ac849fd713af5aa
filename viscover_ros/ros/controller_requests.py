"""The coverage controller node's next_goal services: requests taken, queued and answered.

coverage/next_goal serves any robot (one not in the team joins with its request), and each robot
of the team has its own robot_<i>/next_goal: DDS delivers a service's answers to every client
of it (the client drops those not its own), so with one service for the team each answer went
to every robot's client. A request's pose is put in map_frame first: at once when it is there,
else through TF at its stamp (0: the latest; ros/tf.py PoseTransformer, whose listener the first
such request makes), within REQUEST_TF_TIMEOUT. A request is answered at once when it is
refused (a robot that cannot join, an empty frame_id, a pose TF cannot put in map_frame, each
with the reason) or says that its robot stopped; otherwise it waits in the queue
(core/requests.py) until its robot's latest view is
processed, and the requests that are ready together are answered in one
CoverageController.next_goals pass, each answer sent as soon as it is decided. The services are
answered later (rclpy_ext.DeferredService): no coroutine waits in the executor, which goes on
taking views meanwhile. Where each request's time goes is noted (ros/request_timing.py).
"""

from dataclasses import dataclass

from viscover_interfaces.srv import NextGoal
from viscover_ros.core import plausibility
from viscover_ros.core.controller import TeamFull, UnknownRobot
from viscover_ros.core.planner import NO_BATTERY, NO_GAIN
from viscover_ros.ros import convert, signing
from viscover_ros.ros.answers import Answers
from viscover_ros.ros.lifecycle import INACTIVE
from viscover_ros.ros.qos import NEXT_GOAL
from viscover_ros.ros.rclpy_ext import DeferredService
from viscover_ros.ros.tf import PoseTransformer

# [s] a request's pose in another frame waits this long for TF (the listener is made by the first
# such request; its subscription is matched and fills within about a second)
REQUEST_TF_TIMEOUT = 2.0


@dataclass
class Ticket:
    """What a waiting request is answered with: the request, the service it came on and its
    call (DeferredService), and the clock of its phases (request_timing.RequestPhases)."""

    request: object
    service: DeferredService
    call: object
    phases: object


class GoalRequests:
    """The node's next_goal services and the answers to their requests (see the module).

    node: the CoverageControllerNode: its lock, ctrl, team, queue, record, outputs, timing,
    join, heard_from and state_callback; group: the callback group of the services.
    """

    def __init__(self, node, group):
        self.node = node
        self.group = group
        self.answers = Answers(node)  # next_goal answers, sent again when DDS drops one
        self.own = {}  # robot -> its own next_goal service (robot_<i>/next_goal)
        self.team_service = None
        self.guard = None
        self.poses = PoseTransformer(node, node.frame, REQUEST_TF_TIMEOUT, group)

    def serve(self):
        """Create coverage/next_goal, and the guard condition that answers the ready requests
        together once the executor has taken what was ready with them."""
        self.team_service = self._service('coverage/next_goal')
        self.guard = self.node.create_guard_condition(self.answer_ready,
                                                      callback_group=self.group)

    def serve_robot(self, robot):
        """Create robot ``robot``'s own next_goal service (a decentralised robot's node, in
        the robot's namespace: ``next_goal``)."""
        name = 'next_goal' if self.node.peer_robot is not None else f'robot_{robot}/next_goal'
        self.own[robot] = self._service(name, robot)

    def _service(self, name, own=None):
        """Return a next_goal service, answered when its request is ready (``answer``). own:
        the robot whose own service it is, or None."""
        return DeferredService(self.node, NextGoal, name,
                               lambda request, call: self.next_goal_callback(request, call, own),
                               self.answers, qos_profile=NEXT_GOAL, callback_group=self.group)

    def answer(self, service, call, response, request=None):
        """Send a next_goal answer (again if DDS drops it, see answers.Answers), signed with
        the key of ``request``'s robot and bound to it (none given: an untrusted request's
        refusal, unsigned)."""
        if request is not None:
            self.node.signing.sign(response, request.robot_id, signing.mac_of(request))
        try:
            service.answer(response, call)
        except Exception as exc:
            self.node.get_logger().warning(f'next_goal answer not sent: {exc!r}',
                                           throttle_duration_sec=5.0)

    def next_goal_callback(self, request, call, own=None):
        """Take a NextGoal request (on coverage/next_goal, or on robot ``own``'s own service):
        answer at once a refusal or a stop; otherwise, once its pose is in map_frame (``take``),
        queue it until the robot's latest view is processed, to be answered with the others
        ready then (answer_ready)."""
        node = self.node
        node.outputs.requests += 1
        node.events += 1
        service = self.team_service if own is None else self.own[own]
        untrusted = node.signing.check(request, signing.NEXT_GOAL, request.robot_id)
        if untrusted is not None:
            node.outputs.rejected += 1
            node.warn_untrusted('next_goal request', request.robot_id, untrusted)
            return self.answer(service, call, NextGoal.Response(
                success=False, message=f'refused: {untrusted} (signed team traffic)'))
        try:
            if own is not None and int(request.robot_id) != own:
                raise convert.MessageError(f"robot_id {request.robot_id} on robot {own}'s "
                                           f'own next_goal service')
            robot = node.join(request.robot_id)
            convert.planar_pose(request.pose.pose)
            problem = plausibility.goal_request_problem(request.pose.header.frame_id, node.frame)
            if problem is not None:
                raise convert.MessageError(f'robot {robot}: {problem}')
        except (UnknownRobot, TeamFull, convert.MessageError) as exc:
            node.outputs.rejected += 1
            why = exc.args[0] if isinstance(exc, UnknownRobot) else str(exc)
            return self.answer(service, call, NextGoal.Response(success=False, message=why),
                               request)
        if request.stopped:
            return self.answer(service, call, self._stopped(robot, request), request)
        if not node.is_active:  # configured, not active (lifecycle): the explorer asks again
            return self.answer(service, call, NextGoal.Response(
                success=False, message=f'{INACTIVE}the coverage controller is '
                f'{node.lifecycle_label()}'), request)
        self.poses.transform(request.pose, lambda pose, why: self.take(
            request, call, own, service, robot, pose, why))

    def take(self, request, call, own, service, robot, pose, why):
        """Queue robot ``robot``'s request from ``pose`` (x, y, yaw) in map_frame, or refuse it
        with ``why`` its pose could not be put there."""
        node = self.node
        if why is not None:
            node.outputs.rejected += 1
            return self.answer(service, call, NextGoal.Response(
                success=False, message=f'robot {robot}: {why}'), request)
        node.heard_from(robot)
        want = int(request.observations_sent)
        with node.lock:
            node.outputs.mark(files=node.team.running(robot, want))
        stamp = request.pose.header.stamp
        phases = node.timing.request(robot, 'team' if own is None else 'own',
                                     stamp.sec + stamp.nanosec * 1e-9,
                                     getattr(call, 'source_timestamp', 0) * 1e-9,
                                     getattr(call, 'received_timestamp', 0) * 1e-9)
        with node.lock:
            node.queue.add(robot, pose, want, Ticket(request, service, call, phases))

    def _stopped(self, robot, request):
        """A stopping explorer's last request: note why it stopped; return the answer."""
        self.node.take_state(robot, f'stopped: {request.stopped}; observations '
                                    f'{int(request.observations_sent)}')
        return NextGoal.Response(success=True, message=f'robot {robot} stopped: '
                                                       f'{request.stopped}')

    def ready(self, query, first):
        """The queue made ``query`` ready: the answers are due once the executor has taken
        what is ready with it (RequestQueue's on_ready; lock held)."""
        query.ticket.phases.ready(query.waited)
        if first:
            self.guard.trigger()

    def answer_ready(self):
        """Answer every ready request in one CoverageController.next_goals pass (the answers
        are those of answering them one after the other, in the order they became ready),
        each sent as soon as it is decided, not after the decisions of the batch."""
        node = self.node
        with node.lock:
            now = node.decision_time()
            asked = [q for q in node.queue.take() if self._plannable(q)]
            decision = None
            if asked:
                stamp = node.get_clock().now().to_msg()
                wall = node.wall()
                decisions = node.ctrl.iter_next_goals([(q.robot, q.pose, now) for q in asked])
                for query, decision in zip(asked, decisions):
                    query.ticket.phases.decided()
                    self.answer(query.ticket.service, query.ticket.call,
                                self._decided(query, decision, stamp, wall), query.ticket.request)
            if decision is not None and node.outputs.wants_markers():
                node.record.heat = node.ctrl.heat_map(asked[-1].robot, asked[-1].pose, now)
            if asked and node.link is not None:
                node.link.goal_changed()  # a decentralised robot tells its peers

    def _plannable(self, query):
        """Blacklist the goal the robot of ``query`` failed to reach, if any; return whether
        its pose can be planned from, refusing the request when not (lock held)."""
        node = self.node
        query.ticket.phases.locked()
        request, robot, pose = query.ticket.request, query.robot, query.pose
        if request.previous_goal_failed:
            g = request.failed_goal.pose.position
            cell = node.scene.grid.cell_of((g.x, g.y))
            node.ctrl.blacklist(robot, (int(cell[0]), int(cell[1])))
            node.get_logger().info(f'robot {robot}: goal ({g.x:.1f}, {g.y:.1f}) '
                                   f'blacklisted ({request.previous_goal_failure})')
        if node.ctrl.planning_pose(pose) is not None:
            return True
        node.outputs.rejected += 1
        query.ticket.phases.done(False)
        self.answer(query.ticket.service, query.ticket.call, NextGoal.Response(
            success=False, message=f'robot {robot}: pose ({pose[0]:.2f}, {pose[1]:.2f}) is '
                                   f'not on (or next to) a free cell of the map'), request)
        return False

    def _decided(self, query, decision, stamp, wall):
        """Return the NextGoal answer of ``decision`` for ``query`` and note it (lock held)."""
        node = self.node
        robot, pose = query.robot, query.pose
        if decision is None:
            why = node.ctrl.record(robot).refusal
            query.ticket.phases.done(False)
            return NextGoal.Response(success=False, message=(
                f'robot {robot}: battery: no affordable candidate ({why.battery:.2f} m '
                f'left, the cheapest costs {why.cheapest:.2f} m)'
                if why is not None and why.reason == NO_BATTERY
                else f'robot {robot}: no_gain: no candidate is worth its move (best utility '
                f'{why.utility:.3f})' if why is not None and why.reason == NO_GAIN
                else f'robot {robot}: no reachable candidate left'))
        node.record.decided(robot, pose, decision, wall, node.ctrl.planner.nav)
        node.outputs.mark(files=True, markers=True)
        query.ticket.phases.done(True)
        return NextGoal.Response(
            success=True, message='ok' + query.note,
            goal=convert.pose_stamped(*decision.goal, node.frame, stamp),
            utility=decision.utility, reward=decision.reward, move_cost=decision.move_cost,
            travel_m=decision.travel, candidates=decision.candidates)
