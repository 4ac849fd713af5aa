"""Reading the YAML files a user hands viscover: bounded, one-line errors, YAML 1.2 numbers.

Parameter files, experiment files, ``scene.yaml`` and ``map.yaml`` are read through here. A
file must be a regular file of at most MAX_BYTES, UTF-8 text (a BOM is allowed), valid YAML,
nested at most MAX_DEPTH levels and holding at most MAX_VALUES values once aliases are expanded
(so neither a 10,000-deep nesting nor a "billion laughs" alias bomb can exhaust the stack or the
memory); anything else is a YamlError of one line naming the file and, where it applies, the
line and column or byte offset.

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
MAX_VALUES = 1_000_000  # scalars, lists and mappings, aliases expanded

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
    """Raise YamlError if ``doc`` nests deeper than MAX_DEPTH or holds over MAX_VALUES values.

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
        if count > MAX_VALUES:
            raise YamlError(f'{where}: holds more than {MAX_VALUES} values (aliases '
                            f'expanded)')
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


def _check_depth(text, where):
    """Refuse nesting beyond MAX_DEPTH before anything recurses.

    PyYAML's scanner reads a run of flow brackets or indents ahead in quadratic time, and its
    composer recurses: a 10,000-deep document would take seconds to fail with a RecursionError.
    So a rough count comes first, then the event stream (one event at a time, no recursion) is
    read up to the first level too deep.
    """
    if _rough_depth(text) > FLOW_LIMIT:
        raise YamlError(f'{where}: nested more than {MAX_DEPTH} levels deep')
    depth = 0
    for event in yaml.parse(text, Loader=Loader):
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise YamlError(f'{where}: nested more than {MAX_DEPTH} levels deep')
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            depth -= 1


def loads(text, where):
    """Parse YAML text (YAML 1.2 numbers); raise YamlError naming ``where`` if it is not."""
    try:
        _check_depth(text, where)
        doc = yaml.load(text, Loader=Loader)
    except YamlError:
        raise
    except yaml.YAMLError as exc:
        raise YamlError(f'{where}: not valid YAML ({problem(exc)})') from None
    except RecursionError:
        raise YamlError(f'{where}: nested more than {MAX_DEPTH} levels deep') from None
    except ValueError as exc:  # a scalar the constructors refuse (e.g. a bad timestamp)
        raise YamlError(f'{where}: not valid YAML ({" ".join(str(exc).split())})') from None
    check_size(doc, where)
    return doc


def load(path, what='file'):
    """Return the YAML document of a file; raise YamlError (one line) when it cannot be."""
    return loads(read_text(path, what), path)


def scalar(text):
    """Return ``text`` read as one YAML 1.2 value, or ``text`` itself if it is not YAML."""
    try:
        value = yaml.load(text, Loader=Loader)
    except (yaml.YAMLError, RecursionError, ValueError):
        return text
    try:
        check_size(value, 'value')
    except YamlError:
        return text
    return value
