"""The point cloud reader: PLY and PCD files, headers checked before open3d reads them.

open3d trusts a header (a declared count larger than the file, a PCD field with COUNT 0) and
reads a malformed ASCII row silently, so headers are checked here against the file's size and
ASCII bodies are parsed here, strictly; binary bodies are left to open3d once the header holds.
"""

from pathlib import Path

import numpy as np

from viscover_ros.scene.bounded import no_control_bytes, parse_floats, read_bytes
from viscover_ros.scene.reconstruction import Reconstruction
from viscover_ros.util.errors import SceneFormatError


def _check_ply_header(path, data):
    """Check a PLY header's declared vertex count against the file size before open3d reads it.

    Return (format, vertices, the vertex properties' names in order or None when one is a list,
    whether the vertices are the first element, the line number of end_header).
    """
    end = data.find(b'end_header')
    if not data.startswith(b'ply') or end < 0:
        raise SceneFormatError(f'{path}: offset 0: not a PLY file (no "ply ... end_header")')
    try:
        header = data[:end].decode('ascii').split('\n')
    except UnicodeDecodeError as exc:
        raise SceneFormatError(f'{path}: offset {exc.start}: non-ASCII byte in PLY header') \
            from None
    sizes = {'char': 1, 'uchar': 1, 'int8': 1, 'uint8': 1, 'short': 2, 'ushort': 2, 'int16': 2,
             'uint16': 2, 'int': 4, 'uint': 4, 'int32': 4, 'uint32': 4, 'float': 4,
             'float32': 4, 'double': 8, 'float64': 8}
    fmt, vertices, stride, element, props = None, None, 0, None, []
    first_element = None
    for number, line in enumerate(header, start=1):
        f = line.split()
        if not f:
            continue
        if f[0] == 'format' and len(f) >= 2:
            fmt = f[1]
        elif f[0] == 'element' and len(f) == 3:
            element = f[1]
            first_element = first_element or element
            if element == 'vertex':
                try:
                    vertices = int(f[2])
                except ValueError:
                    raise SceneFormatError(
                        f'{path}: line {number}: vertex count {f[2]!r} is not an integer') \
                        from None
                if vertices < 0:
                    raise SceneFormatError(f'{path}: line {number}: negative vertex count')
        elif f[0] == 'property' and element == 'vertex':
            if len(f) >= 3 and f[1] == 'list':
                stride = None
            elif len(f) >= 3:
                if f[1] not in sizes:
                    raise SceneFormatError(
                        f'{path}: line {number}: unknown PLY property type {f[1]!r}')
                if stride is not None:
                    stride += sizes[f[1]]
                props.append(f[-1])
    if fmt not in ('ascii', 'binary_little_endian', 'binary_big_endian'):
        raise SceneFormatError(f'{path}: PLY header: unknown or missing format {fmt!r}')
    if not vertices:
        raise SceneFormatError(f'{path}: PLY header declares no vertices')
    if not {'x', 'y', 'z'} <= set(props):
        raise SceneFormatError(f'{path}: PLY vertices lack x, y, z properties')
    body = len(data) - end - len(b'end_header\n')
    least = vertices * (stride if (fmt != 'ascii' and stride) else 6)
    if least > body:
        raise SceneFormatError(
            f'{path}: PLY header declares {vertices} vertices, which need at least {least} '
            f'bytes; the file holds {body} after the header (truncated?)')
    return (fmt, vertices, props if stride is not None else None, first_element == 'vertex',
            len(header))


PCD_SIZES = {'I': (1, 2, 4, 8), 'U': (1, 2, 4, 8), 'F': (4, 8)}  # bytes per value by TYPE
PCD_DATA = ('ascii', 'binary', 'binary_compressed')
PCD_KEYS = ('VERSION', 'FIELDS', 'SIZE', 'TYPE', 'COUNT', 'WIDTH', 'HEIGHT', 'VIEWPOINT',
            'POINTS', 'DATA')


def _check_pcd_header(path, data):
    """Check a PCD header before open3d reads it: open3d trusts the header (a field with
    COUNT 0, say, crashes it), so its fields, sizes, types, counts, dimensions and encoding must
    agree, x y z must be among the fields, and the declared points must fit in the file."""
    head = {}
    end = 0  # offset just past the line being read
    for number, line in enumerate(data[:4096].split(b'\n'), start=1):
        end += len(line) + 1
        f = line.split()
        if not f or f[0].startswith(b'#'):
            continue
        bad = [c for c in line if not (32 <= c < 127 or c in b'\t\r')]
        if bad:
            raise SceneFormatError(f'{path}: line {number}: byte 0x{bad[0]:02x} in PCD header, '
                                   f'expected printable ASCII')
        key, values = f[0].decode('ascii'), [v.decode('ascii') for v in f[1:]]
        if key not in PCD_KEYS:
            if not head:
                raise SceneFormatError(f'{path}: offset 0: not a PCD file (no POINTS line)')
            raise SceneFormatError(f'{path}: line {number}: unknown PCD header entry '
                                   f'{key[:20]!r}')
        head[key] = (number, values)
        if key == 'DATA':
            break
    if 'POINTS' not in head:
        raise SceneFormatError(f'{path}: offset 0: not a PCD file (no POINTS line)')
    for key in ('FIELDS', 'SIZE', 'TYPE', 'WIDTH', 'HEIGHT', 'DATA'):
        if key not in head:
            raise SceneFormatError(f'{path}: PCD header has no {key} line')

    def ints(key, lo):
        number, values = head[key]
        try:
            out = [int(v) for v in values]
        except ValueError:
            out = []
        if not out or min(out) < lo:
            raise SceneFormatError(f'{path}: line {number}: PCD {key} needs integers >= {lo}, '
                                   f'found {" ".join(values)[:60]!r}')
        return out

    fields = head['FIELDS'][1]
    sizes = ints('SIZE', 1)
    types = head['TYPE'][1]
    counts = ints('COUNT', 1) if 'COUNT' in head else [1] * len(fields)
    if not len(fields) == len(sizes) == len(types) == len(counts):
        raise SceneFormatError(f'{path}: line {head["SIZE"][0]}: PCD FIELDS, SIZE, TYPE and '
                               f'COUNT list different numbers of entries')
    for name, size, kind in zip(fields, sizes, types):
        if size not in PCD_SIZES.get(kind, ()):
            raise SceneFormatError(f'{path}: line {head["TYPE"][0]}: PCD field {name[:20]!r} '
                                   f'has TYPE {kind[:10]!r} and SIZE {size}, not a valid pair')
    if not {'x', 'y', 'z'} <= set(fields):
        raise SceneFormatError(f'{path}: line {head["FIELDS"][0]}: PCD fields lack x, y, z')
    points = ints('POINTS', 0)[0]
    if points == 0:
        raise SceneFormatError(f'{path}: PCD header declares no points')
    width, height = ints('WIDTH', 1)[0], ints('HEIGHT', 1)[0]
    if width * height != points:
        raise SceneFormatError(f'{path}: line {head["POINTS"][0]}: PCD WIDTH x HEIGHT = '
                               f'{width * height}, but POINTS = {points}')
    number, encoding = head['DATA']
    if len(encoding) != 1 or encoding[0] not in PCD_DATA:
        raise SceneFormatError(f'{path}: line {number}: PCD DATA must be one of '
                               f'{", ".join(PCD_DATA)}')
    if points * 6 > len(data):
        raise SceneFormatError(
            f'{path}: PCD header declares {points} points but the file has only {len(data)} '
            f'bytes (truncated?)')
    return encoding[0], fields, counts, points, number, end


def _ascii_rows(path, data, start, line, rows, width, what, exact):
    """Parse ``rows`` lines of ``width`` numbers from data[start:], the first being ``line``.

    open3d's ASCII readers take a malformed row silently (uninitialised or shifted values),
    so ASCII bodies are read here. exact: no further (non-blank) row may follow.
    Returns (rows, width) float64.
    """
    no_control_bytes(path, data[start:], start)
    try:
        text = data[start:].decode('ascii')
    except UnicodeDecodeError as exc:
        raise SceneFormatError(f'{path}: offset {start + exc.start}: non-ASCII byte in the '
                               f'{what} data') from None
    lines = text.split('\n')
    tokens, got, k, last = [], 0, 0, line - 1
    while got < rows and k < len(lines):
        fields = lines[k].split()
        if fields:
            if len(fields) != width:
                raise SceneFormatError(f'{path}: line {line + k}: expected {width} values for '
                                       f'{what} {got}, found {len(fields)}')
            tokens.extend(fields)
            got, last = got + 1, line + k
        k += 1
    if got < rows:
        raise SceneFormatError(f'{path}: line {last}: the header declares {rows} {what}s, the '
                               f'file holds {got} (truncated?)')
    if exact and any(rest.strip() for rest in lines[k:]):
        extra = next(j for j in range(k, len(lines)) if lines[j].strip())
        raise SceneFormatError(f"{path}: line {line + extra}: more {what}s than the header's "
                               f'{rows}')
    first = line
    return parse_floats(path, tokens, lambda i: first + _row_line(lines, i // width)).reshape(rows,
                                                                                       width)


def _row_line(lines, row):
    """Return the offset (in lines) of the row-th non-blank line."""
    seen = -1
    for k, text in enumerate(lines):
        if text.split():
            seen += 1
            if seen == row:
                return k
    return len(lines) - 1


def read_point_cloud(path):
    """Read a PLY or PCD point cloud; return a Reconstruction without cameras.

    ASCII bodies are parsed here, strictly; binary ones by open3d, after the header checks.
    """
    import open3d as o3d  # heavy; loaded only when a point cloud is read

    path = Path(path)
    data = read_bytes(path)
    if not data.strip():
        raise SceneFormatError(f'{path}: empty file')
    points = None
    if path.suffix.lower() == '.ply':
        fmt, vertices, props, vertex_first, end_line = _check_ply_header(path, data)
        if fmt == 'ascii' and props is not None and vertex_first:
            start = data.find(b'end_header')
            start = data.find(b'\n', start) + 1 if b'\n' in data[start:] else len(data)
            rows = _ascii_rows(path, data, start, end_line + 1, vertices, len(props), 'vertex',
                               False)
            points = rows[:, [props.index('x'), props.index('y'), props.index('z')]]
    else:
        encoding, fields, counts, n, data_line, start = _check_pcd_header(path, data)
        if encoding == 'ascii':
            rows = _ascii_rows(path, data, start, data_line + 1, n, sum(counts), 'point', True)
            offset = np.concatenate([[0], np.cumsum(counts)])
            points = rows[:, [offset[fields.index(c)] for c in 'xyz']]
    if points is None:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.io.read_point_cloud(str(path))
        points = np.asarray(cloud.points, dtype=np.float64)
    if len(points) == 0:
        raise SceneFormatError(f'{path}: no points could be read (malformed file?)')
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if len(bad):
        raise SceneFormatError(f'{path}: point {int(bad[0])}: non-finite coordinates')
    return Reconstruction(points.copy(), None, str(path))
