"""The repository builds with colcon as a ROS 2 workspace, as README's "On a ROS 2 machine" says.

colcon (from PyPI) builds a workspace holding the repo: viscover_interfaces (ament_cmake, built
with the ROS 2 wheels) and viscover_ros (ament_python), and every node lands where
`ros2 run viscover_ros <node>` looks: install/viscover_ros/lib/viscover_ros/<node>.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from ros_helpers import requires_ros, ROOT

pytestmark = [pytest.mark.slow, requires_ros]

NODES = ('coverage_controller', 'camera_sim', 'diffdrive_sim', 'explorer', 'recorder',
         'foxglove_bridge', 'viscover')


def test_colcon_build_installs_every_node(tmp_path):
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        pytest.skip('colcon is not installed in this environment')
    ws = tmp_path / 'ws'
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
        cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert 'Summary: 2 packages finished' in done.stdout
    lib = ws / 'install' / 'viscover_ros' / 'lib' / 'viscover_ros'
    for node in NODES:
        exe = lib / node
        assert exe.exists() and os.access(exe, os.X_OK), f'{exe} missing'
    share = ws / 'install' / 'viscover_ros' / 'share' / 'viscover_ros'
    assert (share / 'package.xml').exists()
    assert (share / 'config' / 'viscover.yaml').exists()
    assert (share / 'config' / 'foxglove-layout.json').exists()
    # viscover view's page assets travel with the Python package
    for name in ('view/assets/viewer.js', 'view/assets/page.html', 'view/vendor/three/LICENSE',
                 'view/vendor/three/three.core.js', 'view/vendor/three/MANIFEST.json'):
        assert list((ws / 'install' / 'viscover_ros').rglob(f'viscover_ros/{name}')), name
    assert (share / 'maps' / 'piazza' / 'points.npy').exists()
    index = ws / 'install' / 'viscover_ros' / 'share' / 'ament_index' / 'resource_index'
    assert (index / 'packages' / 'viscover_ros').exists()
    generated = ws / 'install' / 'viscover_interfaces'
    assert list(generated.rglob('_next_goal.py')), 'NextGoal was generated for Python'
