"""viscover's graph for ROS 2 launch, on a machine with a real ROS 2 install:

    ros2 launch viscover_ros viscover.launch.py robots:=3 seed:=1 run_dir:=runs/three

It reads the same graph description as `viscover launch --print-ros2-run`
(viscover_ros.launch.description, through the Launcher that `viscover launch` makes from the
same flags): the launch arguments become those flags, the run folder is prepared as `viscover
launch` prepares it (params.yaml, the team's keys when signing is on, the RViz config), and
each printed `ros2 run viscover_ros NODE --ros-args ...` line becomes one Node action with the
same package, executable and --ros-args (the namespace, the params file, the per-robot -p
values), so the nodes launch starts are the lines' nodes. The controller and the lifecycle
manager (and a decentralised team's cameras) are respawned as `viscover launch` restarts them;
the explorers start ``explorers_after`` seconds after the others
(the launcher waits for the graph; they retry until the controller answers anyway).

What `viscover launch` adds and this does not: the wait for the graph, the ordered stop (the
explorers first, the controller's final stats before the recorder closes the bag), the bag
check and the figure. When the explorers have stopped (their batteries spent), Ctrl-C ends the
launch: launch sends SIGINT to every node at once.

Launch arguments (empty: the params file's value, else the schema default; see `viscover
params`): robots, scene, strategy, seed, sim_rate, params_file, set (NAME=VALUE words, each a
--set), run_dir, record (true: record the bag run_dir/bag), foxglove (a port: serve the
Foxglove bridge), respawn, force, explorers_after [s].
"""

import os
import shlex

from launch.actions import DeclareLaunchArgument, OpaqueFunction, TimerAction
from launch_ros.actions import Node

from launch import LaunchDescription

# (launch argument, default, description)
ARGUMENTS = (
    ('robots', '', 'team size (default: the params file, else the schema)'),
    ('scene', '', 'scene bundle folder or name (piazza)'),
    ('strategy', '', 'goal strategy (see `viscover params`)'),
    ('seed', '', 'random seed of the start poses and the strategies'),
    ('sim_rate', '', 'simulation rate [Hz] (viscover launch --rate)'),
    ('params_file', '', 'parameters file (viscover launch --params)'),
    ('set', '', 'parameter overrides, NAME=VALUE words (each one --set)'),
    ('run_dir', '', 'run folder (default runs/launch_<strategy>_<robots>_<seed>)'),
    ('record', 'false', 'true: record a rosbag2 (MCAP) folder run_dir/bag'),
    ('foxglove', '', 'a port: serve the topics to Foxglove (ws://localhost:PORT)'),
    ('respawn', 'true', 'restart the controller (it resumes its checkpoint) and the lifecycle '
                        'manager when they die'),
    ('force', 'false', 'true: replace what is at run_dir even if viscover did not write it'),
    ('explorers_after', '5.0', 'seconds after the other nodes the explorers start'),
)
FLAGS = {'robots': '--robots', 'scene': '--scene', 'strategy': '--strategy', 'seed': '--seed',
         'sim_rate': '--rate', 'params_file': '--params'}
TRUE = ('true', '1', 'yes', 'on')


def viscover_argv(values):
    """Return the `viscover launch` arguments of the launch arguments ``values`` ({name:
    text})."""
    argv = ['launch']
    for name, flag in FLAGS.items():
        if values.get(name, ''):
            argv += [flag, values[name]]
    for item in shlex.split(values.get('set', '')):
        argv += ['--set', item]
    record = values.get('record', 'false').lower() in TRUE
    if values.get('run_dir', ''):
        argv += ['--record' if record else '--out', values['run_dir']]
    elif record:
        raise ValueError('record:=true needs run_dir:=DIR (the bag goes to DIR/bag)')
    if values.get('foxglove', ''):
        argv += ['--foxglove', values['foxglove']]
    if values.get('respawn', 'true').lower() not in TRUE:
        argv.append('--no-respawn')
    if values.get('force', 'false').lower() in TRUE:
        argv.append('--force')
    return argv


def graph_nodes(values):
    """Prepare the run folder as `viscover launch` does and return the graph's Node keyword
    arguments (GraphDescription.launch_nodes) for the launch arguments ``values``."""
    from pathlib import Path

    from viscover_ros.cli import build_parser, options
    from viscover_ros.launch.launcher import Launcher
    from viscover_ros.scene.lookup import resolve_scene
    from viscover_ros.util import outputs

    args = build_parser().parse_args(viscover_argv(values))
    options.check_outputs(args)
    params = options.effective_params(args)
    run_dir = Path(args.record or args.out or
                   f'runs/launch_{params["strategy"]}_{params["robots"]}_{params["seed"]}')
    if not (args.record or args.out):  # the default folder is checked here, as viscover launch
        outputs.check_apart(run_dir, options.input_paths(args))
    launcher = Launcher(resolve_scene(params['scene']), params, run_dir,
                        int(os.environ.get('ROS_DOMAIN_ID', '0') or 0),
                        record=bool(args.record), respawn=not args.no_respawn,
                        foxglove_port=None if args.foxglove is None
                        else params['foxglove_port'], force=args.force)
    launcher.prepare()
    return launcher.graph.launch_nodes()


def _actions(context):
    values = {name: context.launch_configurations.get(name, default)
              for name, default, _ in ARGUMENTS}
    first, last = [], []
    for spec in graph_nodes(values):
        node = Node(package=spec['package'], executable=spec['executable'],
                    ros_arguments=spec['ros_arguments'], respawn=spec['respawn'],
                    output='screen')
        (last if spec['explorer'] else first).append(node)
    return first + [TimerAction(period=float(values['explorers_after']), actions=last)]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS] + [OpaqueFunction(function=_actions)])
