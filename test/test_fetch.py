"""`viscover scene fetch` against a local HTTP server on loopback that honours Range requests.

The server serves a copy of the Trafalgar problem (read from ../shared into tmp_path) and
can be told to cut a response after N body bytes, or to declare a wrong size.
"""

from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import re
import shutil
import threading

import pytest

from helpers import run_cli, TRAFALGAR

NAME = 'problem-21-11315-pre.txt.bz2'


class Server:
    """A threaded HTTP server on 127.0.0.1 serving one file at /bal/trafalgar/NAME."""

    def __init__(self, data):
        self.data = data
        self.cut_after = None  # close the connection after this many body bytes (once)
        self.extra_length = 0  # declare this many bytes more than are sent
        self.corrupt = False  # serve garbage of the right length
        self.requests = []  # (path, Range header or None, status)
        self.lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                if self.path != f'/bal/trafalgar/{NAME}':
                    self.send_error(404)
                    with server.lock:
                        server.requests.append((self.path, None, 404))
                    return
                body = server.data if not server.corrupt else b'x' * len(server.data)
                rng = self.headers.get('Range')
                start, status = 0, 200
                if rng:
                    m = re.fullmatch(r'bytes=(\d+)-', rng)
                    start = int(m.group(1))
                    if start >= len(body):
                        self.send_response(416)
                        self.send_header('Content-Range', f'bytes */{len(body)}')
                        self.end_headers()
                        with server.lock:
                            server.requests.append((self.path, rng, 416))
                        return
                    status = 206
                part = body[start:]
                with server.lock:
                    server.requests.append((self.path, rng, status))
                    cut, server.cut_after = server.cut_after, None
                self.send_response(status)
                self.send_header('Content-Type', 'application/x-bzip2')
                self.send_header('Content-Length', str(len(part) + server.extra_length))
                if status == 206:
                    self.send_header('Content-Range',
                                     f'bytes {start}-{len(body) - 1}/{len(body)}')
                self.send_header('Accept-Ranges', 'bytes')
                self.end_headers()
                self.wfile.write(part if cut is None else part[:cut])
                self.wfile.flush()
                self.close_connection = True

        self.httpd = ThreadingHTTPServer(('127.0.0.1', 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    @property
    def base_url(self):
        return f'http://127.0.0.1:{self.httpd.server_address[1]}/bal'

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=10)


@pytest.fixture
def server(tmp_path):
    if not TRAFALGAR.is_file():
        pytest.skip(f'{TRAFALGAR} is not available')
    copy = tmp_path / 'served' / NAME
    copy.parent.mkdir()
    shutil.copyfile(TRAFALGAR, copy)
    with Server(copy.read_bytes()) as srv:
        yield srv


def _fetch(server, tmp_path):
    return run_cli(['scene', 'fetch', 'trafalgar', '--base-url', server.base_url,
                    '--cache', tmp_path / 'cache', '--out', tmp_path / 'maps' / 'trafalgar'])


def test_full_download_builds_the_scene(server, tmp_path):
    rc, stdout, stderr = _fetch(server, tmp_path)
    assert rc == 0, stderr
    dest = tmp_path / 'cache' / NAME
    assert dest.read_bytes() == server.data
    assert not (tmp_path / 'cache' / (NAME + '.part')).exists()
    assert (tmp_path / 'maps' / 'trafalgar' / 'points.npy').is_file()
    assert server.requests == [(f'/bal/trafalgar/{NAME}', None, 200)]
    assert f'{len(server.data)} bytes of {len(server.data)} (100%)' in stdout
    # a second fetch uses the download already there
    rc, stdout, _ = _fetch(server, tmp_path)
    assert rc == 0 and 'already downloaded' in stdout
    assert len(server.requests) == 1


def test_interrupted_download_resumes_with_a_range_request(server, tmp_path):
    cut = len(server.data) // 3
    server.cut_after = cut
    rc, _, stderr = _fetch(server, tmp_path)
    assert rc == 2
    assert len(stderr.splitlines()) == 1
    assert f'holds {cut} bytes but the server declared {len(server.data)}' in stderr
    part = tmp_path / 'cache' / (NAME + '.part')
    assert part.read_bytes() == server.data[:cut]
    assert not (tmp_path / 'cache' / NAME).exists()
    assert not (tmp_path / 'maps' / 'trafalgar').exists()
    rc, _, stderr = _fetch(server, tmp_path)
    assert rc == 0, stderr
    assert server.requests[-1] == (f'/bal/trafalgar/{NAME}', f'bytes={cut}-', 206)
    assert (tmp_path / 'cache' / NAME).read_bytes() == server.data
    assert not part.exists()
    assert (tmp_path / 'maps' / 'trafalgar' / 'scene.yaml').is_file()


def test_a_complete_part_is_finished_on_416(server, tmp_path):
    part = tmp_path / 'cache' / (NAME + '.part')
    part.parent.mkdir()
    part.write_bytes(server.data)
    rc, _, stderr = _fetch(server, tmp_path)
    assert rc == 0, stderr
    assert server.requests == [(f'/bal/trafalgar/{NAME}', f'bytes={len(server.data)}-', 416)]
    assert (tmp_path / 'cache' / NAME).read_bytes() == server.data


def test_size_mismatch_is_reported(server, tmp_path):
    server.extra_length = 1000  # the server declares more than it sends
    rc, _, stderr = _fetch(server, tmp_path)
    assert rc == 2
    assert len(stderr.splitlines()) == 1
    total = len(server.data) + 1000
    assert f'holds {len(server.data)} bytes but the server declared {total}' in stderr
    assert not (tmp_path / 'cache' / NAME).exists()
    assert not (tmp_path / 'maps' / 'trafalgar').exists()


def test_a_corrupt_download_is_not_kept(server, tmp_path):
    server.corrupt = True
    rc, _, stderr = _fetch(server, tmp_path)
    assert rc == 2
    assert len(stderr.splitlines()) == 1
    assert NAME in stderr and 'not a valid bz2 file' in stderr
    assert not (tmp_path / 'cache' / NAME).exists()  # removed, so the next call downloads again
    assert not (tmp_path / 'maps' / 'trafalgar').exists()


def test_missing_file_is_an_http_error(server, tmp_path):
    rc, _, stderr = run_cli(['scene', 'fetch', 'trafalgar', '--problem', 'problem-1-2-pre',
                             '--base-url', server.base_url, '--cache', tmp_path / 'cache',
                             '--out', tmp_path / 'maps' / 'x'])
    assert rc == 2
    assert 'HTTP 404' in stderr and 'problem-1-2-pre.txt.bz2' in stderr
    assert not (tmp_path / 'maps' / 'x').exists()


def test_no_server_is_a_connection_error(tmp_path):
    # a port nobody listens on: bind one, then close it before fetching
    import socket

    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    rc, _, stderr = run_cli(['scene', 'fetch', 'trafalgar', '--base-url',
                             f'http://127.0.0.1:{port}/bal', '--cache', tmp_path / 'cache',
                             '--out', tmp_path / 'maps' / 'x'])
    assert rc == 2
    assert 'cannot connect' in stderr
    assert len(stderr.splitlines()) == 1
