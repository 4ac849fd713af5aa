"""Lossless observations (issue [7]): what a sender publishes is fused exactly once, even when
DDS loses a send or the controller falls behind (nodes/observation_sender.py and the
controller's observations/ack)."""

import importlib.util
import time

import numpy as np
import pytest

from ros_helpers import (
    domain_id,
    PIAZZA,
    Processes,
    requires_ros,
    ros_context,
    spin_until,
    team_keys,
    wait_for,
)

pytestmark = [pytest.mark.ros, requires_ros]

ROOT = PIAZZA.parents[1]


class LossyPublisher:
    """A publisher that loses the first send of the chosen (robot, step)s, as DDS may."""

    def __init__(self, pub, lose):
        self.pub = pub
        self.lose = set(lose)
        self.sends = {}

    def publish(self, msg):
        key = (int(msg.robot_id), int(msg.step))
        self.sends[key] = self.sends.get(key, 0) + 1
        if key in self.lose:
            self.lose.discard(key)
            return
        self.pub.publish(msg)

    def __getattr__(self, name):
        return getattr(self.pub, name)


def _observation(robot, step, scene):
    from viscover_interfaces.msg import Observation
    from viscover_ros.ros import convert
    from viscover_ros.sim.episode import start_poses

    pose = start_poses(scene, 2, 10.0, 0)[robot]
    idx = np.arange(40 * step, 40 * step + 40)
    msg = Observation()
    msg.header.frame_id = 'map'
    now = time.time()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int(now % 1 * 1e9)
    msg.robot_id = robot
    msg.step = step
    msg.camera_pose = convert.pose_msg(*pose)
    msg.points = convert.points_cloud(scene.points[idx], idx, 'map', msg.header.stamp)
    return msg


def test_a_lost_send_is_resent_and_fused_exactly_once(tmp_path):
    """Step 0's first send is lost (the controller reports it missing once step 1 arrives) and
    so is step 2's, the last (only the resend timer can notice): both are resent, every step
    is fused once, and a copy sent again is dropped as a duplicate, not fused twice."""
    from viscover_interfaces.msg import CoverageStats
    from viscover_ros.ros.observation_sender import ObservationSender
    from viscover_ros.scene.model import Scene

    scene = Scene.load(PIAZZA)
    params = tmp_path / 'params.yaml'
    key, team = team_keys(tmp_path / 'keys')
    params.write_text(f'/**:\n  ros__parameters:\n    scene: {PIAZZA}\n    robots: 2\n'
                      f'    stats_period: 0.2\n    checkpoint: {tmp_path / "ck.npz"}\n'
                      f'    checkpoint_period: 0.1\n    key_file: {key}\n')
    domain = domain_id()
    procs = Processes(domain, tmp_path)
    try:
        procs.start('viscover_ros.ros.nodes.coverage_controller', '--params-file', str(params))
        with ros_context(domain) as (_, node, ex):
            stats = []
            node.create_subscription(CoverageStats, '/coverage/stats', stats.append, 10)
            sender = ObservationSender(node, '/observations', window=8, resend_after=0.5,
                                      signing=team)
            lossy = LossyPublisher(sender.pub, [(1, 0), (1, 2)])
            sender.pub = lossy
            assert spin_until(ex, lambda: lossy.get_subscription_count() > 0 and stats, 30.0)
            for step in range(3):
                assert sender.send(_observation(1, step, scene))
            assert spin_until(ex, lambda: sender.pending() == 0, 30.0), \
                f'{sender.pending()} never acknowledged'
            assert lossy.sends[(1, 0)] >= 2 and lossy.sends[(1, 2)] >= 2
            assert lossy.sends[(1, 1)] == 1
            assert sender.resent() >= 2
            assert spin_until(ex, lambda: stats[-1].observations_fused == 3, 10.0), stats[-1]
            dropped = stats[-1].observations_dropped
            lossy.pub.publish(_observation(1, 0, scene))  # the same step once more
            assert spin_until(ex, lambda: stats[-1].observations_dropped == dropped + 1, 10.0)
            last = stats[-1]
        assert last.observations_fused == 3
        assert last.observations_missed == 0
    finally:
        procs.close()


@pytest.mark.slow
def test_flood_loses_nothing_and_memory_stays_bounded(tmp_path):
    """The flood of benchmarks/load.py, short: 2 robots x 50,000-point views at 10 Hz into a
    controller that cannot fuse that many; the window holds the senders back, every view
    published is fused, none is missed, and at most window views per robot wait unacknowledged
    (the sender's memory bound)."""
    spec = importlib.util.spec_from_file_location('load_bench', ROOT / 'benchmarks' / 'load.py')
    load = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(load)
    window = 3
    f = load.flood(domain_id(), 4.0, 2, 50_000, 10.0, tmp_path, window=window)
    assert f['published'] > 0
    assert f['held_back'] > 0, 'the flood never exceeded what the controller takes'
    assert f['fused'] == f['published'], f
    assert f['missed_reported'] == 0, f
    assert f['unacknowledged_end'] == 0, f
    assert f['unacknowledged_max'] <= 2 * window, f


def _answered_while_busy(domain, clients, qos):
    """``clients`` clients of one service in one process call it at once and take nothing
    until the server (in its own context) has sent every answer, as a busy fleet process
    does; return how many got their own answer.

    Every client's reply reader receives the answers to all of them (the one reply topic):
    a history shorter than the team keeps only the last ones.
    """
    import threading

    from rclpy.qos import QoSProfile
    from std_srvs.srv import Trigger

    from viscover_ros.ros.qos import NEXT_GOAL

    sent = []

    def answer(request, response):
        response.success = True
        sent.append(1)
        return response

    with ros_context(domain) as (_, server, server_ex), ros_context(domain) as (_, node, ex):
        server.create_service(Trigger, 'ask', answer, qos_profile=NEXT_GOAL)
        spinning = threading.Event()

        def serve():
            while not spinning.is_set():
                server_ex.spin_once(timeout_sec=0.05)

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        try:
            team = [node.create_client(Trigger, 'ask', qos_profile=qos or QoSProfile(depth=10))
                    for _ in range(clients)]
            assert spin_until(ex, lambda: all(c.service_is_ready() for c in team), 30)
            # and the server has discovered every client: an answer to a client whose reply
            # reader the server has not matched yet is dropped by the rmw ("failed to send
            # response (timeout)"), a loss of discovery, not of the reply history measured here
            assert wait_for(lambda: server.count_clients('ask') >= clients, 30), \
                'the server discovered every client'
            futures = [c.call_async(Trigger.Request()) for c in team]
            # not spinning meanwhile: the answers wait in the clients' reply histories
            assert wait_for(lambda: len(sent) == clients, 30), 'the server answered them all'
            spin_until(ex, lambda: all(f.done() for f in futures), 3.0)
            return sum(f.done() for f in futures)
        finally:
            spinning.set()
            thread.join()


def test_every_explorer_gets_its_answer_through_the_shared_reply_topic():
    """Issue 9: 1,799 of 20,624 next_goal answers to 64 robots were lost (each call retried
    after request_timeout). The answers to the whole team pass through every explorer's reply
    history; the default depth of 10 keeps only the last ten of a burst (the control), the
    explorer's next_goal client keeps them all."""
    from viscover_ros.ros.qos import NEXT_GOAL

    team = 40
    assert _answered_while_busy(domain_id(), team, None) < team, 'the control: depth 10 loses'
    assert _answered_while_busy(domain_id(), team, NEXT_GOAL) == team
