"""An explorer stopped while it waits for a call's answer: the call was cut short by the stop,
it did not time out and was not lost.

Before this was fixed the explorer logged "next_goal timed out; retrying" when a stop ended its
wait, and its request log counted the call unanswered: the load benchmark's "lost" answers
included every call a stop cut short.
"""

import csv
import signal
import subprocess
import sys
import textwrap

from ros_helpers import Processes, domain_id, node_env, requires_ros, wait_for

HOLDER = textwrap.dedent('''
    import sys, threading
    from pathlib import Path
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from viscover_interfaces.srv import NextGoal, Observe
    from viscover_ros.nodes.common import NEXT_GOAL

    out = Path(sys.argv[1])
    release = threading.Event()

    def observe(request, response):
        response.success = True
        response.estimate.pose.orientation.w = 1.0
        return response

    def next_goal(request, response):
        """Answers a robot's last request (its stop) at once and holds every other."""
        if not request.stopped:
            (out / 'held').touch()
            release.wait()
        else:
            (out / 'stopped').write_text(request.stopped)
        return response

    rclpy.init()
    node = rclpy.create_node('holder')
    group = ReentrantCallbackGroup()
    node.create_service(Observe, '/robot_0/observe', observe, callback_group=group)
    node.create_service(NextGoal, '/coverage/next_goal', next_goal, qos_profile=NEXT_GOAL,
                        callback_group=group)
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        release.set()
''')


@requires_ros
def test_a_call_cut_short_by_a_stop_is_neither_timed_out_nor_lost(tmp_path):
    domain = domain_id()
    holder = subprocess.Popen([sys.executable, '-c', HOLDER, str(tmp_path)],
                              env=node_env(domain), stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, start_new_session=True)
    procs = Processes(domain, tmp_path)
    requests = tmp_path / 'requests.csv'
    try:
        explorer = procs.start('viscover_ros.nodes.explorer', '-r', '__ns:=/robot_0',
                               '-p', 'robot_id:=0', '-p', f'request_log:={requests}',
                               '-r', 'next_goal:=/coverage/next_goal')
        assert wait_for(lambda: (tmp_path / 'held').exists(), 60), \
            'the explorer never asked for a goal'
        explorer.send_signal(signal.SIGINT)
        explorer.wait(60)
        log = explorer.log_path.read_text()
        assert explorer.returncode == 0, log[-2000:]
        assert 'timed out' not in log, log[-2000:]
        assert (tmp_path / 'stopped').read_text().startswith('interrupted'), \
            'the controller was told why it stopped'
        with open(requests) as f:
            rows = list(csv.DictReader(f))
        assert all(r['answered'] in ('1', 'True') for r in rows), rows
    finally:
        procs.close()
        holder.send_signal(signal.SIGINT)
        try:
            holder.wait(20)
        except subprocess.TimeoutExpired:
            holder.kill()
            holder.wait()
