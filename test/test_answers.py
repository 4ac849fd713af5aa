"""answers.Answers: a deferred service's answer that DDS could not deliver yet (rmw_fastrtps's
"failed to send response (timeout)" warning, the client's answer reader not matched within
100 ms) is sent again until it goes out, at most ``attempts`` times."""

import os
import warnings

import pytest

from ros_helpers import domain_id, requires_ros, spin_until

pytestmark = requires_ros


class FlakyService:
    """Stands in for an rclpy Service whose first ``drops`` sends DDS cannot deliver."""

    srv_name = '/test/flaky'

    def __init__(self, drops):
        self.drops = drops
        self.sent = []

    def send_response(self, response, header):
        if self.drops > 0:
            self.drops -= 1
            warnings.warn('failed to send response (timeout): client will not receive '
                          'response, at rmw_response.cpp:164', RuntimeWarning, stacklevel=2)
            return
        self.sent.append((response, header))


@pytest.fixture
def node():
    import rclpy
    from rclpy.context import Context

    from viscover_ros.ros.executor import LeanExecutor
    from viscover_ros.ros.graph import ViscoverNode

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    n = ViscoverNode('answers', context=ctx)
    ex = LeanExecutor(context=ctx)
    ex.add_node(n)
    try:
        yield n, ex
    finally:
        ex.shutdown()
        n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_an_answer_dds_drops_is_sent_again_until_it_goes_out(node):
    from viscover_ros.ros.answers import Answers

    n, ex = node
    answers = Answers(n, period=0.01, attempts=8)
    ok = FlakyService(0)
    assert answers.send(ok, 'a', 1) and ok.sent == [('a', 1)]  # delivered: nothing queued
    assert answers.timer is None
    flaky = FlakyService(3)
    assert not answers.send(flaky, 'b', 2)
    assert spin_until(ex, lambda: flaky.sent, 5)
    assert flaky.sent == [('b', 2)] and answers.resent == 1
    assert spin_until(ex, lambda: answers.timer is None, 5)  # nothing left: no timer


def test_an_answer_that_never_goes_out_is_given_up_after_its_attempts(node):
    from viscover_ros.ros.answers import Answers

    n, ex = node
    answers = Answers(n, period=0.01, attempts=4)
    never = FlakyService(10**6)
    assert not answers.send(never, 'c', 3)
    assert spin_until(ex, lambda: answers.timer is None, 5)
    assert never.sent == [] and never.drops == 10**6 - 1 - 4  # the first send and 4 more
