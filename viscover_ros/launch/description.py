"""The viscover graph of one run, described: which node processes, with which executables,
parameters, remappings and namespaces, in which environment.

Every node runs as its own process with the run's params file (one flat /** section), its
namespace and per-robot ``-p`` values (robot id, start pose, request log), a private
ROS_DOMAIN_ID and discovery limited to localhost; with ``robots_per_process`` > 1 the robots'
simulators and explorers share container processes (ros/container.py) instead, and so do a
decentralised team's per-robot coverage_controllers (each with its robots, as a robot's own
computer would run it). A decentralised team has no central process: each robot's camera_sim
is its own respawned process (or its container's, for the container's robots), and so is the
radio. The description
starts and writes nothing: the supervisor starts its processes, the launcher writes the files it
names (params.yaml, the container specs), and ``ros2_run_lines`` gives the same graph as
``ros2 run`` commands.
"""

from dataclasses import dataclass
import os
from pathlib import Path
import shlex
import sys

from viscover_ros.core import params as P
from viscover_ros.ros.topics import recorded_topics
from viscover_ros.util import keys, yamlio

NODE_MODULES = {
    'coverage_controller': 'viscover_ros.ros.nodes.coverage_controller',
    'camera_sim': 'viscover_ros.ros.nodes.camera_sim',
    'diffdrive_sim': 'viscover_ros.ros.nodes.diffdrive_sim',
    'explorer': 'viscover_ros.ros.nodes.explorer',
    'recorder': 'viscover_ros.ros.nodes.recorder',
    'observation_adapter': 'viscover_ros.ros.nodes.observation_adapter',
    'foxglove_bridge': 'viscover_ros.ros.nodes.foxglove_bridge',
    'lifecycle_manager': 'viscover_ros.ros.nodes.lifecycle_manager',
    'radio_sim': 'viscover_ros.ros.nodes.radio_sim',
}
MANAGED = ('coverage_controller', 'camera_sim', 'diffdrive_sim')  # lifecycle nodes
CONTAINER_MODULE = 'viscover_ros.ros.container'  # several robots' nodes in one process
PACKAGE = 'viscover_ros'
ROBOT_NODES = ('diffdrive_sim', 'explorer')  # one of each per robot, in a robot's namespace


def ros_env(domain_id, base=None):
    """Return the environment of a node process: private domain, discovery on localhost."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    # localhost unless the caller chose a range or a Fast DDS profile (the netns test does)
    if 'FASTDDS_DEFAULT_PROFILES_FILE' not in env:
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    prefix = str(Path(sys.prefix))
    ament = env.get('AMENT_PREFIX_PATH', '')
    if prefix not in ament.split(':'):
        env['AMENT_PREFIX_PATH'] = prefix + (':' + ament if ament else '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


@dataclass
class NodeProcess:
    """One process of the graph. finishes: it ends by itself when its robots stop (explorers);
    respawn: restarted when it dies (the controller, which resumes from its checkpoint; a
    decentralised team's radio and each robot's camera, which goes on from its robot's next
    step);
    stage: the order in which the launcher stops processes (explorers 0, then simulators,
    camera and controller 1, the recorder and the Foxglove bridge 2 last); ros2_run: the same
    as a `ros2 run` line; robots: the robots whose nodes it runs."""

    name: str
    argv: list
    log: Path
    stage: int = 1
    ros2_run: str = ''
    finishes: bool = False
    respawn: bool = False
    robots: tuple = ()


@dataclass
class GraphDescription:
    """The graph of one run.

    params: effective parameters (robots, strategy, seed, ...); scene_dir, run_dir: absolute
    folders; starts: (robots, 3) start poses (x [m], y [m], yaw [rad]); record: with the
    recorder (a rosbag2 folder run_dir/bag); foxglove_port: with the Foxglove bridge on this
    port; per_process: robots (simulator and explorer, and a decentralised robot's
    coverage_controller) per process; respawn: restart the controller when it dies (a
    decentralised team's controllers, cameras and radio); enclaves:
    give each node its SROS2 enclave (--enclave /viscover/<node>, a robot's
    /viscover/robot_<i>/<node>; ROS_SECURITY_ENABLE=true).
    """

    params: dict
    scene_dir: Path
    run_dir: Path
    starts: object = None
    record: bool = False
    foxglove_port: int | None = None
    per_process: int = 1
    respawn: bool = True
    enclaves: bool = False

    @property
    def n(self):
        """Return the number of robots."""
        return int(self.params['robots'])

    @property
    def decentralised(self):
        """Return True when each robot has a coverage_controller of its own (team_mode)."""
        return self.params.get('team_mode') == 'decentralised'

    def controller_dir(self, robot=None):
        """Return where a coverage_controller writes its run files: the run folder, or a
        decentralised robot's run_dir/robot_<i>."""
        return self.run_dir if robot is None else self.run_dir / f'robot_{robot}'

    @property
    def params_file(self):
        """Return the path of the run's params file."""
        return self.run_dir / 'params.yaml'

    @property
    def bag(self):
        """Return the bag folder (None without recording)."""
        return self.run_dir / 'bag' if self.record else None

    @property
    def signing(self):
        """Return True when the team's traffic is signed (parameter signing)."""
        return bool(self.params.get('signing', True))

    @property
    def team_key(self):
        """Return the team's key file: the user's key_file, else run_dir/keys/team.key (None
        with signing off)."""
        if not self.signing:
            return None
        given = self.params.get('key_file', '')
        return Path(given).resolve() if given else self.run_dir / 'keys' / keys.TEAM_FILE

    def robot_key(self, robot):
        """Return robot ``robot``'s key file (run_dir/keys/robot_<i>.key)."""
        return self.run_dir / 'keys' / keys.robot_file(robot)

    def params_yaml(self):
        """Return the text of the params file: the parameters and the run's paths."""
        values = {**self.params, 'scene': str(self.scene_dir), 'run_dir': str(self.run_dir),
                  'checkpoint': str(self.run_dir / 'checkpoint.npz')}
        if self.signing:
            values['key_file'] = str(self.team_key)  # the per-robot nodes': their own
        values['managed_nodes'] = ','.join(self.managed_nodes())
        if self.foxglove_port is not None:
            values['foxglove_port'] = int(self.foxglove_port)
        if self.record:
            values['bag_path'] = str(self.bag)
            values['record_topics'] = ','.join(f'{t}={ty}' for t, ty in
                                               recorded_topics(self.n, self.decentralised))
        return P.render_yaml(values)

    def managed_nodes(self):
        """Return the fully qualified names of the managed nodes, in bring-up order: the
        controllers last, so that they answer only once every simulator and camera is
        active (the lifecycle manager activates them one by one)."""
        sims = [f'/robot_{r}/diffdrive_sim' for r in range(self.n)]
        if self.decentralised:
            return sims + [f'/robot_{first}/camera_sim' for first, _ in self.cameras()] + \
                [f'/robot_{r}/coverage_controller' for r in range(self.n)]
        return sims + ['/camera_sim', '/coverage_controller']

    def cameras(self):
        """Return [(robot whose namespace it is in, the robots it serves)] of a decentralised
        team's cameras: one per robot, or one per container (its first robot's namespace);
        [] for the central graph (its one camera serves the whole team)."""
        if not self.decentralised:
            return []
        if self.per_process == 1:
            return [(r, (r,)) for r in range(self.n)]
        return [(group[0], group) for _, group in self._groups()]

    def _camera_robots(self, robot):
        """Return the robots that the camera in robot ``robot``'s namespace serves."""
        return next(group for first, group in self.cameras() if first == robot)

    def ros_args(self, node, robot=None):
        """Return the --ros-args of ``node`` (of robot ``robot`` for per-robot nodes): a
        managed node waits for the lifecycle manager (autostart false)."""
        args = ['--ros-args', '--params-file', str(self.params_file)]
        if node in MANAGED:
            args += ['-p', 'autostart:=false']
        if self.enclaves and self.per_process == 1:
            where = f'/viscover/{node}' if robot is None else f'/viscover/robot_{robot}/{node}'
            args += ['--enclave', where]
        if robot is None:
            return args
        x, y, yaw = (float(v) for v in self.starts[robot])
        args += ['-r', f'__ns:=/robot_{robot}', '-p', f'robot_id:={robot}']
        if node == 'coverage_controller':  # a decentralised robot's own
            where = self.controller_dir(robot)
            args += ['-r', 'observations:=/observations', '-r',
                     'observations/ack:=/observations/ack', '-p', f'run_dir:={where}',
                     '-p', f'checkpoint:={where / "checkpoint.npz"}']
        elif node == 'diffdrive_sim':
            args += ['-p', f'start_x:={x!r}', '-p', f'start_y:={y!r}',
                     '-p', f'start_yaw:={yaw!r}']
        elif node == 'camera_sim':  # a decentralised robot's (or container's robots') own
            args += ['-p', 'camera_robots:=' + ','.join(str(r) for r in
                                                        self._camera_robots(robot)),
                     '-p', f'step_dir:={self.run_dir}']
        elif node == 'explorer':
            log = self.run_dir / 'logs' / f'robot_{robot}_requests.csv'
            args += ['-p', f'request_log:={log}']
            if self.signing:
                args += ['-p', f'key_file:={self.robot_key(robot)}']
        return args

    def _process(self, node, robot=None, **kw):
        name = node if robot is None else f'robot_{robot}/{node}'
        log = self.run_dir / 'logs' / (name.replace('/', '_') + '.log')
        args = self.ros_args(node, robot)
        return NodeProcess(name, [sys.executable, '-m', NODE_MODULES[node]] + args, log,
                           ros2_run=shlex.join(['ros2', 'run', PACKAGE, node] + args), **kw)

    def processes(self):
        """Return every NodeProcess of the graph: one per node, or robots per container."""
        if self.decentralised:  # each robot its own controller and camera, the radio between
            processes = [] if self.per_process > 1 else [  # else in the robots' containers
                self._process(node, r, respawn=self.respawn, robots=(r,))
                for r in range(self.n) for node in ('coverage_controller', 'camera_sim')]
            processes += [self._process('radio_sim', respawn=self.respawn)]
        else:
            processes = [self._process('coverage_controller', respawn=self.respawn),
                         self._process('camera_sim')]
        # restarted too: a team whose manager died goes on, and the manager restarted adopts
        # its active nodes, so a node that dies afterwards is still brought back up
        processes += [self._process('lifecycle_manager', respawn=self.respawn)]
        if self.record:
            processes.insert(0, self._process('recorder', stage=2))
        if self.foxglove_port is not None:
            # stopped with the recorder, after the controller's final stats (it serves them)
            processes.append(self._process('foxglove_bridge', stage=2))
        if self.per_process == 1:
            for r in range(self.n):
                processes.append(self._process('diffdrive_sim', r, robots=(r,)))
                processes.append(self._process('explorer', r, finishes=True, robots=(r,),
                                               stage=0))
            return processes
        for name, group in self._groups():
            path = self.run_dir / f'{name}.yaml'
            processes.append(NodeProcess(f'{name}/container',
                                         [sys.executable, '-m', CONTAINER_MODULE, str(path)],
                                         self.run_dir / 'logs' / f'{name}.log',
                                         finishes=True, robots=group, stage=0))
        return processes

    def _groups(self):
        """Return [(container name, its robots)] of the robots shared out per_process each."""
        groups = []
        for first in range(0, self.n, self.per_process):
            group = tuple(range(first, min(first + self.per_process, self.n)))
            groups.append((f'robots_{group[0]}-{group[-1]}', group))
        return groups

    def container_specs(self):
        """Return {spec file: its YAML text} of the containers (none with one robot per
        process): the nodes each runs, with their arguments (ros/container.py reads it): a
        decentralised team's camera of the container's robots first, then each robot's
        ``robot_nodes``."""
        if self.per_process == 1:
            return {}
        specs = {}
        for name, group in self._groups():
            entries = [{'kind': 'camera_sim', 'args': self.ros_args('camera_sim', group[0])}
                       ] if self.decentralised else []
            entries += [{'kind': kind, 'args': self.ros_args(kind, r)} for r in group
                        for kind in self.robot_nodes()]
            specs[self.run_dir / f'{name}.yaml'] = yamlio.dump(entries)
        return specs

    def robot_nodes(self):
        """Return the kinds of node a container runs per robot: its simulator and explorer, and
        a decentralised robot's coverage_controller (before its explorer, which asks it)."""
        if self.decentralised:
            return ROBOT_NODES[:1] + ('coverage_controller',) + ROBOT_NODES[1:]
        return ROBOT_NODES

    def ros2_run_lines(self):
        """Return the graph as `ros2 run` commands, one per node process."""
        lines = [f'# viscover graph: {self.n} robots, {self.params["strategy"]}, seed '
                 f'{self.params["seed"]}; run folder {self.run_dir}',
                 '# each line in its own shell, after sourcing ROS 2 and the workspace '
                 '(install/setup.bash, or setup.sh),',
                 '# all with the same ROS_DOMAIN_ID; the explorers last, once the others are up',
                 '# (the lifecycle_manager configures and activates the managed nodes)']
        kinds = [('recorder', None)] if self.record else []
        if self.decentralised:
            kinds += [('coverage_controller', r) for r in range(self.n)] + [('radio_sim', None)]
            kinds += [('camera_sim', first) for first, _ in self.cameras()]
        else:
            kinds += [('coverage_controller', None), ('camera_sim', None)]
        kinds += [('foxglove_bridge', None)] if self.foxglove_port is not None else []
        kinds += [('diffdrive_sim', r) for r in range(self.n)]
        kinds += [('lifecycle_manager', None)]
        kinds += [('explorer', r) for r in range(self.n)]
        for node, robot in kinds:
            lines.append(shlex.join(['ros2', 'run', PACKAGE, node] + self.ros_args(node, robot)))
        return lines

    def launch_nodes(self):
        """Return the graph as launch_ros Node actions' keyword arguments, one per
        ``ros2_run_lines`` line and in its order (launch/viscover.launch.py makes them):
        package, executable and ros_arguments (the line's words after --ros-args, so the
        command launch_ros runs is that line's), respawn for the controller, the lifecycle
        manager and a decentralised robot's camera (the launcher restarts them), and
        ``explorer``: started last, once the others are up."""
        nodes = []
        for line in self.ros2_run_lines():
            if line.startswith('#'):
                continue
            words = shlex.split(line)
            _, _, package, node, flag, *ros_arguments = words
            if flag != '--ros-args':
                raise ValueError(f'not a ros2 run line with --ros-args: {line}')
            nodes.append({'package': package, 'executable': node,
                          'ros_arguments': ros_arguments,
                          'respawn': self.respawn and (
                              node in ('coverage_controller', 'lifecycle_manager') or (
                                  node == 'camera_sim' and self.decentralised)),
                          'explorer': node == 'explorer'})
        return nodes
