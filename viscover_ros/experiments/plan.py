"""Experiment files: which scenes, team sizes, strategies, seeds and parameter variants to run.

An experiment file (YAML; see config/experiments/paper.yaml) names

    name, description        free text
    scenes                   a list of {name, bundle: FOLDER} or {name, bal: FILE.txt[.bz2],
                             metres_per_unit (optional), build: {scene_build overrides},
                             note: why this scale / these settings}; a bundle's build may
                             re-voxelise it (voxel_size, grid_offset)
    robots                   team sizes, e.g. [1, 2, 3, 4]
    seeds                    a count n (seeds 0..n-1) or a list of seeds
    strategies               a list of {name, strategy (default: name), params: {overrides}}
    params                   overrides for every run (see `viscover params`)
    scene_build              overrides for building every BAL scene
    sweep                    {parameter: [values]}: every run for each combination (alpha tuning)
    keep_runs                {robots: [...], seeds: [...]}: runs whose whole run folder is kept
    ros                      {scene, robots, strategy, sim_rate}: what `--engine ros` repeats

Paths are relative to the experiment file's folder, else to the current folder. A run is one
(scene, robots, strategy, variant, seed); its key adds the hash of its effective parameters, of
the scene's content and of the episode engine's source (viscover_ros/util, core, scene and
sim), so that neither a changed file nor changed code ever resumes into stale results: after a
change the runs are done again (the old rows stay in runs.csv, outside the plan, and are
ignored).
"""

from dataclasses import dataclass, field
import hashlib
import itertools
import json
import math
from pathlib import Path
import re

from viscover_ros.core import params as P
from viscover_ros.util import yamlio
from viscover_ros.util.errors import ConfigError, ViscoverError

PLAN_FILE = 'experiment.json'  # a results folder's plan: what the sweep runs (runner.prepare)
NAME_RE = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]*$')
TOP_KEYS = {'name', 'description', 'scenes', 'robots', 'seeds', 'strategies', 'params',
            'scene_build', 'sweep', 'keep_runs', 'ros'}
SCENE_KEYS = {'name', 'bundle', 'bal', 'metres_per_unit', 'build', 'note'}
STRATEGY_KEYS = {'name', 'strategy', 'params', 'note'}
ROS_DEFAULTS = {'scene': None, 'robots': 2, 'strategy': 'coordinated', 'sim_rate': 25.0}
HASH_EXCLUDED = ('scene', 'run_dir', 'checkpoint', 'bag_path', 'record_topics')  # paths only
MAX_RUNS = 100_000  # runs of one sweep (scenes x robots x strategies x variants x seeds)


@dataclass(frozen=True)
class SceneSpec:
    """One scene of an experiment. kind: 'bundle' or 'bal'; path: the resolved input."""

    name: str
    kind: str
    path: Path
    metres_per_unit: float | None = None
    build: dict = field(default_factory=dict)
    note: str = ''


@dataclass(frozen=True)
class StrategySpec:
    """One strategy column: a label, the strategy parameter, and its parameter overrides."""

    name: str
    strategy: str
    params: dict = field(default_factory=dict)
    note: str = ''


@dataclass(frozen=True)
class Run:
    """One run of a sweep; ``key`` identifies it in runs.csv."""

    scene: str
    robots: int
    strategy: str
    variant: str
    seed: int
    params: dict
    params_hash: str

    @property
    def key(self):
        return (self.scene, self.robots, self.strategy, self.variant, self.seed,
                self.params_hash)

    @property
    def name(self):
        """Return a folder name for the run (unique within a sweep)."""
        variant = f'_{self.variant}' if self.variant else ''
        return f'{self.scene}_{self.strategy}{variant}_r{self.robots}_s{self.seed}'


@dataclass
class Experiment:
    """A parsed experiment file (see the module docstring)."""

    name: str
    path: Path
    scenes: list
    robots: list
    seeds: list
    strategies: list
    params: dict = field(default_factory=dict)
    scene_build: dict = field(default_factory=dict)
    sweep: dict = field(default_factory=dict)
    keep_robots: list = field(default_factory=lambda: [2])
    keep_seeds: list = field(default_factory=lambda: [0])
    ros: dict = field(default_factory=dict)
    description: str = ''

    def variants(self):
        """Return [(label, overrides)] of the sweep's combinations ([('', {})] without one)."""
        if not self.sweep:
            return [('', {})]
        names = list(self.sweep)
        out = []
        for values in itertools.product(*(self.sweep[n] for n in names)):
            label = ','.join(f'{n}={_fmt_value(v)}' for n, v in zip(names, values))
            out.append((label, dict(zip(names, values))))
        return out

    def runs(self, scene_dirs, fingerprints, code=None):
        """Return every Run, in a stable order. scene_dirs/fingerprints: {scene name: ...};
        code: the engine's digest (default: code_digest())."""
        code = code_digest() if code is None else code
        out = []
        for sc in self.scenes:
            for n in self.robots:
                for st in self.strategies:
                    for label, overrides in self.variants():
                        for seed in self.seeds:
                            values = {**self.params, **st.params, **overrides,
                                      'robots': n, 'seed': seed, 'strategy': st.strategy,
                                      'scene': str(scene_dirs[sc.name])}
                            params = P.resolve(overrides=values)
                            out.append(Run(sc.name, n, st.name, label, seed, params,
                                           params_hash(params, fingerprints[sc.name], code)))
        return out

    def is_kept(self, run):
        """Return True when the run's whole folder (observations, trajectory) is kept."""
        return run.robots in self.keep_robots and run.seed in self.keep_seeds


def _fmt_value(v):
    return f'{v:g}' if isinstance(v, float) else str(v)


ENGINE_LAYERS = ('util', 'core', 'scene', 'sim')  # what code_digest covers


def params_hash(params, scene_fingerprint, code=''):
    """Return a 12-hex digest of a run's effective parameters (paths aside), its scene and the
    engine's code digest."""
    doc = {k: v for k, v in sorted(params.items()) if k not in HASH_EXCLUDED}
    text = json.dumps({'params': doc, 'scene': scene_fingerprint, 'code': code}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def code_digest():
    """Return a 12-hex digest of the episode engine's source files (the layers a headless run
    executes: viscover_ros/util, core, scene and sim)."""
    package = Path(__file__).resolve().parent.parent
    h = hashlib.sha1()
    for layer in ENGINE_LAYERS:
        for f in sorted((package / layer).glob('*.py')):
            h.update(f'{layer}/{f.name}'.encode() + b'\0' + f.read_bytes() + b'\0')
    return h.hexdigest()[:12]


def _err(path, text):
    return ViscoverError(f'{path}: {text}')


def _resolve_path(exp_path, value):
    """Return the existing path of ``value``: beside the experiment file, else from the cwd."""
    p = Path(value).expanduser()
    if p.is_absolute():
        return p
    for base in (exp_path.parent, Path.cwd()):
        if (base / p).exists():
            return (base / p).resolve()
    return None


def _check_overrides(path, where, values, run=False):
    """Return the checked overrides of ``where``; ``run``: they are a run's, where the
    parameters a scene fixes when it is built (scene/built.py) have no place."""
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise _err(path, f'{where}: expected a mapping of parameter: value')
    fixed = [n for n in values
             if run and n in P.BY_NAME and P.BY_NAME[n].section == P.SCENE_BUILD]
    if fixed:
        raise _err(path, f'{where}: {fixed[0]} is fixed when a scene is built: give it in '
                   "scene_build or in a scene's build")
    try:
        return P.validate(dict(values))
    except ConfigError as exc:
        raise _err(path, f'{where}: {exc}') from None


def _int_list(path, where, value, lo, allow_empty=False, hi=None):
    """Return a list of integers in [lo, hi]; for seeds, a count n means 0..n-1."""
    hi = MAX_RUNS if hi is None else hi
    if isinstance(value, int) and not isinstance(value, bool) and where == 'seeds':
        if not 1 <= value <= MAX_RUNS:  # checked before range() allocates anything
            raise _err(path, f'seeds: expected a count from 1 to {MAX_RUNS} or a list of '
                       f'seeds, found {value}')
        return list(range(value))
    if value == [] and allow_empty:
        return []
    if not isinstance(value, list) or not value or len(value) > MAX_RUNS or not all(
            isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi for v in value):
        raise _err(path, f'{where}: expected a non-empty list of integers from {lo} to {hi}')
    if len(set(value)) != len(value):
        raise _err(path, f'{where}: repeated values')
    return list(value)


def load_experiment(path):
    """Read and check an experiment file; return an Experiment.

    Raises ViscoverError (one line, naming the file) for anything wrong, including a scene file
    that does not exist, so that nothing runs before every input is known to be there.
    """
    path = Path(path)
    doc = yamlio.load(path, 'experiment file')
    if not isinstance(doc, dict):
        raise _err(path, 'expected a mapping (name, scenes, robots, seeds, strategies, ...)')
    unknown = set(doc) - TOP_KEYS
    if unknown:
        raise _err(path, f'unknown key {sorted(unknown)[0]!r} (expected '
                   f'{", ".join(sorted(TOP_KEYS))})')
    for key in ('scenes', 'robots', 'seeds', 'strategies'):
        if key not in doc:
            raise _err(path, f'missing key {key!r}')
    for key in ('scenes', 'strategies'):
        if not isinstance(doc[key], list) or not doc[key]:
            raise _err(path, f'{key}: expected a non-empty list')
    scenes = [_scene(path, i, s) for i, s in enumerate(doc['scenes'])]
    _unique(path, 'scenes', [s.name for s in scenes])
    strategies = [_strategy(path, i, s) for i, s in enumerate(doc['strategies'])]
    _unique(path, 'strategies', [s.name for s in strategies])
    sweep = doc.get('sweep') or {}
    if not isinstance(sweep, dict):
        raise _err(path, 'sweep: expected a mapping of parameter: [values]')
    for name, values in sweep.items():
        if not isinstance(values, list) or not values:
            raise _err(path, f'sweep: {name}: expected a non-empty list of values')
        for v in values:
            _check_overrides(path, f'sweep: {name}', {name: v}, run=True)
        if len(set(map(str, values))) != len(values):
            raise _err(path, f'sweep: {name}: repeated values')
    keep = doc.get('keep_runs') or {}
    if not isinstance(keep, dict) or set(keep) - {'robots', 'seeds'}:
        raise _err(path, 'keep_runs: expected {robots: [...], seeds: [...]}')
    ros = doc.get('ros') or {}
    if not isinstance(ros, dict) or set(ros) - set(ROS_DEFAULTS):
        raise _err(path, f'ros: expected a mapping with keys {", ".join(ROS_DEFAULTS)}')
    ros = {**ROS_DEFAULTS, 'scene': scenes[0].name, **ros}
    if ros['scene'] not in [s.name for s in scenes]:
        raise _err(path, f'ros: scene {ros["scene"]!r} is not one of the scenes')
    if ros['strategy'] not in [s.name for s in strategies]:
        raise _err(path, f'ros: strategy {ros["strategy"]!r} is not one of the strategies')
    rate = ros['sim_rate']
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate < math.inf:
        raise _err(path, f'ros: sim_rate: expected a positive number, found {rate!r}'[:300])
    if isinstance(ros['robots'], bool) or not isinstance(ros['robots'], int):
        raise _err(path, f'ros: robots: expected one of the team sizes, found '
                   f'{ros["robots"]!r}'[:300])
    name = str(doc.get('name') or path.stem)
    robots = _int_list(path, 'robots', doc['robots'], 1, hi=P.BY_NAME['robots'].hi)
    seeds = _int_list(path, 'seeds', doc['seeds'], 0, hi=P.BY_NAME['seed'].hi)
    variants = 1
    for values in sweep.values():
        variants *= len(values)
    total = len(scenes) * len(robots) * len(strategies) * variants * len(seeds)
    if total > MAX_RUNS:  # before any run, key or parameter set is made
        raise _err(path, f'{total} runs ({len(scenes)} scenes x {len(robots)} team sizes x '
                   f'{len(strategies)} strategies x {variants} variants x {len(seeds)} seeds), '
                   f'more than {MAX_RUNS}')
    exp = Experiment(
        name=name, path=path, scenes=scenes,
        robots=robots,
        seeds=seeds,
        strategies=strategies,
        params=_check_overrides(path, 'params', doc.get('params'), run=True),
        scene_build=_check_overrides(path, 'scene_build', doc.get('scene_build')),
        sweep={k: list(v) for k, v in sweep.items()},
        keep_robots=_int_list(path, 'keep_runs: robots', keep.get('robots', [2]), 1, True),
        keep_seeds=_int_list(path, 'keep_runs: seeds', keep.get('seeds', [0]), 0, True),
        ros=ros, description=str(doc.get('description') or ''))
    for key in ('robots', 'seed', 'strategy', 'scene'):
        if key in exp.params or any(key in s.params for s in strategies) or key in exp.sweep:
            raise _err(path, f'params: {key!r} is set by the sweep itself (robots, seeds, '
                       f'strategies, scenes)')
    # every combination must make valid parameters (delta_min < delta_max and the like)
    for st in strategies:
        for label, overrides in exp.variants():
            try:
                P.resolve(overrides={**exp.params, **st.params, **overrides,
                                     'strategy': st.strategy})
            except ConfigError as exc:
                raise _err(path, f'strategy {st.name} {label}: {exc}') from None
    return exp


def _unique(path, where, names):
    seen = set()
    for n in names:
        if n in seen:
            raise _err(path, f'{where}: name {n!r} is used twice')
        seen.add(n)


def _scene(path, i, s):
    if not isinstance(s, dict):
        raise _err(path, f'scenes[{i}]: expected a mapping with name and bundle or bal')
    unknown = set(s) - SCENE_KEYS
    if unknown:
        raise _err(path, f'scenes[{i}]: unknown key {sorted(unknown)[0]!r}')
    name = str(s.get('name', ''))
    if not NAME_RE.match(name):
        raise _err(path, f'scenes[{i}]: name {name!r}: use letters, digits, _ . -')
    if ('bundle' in s) == ('bal' in s):
        raise _err(path, f'scene {name}: give exactly one of bundle (a folder) or bal (a file)')
    kind = 'bundle' if 'bundle' in s else 'bal'
    where = _resolve_path(path, str(s[kind]))
    if where is None or (kind == 'bal' and not where.is_file()) or (
            kind == 'bundle' and not where.is_dir()):
        raise _err(path, f'scene {name}: {s[kind]}: no such '
                   f'{"scene bundle folder" if kind == "bundle" else "BAL file"} (looked beside '
                   f'the experiment file and in {Path.cwd()})')
    mpu = s.get('metres_per_unit')
    if mpu is not None:
        if kind != 'bal' or isinstance(mpu, bool) or not isinstance(mpu, (int, float)) \
                or not mpu > 0:
            raise _err(path, f'scene {name}: metres_per_unit: a positive number, for bal scenes')
        mpu = float(mpu)
    build = _check_overrides(path, f'scene {name}: build', s.get('build'))
    if build and kind != 'bal' and set(build) - {'voxel_size', 'grid_offset'}:
        raise _err(path, f'scene {name}: build: a bundle is only re-voxelised (voxel_size, '
                   f'grid_offset)')
    return SceneSpec(name, kind, where, mpu, build, str(s.get('note') or '').strip())


def _strategy(path, i, s):
    if isinstance(s, str):
        s = {'name': s}
    if not isinstance(s, dict):
        raise _err(path, f'strategies[{i}]: expected a name or a mapping')
    unknown = set(s) - STRATEGY_KEYS
    if unknown:
        raise _err(path, f'strategies[{i}]: unknown key {sorted(unknown)[0]!r}')
    name = str(s.get('name', ''))
    if not NAME_RE.match(name):
        raise _err(path, f'strategies[{i}]: name {name!r}: use letters, digits, _ . -')
    strategy = str(s.get('strategy', name))
    if strategy not in P.STRATEGIES:
        raise _err(path, f'strategy {name}: {strategy!r} is not one of '
                   f'{", ".join(P.STRATEGIES)}')
    return StrategySpec(name, strategy, _check_overrides(path, f'strategy {name}: params',
                                                         s.get('params'), run=True),
                        str(s.get('note') or '').strip())


PLAN_KEYS = ('name', 'file', 'scenes', 'robots', 'seeds', 'strategies', 'variants', 'sweep',
             'params', 'keys')


def load_plan(out):
    """Return the experiment.json document of a results folder (checked: one line if not)."""
    path = Path(out) / PLAN_FILE
    if not path.is_file():
        raise ViscoverError(f'{out}: not a results folder (no {PLAN_FILE}; run `viscover '
                            f'experiment FILE --out {out}` first)')
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:
        raise ViscoverError(f'{path}: not a plan viscover wrote ({" ".join(str(exc).split())})'
                            ) from None
    missing = [k for k in PLAN_KEYS if not isinstance(doc, dict) or k not in doc]
    if missing:
        raise ViscoverError(f'{path}: not a plan viscover wrote (no {missing[0]!r})')
    return doc
