"""radio_sim: the radio between the simulated robots of a decentralised team (core/radio.py).

For each robot i (ids 0..robots-1) it
  subscribes  robot_<i>/nav_status  viscover_interfaces/NavStatus: the robot's true pose, where
                                    its radio is
              robot_<i>/peers/out   viscover_interfaces/PeerMessage (best effort): what its
                                    coverage node sends its peers
  publishes   robot_<j>/peers/in    viscover_interfaces/PeerMessage (best effort): each message
                                    to every robot j that hears it (receiver -1) or to the one
                                    robot of a sync, once its arrival time has come
              /diagnostics          diagnostic_msgs/DiagnosticArray (reliable, depth 10), every
                                    DIAGNOSTICS_PERIOD and when a robot is first located: the
                                    robots located, messages delivered, lost, dropped, queued
and applies the communication model of the headless runner: range (radio_range) and walls
(radio_blocking) at the moment a message is sent, loss (radio_loss, drawn from each sender's
stream of the run's seed), latency (radio_latency) and each robot's bandwidth (radio_bandwidth,
its messages queue). It forwards messages as they are, signature included: the receivers check
them; it takes each message serialised (raw) and forwards those bytes, so a message heard by
n robots is deserialised once and serialised never, rather than n times. A robot whose pose it
has not heard yet hears and reaches nobody. On real robots the network is the radio and this
node is not started.
"""

import heapq

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from viscover_interfaces.msg import NavStatus, PeerMessage
from viscover_ros.core.controller import generator, STREAM_RADIO
from viscover_ros.core.radio import Radio, RadioConfig
from viscover_ros.ros import convert
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.ros.peer_link import BROADCAST, message_size, PEERS
from viscover_ros.ros.qos import RELIABLE, STATUS
from viscover_ros.ros.spin import spin_node
from viscover_ros.ros.topics import RADIO_STATUS
from viscover_ros.scene.lookup import resolve_scene
from viscover_ros.scene.model import Scene

DELIVERY_PERIOD = 0.01  # [s] between two looks at the messages due
DIAGNOSTICS_PERIOD = 1.0  # [s] between two /diagnostics


class RadioSimNode(Node):
    """The radio of the module docstring, between robots 0..robots-1."""

    def __init__(self, **kwargs):
        super().__init__('radio_sim', **kwargs)
        self.params = declare_parameters(self, 'radio_sim')
        p = self.params
        scene = Scene.load(resolve_scene(p['scene']))
        robots = range(int(p['robots']))
        self.radio = Radio(RadioConfig.from_params(p), scene.occupancy,
                           {r: generator(int(p['seed']), STREAM_RADIO, r) for r in robots})
        self.where = {}  # robot -> (x, y) [m], its last true position
        self.queue = []  # (arrival [s], sequence, receiver, PeerMessage's serialised bytes)
        self.sequence = 0
        self.delivered = self.dropped = 0
        self.ins = {}
        for r in robots:
            self.create_subscription(NavStatus, f'robot_{r}/nav_status',
                                     lambda msg, r=r: self.status_callback(r, msg), STATUS)
            self.create_subscription(PeerMessage, f'robot_{r}/peers/out',
                                     lambda data, r=r: self.out_callback(r, data), PEERS,
                                     raw=True)
            self.ins[r] = self.create_publisher(PeerMessage, f'robot_{r}/peers/in', PEERS)
        self.create_timer(DELIVERY_PERIOD, self.delivery_callback)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_timer(DIAGNOSTICS_PERIOD, self.diagnostics_callback)
        self.get_logger().info(f'radio between {len(self.ins)} robots: range '
                               f'{p["radio_range"]:g} m, loss {p["radio_loss"]:g}, latency '
                               f'{p["radio_latency"]:g} s')

    def now(self):
        """Return the ROS clock's time [s]."""
        return self.get_clock().now().nanoseconds * 1e-9

    def status_callback(self, robot, msg):
        """nav_status: where robot ``robot`` truly is."""
        first = robot not in self.where
        self.where[robot] = np.asarray(convert.planar_pose(msg.pose)[:2], dtype=np.float64)
        if first:
            self.diagnostics_callback()

    def diagnostics_callback(self):
        """Publish how the radio is doing on /diagnostics."""
        values = {'located': len(self.where), 'delivered': self.delivered,
                  'lost': self.radio.lost, 'dropped': self.dropped, 'queued': len(self.queue)}
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=RADIO_STATUS,
                                  hardware_id=RADIO_STATUS,
                                  message=f'{len(self.where)} of {len(self.ins)} robots located',
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(msg)

    def out_callback(self, robot, data):
        """A message robot ``robot`` sent (its serialised bytes): scheduled for every robot in
        reach that does not lose it. One that names another sender, or that does not
        deserialise, is not the radio's to carry."""
        try:
            msg = deserialize_message(data, PeerMessage)
        except Exception:  # whatever rclpy raises on bytes that do not decode
            self.dropped += 1
            return
        if int(msg.sender) != robot or robot not in self.where:
            self.dropped += 1
            return
        to = int(msg.receiver)
        if to == BROADCAST:
            where = dict(self.where)
        elif to in self.where:
            where = {robot: self.where[robot], to: self.where[to]}
        else:
            self.dropped += 1
            return
        for d in self.radio.send(robot, where, message_size(msg), self.now()):
            self.sequence += 1
            heapq.heappush(self.queue, (d.arrival, self.sequence, d.receiver, data))

    def delivery_callback(self):
        """Publish every message whose arrival time has come."""
        now = self.now()
        while self.queue and self.queue[0][0] <= now:
            _, _, receiver, data = heapq.heappop(self.queue)
            self.ins[receiver].publish(data)
            self.delivered += 1


def main(args=None):
    """Run the radio_sim node."""
    return spin_node(RadioSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
