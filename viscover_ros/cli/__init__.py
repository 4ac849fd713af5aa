"""The ``viscover`` command: one module per verb, each with ``add_arguments(parser)`` and
``main(args)`` (ros2bag's shape); ``scene`` and ``bag`` are verbs of sub-verbs.

A verb module gives HELP (its line in ``viscover --help``), DESCRIPTION, optionally
``parents()`` (the shared option groups it takes, cli.options, with options.OWN where its own
go) and ``add_arguments``, and ``main(args)`` returning the exit status; a verb of sub-verbs
gives SUBVERBS instead of main.

Errors a user can fix print one line and exit with status 2, on every verb: bad files and
parameters (ViscoverError), destinations that are read-only, full, busy or missing (OSError),
inputs that ask for more memory than there is; so do usage errors. Every output a verb writes
is declared with its parser (cli.options.Output) and checked in ``main`` before the verb runs.
``VISCOVER_TRACEBACK=1`` shows the traceback behind such a line.
"""

import os
from pathlib import Path
import sys

from viscover_ros.cli import (
    bag,
    bench,
    experiment,
    keys,
    launch,
    options,
    params,
    plot,
    run,
    rviz,
    scene,
    view,
)
from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

# in the order of `viscover --help`
VERBS = {'scene': scene, 'run': run, 'launch': launch, 'view': view, 'bench': bench,
         'bag': bag, 'experiment': experiment, 'plot': plot, 'rviz': rviz, 'params': params,
         'keys': keys}
MAX_MESSAGE = 2000  # [characters] of an error line
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it


def add_verbs(parser, verbs, dest, metavar):
    """Add a sub-parser to ``parser`` for each verb module of ``verbs`` ({name: module})."""
    sub = parser.add_subparsers(dest=dest, required=True, metavar=metavar)
    for name, verb in verbs.items():
        own = options.parent()
        if hasattr(verb, 'add_arguments'):
            verb.add_arguments(own)
        groups = verb.parents() if hasattr(verb, 'parents') else []
        groups = [own if g is options.OWN else g for g in groups] + \
            ([] if options.OWN in groups else [own])
        p = sub.add_parser(name, help=verb.HELP, description=verb.DESCRIPTION, parents=groups)
        p.set_defaults(**{key: options.merged_defaults(groups, key)
                          for key in ('outputs', 'param_flags')})
        if hasattr(verb, 'SUBVERBS'):
            add_verbs(p, verb.SUBVERBS, f'{name}_command', 'SUBCOMMAND')
        else:
            p.set_defaults(func=verb.main)


def build_parser():
    """Return the argparse parser of ``viscover`` and every verb."""
    parser = options.Parser(
        prog='viscover', description='Visual coverage of 3D scenes by a team of ground robots '
        '(SSRR 2013, reproduced and extended).')
    add_verbs(parser, VERBS, 'command', 'COMMAND')
    return parser


def _message(exc):
    """Return the one line an exception is reported as (``path: what``)."""
    if isinstance(exc, OSError) and not isinstance(exc, ViscoverError):
        where = ' -> '.join(_readable(f) for f in (exc.filename, exc.filename2)
                            if f is not None)
        what = exc.strerror or type(exc).__name__
        text = f'{where}: {what}' if where else str(exc) or what
    elif isinstance(exc, MemoryError):
        text = ('out of memory: the input or the parameters ask for more than this machine '
                'has')
    elif isinstance(exc, RecursionError):
        text = 'an input is nested too deeply to be read'
    else:
        text = str(exc)
    text = ' '.join(text.split())
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE] + ' ...'


def _readable(name):
    """Return a path with viscover's temporary names (.NAME.PID-HOST-XXXX.tmp) shown as NAME."""
    parts = [atomic.TEMP_RE.match(part) for part in Path(os.fsdecode(name)).parts]
    return str(Path(*[m['name'] if m else part for m, part in
                      zip(parts, Path(os.fsdecode(name)).parts)]))


def main(argv=None):
    """Run the ``viscover`` command; return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        options.check_outputs(args)
        return args.func(args)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of our output went away (`viscover ... | head`)
        sys.stderr.close()
        return 0
    except (ViscoverError, OSError, MemoryError, RecursionError) as exc:
        if os.environ.get('VISCOVER_TRACEBACK') and not isinstance(exc, ViscoverError):
            raise
        print(f'viscover: error: {_message(exc)}', file=sys.stderr)
        return options.EXIT_USAGE


if __name__ == '__main__':
    sys.exit(main())
