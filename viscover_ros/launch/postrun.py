"""After a run: the figures drawn from the final files, the bag repaired, crashes and metrics.

The figures (the caller's ``on_final``) are drawn in a thread as soon as the controller has
written its final files, while the recorder closes the bag; a bag whose recorder did not close
it is recovered (runs/bags.py) and reported; the crashed children and the final metrics.json
go into the launch's result.
"""

import json
import threading


class FinalStep:
    """on_final(run_dir), run in a thread once the controller's files are final; ``output``:
    its return value (None until it has returned, or when it raised)."""

    def __init__(self, on_final, run_dir, echo=print):
        self.on_final = on_final
        self.run_dir = run_dir
        self.echo = echo
        self.output = None
        self._thread = None

    def start(self):
        """Start on_final in a thread; return False (and start nothing) without a callable or
        a final metrics.json."""
        if self.on_final is None or not (self.run_dir / 'metrics.json').exists():
            return False
        self._thread = threading.Thread(target=self._work, name='on_final', daemon=True)
        self._thread.start()
        return True

    def _work(self):
        try:
            self.output = self.on_final(self.run_dir)
        except Exception as exc:  # a figure must not turn a good run into a failed one
            self.echo(f'after the run: {exc!r}')

    def join(self):
        """Wait for on_final to return (at once when it was not started)."""
        if self._thread is not None:
            self._thread.join()


def recover_bag(bag, exit_status):
    """Recover a bag its recorder did not close (it ended with ``exit_status``); return the
    note that says what was recovered, or why nothing could be."""
    from viscover_ros.runs import bags as bagtools

    try:
        report = bagtools.recover(bag)
    except (bagtools.BagError, OSError) as exc:
        return f'bag {bag}: truncated and not recoverable: {exc}'
    if report['kept'] is None:  # complete (closed by the recorder at its last commit)
        return report['line']
    return (f'bag {bag}: the recorder did not close it (exit {exit_status}); truncated at byte '
            f'{report["truncated_at"]}, recovered {report["messages"]} messages in '
            f'{report["chunks"]} complete chunks')


def crash_lines(crashed):
    """Return one line per crashed Child: its name, its (first) exit status and its log."""
    return [f'{c.name} (exit {c.failures[0] if c.failures else c.returncode}, log {c.log})'
            for c in crashed]


def final_metrics(run_dir):
    """Return the run's final metrics.json document, or None when there is none (or it cannot
    be read: a vanished run folder)."""
    metrics = run_dir / 'metrics.json'
    try:
        return json.loads(metrics.read_text())
    except (OSError, ValueError):
        return None


def record_bag_gap(bag, run_dir, result):
    """Count what the bag lacks against the controller's run files (runs.bagcount), put it in
    result.bag_gap and result.metrics, and into metrics.json (bag_gap); return the line to say
    ('' when the bag lacks nothing and metrics.json took it)."""
    from viscover_ros.runs import bagcount
    from viscover_ros.util import atomic

    try:
        gap = bagcount.bag_gap(bag, run_dir)
    except Exception as exc:  # a bag or run file that cannot be read: say so, go on
        return f"bag {bag}: not compared with the controller's files ({exc})"
    result.bag_gap = gap
    result.metrics['bag_gap'] = gap
    line = bagcount.gap_line(bag, gap)
    try:
        atomic.write_json(run_dir / 'metrics.json', result.metrics)
    except OSError as exc:
        line = ' '.join(filter(None, (line, f'{exc.filename}: bag_gap not written '
                                           f'({exc.strerror or exc})')))
    return line
