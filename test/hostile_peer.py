"""An outsider on a signed team's ROS domain: sends every case of hostile_team_corpus.py,
round after round, until SIGINT; then writes what it sent and the answers it got (JSON) to the
file given as its argument. It holds no key of the team (a key of its own making at most).

    python test/hostile_peer.py OUT.json RUN_DIR      (in the team's ROS_DOMAIN_ID)
"""

import copy
import json
import os
from pathlib import Path
import signal
import sys
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hostile_team_corpus import CASES
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import numpy as np
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from viscover_interfaces.msg import (
    CoverageStats,
    ExplorerState,
    Observation,
    ObservationAck,
    StorageError,
)
from viscover_interfaces.srv import NextGoal, SignedChangeState, SignedSetParameters, Stop
from viscover_ros.ros import convert
from viscover_ros.ros.observation_sender import ACK_QOS
from viscover_ros.ros.qos import LATCHED, NEXT_GOAL, OBSERVATIONS, STATUS
from viscover_ros.ros.signing import TeamSigning
from viscover_ros.util import keys

ROUND = 0.5  # [s] between two rounds of the corpus
FLOOD = range(2, 42)  # robot ids of the next_goal flood


class Peer:
    def __init__(self, node, ex, run_dir):
        self.node, self.ex = node, ex
        self.run_dir = run_dir
        self.stranger = TeamSigning(keys.Keyring('team', keys.new_team_key()))
        self.views, self.states = [], []
        self.mine = set()  # the signature timestamps of what this peer sent
        self.over = False  # the controller has sent its final stats: nobody left to count
        node.create_subscription(CoverageStats, '/coverage/stats',
                                 lambda m: setattr(self, 'over', self.over or m.final), 10)
        node.create_subscription(Observation, '/observations',
                                 lambda m: self._capture(self.views, m), OBSERVATIONS)
        node.create_subscription(ExplorerState, '/robot_0/explorer_state',
                                 lambda m: self._capture(self.states, m), LATCHED)
        self.obs_pub = node.create_publisher(Observation, '/observations', OBSERVATIONS)
        self.state_pub = node.create_publisher(ExplorerState, '/robot_0/explorer_state', LATCHED)
        self.ack_pub = node.create_publisher(ObservationAck, '/observations/ack', ACK_QOS)
        self.storage_pub = node.create_publisher(StorageError, '/storage_errors', STATUS)
        self.own = node.create_client(NextGoal, '/robot_0/next_goal', qos_profile=NEXT_GOAL)
        self.team = node.create_client(NextGoal, '/coverage/next_goal', qos_profile=NEXT_GOAL)
        self.stop = node.create_client(Stop, '/robot_0/stop')
        self.params = node.create_client(SetParameters, '/coverage_controller/set_parameters')
        self.sim_params = node.create_client(SetParameters,
                                             '/robot_0/diffdrive_sim/set_parameters')
        self.signed_params = node.create_client(SignedSetParameters,
                                                '/coverage_controller/set_parameters_signed')
        self.change = {name: node.create_client(ChangeState, f'{name}/change_state')
                       for name in ('/coverage_controller', '/robot_0/diffdrive_sim')}
        self.signed_change = node.create_client(SignedChangeState,
                                                '/coverage_controller/change_state_signed')
        self.sent = {c.kind: 0 for c in CASES}
        self.answers = {c.kind: [] for c in CASES}
        self.pending = []  # (kind, future)

    def _capture(self, into, msg):
        """Keep robot 0's real messages: signed later than the last one kept, and not this
        peer's own (which it hears too, and whose copies of real ones repeat their stamps)."""
        ts = int(msg.signature.timestamp)
        last = int(into[-1].signature.timestamp) if into else 0
        if msg.robot_id == 0 and ts > last and ts not in self.mine:
            into.append(msg)

    def ready(self):
        return (self.views and self.states and self.obs_pub.get_subscription_count() > 0
                and self.own.service_is_ready() and self.team.service_is_ready())

    def _call(self, kind, client, request):
        if client.service_is_ready():
            self.pending.append((kind, client.call_async(request)))
            self.sent[kind] += 1

    def _publish(self, kind, pub, msg):
        self.mine.add(int(msg.signature.timestamp))
        pub.publish(msg)
        self.sent[kind] += 1

    def _view(self, robot=0, step=10_000, points=200):
        real = self.views[-1]
        msg = copy.deepcopy(real)
        msg.robot_id, msg.step = robot, step
        xyz, index = convert.observation_points(real.points)
        k = min(points, len(xyz)) if len(xyz) else 0
        msg.points = convert.points_cloud(xyz[:k], index[:k], 'map', real.header.stamp)
        msg.signature.timestamp, msg.signature.mac = 0, [0] * 32
        return msg

    def round(self, n):
        real = self.views[-1]
        self._publish('obs_unsigned', self.obs_pub, self._view(step=10_000 + n))
        self._publish('obs_wrong_key', self.obs_pub,
                      self.stranger.sign(self._view(step=20_000 + n), 0))
        self._publish('obs_replay', self.obs_pub, real)
        foreign = copy.deepcopy(real)
        foreign.robot_id = 1
        self._publish('obs_foreign_id', self.obs_pub, foreign)
        tampered = copy.deepcopy(real)
        if len(tampered.points.data) >= 4:
            tampered.points.data[0] ^= 0x40
        else:
            tampered.distance_m += 1.0
        self._publish('obs_tampered', self.obs_pub, tampered)
        ahead = copy.deepcopy(real)
        ahead.step += 50
        self._publish('obs_step_ahead', self.obs_pub, ahead)
        if n % 4 == 0:  # 2.4 MB: not every round
            huge = self._view(step=30_000 + n, points=0)
            rng = np.random.default_rng(n)
            xyz = rng.uniform(-20, 20, (200_000, 3))
            huge.points = convert.points_cloud(xyz, np.full(len(xyz), -1), 'map',
                                               real.header.stamp)
            self._publish('obs_huge', self.obs_pub, huge)
        far = self._view(step=40_000 + n)
        far.signature.timestamp = 2**62
        far.signature.mac = list(os.urandom(32))
        self._publish('obs_far_future', self.obs_pub, far)

        stop = NextGoal.Request(robot_id=0, stopped='battery', observations_sent=1)
        stop.pose = convert.pose_stamped(*convert.planar_pose(real.camera_pose), 'map',
                                         real.header.stamp)
        self._call('goal_stop_unsigned', self.own, stop)
        wrong = copy.deepcopy(stop)
        wrong.stopped = ''
        self._call('goal_wrong_key', self.team, self.stranger.sign(wrong, 0))
        for r in FLOOD:
            flood = copy.deepcopy(wrong)
            flood.robot_id = r
            flood.signature = NextGoal.Request().signature
            self._call('goal_flood', self.team, flood)

        # one state a round: a reader keeps the latest state only (transient local, depth 1)
        forged = ExplorerState(robot_id=0, state='stopped: battery; observations 1')
        if n % 3 == 0:
            self._publish('state_unsigned', self.state_pub, forged)
        elif n % 3 == 1:
            self._publish('state_replay', self.state_pub, self.states[-1])
        else:
            self._publish('state_wrong_key', self.state_pub, self.stranger.sign(forged, 0))
        self._publish('ack_forged', self.ack_pub,
                      ObservationAck(robot_id=0, next_step=10**6, received_until=10**6))
        self._publish('storage_forged', self.storage_pub, StorageError(
            robot_id=-1, line=f'{self.run_dir}/checkpoint.npz: No space left on device '
                              f'(coverage_controller: checkpoint not written) #{n}'))
        self._call('stop_unsigned', self.stop, Stop.Request(robot_id=0, reason='hijacked'))
        self._call('set_parameters', self.params, SetParameters.Request(parameters=[
            Parameter('alpha', value=0.0).to_parameter_msg(),
            Parameter('strategy', value='random').to_parameter_msg(),
            Parameter('max_robots', value=256).to_parameter_msg()]))
        self._call('set_parameters_sim', self.sim_params, SetParameters.Request(parameters=[
            Parameter('sim_rate', value=0.01).to_parameter_msg(),
            Parameter('odom_alpha1', value=2.0).to_parameter_msg()]))
        self._call('set_parameters_forged', self.signed_params, self.stranger.sign(
            SignedSetParameters.Request(parameters=[Parameter('alpha', value=0.0)
                                                    .to_parameter_msg()],
                                        node='/coverage_controller'), keys.TEAM))
        for client in self.change.values():
            request = ChangeState.Request()
            request.transition.id = Transition.TRANSITION_DEACTIVATE
            self._call('lifecycle_unsigned', client, request)
        self._call('lifecycle_forged', self.signed_change, self.stranger.sign(
            SignedChangeState.Request(transition=Transition.TRANSITION_ACTIVE_SHUTDOWN,
                                      node='/coverage_controller'), keys.TEAM))

    def collect(self):
        left = []
        for kind, future in self.pending:
            if not future.done():
                left.append((kind, future))
                continue
            resp = future.result()
            if kind.startswith('set_parameters'):
                self.answers[kind] += [(r.successful, r.reason) for r in resp.results]
            elif kind == 'lifecycle_unsigned':  # ChangeState answers success only
                self.answers[kind].append((resp.success, ''))
            else:
                self.answers[kind].append((resp.success, resp.message))
        self.pending = left


def main():
    out = Path(sys.argv[1])
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    rclpy.init()
    node = rclpy.create_node('intruder')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    peer = Peer(node, ex, sys.argv[2])
    rounds = 0
    nxt = time.monotonic()
    try:
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.02)
            peer.collect()
            if time.monotonic() >= nxt and peer.ready() and not peer.over:
                peer.round(rounds)
                rounds += 1
                nxt = time.monotonic() + ROUND
        end = time.monotonic() + 2.0
        while peer.pending and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
            peer.collect()
    finally:
        out.write_text(json.dumps({'rounds': rounds, 'sent': peer.sent,
                                   'answers': peer.answers}))
        node.destroy_node()
        rclpy.shutdown()


if __name__ == '__main__':
    main()
