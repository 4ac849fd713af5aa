"""Helpers for tests that start real ROS 2 processes (DDS on loopback, private domains)."""

import contextlib
import itertools
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from helpers import wait_for  # noqa: F401 (the tests of ROS processes import it from here)

ROOT = Path(__file__).resolve().parents[1]
PIAZZA = ROOT / 'maps' / 'piazza'
_DOMAINS = itertools.count((os.getpid() * 7) % 60 + 120)  # 120..~200: clear of the CLI default
# VISCOVER_TEST_DOMAINS=LO-HI keeps this session's domains in [LO, HI] (two test sessions on one
# machine, each in its own band, never see each other's nodes)
_BAND = os.environ.get('VISCOVER_TEST_DOMAINS')


def domain_id():
    """Return a ROS_DOMAIN_ID no other test of this session uses (0..232 are valid)."""
    k = next(_DOMAINS)
    if _BAND:
        lo, hi = (int(v) for v in _BAND.split('-'))
        return lo + k % (hi - lo + 1)
    return k % 200 + 20


def ros_available():
    try:
        import rclpy  # noqa: F401

        import viscover_interfaces.msg  # noqa: F401
    except ImportError:
        return False
    return True


requires_ros = pytest.mark.skipif(not ros_available(),
                                  reason='rclpy or viscover_interfaces not installed')


def sim_params(path, robots=1, **shared):
    """Write to ``path`` a params file for diffdrive_sim on the piazza: a start at a free cell
    (yaw 0), sim_rate 20, the odometry noise off, ``shared`` values (max_travel, ...) for every
    node; return the start (x, y)."""
    from viscover_ros.scene.model import Scene
    from viscover_ros.sim.episode import start_poses

    x, y, _ = start_poses(Scene.load(PIAZZA), 1, 10.0, 0)[0]
    extra = ''.join(f'    {k}: {v}\n' for k, v in shared.items())
    path.write_text(
        f'/**:\n  ros__parameters:\n    scene: {PIAZZA}\n    robots: {robots}\n{extra}'
        f'/**/diffdrive_sim:\n  ros__parameters:\n    start_x: {x}\n    start_y: {y}\n'
        f'    start_yaw: 0.0\n    sim_rate: 20.0\n    odom_alpha1: 0.0\n    odom_alpha2: 0.0\n'
        f'    odom_alpha3: 0.0\n    odom_alpha4: 0.0\n')
    return x, y


def team_keys(folder, robots=0):
    """Make a team's keys in ``folder`` (team.key, robot_<i>.key for i < robots); return (the
    team key file, a ros.signing.TeamSigning holding it: to sign what a test sends)."""
    from viscover_ros.ros.signing import TeamSigning
    from viscover_ros.util import keys

    keys.write_team(folder, range(robots))
    path = Path(folder) / keys.TEAM_FILE
    return path, TeamSigning(keys.load(path))


def node_env(domain):
    """Return the environment of a node process in ``domain``."""
    from viscover_ros.launch.description import ros_env

    return ros_env(domain)


class Processes:
    """Node processes started by a test; every one is stopped (then killed) at the end."""

    def __init__(self, domain, tmp_path):
        self.domain = domain
        self.tmp = Path(tmp_path)
        self.procs = []

    def start(self, module, *ros_args, name=None):
        """Start ``python -m module --ros-args ...``; return the Popen."""
        name = name or module.rsplit('.', 1)[-1]
        log = open(self.tmp / f'{name}.log', 'wb')
        proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *ros_args],
                                env=node_env(self.domain), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        proc.log_path = self.tmp / f'{name}.log'
        self.procs.append(proc)
        return proc

    def stop(self, proc, timeout=10.0):
        """SIGINT, then SIGKILL after ``timeout``; return the exit status."""
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        return proc.returncode

    def close(self):
        for proc in self.procs:
            with contextlib.suppress(ProcessLookupError):
                self.stop(proc)


@contextlib.contextmanager
def ros_context(domain):
    """Yield (context, node, executor) of a private rclpy context in ``domain``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(f'test_client_{os.getpid()}', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield ctx, node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def spin_until(executor, condition, timeout):
    """Spin ``executor`` until condition() holds; return whether it did before ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.05)
    return bool(condition())


def call(executor, client, request, timeout=20.0):
    """Call a service through ``executor``; return the response (fail the test on timeout)."""
    assert spin_until(executor, client.service_is_ready, timeout), \
        f'service {client.srv_name} not available after {timeout} s'
    future = client.call_async(request)
    assert spin_until(executor, future.done, timeout), f'{client.srv_name}: no answer'
    return future.result()
