"""map_server's map files: an 8-bit PGM image and its YAML, to and from an OccupancyGrid.

The image is what nav2's map_saver writes in trinary mode: free cells 254, occupied 0, unknown
205, row 0 at the top (the largest y). map_server reads it back through the thresholds of the
YAML; the ones written here make every pixel value come back as the cell it was.
"""

from pathlib import Path

import numpy as np

from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED, UNKNOWN
from viscover_ros.scene.bounded import read_bytes
from viscover_ros.util import atomic
from viscover_ros.util.errors import SceneFormatError

PGM_FREE = 254  # map_saver's pixel values
PGM_OCCUPIED = 0
PGM_UNKNOWN = 205
# map_server's trinary thresholds for map_saver's pixels (ROS 1 map_saver, nav2 PR #5278): with
# 0.25 the unknown grey 205 (occupancy (255 - 205) / 255 = 0.196) would load back as free
FREE_THRESH = 0.196
OCCUPIED_THRESH = 0.65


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
    data = read_bytes(path)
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
