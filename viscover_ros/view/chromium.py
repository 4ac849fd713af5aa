"""Headless Chromium driven over the Chrome DevTools protocol: open a page offline, evaluate,
screenshot, and collect what the console said and which URLs the page requested.

The tests of `viscover view`, its benchmark and the screenshot docs/view.png use it. One small
dependency (websocket-client) instead of playwright: playwright would bring its own driver (a
Node.js runtime inside the wheel, ~40 MB) and wants to download its own browser builds, while
all that is needed here is a dozen CDP commands to the Debian chromium.

Chromium runs with a fresh profile (removed at close), no sandbox (tests run as root), software
WebGL (SwiftShader through ANGLE: no GPU here), and none of its background networking; the page
itself is loaded with the network emulated offline.
"""

import base64
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request

CANDIDATES = ('chromium', 'chromium-browser', 'google-chrome', 'google-chrome-stable')
FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader',
         '--enable-unsafe-swiftshader', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--disable-extensions', '--disable-default-apps', '--mute-audio', '--hide-scrollbars',
         '--no-default-browser-check')
START_TIMEOUT = 60.0  # [s] for Chromium to open its DevTools port (a loaded 2-core machine)


class BrowserError(RuntimeError):
    """Chromium could not be started or driven."""


def find_chromium():
    """Return the path of a Chromium executable ($VISCOVER_CHROMIUM first), or None."""
    env = os.environ.get('VISCOVER_CHROMIUM')
    if env:
        return env if Path(env).is_file() else None
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page; use as a context manager.

    console: [(level, text)] of console messages, exceptions and log entries; requests: every
    URL the page asked for; command_timeout [s]: the longest wait for one command's answer (a
    page busy drawing on a loaded machine answers late).
    """

    def __init__(self, executable=None, width=1400, height=860, command_timeout=60.0):
        self.executable = executable or find_chromium()
        if not self.executable:
            raise BrowserError('no Chromium found (apt-get install chromium, or set '
                               'VISCOVER_CHROMIUM)')
        self.width, self.height = width, height
        self.command_timeout = command_timeout  # [s] for one DevTools command's answer
        self.profile = tempfile.mkdtemp(prefix='viscover-chromium-')
        self.proc = None
        self.ws = None
        self.console = []
        self.requests = []
        self._id = 0

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def start(self):
        """Start Chromium and attach to its page."""
        import websocket

        log = open(Path(self.profile) / 'chromium.log', 'wb')
        self.proc = subprocess.Popen(
            [self.executable, *FLAGS, f'--user-data-dir={self.profile}',
             '--remote-debugging-port=0', f'--window-size={self.width},{self.height}',
             'about:blank'], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            # its singleton socket folder (org.chromium.Chromium.XXXXXX, which a terminated
            # browser leaves behind) goes into the profile, removed with it
            env=dict(os.environ, TMPDIR=self.profile),
            start_new_session=True)  # its own process group: close() ends its helpers too
        log.close()
        port_file = Path(self.profile) / 'DevToolsActivePort'
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            text = port_file.read_text() if port_file.exists() else ''
            if len(text.split()) >= 2:
                break
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise BrowserError(f'{self.executable} did not open its DevTools port')
            time.sleep(0.05)
        port = int(text.split()[0])
        with urllib.request.urlopen(f'http://127.0.0.1:{port}/json/list', timeout=10) as r:
            targets = json.loads(r.read())
        page = next(t for t in targets if t['type'] == 'page')
        self.ws = websocket.create_connection(page['webSocketDebuggerUrl'],
                                              timeout=self.command_timeout, suppress_origin=True)
        for domain in ('Runtime', 'Log', 'Network', 'Page'):
            self.call(f'{domain}.enable')
        self.call('Emulation.setDeviceMetricsOverride', width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)
        self.call('Network.emulateNetworkConditions', offline=True, latency=0,
                  downloadThroughput=-1, uploadThroughput=-1)

    def close(self):
        """Stop Chromium and remove its profile."""
        if self.ws is not None:
            try:
                self.ws.close()
            except OSError:
                pass
            self.ws = None
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(10)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
            # Chromium's helper processes (GPU, network, renderers) may outlive the browser for
            # a moment and write into the profile: end the group, then remove the profile
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            self.proc = None
        shutil.rmtree(self.profile, ignore_errors=True)

    def call(self, method, **params):
        """Send one CDP command; return its result (events on the way are recorded)."""
        self._id += 1
        self.ws.send(json.dumps({'id': self._id, 'method': method, 'params': params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get('id') == self._id:
                if 'error' in msg:
                    raise BrowserError(f'{method}: {msg["error"]}')
                return msg.get('result', {})
            self._event(msg)

    def _event(self, msg):
        method, p = msg.get('method'), msg.get('params', {})
        if method == 'Runtime.consoleAPICalled':
            text = ' '.join(str(a.get('value', a.get('description', ''))) for a in p['args'])
            self.console.append((p['type'], text))
        elif method == 'Runtime.exceptionThrown':
            d = p['exceptionDetails']
            self.console.append(('error', d.get('exception', {}).get('description')
                                 or d.get('text', '')))
        elif method == 'Log.entryAdded':
            self.console.append((p['entry']['level'], p['entry']['text']))
        elif method == 'Network.requestWillBeSent':
            self.requests.append(p['request']['url'])

    def errors(self):
        """Return the console's error messages."""
        return [text for level, text in self.console if level in ('error', 'assert')]

    def evaluate(self, expression, await_promise=False):
        """Return the value of a JavaScript expression in the page."""
        r = self.call('Runtime.evaluate', expression=expression, returnByValue=True,
                      awaitPromise=await_promise)
        if 'exceptionDetails' in r:
            d = r['exceptionDetails']
            raise BrowserError(f'{expression[:60]}: '
                               f'{d.get("exception", {}).get("description") or d.get("text")}')
        return r['result'].get('value')

    def open(self, path, ready='window.viscover && (window.viscover.ready || '
                              'window.viscover.error)', timeout=120.0):
        """Load file ``path`` and wait until ``ready`` holds; return the load time [s]."""
        t0 = time.monotonic()
        self.call('Page.navigate', url=Path(path).resolve().as_uri())
        deadline = t0 + timeout
        while not self.evaluate(f'!!({ready})'):
            if time.monotonic() > deadline:
                raise BrowserError(f'{path}: not ready after {timeout:.0f} s')
            time.sleep(0.05)
        return time.monotonic() - t0

    def frame(self):
        """Wait until the page has drawn two more animation frames."""
        self.evaluate('new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))',
                      await_promise=True)

    def screenshot(self, path=None):
        """Return a PNG (bytes) of the viewport; also write it to ``path`` if given."""
        self.frame()
        data = base64.b64decode(self.call('Page.captureScreenshot', format='png')['data'])
        if path is not None:
            Path(path).write_bytes(data)
        return data
