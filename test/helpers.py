"""Plain helpers shared by the core tests: a BAL writer, small reconstructions, CLI capture.

The BAL writer is the inverse of SPEC.md's reading of the format, written independently of
viscover's reader: camera i's rotation R maps world to camera coordinates, its rows are the
camera's x (right), y (image-up) and z (backwards: BAL cameras look along -z) axes in the world,
and t = -R C for the centre C.
"""

import contextlib
import io
import os
from pathlib import Path
import subprocess
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from viscover_ros import cli

REPO = Path(__file__).resolve().parent.parent
# the real reconstructions live beside the repository, in ../shared (never copied into it);
# VISCOVER_BAL_DIR points elsewhere
DATA = Path(__import__('os').environ.get('VISCOVER_BAL_DIR',
                                         REPO.parent / 'shared' / 'data' / 'bal'))
TRAFALGAR = DATA / 'trafalgar' / 'problem-21-11315-pre.txt.bz2'
DUBROVNIK = DATA / 'dubrovnik' / 'problem-16-22106-pre.txt.bz2'


def bal_rotation(up, forward):
    """Return the world-to-camera rotation (3, 3) of a BAL camera with these unit axes."""
    up = np.asarray(up, dtype=np.float64)
    forward = np.asarray(forward, dtype=np.float64)
    z_cam = -forward / np.linalg.norm(forward)
    y_cam = up - (up @ z_cam) * z_cam
    y_cam /= np.linalg.norm(y_cam)
    x_cam = np.cross(y_cam, z_cam)
    return np.stack([x_cam, y_cam, z_cam])


def bal_text(points, centres, ups, forwards, n_obs=None, focal=500.0):
    """Return a BAL problem (str) with these points (N, 3) and cameras (C, 3) x 3.

    n_obs observation lines are written (camera k % C sees point k % N at a made-up pixel);
    by default one per point.
    """
    points = np.asarray(points, dtype=np.float64)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    nc, npt = len(centres), len(points)
    n_obs = npt if n_obs is None else n_obs
    out = [f'{nc} {npt} {n_obs}']
    for k in range(n_obs):
        out.append(f'{k % nc} {k % npt} {(-1) ** k * 12.25:.6e} {k * 0.5:.6e}')
    for c, u, f in zip(centres, ups, forwards):
        rot = bal_rotation(u, f)
        rvec = Rotation.from_matrix(rot).as_rotvec()
        t = -rot @ c
        out.extend(repr(float(v)) for v in (*rvec, *t, focal, 0.0, 0.0))
    out.extend(repr(float(v)) for v in points.ravel())
    return '\n'.join(out) + '\n'


def tiny_bal(rng, n_points=6, n_cameras=2, n_obs=4):
    """Return a small valid BAL text and its (points, centres, ups, forwards)."""
    points = rng.uniform(-5.0, 5.0, (n_points, 3))
    centres = rng.uniform(-2.0, 2.0, (n_cameras, 3))
    yaw = rng.uniform(0, 2 * np.pi, n_cameras)
    forwards = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros(n_cameras)])
    ups = np.tile([0.0, 0.0, 1.0], (n_cameras, 1))
    return bal_text(points, centres, ups, forwards, n_obs), (points, centres, ups, forwards)


def crowded_bal():
    """Return a BAL text that builds a small scene in well under a second.

    A 12 m x 12 m square with a ground point and one point 1 m up in every 1 m cell, and
    cameras at 1.5 m: free with the default occupied_threshold (a cell needs more than one
    point in its obstacle band), fully occupied with occupied_threshold=0."""
    g = np.arange(-6.0, 6.0) + 0.5
    gx, gy = np.meshgrid(g, g)
    ground = np.column_stack([gx.ravel() + 0.1, gy.ravel() - 0.1, np.zeros(gx.size)])
    posts = np.column_stack([gx.ravel() - 0.2, gy.ravel() + 0.2, np.ones(gx.size)])
    points = np.vstack([ground, posts])
    centres = np.array([[0.0, 0.0, 1.5], [2.0, 1.0, 1.5], [-1.0, 2.0, 1.5], [1.0, -2.0, 1.5]])
    forwards = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
    ups = np.tile([0.0, 0, 1.0], (4, 1))
    return bal_text(points, centres, ups, forwards)


def run_cli(argv):
    """Run ``viscover`` in-process; return (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main([str(a) for a in argv])
        except SystemExit as exc:  # argparse usage errors
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def wait_for(condition, timeout=10.0, period=0.005):
    """Return True once ``condition()`` holds, False after ``timeout`` [s] (steady clock)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(period)
    return bool(condition())


class FakeClock:
    """A clock for code that takes one (a callable returning seconds): tests set ``t``."""

    def __init__(self, t=0.0):
        self.t = float(t)

    def __call__(self):
        return self.t


def tree(folder):
    """Return {relative path: (bytes or None for a folder, mtime_ns)} of everything below."""
    folder = Path(folder)
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = Path(root, name)
            out[str(p.relative_to(folder))] = (None if p.is_dir() else p.read_bytes(),
                                                p.lstat().st_mtime_ns)
    return out


@contextlib.contextmanager
def small_tmpfs(folder, size='1m'):
    """Mount a tmpfs of ``size`` on ``folder`` (skip when mounting is not permitted); unmount
    it afterwards."""
    folder.mkdir(exist_ok=True)
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(folder)],
                          capture_output=True, text=True)
    if done.returncode:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}')
    try:
        yield folder
    finally:
        subprocess.run(['umount', '-l', str(folder)], check=True)
