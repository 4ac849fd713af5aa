"""The launcher's graph description (launch/description.py): which node runs in which process.

A decentralised team's coverage_controllers run one per process, respawned on their own; with
robots_per_process K > 1 each robot's coverage_controller runs in its robots' container, beside
its simulator and before its explorer (which asks it), with the same arguments as its own
process would have, and no coverage_controller process is left outside the containers.
"""

from pathlib import Path

import numpy as np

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
        for k in range(0, len(kinds), 3):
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
