#!/usr/bin/env python3
"""Vendor three.js into viscover_ros/view/vendor/three/, reproducibly, from the npm registry.

`viscover view` inlines three.js into every page, and a pip or colcon user has no npm, so the
files live in the package. This script is how they got there and how to check or update them:

    scripts/vendor_three.py            # fetch THREE_VERSION, verify, copy, write MANIFEST.json
    scripts/vendor_three.py --check    # verify the committed files against the registry tarball

It asks npm (the registry's own client) for the tarball (`npm pack`) and its published integrity
(`npm view ... dist.integrity`), checks the tarball's sha512 against both that and the integrity
pinned below, then copies the ES module build, OrbitControls and the MIT licence, and records
each file's sha256 in MANIFEST.json (test/test_view.py checks the files against it).
"""

import argparse
import base64
import hashlib
import json
from pathlib import Path
import subprocess
import sys
import tarfile
import tempfile

THREE_VERSION = '0.187.0'
THREE_INTEGRITY = ('sha512-Qiu7R+Cmh8CstZsY1uJOSWnVlfo7ZtNLV7mF8Jltk3LB3AtDu9cRZlcnRKkAk8Y4z6KKw'
                   '35z7Y7Urd7jWY8etA==')
FILES = {  # path in the npm package -> file name in the vendor folder
    'package/build/three.core.js': 'three.core.js',
    'package/build/three.module.js': 'three.module.js',
    'package/examples/jsm/controls/OrbitControls.js': 'OrbitControls.js',
    'package/LICENSE': 'LICENSE',
}
DEST = Path(__file__).resolve().parents[1] / 'viscover_ros' / 'view' / 'vendor' / 'three'


def npm(*args, cwd=None):
    """Run npm; return its stdout (exit with its message on failure)."""
    done = subprocess.run(['npm', *args], cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f'npm {" ".join(args)} failed: {done.stderr.strip()}')
    return done.stdout.strip()


def integrity(data):
    """Return the npm (SRI) integrity string of ``data``: sha512-<base64>."""
    return 'sha512-' + base64.b64encode(hashlib.sha512(data).digest()).decode()


def fetch(tmp):
    """Download three@THREE_VERSION with npm; return the verified tarball's bytes."""
    published = npm('view', f'three@{THREE_VERSION}', 'dist.integrity')
    if published != THREE_INTEGRITY:
        sys.exit(f'the registry publishes {published} for three@{THREE_VERSION}, '
                 f'not the pinned {THREE_INTEGRITY}')
    name = npm('pack', f'three@{THREE_VERSION}', '--silent', cwd=tmp).splitlines()[-1]
    data = (Path(tmp) / name).read_bytes()
    if integrity(data) != THREE_INTEGRITY:
        sys.exit(f"{name}: sha512 {integrity(data)} differs from the registry's")
    return Path(tmp) / name


def main(argv=None):
    """Vendor (or with --check, verify) the three.js files; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='compare the committed files with the registry tarball')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tarball = fetch(tmp)
        with tarfile.open(tarball) as tar:
            contents = {dest: tar.extractfile(src).read() for src, dest in FILES.items()}
    manifest = {'package': 'three', 'version': THREE_VERSION, 'integrity': THREE_INTEGRITY,
                'license': 'MIT', 'source': f'npm pack three@{THREE_VERSION}',
                'files': {dest: {'from': src.removeprefix('package/'),
                                 'sha256': hashlib.sha256(data).hexdigest()}
                          for (src, dest), data in zip(FILES.items(), contents.values())}}
    if args.check:
        bad = [d for d, data in contents.items()
               if not (DEST / d).is_file() or (DEST / d).read_bytes() != data]
        if bad:
            print(f'differ from three@{THREE_VERSION}: {", ".join(bad)}')
            return 1
        print(f'{DEST}: identical to three@{THREE_VERSION} ({THREE_INTEGRITY})')
        return 0
    DEST.mkdir(parents=True, exist_ok=True)
    for dest, data in contents.items():
        (DEST / dest).write_bytes(data)
    (DEST / 'MANIFEST.json').write_text(json.dumps(manifest, indent=2) + '\n')
    print(f'vendored three@{THREE_VERSION} into {DEST}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
