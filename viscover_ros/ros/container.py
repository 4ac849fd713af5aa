"""container: several viscover nodes in one process, as a ROS 2 component container does.

    python -m viscover_ros.ros.container SPEC.yaml

SPEC.yaml lists the nodes: ``- {kind: diffdrive_sim, args: [--ros-args, -r, __ns:=/robot_3,
--params-file, robot_3.yaml]}``; each node gets its own arguments (namespace, parameters,
remappings). The launcher uses it to host many robots in few processes (--robots-per-process):
one Python interpreter per node costs its memory and its start-up, which a large team
multiplies (see docs/performance.md). The simulators of a container form a fleet
(ros/fleet.py's Fleet): one timer ticks every robot's motion and one /tf message carries every
robot's transforms, while each robot keeps its own topics, frames and navigate_to_pose server.
The process ends when every explorer in it has stopped, or at SIGINT.
"""

import functools
import sys

from viscover_ros.ros.fleet import Fleet
from viscover_ros.ros.nodes.camera_sim import CameraSimNode
from viscover_ros.ros.nodes.coverage_controller import CoverageControllerNode
from viscover_ros.ros.nodes.diffdrive_sim import DiffDriveSimNode
from viscover_ros.ros.nodes.explorer import ExplorerNode
from viscover_ros.ros.nodes.observation_adapter import ObservationAdapterNode
from viscover_ros.ros.spin import spin_nodes
from viscover_ros.util import yamlio

KINDS = {'diffdrive_sim': DiffDriveSimNode, 'explorer': ExplorerNode,
         'camera_sim': CameraSimNode, 'coverage_controller': CoverageControllerNode,
         'observation_adapter': ObservationAdapterNode}


def main(argv=None):
    """Run the nodes of a container spec file; return the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 1:
        print('usage: python -m viscover_ros.ros.container SPEC.yaml', file=sys.stderr)
        return 2
    spec = yamlio.load(argv[0], 'container spec')
    factories = []
    fleet = Fleet()  # the simulators share one timer and one /tf message
    for entry in spec:
        cls = KINDS[entry['kind']]
        # the explorers drive the fleet's simulators by direct calls (in_process_navigation)
        extra = {'fleet': fleet} if entry['kind'] in ('diffdrive_sim', 'explorer') else {}
        factory = functools.partial(cls, cli_args=[str(a) for a in entry['args']], **extra)
        factory.__name__ = entry['kind']
        factories.append(factory)
    # one thread: rclpy's MultiThreadedExecutor spent most of a process of robots' CPU
    # rebuilding its wait set and handing work to its pool (benchmarks/load.py --profile); the
    # explorers' loops run in their own threads
    return spin_nodes(factories, None)


if __name__ == '__main__':
    raise SystemExit(main())
