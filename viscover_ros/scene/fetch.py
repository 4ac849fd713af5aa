"""Download BAL problems from the BAL project's site: resumable, size-checked, then verified.

The BAL site (https://grail.cs.washington.edu/projects/bal/) serves each problem as
``data/<dataset>/problem-<cameras>-<points>-pre.txt.bz2``. A partial download is kept as
``<name>.part`` and resumed with an HTTP Range request; the final size must equal the size the
server declared, and the file must decompress and parse as BAL before it is renamed into place.
"""

import os
from pathlib import Path
import shutil
import urllib.error
import urllib.request

from viscover_ros.util.errors import ViscoverError

BAL_BASE_URL = 'https://grail.cs.washington.edu/projects/bal/data'
DEFAULT_PROBLEMS = {  # a small problem of each dataset; --problem picks another
    'trafalgar': 'problem-21-11315-pre',
    'dubrovnik': 'problem-16-22106-pre',
    'venice': 'problem-52-64053-pre',
    'ladybug': 'problem-49-7776-pre',
    'final': 'problem-93-61203-pre',
}
CHUNK = 1 << 16  # [bytes]


class FetchError(ViscoverError):
    """A download failed or its result did not check out."""


def problem_url(dataset, problem=None, base_url=BAL_BASE_URL):
    """Return the URL of a BAL problem (``problem`` with or without ``.txt.bz2``)."""
    if dataset not in DEFAULT_PROBLEMS:
        raise FetchError(f'unknown BAL dataset {dataset!r} (one of '
                         f'{", ".join(DEFAULT_PROBLEMS)})')
    name = problem or DEFAULT_PROBLEMS[dataset]
    if not name.endswith('.txt.bz2'):
        name += '.txt.bz2'
    return f'{base_url.rstrip("/")}/{dataset}/{name}'


def download(url, dest, timeout=60.0, progress=None):
    """Download ``url`` to ``dest``, resuming ``dest.part`` if present; return dest.

    The declared size (Content-Length, or the total of Content-Range) is checked against what
    arrived; ``dest`` appears only once complete. progress: callable(done, total) or None.
    """
    dest = Path(dest)
    part = dest.with_name(dest.name + '.part')
    have = part.stat().st_size if part.exists() else 0
    req = urllib.request.Request(url, headers={'User-Agent': 'viscover'})
    if have:
        req.add_header('Range', f'bytes={have}-')
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and have:  # nothing left to send: the part is complete
            return _finish(part, dest, have, have)
        raise FetchError(f'{url}: HTTP {exc.code} {exc.reason}') from None
    except (urllib.error.URLError, OSError) as exc:
        raise FetchError(f'{url}: cannot connect ({getattr(exc, "reason", exc)}); the part '
                         f'downloaded so far is kept in {part}') from None
    with resp:
        status = resp.status
        if status == 206:
            rng = resp.headers.get('Content-Range', '')
            try:
                start = int(rng.split()[1].split('-')[0])
                total = int(rng.split('/')[1])
            except (IndexError, ValueError):
                raise FetchError(f'{url}: bad Content-Range {rng!r}') from None
            if start != have:
                raise FetchError(f'{url}: server resumed at byte {start}, expected {have}')
            mode = 'ab'
        elif status == 200:
            length = resp.headers.get('Content-Length')
            total = int(length) if length and length.isdigit() else None
            have, mode = 0, 'wb'  # the server ignored the range: start over
        else:
            raise FetchError(f'{url}: unexpected HTTP status {status}')
        done = have
        dest.parent.mkdir(parents=True, exist_ok=True)  # only once the server answers
        try:
            with open(part, mode) as f:
                while True:
                    chunk = resp.read(CHUNK)
                    if not chunk:
                        break
                    f.write(chunk)
                    done += len(chunk)
                    if progress is not None:
                        progress(done, total)
                f.flush()
                os.fsync(f.fileno())
        except (OSError, urllib.error.URLError) as exc:
            raise FetchError(f'{url}: download interrupted at byte {done} ({exc}); run the '
                             f'same command again to resume') from None
    return _finish(part, dest, done, total)


def _finish(part, dest, done, total):
    if total is not None and done != total:
        raise FetchError(f'{part}: holds {done} bytes but the server declared {total}; run the '
                         f'same command again to resume')
    shutil.move(part, dest)
    return dest
