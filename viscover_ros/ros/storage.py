"""Saying that a file could not be written: a full, read-only or vanished run folder.

A node whose write fails goes on with what it holds in memory (the controller keeps its map and
keeps answering), logs the failure and publishes one line, ``<path>: <strerror> (<node>:
<what>)``, on STORAGE_ERRORS (viscover_interfaces/StorageError, reliable, transient local,
depth 10: a launcher that matches late still hears it), signed (ros/signing.py) by the robot's
key (an explorer) or the team's (the controller, the recorder: signer id util.keys.TEAM), so
that the launcher takes no outsider's line for a full disk. The launcher follows the topic: it
ends the run in order and names the path in its last line (launch/launcher.py). A line is
published once per path and error; the log repeats it at most every REPEAT_PERIOD.
"""

import threading

# absolute: the launcher follows one topic for every node, namespaced (explorers) or not
STORAGE_ERRORS = '/storage_errors'
REPEAT_PERIOD = 10.0  # [s] between two log lines of the same failure
EXIT_STORAGE = 74  # a node that stopped because it could not write (sysexits' EX_IOERR)


def storage_line(exc, path, who, what):
    """Return the one line of an OSError ``exc`` met while writing ``path`` (the file the
    error names wins): ``<path>: <strerror> (<who>: <what>)``."""
    where = exc.filename if getattr(exc, 'filename', None) is not None else path
    why = getattr(exc, 'strerror', None) or str(exc) or type(exc).__name__
    return f'{where}: {why} ({who}: {what})'


def storage_path(line):
    """Return the path a storage line names (what comes before its first ': ')."""
    return line.split(': ', 1)[0]


class StorageReport:
    """A node's failed writes: logged, kept (``lines()``) and published on STORAGE_ERRORS.

    signing: the node's ros/signing.TeamSigning (None: unsigned); signer: the robot whose key
    signs (util.keys.TEAM: the team key).
    """

    def __init__(self, node, signing=None, signer=-1):
        # imported here: the launcher imports this module's names without ROS (--print-ros2-run)
        from viscover_interfaces.msg import StorageError
        from viscover_ros.ros.qos import STATUS

        self.node = node
        self.message = StorageError
        self.signing = signing
        self.signer = int(signer)
        self.pub = node.create_publisher(StorageError, STORAGE_ERRORS, STATUS)
        self.errors = {}  # path -> its latest failure's line
        self.lock = threading.Lock()  # writes fail in the node's threads and its writer's

    def failed(self, exc, path, what):
        """Report that writing ``path`` failed with the OSError ``exc`` (``what``: what it
        means for the run, e.g. 'checkpoint not written; the map is kept in memory'); return
        the line."""
        line = storage_line(exc, path, self.node.get_name(), what)
        key = storage_path(line)
        with self.lock:
            new = self.errors.get(key) != line
            self.errors[key] = line
        self.node.get_logger().error(line, throttle_duration_sec=REPEAT_PERIOD)
        if new:
            msg = self.message(robot_id=self.signer, line=line)
            if self.signing is not None:
                self.signing.sign(msg, self.signer)
            self.pub.publish(msg)
        return line

    def lines(self):
        """Return the failures so far, one line per path (sorted)."""
        with self.lock:
            return sorted(self.errors.values())

    def flush(self, timeout=1.0):
        """Wait up to ``timeout`` [s] until the subscribers have every line (a node about to
        exit on its failure)."""
        from rclpy.duration import Duration

        self.pub.wait_for_all_acked(Duration(seconds=timeout))
