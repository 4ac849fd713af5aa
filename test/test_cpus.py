"""The coverage controller on CPUs of its own (parameter cpu_affinity, `viscover launch
--controller-cpus`): the CPU lists, the pinning of every thread of a process, and a launch whose
controller runs on its CPUs while every other process of the graph runs on the others."""

import os
import signal
import subprocess
import sys
import textwrap

import psutil
import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros, wait_for
from viscover_ros.util.cpus import available, format_cpus, parse_cpus, pin, rest_of
from viscover_ros.util.errors import ConfigError

TWO_CPUS = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2,
                              reason='needs two CPUs this process may use')


@pytest.mark.parametrize('text, cpus', [('', ()), (' ', ()), ('0', (0,)), ('0,0', (0,)),
                                        ('0-0', (0,))])
def test_a_cpu_list_reads_as_taskset_writes_it(text, cpus):
    assert parse_cpus(text) == cpus


@TWO_CPUS
def test_ranges_and_lists_read_and_write_back():
    a, b = sorted(available())[:2]
    assert parse_cpus(f'{b},{a}') == (a, b)
    assert parse_cpus(f'{a}-{b}') == tuple(range(a, b + 1))
    assert parse_cpus(format_cpus({a, b})) == (a, b)
    assert format_cpus({0, 2, 3, 4, 7}) == '0,2-4,7'


@pytest.mark.parametrize('text', ['x', '1-', '-1', '2-1', '1,,2', '0.5', '1 2'])
def test_a_malformed_list_is_one_line_naming_the_parameter(text):
    with pytest.raises(ConfigError, match=r'^parameter cpu_affinity: ') as err:
        parse_cpus(text)
    assert '\n' not in str(err.value)


def test_a_cpu_this_machine_does_not_give_is_refused():
    missing = max(available()) + 1
    with pytest.raises(ConfigError, match=f'CPU {missing} of .* is not one this machine'):
        parse_cpus(f'0,{missing}')


def test_the_controller_cannot_take_every_cpu():
    with pytest.raises(ConfigError, match='leaves no CPU for the rest of the graph'):
        rest_of(tuple(available()))


@TWO_CPUS
def test_the_rest_is_every_other_cpu():
    first = min(available())
    assert rest_of((first,)) == tuple(sorted(available() - {first}))


def test_the_parameter_takes_an_integer_as_its_text():
    """`-p cpu_affinity:=1` reaches the node as the integer 1: it is the list '1'."""
    from viscover_ros.core import params as P

    assert P.BY_NAME['cpu_affinity'].check(1) == '1'
    assert P.parse_override('cpu_affinity=0,1') == ('cpu_affinity', '0,1')
    with pytest.raises(ConfigError):
        P.BY_NAME['cpu_affinity'].check(True)


# a process of 4 threads that lives until its stdin closes
THREADS = textwrap.dedent("""
    import sys, threading
    stop = threading.Event()
    for _ in range(3):
        threading.Thread(target=stop.wait, daemon=True).start()
    print('up', flush=True)
    sys.stdin.read()
    stop.set()
""")


def affinities(pid):
    """Return {thread id: its CPU set} of process ``pid``."""
    return {int(t): set(os.sched_getaffinity(int(t))) for t in os.listdir(f'/proc/{pid}/task')}


@TWO_CPUS
def test_pin_moves_every_thread_of_a_process():
    target = {min(available())}
    proc = subprocess.Popen([sys.executable, '-c', THREADS], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'up'
        before = affinities(proc.pid)
        assert len(before) >= 4 and all(c == available() for c in before.values())
        pin(proc.pid, target)
        after = affinities(proc.pid)
        assert set(after) == set(before) and all(c == target for c in after.values()), after
    finally:
        proc.stdin.close()
        proc.wait(30)


@pytest.mark.ros
@pytest.mark.slow
@requires_ros
@TWO_CPUS
def test_a_launch_keeps_the_graph_off_the_controllers_cpus(tmp_path):
    """While a launch with --controller-cpus runs, every thread of its controller is on those
    CPUs and every thread of its other processes (camera, simulator, explorer) on the others;
    the run's params.yaml records the parameter."""
    mine = {max(available())}
    rest = available() - mine
    run = tmp_path / 'run'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene', str(PIAZZA),
         '--robots', '1', '--seed', '0', '--domain-id', str(domain_id()), '--rate', '25',
         '--out', str(run), '--set', 'max_travel=1000.0', '--controller-cpus',
         format_cpus(mine)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    try:
        def graph():
            found = {}
            for p in psutil.process_iter(['cmdline']):
                line = ' '.join(p.info['cmdline'] or [])
                if str(run) in line and '-m viscover_ros.ros.nodes.' in line:
                    found[line.split('-m viscover_ros.ros.nodes.')[1].split()[0]] = p.pid
            return found

        assert wait_for(lambda: (run / 'observations.csv').exists()
                        and len((run / 'observations.csv').read_text().splitlines()) > 2, 120), \
            'the robot did not observe'
        found = graph()
        assert {'coverage_controller', 'camera_sim', 'diffdrive_sim', 'explorer'} <= set(found), \
            found
        for node, pid in found.items():
            want = mine if node == 'coverage_controller' else rest
            threads = affinities(pid)
            assert len(threads) > 3, (node, threads)  # DDS's threads are there
            assert all(c == want for c in threads.values()), (node, threads)
        assert all(c == rest for c in affinities(proc.pid).values()), 'the launcher itself'
        assert f"cpu_affinity: '{format_cpus(mine)}'" in (run / 'params.yaml').read_text()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
    assert proc.returncode == 130, out[-3000:]
    assert f'runs on CPUs {format_cpus(mine)}' in (run / 'logs' / 'coverage_controller.log')\
        .read_text()
    leftovers = [p for p in psutil.process_iter(['cmdline'])
                 if str(run) in ' '.join(p.info['cmdline'] or [])]
    assert not leftovers, [p.info['cmdline'] for p in leftovers]


def test_a_launch_refuses_a_bad_list_before_it_starts_anything(tmp_path):
    run = tmp_path / 'run'
    done = subprocess.run([sys.executable, '-m', 'viscover_ros.cli', 'launch', '--scene',
                           str(PIAZZA), '--robots', '1', '--out', str(run),
                           '--controller-cpus', '2-1'], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'cpu_affinity' in lines[0] and "'2-1'" in lines[0], lines
    assert not run.exists(), 'nothing written'
