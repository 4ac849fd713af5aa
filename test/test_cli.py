"""The ``viscover`` parser: verb modules, shared option groups, flags generated from the schema.

The hostile-argument corpus (test_hostile_cli.py) checks what each verb accepts and refuses;
these check how the parser is made: every parameter flag takes its type, choices and help from
core.params, the flags override --set in a fixed order, and the groups keep each verb's options
in the order argparse reports them in (the lines below are the ones of the parser before the
verbs had modules of their own).
"""

import pytest

from helpers import run_cli
from viscover_ros import cli
from viscover_ros.cli import options
from viscover_ros.core import params as P


def verb_parsers(parser=None, prefix=()):
    """Yield (verb path, parser) of every verb that runs (the sub-verbs of scene and bag)."""
    parser = parser or cli.build_parser()
    subs = [a for a in parser._actions if a.__class__.__name__ == '_SubParsersAction']
    if not subs:
        yield prefix, parser
        return
    for name, sub in subs[0].choices.items():
        yield from verb_parsers(sub, prefix + (name,))


def test_every_verb_module_has_its_help_and_its_main_or_sub_verbs():
    for name, verb in cli.VERBS.items():
        assert verb.HELP and verb.DESCRIPTION, name
        for sub in getattr(verb, 'SUBVERBS', {name: verb}).values():
            assert callable(sub.main) and sub.HELP and sub.DESCRIPTION, name
    paths = [' '.join(path) for path, _ in verb_parsers()]
    assert paths == ['scene build', 'scene info', 'scene synth', 'scene fetch', 'run', 'launch',
                     'view', 'bench', 'bag info', 'bag recover', 'bag play', 'experiment', 'plot',
                     'rviz', 'params', 'keys']


def test_every_parameter_flag_takes_its_type_choices_and_help_from_the_schema():
    seen = set()
    for path, parser in verb_parsers():
        declared = parser.get_default('param_flags')
        for action in parser._actions:
            flag = next((f for f in action.option_strings if f in declared), None)
            if flag is None:
                continue
            seen.add(flag)
            p = P.BY_NAME[options.PARAM_FLAGS[flag][0]]
            assert p.description in action.help, (path, flag)
            assert (p.unit == '') or f'[{p.unit}]' in action.help, (path, flag)
            if p.choices:
                assert tuple(action.choices) == p.choices, (path, flag)
            elif p.kind in (int, float):
                assert p.range_text() in action.help, (path, flag)
                assert action.type('1') == 1, (path, flag)
    assert seen == set(options.PARAM_FLAGS)


@pytest.mark.parametrize('argv, expected', [
    (['run', '--out', 'x', '--robots', '3'], {'robots': 3}),
    (['run', '--out', 'x', '--set', 'robots=3', '--robots', '4', '--set', 'seed=5'],
     {'robots': 4, 'seed': 5}),
    (['launch', '--rate', '2', '--controller-cpus', '1'], {'sim_rate': 2.0, 'cpu_affinity': '1'}),
    (['launch', '--foxglove', '--set', 'foxglove_port=9000'], {'foxglove_port': 9000}),
    (['launch', '--foxglove', '9001', '--set', 'foxglove_port=9000'], {'foxglove_port': 9001}),
    (['scene', 'synth', '--out', 'x', '--seed', '4', '--voxel-size', '0.5'],
     {'voxel_size': 0.5, 'seed': 0}),  # the generator's seed is not the parameter
])
def test_parameter_flags_override_set_as_set_would(argv, expected):
    args = cli.build_parser().parse_args(argv)
    assert options.effective_params(args) == {**P.defaults(), **expected}


@pytest.mark.parametrize('argv, line', [
    (['launch', '--s', '1'], 'ambiguous option: --s could match --scene, --strategy, --seed, '
     '--startup-timeout, --set (see viscover launch --help)'),
    (['launch', '--d', '1'], 'ambiguous option: --d could match --duration, --decentralised, '
     '--domain-id'),
    (['launch', '--p'], 'ambiguous option: --p could match --print-ros2-run, --params'),
    (['bench', '--p', 'x'], 'ambiguous option: --p could match --plot, --paper-grid, --params'),
    (['scene', 'synth', '--se', '1'], 'ambiguous option: --se could match --seed, --set'),
    (['scene', 'fetch', 'trafalgar', '--p', 'x'],
     'ambiguous option: --p could match --problem, --params'),
    (['scene', 'build'], 'the following arguments are required: input, --out'),
    (['experiment'], 'the following arguments are required: file, --out'),
])
def test_usage_errors_name_the_options_in_their_old_order(argv, line):
    rc, out, err = run_cli(argv)
    assert rc == 2 and out == ''
    assert err.count('\n') == 1 and line in err, err
