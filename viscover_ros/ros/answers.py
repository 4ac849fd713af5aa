"""Answers of deferred services that DDS could not deliver yet, sent again, and a waiter on a
condition with a timeout.
"""

import threading
import warnings


class Answers:
    """Sends a deferred service's answers, again when DDS could not deliver one yet.

    The answer to the first call of a client that has just discovered the service can find the
    service's answer writer not yet matched to the client's answer reader: rmw_fastrtps waits
    100 ms for the match, then drops the answer with a RuntimeWarning ("failed to send response
    (timeout)"). A controller that answers within milliseconds of its start met that in a full
    test suite (test_ros_controller: "no answer" after 20 s), and a client that does not retry
    would wait for ever. Such an answer is sent again every ``period`` seconds, at most
    ``attempts`` times (each attempt may block the caller up to rmw's 100 ms).
    """

    def __init__(self, node, period=0.25, attempts=8):
        self.node = node
        self.period = period
        self.attempts = attempts
        self.lock = threading.Lock()
        self.queue = []  # [service, response, header, attempts left]
        self.timer = None
        self.resent = 0  # answers that needed more than one send (tests read it)

    def send(self, service, response, header):
        """Send ``response`` to the call ``header`` of ``service``; True if it went out now."""
        if self._send_once(service, response, header):
            return True
        with self.lock:
            self.queue.append([service, response, header, self.attempts])
            if self.timer is None:
                self.timer = self.node.create_timer(self.period, self._retry)
        return False

    @staticmethod
    def _send_once(service, response, header):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            service.send_response(response, header)
        return not any('failed to send response' in str(w.message) for w in caught)

    def _retry(self):
        with self.lock:
            queue, self.queue = self.queue, []
        keep = []
        for item in queue:
            service, response, header, left = item
            try:
                sent = self._send_once(service, response, header)
            except Exception as exc:
                self.node.get_logger().warning(f'answer not sent again: {exc!r}')
                continue
            if sent:
                self.resent += 1
            elif left > 1:
                keep.append([service, response, header, left - 1])
            else:
                self.node.get_logger().warning(
                    f'{service.srv_name}: an answer could not be delivered ({self.attempts} '
                    f'attempts): the client is gone or never matched')
        with self.lock:
            self.queue = keep + self.queue
            if not self.queue and self.timer is not None:
                self.timer.cancel()
                self.node.destroy_timer(self.timer)
                self.timer = None


class Waiter:
    """A condition to wait on with a timeout (steady clock), set from callbacks."""

    def __init__(self):
        self._cond = threading.Condition()

    def notify(self):
        """Wake every waiter to re-check its condition."""
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, predicate, timeout):
        """Return True once predicate() holds, False after ``timeout`` seconds."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout)
