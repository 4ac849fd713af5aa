"""rclpy_ext, the gate to rclpy's private code: the installed rclpy's version is read, a tested
version gets viscover's executors (ros/executor.py), any other version or
VISCOVER_RCLPY_FALLBACK=1 gets rclpy's own executors and public API (ros/executor.py never
imported), and a small real graph (a deferred service answered later from another thread, a
subscription, a timer, schema parameters, a clean stop) gives the same results on both paths,
single- and multi-threaded. No other module of the package uses rclpy's private code."""

import ast
import json
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

from ros_helpers import domain_id, requires_ros

pytestmark = requires_ros

ROOT = Path(__file__).resolve().parents[1]
GRAPH = Path(__file__).resolve().parent / 'rclpy_gate_graph.py'
PRIVATE = 'viscover_ros/ros/executor.py'
GATE = 'viscover_ros/ros/rclpy_ext.py'


def test_the_installed_version_is_read_and_decides_the_path(monkeypatch):
    from importlib import metadata

    from viscover_ros.ros import rclpy_ext

    version = rclpy_ext.installed_version()
    assert version == metadata.version('ros-kilted-rclpy')  # the wheel's meta-package agrees
    assert rclpy_ext.RCLPY_VERSION == version
    monkeypatch.delenv(rclpy_ext.FALLBACK_ENV, raising=False)
    assert rclpy_ext._choose(rclpy_ext.TESTED_RCLPY[0])[0] is True
    lean, why = rclpy_ext._choose('99.0.0')
    assert lean is False and '99.0.0' in why and rclpy_ext.TESTED_RCLPY[0] in why
    assert rclpy_ext._choose(None)[0] is False  # nothing says which rclpy: the safe path
    monkeypatch.setenv(rclpy_ext.FALLBACK_ENV, '1')
    lean, why = rclpy_ext._choose(rclpy_ext.TESTED_RCLPY[0])
    assert lean is False and rclpy_ext.FALLBACK_ENV in why
    monkeypatch.setenv(rclpy_ext.FALLBACK_ENV, '0')
    assert rclpy_ext._choose(rclpy_ext.TESTED_RCLPY[0])[0] is True


@pytest.mark.ros
@pytest.mark.parametrize('threads', [0, 2])
@pytest.mark.parametrize('fallback', [False, True])
def test_a_small_graph_runs_alike_on_both_paths(tmp_path, fallback, threads):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    robots: 3\n    alpha: 2.0\n'
                      '/**/recorder:\n  ros__parameters:\n    bag_path: somewhere\n')
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('VISCOVER_RCLPY_FALLBACK', None)
    if fallback:
        env['VISCOVER_RCLPY_FALLBACK'] = '1'
    proc = subprocess.run([sys.executable, str(GRAPH), str(params), str(threads)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen == {
        'lean': not fallback, 'private_loaded': not fallback,
        'answers': ['answer 0', 'answer 1'], 'messages': True, 'ticks': True,
        'params': {'robots': 3, 'max_robots': 7, 'bag_path': 'somewhere'},
        'unknown': "unknown parameter 'alhpa' for node recorder"}, proc.stderr
    executor = {(False, 0): 'DeferringExecutor', (False, 2): 'DeferringMultiThreadedExecutor',
                (True, 0): 'SingleThreadedExecutor',
                (True, 2): 'MultiThreadedExecutor'}[fallback, threads]
    assert f'executor: {executor} (' in proc.stderr  # which executor runs is logged


def _rclpy_private_names():
    """Return the private names rclpy's own code defines (methods, attributes), the
    name-mangled ones as Python spells them (``_Node__waitables``)."""
    import rclpy

    names = set()
    for path in Path(rclpy.__file__).parent.rglob('*.py'):
        text = path.read_text()
        found = set(re.findall(r'def (_\w+)', text))
        found |= set(re.findall(r'self\.(_\w+)\s*(?::[^=\n]*)?=', text))
        classes = re.findall(r'^class (\w+)', text, re.M)
        for n in found:
            if not n.startswith('__'):
                names.add(n)
            elif not n.endswith('__'):
                names.update(f'_{c.lstrip("_")}{n}' for c in classes)
    return names


def _private_uses(path, private):
    """Return the names of ``private`` that ``path`` reads on other objects (``x._y`` or
    ``getattr(x, '_y')``, not ``self._y``), and what of rclpy's private code it imports."""
    tree = ast.parse(path.read_text())
    uses = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute) and n.attr in private and not (
                isinstance(n.value, ast.Name) and n.value.id in ('self', 'cls')):
            uses.add(n.attr)
        if isinstance(n, ast.Call) and getattr(n.func, 'id', None) == 'getattr' and \
                len(n.args) > 1 and isinstance(n.args[1], ast.Constant) and \
                n.args[1].value in private:
            uses.add(n.args[1].value)
        if isinstance(n, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in n.names]
            module = getattr(n, 'module', None) or ''
            if 'viscover_ros.ros.executor' in names or module == 'viscover_ros.ros.executor' \
                    or module == 'viscover_ros.ros' and 'executor' in names:
                uses.add('import ros/executor.py')
            if module.startswith('rclpy.impl') or any(a.startswith('rclpy.impl') for a in names):
                uses.add('rclpy.impl')
    return uses


def test_rclpy_private_code_is_used_in_one_module_only():
    """Only ros/executor.py uses rclpy's private names, and only the gate imports it."""
    private = _rclpy_private_names()
    assert {'_parameter_overrides', '_Node__waitables', '_handler', '_tasks'} <= private
    found = {}
    for path in sorted((ROOT / 'viscover_ros').rglob('*.py')):
        rel = path.relative_to(ROOT).as_posix()
        if rel == PRIVATE:
            continue
        uses = _private_uses(path, private)
        if rel == GATE:
            uses.discard('import ros/executor.py')
        if uses:
            found[rel] = sorted(uses)
    assert found == {}
