"""The package's layers hold: each imports only the ones below it (.importlinter), no module
imports itself round a cycle, nothing imports the CLI, and below the ROS boundary nothing loads
rclpy, even indirectly at run time.

The contracts live in .importlinter (import-linter reads every import, at module level and
inside functions); docs/design.md says what each layer holds.
"""

from pathlib import Path
import subprocess
import sys

import grimp
import pytest

from helpers import REPO

PACKAGE = 'viscover_ros'
LAYERS = ['cli', 'experiments', 'bench', 'view', 'launch', 'ros', 'runs', 'sim', 'scene', 'core',
          'util']
BELOW_ROS = ['util', 'core', 'scene', 'sim', 'runs']


@pytest.fixture(scope='module')
def graph():
    return grimp.build_graph(PACKAGE, cache_dir=None)


def test_the_contracts_hold():
    lint = Path(sys.executable).parent / 'lint-imports'
    cmd = [str(lint)] if lint.exists() else [sys.executable, '-m', 'importlinter.cli']
    proc = subprocess.run(cmd + ['--no-cache'], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert 'Contracts: 3 kept, 0 broken.' in proc.stdout, proc.stdout[-2000:]


def test_every_subpackage_is_in_a_layer(graph):
    parts = {m.split('.')[1] for m in graph.modules if m.count('.') >= 1}
    loose = sorted(p for p in parts if p not in LAYERS)
    assert loose == [], f'modules outside every layer: {loose}'


def test_the_layer_contract_would_see_an_upward_import(graph):
    # the graph the contract checks really holds the package's imports, deferred ones too
    assert graph.direct_import_exists(importer='viscover_ros.core.planner',
                                      imported='viscover_ros.core.reward')
    assert graph.direct_import_exists(importer='viscover_ros.cli.experiment',
                                      imported='viscover_ros.experiments.commands')
    assert not graph.chain_exists(importer='viscover_ros.core', imported='viscover_ros.ros',
                                  as_packages=True)


def test_no_module_imports_itself_round_a_cycle(graph):
    modules = sorted(m for m in graph.modules if m.startswith(PACKAGE))
    for m in modules:
        for dep in graph.find_modules_directly_imported_by(m):
            if dep.startswith(PACKAGE) and dep != m:
                chain = graph.find_shortest_chain(importer=dep, imported=m)
                assert chain is None, ' -> '.join((m,) + tuple(chain))


def test_nothing_imports_the_cli(graph):
    users = sorted(m for m in graph.find_modules_that_directly_import(f'{PACKAGE}.cli')
                   if not m.startswith(f'{PACKAGE}.cli'))
    assert users == [], users


def test_importing_every_module_below_ros_loads_no_rclpy(graph):
    names = sorted(m for m in graph.modules
                   if m.split('.')[1:2] and m.split('.')[1] in BELOW_ROS)
    assert len(names) > 40
    code = ('import importlib, sys\n'
            f'for name in {names!r}:\n'
            '    importlib.import_module(name)\n'
            "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.')\n"
            "             or m.startswith('rosidl') or m.startswith('viscover_interfaces'))\n"
            'print(len(sys.modules), bad)\n'
            'sys.exit(1 if bad else 0)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip().endswith('[]')
