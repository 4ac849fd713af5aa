"""Start, watch and stop the viscover ROS 2 graph (ROS 2 launch has no PyPI wheel).

The graph is description.py's (every node its own process, a private ROS_DOMAIN_ID, discovery
limited to localhost), its processes supervisor.py's, what follows the run postrun.py's; the
Launcher puts them in order. It waits until the graph is up (services and topics discovered,
the recorder and, with ``foxglove_port``, the Foxglove bridge subscribed), starts the explorers,
runs until every explorer has stopped (batteries spent) or ``duration`` passes from then, asks
the explorers still running to stop (their stop service, with the reason), waits for the
controller to have every last view and state, then stops the rest in order: simulators and
camera, then the controller (its final metrics.json and stats), then the recorder (which takes
in what arrived, then closes the bag) and the bridge; each with SIGINT, then SIGTERM, then
SIGKILL after timeouts. A file of the run that a node cannot write (a full, read-only or
vanished run folder: /storage_errors, ros/storage.py) ends the run the same way, at once, and
is its last line. At the end the bag's observations and goals are counted against the
controller's (runs/bagcount.py), and a gap is said and written into metrics.json (bag_gap).
The exit status is non-zero when a node crashed or a file could not be written.
``ros2_run_lines`` gives the same graph as ``ros2 run`` commands.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import shlex
import signal
import sys
import threading
import time

from viscover_ros.launch import foxglove_layout
from viscover_ros.launch.description import GraphDescription, ros_env
from viscover_ros.launch.postrun import (
    crash_lines,
    final_metrics,
    FinalStep,
    record_bag_gap,
    recover_bag,
)
from viscover_ros.launch.shm import ShmTracker
from viscover_ros.launch.supervisor import Child, SIGINT_TIMEOUT, Supervisor
from viscover_ros.ros.storage import storage_path
from viscover_ros.ros.topics import recorded_topics
from viscover_ros.scene.model import Scene
from viscover_ros.sim.episode import start_poses
from viscover_ros.util import atomic, keys, outputs
from viscover_ros.util.cpus import available, parse_cpus, pin, rest_of
from viscover_ros.util.errors import ConfigError, ViscoverError
from viscover_ros.util.interrupts import GATE

FUSE_TIMEOUT = 15.0  # [s] wait for the last observations to be fused before stopping
EXPLORER_STOP_TIMEOUT = 15.0  # [s] for explorers asked to stop to end by themselves
MAX_DOMAIN_ID = 232  # Fast DDS computes its ports from the domain: above 232 they overflow


def check_port_free(host, port):
    """Raise ViscoverError unless a TCP server could listen on host:port (--foxglove)."""
    import socket

    with socket.socket() as sock:
        try:
            sock.bind((host, int(port)))
        except OSError as exc:
            raise ViscoverError(f'--foxglove {port}: cannot listen on {host}:{port} '
                                f'({exc.strerror or exc})') from None


def _is_controller(child):
    """Return True for a coverage_controller's process (the central one, or a decentralised
    robot's own): the one whose final stats and restarts the wind-down waits for (a respawned
    camera or radio has none)."""
    return child.name.endswith('coverage_controller')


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
    storage: list = field(default_factory=list)  # the files of the run that could not be written
    bag_gap: dict | None = None  # what the bag lacks against the controller (runs.bagcount)


class Launcher(Supervisor):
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
        self.domain_id = int(domain_id)
        if not 0 <= self.domain_id <= MAX_DOMAIN_ID:  # Fast DDS maps 0..232 to ports
            raise ViscoverError(f'ROS_DOMAIN_ID {domain_id}: expected 0 to {MAX_DOMAIN_ID}')
        params = dict(params)
        # the controller on CPUs of its own (cpu_affinity): the other children kept off them
        controller_cpus = parse_cpus(params.get('cpu_affinity', ''))
        super().__init__(ros_env(self.domain_id, env), echo, controller_cpus,
                         rest_of(controller_cpus) if controller_cpus else None)
        self.graph = GraphDescription(params, Path(scene_dir).resolve(),
                                      Path(run_dir).resolve(), record=record,
                                      foxglove_port=foxglove_port,
                                      per_process=max(1, int(robots_per_process)),
                                      respawn=respawn,
                                      enclaves=self.env.get('ROS_SECURITY_ENABLE') == 'true')
        self.params = params
        self.scene_dir = self.graph.scene_dir
        self.run_dir = self.graph.run_dir
        self.force = force
        self.record = record
        self.duration = duration
        self.startup_timeout = startup_timeout
        self.n = self.graph.n
        self.per_process = self.graph.per_process
        self.respawn = respawn
        # rcl's own log file of every node process goes with the run (logs/ros), not into
        # ~/.ros/log, where one file per process piled up run after run (the user's
        # ROS_LOG_DIR wins)
        self.env.setdefault('ROS_LOG_DIR', str(self.run_dir / 'logs' / 'ros'))
        self.bag = self.graph.bag
        self.t0 = None  # when the graph was up (the explorers started)
        self.on_final = on_final  # callable(run_dir) once the controller's files are final
        self._final = None  # the FinalStep of on_final, once started
        self.params_file = self.graph.params_file
        self.progress = progress  # called as progress(latest CoverageStats or None, elapsed s)
        self.foxglove_port = foxglove_port  # serve the topics to Foxglove on this port
        self.keyring = None  # the team's keys (util.keys.Keyring), from prepare() with signing

    @property
    def metrics_dir(self):
        """Return the folder of the metrics.json the run ends with: the run folder, or, in a
        decentralised team, robot 0's (each robot's node writes run_dir/robot_<i>/)."""
        return self.graph.controller_dir(0 if self.graph.decentralised else None)

    @property
    def final_output(self):
        """Return what on_final returned (None before it has, or when it raised)."""
        return None if self._final is None else self._final.output

    @property
    def starts(self):
        """Return the (robots, 3) start poses [m, m, rad], from prepare() (None before)."""
        return self.graph.starts

    # ---------------------------------------------------------------- set-up

    def plan(self):
        """Check everything and describe the graph without writing anything; return the list
        of Child (not started). ``--print-ros2-run`` stops here."""
        if self.foxglove_port is not None:
            check_port_free(self.params['foxglove_host'], self.foxglove_port)
        scene = Scene.load(self.scene_dir)
        self.graph.starts = start_poses(scene, self.n, self.params['start_area_radius'],
                                        self.params['seed'], self.params['start_area'])
        self.children = [Child.of(p) for p in self.graph.processes()]
        return self.children

    def prepare(self):
        """Write the run's params file and rviz config; return the list of Child (not
        started).

        Everything is checked before the run folder is touched; a previous launch run folder
        there is replaced (util.outputs: only when everything in it is what viscover wrote),
        so a launch that failed never blocks the next one.
        """
        self.plan()
        outputs.claim(self.run_dir, 'launch', self.force)
        (self.run_dir / 'logs').mkdir(exist_ok=True)
        if self.graph.decentralised:  # each robot's coverage_controller writes its own files
            for r in range(self.n):
                self.graph.controller_dir(r).mkdir(exist_ok=True)
        self._make_keys()
        atomic.write_text(self.params_file, self.graph.params_yaml())
        from viscover_ros.launch.rviz import rviz_config

        atomic.write_text(self.run_dir / 'viscover.rviz',
                          rviz_config(self.n, self.params['map_frame']))
        for path, text in self.graph.container_specs().items():
            atomic.write_text(path, text)
        return self.children

    def _make_keys(self):
        """With signing on, make the team's keys in run_dir/keys (mode 0700, files 0600): the
        team key (unless the user gave one, key_file) and each robot's own."""
        if not self.graph.signing:
            return
        folder = self.run_dir / 'keys'
        if self.params.get('key_file'):
            team = keys.load(self.graph.team_key)
            if team.kind != 'team':
                raise ConfigError(f'{team.path}: a robot key; the launcher needs the team key')
            folder.mkdir(mode=0o700, exist_ok=True)
            for r in range(self.n):
                keys.write_robot(folder, team.key, r)
        else:
            keys.write_team(folder, range(self.n))
        self.keyring = keys.load(self.graph.team_key)

    def params_script(self):
        """Return the shell lines that write the run's params file (what prepare() would)."""
        end = 'EOF_VISCOVER_PARAMS'
        lines = [f'mkdir -p {shlex.quote(str(self.run_dir))} && cat > '
                 f"{shlex.quote(str(self.params_file))} <<'{end}'",
                 *self.graph.params_yaml().splitlines(), end]
        if self.graph.signing:  # the keys prepare() would make (the nodes refuse to start without)
            team = ['--team', str(self.graph.team_key)] if self.params.get('key_file') else []
            # the Python that printed this: viscover need not be on PATH (a sourced workspace)
            lines.append(shlex.join([sys.executable, '-m', 'viscover_ros.cli', 'keys', *team,
                                     '--robots', str(self.n),
                                     '--out', str(self.run_dir / 'keys')]))
        return lines

    def ros_args(self, node, robot=None):
        """Return the --ros-args of ``node`` (of robot ``robot`` for per-robot nodes)."""
        return self.graph.ros_args(node, robot)

    def ros2_run_lines(self):
        """Return the graph as `ros2 run` commands, one per node process (prepare() first)."""
        return self.graph.ros2_run_lines()

    def print_commands(self):
        self.echo(f'starting {len(self.children)} processes (ROS_DOMAIN_ID={self.domain_id}, '
                  f'discovery {self.env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "from profile")}):')
        for c in self.children:
            self.echo(f'  {c.name}: {" ".join(c.argv)}')

    # ---------------------------------------------------------------- the run

    def run(self):
        """Start, wait for the graph, run to the end, stop; return a LaunchResult."""
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from viscover_ros.launch.graph import GraphWatcher

        self.prepare()
        self.shm = ShmTracker(self.domain_id)  # what a killed node leaves in /dev/shm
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
                watcher = GraphWatcher(self.n, self.keyring,
                                       self.params.get('signing_window', 60.0),
                                       self.graph.decentralised)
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
                        watcher.spin(0.0)  # a last failure the controller's close reported
                        result.storage = self._storage_lines(watcher)
                        watcher.destroy_node()
                    rclpy.try_shutdown()
                if previous is not None:
                    signal.signal(signal.SIGINT, previous)
                if restore:
                    pin(0, restore)
                self._clean_shm()  # once the launcher's own participant is gone too
        self._conclude(result)
        try:
            outputs.seal(self.run_dir, 'launch')  # every file the graph wrote is listed as ours
        except OSError as exc:  # a full, read-only or vanished run folder: said, not raised
            result.notes.append(f"{exc.filename or self.run_dir}: the run folder's marker not "
                                f'written ({exc.strerror or exc})')
        return result

    def _storage_lines(self, watcher):
        """Return the /storage_errors lines that name a file of this run (another's are not
        this run's business, and would let an outsider stop it), and a line of the launcher's
        own when the run folder is gone."""
        root = os.path.abspath(self.run_dir)
        # the watcher took only the lines signed by a key of the team (signing on)
        lines = [line for line in watcher.storage_errors
                 if os.path.abspath(storage_path(line)).startswith(root + os.sep)]
        if not self.run_dir.is_dir():
            lines.append(f'{self.run_dir}: the run folder is gone (launcher)')
        return lines

    def _sample_shm(self, force=False):
        self.shm.sample([c.proc.pid for c in self.children if c.running], force)

    def _clean_shm(self):
        """Remove the shared-memory segments killed nodes of this launch left (launch.shm)."""
        removed = self.shm.clean()
        if removed:
            self.echo(f'removed {len(removed)} shared-memory segments left by killed nodes '
                      f'(/dev/shm/{removed[0]}...)')

    def _bring_up(self, watcher, result):
        """Start the graph, the explorers last; return False (and say why) if it is not up."""
        # the explorers start last: by then the controller, the camera, the simulators and
        # the recorder are all up and subscribed, so no goal or view is lost
        self.start(lambda c: not c.finishes or self.per_process > 1)
        t0 = time.monotonic()

        def abort():
            return any(self.failed(c) for c in self.children)

        missing = watcher.wait_graph(self.startup_timeout, self.record, abort)
        topics = [t for t, _ in recorded_topics(self.n, self.graph.decentralised)]
        if not missing and self.record:
            missing = watcher.wait_recorder(topics, self.startup_timeout, abort)
        if not missing and self.foxglove_port is not None:
            # the bridge subscribes once its server listens: then the app can connect
            missing = watcher.wait_recorder(topics, self.startup_timeout, abort,
                                            'foxglove_bridge')
        if not missing:
            left = max(self.startup_timeout - (time.monotonic() - t0), 1.0)
            inactive = watcher.wait_active(left, abort)
            if inactive:
                missing = [f'the managed nodes active ({inactive})']
        if missing:
            result.status = 1
            result.message = ('graph not up after '
                              f'{self.startup_timeout:.0f} s: missing {", ".join(missing)}'
                              if not abort() else 'a node crashed at start')
            return False
        self.start()
        self._sample_shm(force=True)
        self.t0 = time.monotonic()  # --duration counts from here: the graph is up
        self.echo(f'graph up in {self.t0 - t0:.1f} s: controller, camera, {self.n} robots'
                  f'{", recorder" if self.record else ""}')
        if self.foxglove_port is not None:
            self.echo(foxglove_layout.connect_line(self.foxglove_port,
                                                   self.graph.decentralised))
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
            if not self.watch(result.notes):
                return 'the run was aborted'
            storage = self._storage_lines(watcher)
            if storage:  # a clear stop: the run cannot be kept, so it ends now, in order
                result.storage = storage
                self.echo(f'not written: {storage[0]}; stopping the run')
                return f'the run folder cannot be written ({storage_path(storage[0])})'
            if self.duration is not None and time.monotonic() - self.t0 > self.duration:
                result.timed_out = True
                self.echo(f'duration of {self.duration:g} s reached')
                return f'duration {self.duration:g} s reached'
            watcher.spin(0.1)
            self._sample_shm()
            if self.progress is not None:
                self.progress(watcher.stats, time.monotonic() - self.t0,
                              (self._storage_lines(watcher) or [''])[0])
        return None

    def _wind_down(self, watcher, result, reason):
        """Stop the explorers still running (saying why), wait until the controller has every
        last view and state, then stop the rest in order (the recorder last)."""
        if watcher is None:
            return
        self._sample_shm(force=True)
        watcher.spin(0.0)  # the latest stats: the robots that joined the team
        joined = watcher.joined_running()  # not the launcher's processes: their stop service
        running = [r for c in self._active(watcher) for r in c.robots] + joined
        if running and reason:
            watcher.stop_explorers(running, reason, EXPLORER_STOP_TIMEOUT,
                                   lambda: not self._active(watcher)
                                   and not watcher.joined_running())
        for c in self._active(watcher):  # did not answer its stop service
            self.send(c, signal.SIGINT)
        for r in watcher.joined_running():
            result.notes.append(f'robot {r} (joined the team) did not stop when asked')
            self.echo(result.notes[-1])
        self.watch(result.notes)
        done = [r for c in self.children if c.finishes and not self.failed(c)
                for r in c.robots]
        # a joined robot that said it stopped: the controller is to have its last views too
        done += [r for r in watcher.team() if r >= self.n and watcher.stopped(r)]
        # from the controller running now: one restarted late has to restore and say so
        since = max([c.started_at for c in self.children if _is_controller(c)], default=0.0)
        watcher.wait_settled(FUSE_TIMEOUT, done, since)
        # a joined explorer ends once the controller confirmed its stop: before the
        # controller is stopped, so it does not outlive the launcher waiting for it
        watcher.wait_gone([r for r in joined if watcher.stopped(r)], EXPLORER_STOP_TIMEOUT)
        self._stop_final(watcher)
        if self.progress is not None and self.t0 is not None:
            # the last status is the controller's final stats (the whole team, a robot that
            # joined and was stopped with it too), not the last one of the run loop
            self.progress(watcher.stats, time.monotonic() - self.t0,
                          (self._storage_lines(watcher) or [''])[0])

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
            self.send(c, signal.SIGINT)
        controllers = [c for c in stage1 if _is_controller(c)]  # or each decentralised robot's
        if watcher is not None and controllers:
            deadline = signalled + SIGINT_TIMEOUT
            while any(c.running for c in controllers) and watcher.final_time <= signalled \
                    and time.monotonic() < deadline:
                watcher.spin(0.02)
        final = FinalStep(self.on_final, self.metrics_dir, self.echo)
        self._final = final
        final.start()
        for c in recorder:
            self.send(c, signal.SIGINT)
        self.stop_group(stage1)
        self.stop_group(recorder)
        # the explorers end by themselves once they have said why (SIGINT after a timeout)
        explorers = [c for c in self.children if c.stage == 0]
        deadline = time.monotonic() + SIGINT_TIMEOUT
        while any(c.running for c in explorers) and time.monotonic() < deadline:
            time.sleep(0.02)
        self.stop_group(explorers)
        final.join()

    def _conclude(self, result):
        """Repair the bag if needed, count what it lacks, collect crashes and the final
        metrics; a file the run could not write is the run's error (its one last line)."""
        self._check_bag(result)
        crashed = self.crashed()
        result.crashed = crash_lines(crashed)
        if result.storage:
            result.status = result.status or 1
            result.message = result.storage[0] + (
                f' (and {len(result.storage) - 1} more files not written: see the logs)'
                if len(result.storage) > 1 else '')
        elif crashed and result.status == 0:
            result.status = 1
            result.message = 'crashed: ' + '; '.join(result.crashed)
        result.metrics = final_metrics(self.metrics_dir)
        if result.metrics is None:
            result.notes.append(f'{self.metrics_dir / "metrics.json"}: not written'
                                + (f': {result.storage[0]}' if result.storage else ''))
        elif self.record and not self.graph.decentralised:
            note = record_bag_gap(self.bag, self.run_dir, result)
            if note:
                result.notes.append(note)
                self.echo(note)

    def _check_bag(self, result):
        """After the run: a bag whose recorder did not close it is recovered and reported."""
        if not self.record:
            return
        rec = next(c for c in self.children if c.name == 'recorder')
        if (self.bag / 'metadata.yaml').exists() and not self.failed(rec) and not rec.failures:
            return
        result.notes.append(recover_bag(self.bag, rec.failures[0] if rec.failures
                                        else rec.returncode))
        self.echo(result.notes[-1])
