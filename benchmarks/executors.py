#!/usr/bin/env python3
"""How fast each rclpy executor dispatches callbacks in a node shaped like the controller.

The node has, like coverage_controller with R robots, 2 R idle subscriptions (nav_status and
explorer_state per robot), a service, two timers, and P requests waiting (async tasks awaiting
a future that is not done yet, as next_goal requests waiting for an observation). A second
node in the same process publishes M small messages to one more subscription as fast as they
are taken; the figure is messages handled per second, for SingleThreadedExecutor,
MultiThreadedExecutor (6 threads, as the controller), rclpy's EventsExecutor and viscover's
LeanExecutor (ros/executor.py).

``--fleet K ...`` measures instead a process of K simulated robots (--robots-per-process K):
per robot an explorer-shaped node (state publisher, three service clients, an action client, a
service, a timer) and a simulator-shaped node (a subscription, an action server), each with
its parameter services; the figure is the cost of one wake-up (one guard condition triggered,
then spin_once), microseconds, for SingleThreadedExecutor against LeanExecutor.

    .venv/bin/python benchmarks/executors.py [--robots 16 64] [--messages 2000] [--domain-id D]
    .venv/bin/python benchmarks/executors.py --fleet 1 8 16 [--wakeups 2000]
"""

import argparse
import os
from pathlib import Path
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import String, UInt32
from std_srvs.srv import Trigger

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

EXECUTORS = ('single', 'multi6', 'events', 'lean')


def make_executor(kind, context):
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    if kind == 'multi6':
        return MultiThreadedExecutor(num_threads=6, context=context)
    if kind == 'lean':
        from viscover_ros.ros.executor import LeanExecutor

        return LeanExecutor(context=context)
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def measure(kind, robots, waiting, messages, domain):
    """Return messages handled per second by a controller-shaped node under ``kind``."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = rclpy.create_node('controller_shape', context=ctx)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for r in range(robots):
            node.create_subscription(UInt32, f'robot_{r}/nav_status', lambda m: None, 10)
            node.create_subscription(String, f'robot_{r}/explorer_state', lambda m: None, 10)
        got = {'n': 0, 'done': Future()}

        def obs(msg):
            got['n'] += 1
            if got['n'] >= messages and not got['done'].done():
                got['done'].set_result(True)

        node.create_subscription(UInt32, 'observations', obs, qos)
        node.create_service(Trigger, 'next_goal', lambda req, resp: resp)
        node.create_timer(1.0, lambda: None)
        node.create_timer(1.0, lambda: None)
        ex = make_executor(kind, ctx)
        ex.add_node(node)
        pending = [Future() for _ in range(waiting)]

        async def wait_for(f):
            return await f

        for f in pending:
            ex.create_task(wait_for(f))
        pub_node = rclpy.create_node('publisher_shape', context=ctx)
        pub = pub_node.create_publisher(UInt32, 'observations', qos)
        ex.add_node(pub_node)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        t0 = time.perf_counter()
        sent = 0
        while not got['done'].done() and time.perf_counter() - t0 < 60:
            while sent < messages and sent - got['n'] < 50:  # keep 50 in flight
                pub.publish(UInt32(data=sent))
                sent += 1
            ex.spin_once(timeout_sec=0.01)
        rate = got['n'] / (time.perf_counter() - t0)
        for f in pending:
            f.set_result(None)
        ex.shutdown()
        return rate
    finally:
        rclpy.try_shutdown(context=ctx)


def measure_fleet(kind, robots, wakeups, domain):
    """Return the mean cost [s] of one wake-up of a process shaped like ``robots`` robots."""
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionClient, ActionServer

    from viscover_interfaces.srv import NextGoal, Observe, Stop
    from viscover_ros.ros.graph import ViscoverNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    nodes = []
    try:
        for i in range(robots):
            e = ViscoverNode('explorer', namespace=f'/robot_{i}', context=ctx)
            e.create_publisher(String, 'explorer_state', 10)
            e.create_client(Observe, 'observe')
            e.create_client(NextGoal, 'next_goal')
            e.create_client(NextGoal, '/coverage/next_goal')
            ActionClient(e, NavigateToPose, 'navigate_to_pose')
            e.create_service(Stop, 'stop', lambda req, resp: resp)
            e.create_timer(1.0, lambda: None)
            s = ViscoverNode('diffdrive_sim', namespace=f'/robot_{i}', context=ctx)
            s.create_subscription(String, 'goal_pose', lambda m: None, 10)
            ActionServer(s, NavigateToPose, 'navigate_to_pose', lambda h: None)
            nodes += [e, s]
        ex = make_executor(kind, ctx)
        for n in nodes:
            ex.add_node(n)
        gc = nodes[0].create_guard_condition(lambda: None)
        for _ in range(50):  # warm up
            gc.trigger()
            ex.spin_once(timeout_sec=0.1)
        t0 = time.perf_counter()
        for _ in range(wakeups):
            gc.trigger()
            ex.spin_once(timeout_sec=0.1)
        cost = (time.perf_counter() - t0) / wakeups
        ex.shutdown()
        return cost
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', type=int, nargs='+', default=[16, 64])
    ap.add_argument('--messages', type=int, default=2000)
    ap.add_argument('--domain-id', type=int, default=95)
    ap.add_argument('--fleet', type=int, nargs='+', metavar='K',
                    help='measure processes of K robots instead (see above)')
    ap.add_argument('--wakeups', type=int, default=2000)
    args = ap.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.fleet:
        print(f'{"robots":>6} {"single us":>10} {"lean us":>10} {"ratio":>6}')
        for k in args.fleet:
            single, lean = (measure_fleet(kind, k, args.wakeups, args.domain_id)
                            for kind in ('single', 'lean'))
            print(f'{k:>6} {single * 1e6:10.0f} {lean * 1e6:10.0f} {single / lean:6.2f}',
                  flush=True)
        return 0
    print(f'{"robots":>6} {"waiting":>7} ' + ' '.join(f'{k + " msg/s":>12}' for k in EXECUTORS))
    for robots in args.robots:
        for waiting in (0, robots):
            rates = [measure(k, robots, waiting, args.messages, args.domain_id)
                     for k in EXECUTORS]
            print(f'{robots:>6} {waiting:>7} ' + ' '.join(f'{r:12.0f}' for r in rates),
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
