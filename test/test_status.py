"""The live status line of viscover launch (status.py): its text, the terminal and plain modes."""

import io
from types import SimpleNamespace

from viscover_ros.launch.status import (
    CLEAR,
    format_status,
    PLAIN_PERIOD,
    Status,
    status_from_stats,
    StatusLine,
    TTY_PERIOD,
)


class Clock:
    """A clock the test moves by hand [s]."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def stats(energy, voxels, fused, lost, distance=None, ids=None):
    """A stand-in for viscover_interfaces/CoverageStats with the fields the status reads
    (robot i lost[i], its id ids[i], by default i)."""
    ids = range(len(lost)) if ids is None else ids
    return SimpleNamespace(energy_m=energy, distance_m=energy if distance is None else distance,
                           voxels_observed=voxels, observations_fused=fused,
                           robots=[SimpleNamespace(lost=x, robot_id=r) for x, r in zip(lost, ids)])


def test_status_from_stats_sums_the_team():
    s = status_from_stats(stats(45.25, 12345, 31, [False, True, True]), 3, 100.0, 12.4)
    assert s == Status(12.4, 45.25, 300.0, 12345, 31, 2, 3)
    # the battery spent is the energy (driving and turning), not the distance alone
    turned = status_from_stats(stats(45.25, 12345, 31, [False], distance=30.0), 1, 100.0, 1.0)
    assert turned.battery_spent_m == 45.25
    assert status_from_stats(None, 3, 100.0, 1.0) is None
    text = format_status(s)
    for part in ('12 s', 'battery spent 45.2 of 300 m (15%)', 'voxels observed 12,345',
                 'observations fused 31', 'robots lost 2 of 3'):
        assert part in text, part
    assert '\n' not in text and '\r' not in text


def test_status_counts_a_robot_that_joined_the_team():
    """Robot 5 joined a team of 2 (the stats list it): the team is 3, its battery 3 x 100 m;
    a robot the controller does not list yet still counts (the launched team)."""
    s = status_from_stats(stats(10.0, 1, 2, [False, True, False], ids=[0, 1, 5]), 2, 100.0, 1.0)
    assert (s.robots, s.robots_lost, s.battery_m) == (3, 1, 300.0)
    assert 'battery spent 10.0 of 300 m (3%)' in format_status(s)
    assert 'robots lost 1 of 3' in format_status(s)
    early = status_from_stats(stats(0.0, 0, 0, [False], ids=[1]), 2, 100.0, 1.0)
    assert (early.robots, early.battery_m) == (2, 200.0)


def test_on_a_terminal_one_line_is_rewritten_about_once_a_second():
    out, clock = io.StringIO(), Clock()
    line = StatusLine(out, tty=True, clock=clock, columns=200)
    line.update(None)  # no stats yet: nothing shown
    assert out.getvalue() == ''
    line.update(Status(1.0, 1.0, 200.0, 10, 1, 0, 2))
    clock.t += TTY_PERIOD / 3
    line.update(Status(1.3, 2.0, 200.0, 20, 2, 0, 2))  # too soon: not drawn
    clock.t += TTY_PERIOD
    line.update(Status(2.3, 3.0, 200.0, 30, 3, 1, 2))
    text = out.getvalue()
    assert '\n' not in text
    assert text.count(CLEAR) == 2
    assert 'voxels observed 10 ' in text and 'voxels observed 30 ' in text
    assert 'voxels observed 20 ' not in text
    # another line clears the status, prints, and puts the status back after it
    line.echo('robot_1 died (exit -9)')
    assert out.getvalue().endswith(CLEAR + 'robot_1 died (exit -9)\n'
                                   + format_status(Status(2.3, 3.0, 200.0, 30, 3, 1, 2)))
    line.close()
    assert out.getvalue().endswith('robots lost 1 of 2\n')


def test_off_a_terminal_plain_lines_every_period_and_no_control_characters():
    out, clock = io.StringIO(), Clock()
    line = StatusLine(out, tty=False, clock=clock)
    for k in range(60):  # a minute of updates 5 times a second, as the launcher's loop makes
        line.update(Status(k / 5, k / 5, 100.0, k, k // 5, 0, 1))
        clock.t += 0.2
    line.echo('graph up')
    line.close()
    lines = out.getvalue().splitlines()
    assert '\r' not in out.getvalue() and '\x1b' not in out.getvalue()
    status_lines = [ln for ln in lines if 'battery spent' in ln]
    # the first update, one PLAIN_PERIOD (10 s) later, and the last one at close
    assert len(status_lines) == 3
    assert status_lines[1].split()[0] in (f'{PLAIN_PERIOD:.0f}', f'{PLAIN_PERIOD + 0.2:.0f}')
    assert 'graph up' in lines
    assert status_lines[-1] == format_status(Status(59 / 5, 59 / 5, 100.0, 59, 11, 0, 1))


def test_a_terminal_line_is_cut_to_the_width_so_it_never_wraps():
    out = io.StringIO()
    line = StatusLine(out, tty=True, clock=Clock(), columns=60)
    line.update(Status(1.0, 10.0, 200.0, 123456, 7, 0, 2))
    shown = out.getvalue()[len(CLEAR):]
    assert len(shown) == 59 and shown.endswith('\u2026')
    assert format_status(Status(1.0, 10.0, 200.0, 123456, 7, 0, 2)).startswith(shown[:-1])


def test_the_mode_follows_the_stream():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert StatusLine(Tty()).tty and not StatusLine(io.StringIO()).tty
