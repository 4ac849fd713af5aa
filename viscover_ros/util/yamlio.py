"""Reading the YAML files a user hands viscover: bounded, one-line errors, YAML 1.2 numbers.

Parameter files, experiment files, ``scene.yaml`` and ``map.yaml`` are read through here. A
file must be a regular file of at most MAX_BYTES, UTF-8 text (a BOM is allowed) and valid YAML
within these limits, each generous for the files viscover reads and writes (a parameters file
holds about 100 keys, a scene.yaml about 15, an experiment's seeds list at most MAX_RUNS =
100,000 seeds, the longest string is a description or a path):

    MAX_DEPTH     64 levels of nesting
    MAX_KEYS      10,000 keys in one mapping
    MAX_ITEMS     100,000 items in one list
    MAX_NODES     200,000 scalars, lists and mappings in a document (aliases not expanded)
    MAX_ALIASES   1,000 aliases (``*name``) in a document
    MAX_CHARS     65,536 characters in one scalar, anchor or tag
    MAX_EXPANDED  1,000,000 values once aliases are expanded (a "billion laughs" bomb)

The limits are checked on PyYAML's event stream, one event at a time and before any Python
object is built, so a file is refused at the first limit it crosses, in a time and memory that
the limit bounds rather than the file (libyaml's C parser reads the events when PyYAML has it;
docs/performance.md has the numbers). Anything else is a YamlError of one line naming the file
and, where it applies, the limit, the line and column or byte offset.

Numbers and booleans follow YAML 1.2's core schema rather than PyYAML's YAML 1.1: ``1e6``,
``1E-9``, ``.5`` and ``+2.0e+3`` are numbers (YAML 1.1 reads the first two as strings),
``010`` is ten (not octal eight), ``0o17`` and ``0x1f`` are octal and hexadecimal, ``1_000``
and ``1:30`` are strings (not 1000 and 90), only ``true`` and ``false`` (or True, TRUE, ...)
are booleans (not yes, no, on, off), and dates are strings. The parameter schema then refuses
a string where it wants a number, naming the parameter, instead of silently reading something
else.
"""

import math
from pathlib import Path
import re
import stat

import yaml

from viscover_ros.util.errors import ViscoverError

MAX_BYTES = 16 * 2**20  # [bytes] a parameters or experiment file is far smaller
MAX_DEPTH = 64  # nesting levels
MAX_KEYS = 10_000  # keys of one mapping
MAX_ITEMS = 100_000  # items of one list (an experiment's seeds list holds up to 100,000)
MAX_NODES = 200_000  # scalars, lists and mappings of a document, aliases not expanded
MAX_ALIASES = 1_000  # aliases (*name) of a document
MAX_CHARS = 65_536  # [characters] of one scalar, anchor or tag
MAX_EXPANDED = 1_000_000  # scalars, lists and mappings, aliases expanded
MAX_VALUES = MAX_EXPANDED  # the name before the event-stream limits

BOOL_TAG = 'tag:yaml.org,2002:bool'
INT_TAG = 'tag:yaml.org,2002:int'
FLOAT_TAG = 'tag:yaml.org,2002:float'
TIMESTAMP_TAG = 'tag:yaml.org,2002:timestamp'  # YAML 1.1 only: 2001-12-14 is a string in 1.2
VALUE_TAG = 'tag:yaml.org,2002:value'  # YAML 1.1's '=' key
REPLACED = (BOOL_TAG, INT_TAG, FLOAT_TAG, TIMESTAMP_TAG, VALUE_TAG)
BOOL_RE = re.compile(r'^(?:true|True|TRUE|false|False|FALSE)$')
INT_RE = re.compile(r'^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$')
FLOAT_RE = re.compile(r'^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?'
                      r'|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$')


class YamlError(ViscoverError, ValueError):
    """A YAML input cannot be read (one line naming the file)."""


class Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 core-schema booleans, integers and floats."""


Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in REPLACED]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Loader.add_implicit_resolver(BOOL_TAG, BOOL_RE, list('tTfF'))
Loader.add_implicit_resolver(INT_TAG, INT_RE, list('-+0123456789'))  # before floats: '5' is int
Loader.add_implicit_resolver(FLOAT_TAG, FLOAT_RE, list('-+.0123456789'))


def _construct_int(loader, node):
    text = loader.construct_scalar(node)
    if text.startswith('0o'):
        return int(text[2:], 8)
    if text.startswith('0x'):
        return int(text[2:], 16)
    return int(text, 10)


def _construct_float(loader, node):
    text = loader.construct_scalar(node).lower()
    if text.endswith('.inf'):
        return -math.inf if text.startswith('-') else math.inf
    if text == '.nan':
        return math.nan
    return float(text)


Loader.add_constructor(INT_TAG, _construct_int)
Loader.add_constructor(FLOAT_TAG, _construct_float)


class Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper that quotes every string which YAML 1.1 *or* 1.2 would read as
    something else, so that what viscover writes reads back the same through this module's
    Loader, through PyYAML's own (YAML 1.1) and through rcl's parameter parser (libyaml): a
    digest ``1234567e89012345`` or ``0123`` stays a string whichever reads it."""


Dumper.yaml_implicit_resolvers = {
    first: list(resolvers) for first, resolvers in yaml.SafeDumper.yaml_implicit_resolvers.items()}
Dumper.add_implicit_resolver(BOOL_TAG, BOOL_RE, list('tTfF'))
Dumper.add_implicit_resolver(INT_TAG, INT_RE, list('-+0123456789'))
Dumper.add_implicit_resolver(FLOAT_TAG, FLOAT_RE, list('-+.0123456789'))


def dump(doc, **kwargs):
    """Return ``doc`` as YAML text written with Dumper (keyword arguments as yaml.dump's)."""
    return yaml.dump(doc, Dumper=Dumper, **kwargs)


def problem(exc):
    """Return a one-line account of a YAML error, with its line and column when known."""
    mark = getattr(exc, 'problem_mark', None)
    text = getattr(exc, 'problem', None) or str(exc)
    context = getattr(exc, 'context', None)
    where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
    full = f'{text} ({context})' if context else f'{text}'
    return where + ' '.join(full.split())


def read_text(path, what='file'):
    """Return the text of a small UTF-8 file; raise YamlError naming it otherwise."""
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise YamlError(f'{path}: no such {what}') from None
    except OSError as exc:
        raise YamlError(f'{path}: cannot read the {what} ({exc.strerror})') from None
    if stat.S_ISDIR(st.st_mode):
        raise YamlError(f'{path}: is a folder, expected a {what}')
    if not stat.S_ISREG(st.st_mode):
        raise YamlError(f'{path}: is not a regular file, expected a {what}')
    if st.st_size > MAX_BYTES:
        raise YamlError(f'{path}: {st.st_size} bytes, more than a {what} may hold '
                        f'({MAX_BYTES} bytes)')
    try:
        with open(path, 'rb') as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise YamlError(f'{path}: cannot read the {what} ({exc.strerror})') from None
    if len(data) > MAX_BYTES:
        raise YamlError(f'{path}: more than {MAX_BYTES} bytes, more than a {what} may hold')
    nul = data.find(b'\0')
    if nul >= 0:
        raise YamlError(f'{path}: offset {nul}: binary data (NUL byte), expected YAML text')
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        raise YamlError(f'{path}: offset {exc.start}: not UTF-8 text (byte '
                        f'0x{data[exc.start]:02x})') from None


def check_size(doc, where):
    """Raise YamlError if ``doc`` nests deeper than MAX_DEPTH or holds over MAX_EXPANDED values.

    Counts values as if aliases were expanded, and stops as soon as a bound is passed (a
    recursive alias is infinitely deep).
    """
    stack = [(doc, 1)]
    count = 0
    while stack:
        obj, depth = stack.pop()
        count += 1
        if depth > MAX_DEPTH:
            raise YamlError(f'{where}: nested more than {MAX_DEPTH} levels deep')
        if count > MAX_EXPANDED:
            raise YamlError(f'{where}: holds more than {MAX_EXPANDED} values once its aliases '
                            f'are expanded (MAX_EXPANDED)')
        if isinstance(obj, dict):
            stack.extend((v, depth + 1) for kv in obj.items() for v in kv)
        elif isinstance(obj, list):
            stack.extend((v, depth + 1) for v in obj)


QUOTED_RE = re.compile(r"'(?:[^']|'')*'|\"(?:[^\"\\]|\\.)*\"|#[^\n]*")
FLOW_LIMIT = 10 * MAX_DEPTH  # nesting (or indentation) refused before PyYAML reads it


def _rough_depth(text):
    """Return a rough bound of the nesting in ``text``: the widest indentation (a block level
    takes a column at least), or how deep ``[`` and ``{`` nest outside quotes and comments."""
    indent = max((len(m) for m in re.findall(r'(?m)^[ \t-]*', text)), default=0)
    if indent > FLOW_LIMIT:
        return indent
    depth = deepest = 0
    for c in re.findall(r'[\[\]{}]', QUOTED_RE.sub('', text)):
        depth += 1 if c in '[{' else -1
        deepest = max(deepest, depth)
    return max(deepest, indent)


def _event_parsers():
    """Return the parser classes that read the event stream, fastest first: libyaml's C parser
    (when PyYAML was built with it) and PyYAML's own (whose messages a syntax error reports)."""
    fast = getattr(yaml, 'CSafeLoader', None) if getattr(yaml, '__with_libyaml__', False) \
        else None
    return (fast, Loader) if fast is not None else (Loader,)


def _at(event):
    mark = event.start_mark
    return f'line {mark.line + 1}, column {mark.column + 1}: '


def check_events(text, where, parser=Loader):
    """Read the event stream of ``text``; raise YamlError at the first limit crossed.

    One event at a time, no recursion and nothing built: the memory is one event and a stack
    of at most MAX_DEPTH counters, the time at most MAX_NODES events past the start. Returns
    the number of aliases the document holds. Syntax errors propagate as yaml.YAMLError.
    """
    def refuse(event, text):
        raise YamlError(f'{where}: {_at(event)}{text}')

    stack = []  # per open collection: [is_mapping, children so far]
    nodes = aliases = 0
    for event in yaml.parse(text, Loader=parser):
        if not isinstance(event, yaml.NodeEvent):
            if isinstance(event, yaml.CollectionEndEvent):
                stack.pop()
            continue
        nodes += 1
        if nodes > MAX_NODES:
            refuse(event, f'more than {MAX_NODES} values in the document (MAX_NODES)')
        for name in ('an anchor', 'a tag'):
            value = getattr(event, name.split()[1], None)
            if value is not None and len(value) > MAX_CHARS:
                refuse(event, f'{name} of {len(value)} characters, more than {MAX_CHARS} '
                              f'(MAX_CHARS)')
        if stack:
            top = stack[-1]
            top[1] += 1
            if top[0] and top[1] > 2 * MAX_KEYS:
                refuse(event, f'more than {MAX_KEYS} keys in one mapping (MAX_KEYS)')
            if not top[0] and top[1] > MAX_ITEMS:
                refuse(event, f'more than {MAX_ITEMS} items in one list (MAX_ITEMS)')
        if isinstance(event, yaml.ScalarEvent):
            if len(event.value) > MAX_CHARS:
                refuse(event, f'a value of {len(event.value)} characters, more than '
                              f'{MAX_CHARS} (MAX_CHARS)')
        elif isinstance(event, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                refuse(event, f'more than {MAX_ALIASES} aliases (MAX_ALIASES)')
        elif isinstance(event, yaml.CollectionStartEvent):
            if len(stack) >= MAX_DEPTH:
                refuse(event, f'nested more than {MAX_DEPTH} levels deep (MAX_DEPTH)')
            stack.append([isinstance(event, yaml.MappingStartEvent), 0])
    return aliases


def _check_limits(text, where):
    """Refuse nesting and sizes beyond the limits before anything recurses or is built.

    PyYAML's scanner reads a run of flow brackets or indents ahead in quadratic time, and its
    composer recurses: a 10,000-deep document would take seconds to fail with a RecursionError.
    So a rough count comes first, then the event stream is read (check_events) up to the first
    limit crossed. A syntax error that libyaml reports is read again by PyYAML's parser, so the
    message is the same with and without libyaml. Returns the document's count of aliases.
    """
    if _rough_depth(text) > FLOW_LIMIT:
        raise YamlError(f'{where}: nested more than {MAX_DEPTH} levels deep (MAX_DEPTH)')
    parsers = _event_parsers()
    for parser in parsers:
        try:
            return check_events(text, where, parser)
        except yaml.YAMLError:
            if parser is parsers[-1]:
                raise
    raise AssertionError('unreachable')


def loads(text, where):
    """Parse YAML text (YAML 1.2 numbers); raise YamlError naming ``where`` if it is not."""
    try:
        aliases = _check_limits(text, where)
        doc = yaml.load(text, Loader=Loader)
    except YamlError:
        raise
    except yaml.YAMLError as exc:
        raise YamlError(f'{where}: not valid YAML ({problem(exc)})') from None
    except RecursionError:
        raise YamlError(f'{where}: nested more than {MAX_DEPTH} levels deep') from None
    except ValueError as exc:  # a scalar the constructors refuse (e.g. a bad timestamp)
        raise YamlError(f'{where}: not valid YAML ({" ".join(str(exc).split())})') from None
    if aliases:  # without an alias the event stream has counted every value already
        check_size(doc, where)
    return doc


def load(path, what='file'):
    """Return the YAML document of a file; raise YamlError (one line) when it cannot be."""
    return loads(read_text(path, what), path)


def scalar(text):
    """Return ``text`` read as one YAML 1.2 value, or ``text`` itself if it is not YAML or
    crosses a limit (the parameter's own check then says what is wrong with it)."""
    try:
        return loads(text, 'value')
    except YamlError:
        return text
