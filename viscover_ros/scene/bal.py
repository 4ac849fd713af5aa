"""The BAL reader: Bundle Adjustment in the Large problems (``problem-*-pre.txt``, ``.txt.bz2``).

A problem is a header "num_cameras num_points num_observations", one line per observation
"camera point x y", then 9 values per camera (Rodrigues rotation, translation, focal length
and two distortion terms) and 3 per point. The counts are checked against the file's size
before anything is allocated, so a forged header cannot exhaust memory.
"""

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from viscover_ros.scene.bounded import decode_text, parse_floats, read_bytes
from viscover_ros.scene.reconstruction import Cameras, Reconstruction
from viscover_ros.util.errors import SceneFormatError

MIN_OBS_LINE = 8  # bytes of the shortest BAL observation line, '0 0 0 0\n'
MIN_VALUE = 2  # bytes of the shortest BAL parameter, '0\n'


def read_bal(path):
    """Read a BAL problem (``problem-*-pre.txt`` or ``.txt.bz2``).

    Returns a Reconstruction with the points (the last 3 * num_points numbers) and the cameras:
    centre C = -R^T t (R from the Rodrigues vector), image-up R^T (0, 1, 0), optical axis
    R^T (0, 0, -1) (BAL cameras look along their -z axis).
    """
    path = Path(path)
    text = decode_text(path, read_bytes(path))
    lines = text.split('\n')
    nc, npt, nobs = _header(path, lines, len(text))
    _check_observations(path, lines, nc, npt, nobs)
    need = 9 * nc + 3 * npt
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
    values = parse_floats(path, tokens, lambda k: token_line[k])
    cam = values[:9 * nc].reshape(nc, 9)
    points = values[9 * nc:].reshape(npt, 3)
    cameras = _cameras(path, cam, token_line) if nc else None
    return Reconstruction(points, cameras, str(path))


def _header(path, lines, size):
    """Return the header's (cameras, points, observations) counts, checked against the
    ``size`` of the text [characters]: each count needs at least a few bytes of it."""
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
    if least > size:
        raise SceneFormatError(
            f'{path}: line 1: the header declares {nc} cameras, {npt} points and {nobs} '
            f'observations, which need at least {least} bytes; the file has {size} '
            f'(truncated, or counts that disagree with the content)')
    return nc, npt, nobs


def _check_observations(path, lines, nc, npt, nobs):
    """Check the ``nobs`` observation lines after the header: four numbers each, the first
    two the index of one of the ``nc`` cameras and of one of the ``npt`` points."""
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
        obs = parse_floats(path, obs_tokens, lambda k: 2 + k // 4).reshape(nobs, 4)
        idx = obs[:, :2]
        if np.any(idx != np.round(idx)) or np.any(idx < 0) or np.any(obs[:, 0] >= nc) \
                or np.any(obs[:, 1] >= npt):
            bad = int(np.flatnonzero((idx != np.round(idx)).any(1) | (idx < 0).any(1)
                                     | (obs[:, 0] >= nc) | (obs[:, 1] >= npt))[0])
            raise SceneFormatError(
                f'{path}: line {bad + 2}: observation refers to camera {obs[bad, 0]:g} / point '
                f'{obs[bad, 1]:g}, outside the {nc} cameras and {npt} points of the header')


def _cameras(path, cam, token_line):
    """Return the Cameras of (C, 9) BAL camera values; token_line[k]: the line of value k."""
    nc = len(cam)
    rot = Rotation.from_rotvec(cam[:, 0:3]).as_matrix()  # (C, 3, 3) world -> camera
    rt = np.transpose(rot, (0, 2, 1))
    centres = -np.einsum('nij,nj->ni', rt, cam[:, 3:6])
    bad = np.flatnonzero(~np.isfinite(np.hstack([centres, rt.reshape(nc, 9)])).all(axis=1))
    if len(bad):  # finite but huge values overflow in the rotation or the centre
        i = int(bad[0])
        raise SceneFormatError(
            f'{path}: line {token_line[9 * i]}: camera {i}: rotation or translation too '
            f'large (the centre overflows)')
    return Cameras(centres, rt[:, :, 1].copy(), -rt[:, :, 2].copy())
