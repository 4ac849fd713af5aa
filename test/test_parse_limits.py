"""The limits util/yamlio.py enforces on the event stream, before any Python object is built,
and the bounds on string parameters and frame ids (core/schema.py)."""

from pathlib import Path
import tracemalloc

import pytest
import yaml

from helpers import REPO
from viscover_ros.core import params as P
from viscover_ros.util import yamlio
from viscover_ros.util.errors import ConfigError

PARSERS = [p.__name__ for p in yamlio._event_parsers()]  # libyaml's and PyYAML's, where both


# Small limits, so that the corpus reads in milliseconds through either parser; the limits as
# viscover has them are checked on the red team's own file below.
SMALL = {'MAX_KEYS': 100, 'MAX_ITEMS': 100, 'MAX_NODES': 1000, 'MAX_ALIASES': 10,
         'MAX_CHARS': 1000}


@pytest.fixture
def small(monkeypatch):
    for name, value in SMALL.items():
        monkeypatch.setattr(yamlio, name, value)


def _keys(n):
    return ''.join(f'k{i:07d}: {i % 100000:05d}\n' for i in range(n))


def _items(n):
    return 'seeds:\n' + ''.join(f'- {i}\n' for i in range(n))


def _nodes(n_maps):
    """A document of ``n_maps`` mappings of 50 keys: within MAX_KEYS, over MAX_NODES."""
    block = ''.join(f'  k{j}: {j}\n' for j in range(50))
    return ''.join(f'm{i}:\n{block}' for i in range(n_maps))


def _deep(levels):
    return 'a:' + ''.join(f'\n{"  " * i}b{i}:' for i in range(1, levels)) + ' 1\n'


CHARS = SMALL['MAX_CHARS']
# text, the words of the refusal: the limit's value, its name and the line where it is crossed
HOSTILE = [
    (_keys(101), ['line 101, column 1: more than 100 keys in one mapping (MAX_KEYS)']),
    (_items(101), ['line 102, column 3: more than 100 items in one list (MAX_ITEMS)']),
    (_nodes(10), ['more than 1000 values in the document (MAX_NODES)']),
    ('a: &a 1\nb: [' + ', '.join(['*a'] * 11) + ']\n',
     ['line 2, ', 'more than 10 aliases (MAX_ALIASES)']),
    ('a: 1\nmap_frame: ' + 'x' * (CHARS + 1) + '\n',
     ['line 2, column 12: a value of 1001 characters, more than 1000 (MAX_CHARS)']),
    ('a: 1\n? ' + 'k' * (CHARS + 1) + '\n: 1\n', ['line 2, column 3', 'MAX_CHARS']),
    ("a: '" + 'x' * (CHARS + 1) + "'\n", ['MAX_CHARS']),
    ('a: |\n' + '  xxxxxxxx\n' * (CHARS // 9 + 1), ['MAX_CHARS']),
    ('a: &' + 'n' * (CHARS + 1) + ' 1\n', ['an anchor of 1001 characters', 'MAX_CHARS']),
    ('a: !' + 't' * (CHARS + 1) + ' 1\n', ['a tag of', 'MAX_CHARS']),
    (_deep(70), ['line 65, ', 'nested more than 64 levels', 'MAX_DEPTH']),
]
IDS = ['keys', 'items', 'nodes', 'aliases', 'value', 'key', 'quoted', 'block', 'anchor', 'tag',
       'depth']


def test_the_limits_are_the_documented_ones():
    assert (yamlio.MAX_DEPTH, yamlio.MAX_KEYS, yamlio.MAX_ITEMS, yamlio.MAX_NODES,
            yamlio.MAX_ALIASES, yamlio.MAX_CHARS, yamlio.MAX_EXPANDED) == (
        64, 10_000, 100_000, 200_000, 1_000, 65_536, 1_000_000)
    for name in ('MAX_KEYS', 'MAX_ITEMS', 'MAX_NODES', 'MAX_ALIASES', 'MAX_CHARS'):
        assert name in yamlio.__doc__


@pytest.mark.parametrize('text, words', HOSTILE, ids=IDS)
def test_each_limit_is_refused_naming_the_file_the_limit_and_the_line(tmp_path, small, text,
                                                                      words):
    path = tmp_path / 'x.yaml'
    path.write_text(text)
    with pytest.raises(yamlio.YamlError) as info:
        yamlio.load(path)
    message = str(info.value)
    assert message.startswith(f'{path}: ') and '\n' not in message and len(message) < 300
    for w in words:
        assert w in message, (w, message)
    assert 'aliases are expanded' not in message  # the old, wrong reason for a plain file


@pytest.mark.parametrize('parser', PARSERS)
@pytest.mark.parametrize('text, words', HOSTILE, ids=IDS)
def test_both_event_parsers_refuse_alike(small, text, words, parser):
    with pytest.raises(yamlio.YamlError) as info:
        yamlio.check_events(text, 'x', getattr(yaml, parser, None) or yamlio.Loader)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


@pytest.mark.parametrize('text, size', [
    (_keys(100), 100), (_items(100), 1), (_nodes(9), 9), ('a: ' + 'x' * CHARS + '\n', 1),
    ('a: &a 1\nb: [' + ', '.join(['*a'] * 10) + ']\n', 2), (_deep(64), 1)])
def test_a_document_at_each_limit_is_read(small, text, size):
    doc = yamlio.loads(text, 'x')
    assert isinstance(doc, dict) and len(doc) == size


def test_a_refused_file_builds_nothing(monkeypatch, small):
    """The limit is met on the event stream: neither the composer nor the constructor runs."""
    def built(*args):
        raise AssertionError('a Python object was built before the refusal')

    monkeypatch.setattr(yamlio.Loader, 'get_single_node', built)
    monkeypatch.setattr(yamlio.Loader, 'construct_document', built)
    for text, _ in HOSTILE:
        with pytest.raises(yamlio.YamlError):
            yamlio.loads(text, 'x')


def test_a_million_keys_are_refused_at_the_first_limit_in_bounded_memory():
    """The red team's file: 10^6 plain keys, 16 MB, under MAX_BYTES. Refused at key 10,001 with
    the limit it crosses (not 'aliases expanded'), and the memory it takes beyond its text is
    what 10,000 keys take (tracemalloc: under 20 MB; the full parse took 1.6 GB)."""
    text = _keys(10**6)
    assert len(text) < yamlio.MAX_BYTES
    tracemalloc.start()
    try:
        with pytest.raises(yamlio.YamlError) as info:
            yamlio.loads(text, 'keys.yaml')
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(info.value) == ('keys.yaml: line 10001, column 1: more than 10000 keys in one '
                               'mapping (MAX_KEYS)')
    assert peak < 20 * 2**20 + 2 * len(text), peak  # the text, as libyaml's UTF-8 copy


def test_aliases_expanding_past_the_bound_are_still_refused():
    text = 'a: &a [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
        f'{chr(98 + i)}: &{chr(98 + i)} [' + ', '.join([f'*{chr(97 + i)}'] * 10) + ']\n'
        for i in range(6))
    with pytest.raises(yamlio.YamlError, match='values once its aliases are expanded'):
        yamlio.loads(text, 'x')


def test_a_syntax_error_reads_the_same_with_or_without_libyaml(monkeypatch):
    text = 'a: [1\n'
    with pytest.raises(yamlio.YamlError) as first:
        yamlio.loads(text, 'x')
    monkeypatch.setattr(yamlio, '_event_parsers', lambda: (yamlio.Loader,))
    with pytest.raises(yamlio.YamlError) as second:
        yamlio.loads(text, 'x')
    assert str(first.value) == str(second.value) and 'line 2, column 1' in str(first.value)


def test_the_repository_files_are_well_within_the_limits():
    files = sorted((REPO / 'config').rglob('*.yaml')) + sorted((REPO / 'maps').rglob('*.yaml'))
    assert len(files) >= 10
    for path in files:
        yamlio.load(path)


def test_scalar_of_a_value_past_a_limit_is_the_text_itself(small):
    text = '[' + ', '.join(['1'] * 101) + ']'
    assert yamlio.scalar(text) == text


# ------------------------------------------------------------------- string parameters, frames

GOOD_FRAMES = ['map', 'odom', 'robot_0/base_link', '_hidden', 'a1/b_2/c3', 'x' * 255]
BAD_FRAMES = ['', '/map', 'map/', 'a//b', '0map', 'robot_0/1base', 'ma p', 'map\n', 'mäp',
              'a.b', 'a-b', '~/map', '{ns}/map', 'x' * 256]


@pytest.mark.parametrize('name', ['map_frame', 'odom_frame', 'base_frame', 'camera_frame',
                                  'optical_frame'])
def test_frame_ids_follow_the_ros_name_rules(name):
    for value in GOOD_FRAMES:
        assert P.validate({name: value}) == {name: value}
    for value in BAD_FRAMES:
        with pytest.raises(ConfigError) as info:
            P.validate({name: value})
        message = str(info.value)
        assert message.startswith(f'parameter {name}: ') and '\n' not in message, message
        assert len(message) < 200


def test_frame_prefix_is_empty_or_tokens_ending_in_a_slash():
    for value in ('', 'robot_0/', 'team/robot_0/'):
        assert P.validate({'frame_prefix': value}) == {'frame_prefix': value}
    for value in ('robot_0', '/robot_0/', 'a//', '0/', 'a b/'):
        with pytest.raises(ConfigError, match='^parameter frame_prefix: '):
            P.validate({'frame_prefix': value})
    with pytest.raises(ConfigError, match='^parameter base_frame: with frame_prefix, more than '
                                          '255'):
        P.validate({'frame_prefix': 'p' * 200 + '/', 'base_frame': 'b' * 60})


@pytest.mark.parametrize('name', [p.name for p in P.PARAMS
                                  if p.kind is str and not p.choices and not p.name_rule])
def test_every_string_parameter_has_a_length_bound(name):
    p = P.BY_NAME[name]
    assert p.check('a' * p.max_chars) == 'a' * p.max_chars
    with pytest.raises(ConfigError) as info:
        p.check('a' * (p.max_chars + 1))
    assert str(info.value) == (f'parameter {name}: {p.max_chars + 1} characters, more than '
                               f'{p.max_chars}')


def test_a_long_map_frame_is_refused_on_the_command_line_and_in_a_file(tmp_path):
    with pytest.raises(ConfigError, match='^parameter map_frame: 5000 characters, more than '
                                          '255$'):
        P.parse_override('map_frame=' + 'm' * 5000)
    path = Path(tmp_path) / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    map_frame: ' + 'm' * (15 * 2**20) + '\n')
    with pytest.raises(ConfigError) as info:
        P.load_yaml(path)
    assert str(info.value) == (f'{path}: line 3, column 16: a value of {15 * 2**20} characters, '
                               f'more than {yamlio.MAX_CHARS} (MAX_CHARS)')


def test_a_refused_choice_quotes_a_bounded_value():
    with pytest.raises(ConfigError) as info:
        P.validate({'strategy': 'x' * 3000})
    assert len(str(info.value)) < 200
