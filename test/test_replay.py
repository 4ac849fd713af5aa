"""runs.replay, the timing of `viscover bag play` without rclpy: the window --start/--duration
select (hand-computed nanoseconds), the latched messages held at its start, the QoS offered
again (as rosbag2 adapts it), and bag time paced onto a fake clock at --rate."""

import pytest

from helpers import FakeClock
from viscover_ros.runs import replay

S = replay.NS  # [ns] per second
FIRST, LAST = 100 * S, 160 * S  # a bag of 60 s


@pytest.mark.parametrize('start, duration, lo, hi', [
    (0.0, None, FIRST, LAST),
    (10.0, None, 110 * S, LAST),
    (10.0, 5.0, 110 * S, 115 * S),
    (59.5, 5.0, FIRST + 59_500_000_000, LAST),  # the duration is cut at the bag's end
    (60.0, None, LAST, LAST),  # the last message alone
    (0.25, 0.5, FIRST + 250_000_000, FIRST + 750_000_000),
])
def test_the_window_is_start_seconds_after_the_first_message_for_duration(start, duration,
                                                                          lo, hi):
    w = replay.window(FIRST, LAST, start, duration)
    assert (w.first, w.lo, w.hi) == (FIRST, lo, hi)
    assert w.seconds == ((lo - FIRST) / S, (hi - FIRST) / S)
    assert lo in w and hi in w and lo - 1 not in w and hi + 1 not in w


def test_a_start_past_the_last_message_is_refused_in_one_line():
    with pytest.raises(replay.ReplayError, match=r'--start 60.5 s: past the last message of '
                       r'the bag, 60.000 s after its first'):
        replay.window(FIRST, LAST, 60.5)
    with pytest.raises(replay.ReplayError):
        replay.window(FIRST, LAST, -1.0)
    with pytest.raises(replay.ReplayError):
        replay.window(FIRST, LAST, 0.0, 0.0)


def test_held_keeps_the_last_depth_messages_of_each_latched_topic_before_the_start():
    messages = [('/map', 1, 'm1'), ('/chatter', 2, 'c'), ('/state', 3, 's1'),
                ('/map', 4, 'm2'), ('/state', 5, 's2'), ('/state', 6, 's3'),
                ('/map', 7, 'm3'), ('/state', 7, 's4')]
    # at 7: /map's of 7 is played in the window, not held; /state keeps its last 2 of 3
    assert replay.held(messages, {'/map': 1, '/state': 2}, 7) == [
        ('/map', 4, 'm2'), ('/state', 5, 's2'), ('/state', 6, 's3')]
    assert replay.held(messages, {'/state': None}, 100) == [
        m for m in messages if m[0] == '/state']  # keep all
    assert replay.held(messages, {'/map': 1}, 1) == []  # nothing before the bag's start
    assert replay.held(iter(messages), {}, 100) == []


def test_the_recorded_offer_is_kept_when_the_publishers_agree_else_rosbag2s_default():
    latched = ('reliable', 'transient_local', 'keep_last', 1)
    off = replay.offer([latched])
    assert (off.reliability, off.durability, off.history, off.depth, off.latched) == \
        ('reliable', 'transient_local', 'keep_last', 1, True)
    # the same reliability and durability with other depths: the largest history
    assert replay.offer([latched, ('reliable', 'transient_local', 'keep_last', 100)]).depth \
        == 100
    assert replay.offer([('best_effort', 'volatile', 'keep_all', 0)]) == replay.Offer(
        'best_effort', 'volatile', 'keep_all', replay.DEFAULT_DEPTH)
    mixed = replay.offer([latched, ('reliable', 'volatile', 'keep_last', 10)])
    assert not mixed.agreed and mixed == replay.Offer(agreed=False)
    assert replay.offer([]) == replay.Offer() and not replay.Offer().latched
    unknown = replay.offer([('unknown', 'system_default', 'unknown', 5)])
    assert unknown.agreed and (unknown.reliability, unknown.durability) == \
        ('reliable', 'volatile')


def test_the_pacer_scales_bag_time_by_the_rate_from_each_restart():
    clock = FakeClock(50.0)
    pacer = replay.Pacer(FIRST, 2.0, clock)
    assert pacer.due_in(FIRST) == float('inf') and pacer.bag_time() == FIRST  # not started
    pacer.restart(delay=0.5)
    assert pacer.due_in(FIRST) == pytest.approx(0.5)
    assert pacer.bag_time() == FIRST  # during the delay, the clock shows the start
    clock.t = 50.5
    assert pacer.due_in(FIRST + 10 * S) == pytest.approx(5.0)  # 10 s of bag time at rate 2
    clock.t = 53.0
    assert pacer.bag_time() == FIRST + 5 * S
    assert pacer.bag_time(hi=FIRST + 4 * S) == FIRST + 4 * S
    assert pacer.due_in(FIRST + 4 * S) == pytest.approx(-0.5)  # late by half a second
    clock.t = 100.0
    pacer.restart()  # --loop: the window again
    assert pacer.bag_time() == FIRST and pacer.due_in(FIRST + S) == pytest.approx(0.5)
    with pytest.raises(replay.ReplayError, match='--rate 0'):
        replay.Pacer(FIRST, 0, clock)
