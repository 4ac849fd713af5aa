"""Ctrl-C as KeyboardInterrupt, but never in the middle of rclpy's C++ code.

Python runs a signal handler between two bytecodes of whatever Python code runs, including
the Python code that rclpy's C++ calls back into while it converts a message (the ``__init__``
of every nested message). A KeyboardInterrupt raised there does not come out of rclpy as
KeyboardInterrupt: pybind11 turns it into ``RuntimeError: Unable to convert call argument '0'
to Python object``. Seen in CI: a launcher Ctrl-C'd while it took a ``/coverage/stats``
message crashed with a traceback and exit 1 instead of its orderly stop and exit 130.

Code that calls rclpy does so inside ``GATE.deferred()``; a signal handled by
``GATE.interrupt()`` (the launcher's SIGINT handler, a node's second stop signal) raises
KeyboardInterrupt at once outside such a block, and when the outermost block ends inside one.
Pure Python, no rclpy: usable (and tested) anywhere.
"""

import contextlib
import threading


class Gate:
    """Where a KeyboardInterrupt may be raised: anywhere but inside ``deferred()`` blocks."""

    def __init__(self):
        self._depth = 0  # deferred() blocks entered by the main thread and not yet left
        self.pending = False  # an interrupt arrived inside one: raised when the last one ends

    @contextlib.contextmanager
    def deferred(self):
        """Hold interrupts of the main thread (signal handlers run there only) until the
        outermost deferred block ends; in other threads this does nothing."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if self._depth == 0 and self.pending:
                self.pending = False
                raise KeyboardInterrupt

    def interrupt(self):
        """Raise KeyboardInterrupt now, or when the outermost deferred block ends."""
        if self._depth:
            self.pending = True
        else:
            raise KeyboardInterrupt

    def handler(self, signum, frame):
        """A ``signal.signal`` handler: ``interrupt()``."""
        self.interrupt()


GATE = Gate()
