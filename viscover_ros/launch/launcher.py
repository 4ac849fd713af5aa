"""Start, watch and stop the viscover ROS 2 graph (ROS 2 launch has no PyPI wheel).

Every node runs as its own process with the run's params file (one flat /** section), its
namespace and per-robot ``-p`` values, a private ROS_DOMAIN_ID, discovery limited to localhost.
The launcher waits until the graph is up (services and topics discovered, the recorder and,
with ``foxglove_port``, the Foxglove bridge subscribed), starts the explorers, runs until every
explorer has stopped (batteries spent) or ``duration`` passes from then, asks the explorers
still running to stop (their stop service, with the reason), waits for the controller to have
every last view and state, then stops the rest in order: simulators and camera, then the
controller (its final metrics.json and stats), then the recorder (which takes in what arrived,
then closes the bag) and the bridge; each with SIGINT, then SIGTERM, then SIGKILL after
timeouts. Children die with the launcher (their lifeline pipe, procs.py, and
PR_SET_PDEATHSIG), so none is left orphaned even if the launcher itself is killed. The exit
status is non-zero when a node crashed. ``ros2_run_lines`` gives the same graph as ``ros2 run``
commands.
"""

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import shlex
import signal
import subprocess
import sys
import threading
import time

import yaml

from viscover_ros.core import params as P
from viscover_ros.ros.topics import recorded_topics
from viscover_ros.scene.model import Scene
from viscover_ros.sim.episode import start_poses
from viscover_ros.util import atomic, outputs, procs
from viscover_ros.util.cpus import available, parse_cpus, pin, rest_of
from viscover_ros.util.errors import ViscoverError
from viscover_ros.util.interrupts import GATE

NODE_MODULES = {
    'coverage_controller': 'viscover_ros.ros.nodes.coverage_controller',
    'camera_sim': 'viscover_ros.ros.nodes.camera_sim',
    'diffdrive_sim': 'viscover_ros.ros.nodes.diffdrive_sim',
    'explorer': 'viscover_ros.ros.nodes.explorer',
    'recorder': 'viscover_ros.ros.nodes.recorder',
    'observation_adapter': 'viscover_ros.ros.nodes.observation_adapter',
    'foxglove_bridge': 'viscover_ros.ros.nodes.foxglove_bridge',
}
SIGINT_TIMEOUT = 10.0  # [s] before SIGTERM
SIGTERM_TIMEOUT = 5.0  # [s] before SIGKILL
STACKS_TIMEOUT = 1.0  # [s] for a hung node to write its stacks (SIGUSR1) before SIGKILL
FUSE_TIMEOUT = 15.0  # [s] wait for the last observations to be fused before stopping
EXPLORER_STOP_TIMEOUT = 15.0  # [s] for explorers asked to stop to end by themselves
PACKAGE = 'viscover_ros'

MAX_RESPAWNS = 3  # restarts of a respawning node (the controller) before the run is aborted
MAX_DOMAIN_ID = 232  # Fast DDS computes its ports from the domain: above 232 they overflow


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
    respawn: restarted when it dies (the controller, which resumes from its checkpoint);
    stage: the order in which the launcher stops children (explorers 0, then simulators,
    camera and controller 1, the recorder and the Foxglove bridge 2 last); ros2_run: the same
    as a `ros2 run` line."""

    name: str
    argv: list
    log: Path
    stage: int = 1
    ros2_run: str = ''
    finishes: bool = False
    respawn: bool = False
    robots: tuple = ()
    proc: subprocess.Popen | None = None
    started_at: float = 0.0  # [s, steady clock] of its last (re)start
    stopped_by_us: bool = False
    interrupted: bool = False  # SIGINT sent (an orderly stop under way)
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
    respawn: restart the controller when it dies (it resumes from its checkpoint);
    on_final: callable(run_dir) run once the controller has written its final files (while
    the recorder closes the bag), its return value kept as final_output.
    """

    def __init__(self, scene_dir, params, run_dir, domain_id, record=False, duration=None,
                 startup_timeout=60.0, echo=print, robots_per_process=1, respawn=True,
                 env=None, on_final=None, progress=None, foxglove_port=None, force=False):
        self.scene_dir = Path(scene_dir).resolve()
        self.params = dict(params)
        self.run_dir = Path(run_dir).resolve()
        self.domain_id = int(domain_id)
        if not 0 <= self.domain_id <= MAX_DOMAIN_ID:  # Fast DDS maps 0..232 to ports
            raise ViscoverError(f'ROS_DOMAIN_ID {domain_id}: expected 0 to {MAX_DOMAIN_ID}')
        self.force = force
        # the controller on CPUs of its own (cpu_affinity): the other children kept off them
        self.controller_cpus = parse_cpus(self.params.get('cpu_affinity', ''))
        self.other_cpus = rest_of(self.controller_cpus) if self.controller_cpus else None
        self.record = record
        self.duration = duration
        self.startup_timeout = startup_timeout
        self.echo = echo
        self.children = []
        self.n = int(self.params['robots'])
        self.per_process = max(1, int(robots_per_process))
        self.respawn = respawn
        self.env = ros_env(self.domain_id, env)
        # rcl's own log file of every node process goes with the run (logs/ros), not into
        # ~/.ros/log, where one file per process piled up run after run (the user's
        # ROS_LOG_DIR wins)
        self.env.setdefault('ROS_LOG_DIR', str(self.run_dir / 'logs' / 'ros'))
        self.bag = self.run_dir / 'bag' if record else None
        self.t0 = None  # when the graph was up (the explorers started)
        self.on_final = on_final  # callable(run_dir) once the controller's files are final
        self.final_output = None
        self.starts = None  # (robots, 3) start poses, from prepare()
        self.params_file = self.run_dir / 'params.yaml'
        self.progress = progress  # called as progress(latest CoverageStats or None, elapsed s)
        self.foxglove_port = foxglove_port  # serve the topics to Foxglove on this port

    # ---------------------------------------------------------------- set-up

    def prepare(self):
        """Write the run's params file and rviz config; return the list of Child (not
        started).

        Everything is checked before the run folder is touched; a previous launch run folder
        there is replaced (any folder with force; core.outputs), so a launch that failed never
        blocks the next one.
        """
        if self.foxglove_port is not None:
            check_port_free(self.params['foxglove_host'], self.foxglove_port)
        scene = Scene.load(self.scene_dir)
        self.starts = start_poses(scene, self.n, self.params['start_area_radius'],
                                  self.params['seed'], self.params['start_area'])
        outputs.claim(self.run_dir, 'launch', self.force)
        (self.run_dir / 'logs').mkdir(exist_ok=True)
        values = {**self.params, 'scene': str(self.scene_dir), 'run_dir': str(self.run_dir),
                  'checkpoint': str(self.run_dir / 'checkpoint.npz')}
        if self.foxglove_port is not None:
            values['foxglove_port'] = int(self.foxglove_port)
        if self.record:
            values['bag_path'] = str(self.bag)
            values['record_topics'] = ','.join(f'{t}={ty}' for t, ty in
                                               recorded_topics(self.n))
        self.params_file = self.run_dir / 'params.yaml'
        atomic.write_text(self.params_file, P.render_yaml(values))
        from viscover_ros.launch.rviz import rviz_config

        atomic.write_text(self.run_dir / 'viscover.rviz',
                          rviz_config(self.n, self.params['map_frame']))
        self.children = self._children()
        return self.children

    def ros_args(self, node, robot=None):
        """Return the --ros-args of ``node`` (of robot ``robot`` for per-robot nodes)."""
        args = ['--ros-args', '--params-file', str(self.params_file)]
        if robot is None:
            return args
        x, y, yaw = (float(v) for v in self.starts[robot])
        args += ['-r', f'__ns:=/robot_{robot}', '-p', f'robot_id:={robot}']
        if node == 'diffdrive_sim':
            args += ['-p', f'start_x:={x!r}', '-p', f'start_y:={y!r}',
                     '-p', f'start_yaw:={yaw!r}']
        elif node == 'explorer':
            log = self.run_dir / 'logs' / f'robot_{robot}_requests.csv'
            args += ['-p', f'request_log:={log}']
        return args

    def _child(self, node, robot=None, **kw):
        name = node if robot is None else f'robot_{robot}/{node}'
        log = self.run_dir / 'logs' / (name.replace('/', '_') + '.log')
        args = self.ros_args(node, robot)
        return Child(name, [sys.executable, '-m', NODE_MODULES[node]] + args, log,
                     ros2_run=shlex.join(['ros2', 'run', PACKAGE, node] + args), **kw)

    def _children(self):
        """Return every Child of the graph: one process per node, or robots per container."""
        children = [self._child('coverage_controller', respawn=self.respawn),
                    self._child('camera_sim')]
        if self.record:
            children.insert(0, self._child('recorder', stage=2))
        if self.foxglove_port is not None:
            # stopped with the recorder, after the controller's final stats (it serves them)
            children.append(self._child('foxglove_bridge', stage=2))
        if self.per_process == 1:
            for r in range(self.n):
                children.append(self._child('diffdrive_sim', r, robots=(r,)))
                children.append(self._child('explorer', r, finishes=True, robots=(r,),
                                            stage=0))
            return children
        for first in range(0, self.n, self.per_process):
            group = tuple(range(first, min(first + self.per_process, self.n)))
            spec = [{'kind': kind, 'args': self.ros_args(kind, r)}
                    for r in group for kind in ('diffdrive_sim', 'explorer')]
            name = f'robots_{group[0]}-{group[-1]}'
            path = self.run_dir / f'{name}.yaml'
            atomic.write_text(path, yaml.safe_dump(spec))
            children.append(Child(f'{name}/container',
                                  [sys.executable, '-m', 'viscover_ros.ros.container',
                                   str(path)], self.run_dir / 'logs' / f'{name}.log',
                                  finishes=True, robots=group, stage=0))
        return children

    def ros2_run_lines(self):
        """Return the graph as `ros2 run` commands, one per node process (prepare() first)."""
        lines = [f'# viscover graph: {self.n} robots, {self.params["strategy"]}, seed '
                 f'{self.params["seed"]}; run folder {self.run_dir}',
                 '# each line in its own shell, after sourcing ROS 2 and the workspace '
                 '(install/setup.bash, or setup.sh),',
                 '# all with the same ROS_DOMAIN_ID; the explorers last, once the others are up']
        kinds = [('recorder', None)] if self.record else []
        kinds += [('coverage_controller', None), ('camera_sim', None)]
        kinds += [('foxglove_bridge', None)] if self.foxglove_port is not None else []
        kinds += [('diffdrive_sim', r) for r in range(self.n)]
        kinds += [('explorer', r) for r in range(self.n)]
        for node, robot in kinds:
            lines.append(shlex.join(['ros2', 'run', PACKAGE, node] + self.ros_args(node, robot)))
        return lines

    def start(self, which=None):
        """Start the children selected by ``which`` (a predicate on Child; None: all)."""
        for c in self.children:
            if c.proc is None and (which is None or which(c)):
                self._spawn(c)

    def _spawn(self, c):
        c.started_at = time.monotonic()
        c.interrupted = False
        log = open(c.log, 'ab')
        # the lifeline (procs) ends a node whose launcher died, whatever thread started it
        cpus = None  # set in the child before it runs: every thread inherits it
        if self.other_cpus:
            cpus = self.controller_cpus if c.name == 'coverage_controller' else self.other_cpus

        def preexec():
            procs.die_with_parent()
            if cpus:
                os.sched_setaffinity(0, cpus)
        c.proc = subprocess.Popen(c.argv, stdout=log, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, start_new_session=True,
                                  preexec_fn=preexec, **procs.popen_kwargs(self.env))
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

        from viscover_ros.launch.graph import GraphWatcher

        self.prepare()
        os.environ.update(self.env)
        restore = available() if self.other_cpus else None
        if restore:  # the launcher too stays off the controller's CPUs meanwhile
            pin(0, self.other_cpus)
        # no rclpy signal handlers: Ctrl-C must reach the stop sequence as KeyboardInterrupt,
        # and never from inside an rclpy call (viscover_ros.util.interrupts)
        previous = (signal.signal(signal.SIGINT, GATE.handler)
                    if threading.current_thread() is threading.main_thread() else None)
        with GATE.deferred():
            rclpy.init(domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        watcher = None
        result = LaunchResult(0, run_dir=self.run_dir, bag=self.bag)
        try:
            with GATE.deferred():
                watcher = GraphWatcher(self.n)
            self.print_commands()
            if self._bring_up(watcher, result):
                reason = self._run_loop(watcher, result)
                self._wind_down(watcher, result, reason)
        except KeyboardInterrupt:
            result.message = 'interrupted'
            result.status = 130
            try:  # a second Ctrl-C skips the orderly stop
                self._wind_down(watcher, result, 'interrupted (Ctrl-C)')
            except KeyboardInterrupt:
                pass
        finally:
            try:
                self.stop_all()
            finally:
                with GATE.deferred():
                    if watcher is not None:
                        watcher.destroy_node()
                    rclpy.try_shutdown()
                if previous is not None:
                    signal.signal(signal.SIGINT, previous)
                if restore:
                    pin(0, restore)
        self._conclude(result)
        return result

    def _bring_up(self, watcher, result):
        """Start the graph, the explorers last; return False (and say why) if it is not up."""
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
            return False
        self.start()
        self.t0 = time.monotonic()  # --duration counts from here: the graph is up
        self.echo(f'graph up in {self.t0 - t0:.1f} s: controller, camera, {self.n} robots'
                  f'{", recorder" if self.record else ""}')
        if self.foxglove_port is not None:
            self.echo(f'Foxglove: connect the app to ws://localhost:{self.foxglove_port}'
                      f' (layout: config/foxglove-layout.json)')
        return True

    def _active(self, watcher):
        """Return the explorer processes running whose robots have not all said they stopped
        (an explorer that said so is on its way out: the controller has its last state)."""
        return [c for c in self.finishers_running()
                if not all(watcher.stopped(r) for r in c.robots)]

    def _run_loop(self, watcher, result):
        """Run until every explorer has stopped or the duration is over; return why the
        explorers still running are to stop (None when none is)."""
        while self._active(watcher):
            if not self._watch(result):
                return 'the run was aborted'
            if self.duration is not None and time.monotonic() - self.t0 > self.duration:
                result.timed_out = True
                self.echo(f'duration of {self.duration:g} s reached')
                return f'duration {self.duration:g} s reached'
            watcher.spin(0.1)
            if self.progress is not None:
                self.progress(watcher.stats, time.monotonic() - self.t0)
        return None

    def _wind_down(self, watcher, result, reason):
        """Stop the explorers still running (saying why), wait until the controller has every
        last view and state, then stop the rest in order (the recorder last)."""
        if watcher is None:
            return
        running = [r for c in self._active(watcher) for r in c.robots]
        if running and reason:
            watcher.stop_explorers(running, reason, EXPLORER_STOP_TIMEOUT,
                                   lambda: not self._active(watcher))
        for c in self._active(watcher):  # did not answer its stop service
            self._signal(c, signal.SIGINT)
        self._watch(result)
        done = [r for c in self.children if c.finishes and not self.failed(c)
                for r in c.robots]
        # from the controller running now: one restarted late has to restore and say so
        since = max([c.started_at for c in self.children if c.respawn], default=0.0)
        watcher.wait_settled(FUSE_TIMEOUT, done, since)
        self._stop_final(watcher)

    def _stop_final(self, watcher):
        """Stop the simulators, the camera and the controller, then the recorder (and the
        Foxglove bridge, which forwards the final stats too).

        The recorder is asked to stop as soon as the controller's last stats (marked final,
        published after its final metrics.json when it is asked to stop) arrive here; it keeps
        recording until the controller has left the graph, then closes the bag, so the bag
        ends with those stats. The results are drawn meanwhile, from the final files.
        """
        stage1 = [c for c in self.children if c.stage == 1]
        recorder = [c for c in self.children if c.stage == 2]
        signalled = time.monotonic()
        for c in stage1:
            self._signal(c, signal.SIGINT)
        controller = next((c for c in stage1 if c.respawn), None)
        if watcher is not None and controller is not None:
            deadline = signalled + SIGINT_TIMEOUT
            while controller.running and watcher.final_time <= signalled \
                    and time.monotonic() < deadline:
                watcher.spin(0.02)
        worker = self._start_on_final()
        for c in recorder:
            self._signal(c, signal.SIGINT)
        self._stop_group(stage1)
        self._stop_group(recorder)
        # the explorers end by themselves once they have said why (SIGINT after a timeout)
        explorers = [c for c in self.children if c.stage == 0]
        deadline = time.monotonic() + SIGINT_TIMEOUT
        while any(c.running for c in explorers) and time.monotonic() < deadline:
            time.sleep(0.02)
        self._stop_group(explorers)
        if worker is not None:
            worker.join()

    def _signal(self, child, sig):
        """Send ``sig`` to a running child (it counts as stopped by the launcher); a second
        SIGINT would cut its orderly stop short, so SIGINT goes once."""
        if child.proc is None or child.proc.poll() is not None:
            return
        child.stopped_by_us = True
        if sig == signal.SIGINT:
            if child.interrupted:
                return
            child.interrupted = True
        try:
            child.proc.send_signal(sig)
        except ProcessLookupError:
            pass

    def _start_on_final(self):
        """Run on_final(run_dir) in a thread (None without one)."""
        if self.on_final is None or not (self.run_dir / 'metrics.json').exists():
            return None

        def work():
            try:
                self.final_output = self.on_final(self.run_dir)
            except Exception as exc:  # a figure must not turn a good run into a failed one
                self.echo(f'after the run: {exc!r}')

        worker = threading.Thread(target=work, name='on_final', daemon=True)
        worker.start()
        return worker

    def _conclude(self, result):
        """Repair the bag if needed, collect crashes and the final metrics."""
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

    def _check_bag(self, result):
        """After the run: a bag whose recorder did not close it is recovered and reported."""
        if not self.record:
            return
        from viscover_ros.runs import bags as bagtools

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

    def _stop_group(self, children):
        """Stop children together: SIGINT, then SIGTERM, then SIGKILL after timeouts."""
        live = [c for c in children if c.proc is not None and c.proc.poll() is None]
        for c in live:
            c.stopped_by_us = True
        for sig, timeout in ((signal.SIGINT, SIGINT_TIMEOUT), (signal.SIGTERM, SIGTERM_TIMEOUT)):
            for c in live:
                self._signal(c, sig)
            deadline = time.monotonic() + timeout
            for c in live:
                try:
                    c.proc.wait(max(deadline - time.monotonic(), 0.0))
                except subprocess.TimeoutExpired:
                    self.echo(f'{c.name} ignored {sig.name}')
            live = [c for c in live if c.proc.poll() is None]
            if not live:
                return
        self._dump_stacks(live)
        for c in live:
            c.killed = True
            c.proc.kill()
            c.proc.wait()

    def _dump_stacks(self, children):
        """Ask nodes that ignored SIGINT and SIGTERM for their threads' stacks (SIGUSR1, see
        spin.spin_nodes), all at once, so that their logs show where they hung, before they
        are killed."""
        asked = []
        for c in children:
            try:
                c.proc.send_signal(signal.SIGUSR1)
            except ProcessLookupError:
                continue
            asked.append(c)
        deadline = time.monotonic() + STACKS_TIMEOUT
        for c in asked:
            try:
                c.proc.wait(max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                pass
            self.echo(f'{c.name}: its stacks when it hung are in {c.log}')

    def _stop(self, child):
        """Stop one child (see _stop_group)."""
        self._stop_group([child])

    def _stop_stage(self, stage):
        self._stop_group([c for c in self.children if c.stage == stage])

    def stop_all(self):
        """Stop every child still running, stage by stage: explorers, simulators and camera,
        the controller (its final metrics and stats), the recorder last (so it has them)."""
        for stage in sorted({c.stage for c in self.children}):
            self._stop_stage(stage)
