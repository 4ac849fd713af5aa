"""The rule for numbers in --set and in YAML files (util/yamlio.py: YAML 1.2's core schema), and
the bounds on what a YAML input may hold."""

import math

import pytest

from viscover_ros.core import params as P
from viscover_ros.util import yamlio
from viscover_ros.util.errors import ConfigError

# text: the value it is read as (YAML 1.1, PyYAML's default, reads the marked ones otherwise)
NUMBERS = [
    ('1e6', 1e6),  # 1.1: the string '1e6'
    ('1E-9', 1e-9),  # 1.1: a string
    ('1e+6', 1e6), ('-2.5e3', -2500.0), ('.5', 0.5), ('5.', 5.0), ('+3', 3), ('-0', 0),
    ('010', 10),  # 1.1: octal 8
    ('0o17', 15), ('0x1F', 31), ('1e400', math.inf), ('.inf', math.inf), ('-.Inf', -math.inf),
    ('7', 7), ('3.25', 3.25),
]
STRINGS = ['1_000',  # 1.1: 1000
           '1:30',  # 1.1: 90 (sexagesimal)
           '0b101',  # 1.1: 5
           'yes', 'no', 'on', 'off',  # 1.1: booleans
           '2001-12-14',  # 1.1: a date
           '1e', 'e5', '1.2.3', '\uff15', '0x', '--1']


@pytest.mark.parametrize('text, value', NUMBERS)
def test_numbers(text, value):
    got = yamlio.scalar(text)
    assert type(got) is type(value) and got == value


@pytest.mark.parametrize('text', STRINGS)
def test_strings(text):
    assert yamlio.scalar(text) == text


def test_booleans_and_nulls():
    for text in ('true', 'True', 'TRUE'):
        assert yamlio.scalar(text) is True
    for text in ('false', 'False', 'FALSE'):
        assert yamlio.scalar(text) is False
    for text in ('', '~', 'null', 'Null'):
        assert yamlio.scalar(text) is None
    assert math.isnan(yamlio.scalar('.nan'))


@pytest.mark.parametrize('text, value', [('alpha=1e6', 1e6), ('alpha=1e-9', 1e-9),
                                         ('robots=1e0', 1), ('robots=010', 10),
                                         ('max_travel=0x20', 32.0), ('scene=1e6', '1e6'),
                                         ('request_log=010', '010')])
def test_set_reads_every_notation_by_the_rule(text, value):
    name, got = P.parse_override(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize('text, word', [('alpha=1_000', "'1_000'"), ('alpha=1:30', "'1:30'"),
                                        ('occlusion=yes', "'yes'"), ('robots=2.5', '2.5'),
                                        ('alpha=.nan', 'finite'), ('alpha=1e400', 'finite')])
def test_set_refuses_what_the_rule_does_not_read_as_a_number(text, word):
    with pytest.raises(ConfigError) as info:
        P.parse_override(text)
    assert word in str(info.value) and '\n' not in str(info.value)


def test_params_files_follow_the_same_rule(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    robots: 010\n'
                    '/**/coverage_controller:\n  ros__parameters:\n    alpha: 1e6\n'
                    '    lim_cov: 5E-1\n')
    assert P.load_yaml(path) == {'robots': 10, 'alpha': 1e6, 'lim_cov': 0.5}


@pytest.mark.parametrize('text, words', [
    ('a: ' + '[' * 10000 + ']' * 10000, ['nested more than 64 levels']),
    ('a: ' + '[' * 65 + ']' * 65, ['nested more than 64 levels']),
    ('&a [*a]', ['nested more than']),
    ('a: &a [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
        f'{chr(98 + i)}: &{chr(98 + i)} [' + ', '.join([f'*{chr(97 + i)}'] * 10) + ']\n'
        for i in range(6)), ['more than 1000000 values']),
    ('a: [1\n', ['line 2, column 1', 'not valid YAML']),
    ('a:\n\t- 1\n', ['line 2', 'not valid YAML']),
])
def test_bounds_and_syntax_errors_are_one_line(tmp_path, text, words):
    path = tmp_path / 'x.yaml'
    path.write_text(text)
    with pytest.raises(yamlio.YamlError) as info:
        yamlio.load(path)
    message = str(info.value)
    assert message.startswith(f'{path}: ') and '\n' not in message
    for w in words:
        assert w in message, (w, message)


@pytest.mark.parametrize('data, word', [(b'a: caf\xe9\n', 'offset 6: not UTF-8'),
                                        (b'a: 1\x00\n', 'offset 4: binary data'),
                                        (b'\xef\xbb\xbfa: 1\n', None)])
def test_encodings(tmp_path, data, word):
    path = tmp_path / 'x.yaml'
    path.write_bytes(data)
    if word is None:  # a UTF-8 byte-order mark is fine
        assert yamlio.load(path) == {'a': 1}
        return
    with pytest.raises(yamlio.YamlError, match=word):
        yamlio.load(path)


def test_files_that_are_not_small_regular_files(tmp_path):
    big = tmp_path / 'big.yaml'
    with open(big, 'wb') as f:
        f.truncate(yamlio.MAX_BYTES + 1)
    for path, word in ((big, 'more than a parameters file may hold'),
                       (tmp_path, 'is a folder'), ('/dev/zero', 'not a regular file'),
                       (tmp_path / 'nope', 'no such parameters file')):
        with pytest.raises(yamlio.YamlError, match=word):
            yamlio.load(path, 'parameters file')


# ------------------------------------------------------------------ one scene.yaml, one reading

def _bundle_with(tmp_path, **lines):
    """Return a copy of the piazza bundle whose scene.yaml has these top-level lines instead
    of its own (key: the value's text, as a user would write it)."""
    import shutil

    from helpers import REPO

    piazza = REPO / 'maps' / 'piazza'
    folder = tmp_path / 'bundle'
    if not folder.is_dir():
        shutil.copytree(piazza, folder)
    kept = [ln for ln in (piazza / 'scene.yaml').read_text().splitlines()
            if ln.split(':', 1)[0] not in lines]
    (folder / 'scene.yaml').write_text('\n'.join(kept + [f'{k}: {v}' for k, v in lines.items()])
                                       + '\n')
    return folder


def test_a_scene_yaml_value_reads_the_same_through_every_path(tmp_path):
    """Scene.load (the nodes, the episode), the sweep's cache check and fingerprint, and the
    run files' load_yaml all read a bundle's scene.yaml by yamlio's rule (YAML 1.2 numbers)."""
    from viscover_ros.experiments import scenes
    from viscover_ros.runs import files
    from viscover_ros.scene.model import Scene

    for text in [t for t, _ in NUMBERS] + STRINGS:
        folder = _bundle_with(tmp_path, note=text, build_key=text)
        want = yamlio.scalar(text)
        assert Scene.load(folder).meta['note'] == want, text
        assert files.load_yaml(folder / 'scene.yaml')['note'] == want, text
        assert scenes._built_key(folder) == want, text
    plain = scenes.bundle_fingerprint(_bundle_with(tmp_path, voxel_size='1.0'))
    folder = _bundle_with(tmp_path, voxel_size='1e0')  # YAML 1.1: the string '1e0'
    assert Scene.load(folder).grid.size == 1.0
    assert scenes.bundle_fingerprint(folder) == plain


@pytest.mark.parametrize('text', ['1234567e89012345', '0123', '1e6', '1E-9', '.5', '0o17', '0x1f',
                                  'yes', 'Off', '1_000', '1:30', '2001-12-14', 'null', '~', '=',
                                  'true', '+2.0e+3', '.inf', 'map', 'robot_0/odom'])
def test_what_viscover_writes_reads_back_the_same_under_either_number_grammar(text):
    import yaml

    written = yamlio.dump({'key': text, 'list': [text]})
    assert yamlio.loads(written, 'x') == {'key': text, 'list': [text]}  # YAML 1.2 (viscover)
    assert yaml.safe_load(written) == {'key': text, 'list': [text]}  # YAML 1.1 (PyYAML, rcl)


def test_numbers_are_written_as_before():
    import yaml

    doc = {'voxel_size': 1.0, 'origin': [-50.0, -39.0, -1.0], 'dims': [100, 78, 22],
           'tiny': 1e-6, 'on': True, 'name': 'piazza'}
    assert yamlio.dump(doc, sort_keys=False) == yaml.safe_dump(doc, sort_keys=False)
