"""The Fast DDS shared-memory segments a launch's nodes leave in /dev/shm when one is killed.

Fast DDS (the RMW of the wheels) gives every participant a shared-memory transport, even with
discovery on localhost: a segment ``/dev/shm/fastdds_<16 hex>`` with its lock file
``fastdds_<16 hex>_el``, and a port segment per locator, ``fastdds_port<N>`` with
``fastdds_port<N>_el`` and the semaphore ``sem.fastdds_port<N>_mutex`` (Fast DDS 2 names them
``fastrtps_...``). N is the participant's UDP port, 7400 + 250 * ROS_DOMAIN_ID + an offset
below 250. A node that exits removes its own; one that is SIGKILLed leaves them.

What belongs to a launch: the segments its node processes had mapped or open when the tracker
looked (``sample``, at most every SAMPLE_PERIOD while the graph runs), and the port segments of
its domain's range; of those, only what appeared after the launch began (``ShmTracker()``).
``clean`` removes, once the graph has ended, those of them that this user owns and that no
live process has mapped or open (every readable /proc/PID/maps and /proc/PID/fd is read): a
segment of another run, or of any process still running, is never touched.
"""

import os
from pathlib import Path
import re
import time

SHM = Path('/dev/shm')
SAMPLE_PERIOD = 0.5  # [s] between two looks at the node processes' mappings
_NAME = re.compile(r'^(?:sem\.)?(?P<base>(?:fastdds|fastrtps)_[0-9A-Za-z]+?)(?:_el|_mutex)?$')
DOMAIN_PORTS = 250  # Fast DDS's port range of one domain (PB = 7400, DG = 250)


def segment(name):
    """Return the segment an entry of /dev/shm belongs to (``fastdds_port7411`` for
    ``sem.fastdds_port7411_mutex``), or None when it is not Fast DDS's."""
    m = _NAME.match(name)
    return m['base'] if m else None


def _entries(shm):
    try:
        return os.listdir(shm)
    except OSError:
        return []


def _held(pid, shm):
    """Return the segments process ``pid`` has mapped or open (empty when unreadable)."""
    found = set()
    prefix = f'{shm}/'
    try:
        with open(f'/proc/{pid}/maps') as f:
            for line in f:
                path = line.rstrip('\n').split(' ')[-1]
                if path.startswith(prefix):
                    found.add(segment(path[len(prefix):]))
    except OSError:
        pass
    try:
        fds = os.listdir(f'/proc/{pid}/fd')
    except OSError:
        fds = []
    for fd in fds:
        try:
            path = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if path.startswith(prefix):
            found.add(segment(path[len(prefix):]))
    found.discard(None)
    return found


def in_use(shm=SHM):
    """Return every segment some live process has mapped or open."""
    used = set()
    for pid in os.listdir('/proc'):
        if pid.isdigit():
            used |= _held(pid, shm)
    return used


class ShmTracker:
    """The segments of one launch in ``domain_id`` (see the module docstring)."""

    def __init__(self, domain_id, shm=SHM):
        self.shm = Path(shm)
        self.before = {segment(n) for n in _entries(self.shm)} - {None}
        first = 7400 + DOMAIN_PORTS * int(domain_id)
        self.ports = {f'{kind}_port{p}' for kind in ('fastdds', 'fastrtps')
                      for p in range(first, first + DOMAIN_PORTS)}
        self.seen = set()
        self._last = None

    def sample(self, pids, force=False):
        """Note the segments the processes ``pids`` hold (at most every SAMPLE_PERIOD unless
        ``force``)."""
        now = time.monotonic()
        if not force and self._last is not None and now - self._last < SAMPLE_PERIOD:
            return
        self._last = now
        for pid in pids:
            self.seen |= _held(pid, self.shm)

    def leftovers(self):
        """Return the segments of this launch that are left and that nothing holds (sorted)."""
        present = {}
        for name in _entries(self.shm):
            base = segment(name)
            if base is not None:
                present.setdefault(base, []).append(name)
        ours = {b for b in present if (b in self.seen or b in self.ports)
                and b not in self.before}
        uid = os.getuid()
        mine = set()
        for base in ours:
            try:
                if all(os.lstat(self.shm / n).st_uid == uid for n in present[base]):
                    mine.add(base)
            except OSError:
                continue
        return sorted(mine - in_use(self.shm)), present

    def clean(self):
        """Remove this launch's leftover segments (every file of each); return their names."""
        bases, present = self.leftovers()
        for base in bases:
            for name in present[base]:
                try:
                    os.unlink(self.shm / name)
                except FileNotFoundError:
                    pass
        return bases
