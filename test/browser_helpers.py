"""Headless Chromium for the tests of viscover view: found, or installed from Debian if missing.

The tests install Debian's chromium package (apt-get, as root or with sudo) when no Chromium
is on the machine, and skip, saying why, only where none can be installed.
"""

import functools
import io
import os
import shutil
import subprocess

import numpy as np
import pytest

from viscover_ros.view.chromium import find_chromium

INSTALL_TIMEOUT = 900  # [s] apt-get update + install chromium (about 30 s measured here)


@functools.lru_cache(maxsize=1)
def _install():
    """Return (path or None, why not) after trying to install Debian's chromium once."""
    path = find_chromium()
    if path:
        return path, ''
    if not shutil.which('apt-get'):
        return None, 'no Chromium, and no apt-get to install it'
    sudo = [] if os.geteuid() == 0 else ['sudo', '-n']
    if sudo and not shutil.which('sudo'):
        return None, 'no Chromium, and not root to apt-get install it'
    env = dict(os.environ, DEBIAN_FRONTEND='noninteractive')
    for argv in (sudo + ['apt-get', 'update', '-qq'],
                 sudo + ['apt-get', 'install', '-y', '-qq', 'chromium']):
        try:
            done = subprocess.run(argv, env=env, capture_output=True, text=True,
                                  timeout=INSTALL_TIMEOUT)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return None, f'{" ".join(argv)}: {exc}'
        if done.returncode != 0:
            return None, f'{" ".join(argv)} failed: {done.stderr.strip()[-300:]}'
    path = find_chromium()
    return (path, '') if path else (None, 'apt-get installed chromium, but it is not on PATH')


def chromium_or_skip():
    """Return the path of Chromium, installing it if missing; skip the test if impossible."""
    path, why = _install()
    if path is None:
        pytest.skip(f'no headless browser: {why}')
    return path


def png_pixels(png, box=None):
    """Return the (H, W, 3) uint8 pixels of a PNG (bytes), cropped to box (x, y, w, h)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert('RGB'))
    if box is not None:
        x, y, w, h = (int(round(v)) for v in box)
        img = img[y:y + h, x:x + w]
    return img


def canvas_boxes(browser):
    """Return [(x, y, w, h)] of the page's 3D canvases (CSS pixels = screenshot pixels)."""
    return browser.evaluate(
        '[...document.querySelectorAll(".view canvas")].map(c => { const r = '
        'c.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; })')
