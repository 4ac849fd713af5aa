"""Processes that die with viscover, however it dies: a lifeline pipe every descendant watches.

PR_SET_PDEATHSIG only reaches direct children (and fires when the parent *thread* ends). A
process pool's workers are children of the multiprocessing forkserver, not of viscover, and
they block on a queue whose write end they hold themselves: when viscover is SIGKILLed they,
the forkserver and its resource tracker would live on. So a viscover process that starts
children holds the write end of a pipe (its lifeline) for its whole life and never writes to
it; each child gets a read end and watches it from a daemon thread. End of file means that
no process holds the write end any more: the parent is gone (exit, crash or SIGKILL alike),
and the child exits within GRACE seconds, first asking itself to stop cleanly (SIGTERM) when it
has something to save. The forkserver and the resource tracker end once the workers have.

The read end reaches a child as an inherited descriptor (``popen_kwargs`` for subprocess, named
by the VISCOVER_LIFELINE_FD variable) or, for a process pool, as a pickled Connection in the
pool's initializer arguments (``pool_initargs``).
"""

import ctypes
import os
import signal
import threading
import time

ENV = 'VISCOVER_LIFELINE_FD'
PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h)
EXIT_ORPHANED = 70  # the exit status of a child whose parent died (EX_SOFTWARE)

_lifeline = None  # (read fd, write fd) of this process's lifeline, made on first use
_keep = []  # objects whose descriptors the watch threads read (kept from the collector)
_lock = threading.Lock()


def lifeline():
    """Return the read end of this process's lifeline pipe (made once; never written)."""
    global _lifeline
    with _lock:
        if _lifeline is None:
            _lifeline = os.pipe()  # not inheritable: only the children given it hold it
        return _lifeline[0]


def popen_kwargs(env=None):
    """Return subprocess.Popen keyword arguments that hand a child the lifeline.

    env: the child's environment (default: this process's); the lifeline's descriptor number
    is added to it as VISCOVER_LIFELINE_FD.
    """
    fd = lifeline()
    env = dict(os.environ if env is None else env)
    env[ENV] = str(fd)
    return {'env': env, 'pass_fds': (fd,)}


def pool_initargs():
    """Return the initializer arguments that hand a pool worker the lifeline (see worker_init).

    multiprocessing duplicates the descriptor of a pickled Connection into the worker when it
    starts it (spawn and forkserver alike).
    """
    from multiprocessing.connection import Connection

    conn = Connection(os.dup(lifeline()), writable=False)
    _keep.append(conn)
    return (conn,)


def watch(fd, grace=0.0, keep=None, stop=None):
    """In a child: exit once the lifeline read end ``fd`` reaches end of file.

    grace: seconds to wait after asking this process to stop (so that a node can close its
    files) before exiting anyway; 0 exits at once. stop: called (from the watching thread) to
    ask for that stop; without it the process sends itself SIGTERM. A process that already
    got a SIGTERM of its own (PR_SET_PDEATHSIG fires at the same moment) must not get a
    second one, which would cut its orderly stop short. keep: an object owning ``fd`` to keep
    alive.
    """
    if keep is not None:
        _keep.append(keep)
    thread = threading.Thread(target=_watch, args=(fd, grace, stop), name='viscover-lifeline',
                              daemon=True)
    thread.start()
    return thread


def _watch(fd, grace, stop=None):
    while True:
        try:
            data = os.read(fd, 1)
        except InterruptedError:
            continue
        except OSError:
            return  # not a lifeline after all (closed, or not a pipe): nothing to watch
        if not data:
            break
    if grace > 0:
        if stop is not None:
            stop()
        else:
            os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(grace)
    os._exit(EXIT_ORPHANED)


def watch_from_env(grace=0.0, stop=None):
    """In a child started with ``popen_kwargs``: watch the lifeline it was given (if any);
    see ``watch`` for grace and stop."""
    text = os.environ.pop(ENV, None)  # not for this process's own children
    if not text:
        return None
    try:
        fd = int(text)
        os.fstat(fd)
    except (ValueError, OSError):
        return None
    return watch(fd, grace, stop=stop)


def worker_init(conn, then=None):
    """A process pool initializer: watch the lifeline in ``conn``, then call ``then()``."""
    watch(conn.fileno(), keep=conn)
    if then is not None:
        then()


def die_with_parent():
    """Ask the kernel to SIGTERM this (child) process when its parent dies (no orphans)."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
