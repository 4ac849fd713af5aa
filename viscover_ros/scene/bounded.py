"""Bounded reading of a reconstruction's bytes: plain or bz2 files, ASCII text, finite numbers.

Every format reader starts here, so the limits hold for all of them: a .bz2 input may not
inflate beyond MAX_DECOMPRESSED, text may hold no binary or control bytes, and numbers must be
finite. Each failure is a SceneFormatError of one line naming the file and the offset or line.
"""

import bz2
from pathlib import Path
import re
import stat

import numpy as np

from viscover_ros.util.errors import SceneFormatError

MAX_DECOMPRESSED = 8 * 2**30  # refuse .bz2 inputs that inflate beyond this [bytes]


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


def read_bytes(path):
    """Return the bytes of a regular file, decompressed when its name ends in .bz2."""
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


def no_control_bytes(path, data, offset=0):
    """Raise SceneFormatError at the first ASCII control byte of ``data`` (bytes) that a text
    format never holds; ``offset``: where ``data`` starts in the file."""
    bad = _CONTROL.search(data)
    if bad is not None:
        at = offset + bad.start()
        raise SceneFormatError(f'{path}: offset {at}: control byte 0x{data[bad.start()]:02x} '
                               f'in text')


def decode_text(path, data):
    """Return ``data`` (bytes) as ASCII text: not empty, no NUL, control or non-ASCII byte."""
    if not data.strip():
        raise SceneFormatError(f'{path}: empty file')
    nul = data.find(b'\0')
    if nul >= 0:
        raise SceneFormatError(f'{path}: offset {nul}: binary data (NUL byte), expected text')
    no_control_bytes(path, data)
    try:
        return data.decode('ascii')
    except UnicodeDecodeError as exc:
        raise SceneFormatError(
            f'{path}: offset {exc.start}: binary data (byte 0x{data[exc.start]:02x}), '
            f'expected ASCII text') from None


def parse_floats(path, tokens, lines_of):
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
