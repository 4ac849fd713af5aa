"""A small real graph spun the way a viscover process spins (spin.spin_nodes), run by
test_rclpy_gate.py in a process of its own, on the lean path or the fallback
(VISCOVER_RCLPY_FALLBACK=1): a deferred service answered later from another thread (the second
request first), a subscription, a timer, schema parameters read from a params file, -p and
parameter_overrides (an unknown name refused), and a clean stop once all is seen. Prints one
JSON line of what it saw.

    python rclpy_gate_graph.py PARAMS.yaml THREADS
"""

import json
import sys
import threading

from rclpy.parameter import Parameter
from rclpy.task import Future
from std_msgs.msg import String
from std_srvs.srv import Trigger

from viscover_ros.ros import rclpy_ext, spin
from viscover_ros.ros.answers import Answers
from viscover_ros.ros.graph import ViscoverNode
from viscover_ros.ros.parameters import declare_parameters
from viscover_ros.util.errors import ConfigError

ANSWER_DELAY = 0.2  # [s] the answers are given this long after both requests are in
SEEN = 3  # messages and timer ticks to see before stopping


class Gate(ViscoverNode):
    """Serves ``ask`` (deferred), asks it twice, publishes and subscribes ``chatter``."""

    def __init__(self, params_file):
        super().__init__('recorder', cli_args=['--ros-args', '--params-file', params_file,
                                               '-p', 'max_robots:=7'])
        self.params = declare_parameters(self, 'recorder')
        self.unknown = None
        other = ViscoverNode('recorder', parameter_overrides=[Parameter('alhpa', value=1.0)])
        try:
            declare_parameters(other, 'recorder')
        except ConfigError as exc:
            self.unknown = str(exc)
        finally:
            other.destroy_node()
        self.done = Future()
        self.calls, self.answers_got, self.messages, self.ticks = [], {}, [], 0
        self.service = rclpy_ext.DeferredService(self, Trigger, 'ask', self.ask_callback,
                                                 Answers(self))
        self.client = self.create_client(Trigger, 'ask')
        self.pub = self.create_publisher(String, 'chatter', 10)
        self.create_subscription(String, 'chatter', self.chatter_callback, 10)
        self.create_timer(0.05, self.timer_callback)
        self.asked = False

    def ask_callback(self, request, call):
        self.calls.append(call)
        if len(self.calls) == 2:  # answered from another thread, the second request first
            threading.Timer(ANSWER_DELAY, self.answer_both).start()

    def answer_both(self):
        for i in (1, 0):
            self.service.answer(Trigger.Response(success=True, message=f'answer {i}'),
                                self.calls[i])

    def timer_callback(self):
        self.ticks += 1
        self.pub.publish(String(data=str(self.ticks)))
        if not self.asked and self.client.service_is_ready():
            self.asked = True
            for i in range(2):
                self.client.call_async(Trigger.Request()).add_done_callback(
                    lambda f, i=i: self.answered(i, f.result().message))

    def answered(self, i, message):
        self.answers_got[i] = message
        self.check()

    def chatter_callback(self, msg):
        self.messages.append(msg.data)
        self.check()

    def check(self):
        if len(self.answers_got) == 2 and len(self.messages) >= SEEN and self.ticks >= SEEN \
                and not self.done.done():
            self.done.set_result(True)

    def close(self):
        print(json.dumps({
            'lean': rclpy_ext.LEAN,
            'private_loaded': 'viscover_ros.ros.executor' in sys.modules,
            'answers': [self.answers_got.get(i) for i in range(2)],
            'messages': len(self.messages) >= SEEN, 'ticks': self.ticks >= SEEN,
            'params': {k: self.params[k] for k in ('robots', 'max_robots', 'bag_path')},
            'unknown': self.unknown}), flush=True)


if __name__ == '__main__':
    params_file, threads = sys.argv[1], int(sys.argv[2])
    sys.exit(spin.spin_nodes([lambda: Gate(params_file)], None, threads or None))
