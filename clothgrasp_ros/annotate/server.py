"""The ``clothgrasp annotate`` web server: a pure request handler and its HTTP wrapper.

:class:`AnnotateApp` turns ``(method, target, body, headers)`` into a
:class:`Response`, with no socket in sight (tests call it directly);
:func:`make_server` serves it with the standard library's
``ThreadingHTTPServer``.  Endpoints (docs/annotate.md)::

    GET  /                              the page (static/index.html)
    GET  /static/app.js | style.css     its script and style
    GET  /api/frames                    listing, unreadable files, progress
    GET  /api/frame/NAME/rgb.png        colour image
    GET  /api/frame/NAME/depth.png      depth, colour-mapped
    GET  /api/frame/NAME/prefill        the detector's answer (computed once)
    GET  /api/frame/NAME/labels         saved labels (null when none)
    PUT  /api/frame/NAME/labels         save labels (JSON, mask as a base64 PNG)
    PUT  /api/frame/NAME/skip           {"skipped": true | false}

Names are looked up in the listing made at start, never joined to a path;
request bodies over ``max_body`` bytes are refused (413); every error is a
JSON ``{"error": message}``; no request can stop the server.
"""

from __future__ import annotations

import ipaddress
import json
import os
import sys
import traceback
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import unquote, urlsplit

__all__ = ["AnnotateApp", "Response", "make_server", "is_loopback", "MAX_BODY", "STATIC_DIR"]

MAX_BODY = 8 * 1024 * 1024
STATIC_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "static")
_STATIC_TYPES = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}
_SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data: blob:; "
    "frame-ancestors 'none'",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
_LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1"}


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is this machine only."""
    if host in _LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class Response:
    """One HTTP answer."""

    status: int
    body: bytes
    content_type: str = "application/json"
    headers: dict = field(default_factory=dict)

    def json(self):
        """The body parsed as JSON (tests)."""
        return json.loads(self.body.decode("utf-8"))


def _json(status, obj) -> Response:
    return Response(status, (json.dumps(obj, allow_nan=False) + "\n").encode("utf-8"))


def error(status, message) -> Response:
    """``{"error": message}`` with ``status``."""
    return _json(status, {"error": message, "status": status})


class AnnotateApp:
    """The annotation page's routes over a :class:`~clothgrasp_ros.annotate.frames.FrameStore`.

    Parameters
    ----------
    store : FrameStore
    static_dir : path, optional
        Folder of ``index.html``, ``app.js``, ``style.css`` (read once, here).
    max_body : int
        Largest request body accepted, bytes.
    check_host : bool
        Refuse (403) requests whose ``Host`` header is not a loopback name,
        against DNS rebinding; on when the server listens on loopback only.
    """

    def __init__(self, store, static_dir=STATIC_DIR, max_body=MAX_BODY, check_host=True):
        self.store = store
        self.max_body = int(max_body)
        self.check_host = bool(check_host)
        self.static = {}
        for name, ctype in _STATIC_TYPES.items():
            path = os.path.join(static_dir, name)
            try:
                with open(path, "rb") as f:
                    self.static[name] = (f.read(), ctype)
            except OSError as exc:
                raise ValueError(f"{path}: the page's file is missing ({exc.strerror})") from None

    def _host_ok(self, headers) -> bool:
        if not self.check_host:
            return True
        host = (headers or {}).get("Host") or (headers or {}).get("host")
        if not host:
            return True  # HTTP/1.0 clients; a browser always sends Host
        host = host.strip()
        if host.startswith("["):
            host = host[1:].split("]", 1)[0]
        else:
            host = host.rsplit(":", 1)[0] if host.count(":") == 1 else host
        return is_loopback(host)

    def handle(self, method: str, target: str, body: bytes = b"", headers=None) -> Response:
        """Answer one request; never raises."""
        try:
            if not self._host_ok(headers):
                return error(403, "Host header is not this machine (DNS rebinding refused)")
            if len(body) > self.max_body:
                return error(413, f"request body over {self.max_body} bytes")
            return self._route(method.upper(), target, body)
        except Exception as exc:  # a bug must not stop the server: report it, keep serving
            traceback.print_exc(file=sys.stderr)
            return error(500, f"internal error: {type(exc).__name__}: {exc}")

    def _route(self, method, target, body) -> Response:
        path = urlsplit(target).path
        # split before unquoting: %2F inside a segment stays inside the name
        parts = [unquote(p) for p in path.split("/")[1:]]
        if parts in ([""], ["index.html"]):
            return self._static(method, "index.html")
        if len(parts) == 2 and parts[0] == "static":
            return self._static(method, parts[1])
        if parts == ["api", "frames"]:
            if method != "GET":
                return error(405, f"{method} not allowed on /api/frames (GET)")
            return _json(200, self.store.listing())
        if len(parts) == 4 and parts[:2] == ["api", "frame"]:
            return self._frame(method, parts[2], parts[3], body)
        return error(404, f"no such resource: {path}")

    def _static(self, method, name) -> Response:
        if name not in self.static:
            return error(404, f"no such file: {name}")
        if method != "GET":
            return error(405, f"{method} not allowed on a static file (GET)")
        data, ctype = self.static[name]
        return Response(200, data, ctype)

    def _frame(self, method, name, what, body) -> Response:
        store = self.store
        if name not in store.frames:
            return error(404, f"no frame named {name!r} in {store.folder}")
        allowed = {"rgb.png": "GET", "depth.png": "GET", "prefill": "GET", "skip": "PUT"}
        allowed["labels"] = "GET, PUT"
        if what not in allowed:
            return error(404, f"no such resource for frame {name!r}: {what!r}")
        if method not in allowed[what].split(", "):
            return error(405, f"{method} not allowed on {what} ({allowed[what]})")
        try:
            if what == "rgb.png":
                return Response(200, store.rgb_png(name), "image/png")
            if what == "depth.png":
                return Response(200, store.depth_png(name), "image/png")
            if what == "prefill":
                return _json(200, store.prefill(name))
            if what == "labels" and method == "GET":
                return _json(200, store.get_labels(name))  # null: not labelled yet
            data = self._body_json(body)
            if what == "skip":
                if not isinstance(data, dict):
                    raise ValueError('expected a JSON object {"skipped": true | false}')
                return _json(200, store.set_skipped(name, data.get("skipped")))
            return _json(200, store.save(name, data))
        except (ValueError, TypeError) as exc:
            return error(400, str(exc))
        except OSError as exc:
            return error(500, f"{name}: {exc}")

    @staticmethod
    def _body_json(body):
        if not body:
            raise ValueError("empty request body: expected JSON")
        try:
            return json.loads(body.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"request body is not valid JSON ({exc})") from None


class _Handler(BaseHTTPRequestHandler):
    server_version = "clothgrasp-annotate"
    protocol_version = "HTTP/1.1"
    app: AnnotateApp = None
    quiet = True

    def _send(self, resp: Response, close=False):
        self.send_response(resp.status)
        self.send_header("Content-Type", resp.content_type)
        self.send_header("Content-Length", str(len(resp.body)))
        for k, v in {**_SECURITY_HEADERS, **resp.headers}.items():
            self.send_header(k, v)
        if close:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(resp.body)

    def _dispatch(self):
        try:
            length = self.headers.get("Content-Length")
            try:
                n = int(length) if length is not None else 0
            except ValueError:
                return self._send(error(400, f"bad Content-Length {length!r}"), close=True)
            if n < 0:
                return self._send(error(400, f"bad Content-Length {length!r}"), close=True)
            if n > self.app.max_body:  # refuse before reading it
                return self._send(
                    error(413, f"request body of {n} bytes is over {self.app.max_body}"),
                    close=True,
                )
            body = self.rfile.read(n) if n else b""
            self._send(self.app.handle(self.command, self.path, body, dict(self.headers)))
        except (ConnectionError, TimeoutError):
            self.close_connection = True

    do_GET = do_PUT = do_POST = do_DELETE = do_PATCH = _dispatch

    def do_HEAD(self):
        self._dispatch()

    def log_message(self, fmt, *args):
        if not self.quiet:
            sys.stderr.write("annotate: " + (fmt % args) + "\n")

    def send_error(self, code, message=None, explain=None):
        # the base class's HTML errors (bad request line, unknown method) as JSON too
        self.close_connection = True
        try:
            self._send(error(code, message or "bad request"), close=True)
        except OSError:
            pass


def make_server(store, host: str = "127.0.0.1", port: int = 0, quiet: bool = True):
    """A ``ThreadingHTTPServer`` serving :class:`AnnotateApp` over ``store`` (not started).

    ``port`` 0 picks a free port (``server.server_address[1]``).  The Host
    header check is on when ``host`` is a loopback address.
    """
    app = AnnotateApp(store, check_host=is_loopback(host))
    handler = type("AnnotateHandler", (_Handler,), {"app": app, "quiet": quiet})
    server = ThreadingHTTPServer((host, int(port)), handler)
    server.daemon_threads = True
    server.app = app
    return server
