"""No orphan ever: a SIGKILLed viscover leaves no process behind within a few seconds.

Each test records the whole process tree of the command by PID (and start time, against PID
reuse) while it works, SIGKILLs the command itself, then waits for every recorded process to be
gone. The process pool's workers are children of the multiprocessing forkserver, not of
viscover: a die-with-parent setting on direct children would not reach them (procs.py).
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap

import pytest
import yaml

from helpers import REPO, wait_for

PIAZZA = REPO / 'maps' / 'piazza'
GONE_WITHIN = 10.0  # [s] (the nodes get procs' 5 s grace to close their files)


def _stat(pid):
    """Return (parent pid, start time, state) of a process, or None once it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text.rsplit(')', 1)[1].split()
    return int(fields[1]), int(fields[19]), fields[0]


def tree(root):
    """Return {pid: start time} of ``root`` and every descendant now."""
    parents = {}
    for name in os.listdir('/proc'):
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                parents.setdefault(st[0], []).append((int(name), st[1]))
    out, todo = {}, [root]
    start = _stat(root)
    if start is not None:
        out[root] = start[1]
    while todo:
        for pid, started in parents.get(todo.pop(), []):
            out[pid] = started
            todo.append(pid)
    return out


def alive(recorded):
    """Return the recorded processes still running (not gone, not a zombie, not reused)."""
    out = []
    for pid, started in recorded.items():
        st = _stat(pid)
        if st is not None and st[1] == started and st[2] != 'Z':
            out.append(pid)
    return out


def _cmdline(pid):
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def kill_and_check(proc, ready, timeout=120.0):
    """Wait until ready(tree) holds, record the tree, SIGKILL ``proc``; assert all gone."""
    recorded = {}
    try:
        def up():
            recorded.update(tree(proc.pid))
            return proc.poll() is None and ready(recorded)
        assert wait_for(up, timeout, 0.05), (
            f'never ready; tree {[_cmdline(p)[:80] for p in recorded]}; '
            f'{proc.stderr.read().decode()[-1000:] if proc.poll() is not None else ""}')
        recorded = tree(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
        gone = wait_for(lambda: not alive(recorded), GONE_WITHIN, 0.1)
        assert gone, f'left behind: {[(p, _cmdline(p)[:100]) for p in alive(recorded)]}'
        return recorded
    finally:
        for pid in alive(recorded):  # never leave one to the next test
            os.kill(pid, signal.SIGKILL)


def _popen(argv, tmp_path, **kwargs):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=str(REPO), **kwargs.pop('env', {}))
    return subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, **kwargs)


def test_the_lifeline_ends_a_grandchild_that_ignores_its_parents_death(tmp_path):
    """The mechanism alone: a child that would block for ever exits once its parent is gone,
    although it is not told (no signal reaches it: it is its own session's leader)."""
    parent = textwrap.dedent(f"""
        import signal, subprocess, sys
        from viscover_ros.util import procs
        child = subprocess.Popen([sys.executable, '-c', {CHILD!r}], start_new_session=True,
                                 **procs.popen_kwargs())
        signal.pause()
    """)
    proc = _popen([sys.executable, '-c', parent], tmp_path)
    recorded = kill_and_check(proc, lambda t: len(t) == 2)  # the parent and its child
    assert len(recorded) == 2


CHILD = ('import signal; from viscover_ros.util import procs; procs.watch_from_env(); '
         'signal.signal(signal.SIGTERM, signal.SIG_IGN); signal.pause()')


def test_a_killed_sweep_leaves_no_worker_forkserver_or_tracker(tmp_path):
    exp = tmp_path / 'sweep.yaml'
    exp.write_text(yaml.safe_dump({
        'scenes': [{'name': 'piazza', 'bundle': str(PIAZZA)}], 'robots': [1, 2],
        'seeds': 500, 'strategies': ['coordinated', 'random']}))
    proc = _popen([sys.executable, '-m', 'viscover_ros.cli', 'experiment', str(exp), '--out',
                   str(tmp_path / 'results'), '--workers', '2', '--no-progress'], tmp_path)

    def workers_up(t):  # the forkserver has forked the workers, and they hold episodes
        servers = [p for p in t if 'forkserver' in _cmdline(p)]
        return len(servers) >= 3 and any('resource_tracker' in _cmdline(p) for p in t)

    recorded = kill_and_check(proc, workers_up)
    assert len(recorded) >= 5  # viscover, the tracker, the forkserver and 2 workers


def test_a_killed_benchmark_leaves_no_probe(tmp_path):
    proc = _popen([sys.executable, '-m', 'viscover_ros.cli', 'bench', '--quick', '--scene',
                   str(PIAZZA)], tmp_path)
    kill_and_check(proc, lambda t: any('bench.probe' in _cmdline(p) for p in t), timeout=300)
    scratch = [p for p in Path(os.environ.get('TMPDIR', '/tmp')).iterdir()
               if p.name.startswith(f'.viscover-bench.{proc.pid}-')]
    # the killed benchmark's scratch folder is the next one's to remove (core.atomic)
    from viscover_ros.util import atomic
    with atomic.scratch_folder('viscover-bench'):
        assert not [p for p in scratch if p.exists()]


@pytest.mark.ros
@pytest.mark.slow
def test_a_killed_launch_leaves_no_node(tmp_path):
    from ros_helpers import domain_id, requires_ros  # noqa: F401

    proc = _popen([sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
                   '--robots', '2', '--domain-id', str(domain_id()), '--record',
                   str(tmp_path / 'run'), '--set', 'max_travel=60', '--rate', '5'], tmp_path,
                  env={'AMENT_PREFIX_PATH': sys.prefix})
    recorded = kill_and_check(
        proc, lambda t: sum('nodes.explorer' in _cmdline(p) for p in t) == 2, timeout=180)
    assert len(recorded) >= 8  # launcher, recorder, controller, camera, 2 x (sim, explorer)
    # the recorder closed its bag on the way out (SIGTERM from the lifeline or PDEATHSIG)
    assert (tmp_path / 'run' / 'bag' / 'metadata.yaml').exists()


NODE = textwrap.dedent("""
    import os, sys
    from pathlib import Path
    from rclpy.node import Node
    from viscover_ros.ros import spin

    out = Path(sys.argv[1])

    class Closer(Node):
        def __init__(self):
            super().__init__('closer')
            (out / 'ready').touch()

        def close(self):  # a long close (a big bag's, the final metrics'): until told
            os.mkfifo(out / 'go')
            (out / 'closing').touch()
            with open(out / 'go', 'rb'):  # blocks until the test opens it (or the grace ends)
                pass
            (out / 'closed').touch()

    raise SystemExit(spin.spin_nodes([Closer]))
""")


@pytest.mark.ros
def test_an_orphaned_node_closes_its_files_whatever_signals_come(tmp_path):
    """A node whose launcher is SIGKILLed gets PR_SET_PDEATHSIG's SIGTERM and its lifeline's
    end at the same moment: one stop, not two (a second cut the recorder's close short, and
    the bag had no metadata.yaml); a signal during the close does not cut it short either."""
    from ros_helpers import domain_id

    parent = textwrap.dedent(f"""
        import signal, subprocess, sys
        from viscover_ros.launch import description
        from viscover_ros.util import procs
        env = description.ros_env({domain_id()})
        child = subprocess.Popen([sys.executable, '-c', {NODE!r}, {str(tmp_path)!r}],
                                 preexec_fn=procs.die_with_parent,
                                 **procs.popen_kwargs(env))
        signal.pause()
    """)
    proc = _popen([sys.executable, '-c', parent], tmp_path)
    recorded = {}
    try:
        assert wait_for(lambda: (tmp_path / 'ready').exists() or proc.poll() is not None, 60)
        assert proc.poll() is None, proc.stderr.read().decode()[-1000:]
        recorded = tree(proc.pid)
        child = next(p for p in recorded if p != proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
        assert wait_for(lambda: (tmp_path / 'closing').exists(), 30), 'the node never closed'
        os.kill(child, signal.SIGTERM)  # someone's kill while it closes

        def release():  # then the close may end: open the fifo it waits on
            try:
                os.close(os.open(tmp_path / 'go', os.O_WRONLY | os.O_NONBLOCK))
            except OSError:  # no reader yet (ENXIO)
                return False
            return True

        assert wait_for(release, 30), 'the node was not waiting in its close'
        assert wait_for(lambda: not alive(recorded), GONE_WITHIN, 0.1)
        assert (tmp_path / 'closed').exists(), 'the close was cut short'
    finally:
        for pid in alive(recorded):
            os.kill(pid, signal.SIGKILL)


HUNG = textwrap.dedent('''
    import sys, threading
    from pathlib import Path
    from rclpy.task import Future
    from viscover_ros.ros import graph, spin

    out = Path(sys.argv[1])

    class Hangs(graph.ViscoverNode):
        """Done at once; its files close, then its ROS teardown never ends."""
        def __init__(self):
            super().__init__('hangs')
            self.done = Future()
            self.done.set_result(True)
        def close(self):
            (out / 'closed').touch()
        def teardown(self):  # its action servers and clients
            hang('teardown')
        def destroy_node(self):
            hang('destroy_node')

    def hang(where):
        if where == sys.argv[2]:
            (out / 'teardown').touch()
            threading.Event().wait()  # never set: a teardown that never ends

    sys.exit(spin.spin_nodes([Hangs]))
''')


@pytest.mark.parametrize('where', ['teardown', 'destroy_node'])
def test_a_node_whose_ros_teardown_hangs_exits_once_its_files_are_closed(tmp_path, where):
    """A teardown that never ends (rclpy or DDS; seen once in CI: a simulator that ignored
    SIGINT and SIGTERM until it was killed, and the finished run was reported as crashed)
    ends with the node's own status once its files are closed, its stacks in its log."""
    from ros_helpers import domain_id
    from viscover_ros.ros.spin import TEARDOWN_TIMEOUT

    proc = _popen([sys.executable, '-c', HUNG, str(tmp_path), where], tmp_path,
                  env={'ROS_DOMAIN_ID': str(domain_id())})
    try:
        status = proc.wait(TEARDOWN_TIMEOUT + 60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read().decode()
    assert (tmp_path / 'closed').exists() and (tmp_path / 'teardown').exists()
    assert status == 0, err[-2000:]
    assert 'the ROS teardown did not end within' in err
    assert f'in {where}' in err, 'the stacks say where it hung'
