"""The node processes of a run, supervised: started, watched, restarted, stopped in stages.

Each child runs in its own session with its log file, and dies with the supervisor (its
lifeline pipe, util/procs.py, and PR_SET_PDEATHSIG), so none is left orphaned even if the
launcher itself is killed. A child that dies is restarted when it respawns (the controller,
which resumes from its checkpoint, up to MAX_RESPAWNS times, after which its next death aborts
the run); a lost robot, recorder or bridge lets the run go on; any other loss aborts it.
Stopping is SIGINT, then SIGTERM, then SIGKILL after timeouts, with the threads' stacks asked
for (SIGUSR1) before a hung child is killed.
"""

from dataclasses import dataclass, field, fields
import os
import signal
import subprocess
import time

from viscover_ros.launch.description import NodeProcess
from viscover_ros.ros.storage import EXIT_STORAGE
from viscover_ros.util import procs

SIGINT_TIMEOUT = 10.0  # [s] before SIGTERM
SIGTERM_TIMEOUT = 5.0  # [s] before SIGKILL
STACKS_TIMEOUT = 1.0  # [s] for a hung node to write its stacks (SIGUSR1) before SIGKILL
MAX_RESPAWNS = 3  # restarts of a respawning node (the controller) before the run is aborted
CONTROLLER = 'coverage_controller'  # the child that gets CPUs of its own (cpu_affinity)


@dataclass
class Child(NodeProcess):
    """One node process (description.NodeProcess) and what became of it."""

    proc: subprocess.Popen | None = None
    started_at: float = 0.0  # [s, steady clock] of its last (re)start
    stopped_by_us: bool = False
    interrupted: bool = False  # SIGINT sent (an orderly stop under way)
    killed: bool = False
    restarts: int = 0
    failures: list = field(default_factory=list)
    given_up: bool = False  # it died for good: the run was stopped for it

    @classmethod
    def of(cls, process):
        """Return a Child (not started) of a NodeProcess."""
        return cls(**{f.name: getattr(process, f.name) for f in fields(NodeProcess)})

    @property
    def returncode(self):
        return None if self.proc is None else self.proc.poll()

    @property
    def running(self):
        return self.proc is not None and self.proc.poll() is None


class Supervisor:
    """The children of a run. env: their environment; echo: where to say what happens;
    controller_cpus, other_cpus: the CPU sets of the controller and of the others (None: no
    pinning)."""

    def __init__(self, env, echo=print, controller_cpus=None, other_cpus=None):
        self.env = env
        self.echo = echo
        self.controller_cpus = controller_cpus
        self.other_cpus = other_cpus
        self.children = []

    # ---------------------------------------------------------------- starting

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
            cpus = self.controller_cpus if c.name == CONTROLLER else self.other_cpus

        def preexec():
            procs.die_with_parent()
            if cpus:
                os.sched_setaffinity(0, cpus)
        c.proc = subprocess.Popen(c.argv, stdout=log, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, start_new_session=True,
                                  preexec_fn=preexec, **procs.popen_kwargs(self.env))
        log.close()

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

    def watch(self, notes):
        """Handle children that died during the run (restarts go into the list ``notes``);
        return False to abort the run."""
        for c in self.children:
            if c.finishes or c.proc is None or c.running or c.stopped_by_us:
                continue
            if c.respawn and c.restarts < MAX_RESPAWNS:
                c.failures.append(c.returncode)
                c.restarts += 1
                self.echo(f'{c.name} died (exit {c.returncode}); restarting it '
                          f'({c.restarts} of {MAX_RESPAWNS})')
                notes.append(f'{c.name} died (exit {c.returncode}) and was restarted')
                self._spawn(c)
            elif c.name in ('recorder', 'foxglove_bridge') or c.robots:
                if not c.failures:  # a lost robot or recorder: the run goes on without it
                    c.failures.append(c.returncode)
                    self.echo(f'{c.name} died (exit {c.returncode})' + (
                        '' if c.name != 'recorder' else
                        ': it could not write; its bag is closed at its last complete chunk'
                        if c.returncode == EXIT_STORAGE else ': the bag is truncated'))
            elif not c.given_up:
                # a child that does not respawn, or died once more after its last restart
                # (the run would otherwise go on without a controller until --duration)
                c.given_up = True
                c.failures.append(c.returncode)
                self.echo(f'{c.name} died (exit {c.returncode})'
                          + (f' after {c.restarts} restarts' if c.restarts else '')
                          + ': stopping the run')
                return False
        for c in self.children:
            if c.finishes and c.proc is not None and not c.running and self.failed(c) \
                    and not c.failures:
                c.failures.append(c.returncode)
                self.echo(f'{c.name} died (exit {c.returncode}); the other robots go on')
        return True

    # -------------------------------------------------------------- stopping

    def send(self, child, sig):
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

    def stop_group(self, children):
        """Stop children together: SIGINT, then SIGTERM, then SIGKILL after timeouts."""
        live = [c for c in children if c.proc is not None and c.proc.poll() is None]
        for c in live:
            c.stopped_by_us = True
        for sig, timeout in ((signal.SIGINT, SIGINT_TIMEOUT), (signal.SIGTERM, SIGTERM_TIMEOUT)):
            for c in live:
                self.send(c, sig)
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

    def stop_stage(self, stage):
        """Stop the children of one stage (see stop_group)."""
        self.stop_group([c for c in self.children if c.stage == stage])

    def stop_all(self):
        """Stop every child still running, stage by stage: explorers, simulators and camera,
        the controller (its final metrics and stats), the recorder last (so it has them)."""
        for stage in sorted({c.stage for c in self.children}):
            self.stop_stage(stage)
