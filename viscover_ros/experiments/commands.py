"""What ``viscover experiment`` and ``viscover plot`` do, behind their argument parsing."""

from pathlib import Path
import sys

from viscover_ros.util.errors import ViscoverError

ENGINES = ('headless', 'ros')
EXIT_ABORTED = 1


def experiment(file, out, workers=None, scheduler=None, retry_failed=False, engine='headless',
               runs=None, progress=True, domain_id=None, echo=print, force=False):
    """Run (or resume) a sweep, or its ROS check; print where things are; return the status.

    force: replace what is at ``out`` (a folder viscover did not write, or a previous results
    folder: the sweep then starts afresh) instead of refusing or resuming (util.outputs).
    """
    if engine not in ENGINES:
        raise ViscoverError(f'--engine {engine!r}: expected one of {", ".join(ENGINES)}')
    if engine == 'ros':
        from viscover_ros.experiments.ros_check import run_ros_check

        if scheduler:
            raise ViscoverError('--engine ros runs on this machine; drop --scheduler')
        report = run_ros_check(file, out, runs or 1, domain_id=domain_id, progress=progress,
                               log=echo, force=force)
        for line in report.lines:
            echo(line)
        return 0 if report.ok else EXIT_ABORTED
    if runs is not None:
        raise ViscoverError('--runs counts the runs of --engine ros; the headless sweep runs '
                            'them all')
    from viscover_ros.experiments.runner import run_sweep

    res = run_sweep(file, out, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                    progress=progress, log=echo, force=force)
    where = f'a pool of {res.workers} workers' if res.engine == 'pool' else scheduler
    echo(f'{res.done} runs done ({res.errors} failed), {res.skipped} skipped as already done, '
         f'in {res.wall_s:.1f} s on {where}')
    out = Path(out)
    if res.aborted:
        print(f'viscover experiment: {res.aborted}', file=sys.stderr)
        return EXIT_ABORTED
    echo(f'results: {out / "runs.csv"}, {out / "summary.md"}, {out / "summary.csv"}'
         + ('; failed runs are listed in summary.md (re-run them with --retry-failed)'
            if res.errors else ''))
    return 0


def plot(folders, report=None, echo=print, force=False):
    """Write the figures of results folders, their summaries, and the reproduction report.

    An existing report file is replaced only when viscover wrote it, or with ``force``.
    """
    from viscover_ros.experiments.plan import load_plan
    from viscover_ros.experiments.plots import write_figures
    from viscover_ros.experiments.report import write_report
    from viscover_ros.experiments.summary import write_summary
    from viscover_ros.util import outputs

    folders = [Path(f) for f in folders]
    for folder in folders:
        load_plan(folder)  # every folder is a results folder, before anything is written
    report = Path(report) if report else folders[0].parent / 'REPORT.md'
    outputs.check_file(report, 'report', force)
    for folder in folders:
        write_summary(folder)
        files = write_figures(folder)
        echo(f'{folder}: {len(files)} figure files in {folder / "figures"}')
    write_report(folders, report)
    echo(f'report: {report}')
    return 0
