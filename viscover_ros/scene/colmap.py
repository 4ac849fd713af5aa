"""The COLMAP reader: a text model's ``points3D.txt`` and, beside it, ``images.txt``."""

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from viscover_ros.scene.bounded import decode_text, parse_floats, read_bytes
from viscover_ros.scene.reconstruction import Cameras, Reconstruction
from viscover_ros.util.errors import SceneFormatError


def read_colmap(path):
    """Read COLMAP ``points3D.txt``; cameras come from ``images.txt`` beside it when present.

    COLMAP stores world-to-camera quaternions (QW, QX, QY, QZ) and translations; its cameras look
    along +z with image y down, so the image-up axis is R^T (0, -1, 0).
    """
    path = Path(path)
    text = decode_text(path, read_bytes(path))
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
    points = parse_floats(path, coords, lambda k: where[k // 3]).reshape(-1, 3)
    cameras = None
    images = path.with_name('images.txt')
    if images.exists():
        cameras = _read_colmap_images(images)
    return Reconstruction(points, cameras, str(path))


def _read_colmap_images(path):
    """Return the Cameras of a COLMAP ``images.txt``, or None when it lists no image."""
    text = decode_text(path, read_bytes(path))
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
    v = parse_floats(path, rows, lambda k: where[k // 7]).reshape(-1, 7)
    quat = v[:, [1, 2, 3, 0]]  # scipy wants (x, y, z, w)
    if np.any(np.linalg.norm(quat, axis=1) < 1e-12):
        raise SceneFormatError(f'{path}: an image has a zero quaternion')
    rt = np.transpose(Rotation.from_quat(quat).as_matrix(), (0, 2, 1))
    centres = -np.einsum('nij,nj->ni', rt, v[:, 4:7])
    return Cameras(centres, -rt[:, :, 1].copy(), rt[:, :, 2].copy())
