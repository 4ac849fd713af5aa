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
    except bagtools.BagError as exc:
        return f'bag {bag}: truncated and not recoverable: {exc}'
    return (f'bag {bag}: the recorder did not close it (exit {exit_status}); truncated at byte '
            f'{report["truncated_at"]}, recovered {report["messages"]} messages in '
            f'{report["chunks"]} complete chunks')


def crash_lines(crashed):
    """Return one line per crashed Child: its name, its (first) exit status and its log."""
    return [f'{c.name} (exit {c.failures[0] if c.failures else c.returncode}, log {c.log})'
            for c in crashed]


def final_metrics(run_dir):
    """Return the run's final metrics.json document, or None when there is none."""
    metrics = run_dir / 'metrics.json'
    if metrics.exists():
        return json.loads(metrics.read_text())
    return None
