"""The pure core never imports rclpy (nor anything of viscover's above it), in its source.

(That importing it loads no rclpy at run time is test_layers.py's check, for every layer below
ros/.)
"""

import ast
import pkgutil

from helpers import REPO
import viscover_ros.core

CORE = REPO / 'viscover_ros' / 'core'


def _modules():
    return sorted(f'viscover_ros.core.{m.name}' for m in pkgutil.iter_modules([str(CORE)]))


MODULES = _modules()


def test_the_core_has_the_expected_modules():
    assert list(viscover_ros.core.__path__) == [str(CORE)]
    for name in ('params', 'grid', 'visibility', 'descriptor', 'fusion', 'reward', 'fields',
                 'planner', 'navigation', 'controller', 'metrics', 'plausibility', 'stuck'):
        assert f'viscover_ros.core.{name}' in MODULES


def _imports(path):
    """Return the module names a source file imports (any depth, including inside functions)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = '.' * node.level + (node.module or '')
            names.append(module)
            names += [f'{module}.{a.name}' for a in node.names]  # from pkg import submodule
    return names


def test_no_core_source_imports_rclpy_or_the_layers_above():
    files = sorted(CORE.glob('*.py'))
    assert {f'viscover_ros.core.{p.stem}' for p in files} - set(_modules()) == \
        {'viscover_ros.core.__init__'}
    for path in files:
        for name in _imports(path):
            top = name.split('.')[0]
            assert top not in ('rclpy', 'rosidl_runtime_py', 'viscover_interfaces'), (path, name)
            if top == 'viscover_ros':
                assert name.startswith(('viscover_ros.core', 'viscover_ros.util')), (path, name)
            assert not name.startswith('..'), (path, name)
        # and no dynamic import spelled out in a string
        text = path.read_text()
        assert "import_module('rclpy" not in text and '__import__(' not in text, path


def test_nodes_and_core_never_import_the_cli():
    """The CLI sits on top: nodes and the core find scenes through viscover_ros.scene.lookup."""
    for folder in ('ros/nodes', 'core'):
        for path in sorted((REPO / 'viscover_ros' / folder).glob('*.py')):
            for name in _imports(path):
                assert name not in ('viscover_ros.cli', 'viscover_ros.bench'), (path, name)
                assert not name.startswith('viscover_ros.cli.'), (path, name)
