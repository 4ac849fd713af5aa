"""Readers of reconstructions (BAL, PLY/PCD, COLMAP) and the scene bundle's reader and writer.

Every reader raises SceneFormatError with one line that names the file, the line or byte offset
where it applies, and what is wrong. Declared counts are checked against the file's size before
anything is allocated, so a forged header cannot exhaust memory.
"""

import bz2
from dataclasses import dataclass
import math
from pathlib import Path
import re
import stat
import tokenize

import numpy as np
from scipy.spatial.transform import Rotation
import yaml

from viscover_ros.core.grid import FREE, MAX_VOXELS, OccupancyGrid, OCCUPIED, UNKNOWN, VoxelGrid
from viscover_ros.util import atomic, outputs, yamlio
from viscover_ros.util.errors import SceneError, SceneFormatError

MAX_DECOMPRESSED = 8 * 2**30  # refuse .bz2 inputs that inflate beyond this [bytes]
MIN_OBS_LINE = 8  # bytes of the shortest BAL observation line, '0 0 0 0\n'
MIN_VALUE = 2  # bytes of the shortest BAL parameter, '0\n'
BUNDLE_FILES = ('points.npy', 'scene.yaml', 'map.pgm', 'map.yaml')
PGM_FREE = 254  # map_saver's pixel values
PGM_OCCUPIED = 0
PGM_UNKNOWN = 205
# map_server's trinary thresholds for map_saver's pixels (ROS 1 map_saver, nav2 PR #5278): with
# 0.25 the unknown grey 205 (occupancy (255 - 205) / 255 = 0.196) would load back as free
FREE_THRESH = 0.196
OCCUPIED_THRESH = 0.65


@dataclass
class Cameras:
    """The cameras of a reconstruction, in the reconstruction's frame.

    centres: (C, 3) float64; up: (C, 3) unit image-up axes; forward: (C, 3) unit optical axes.
    """

    centres: np.ndarray
    up: np.ndarray
    forward: np.ndarray

    def __len__(self):
        return len(self.centres)

    def as_array(self):
        """Return (C, 9) float64: centre, up, forward."""
        return np.hstack([self.centres, self.up, self.forward])

    @classmethod
    def from_array(cls, arr):
        """Build from the (C, 9) layout of ``as_array``."""
        arr = np.asarray(arr, dtype=np.float64).reshape(-1, 9)
        return cls(arr[:, 0:3].copy(), arr[:, 3:6].copy(), arr[:, 6:9].copy())

    def transformed(self, rotation, scale, translation):
        """Return the cameras under x -> scale * rotation @ x + translation."""
        return Cameras(scale * self.centres @ rotation.T + translation,
                       self.up @ rotation.T, self.forward @ rotation.T)


@dataclass
class Reconstruction:
    """Points and (optionally) cameras as read from a file. points: (N, 3) float64."""

    points: np.ndarray
    cameras: Cameras | None
    source: str


def _read_bz2(path, f):
    """Return the decompressed bytes of an open .bz2 file: every stream of it, in order.

    bzcat reads concatenated streams and parallel compressors (pbzip2, lbzip2) write them, so a
    file may hold several; what follows the last stream must be another stream.
    """
    out = bytearray()
    dec = bz2.BZ2Decompressor()
    streams = fed = offset = 0  # streams ended; bytes fed to the current one; file offset
    while True:
        chunk = f.read(1 << 20)
        if not chunk:
            break
        while chunk:
            try:
                out += dec.decompress(chunk)
            except OSError:
                if streams:
                    raise SceneFormatError(f'{path}: offset {offset}: data after bz2 stream '
                                           f'{streams} is not a bz2 stream') from None
                raise
            if len(out) > MAX_DECOMPRESSED:
                raise SceneFormatError(
                    f'{path}: decompresses to more than {MAX_DECOMPRESSED} bytes')
            if dec.eof:
                rest = dec.unused_data
                offset += fed + len(chunk) - len(rest)
                streams += 1
                dec, fed, chunk = bz2.BZ2Decompressor(), 0, rest
            else:
                fed += len(chunk)
                chunk = b''
    if fed or not streams:
        raise SceneFormatError(f'{path}: truncated bz2 stream' +
                               (f' (stream {streams + 1}, from offset {offset})' if streams
                                else ''))
    return bytes(out)


def _read_bytes(path):
    path = Path(path)
    try:
        st = path.stat()
        if stat.S_ISDIR(st.st_mode):
            raise SceneFormatError(f'{path}: is a folder, expected a file')
        if not stat.S_ISREG(st.st_mode):
            raise SceneFormatError(f'{path}: is not a regular file')
        with open(path, 'rb') as f:
            if path.suffix == '.bz2':
                return _read_bz2(path, f)
            return f.read()
    except FileNotFoundError:
        raise SceneFormatError(f'{path}: no such file') from None
    except IsADirectoryError:
        raise SceneFormatError(f'{path}: is a folder, expected a file') from None
    except NotADirectoryError:
        raise SceneFormatError(f'{path}: a component of the path is not a folder') from None
    except PermissionError as exc:
        raise SceneFormatError(f'{path}: cannot read: {exc.strerror}') from None
    except OSError as exc:
        if path.suffix != '.bz2' or exc.errno is not None:
            raise SceneFormatError(f'{path}: cannot read: {exc.strerror or exc}') from None
        raise SceneFormatError(f'{path}: not a valid bz2 file ({exc})') from None


# ASCII control bytes a text format never holds (not tab, LF, VT, FF, CR): Python's str.split
# and float() take 0x1c-0x1f for whitespace, so '\x1c.25' would be read as 0.25 where PCL, COLMAP
# and the BAL tools refuse the token
_CONTROL = re.compile(rb'[\x00-\x08\x0e-\x1f\x7f]')


def _no_control_bytes(path, data, offset=0):
    """Raise SceneFormatError at the first ASCII control byte of ``data`` (bytes) that a text
    format never holds; ``offset``: where ``data`` starts in the file."""
    bad = _CONTROL.search(data)
    if bad is not None:
        at = offset + bad.start()
        raise SceneFormatError(f'{path}: offset {at}: control byte 0x{data[bad.start()]:02x} '
                               f'in text')


def _decode_text(path, data):
    if not data.strip():
        raise SceneFormatError(f'{path}: empty file')
    nul = data.find(b'\0')
    if nul >= 0:
        raise SceneFormatError(f'{path}: offset {nul}: binary data (NUL byte), expected text')
    _no_control_bytes(path, data)
    try:
        return data.decode('ascii')
    except UnicodeDecodeError as exc:
        raise SceneFormatError(
            f'{path}: offset {exc.start}: binary data (byte 0x{data[exc.start]:02x}), '
            f'expected ASCII text') from None


def _floats(path, tokens, lines_of):
    """Parse tokens (list of str) as finite float64; ``lines_of(i)`` gives token i's line."""
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        for i, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                raise SceneFormatError(
                    f'{path}: line {lines_of(i)}: {tok[:40]!r} is not a number') from None
        raise
    bad = np.flatnonzero(~np.isfinite(values))
    if len(bad):
        i = int(bad[0])
        raise SceneFormatError(
            f'{path}: line {lines_of(i)}: non-finite value {tokens[i][:40]!r}')
    return values


def read_bal(path):
    """Read a BAL problem (``problem-*-pre.txt`` or ``.txt.bz2``).

    Returns a Reconstruction with the points (the last 3 * num_points numbers) and the cameras:
    centre C = -R^T t (R from the Rodrigues vector), image-up R^T (0, 1, 0), optical axis
    R^T (0, 0, -1) (BAL cameras look along their -z axis).
    """
    path = Path(path)
    text = _decode_text(path, _read_bytes(path))
    lines = text.split('\n')
    header = lines[0].split()
    if len(header) != 3:
        raise SceneFormatError(
            f'{path}: line 1: expected "num_cameras num_points num_observations", '
            f'found {len(header)} fields')
    try:
        nc, npt, nobs = (int(h) for h in header)
    except ValueError:
        raise SceneFormatError(
            f'{path}: line 1: header counts must be integers, found {lines[0][:60]!r}') from None
    if nc < 0 or npt < 0 or nobs < 0:
        raise SceneFormatError(f'{path}: line 1: negative count in header')
    if npt == 0:
        raise SceneFormatError(f'{path}: line 1: the header declares no points')
    need = 9 * nc + 3 * npt
    least = len(lines[0]) + 1 + MIN_OBS_LINE * nobs + MIN_VALUE * need - 1
    if least > len(text):
        raise SceneFormatError(
            f'{path}: line 1: the header declares {nc} cameras, {npt} points and {nobs} '
            f'observations, which need at least {least} bytes; the file has {len(text)} '
            f'(truncated, or counts that disagree with the content)')
    if len(lines) < 1 + nobs:
        raise SceneFormatError(
            f'{path}: line {len(lines)}: expected {nobs} observation lines after the header, '
            f'found {len(lines) - 1} (truncated?)')
    obs_tokens = []
    for i in range(1, 1 + nobs):
        fields = lines[i].split()
        if len(fields) != 4:
            raise SceneFormatError(
                f'{path}: line {i + 1}: expected an observation "camera point x y", '
                f'found {len(fields)} fields (counts disagree with the content?)')
        obs_tokens.extend(fields)
    if nobs:
        obs = _floats(path, obs_tokens, lambda k: 2 + k // 4).reshape(nobs, 4)
        idx = obs[:, :2]
        if np.any(idx != np.round(idx)) or np.any(idx < 0) or np.any(obs[:, 0] >= nc) \
                or np.any(obs[:, 1] >= npt):
            bad = int(np.flatnonzero((idx != np.round(idx)).any(1) | (idx < 0).any(1)
                                     | (obs[:, 0] >= nc) | (obs[:, 1] >= npt))[0])
            raise SceneFormatError(
                f'{path}: line {bad + 2}: observation refers to camera {obs[bad, 0]:g} / point '
                f'{obs[bad, 1]:g}, outside the {nc} cameras and {npt} points of the header')
    tail = lines[1 + nobs:]
    tokens = []
    token_line = []
    for j, line in enumerate(tail):
        fields = line.split()
        tokens.extend(fields)
        token_line.extend([2 + nobs + j] * len(fields))
    if len(tokens) < need:
        last = token_line[-1] if token_line else 1 + nobs  # the last line holding a value
        raise SceneFormatError(
            f'{path}: line {last}: expected {need} camera and point values after the '
            f'observations (9 x {nc} + 3 x {npt}), found {len(tokens)} (truncated?)')
    if len(tokens) > need:
        raise SceneFormatError(
            f'{path}: line {token_line[need]}: {len(tokens) - need} values beyond the '
            f'{nc} cameras and {npt} points of the header (counts disagree with the content)')
    values = _floats(path, tokens, lambda k: token_line[k])
    cam = values[:9 * nc].reshape(nc, 9)
    points = values[9 * nc:].reshape(npt, 3)
    cameras = None
    if nc:
        rot = Rotation.from_rotvec(cam[:, 0:3]).as_matrix()  # (C, 3, 3) world -> camera
        rt = np.transpose(rot, (0, 2, 1))
        centres = -np.einsum('nij,nj->ni', rt, cam[:, 3:6])
        bad = np.flatnonzero(~np.isfinite(np.hstack([centres, rt.reshape(nc, 9)])).all(axis=1))
        if len(bad):  # finite but huge values overflow in the rotation or the centre
            i = int(bad[0])
            raise SceneFormatError(
                f'{path}: line {token_line[9 * i]}: camera {i}: rotation or translation too '
                f'large (the centre overflows)')
        cameras = Cameras(centres, rt[:, :, 1].copy(), -rt[:, :, 2].copy())
    return Reconstruction(points, cameras, str(path))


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
    _no_control_bytes(path, data[start:], start)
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
    return _floats(path, tokens, lambda i: first + _row_line(lines, i // width)).reshape(rows,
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
    data = _read_bytes(path)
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


def read_colmap(path):
    """Read COLMAP ``points3D.txt``; cameras come from ``images.txt`` beside it when present.

    COLMAP stores world-to-camera quaternions (QW, QX, QY, QZ) and translations; its cameras look
    along +z with image y down, so the image-up axis is R^T (0, -1, 0).
    """
    path = Path(path)
    text = _decode_text(path, _read_bytes(path))
    coords, where = [], []
    for number, line in enumerate(text.split('\n'), start=1):
        s = line.strip()
        if not s or s.startswith('#'):
            continue
        f = s.split()
        if len(f) < 8:
            raise SceneFormatError(
                f'{path}: line {number}: expected "POINT3D_ID X Y Z R G B ERROR TRACK[]", '
                f'found {len(f)} fields')
        coords.extend(f[1:4])
        where.append(number)
    if not coords:
        raise SceneFormatError(f'{path}: no points')
    points = _floats(path, coords, lambda k: where[k // 3]).reshape(-1, 3)
    cameras = None
    images = path.with_name('images.txt')
    if images.exists():
        cameras = _read_colmap_images(images)
    return Reconstruction(points, cameras, str(path))


def _read_colmap_images(path):
    text = _decode_text(path, _read_bytes(path))
    rows, where = [], []
    lines = [(n, s.strip()) for n, s in enumerate(text.split('\n'), start=1)]
    lines = [(n, s) for n, s in lines if not s.startswith('#')]
    # images.txt alternates an image line and its (possibly empty) 2D points line
    for k in range(0, len(lines), 2):
        number, s = lines[k]
        if not s:
            continue
        f = s.split()
        if len(f) < 10:
            raise SceneFormatError(
                f'{path}: line {number}: expected "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"')
        rows.extend(f[1:8])
        where.append(number)
    if not rows:
        return None
    v = _floats(path, rows, lambda k: where[k // 7]).reshape(-1, 7)
    quat = v[:, [1, 2, 3, 0]]  # scipy wants (x, y, z, w)
    if np.any(np.linalg.norm(quat, axis=1) < 1e-12):
        raise SceneFormatError(f'{path}: an image has a zero quaternion')
    rt = np.transpose(Rotation.from_quat(quat).as_matrix(), (0, 2, 1))
    centres = -np.einsum('nij,nj->ni', rt, v[:, 4:7])
    return Cameras(centres, -rt[:, :, 1].copy(), rt[:, :, 2].copy())


READERS = {'.txt': 'bal_or_colmap', '.bz2': 'bal', '.ply': 'cloud', '.pcd': 'cloud'}


def read_reconstruction(path):
    """Read any supported input, chosen by its extension; raise SceneFormatError otherwise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.bz2' and path.stem.lower().endswith('.txt'):
        return read_bal(path)
    if suffix == '.txt':
        if path.name == 'points3D.txt':
            return read_colmap(path)
        return read_bal(path)
    if suffix in ('.ply', '.pcd'):
        return read_point_cloud(path)
    raise SceneFormatError(
        f'{path}: unknown extension {path.suffix!r} (expected .txt or .txt.bz2 for BAL, '
        f'points3D.txt for COLMAP, .ply or .pcd)')


# ----------------------------------------------------------------------------- scene bundle

def write_pgm(path_or_none, image):
    """Return (and optionally write) a binary PGM (P5) of an (H, W) uint8 image."""
    h, w = image.shape
    data = f'P5\n{w} {h}\n255\n'.encode('ascii') + np.ascontiguousarray(image, np.uint8).tobytes()
    if path_or_none is not None:
        atomic.write_bytes(path_or_none, data)
    return data


def read_pgm(path):
    """Read a binary (P5) or ASCII (P2) PGM; return (H, W) uint8 and the max value."""
    path = Path(path)
    data = _read_bytes(path)
    tokens, pos = [], 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if pos < len(data) and data[pos:pos + 1] == b'#':
            while pos < len(data) and data[pos:pos + 1] != b'\n':
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        if start == pos:
            raise SceneFormatError(f'{path}: offset {pos}: truncated PGM header')
        tokens.append(data[start:pos])
    magic = tokens[0]
    try:
        w, h, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise SceneFormatError(f'{path}: offset 0: malformed PGM header') from None
    if magic not in (b'P5', b'P2') or w <= 0 or h <= 0 or not 0 < maxval < 256:
        raise SceneFormatError(f'{path}: offset 0: not an 8-bit PGM (magic {magic!r})')
    if magic == b'P5':
        body = data[pos + 1:]
        if len(body) < w * h:
            raise SceneFormatError(
                f'{path}: offset {pos + 1 + len(body)}: PGM holds {len(body)} pixels of {w * h}')
        img = np.frombuffer(body[:w * h], dtype=np.uint8).reshape(h, w)
    else:
        vals = data[pos:].split()
        if len(vals) < w * h:
            raise SceneFormatError(f'{path}: PGM holds {len(vals)} pixels of {w * h}')
        try:
            img = np.array([int(v) for v in vals[:w * h]], dtype=np.int64)
        except ValueError:
            raise SceneFormatError(f'{path}: ASCII PGM pixels must be integers') from None
        img = img.clip(0, 255).astype(np.uint8).reshape(h, w)
    return img, maxval


def occupancy_to_image(occ):
    """Return the map_saver image (H, W) uint8 of an OccupancyGrid (row 0 is the top, max y)."""
    img = np.full(occ.cells.shape, PGM_UNKNOWN, dtype=np.uint8)
    img[occ.cells == FREE] = PGM_FREE
    img[occ.cells == OCCUPIED] = PGM_OCCUPIED
    return np.flipud(img.T)


def image_to_occupancy(img, origin, resolution, negate=0, occupied_thresh=OCCUPIED_THRESH,
                       free_thresh=FREE_THRESH):
    """Return an OccupancyGrid from a map_server image in trinary mode."""
    p = img.astype(np.float64) / 255.0
    occ_prob = p if negate else 1.0 - p
    cells = np.full(img.shape, UNKNOWN, dtype=np.int8)
    cells[occ_prob > occupied_thresh] = OCCUPIED
    cells[occ_prob < free_thresh] = FREE
    return OccupancyGrid(np.flipud(cells).T.copy(), (float(origin[0]), float(origin[1])),
                         float(resolution))


def map_yaml(occ, image='map.pgm'):
    """Return the map_server YAML document of an OccupancyGrid."""
    return {'image': image, 'mode': 'trinary', 'resolution': float(occ.resolution),
            'origin': [float(occ.origin[0]), float(occ.origin[1]), 0.0], 'negate': 0,
            'occupied_thresh': OCCUPIED_THRESH, 'free_thresh': FREE_THRESH}


def write_bundle(out, points, grid, occupancy, meta, cameras=None, force=False):
    """Write a scene bundle folder atomically: nothing half-written is ever left at ``out``.

    points: (N, 3) float64 [m]; grid: VoxelGrid; occupancy: OccupancyGrid; meta: dict merged into
    scene.yaml (must hold ``metres_per_unit`` and ``source``); cameras: Cameras or None. An
    existing ``out`` is replaced only when it is a previous bundle (core.outputs) or ``force``.
    """
    out = Path(out)
    doc = {**grid.to_dict(), **meta, 'points': int(len(points)),
           'cameras': 0 if cameras is None else int(len(cameras))}
    with atomic.folder(out, 'scene', outputs.replace_check('scene', force)) as tmp:
        np.save(tmp / 'points.npy', np.ascontiguousarray(points, dtype=np.float64),
                allow_pickle=False)
        if cameras is not None:
            np.save(tmp / 'cameras.npy', cameras.as_array(), allow_pickle=False)
        (tmp / 'scene.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))
        (tmp / 'map.pgm').write_bytes(write_pgm(None, occupancy_to_image(occupancy)))
        (tmp / 'map.yaml').write_text(yaml.safe_dump(map_yaml(occupancy), sort_keys=False))


NPY_ERRORS = (ValueError, OSError, SyntaxError, TypeError, tokenize.TokenError)


def _load_npy(path, ncols):
    try:
        with open(path, 'rb') as f:
            version = np.lib.format.read_magic(f)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read(f)
    except FileNotFoundError:
        raise SceneFormatError(f'{path}: missing') from None
    except NPY_ERRORS as exc:  # numpy parses the header with tokenize and ast
        raise SceneFormatError(f'{path}: not a .npy array ({" ".join(str(exc).split())})') \
            from None
    if len(shape) != 2 or shape[1] != ncols or dtype.kind != 'f':
        raise SceneFormatError(f'{path}: expected an (N, {ncols}) float array, found {shape} '
                               f'{dtype}')
    need = shape[0] * shape[1] * dtype.itemsize
    if path.stat().st_size < need:
        raise SceneFormatError(f'{path}: truncated: holds fewer than {shape[0]} rows')
    try:
        arr = np.load(path, allow_pickle=False)
    except NPY_ERRORS as exc:
        raise SceneFormatError(f'{path}: cannot load ({" ".join(str(exc).split())})') from None
    arr = np.asarray(arr, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if len(bad):
        raise SceneFormatError(f'{path}: row {int(bad[0])}: non-finite values')
    return arr


def _number(where, field, value, positive=False):
    """Return ``value`` as a finite float, or raise naming the file and field."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or (positive and not value > 0):
        want = 'a positive finite number' if positive else 'a finite number'
        raise SceneFormatError(f'{where}: {field}: expected {want}, found {value!r}'[:300])
    return float(value)


def _numbers(where, field, value, n):
    if not isinstance(value, list) or len(value) != n:
        raise SceneFormatError(f'{where}: {field}: expected a list of {n} numbers, found '
                               f'{value!r}'[:300])
    return [_number(where, f'{field}[{i}]', v) for i, v in enumerate(value)]


def _count(where, field, value, least):
    """Return ``value`` as an int >= least (integral floats such as 22.0 are integers)."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise SceneFormatError(f'{where}: {field}: expected an integer >= {least}, found '
                               f'{value!r}'[:300])
    return value


def _yaml_mapping(path, what):
    try:
        doc = yamlio.load(path, what)
    except yamlio.YamlError as exc:
        raise SceneFormatError(str(exc)) from None
    if not isinstance(doc, dict):
        raise SceneFormatError(f'{path}: expected a mapping, found {type(doc).__name__}')
    return doc


def read_bundle_parts(folder):
    """Read and check a scene bundle folder; return (points, grid, occupancy, meta, cameras).

    Every contradiction is a SceneFormatError of one line naming the file and the field: dims
    that are not positive integers or whose voxel count is too large, non-finite or non-positive
    sizes, a point outside the voxel grid, a point or camera count in scene.yaml that the arrays
    do not have, an occupancy grid whose size, resolution or origin is not the voxel grid's,
    camera axes that are not unit vectors.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SceneFormatError(f'{folder}: no such scene bundle folder')
    for name in BUNDLE_FILES:
        if not (folder / name).is_file():
            raise SceneFormatError(f'{folder / name}: missing (not a scene bundle?)')
    sy = folder / 'scene.yaml'
    meta = _yaml_mapping(sy, 'scene.yaml')
    for key in ('voxel_size', 'origin', 'dims', 'metres_per_unit', 'source'):
        if key not in meta:
            raise SceneFormatError(f'{sy}: missing key {key!r}')
    size = _number(sy, 'voxel_size', meta['voxel_size'], positive=True)
    origin = _numbers(sy, 'origin', meta['origin'], 3)
    if not isinstance(meta['dims'], list) or len(meta['dims']) != 3:
        raise SceneFormatError(f'{sy}: dims: expected 3 integers [nx, ny, nz], found '
                               f'{meta["dims"]!r}'[:300])
    dims = [_count(sy, f'dims[{i}]', v, 1) for i, v in enumerate(meta['dims'])]
    if math.prod(dims) > MAX_VOXELS:
        raise SceneFormatError(f'{sy}: dims: {dims} make {math.prod(dims)} voxels, more than '
                               f'{MAX_VOXELS}')
    _number(sy, 'metres_per_unit', meta['metres_per_unit'], positive=True)
    try:
        grid = VoxelGrid(tuple(origin), size, tuple(dims))
    except SceneError as exc:
        raise SceneFormatError(f'{sy}: {exc}') from None
    points = _load_npy(folder / 'points.npy', 3)
    if len(points) == 0:
        raise SceneFormatError(f'{folder / "points.npy"}: no points (a scene needs at least one)')
    if 'points' in meta and _count(sy, 'points', meta['points'], 0) != len(points):
        raise SceneFormatError(f'{sy}: points: {meta["points"]}, but points.npy holds '
                               f'{len(points)} rows')
    # grid.voxel_index in float: a point at 1e300 must not wrap around in int64
    cell = np.floor((points - grid.origin_array) / grid.size)
    outside = np.flatnonzero(~np.all((cell >= 0) & (cell < np.asarray(dims)), axis=1))
    if len(outside):
        k = int(outside[0])
        raise SceneFormatError(
            f'{folder / "points.npy"}: row {k} {[round(float(v), 3) for v in points[k]]} '
            f'(and {len(outside) - 1} more) lies outside the voxel grid of scene.yaml (origin '
            f'{origin}, dims {dims}, voxel_size {size:g})')
    cameras = None
    if (folder / 'cameras.npy').is_file():
        cameras = Cameras.from_array(_load_npy(folder / 'cameras.npy', 9))
        for field, axes in (('image-up', cameras.up), ('optical', cameras.forward)):
            bad = np.flatnonzero(np.abs(np.linalg.norm(axes, axis=1) - 1.0) > 1e-6)
            if len(bad):
                raise SceneFormatError(f'{folder / "cameras.npy"}: row {int(bad[0])}: the '
                                       f'{field} axis is not a unit vector')
    n_cameras = 0 if cameras is None else len(cameras)
    if 'cameras' in meta and _count(sy, 'cameras', meta['cameras'], 0) != n_cameras:
        raise SceneFormatError(f'{sy}: cameras: {meta["cameras"]}, but the bundle holds '
                               f'{n_cameras} cameras' + ('' if cameras is not None
                                                         else ' (no cameras.npy)'))
    my = folder / 'map.yaml'
    mdoc = _yaml_mapping(my, 'map.yaml')
    for key in ('image', 'resolution', 'origin'):
        if key not in mdoc:
            raise SceneFormatError(f'{my}: missing key {key!r}')
    res = _number(my, 'resolution', mdoc['resolution'], positive=True)
    morigin = _numbers(my, 'origin', mdoc['origin'], 3)[:2]
    image = mdoc['image']
    if not isinstance(image, str) or not image or Path(image).name != image:
        raise SceneFormatError(f'{my}: image: expected the name of a file beside it, found '
                               f'{image!r}'[:300])
    if mdoc.get('mode', 'trinary') != 'trinary':
        raise SceneFormatError(f'{my}: mode: {mdoc["mode"]!r} is not supported (trinary)')
    negate = _count(my, 'negate', mdoc.get('negate', 0), 0)
    occ_t = _number(my, 'occupied_thresh', mdoc.get('occupied_thresh', OCCUPIED_THRESH))
    free_t = _number(my, 'free_thresh', mdoc.get('free_thresh', FREE_THRESH))
    if negate > 1 or not 0 <= free_t < occ_t <= 1:
        raise SceneFormatError(f'{my}: negate must be 0 or 1 and 0 <= free_thresh < '
                               f'occupied_thresh <= 1 (found {negate}, {free_t}, {occ_t})')
    if not math.isclose(res, size, rel_tol=1e-9):
        raise SceneFormatError(f'{my}: resolution: {res:g}, but the voxel grid of scene.yaml '
                               f'has voxel_size {size:g}')
    tol = 1e-9 * max(1.0, abs(origin[0]), abs(origin[1]))
    if abs(morigin[0] - origin[0]) > tol or abs(morigin[1] - origin[1]) > tol:
        raise SceneFormatError(f'{my}: origin: {morigin}, but the voxel grid of scene.yaml '
                               f'starts at {origin[:2]}')
    img, _ = read_pgm(folder / image)
    if img.shape != (dims[1], dims[0]):
        raise SceneFormatError(
            f'{folder / image}: image is {img.shape[1]} x {img.shape[0]} cells, the voxel '
            f'grid of scene.yaml has {dims[0]} x {dims[1]} columns (dims)')
    occ = image_to_occupancy(img, morigin, res, negate, occ_t, free_t)
    return points, grid, occ, meta, cameras
