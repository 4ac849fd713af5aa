"""A decentralised team's nodes (issue F, item 3): each robot's own coverage_controller
(team_mode decentralised, in the robot's namespace) and radio_sim between them, real processes
on loopback DDS.

A view reaches a peer's map only through the radio and only in range; a robot that comes back
into range catches up on what it missed; each robot answers its own next_goal from its own
map; a forged peer message changes nothing; and killing one robot's node leaves the other
answering.
"""

import numpy as np
import pytest

from ros_helpers import (
    call,
    domain_id,
    PIAZZA,
    Processes,
    requires_ros,
    ros_context,
    spin_until,
    team_keys,
)

pytestmark = [pytest.mark.ros, requires_ros]

ROBOTS = 2
RANGE = 20.0  # [m]
WAIT = 30.0  # [s] a condition on the graph is given this long


@pytest.fixture(scope='module')
def scene():
    from viscover_ros.scene.model import Scene

    return Scene.load(PIAZZA)


@pytest.fixture(scope='module')
def team(tmp_path_factory):
    """radio_sim and the two robots' coverage nodes; yields (domain, {name: process}, signing)."""
    tmp = tmp_path_factory.mktemp('peers')
    key, signing = team_keys(tmp / 'keys', ROBOTS)
    params = tmp / 'params.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    scene: {PIAZZA}\n    robots: {ROBOTS}\n'
                      f'    max_robots: {ROBOTS}\n    stats_period: 0.2\n'
                      f'    observation_wait: 0.5\n    key_file: {key}\n'
                      f'    team_mode: decentralised\n    strategy: coordinated_plus\n'
                      f'    radio_range: {RANGE}\n')
    from viscover_ros.launch.shm import ShmTracker

    domain = domain_id()
    shm = ShmTracker(domain)  # what robot 0's node, killed by the test, leaves in /dev/shm
    procs = Processes(domain, tmp)
    nodes = {'radio': procs.start('viscover_ros.ros.nodes.radio_sim', '--params-file',
                                  str(params))}
    for r in range(ROBOTS):
        nodes[r] = procs.start('viscover_ros.ros.nodes.coverage_controller', '--params-file',
                               str(params), '-r', f'__ns:=/robot_{r}', '-p', f'robot_id:={r}',
                               '-r', 'observations:=/observations',
                               '-r', 'observations/ack:=/observations/ack',
                               name=f'robot_{r}_coverage')
    yield domain, nodes, signing, shm
    statuses = {name: procs.stop(p) for name, p in nodes.items()}
    procs.close()
    shm.clean()
    for name, status in statuses.items():
        if name != 0:  # robot 0's node is killed by a test
            assert status == 0, f'{name}: {nodes[name].log_path.read_text()[-2000:]}'


def _status(x, y):
    from viscover_interfaces.msg import NavStatus
    from viscover_ros.ros import convert

    msg = NavStatus(status=NavStatus.SUCCEEDED, arrived=True)
    msg.pose = convert.pose_msg(x, y, 0.0)
    return msg


def _view(node, scene, signing, robot, step, pose):
    from viscover_interfaces.msg import Observation
    from viscover_ros.core.visibility import Camera, PointVisibility
    from viscover_ros.ros import convert

    idx = PointVisibility(scene.points, Camera()).visible(np.asarray(pose))
    msg = Observation(robot_id=robot, step=step)
    msg.header.frame_id = 'map'
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.camera_pose = convert.pose_msg(*pose)
    msg.points = convert.points_cloud(scene.points[idx], idx, 'map', msg.header.stamp)
    return signing.sign(msg, robot)


def _free_pose(scene, k, yaw):
    cell = np.argwhere(scene.occupancy.free)[k]
    x, y = scene.grid.cell_centre(cell[0], cell[1])
    return (float(x), float(y), yaw)


def test_views_travel_by_radio_in_range_and_robots_catch_up(team, scene):
    from diagnostic_msgs.msg import DiagnosticArray

    from viscover_interfaces.msg import CoverageStats, NavStatus, Observation, PeerMessage
    from viscover_interfaces.srv import NextGoal
    from viscover_ros.ros import convert
    from viscover_ros.ros.peer_link import PEERS
    from viscover_ros.ros.qos import OBSERVATIONS, STATUS

    domain, nodes, signing, shm = team
    near0 = _free_pose(scene, 400, 0.0)
    near1 = _free_pose(scene, 402, 1.5708)  # two cells on, in the same column
    far = (near1[0] + 500.0, near1[1], 0.0)  # out of every range (the radio knows no map)
    stats = {0: [], 1: []}
    diagnostics = []
    with ros_context(domain) as (_, node, ex):
        node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        status = {r: node.create_publisher(NavStatus, f'/robot_{r}/nav_status', STATUS)
                  for r in range(ROBOTS)}
        obs = node.create_publisher(Observation, '/observations', OBSERVATIONS)
        forged = node.create_publisher(PeerMessage, '/robot_1/peers/in', PEERS)
        for r in range(ROBOTS):
            node.create_subscription(CoverageStats, f'/robot_{r}/coverage/stats',
                                     stats[r].append, 10)
        assert spin_until(ex, lambda: all(stats.values()) and obs.get_subscription_count()
                          >= ROBOTS and all(pub.get_subscription_count() >= 1
                                            for pub in status.values()), WAIT), \
            'the team is not up'

        def voxels(r):
            return stats[r][-1].voxels_observed

        def settle(cond):
            return spin_until(ex, cond, WAIT)

        status[0].publish(_status(*near0[:2]))
        status[1].publish(_status(*near1[:2]))
        assert spin_until(ex, lambda: any(v.key == 'located' and v.value == str(ROBOTS)
                                          for d in diagnostics for s in d.status
                                          for v in s.values), WAIT), 'robots not located'
        obs.publish(_view(node, scene, signing, 0, 0, near0))
        # robot 0's own node fuses it; robot 1's hears it over the radio
        assert settle(lambda: voxels(0) > 0 and voxels(1) == voxels(0)), \
            (stats[0][-1].voxels_observed, stats[1][-1].voxels_observed, diagnostics[-1])
        assert stats[1][-1].observations_fused == 0  # not its own robot's view
        one = voxels(1)
        # robot 1 drives away; robot 0's next view does not reach it
        status[1].publish(_status(*far[:2]))
        ex.spin_once(timeout_sec=0.5)
        obs.publish(_view(node, scene, signing, 0, 1, _free_pose(scene, 900, 3.1416)))
        assert settle(lambda: voxels(0) > one)
        ex.spin_once(timeout_sec=1.0)
        assert voxels(1) == one
        # a forged message (no valid signature) naming robot 0 changes nothing
        bogus = PeerMessage(sender=0, receiver=-1, kind='view')
        forged.publish(bogus)
        # robot 1 comes back into range and takes a view: the two exchange what each lacks
        status[1].publish(_status(*near1[:2]))
        ex.spin_once(timeout_sec=0.5)
        obs.publish(_view(node, scene, signing, 1, 0, near1))
        assert settle(lambda: voxels(1) == voxels(0) > one), \
            (stats[0][-1].voxels_observed, stats[1][-1].voxels_observed)
        assert 'peer message naming robot 0 dropped' in nodes[1].log_path.read_text()
        # each robot asks its own node; robot 0's node killed, robot 1's goes on
        client = node.create_client(NextGoal, '/robot_1/next_goal')
        req = NextGoal.Request(robot_id=1, observations_sent=1)
        req.pose = convert.pose_stamped(*near1, 'map', node.get_clock().now().to_msg())
        resp = call(ex, client, signing.sign(req, 1))
        assert resp.success, resp.message
        shm.sample([p.pid for p in nodes.values()], force=True)
        nodes[0].kill()
        nodes[0].wait()
        req = NextGoal.Request(robot_id=1, observations_sent=1)
        req.pose = convert.pose_stamped(*near1, 'map', node.get_clock().now().to_msg())
        resp = call(ex, client, signing.sign(req, 1))
        assert resp.success, resp.message
    assert nodes[1].poll() is None and nodes['radio'].poll() is None
