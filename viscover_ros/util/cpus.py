"""CPU affinity: the coverage controller on CPUs of its own (parameter ``cpu_affinity``).

A simulated team shares the machine with its controller. With 64 robots on 2 cores the
controller's main thread waited for a CPU for much of the time it was runnable (its
schedstat), and its requests queued behind that: the request's way to its callback was the
controller's queue (benchmarks/load.py; see docs/performance.md). A controller given a core of
its own, the rest of the graph kept off it (the launcher does so when ``cpu_affinity`` is set),
never waits for the simulated robots' CPU, as a controller on a base station does not wait for
the robots' computers. Linux only (sched_setaffinity); pure Python, no rclpy.
"""

import itertools
import os

from viscover_ros.util.errors import ConfigError
from viscover_ros.util.idlists import parse_ids


def parse_cpus(text, what='cpu_affinity'):
    """Return the CPU ids of ``text`` as ``taskset -c`` writes them ('1', '0,2-3'), a sorted
    tuple of ints; () for an empty text (no affinity asked for).

    Raise ConfigError naming ``what`` when the text is malformed or names a CPU this process
    may not run on (os.sched_getaffinity).
    """
    text = str(text).strip()
    cpus = set(parse_ids(text, f'parameter {what}: {{text!r}} is not a CPU list like 1 or '
                         '0,2-3', f'parameter {what}: {{part!r}} in {{text!r}} is not a CPU '
                         'range'))
    if not cpus:
        return ()
    usable = available()
    if not cpus <= usable:
        raise ConfigError(f'parameter {what}: CPU {min(cpus - usable)} of {text!r} is not '
                          f'one this machine lets viscover use ({format_cpus(usable)})')
    return tuple(sorted(cpus))


def available():
    """Return the set of CPU ids this process may run on."""
    return set(os.sched_getaffinity(0))


def format_cpus(cpus):
    """Return ``cpus`` (ids) as a list ``parse_cpus`` reads: '0,2-3'."""
    runs = [[c for _, c in run] for _, run in
            itertools.groupby(enumerate(sorted(set(cpus))), lambda ic: ic[1] - ic[0])]
    return ','.join(str(r[0]) if len(r) == 1 else f'{r[0]}-{r[-1]}' for r in runs)


def rest_of(cpus):
    """Return the CPUs left to the other processes when the controller has ``cpus``; raise
    ConfigError when none is left."""
    rest = available() - set(cpus)
    if not rest:
        raise ConfigError(f'parameter cpu_affinity: {format_cpus(cpus)} leaves no CPU for the '
                          f'rest of the graph (this machine lets viscover use '
                          f'{format_cpus(available())})')
    return tuple(sorted(rest))


def pin(pid, cpus):
    """Run every thread of process ``pid`` (0: this one) on ``cpus`` from now on; threads it
    starts later inherit the affinity of the thread that starts them."""
    pid = os.getpid() if pid == 0 else pid
    try:
        threads = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        threads = [pid]
    for tid in threads:
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:  # a thread that ended meanwhile
            pass
