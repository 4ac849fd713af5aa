"""ruff, with the repository's rules (ruff.toml), finds nothing in the tree."""

import shutil
import subprocess
import sys

from helpers import REPO


def _ruff():
    venv = REPO / '.venv' / 'bin' / 'ruff'
    return str(venv) if venv.exists() else shutil.which('ruff') or f'{sys.prefix}/bin/ruff'


def test_ruff_finds_nothing():
    proc = subprocess.run([_ruff(), 'check', '--no-cache', '--output-format', 'concise', '.'],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_ruff_would_see_a_violation(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\nx = "double"\n')
    proc = subprocess.run([_ruff(), 'check', '--no-cache', '--config', str(REPO / 'ruff.toml'),
                           '--output-format', 'concise', str(bad)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'F401' in proc.stdout and 'Q000' in proc.stdout, proc.stdout
