"""Run a sweep: every run of an experiment, headless, on a process pool or a Dask cluster.

The parent checks the experiment file and every scene file, builds the BAL scenes once (cached
as bundles under ``OUT/scenes``), then hands the runs out. A worker runs one episode and returns
the run's row, its coverage curve and, for the few runs whose folders are kept, everything a run
folder holds; the parent writes them as each run finishes (results.py: one complete line, then
fsync). Re-running the same command resumes: runs whose key is in runs.csv are skipped. A run
that raises is recorded with status ``error`` and its message, and the sweep goes on; those are
run again only with ``retry_failed``.

Layout of OUT: runs.csv, curves.csv, experiment.json (the plan: scenes, strategies, keys),
sweeps.jsonl (one line per invocation: wall time, workers, counts), runs/NAME (kept run folders),
scenes/NAME (built BAL scenes), summary.csv and summary.md.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
import datetime
import json
import multiprocessing
import os
from pathlib import Path
import platform
import time
from types import SimpleNamespace

from viscover_ros.experiments import results as R
from viscover_ros.experiments.plan import code_digest, load_experiment, PLAN_FILE
from viscover_ros.experiments.scenes import prepare_scenes
from viscover_ros.util import atomic, outputs, procs
from viscover_ros.util.errors import ViscoverError

SWEEPS_FILE = 'sweeps.jsonl'
RUNS_DIR = 'runs'
ENGINE_HEADLESS = 'headless'

_SCENES = {}  # per worker process: bundle folder -> Scene, loaded on first use
_CODE = {}  # per worker process: the engine's code digest, computed on first use


def _worker_init():
    """Make a pool worker die with its parent (no orphaned workers after a kill).

    The pool's initializer is procs.worker_init, which watches the lifeline (the workers are
    the forkserver's children, so only that reaches them); this is its second step.
    """
    from viscover_ros.util.procs import die_with_parent

    die_with_parent()


def _scene_for(folder):
    from viscover_ros.scene.model import Scene

    scene = _SCENES.get(folder)
    if scene is None:
        scene = _SCENES[folder] = Scene.load(folder)
    return scene


def _worker_code():
    if 'digest' not in _CODE:
        _CODE['digest'] = code_digest()
    return _CODE['digest']


def run_task(task, scene=None):
    """Run one episode; return {'row', 'curve', 'artefacts'} (never raises for a failed run).

    task: {'key': {...KEY_COLUMNS}, 'params', 'scene_dir', 'keep'}; scene: the Scene, or None to
    load it from task['scene_dir'] (cached per process).
    """
    from viscover_ros.scene.built import as_built
    from viscover_ros.sim.episode import run_episode

    row = dict(task['key'])
    t = time.perf_counter()
    try:
        if task.get('code') and _worker_code() != task['code']:
            raise ViscoverError(f'the engine code changed during the sweep (digest '
                                f'{_worker_code()}, the sweep\'s {task["code"]}): run the '
                                f'sweep again')
        if scene is None:
            scene = _scene_for(task['scene_dir'])
        # recorded as the bundle was built (its voxel size, grid offset, ...); the plan
        # refuses those parameters outside scene_build and a scene's build
        params = as_built(scene, task['params'], (), task['scene_dir'])
        result = run_episode(scene, params)
    except Exception as exc:  # a crashed run is a result too: recorded, the sweep goes on
        row.update(status=R.STATUS_ERROR, wall_s=time.perf_counter() - t,
                   error=f'{type(exc).__name__}: {exc}'[:R.MAX_ERROR_CHARS])
        return {'row': row, 'curve': [], 'artefacts': None}
    m = result.metrics
    row.update({c: m.get(c) for c in R.METRIC_COLUMNS}, status=R.STATUS_OK, error='')
    row.update({c: m.get('peers', {}).get(k) for c, k in R.PEER_COLUMNS.items()})
    row['overlap'] = view_overlap(scene, params, result.observations)
    row['wall_s'] = time.perf_counter() - t
    curve = [(c[0], c[1], c[2], c[3]) for c in result.curve]
    artefacts = None
    if task.get('keep'):
        artefacts = {'metrics': m, 'observations': result.observations,
                     'trajectory': result.trajectory, 'curve': result.curve,
                     'decisions': result.decisions, 'peers_held': result.peers_held}
    return {'row': row, 'curve': curve, 'artefacts': artefacts}


def view_overlap(scene, params, observations):
    """Return the share of the robots' observed voxels that another robot observed as well.

    1 - |union of the robots' voxels (F u E)| / sum over robots of |their own voxels|: 0 when
    no two robots saw a voxel in common (and for one robot), near 1 when they all saw the same.
    Each robot's own map is replayed from its poses (core.metrics.replay). This is the waste
    that coordination can remove at most.
    """
    import numpy as np

    from viscover_ros.core.metrics import replay

    rows = np.asarray([o[:5] for o in observations], dtype=np.float64).reshape(-1, 5)
    robots = np.unique(rows[:, 0])
    if len(robots) < 2:
        return 0.0
    union = None
    total = 0
    for r in robots:
        cmap = replay(scene, params, rows[rows[:, 0] == r, 2:5])
        seen = cmap.full | cmap.seen_empty  # F u E
        total += int(seen.sum())
        union = seen if union is None else union | seen
    return 1.0 - int(union.sum()) / total if total else 0.0


@dataclass
class SweepResult:
    """How a sweep invocation went."""

    total: int
    skipped: int
    done: int
    errors: int
    wall_s: float
    workers: int
    engine: str
    out: Path
    aborted: str = ''


def _key_dict(run):
    return dict(zip(R.KEY_COLUMNS, run.key))


def _git_describe():
    """Return 'COMMIT' or 'COMMIT+changes' of the source tree ('' outside a git checkout)."""
    import subprocess

    root = Path(__file__).resolve().parent.parent.parent
    try:
        head = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root, text=True,
                              capture_output=True, timeout=10).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--', 'viscover_ros'],
                               cwd=root, text=True, capture_output=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ''
    return head + ('+changes' if head and dirty else '')


def _plan_doc(exp, scenes, runs, code):
    return {
        'name': exp.name, 'file': str(exp.path), 'description': exp.description,
        'code': code, 'git': _git_describe(),
        'scenes': [{'name': s.name, 'kind': s.kind, 'input': str(s.path),
                    'bundle': str(scenes[s.name][0]), 'fingerprint': scenes[s.name][1],
                    'metres_per_unit': scenes[s.name][2].metres_per_unit,
                    'metres_per_unit_given': s.metres_per_unit, 'note': s.note,
                    'info': scenes[s.name][2].info()} for s in exp.scenes],
        'robots': exp.robots, 'seeds': exp.seeds,
        'strategies': [{'name': s.name, 'strategy': s.strategy, 'params': s.params,
                        'note': s.note} for s in exp.strategies],
        'variants': [label for label, _ in exp.variants()], 'sweep': exp.sweep,
        'params': exp.params, 'scene_build': exp.scene_build, 'ros': exp.ros,
        'keys': [list(r.key) for r in runs],
    }


def prepare(experiment_file, out, log=print, force=False):
    """Check the experiment and its scenes, build the scenes; return (exp, scenes, runs, code).

    Everything that can be wrong with the inputs is found here, before any run starts. ``out``
    must be a results folder to resume, an empty or new one, or (with ``force``) anything to
    replace (util.outputs).
    """
    exp = load_experiment(experiment_file)
    out = outputs.claim(out, 'results', force)
    scenes = prepare_scenes(exp, out, log)
    code = code_digest()
    runs = exp.runs({k: v[0] for k, v in scenes.items()}, {k: v[1] for k, v in scenes.items()},
                    code)
    atomic.write_json(out / PLAN_FILE, _plan_doc(exp, scenes, runs, code))
    return exp, scenes, runs, code


def recover(out, runs, retry_failed=False):
    """Open runs.csv and curves.csv for appending; return (runs file, curves file, done keys).

    A torn last line is cut; with ``retry_failed`` the error rows of this plan are removed (the
    runs are done again); curve lines of runs without an ok row are dropped (so none is ever
    duplicated when their run is done again).
    """
    out = Path(out)
    runs_file = R.AppendFile(out / R.RUNS_FILE, R.RUN_COLUMNS)
    curves_file = R.AppendFile(out / R.CURVES_FILE, R.CURVE_COLUMNS)
    rows = runs_file.recover()
    planned = {r.key for r in runs}
    kept, seen, changed = [], set(), False
    for row in rows:
        key = R.row_key(row)
        if key in seen or (retry_failed and key in planned and row['status'] != R.STATUS_OK):
            changed = True
            continue
        seen.add(key)
        kept.append(row)
    if changed:
        runs_file.rewrite(kept)
    ok = {R.row_key(r) for r in kept if r['status'] == R.STATUS_OK}
    curves = curves_file.recover()
    good = [c for c in curves if R.row_key(c) in ok]
    if len(good) != len(curves):
        curves_file.rewrite(good)
    return runs_file, curves_file, seen


def _pool_results(tasks, workers):
    """Yield (task, result) as runs finish on a local process pool."""
    # forkserver: workers start from a clean process, not a fork of one holding threads (tqdm)
    ctx = multiprocessing.get_context('forkserver')
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                               initializer=procs.worker_init,
                               initargs=procs.pool_initargs() + (_worker_init,))
    try:
        futures = {pool.submit(run_task, t): t for t in tasks}
        for fut in as_completed(futures):
            task = futures[fut]
            try:
                res = fut.result()
            except BrokenProcessPool:
                raise
            except Exception as exc:  # e.g. a result that cannot be sent back
                res = _error_result(task, exc)
            yield task, res
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _error_result(task, exc):
    row = dict(task['key'], status=R.STATUS_ERROR, wall_s=None,
               error=f'{type(exc).__name__}: {exc}'[:R.MAX_ERROR_CHARS])
    return {'row': row, 'curve': [], 'artefacts': None}


def _dask_results(tasks, scheduler, scenes):
    """Yield (task, result) as runs finish on the Dask cluster at ``scheduler``.

    The scenes go to the workers with the tasks (scattered once each), so the workers need no
    shared filesystem.
    """
    try:
        from distributed import as_completed as dask_completed
        from distributed import Client
    except ImportError:
        raise ViscoverError('--scheduler needs dask.distributed (pip install distributed)') \
            from None
    try:
        client = Client(scheduler, timeout='20s')
    except (OSError, TimeoutError) as exc:
        raise ViscoverError(f'--scheduler {scheduler}: cannot connect ({exc})') from None
    try:
        shared = {name: client.scatter(scene, broadcast=True)
                  for name, (_, _, scene) in scenes.items()}
        futures = {}
        for t in tasks:
            f = client.submit(run_task, t, shared[t['key']['scene']], pure=False)
            futures[f.key] = (f, t)
        for f in dask_completed([f for f, _ in futures.values()]):
            task = futures[f.key][1]
            try:
                res = f.result()
            except Exception as exc:  # a worker died under the task (KilledWorker)
                res = _error_result(task, exc)
            yield task, res
    finally:
        client.close()


def _write_kept(out, name, artefacts):
    from viscover_ros.runs.files import write_run

    result = SimpleNamespace(**artefacts)
    write_run(Path(out) / RUNS_DIR / name, result, force=True)  # inside our results folder


def run_sweep(experiment_file, out, workers=None, scheduler=None, retry_failed=False,
              progress=True, log=print, force=False):
    """Run (or resume) the sweep of an experiment file into ``out``; return a SweepResult.

    force: start afresh in ``out`` whatever it holds (see prepare).
    """
    from tqdm import tqdm

    from viscover_ros.experiments.summary import write_summary

    t0 = time.perf_counter()
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')
    exp, scenes, runs, code = prepare(experiment_file, out, log, force)
    out = Path(out)
    runs_file, curves_file, done = recover(out, runs, retry_failed)
    todo = [r for r in runs if r.key not in done]
    workers = int(workers or os.cpu_count() or 1)
    engine = f'dask {scheduler}' if scheduler else f'pool of {workers}'
    log(f'{exp.name}: {len(runs)} runs ({len(exp.scenes)} scenes x {len(exp.robots)} team '
        f'sizes x {len(exp.strategies)} strategies' +
        (f' x {len(exp.variants())} variants' if exp.sweep else '') +
        f' x {len(exp.seeds)} seeds); {len(runs) - len(todo)} already done, {len(todo)} to '
        f'run on {engine}')
    tasks = [{'key': _key_dict(r), 'params': r.params, 'scene_dir': str(scenes[r.scene][0]),
              'keep': exp.is_kept(r), 'name': r.name, 'code': code} for r in todo]
    result = SweepResult(len(runs), len(runs) - len(todo), 0, 0, 0.0, workers,
                         'dask' if scheduler else 'pool', out)
    bar = tqdm(total=len(tasks), unit='run', desc=exp.name, disable=not progress,
               dynamic_ncols=True, smoothing=0.05)
    stream = None
    try:
        if tasks:
            stream = (_dask_results(tasks, scheduler, scenes) if scheduler
                      else _pool_results(tasks, workers))
        for task, res in stream or ():
            if res['curve']:
                curves_file.append([dict(task['key'], t_s=c[0], team_distance_m=c[1],
                                         voxels_observed=c[2], voxels_full=c[3])
                                    for c in res['curve']])
            if res['artefacts'] is not None:
                _write_kept(out, task['name'], res['artefacts'])
            runs_file.append([res['row']])
            result.done += 1
            if res['row']['status'] != R.STATUS_OK:
                result.errors += 1
                bar.write(f'run {task["name"]} failed: {res["row"]["error"]}')
            bar.update(1)
            bar.set_postfix(errors=result.errors, refresh=False)
    except BrokenProcessPool:
        result.aborted = ('a worker process died (killed, or out of memory); the runs '
                          'finished so far are saved: run the same command again to resume')
    except KeyboardInterrupt:
        result.aborted = 'interrupted; run the same command again to resume'
    finally:
        if stream is not None:
            stream.close()
        bar.close()
        result.wall_s = time.perf_counter() - t0
        _log_sweep(out, started, result, len(tasks))
    if not result.aborted:
        write_summary(out)
    return result


def _log_sweep(out, started, result, todo):
    line = json.dumps({
        'started': started, 'wall_s': round(result.wall_s, 3), 'engine': result.engine,
        'workers': result.workers, 'runs_total': result.total, 'runs_skipped': result.skipped,
        'runs_to_do': todo, 'runs_done': result.done, 'runs_failed': result.errors,
        'aborted': result.aborted, 'cpu_count': os.cpu_count(), 'host': platform.node(),
        'python': platform.python_version()}, sort_keys=True)
    path = Path(out) / SWEEPS_FILE
    torn = path.exists() and path.stat().st_size and not path.read_bytes().endswith(b'\n')
    data = (('\n' if torn else '') + line + '\n').encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, atomic.FILE_MODE)
    try:
        os.write(fd, data)  # one write: a kill leaves a whole line or a torn one, skipped
        os.fsync(fd)
    finally:
        os.close(fd)


def read_sweeps(out):
    """Return the sweeps.jsonl entries of a results folder (oldest first)."""
    path = Path(out) / SWEEPS_FILE
    if not path.exists():
        return []
    out_rows = []
    for line in path.read_text().splitlines():
        try:
            out_rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a torn last line from a killed sweep
    return out_rows
