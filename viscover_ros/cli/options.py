"""The options the verbs share, each defined once, and what a verb reads from them.

Shared options are argparse parents (``parents=``): each function below that returns a parser
is one group (the team, the declared outputs and --force, the parameter files, the ROS domain,
...), and a verb lists the groups it takes in its ``parents()``, with OWN where its own options
(``add_arguments``) go. argparse keeps the options in the order they were added, in the help
and in the candidates an ambiguous abbreviation names (``--s could match --scene, --seed``), so
each verb's groups are in the order its options always had. A flag that mirrors a parameter
(``--robots``, ``--strategy``, ``--voxel-size``, ...; PARAM_FLAGS) is generated from the schema
(core.params): its type or choices, and its help with the unit, range and default, come from
there. Such a flag is read as a number here and range-checked by the schema, so that a bad
value is refused with the same line as ``--set`` gives it. Every output a verb writes is
declared with it (``Output``) and checked before the verb runs (util.outputs: only viscover's
own outputs are replaced, or any with --force).
"""

import argparse
from dataclasses import dataclass
import math
from pathlib import Path

from viscover_ros.core import params as P
from viscover_ros.util import outputs, yamlio

EXIT_USAGE = 2
MAX_DOMAIN_ID = 232  # Fast DDS maps domains 0..232 to ports (the only RMW of the wheels)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (and exit status 2)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f'{self.prog}: error: {" ".join(message.split())} '
                              f'(see {self.prog} --help)\n')


def number(kind=float, lo=None, hi=None, lo_open=False):
    """Return an argparse type reading a number by the rule of --set (core.yamlio: 1e6, 1e-9,
    .5 and 010 are numbers; an integer may be written 1e3), finite and within [lo, hi]
    (lo excluded when lo_open)."""
    def parse(text):
        value = yamlio.scalar(text)
        if isinstance(value, float) and kind is int and math.isfinite(value) \
                and value.is_integer():
            value = int(value)
        ok = not isinstance(value, bool) and isinstance(value, (int, float) if kind is float
                                                        else int)
        ok = ok and math.isfinite(value)
        ok = ok and (lo is None or (value > lo if lo_open else value >= lo))
        ok = ok and (hi is None or value <= hi)
        if not ok:
            what = 'an integer' if kind is int else 'a finite number'
            bounds = [f'> {lo:g}' if lo_open else f'>= {lo:g}'] if lo is not None else []
            bounds += [f'<= {hi:g}'] if hi is not None else []
            raise argparse.ArgumentTypeError(
                f'expected {what}{" " + " and ".join(bounds) if bounds else ""}, got '
                f'{text[:60]!r}')
        return kind(value)
    parse.__name__ = 'integer' if kind is int else 'number'
    return parse


POSITIVE = number(float, 0.0, lo_open=True)


OWN = 'own options'  # in a verb's parents(): where the options of its add_arguments go


def parent():
    """Return an empty parent parser (no -h of its own)."""
    return argparse.ArgumentParser(add_help=False)


def _append_default(parser, name, items):
    parser.set_defaults(**{name: (parser.get_default(name) or ()) + tuple(items)})


def merged_defaults(parents, name):
    """Return the tuple default ``name`` of every parent, joined: argparse keeps only the last
    parent's, and a verb's parameter flags and outputs may come from several."""
    return tuple(item for p in parents for item in (p.get_default(name) or ()))


# ------------------------------------------------------------- flags that mirror a parameter

class _FromParameters:
    """The value of an optional-value flag given bare: the parameter's own value is used."""

    def __repr__(self):
        return 'FROM_PARAMETERS'


FROM_PARAMETERS = _FromParameters()

# flag: (parameter, what the command line adds to the schema's description); the values given
# are checked in this order (the first bad one is the error line)
PARAM_FLAGS = {
    '--robots': ('robots', ''),
    '--strategy': ('strategy', ''),
    '--seed': ('seed', ''),
    '--scene': ('scene', ''),
    '--rate': ('sim_rate', ''),
    '--foxglove': ('foxglove_port', 'serve the live topics to the Foxglove app at '
                   'ws://localhost:PORT (binds 127.0.0.1 unless --set foxglove_host=...; '
                   'layout: config/foxglove-layout.json, with --decentralised '
                   'config/foxglove-layout-decentralised.json); PORT:'),
    '--controller-cpus': ('cpu_affinity', ''),
    '--voxel-size': ('voxel_size', ''),
    '--map-frame': ('map_frame', ''),
}


def _shown(value):
    if isinstance(value, str):
        return repr(value)
    return f'{value:g}' if isinstance(value, float) else str(value)


def param_help(flag, default=None):
    """Return the help of a parameter flag: the schema's description, unit, range and default
    (``default``: the flag's own, else the parameter's value from --params, --set or the
    schema)."""
    name, note = PARAM_FLAGS[flag]
    p = P.BY_NAME[name]
    unit = f' [{p.unit}]' if p.unit else ''
    allowed = '' if p.choices or p.kind is str else f'; {p.range_text()}'
    given = f'default {_shown(default)}' if default is not None else \
        f'default: parameter {name}, {_shown(p.default)}'
    text = f'{note + " " if note else ""}{p.description}{unit}{allowed} ({given})'
    return text.replace('%', '%%')  # argparse formats help with %


def add_param_flag(parser, flag, **kwargs):
    """Add ``flag``, which sets the parameter PARAM_FLAGS names; ``kwargs`` override what the
    schema gives (a type that checks a range at once, a default, a metavar)."""
    p = P.BY_NAME[PARAM_FLAGS[flag][0]]
    spec = {'choices': p.choices} if p.choices else \
        {'type': number(p.kind)} if p.kind in (int, float) else {}
    spec.update(kwargs)
    spec.setdefault('help', param_help(flag, kwargs.get('default')))
    parser.add_argument(flag, **spec)
    _append_default(parser, 'param_flags', [flag])


def flag_parameters(args):
    """Return ``{parameter: value}`` of the parameter flags given, in PARAM_FLAGS order."""
    declared = getattr(args, 'param_flags', ())
    given = {}
    for flag, (name, _) in PARAM_FLAGS.items():
        value = getattr(args, flag[2:].replace('-', '_')) if flag in declared else None
        if value is not None and value is not FROM_PARAMETERS:
            given[name] = value
    return given


def command_line_names(args):
    """Return the names of the parameters given on the command line (--set and the flags)."""
    names = {s.split('=', 1)[0].strip() for s in (getattr(args, 'set', None) or [])}
    return names | set(flag_parameters(args))


def effective_params(args):
    """Return the run's parameters: schema defaults, --params file, then --set and the
    parameter flags."""
    overrides = dict(P.parse_override(s) for s in (getattr(args, 'set', None) or []))
    overrides.update(flag_parameters(args))
    return P.resolve(getattr(args, 'params', None), overrides)


# ------------------------------------------------------------------------- shared groups

def team():
    """Return the group of an episode's flags: --scene, --robots, --strategy, --seed."""
    p = parent()
    for flag in ('--scene', '--robots', '--strategy', '--seed'):
        add_param_flag(p, flag)
    return p


def parameter_files():
    """Return the group --params FILE and --set NAME=VALUE (repeatable)."""
    p = parent()
    p.add_argument('--params', metavar='FILE',
                   help='parameters file (keyed by node name, then ros__parameters)')
    p.add_argument('--set', action='append', metavar='NAME=VALUE', default=[],
                   help='override one parameter (repeatable); see `viscover params`')
    return p


def domain(help):
    """Return the group --domain-id (a ROS_DOMAIN_ID, 0 to MAX_DOMAIN_ID)."""
    p = parent()
    p.add_argument('--domain-id', type=number(int, 0, MAX_DOMAIN_ID), help=help)
    return p


def scale():
    """Return the group --metres-per-unit (of a reconstruction)."""
    p = parent()
    p.add_argument('--metres-per-unit', type=POSITIVE, help='scale (default: from camera height)')
    return p


def bag():
    """Return the group of the bag a verb reads: a rosbag2 folder or its .mcap file."""
    p = parent()
    p.add_argument('bag', help='rosbag2 folder (or its .mcap file)')
    return p




# ----------------------------------------------------------------------------- the outputs

@dataclass(frozen=True)
class Output:
    """An output a verb writes: ``flag`` names a folder or file of ``kind`` (util.outputs)."""

    flag: str
    kind: str
    help: str
    required: bool = False
    metavar: str | None = None


def declared(*items):
    """Return the group of a verb's outputs and --force, in that order (--force after the
    first)."""
    p = parent()
    for i, item in enumerate(items):
        p.add_argument(item.flag, required=item.required, help=item.help, metavar=item.metavar)
        if i == 0:
            p.add_argument('--force', action='store_true',
                           help='replace what is at the output path even if viscover did not '
                           'write it (never a file by a folder)')
    _append_default(p, 'outputs', [(item.flag[2:].replace('-', '_'), item.kind)
                                   for item in items])
    return p


def _output_paths(kind, value):
    if not str(value):
        raise outputs.OutputError('the output path is empty')
    if kind == 'bench-plot':
        return [Path(value).with_suffix('.png'), Path(value).with_suffix('.svg')]
    return [Path(value)]


# the arguments that name what a verb reads: a path, or a list of paths (scenes by name too)
INPUTS = ('scene', 'params', 'input', 'file', 'results', 'runs', 'bag', 'cache')


def input_paths(args):
    """Return the paths the verb reads, as given: its input arguments, and the scene bundle
    its parameters name (--scene, or the scene of --params), found as resolve_scene finds
    it."""
    from viscover_ros.scene.lookup import resolve_scene
    from viscover_ros.util.errors import ViscoverError

    def given(attr):
        value = getattr(args, attr, None)
        return [str(v) for v in (value if isinstance(value, (list, tuple)) else [value])
                if v is not None and str(v)]

    paths = [Path(v) for attr in INPUTS for v in given(attr)]
    scenes = given('scene')
    if '--scene' in getattr(args, 'param_flags', ()):
        try:
            scenes.append(effective_params(args)['scene'])
        except (ViscoverError, OSError, ValueError):
            pass  # the verb reports a bad parameter itself, with its own line
    for name in scenes:
        try:
            paths.append(resolve_scene(name))
        except ViscoverError:
            pass
    return paths


def check_outputs(args):
    """Refuse, before any work, an output path that holds what viscover may not replace, or
    that is, holds or lies inside one of the verb's inputs (even with --force)."""
    inputs = None
    for attr, kind in getattr(args, 'outputs', ()):
        value = getattr(args, attr, None)
        if value is None:
            continue
        for path in _output_paths(kind, value):
            if inputs is None:
                inputs = input_paths(args)
            outputs.check_apart(path, inputs)
            if kind in outputs.FOLDER_KINDS:
                outputs.check(path, kind, args.force,
                              in_place=kind in ('launch', 'results'))
            else:
                outputs.check_file(path, kind, args.force)
