"""The repository is a ROS 2 workspace's source, as docs/ros-interface.md's "On a machine with
a real ROS 2 install" says: colcon (from PyPI, with the wheels) builds it, every node lands where
`ros2 run viscover_ros <node>` looks (install/viscover_ros/lib/viscover_ros/<node>), and the
graph that `viscover launch --print-ros2-run` prints, run line by line from another folder with
the environment install/setup.sh gives, fuses observations and answers goals.

There is no `ros2` CLI here (ros2cli has no wheel): each printed `ros2 run viscover_ros NODE
ARGS` is run as what ros2 run executes, install/viscover_ros/lib/viscover_ros/NODE ARGS.
One build serves the module (it takes a minute or two).
"""

import json
import os
from pathlib import Path
import shlex
import shutil
import signal
import subprocess
import sys

import pytest

from ros_helpers import domain_id, requires_ros, ROOT, ros_context, spin_until, wait_for

pytestmark = [pytest.mark.slow, requires_ros]

NODES = ('coverage_controller', 'camera_sim', 'diffdrive_sim', 'explorer', 'recorder',
         'observation_adapter', 'foxglove_bridge', 'lifecycle_manager', 'viscover')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """A colcon workspace holding the repository, built; yields (workspace, build stdout)."""
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        pytest.skip('colcon is not installed in this environment')
    ws = tmp_path_factory.mktemp('colcon') / 'ws'
    (ws / 'src').mkdir(parents=True)
    # the repository as a user clones it into src/, without build products
    shutil.copytree(ROOT, ws / 'src' / 'viscover', ignore=shutil.ignore_patterns(
        '.venv', '.git', 'runs', 'results', 'build', 'install', 'log', '*.egg-info',
        '__pycache__', '.hypothesis', '.pytest_cache'))
    prefix = sys.prefix
    env = dict(os.environ, CMAKE_PREFIX_PATH=prefix, AMENT_PREFIX_PATH=prefix,
               PATH=f'{Path(sys.executable).parent}:{os.environ["PATH"]}')
    done = subprocess.run(
        [str(colcon), 'build', '--base-paths', 'src', 'src/viscover/viscover_interfaces',
         '--cmake-args', f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF'],
        cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return ws, done.stdout


def test_colcon_build_installs_every_node(workspace):
    ws, out = workspace
    # only viscover's two packages: the fallback interfaces are not built on a ROS 2 machine
    assert 'Summary: 2 packages finished' in out
    lib = ws / 'install' / 'viscover_ros' / 'lib' / 'viscover_ros'
    for node in NODES:
        exe = lib / node
        assert exe.exists() and os.access(exe, os.X_OK), f'{exe} missing'
    share = ws / 'install' / 'viscover_ros' / 'share' / 'viscover_ros'
    assert (share / 'package.xml').exists()
    assert (share / 'config' / 'viscover.yaml').read_text() == \
        (ROOT / 'config' / 'viscover.yaml').read_text()
    assert (share / 'config' / 'viscover.rviz').exists()
    assert (share / 'config' / 'foxglove-layout.json').exists()
    # viscover view's page assets travel with the Python package
    for name in ('view/assets/viewer.js', 'view/assets/page.html', 'view/vendor/three/LICENSE',
                 'view/vendor/three/three.core.js', 'view/vendor/three/MANIFEST.json'):
        assert list((ws / 'install' / 'viscover_ros').rglob(f'viscover_ros/{name}')), name
    assert (share / 'maps' / 'piazza' / 'points.npy').exists()
    # where `ros2 launch viscover_ros viscover.launch.py` looks (test_launch_file runs it)
    assert (share / 'launch' / 'viscover.launch.py').read_text() == \
        (ROOT / 'launch' / 'viscover.launch.py').read_text()
    index = ws / 'install' / 'viscover_ros' / 'share' / 'ament_index' / 'resource_index'
    assert (index / 'packages' / 'viscover_ros').exists()
    generated = ws / 'install' / 'viscover_interfaces'
    assert list(generated.rglob('_next_goal.py')), 'NextGoal was generated for Python'
    assert not (ws / 'install' / 'tf2_msgs').exists()


def sourced_env(ws, domain):
    """Return the environment of a shell that sourced install/setup.sh over the wheels."""
    base = {'PATH': f'{Path(sys.executable).parent}:/usr/bin:/bin', 'HOME': os.environ['HOME'],
            'AMENT_PREFIX_PATH': sys.prefix}
    out = subprocess.run(['sh', '-c', '. install/setup.sh && env -0'], cwd=ws, env=base,
                         capture_output=True, check=True).stdout
    env = dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    if 'ROS_LOG_DIR' in os.environ:  # the session's (conftest), not ~/.ros/log
        env['ROS_LOG_DIR'] = os.environ['ROS_LOG_DIR']
    return env


@pytest.mark.ros
def test_printed_ros2_run_lines_make_a_working_graph(workspace, tmp_path):
    from viscover_interfaces.srv import NextGoal, Observe

    ws, _ = workspace
    domain = domain_id()
    env = sourced_env(ws, domain)
    assert str(ws / 'install' / 'viscover_ros') in env['AMENT_PREFIX_PATH']
    elsewhere = tmp_path / 'elsewhere'  # no maps/ or config/ here: the share has them
    elsewhere.mkdir()
    run = tmp_path / 'run'
    lib = ws / 'install' / 'viscover_ros' / 'lib' / 'viscover_ros'
    printed = subprocess.run(
        [str(lib / 'viscover'), 'launch', '--robots', '2', '--seed', '1', '--out', str(run),
         '--rate', '25', '--set', 'max_travel=25.0', '--print-ros2-run'],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120)
    assert printed.returncode == 0, printed.stderr
    lines = [ln for ln in printed.stdout.splitlines() if ln.startswith('ros2 run ')]
    assert not run.exists(), 'it writes nothing: the params file is printed'
    script = printed.stdout.split('ros2 run ', 1)[0]  # writes the params file, as a user would
    subprocess.run(['sh', '-e'], input=script, text=True, check=True)
    nodes = [shlex.split(ln)[3] for ln in lines]
    assert nodes == ['coverage_controller', 'camera_sim', 'diffdrive_sim', 'diffdrive_sim',
                     'lifecycle_manager', 'explorer', 'explorer']
    assert all(ln.startswith('ros2 run viscover_ros ') for ln in lines)
    assert not list(run.glob('*.log')) and not (run / 'metrics.json').exists(), 'nothing ran'
    params = (run / 'params.yaml').read_text()
    share = ws / 'install' / 'viscover_ros' / 'share' / 'viscover_ros'
    assert f'scene: {share / "maps" / "piazza"}' in params, 'the scene from the install'

    procs = []

    def start(line, k):
        argv = shlex.split(line)
        log = open(tmp_path / f'{k}_{argv[3]}.log', 'wb')
        procs.append(subprocess.Popen([str(lib / argv[3])] + argv[4:], cwd=elsewhere, env=env,
                                      stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))
        return procs[-1]

    try:
        for k, line in enumerate(lines[:5]):  # the managed nodes wait for the lifecycle_manager
            start(line, k)
        with ros_context(domain) as (_, node, ex):
            clients = [node.create_client(NextGoal, '/coverage/next_goal')] + [
                node.create_client(Observe, f'/robot_{r}/observe') for r in range(2)]
            assert spin_until(ex, lambda: all(c.service_is_ready() for c in clients), 90), \
                'the graph did not come up'
        explorers = [start(line, 5 + k) for k, line in enumerate(lines[5:])]
        assert wait_for(lambda: all(p.poll() is not None for p in explorers), 180), \
            'the explorers did not finish'
        assert [p.returncode for p in explorers] == [0, 0]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = []
        for p in procs:
            try:
                codes.append(p.wait(20))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                codes.append(p.wait())
    assert codes == [0] * len(procs), codes
    metrics = json.loads((run / 'metrics.json').read_text())
    assert metrics['engine'] == 'ros' and metrics['robots'] == 2
    for robot in metrics['per_robot']:
        assert robot['observations'] >= 2, 'views fused and goals answered'
        assert robot['stopped'] == 'battery' and not robot['lost']
    log = next(tmp_path.glob('0_coverage_controller.log')).read_text()
    assert str(share / 'maps' / 'piazza') in log
