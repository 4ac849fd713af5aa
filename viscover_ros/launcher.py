"""Start, watch and stop the viscover ROS 2 graph (ROS 2 launch has no PyPI wheel).

Every node runs as its own process with the run's params file, its namespace and a private
ROS_DOMAIN_ID, discovery limited to localhost. The launcher waits until the graph is up
(services and topics discovered), runs until every explorer has stopped (batteries spent) or
``duration`` passes, then stops every child: SIGINT, then SIGTERM, then SIGKILL after timeouts.
Children die with the launcher (PR_SET_PDEATHSIG), so none is left orphaned even if the
launcher itself is killed. The exit status is non-zero when a node crashed.
"""

import ctypes
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import yaml

from viscover_ros import procs
from viscover_ros.core import atomic, outputs, params as P
from viscover_ros.core.episode import start_poses
from viscover_ros.core.errors import ViscoverError
from viscover_ros.core.scene import Scene

NODE_MODULES = {
    'coverage_controller': 'viscover_ros.nodes.coverage_controller',
    'camera_sim': 'viscover_ros.nodes.camera_sim',
    'diffdrive_sim': 'viscover_ros.nodes.diffdrive_sim',
    'explorer': 'viscover_ros.nodes.explorer',
    'recorder': 'viscover_ros.nodes.recorder',
    'foxglove_bridge': 'viscover_ros.nodes.foxglove_bridge',
}
SIGINT_TIMEOUT = 10.0  # [s] before SIGTERM
SIGTERM_TIMEOUT = 5.0  # [s] before SIGKILL
FUSE_TIMEOUT = 15.0  # [s] wait for the last observations to be fused before stopping
MAX_RESPAWNS = 3  # restarts of a respawning node (the controller) before the run is aborted
PR_SET_PDEATHSIG = 1
MAX_DOMAIN_ID = 232  # Fast DDS computes its ports from the domain: above 232 they overflow


def die_with_parent():
    """Ask the kernel to SIGTERM this (child) process when its parent dies (no orphans)."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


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


def recorded_topics(robots):
    """Return [(topic, type)] of every topic a run records."""
    topics = [('/map', 'nav_msgs/msg/OccupancyGrid'),
              ('/scene/points', 'sensor_msgs/msg/PointCloud2'),
              ('/coverage/voxels', 'sensor_msgs/msg/PointCloud2'),
              ('/coverage/stats', 'viscover_interfaces/msg/CoverageStats'),
              ('/observations', 'viscover_interfaces/msg/Observation')]
    for r in range(robots):
        ns = f'/robot_{r}'
        topics += [(f'{ns}/odom', 'nav_msgs/msg/Odometry'),
                   (f'{ns}/ground_truth', 'nav_msgs/msg/Odometry'),
                   (f'{ns}/plan', 'nav_msgs/msg/Path'),
                   (f'{ns}/goal_pose', 'geometry_msgs/msg/PoseStamped'),
                   (f'{ns}/nav_status', 'viscover_interfaces/msg/NavStatus'),
                   (f'{ns}/explorer_state', 'std_msgs/msg/String')]
    return topics


def check_port_free(host, port):
    """Raise ViscoverError unless a TCP server could listen on host:port (--foxglove)."""
    import socket

    with socket.socket() as sock:
        try:
            sock.bind((host, int(port)))
        except OSError as exc:
            raise ViscoverError(f'--foxglove {port}: cannot listen on {host}:{port} '
                                f'({exc.strerror or exc})') from None


@dataclass
class Child:
    """One node process. finishes: it ends by itself when its robots stop (explorers);
    respawn: restarted when it dies (the controller, which resumes from its checkpoint)."""

    name: str
    argv: list
    log: Path
    finishes: bool = False
    respawn: bool = False
    robots: tuple = ()
    proc: subprocess.Popen | None = None
    stopped_by_us: bool = False
    killed: bool = False
    restarts: int = 0
    failures: list = field(default_factory=list)

    @property
    def returncode(self):
        return None if self.proc is None else self.proc.poll()

    @property
    def running(self):
        return self.proc is not None and self.proc.poll() is None


@dataclass
class LaunchResult:
    """How a launch went: exit status, crashes, where things are, and the final metrics."""

    status: int
    crashed: list = field(default_factory=list)
    run_dir: Path | None = None
    bag: Path | None = None
    metrics: dict | None = None
    timed_out: bool = False
    message: str = ''
    notes: list = field(default_factory=list)


class Launcher:
    """The viscover graph for one run.

    scene_dir: scene bundle folder; params: effective parameters (robots, strategy, seed, ...);
    run_dir: where params files, logs, metrics.json, the checkpoint and (with record) the bag
    go; domain_id: a private ROS_DOMAIN_ID; record: write a rosbag2 (MCAP) folder run_dir/bag;
    robots_per_process: host that many robots (simulator and explorer) per process;
    respawn: restart the controller when it dies (it resumes from its checkpoint).
    """

    def __init__(self, scene_dir, params, run_dir, domain_id, record=False, duration=None,
                 startup_timeout=60.0, echo=print, robots_per_process=1, respawn=True,
                 env=None, progress=None, foxglove_port=None, force=False):
        self.scene_dir = Path(scene_dir).resolve()
        self.params = dict(params)
        self.run_dir = Path(run_dir).resolve()
        self.domain_id = int(domain_id)
        if not 0 <= self.domain_id <= MAX_DOMAIN_ID:  # Fast DDS maps 0..232 to ports
            raise ViscoverError(f'ROS_DOMAIN_ID {domain_id}: expected 0 to {MAX_DOMAIN_ID}')
        self.force = force
        self.record = record
        self.duration = duration
        self.startup_timeout = startup_timeout
        self.echo = echo
        self.children = []
        self.n = int(self.params['robots'])
        self.per_process = max(1, int(robots_per_process))
        self.respawn = respawn
        self.env = ros_env(self.domain_id, env)
        self.bag = self.run_dir / 'bag' if record else None
        self.progress = progress  # called as progress(latest CoverageStats or None, elapsed s)
        self.foxglove_port = foxglove_port  # serve the topics to Foxglove on this port

    # ---------------------------------------------------------------- set-up

    def prepare(self):
        """Write the run's params files; return the list of Child (not started).

        Everything is checked before the run folder is touched; a previous launch run folder
        there is replaced (any folder with force; core.outputs), so a launch that failed never
        blocks the next one.
        """
        if self.foxglove_port is not None:
            check_port_free(self.params['foxglove_host'], self.foxglove_port)
        scene = Scene.load(self.scene_dir)
        starts = start_poses(scene, self.n, self.params['start_area_radius'],
                             self.params['seed'])
        outputs.claim(self.run_dir, 'launch', self.force)
        logs = self.run_dir / 'logs'
        logs.mkdir(exist_ok=True)
        values = {**self.params, 'scene': str(self.scene_dir), 'run_dir': str(self.run_dir),
                  'checkpoint': str(self.run_dir / 'checkpoint.npz')}
        if self.foxglove_port is not None:
            values['foxglove_port'] = int(self.foxglove_port)
        if self.record:
            values['bag_path'] = str(self.bag)
            values['record_topics'] = ','.join(f'{t}={ty}' for t, ty in
                                               recorded_topics(self.n))
        main = self.run_dir / 'params.yaml'
        atomic.write_text(main, P.render_yaml(values))
        py = sys.executable
        def node(name):
            return [py, '-m', NODE_MODULES[name], '--ros-args', '--params-file', str(main)]

        children = [Child('coverage_controller', node('coverage_controller'),
                          logs / 'coverage_controller.log', respawn=self.respawn),
                    Child('camera_sim', node('camera_sim'), logs / 'camera_sim.log')]
        if self.record:
            children.insert(0, Child('recorder', node('recorder'), logs / 'recorder.log'))
        if self.foxglove_port is not None:
            children.append(Child('foxglove_bridge', node('foxglove_bridge'),
                                  logs / 'foxglove_bridge.log'))
        robot_args = {}
        for r in range(self.n):
            robot = self.run_dir / f'robot_{r}.yaml'
            atomic.write_text(
                robot, f'/**:\n  ros__parameters:\n    robot_id: {r}\n'
                f'/**/diffdrive_sim:\n  ros__parameters:\n'
                f'    start_x: {float(starts[r][0])!r}\n    start_y: {float(starts[r][1])!r}\n'
                f'    start_yaw: {float(starts[r][2])!r}\n'
                f'/**/explorer:\n  ros__parameters:\n'
                f'    request_log: {logs / f"robot_{r}_requests.csv"}\n')
            ns = ['--params-file', str(robot), '-r', f'__ns:=/robot_{r}']
            robot_args[r] = (['--ros-args', '--params-file', str(main)] + ns,
                             ['-r', 'next_goal:=/coverage/next_goal'])
            if self.per_process == 1:
                children.append(Child(f'robot_{r}/diffdrive_sim', node('diffdrive_sim') + ns,
                                      logs / f'robot_{r}_diffdrive_sim.log', robots=(r,)))
                children.append(Child(f'robot_{r}/explorer', node('explorer') + ns
                                      + robot_args[r][1], logs / f'robot_{r}_explorer.log',
                                      finishes=True, robots=(r,)))
        if self.per_process > 1:
            for first in range(0, self.n, self.per_process):
                group = tuple(range(first, min(first + self.per_process, self.n)))
                spec = []
                for r in group:
                    spec.append({'kind': 'diffdrive_sim', 'args': robot_args[r][0]})
                    spec.append({'kind': 'explorer', 'args': robot_args[r][0] + robot_args[r][1]})
                name = f'robots_{group[0]}-{group[-1]}'
                path = self.run_dir / f'{name}.yaml'
                atomic.write_text(path, yaml.safe_dump(spec))
                children.append(Child(f'{name}/container',
                                      [py, '-m', 'viscover_ros.nodes.container', str(path)],
                                      logs / f'{name}.log', finishes=True, robots=group))
        self.children = children
        return children

    def start(self, which=None):
        """Start the children selected by ``which`` (a predicate on Child; None: all)."""
        for c in self.children:
            if c.proc is None and (which is None or which(c)):
                self._spawn(c)

    def _spawn(self, c):
        log = open(c.log, 'ab')
        # the lifeline (procs) ends a node whose launcher died, whatever thread started it
        c.proc = subprocess.Popen(c.argv, stdout=log, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, start_new_session=True,
                                  preexec_fn=die_with_parent, **procs.popen_kwargs(self.env))
        log.close()

    def print_commands(self):
        self.echo(f'starting {len(self.children)} processes (ROS_DOMAIN_ID={self.domain_id}, '
                  f'discovery {self.env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "from profile")}):')
        for c in self.children:
            self.echo(f'  {c.name}: {" ".join(c.argv)}')

    # ------------------------------------------------------------- watching

    def failed(self, c):
        """Return True when child ``c`` failed: it exited on its own with an error (a
        finishing child that ends with status 0 has not), or did not stop cleanly when asked."""
        rc = c.returncode
        if rc is None:
            return False
        if c.stopped_by_us:
            return c.killed or rc not in (0, -signal.SIGINT)
        return not (c.finishes and rc == 0)

    def crashed(self):
        """Return the children that failed, or failed once and were respawned."""
        return [c for c in self.children if self.failed(c) or c.failures]

    def finishers_running(self):
        return [c for c in self.children if c.finishes and c.running]

    def _watch(self, result):
        """Handle children that died during the run; return False to abort the run."""
        for c in self.children:
            if c.finishes or c.proc is None or c.running or c.stopped_by_us:
                continue
            if c.respawn and c.restarts < MAX_RESPAWNS:
                c.failures.append(c.returncode)
                c.restarts += 1
                self.echo(f'{c.name} died (exit {c.returncode}); restarting it '
                          f'({c.restarts} of {MAX_RESPAWNS})')
                result.notes.append(f'{c.name} died (exit {c.returncode}) and was restarted')
                self._spawn(c)
            elif c.name in ('recorder', 'foxglove_bridge') or c.robots:
                if not c.failures:  # a lost robot or recorder: the run goes on without it
                    c.failures.append(c.returncode)
                    self.echo(f'{c.name} died (exit {c.returncode})'
                              + (': the bag is truncated' if c.name == 'recorder' else ''))
            elif not c.failures:
                c.failures.append(c.returncode)
                self.echo(f'{c.name} died (exit {c.returncode}): stopping the run')
                return False
        for c in self.children:
            if c.finishes and c.proc is not None and not c.running and self.failed(c) \
                    and not c.failures:
                c.failures.append(c.returncode)
                self.echo(f'{c.name} died (exit {c.returncode}); the other robots go on')
        return True

    def run(self):
        """Start, wait for the graph, run to the end, stop; return a LaunchResult."""
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from viscover_ros.graph import GraphWatcher

        self.prepare()
        os.environ.update(self.env)
        # no rclpy signal handlers: Ctrl-C must reach the stop sequence as KeyboardInterrupt
        rclpy.init(domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        watcher = None
        result = LaunchResult(0, run_dir=self.run_dir, bag=self.bag)
        try:
            watcher = GraphWatcher(self.n)
            self.print_commands()
            # the explorers start last: by then the controller, the camera, the simulators and
            # the recorder are all up and subscribed, so no goal or view is lost
            self.start(lambda c: not c.finishes or self.per_process > 1)
            t0 = time.monotonic()
            def abort():
                return any(self.failed(c) for c in self.children)

            missing = watcher.wait_graph(self.startup_timeout, self.record, abort)
            if not missing and self.record:
                missing = watcher.wait_recorder([t for t, _ in recorded_topics(self.n)],
                                                self.startup_timeout, abort)
            if not missing and self.foxglove_port is not None:
                # the bridge subscribes once its server listens: then the app can connect
                missing = watcher.wait_recorder([t for t, _ in recorded_topics(self.n)],
                                                self.startup_timeout, abort, 'foxglove_bridge')
            if missing:
                result.status = 1
                result.message = ('graph not up after '
                                  f'{self.startup_timeout:.0f} s: missing {", ".join(missing)}'
                                  if not abort() else 'a node crashed at start')
            else:
                self.start()
                self.echo(f'graph up in {time.monotonic() - t0:.1f} s: controller, camera, '
                          f'{self.n} robots{", recorder" if self.record else ""}')
                if self.foxglove_port is not None:
                    self.echo(f'Foxglove: connect the app to ws://localhost:{self.foxglove_port}'
                              f' (layout: config/foxglove-layout.json)')
                while self.finishers_running():
                    if not self._watch(result):
                        break
                    if self.duration is not None and time.monotonic() - t0 > self.duration:
                        result.timed_out = True
                        self.echo(f'duration of {self.duration:.0f} s reached')
                        break
                    watcher.spin(0.2)
                    if self.progress is not None:
                        self.progress(watcher.stats, time.monotonic() - t0)
                self._watch(result)
                for c in self.finishers_running():
                    self._stop(c)
                done = [r for c in self.children if c.finishes and not self.failed(c)
                        for r in c.robots]
                watcher.wait_fused(FUSE_TIMEOUT, done)
        except KeyboardInterrupt:
            result.message = 'interrupted'
            result.status = 130
        finally:
            self.stop_all()
            if watcher is not None:
                watcher.destroy_node()
            rclpy.try_shutdown()
        self._check_bag(result)
        crashed = self.crashed()
        result.crashed = [f'{c.name} (exit {c.failures[0] if c.failures else c.returncode}, '
                          f'log {c.log})' for c in crashed]
        if crashed and result.status == 0:
            result.status = 1
            result.message = 'crashed: ' + '; '.join(result.crashed)
        metrics = self.run_dir / 'metrics.json'
        if metrics.exists():
            result.metrics = json.loads(metrics.read_text())
        return result

    def _check_bag(self, result):
        """After the run: a bag whose recorder did not close it is recovered and reported."""
        if not self.record:
            return
        from viscover_ros import bagtools

        rec = next(c for c in self.children if c.name == 'recorder')
        if (self.bag / 'metadata.yaml').exists() and not self.failed(rec) and not rec.failures:
            return
        try:
            report = bagtools.recover(self.bag)
        except bagtools.BagError as exc:
            result.notes.append(f'bag {self.bag}: truncated and not recoverable: {exc}')
        else:
            result.notes.append(f'bag {self.bag}: the recorder did not close it (exit '
                                f'{rec.failures[0] if rec.failures else rec.returncode}); '
                                f'truncated at byte {report["truncated_at"]}, recovered '
                                f'{report["messages"]} messages in {report["chunks"]} complete '
                                f'chunks')
        self.echo(result.notes[-1])

    # -------------------------------------------------------------- stopping

    def _stop(self, child):
        """Stop one child: SIGINT, then SIGTERM, then SIGKILL after timeouts."""
        if child.proc is None or child.proc.poll() is not None:
            return
        child.stopped_by_us = True
        for sig, timeout in ((signal.SIGINT, SIGINT_TIMEOUT), (signal.SIGTERM, SIGTERM_TIMEOUT)):
            try:
                child.proc.send_signal(sig)
                child.proc.wait(timeout)
                return
            except subprocess.TimeoutExpired:
                self.echo(f'{child.name} ignored {sig.name}')
            except ProcessLookupError:
                return
        child.killed = True
        child.proc.kill()
        child.proc.wait()

    def stop_all(self):
        """Stop every child, robots first and the recorder last (so it sees everything)."""
        order = sorted(self.children, key=lambda c: (c.name == 'recorder',
                                                     c.name == 'coverage_controller'))
        for c in order:
            self._stop(c)
