"""Two hosts: the controller in one network namespace, the robots and the camera in another,
joined by a veth pair on a private /30 (each namespace has only its loopback and its end of the
link, so no traffic can go anywhere else). DDS runs over UDP only (shared memory would bypass
the link). The link is cut for OUTAGE seconds and restored: the robots are marked
lost, then back, and no observation is lost (reliable, transient-local observations and
duplicate detection by (robot, step))."""

import contextlib
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros, team_keys, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow, requires_ros]

OUTAGE = 10.0  # [s] how long the link stays cut (the fault injected, not a wait)
SUBNET = '10.213.{}.{}'  # a private /30 per test run, only on the veth pair


def _ip(*args, ns=None, check=True):
    cmd = (['ip', 'netns', 'exec', ns] if ns else []) + ['ip', *args]
    return subprocess.run(cmd, check=check, capture_output=True, text=True)


def netns_available():
    if os.geteuid() != 0 or shutil.which('ip') is None:
        return False
    probe = f'vc_probe_{os.getpid()}'
    ok = _ip('netns', 'add', probe, check=False).returncode == 0
    if ok:
        _ip('netns', 'del', probe, check=False)
    return ok


@contextlib.contextmanager
def two_hosts(tmp_path):
    """Yield {'ctl': (netns, address, env), 'rob': (...), 'link': (netns, device)}."""
    tag = os.getpid() % 250
    names = {'ctl': f'vc_ctl_{os.getpid()}', 'rob': f'vc_rob_{os.getpid()}'}
    devs = {'ctl': f'vca{tag}', 'rob': f'vcb{tag}'}
    addrs = {'ctl': SUBNET.format(tag, 1), 'rob': SUBNET.format(tag, 2)}
    try:
        for host in ('ctl', 'rob'):
            _ip('netns', 'add', names[host])
        _ip('link', 'add', devs['ctl'], 'type', 'veth', 'peer', 'name', devs['rob'])
        hosts = {}
        for host in ('ctl', 'rob'):
            ns, dev = names[host], devs[host]
            _ip('link', 'set', dev, 'netns', ns)
            _ip('addr', 'add', f'{addrs[host]}/30', 'dev', dev, ns=ns)
            _ip('link', 'set', 'lo', 'up', ns=ns)
            _ip('link', 'set', dev, 'up', ns=ns)
            _ip('route', 'add', '224.0.0.0/4', 'dev', dev, ns=ns)  # discovery, on the link
            # UDP only: shared memory would join the two hosts behind the link's back (they
            # share /dev/shm); discovery on the subnet, which in the namespace is the link
            env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
                       ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
            env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
            hosts[host] = (ns, addrs[host], env)
        hosts['link'] = (names['rob'], devs['rob'])
        yield hosts
    finally:
        for host in ('ctl', 'rob'):
            _ip('netns', 'del', names[host], check=False)


class Host:
    """Node processes on one namespace host."""

    def __init__(self, ns, env, domain, logs):
        from viscover_ros.launch.description import ros_env

        self.ns = ns
        self.env = ros_env(domain, env)
        self.logs = logs
        self.procs = []

    def start(self, name, module, *args):
        log = open(self.logs / f'{name}.log', 'wb')
        proc = subprocess.Popen(['ip', 'netns', 'exec', self.ns, sys.executable, '-m', module,
                                 *args], env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        proc.name = name
        self.procs.append(proc)
        return proc

    def stop(self):
        for proc in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in self.procs:
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.mark.skipif(not netns_available(), reason='needs root and ip netns')
def test_link_cut_and_restored_loses_no_observation(tmp_path):
    from viscover_ros.core import params as P
    from viscover_ros.scene.model import Scene
    from viscover_ros.sim.episode import start_poses

    run = tmp_path / 'run'
    logs = run / 'logs'
    logs.mkdir(parents=True)
    robots = 2
    values = P.resolve(overrides={'scene': str(PIAZZA), 'robots': robots, 'sim_rate': 4.0,
                                  'max_travel': 70.0, 'robot_timeout': 3.0,
                                  'request_timeout': 3.0, 'run_dir': str(run),
                                  'checkpoint': str(run / 'checkpoint.npz'), 'seed': 6,
                                  'key_file': str(run / 'keys' / 'team.key')})
    team_keys(run / 'keys', robots)
    params = run / 'params.yaml'
    params.write_text(P.render_yaml(values))
    starts = start_poses(Scene.load(PIAZZA), robots, values['start_area_radius'], 6)
    domain = domain_id()
    with two_hosts(tmp_path) as hosts:
        ctl = Host(hosts['ctl'][0], hosts['ctl'][2], domain, logs)
        rob = Host(hosts['rob'][0], hosts['rob'][2], domain, logs)
        try:
            common = ['--ros-args', '--params-file', str(params)]
            ctl.start('controller', 'viscover_ros.ros.nodes.coverage_controller', *common)
            rob.start('camera', 'viscover_ros.ros.nodes.camera_sim', *common)
            explorers = []
            for r in range(robots):
                ns = ['-r', f'__ns:=/robot_{r}', '-p', f'robot_id:={r}']
                own = ['-p', f'key_file:={run / "keys" / f"robot_{r}.key"}']
                x, y, yaw = (float(v) for v in starts[r])
                rob.start(f'robot_{r}_sim', 'viscover_ros.ros.nodes.diffdrive_sim', *common, *ns,
                          '-p', f'start_x:={x!r}', '-p', f'start_y:={y!r}',
                          '-p', f'start_yaw:={yaw!r}')
                explorers.append(rob.start(f'robot_{r}_explorer',
                                           'viscover_ros.ros.nodes.explorer', *common, *ns,
                                           *own, '-r', 'next_goal:=/coverage/next_goal'))

            def metrics():
                try:
                    return json.loads((run / 'metrics.json').read_text())
                except (OSError, ValueError):
                    return None

            assert wait_for(lambda: (metrics() or {}).get('observations', 0) >= 4, 120), \
                'the graph did not work across the link'
            link_ns, dev = hosts['link']
            _ip('link', 'set', dev, 'down', ns=link_ns)
            cut = time.monotonic()
            assert wait_for(lambda: (metrics() or {}).get('robots_lost') == [0, 1], OUTAGE), \
                'the controller did not mark the cut-off robots lost'
            during = metrics()
            wait_for(lambda: time.monotonic() - cut >= OUTAGE, OUTAGE + 1)
            _ip('link', 'set', dev, 'up', ns=link_ns)
            _ip('route', 'replace', '224.0.0.0/4', 'dev', dev, ns=link_ns)
            assert wait_for(lambda: (metrics() or {}).get('robots_lost') == [], 60), \
                'the robots did not come back'
            assert wait_for(lambda: all(p.poll() is not None for p in explorers), 240), \
                'the robots did not finish after the link came back'
            assert all(p.returncode == 0 for p in explorers)
            assert wait_for(lambda: all(r['stopped'] for r in metrics()['per_robot']), 30)
        finally:
            rob.stop()
            ctl.stop()
    final = metrics()
    assert final['observations'] > during['observations'], 'the run went on after the cut'
    sent = 0
    for r in range(robots):
        log = (logs / f'robot_{r}_explorer.log').read_text()
        sent += int(log.rsplit('observations ', 1)[1].split()[0])
    assert final['observations'] == sent, 'an observation was lost'
    controller = (logs / 'controller.log').read_text()
    assert 'robot 0 lost' in controller and 'robot 0 is back' in controller
    assert Path(run / 'checkpoint.npz').exists()
