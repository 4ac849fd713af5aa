"""The queue of next-goal requests (core/requests.py), on a fake clock.

A request is ready once its robot's views are processed up to the count it says it sent, or
once it has waited observation_wait in vain; the ready ones come out together, in the order
they became ready, and the node is told of each (once per batch that the first is ready).
"""

from viscover_ros.core.requests import RequestQueue


class FakeClock:
    def __init__(self):
        self.t = 50.0

    def __call__(self):
        return self.t


def queue(wait=3.0):
    told = []
    q = RequestQueue(FakeClock(), wait, lambda query, first: told.append((query.robot, first)))
    for robot in (0, 1, 2):
        q.track(robot)
    return q, told


def test_a_request_whose_views_are_in_is_ready_at_once():
    q, told = queue()
    a = q.add(0, (1.0, 2.0, 0.0), 0, ticket='a')
    b = q.add(1, (0.0, 0.0, 0.0), 0, ticket='b')
    assert told == [(0, True), (1, False)] and not a.waited and not b.waited
    assert q.take() == [a, b] and q.take() == []
    q.add(2, (0.0, 0.0, 0.0), 0)
    assert told[-1] == (2, True)  # the first of the next batch


def test_a_request_waits_for_its_robots_view_and_the_order_is_of_readiness():
    q, told = queue()
    first = q.add(0, (0.0, 0.0, 0.0), 2)  # waits for views 1 and 2 of robot 0
    second = q.add(1, (0.0, 0.0, 0.0), 1)
    assert q.waiting == [first, second] and told == []
    q.view_processed(0)
    assert told == [] and q.processed[0] == 1
    q.view_processed(1)  # robot 1's view: only its own request is ready
    q.view_processed(0)
    assert told == [(1, True), (0, False)]
    assert q.take() == [second, first] and first.waited and first.note == ''
    assert q.waiting == []


def test_a_request_that_waited_in_vain_is_answered_with_a_note():
    q, told = queue(wait=3.0)
    query = q.add(2, (0.0, 0.0, 0.0), 5)
    q.view_processed(2)
    q.clock.t += 2.9
    q.expire()
    assert told == [] and q.waiting == [query]
    q.clock.t += 0.1
    q.expire()
    assert told == [(2, True)] and q.take() == [query]
    assert query.note == ' (answered without waiting further for observation 5: 1 processed)'


def test_observation_wait_changes_for_the_requests_that_come_after():
    q, _ = queue(wait=3.0)
    before = q.add(0, (0.0, 0.0, 0.0), 1)
    q.configure({'observation_wait': 10.0, 'robot_timeout': 1.0})
    after = q.add(1, (0.0, 0.0, 0.0), 1)
    assert (before.deadline, after.deadline) == (53.0, 60.0) and q.wait == 10.0
