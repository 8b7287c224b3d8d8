"""The console's HTTP app on the stdlib: the page, JSON endpoints and the live event stream.

No rclpy: the node hands it the live data, the trial manager and an ``abort`` callable.

    GET  /                      the page (static/index.html); /static/* its script and style
    GET  /plotly.min.js         Plotly, from the venv's plotly package (nothing fetched online)
    GET  /api/shipped           protocols, rigs, specimens, controllers, preloads, clocks
    GET  /api/status            the running (or last) trial, with the tail of its output
    GET  /api/live              server-sent events: a decimated batch of the live series,
                                the flags, the log and the progress, ~10 times a second
    GET  /api/trials            earlier trials (every report.json under out/)
    GET  /api/report?dir=D      a trial's report.json (and its RMS table in display units)
    GET  /api/file?dir=D&name=N a PNG plot or the report.json of a trial (download=1: saved)
    GET  /api/bag?dir=D         the trial's bag directory as a tar stream
    POST /api/upload?kind=K&name=FILE   a protocol, load_protocol, rig or specimen file (body)
    POST /api/start             JSON {kind, protocol, rig, specimen, controller, preload, clock}
    POST /api/abort             ABORT: the node publishes the operator's FAULT

Bound to anything but loopback's 127.0.0.1, ::1 or localhost, every request needs the token
printed in the URL (query ``token=``, header ``X-Hexabio-Token`` or the cookie the page keeps):
without it, 403.
"""
from __future__ import annotations

from http.cookies import SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
import json
from pathlib import Path
import secrets
import socket
import tarfile
import threading
import time
from typing import Any, Callable
from urllib.parse import parse_qs, urlparse

from hexabio_bringup.console.live import LiveData
from hexabio_bringup.console.trials import ChoiceError, rms_table, shipped, TrialManager
from hexabio_core.params import Param, Table

# the console node's parameters
CONSOLE_PARAMS: Table = (
    Param('host', '127.0.0.1', 'address the page is served on; beyond 127.0.0.1, ::1 and '
          'localhost a token is required'),
    Param('port', 8080, 'TCP port of the page (0: a free one)', range=(0, 65535)),
    Param('port_file', '', 'file the bound port is written to (empty: none)'),
    Param('out_dir', 'out', 'output root: trials go to <out_dir>/console/<id>; earlier trials '
          'are listed from it'),
)

TRUSTED_HOSTS = ('127.0.0.1', '::1', 'localhost')
TOKEN_HEADER = 'X-Hexabio-Token'
TOKEN_COOKIE = 'hexabio_token'
LIVE_PERIOD = 0.1  # s between live batches: ~10 Hz to the page
LIVE_MAX_POINTS = 400  # samples per series in one batch (the first batch: the history)
MAX_UPLOAD = 2_000_000  # bytes
STATIC_TYPES = {'.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8',
                '.css': 'text/css; charset=utf-8', '.png': 'image/png',
                '.json': 'application/json'}


def static_dir() -> Path:
    """The folder of the page's files (index.html, its script and style), as installed."""
    return Path(str(resources.files('hexabio_bringup') / 'console' / 'static'))


def plotly_js() -> bytes:
    """plotly.min.js of the venv's plotly package."""
    import plotly  # only for its data file (0.1 s)
    return (resources.files(plotly) / 'package_data' / 'plotly.min.js').read_bytes()


def needs_token(host: str) -> bool:
    """Whether a server bound to ``host`` needs the token: anything but TRUSTED_HOSTS."""
    return host not in TRUSTED_HOSTS


class ConsoleApp:
    """What the handlers serve: the manager, the live data, the abort and the progress.

    Parameters
    ----------
    manager : TrialManager
        Starts trials, keeps the uploads and lists the earlier trials.
    live : LiveData
        The live series, flags and log the event stream reads.
    abort : callable
        The ABORT (the node publishes the operator's FAULT); returns the answer to
        /api/abort.
    progress : callable
        The running trial's progress (``live.progress``'s dict and the node's additions).
    token : str or None
        The token every request needs (new_token); None: none is needed.

    Attributes
    ----------
    manager, live, abort, progress, token
        As given.
    stopping : threading.Event
        Set when the server stops: the event streams end.
    """

    def __init__(self, manager: TrialManager, live: LiveData,
                 abort: Callable[[], dict[str, Any]], progress: Callable[[], dict[str, Any]],
                 token: str | None):
        self.manager, self.live, self.abort, self.progress = manager, live, abort, progress
        self.token = token
        self.stopping = threading.Event()
        self._plotly: bytes | None = None

    def plotly(self) -> bytes:
        """plotly.min.js (plotly_js), read at the first request and kept."""
        if self._plotly is None:
            self._plotly = plotly_js()
        return self._plotly


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    app: ConsoleApp


class _Server6(_Server):
    address_family = socket.AF_INET6


class Handler(BaseHTTPRequestHandler):
    """One HTTP request to the console: the routes of the module docstring.

    It serves ``server.app``, a ConsoleApp. When the app has a token, a request without it
    is refused (403). Errors are JSON {'error', 'field'}: 400 for a refused request, 404 for
    no such page, trial or file, 409 for a start while a trial runs.
    """

    server: _Server
    server_version = 'hexabio-console'

    def log_message(self, format, *args):  # noqa: A002 - the stdlib's signature
        """Log nothing: the event stream alone is ~10 requests a second per page."""
        pass  # requests are not logged (10 Hz of event stream)

    # ---- plumbing ----------------------------------------------------------------------
    @property
    def app(self) -> ConsoleApp:
        """The ConsoleApp the server serves."""
        return self.server.app

    def _query(self) -> dict[str, str]:
        return {k: v[-1] for k, v in parse_qs(urlparse(self.path).query).items()}

    def _authorised(self) -> bool:
        token = self.app.token
        if token is None:
            return True
        given = [self._query().get('token', ''), self.headers.get(TOKEN_HEADER, '')]
        cookie = SimpleCookie(self.headers.get('Cookie', ''))
        if TOKEN_COOKIE in cookie:
            given.append(cookie[TOKEN_COOKIE].value)
        return any(secrets.compare_digest(g, token) for g in given if g)

    def _send(self, status: int, body: bytes, content_type: str,
              headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header('Content-Type', content_type)
        self.send_header('Content-Length', str(len(body)))
        self.send_header('Cache-Control', 'no-store')
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != 'HEAD':
            self.wfile.write(body)

    def _json(self, value: Any, status: int = 200) -> None:
        self._send(status, json.dumps(value, default=str).encode(), 'application/json')

    def _error(self, status: int, message: str, field: str = '') -> None:
        self._json({'error': message, 'field': field}, status)

    def _body(self) -> bytes:
        n = int(self.headers.get('Content-Length') or 0)
        if n > MAX_UPLOAD:
            raise ValueError(f'body of {n} bytes exceeds {MAX_UPLOAD}')
        return self.rfile.read(n)

    # ---- routes ------------------------------------------------------------------------
    def do_GET(self) -> None:  # noqa: N802 - the stdlib's name
        """Answer a GET: the page, its files, the JSON endpoints or the event stream.

        403 without the token; 404 for an unknown route, or a trial directory or file that
        is not there (field 'dir' or 'name').
        """
        if not self._authorised():
            return self._send(403, b'403: a token is required (open the URL the console '
                                   b'printed)\n', 'text/plain')
        route = urlparse(self.path).path
        q = self._query()
        try:
            if route in ('/', '/index.html'):
                return self._page()
            if route.startswith('/static/'):
                return self._static(route[len('/static/'):])
            if route == '/plotly.min.js':
                return self._send(200, self.app.plotly(), 'text/javascript; charset=utf-8',
                                  {'Cache-Control': 'max-age=3600'})
            if route == '/api/shipped':
                return self._json(shipped())
            if route == '/api/status':
                return self._json({**self.app.manager.status(), 'live': self.app.progress()})
            if route == '/api/trials':
                return self._json(self.app.manager.trials())
            if route == '/api/report':
                d = self.app.manager.trial_dir(q.get('dir', ''))
                report = json.loads((d / 'report.json').read_text())
                pngs = sorted(p.name for p in d.glob('*.png'))
                return self._json({'dir': q['dir'], 'report': report,
                                   'rms': rms_table(report), 'plots': pngs,
                                   'has_bag': (d / 'bag').is_dir()})
            if route == '/api/file':
                return self._file(q)
            if route == '/api/bag':
                return self._bag(q)
            if route == '/api/live':
                return self._live()
            if route == '/favicon.ico':
                return self._send(204, b'', 'image/x-icon')
        except ValueError as err:
            return self._error(404, str(err), 'dir')
        self._error(404, f'no such page {route}')

    def do_POST(self) -> None:  # noqa: N802
        """Answer a POST: an upload, a trial's start or the ABORT.

        403 without the token; 400 for a refused request (a ChoiceError names its field; an
        upload that does not validate answers its report), 409 when a trial runs already,
        404 for an unknown route.
        """
        if not self._authorised():
            return self._send(403, b'403: a token is required\n', 'text/plain')
        route = urlparse(self.path).path
        try:
            if route == '/api/upload':
                q = self._query()
                result = self.app.manager.upload(q.get('kind', ''), q.get('name', ''),
                                                 self._body())
                return self._json(result, 200 if result['ok'] else 400)
            if route == '/api/start':
                request = json.loads(self._body() or b'{}')
                if not isinstance(request, dict):
                    raise ChoiceError('request', 'must be a JSON object')
                return self._json(self.app.manager.start(request))
            if route == '/api/abort':
                return self._json(self.app.abort())
        except ChoiceError as err:
            return self._error(400, str(err), err.field)
        except RuntimeError as err:
            return self._error(409, str(err))
        except ValueError as err:
            return self._error(400, str(err))
        self._error(404, f'no such endpoint {route}')

    def _page(self) -> None:
        body = (static_dir() / 'index.html').read_bytes()
        headers = {}
        token = self._query().get('token')
        if token and self.app.token and secrets.compare_digest(token, self.app.token):
            headers['Set-Cookie'] = f'{TOKEN_COOKIE}={token}; Path=/; SameSite=Strict; HttpOnly'
        self._send(200, body, STATIC_TYPES['.html'], headers)

    def _static(self, name: str) -> None:
        path = (static_dir() / name).resolve()
        if not path.is_relative_to(static_dir().resolve()) or not path.is_file():
            return self._error(404, f'no such file {name}')
        self._send(200, path.read_bytes(), STATIC_TYPES.get(path.suffix, 'text/plain'))

    def _file(self, q: dict[str, str]) -> None:
        d = self.app.manager.trial_dir(q.get('dir', ''))
        name = q.get('name', '')
        path = d / name
        if '/' in name or path.suffix not in ('.png', '.json') or not path.is_file():
            return self._error(404, f'name: no file {name!r} in {q.get("dir")}', 'name')
        headers = {}
        if q.get('download'):
            label = q['dir'].replace('/', '_')
            headers['Content-Disposition'] = f'attachment; filename="{label}_{name}"'
        self._send(200, path.read_bytes(), STATIC_TYPES[path.suffix], headers)

    def _bag(self, q: dict[str, str]) -> None:
        d = self.app.manager.trial_dir(q.get('dir', ''))
        bag = d / 'bag'
        if not bag.is_dir():
            return self._error(404, f'dir: {q.get("dir")} has no bag', 'dir')
        label = q['dir'].replace('/', '_')
        self.send_response(200)
        self.send_header('Content-Type', 'application/x-tar')
        self.send_header('Content-Disposition', f'attachment; filename="{label}_bag.tar"')
        self.send_header('Connection', 'close')  # the stream's end is the connection's
        self.end_headers()
        with tarfile.open(fileobj=self.wfile, mode='w|') as tar:
            tar.add(bag, arcname=f'{label}_bag')
        self.close_connection = True

    def _live(self) -> None:
        self.send_response(200)
        self.send_header('Content-Type', 'text/event-stream')
        self.send_header('Cache-Control', 'no-store')
        self.send_header('Connection', 'close')
        self.end_headers()
        self.close_connection = True
        cursors = None
        app = self.app
        last_status, status = 0.0, None
        try:
            while not app.stopping.is_set():
                batch = app.live.batch(cursors, LIVE_MAX_POINTS)
                cursors = batch['cursors']
                now = time.monotonic()
                if now - last_status > 0.5:  # the trial's status twice a second
                    status, last_status = app.manager.status(log_tail=False), now
                batch['status'] = status
                batch['progress'] = app.progress()
                data = json.dumps(batch, default=str, separators=(',', ':'))
                self.wfile.write(f'data: {data}\n\n'.encode())
                self.wfile.flush()
                app.stopping.wait(LIVE_PERIOD)
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass  # the page went away


class ConsoleServer:
    """The HTTP server on a thread; ``url`` is what the operator opens.

    Parameters
    ----------
    app : ConsoleApp
        What it serves.
    host : str
        The address to bind (IPv6 when it holds a ':').
    port : int
        The TCP port (0: a free one).

    Attributes
    ----------
    httpd : ThreadingHTTPServer
        The server: a daemon thread per request.
    app, host
        As given.
    port : int
        The bound port.

    Raises
    ------
    OSError
        When the address cannot be bound (the port is taken, no such address).
    """

    def __init__(self, app: ConsoleApp, host: str = '127.0.0.1', port: int = 8080):
        cls = _Server6 if ':' in host else _Server
        self.httpd = cls((host, port), Handler)
        self.httpd.app = app
        self.app = app
        self.host = host
        self.port = self.httpd.server_address[1]
        self._thread = threading.Thread(target=self.httpd.serve_forever, name='http',
                                        kwargs={'poll_interval': 0.2}, daemon=True)

    @property
    def url(self) -> str:
        """The page's URL, with ``?token=`` when a token is needed (an IPv6 host bracketed)."""
        host = f'[{self.host}]' if ':' in self.host else self.host
        query = f'?token={self.app.token}' if self.app.token else ''
        return f'http://{host}:{self.port}/{query}'

    def start(self) -> None:
        """Serve on a daemon thread (which looks for a shutdown every 0.2 s)."""
        self._thread.start()

    def stop(self) -> None:
        """End the event streams, shut the server down and close its socket.

        Waits for the serving thread at most 2 s.
        """
        self.app.stopping.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout=2.0)


def new_token(host: str) -> str | None:
    """A fresh token for a server bound beyond loopback's trusted names, else None."""
    return secrets.token_urlsafe(18) if needs_token(host) else None

