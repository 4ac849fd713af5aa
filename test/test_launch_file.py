"""launch/viscover.launch.py starts the graph that `viscover launch --print-ros2-run` prints.

ROS 2 launch and launch_ros have no wheel here, so the launch file is run against a stand-in:
modules named launch, launch.actions and launch_ros.actions put in sys.modules for the time of
the test, whose classes only record what they were made with (LaunchDescription's entities,
DeclareLaunchArgument's name and default, OpaqueFunction's function, TimerAction's period and
actions, Node's keyword arguments). The test then does what launch would: the declared defaults
overridden by `name:=value` arguments become the launch configurations, the OpaqueFunction is
called with a context holding them, and each Node's command is the one launch_ros builds for the
arguments used (package, executable, ros_arguments: `lib/<package>/<executable> --ros-args
<ros_arguments>`; no name, namespace, parameters or remappings are given, which would add
words). Those commands equal the printed `ros2 run` lines, node by node, and the run folder holds
the params file the printed script writes and the team's keys. Not run: the real launch system
(its substitutions, process management, respawn and timers, and its SIGINT at shutdown).
"""

import contextlib
import importlib.util
import shlex
import socket
import stat
import sys
import types

import pytest

from helpers import run_cli
from ros_helpers import ROOT

LAUNCH_FILE = ROOT / 'launch' / 'viscover.launch.py'


class Recorded:
    """An action of the stand-in: the arguments it was made with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchDescription(Recorded):
    @property
    def entities(self):
        return self.args[0]


class DeclareLaunchArgument(Recorded):
    @property
    def name(self):
        return self.args[0]


class OpaqueFunction(Recorded):
    pass


class TimerAction(Recorded):
    pass


class Node(Recorded):
    pass


@contextlib.contextmanager
def standin():
    """Put the stand-in launch and launch_ros modules in sys.modules; restore them after."""
    modules = {'launch': {'LaunchDescription': LaunchDescription},
               'launch.actions': {'DeclareLaunchArgument': DeclareLaunchArgument,
                                  'OpaqueFunction': OpaqueFunction,
                                  'TimerAction': TimerAction},
               'launch_ros': {}, 'launch_ros.actions': {'Node': Node}}
    saved = {name: sys.modules.get(name) for name in modules}
    for name, attrs in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        sys.modules[name] = module
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def load_launch_file():
    spec = importlib.util.spec_from_file_location('viscover_launch_file', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def launch(**arguments):
    """Do what `ros2 launch viscover_ros viscover.launch.py name:=value ...` does with the
    stand-in; return (the Node actions in start order, the TimerActions, declared defaults)."""
    with standin():
        description = load_launch_file().generate_launch_description()
        declared = {a.name: a.kwargs['default_value'] for a in description.entities
                    if isinstance(a, DeclareLaunchArgument)}
        unknown = set(arguments) - set(declared)
        assert not unknown, f'not declared: {unknown}'
        context = types.SimpleNamespace(launch_configurations={
            **declared, **{k: str(v) for k, v in arguments.items()}})
        nodes, timers = [], []
        for entity in description.entities:
            if isinstance(entity, OpaqueFunction):
                for action in entity.kwargs['function'](context):
                    if isinstance(action, TimerAction):
                        timers.append(action)
                        nodes += action.kwargs['actions']
                    else:
                        nodes.append(action)
    return nodes, timers, declared


def command(node):
    """Return a Node's command as the `ros2 run` line that runs the same executable with the
    same arguments."""
    k = node.kwargs
    return shlex.join(['ros2', 'run', k['package'], k['executable'], '--ros-args',
                       *k['ros_arguments']])


def printed(*flags):
    """Return (the `ros2 run` lines, the params file text) of `viscover launch ...
    --print-ros2-run`."""
    rc, out, err = run_cli(['launch', *flags, '--print-ros2-run'])
    assert rc == 0, err
    lines = out.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith('mkdir -p '))
    end = lines.index('EOF_VISCOVER_PARAMS', start)
    return [ln for ln in lines if ln.startswith('ros2 run ')], \
        '\n'.join(lines[start + 1:end]) + '\n'


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_the_launch_file_starts_the_printed_graph_node_by_node(tmp_path):
    run = tmp_path / 'run'
    lines, params = printed('--robots', 3, '--seed', 1, '--out', run)
    assert not run.exists()
    nodes, timers, declared = launch(robots=3, seed=1, run_dir=run)
    assert [command(n) for n in nodes] == lines
    assert [n.kwargs['executable'] for n in nodes] == [
        'coverage_controller', 'camera_sim'] + ['diffdrive_sim'] * 3 + [
        'lifecycle_manager'] + ['explorer'] * 3
    # the controller and the lifecycle manager are restarted when they die
    assert [n.kwargs['respawn'] for n in nodes] == [True] + [False] * 4 + [True] + [False] * 3
    assert all(n.kwargs['output'] == 'screen' for n in nodes)
    # the explorers last, after the others: one timer of explorers_after's default
    assert len(timers) == 1 and timers[0].kwargs['period'] == float(declared['explorers_after'])
    assert [n.kwargs['executable'] for n in timers[0].kwargs['actions']] == ['explorer'] * 3
    # the run folder as viscover launch prepares it: the printed params file, the keys
    assert (run / 'params.yaml').read_text() == params
    assert (run / 'viscover.rviz').exists()
    for name in ('team.key', 'robot_0.key', 'robot_1.key', 'robot_2.key'):
        assert stat.S_IMODE((run / 'keys' / name).stat().st_mode) == 0o600, name


def test_recording_foxglove_overrides_and_no_respawn_are_the_printed_lines_too(tmp_path):
    run = tmp_path / 'rec'
    port = _free_port()
    lines, params = printed('--robots', 2, '--seed', 4, '--strategy', 'uncoordinated',
                            '--rate', 25, '--set', 'max_travel=25.0', '--set', 'signing=false',
                            '--record', run, '--foxglove', port, '--no-respawn')
    nodes, _, _ = launch(robots=2, seed=4, strategy='uncoordinated', sim_rate=25,
                         set='max_travel=25.0 signing=false', run_dir=run, record='true',
                         foxglove=port, respawn='false')
    assert [command(n) for n in nodes] == lines
    assert [n.kwargs['executable'] for n in nodes][:4] == [
        'recorder', 'coverage_controller', 'camera_sim', 'foxglove_bridge']
    assert not any(n.kwargs['respawn'] for n in nodes)
    assert (run / 'params.yaml').read_text() == params
    assert 'max_travel: 25.0' in params and f'bag_path: {run / "bag"}' in params
    assert not (run / 'keys').exists()  # signing off: no keys


def test_the_launch_arguments_become_viscover_launch_flags():
    with standin():
        module = load_launch_file()
    assert module.viscover_argv({'robots': '3', 'scene': 'piazza', 'set': 'a=1 b=2',
                                 'run_dir': 'r', 'record': 'True', 'respawn': 'false',
                                 'force': 'true', 'foxglove': '8765'}) == [
        'launch', '--robots', '3', '--scene', 'piazza', '--set', 'a=1', '--set', 'b=2',
        '--record', 'r', '--foxglove', '8765', '--no-respawn', '--force']
    assert module.viscover_argv({}) == ['launch']
    with pytest.raises(ValueError, match='record:=true needs run_dir'):
        module.viscover_argv({'record': 'true'})
