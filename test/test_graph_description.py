"""The launcher's graph description (launch/description.py): which node runs in which process.

A decentralised team's coverage_controllers run one per process, respawned on their own; with
robots_per_process K > 1 each robot's coverage_controller runs in its robots' container, beside
its simulator and before its explorer (which asks it), with the same arguments as its own
process would have, and no coverage_controller process is left outside the containers. A
decentralised team has no central camera either: each robot's camera_sim is its own respawned
process serving that robot only, or the container's first node serving the container's robots;
the lifecycle manager (itself respawned, in both graphs), the ros2 run lines and the launch
file name each. The central graph keeps
its one camera for the team.
"""

from pathlib import Path
import shlex

import numpy as np
import pytest

from viscover_ros.core import params as P
from viscover_ros.launch.description import GraphDescription
from viscover_ros.util import yamlio


def _graph(robots, per_process, team_mode):
    params = P.resolve(overrides={'robots': robots, 'team_mode': team_mode,
                                  'strategy': 'coordinated'})
    return GraphDescription(params, Path('/nonexistent/scene'), Path('/nonexistent/run'),
                            starts=np.zeros((robots, 3)), per_process=per_process)


def _names(graph):
    return [p.name for p in graph.processes()]


def test_decentralised_controllers_run_one_per_process_and_respawn():
    graph = _graph(3, 1, 'decentralised')
    procs = {p.name: p for p in graph.processes()}
    for r in range(3):
        ctl = procs[f'robot_{r}/coverage_controller']
        assert ctl.respawn and ctl.robots == (r,)
    assert 'coverage_controller' not in procs and 'radio_sim' in procs


def test_decentralised_containers_host_each_robots_own_controller():
    graph = _graph(5, 2, 'decentralised')
    names = _names(graph)
    assert not [n for n in names if n.endswith('coverage_controller')], names
    assert 'radio_sim' in names
    specs = graph.container_specs()
    assert len(specs) == 3  # robots 0-1, 2-3, 4
    hosted = []
    for path, text in specs.items():
        entries = yamlio.loads(text, str(path))
        kinds = [e['kind'] for e in entries]
        assert kinds[0] == 'camera_sim'  # the container's robots' own camera
        for k in range(1, len(kinds), 3):
            assert kinds[k:k + 3] == ['diffdrive_sim', 'coverage_controller', 'explorer']
        for e in entries:
            if e['kind'] == 'coverage_controller':
                ns = next(a for a in e['args'] if a.startswith('__ns:='))
                r = int(ns.rsplit('_', 1)[1])
                assert e['args'] == graph.ros_args('coverage_controller', r)
                hosted.append(r)
    assert sorted(hosted) == list(range(5))


def test_central_containers_host_only_simulators_and_explorers():
    graph = _graph(4, 2, 'central')
    assert _names(graph).count('coverage_controller') == 1
    for path, text in graph.container_specs().items():
        assert {e['kind'] for e in yamlio.loads(text, str(path))} == {'diffdrive_sim', 'explorer'}


def _arg(args, name):
    """Return the value of ``-p name:=value`` in ``args``."""
    return next(a.split(':=', 1)[1] for a in args if a.startswith(f'{name}:='))


def test_a_decentralised_robot_has_a_camera_process_of_its_own_that_respawns():
    graph = _graph(3, 1, 'decentralised')
    procs = {p.name: p for p in graph.processes()}
    assert 'camera_sim' not in procs  # no central camera
    for r in range(3):
        cam = procs[f'robot_{r}/camera_sim']
        assert cam.respawn and cam.robots == (r,) and cam.stage == 1
        args = cam.argv[cam.argv.index('--ros-args'):]
        assert args == graph.ros_args('camera_sim', r)
        assert f'__ns:=/robot_{r}' in args
        assert _arg(args, 'camera_robots') == str(r)
        assert _arg(args, 'step_dir') == '/nonexistent/run'
    managed = graph.managed_nodes()
    cameras = [f'/robot_{r}/camera_sim' for r in range(3)]
    assert '/camera_sim' not in managed and set(cameras) <= set(managed)
    # every camera before the controllers, which answer once the cameras are active
    assert max(managed.index(c) for c in cameras) < min(
        managed.index(f'/robot_{r}/coverage_controller') for r in range(3))


def test_a_decentralised_container_runs_one_camera_for_its_robots():
    graph = _graph(5, 2, 'decentralised')
    assert not [n for n in _names(graph) if n.endswith('camera_sim')]
    served = []
    for path, text in graph.container_specs().items():
        cams = [e for e in yamlio.loads(text, str(path)) if e['kind'] == 'camera_sim']
        assert len(cams) == 1
        robots = [int(r) for r in str(_arg(cams[0]['args'], 'camera_robots')).split(',')]
        assert f'__ns:=/robot_{robots[0]}' in cams[0]['args']
        served += robots
    assert served == list(range(5))
    assert [n for n in graph.managed_nodes() if n.endswith('camera_sim')] == [
        '/robot_0/camera_sim', '/robot_2/camera_sim', '/robot_4/camera_sim']


def test_the_ros2_run_lines_and_the_launch_file_name_each_robots_camera():
    graph = _graph(3, 1, 'decentralised')
    lines = [shlex.split(line) for line in graph.ros2_run_lines() if not line.startswith('#')]
    cams = [w for w in lines if w[3] == 'camera_sim']
    assert [w[4:] for w in cams] == [graph.ros_args('camera_sim', r) for r in range(3)]
    nodes = [n for n in graph.launch_nodes() if n['executable'] == 'camera_sim']
    assert len(nodes) == 3 and all(n['respawn'] for n in nodes)
    assert [n['ros_arguments'] for n in nodes] == [
        graph.ros_args('camera_sim', r)[1:] for r in range(3)]
    # the managed nodes the params file names are the ones the lines start
    assert f'managed_nodes: {",".join(graph.managed_nodes())}' in graph.params_yaml()


@pytest.mark.parametrize('per_process', [1, 2])
def test_the_central_graph_keeps_its_one_camera_for_the_team(per_process):
    graph = _graph(4, per_process, 'central')
    procs = {p.name: p for p in graph.processes()}
    cams = [n for n in procs if n.endswith('camera_sim')]
    assert cams == ['camera_sim'] and not procs['camera_sim'].respawn
    assert procs['camera_sim'].argv[-len(graph.ros_args('camera_sim')):] == \
        graph.ros_args('camera_sim')
    assert not any(a.startswith(('camera_robots:=', 'step_dir:=', '__ns:='))
                   for a in graph.ros_args('camera_sim'))
    assert [n for n in graph.managed_nodes() if n.endswith('camera_sim')] == ['/camera_sim']
    assert graph.cameras() == []
    lines = [line for line in graph.ros2_run_lines() if ' camera_sim ' in line]
    assert len(lines) == 1
    assert [n['respawn'] for n in graph.launch_nodes() if n['executable'] == 'camera_sim'] == [
        False]


@pytest.mark.parametrize('team_mode', ['central', 'decentralised'])
def test_the_lifecycle_manager_is_respawned_in_both_graphs(team_mode):
    """No central process whose loss leaves the team unable to recover: the manager is
    restarted when it dies (it adopts the active nodes), in the launcher and the launch file."""
    graph = _graph(3, 1, team_mode)
    procs = {p.name: p for p in graph.processes()}
    assert procs['lifecycle_manager'].respawn
    assert [n['respawn'] for n in graph.launch_nodes()
            if n['executable'] == 'lifecycle_manager'] == [True]
