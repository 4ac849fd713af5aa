"""The live status of `viscover launch`: one line on a terminal, plain periodic lines otherwise.

On a terminal the line is rewritten in place (carriage return, erase to the end of the line)
about once a second; other lines the launcher prints clear it first and it comes back below
them. When stdout is a file or a pipe (CI logs, `| tee`), a plain line is printed every
PLAIN_PERIOD instead, so a log grows by a few lines a minute, not by control characters.
"""

from dataclasses import dataclass
import shutil
import sys
import time

TTY_PERIOD = 1.0  # [s] between rewrites of the terminal line
PLAIN_PERIOD = 10.0  # [s] between plain lines when stdout is not a terminal
CLEAR = '\r\x1b[K'  # back to the line's start, erase to its end


@dataclass(frozen=True)
class Status:
    """What the team has done so far. battery_*: metres travelled and the team's budget."""

    elapsed_s: float
    battery_spent_m: float
    battery_m: float
    voxels_observed: int
    observations_fused: int
    robots_lost: int
    robots: int
    storage: str = ''  # the first file the team could not write ('' while every write works)


def status_from_stats(stats, robots, max_travel, elapsed_s, storage=''):
    """Return a Status from a viscover_interfaces/CoverageStats message (None: no stats yet).

    The team is the robots the stats list (a robot that joined the running team counts), at
    least the ``robots`` launched; its battery is that many x max_travel metres; what is spent
    is the team's energy the controller has been told (each robot's odometer with its latest
    observation: its distance plus turn_energy x its turning). storage: the first line of
    /storage_errors ('' for none).
    """
    if stats is None:
        return None
    team = len(set(range(int(robots))) | {int(r.robot_id) for r in stats.robots})
    return Status(float(elapsed_s), float(stats.energy_m), float(team * max_travel),
                  int(stats.voxels_observed), int(stats.observations_fused),
                  sum(1 for r in stats.robots if r.lost), team, storage)


def format_status(s):
    """Return the one-line text of a Status."""
    share = 100.0 * s.battery_spent_m / s.battery_m if s.battery_m > 0 else 0.0
    return (f'{s.elapsed_s:6.0f} s  battery spent {s.battery_spent_m:.1f} of {s.battery_m:.0f} m '
            f'({share:.0f}%)  voxels observed {s.voxels_observed:,}  observations fused '
            f'{s.observations_fused:,}  robots lost {s.robots_lost} of {s.robots}'
            + (f'  NOT WRITTEN: {s.storage}' if s.storage else ''))


class StatusLine:
    """Shows Status updates on ``stream``: in place on a terminal, else every PLAIN_PERIOD.

    tty: force terminal or plain behaviour (default: stream.isatty()); clock: a monotonic clock
    [s] (injected by the tests); columns: the terminal's width (default: asked at every
    update). On a terminal the line is cut to fit: a wrapped line could not be erased in place.
    """

    def __init__(self, stream=None, tty=None, clock=time.monotonic, columns=None):
        self.stream = stream if stream is not None else sys.stdout
        isatty = getattr(self.stream, 'isatty', None)
        self.tty = bool(isatty and isatty()) if tty is None else bool(tty)
        self.clock = clock
        self.period = TTY_PERIOD if self.tty else PLAIN_PERIOD
        self.last_time = None
        self.text = ''  # what the terminal line shows now ('' when it is not shown)
        self.latest = None
        self.printed = None  # the text of the last plain line
        self.columns = columns

    def update(self, status):
        """Show ``status`` (a Status, or None before the first stats) if it is time to."""
        if status is None:
            return
        self.latest = status
        now = self.clock()
        if self.last_time is not None and now - self.last_time < self.period:
            return
        self.last_time = now
        text = format_status(status)
        if self.tty:
            text = self._fit(text)
            self.stream.write(CLEAR + text)
            self.text = text
        else:
            self.stream.write(text + '\n')
            self.printed = text
        self.stream.flush()

    def _fit(self, text):
        width = self.columns or shutil.get_terminal_size(fallback=(120, 24)).columns
        return text if len(text) < width else text[:max(width - 2, 1)] + '\u2026'

    def echo(self, line):
        """Print an ordinary line without mangling the status line (the launcher's echo)."""
        if self.tty and self.text:
            self.stream.write(CLEAR)
        self.stream.write(f'{line}\n')
        if self.tty and self.text:
            self.stream.write(self.text)
        self.stream.flush()

    def close(self):
        """Leave the last status on its own line (a terminal's line is ended with a newline)."""
        if self.tty and self.text:
            self.stream.write(CLEAR + self._fit(format_status(self.latest)) + '\n')
            self.text = ''
        elif not self.tty and self.latest is not None \
                and format_status(self.latest) != self.printed:
            self.stream.write(format_status(self.latest) + '\n')
        self.stream.flush()
