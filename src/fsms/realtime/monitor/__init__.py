"""Live monitor of a real-time run: a local web page with scrolling plots and a stop button.

Standard library only (``http.server`` in a thread of the supervisor process).  The page
(``static/index.html``) subscribes to ``/api/stream`` (Server-Sent Events, ~10 updates/s;
it falls back to polling ``/api/data``) and plots the tip displacement, q_r, the command Va
and the loop timing over the last ``window_s`` seconds; its stop button POSTs ``/api/stop``,
which asks the loop for an orderly stop (reason ``stop button (monitor)``).

Endpoints: ``GET /`` (the page), ``GET /api/info``, ``GET /api/data?since=N``,
``GET /api/stream`` (SSE), ``POST /api/stop``.  The server only reads the sample ring.

Who may talk to it (any web page the operator has open can send requests to localhost):

* every ``/api/*`` request carries the run's random token (``secrets.token_urlsafe``, in
  the printed page URL ``?token=...``; as the ``X-FSMS-Token`` header or the ``token``
  query parameter), else 403;
* the ``Host`` header must name the bound host, ``localhost`` or a loopback address with
  the server's port (DNS rebinding), else 403; a POST with an ``Origin`` must come from
  the page's own origin, else 403;
* it listens on loopback unless a non-loopback host is given *and* allowed explicitly
  (``allow_remote``; a one-line warning is printed: the stop button is then reachable
  from the network by whoever has the URL);
* its sockets are not inherited by the loop, logger and plant processes (closed in every
  forked child).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import math
import os
import secrets
import socket
import sys
import threading
import time
import weakref
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlparse

import numpy as np

from ...errors import InputError

__all__ = ["MonitorOptions", "MonitorServer", "check_monitor", "is_loopback"]

PLOTTED = ("tip_displacement", "q_r1", "Va", "period", "compute", "lateness", "state")


@dataclass(frozen=True)
class MonitorOptions:
    """Where the monitor listens and how much it shows."""

    host: str = "127.0.0.1"
    port: int = 8765          # 0: any free port (see MonitorServer.url)
    window_s: float = 10.0    # seconds of history on the page
    points_hz: float = 200.0  # decimated display rate
    linger_s: float = 0.0     # keep serving this long after the run ended
    allow_remote: bool = False  # a non-loopback host must be allowed explicitly


def is_loopback(host: str) -> bool:
    """``localhost`` or a loopback IP address."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_monitor(opts: MonitorOptions) -> None:
    """Validate the options (one-line ValueError)."""
    try:
        ipaddress.ip_address(opts.host)
    except ValueError:
        if opts.host != "localhost":
            raise InputError(f"--monitor-host must be an IP address (got {opts.host!r})") \
                from None
    if not (isinstance(opts.port, int) and 0 <= opts.port <= 65535):
        raise InputError(f"--monitor-port must be 0..65535 (got {opts.port!r})")
    if not (opts.window_s > 0 and opts.points_hz > 0 and opts.linger_s >= 0):
        raise InputError("monitor window, points rate and linger must be positive")
    if not is_loopback(opts.host) and not opts.allow_remote:
        raise InputError(f"--monitor-host {opts.host} is not a loopback address: anyone who "
                         "can reach it and has the URL can stop the run; add "
                         "--monitor-allow-remote to serve it there anyway")


# sockets of live monitors: a forked child (loop, logger, plant) closes its copies
_SOCKETS: weakref.WeakSet[socket.socket] = weakref.WeakSet()


def _close_in_child() -> None:
    for sock in list(_SOCKETS):
        try:
            os.close(sock.fileno())
        except OSError:
            pass
        try:
            sock.detach()  # the fd is gone: the object must not close a reused number
        except OSError:
            pass


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_in_child)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def server_bind(self):
        super().server_bind()
        self.socket.set_inheritable(False)  # close-on-exec (Python's default; made sure)
        _SOCKETS.add(self.socket)

    def get_request(self):
        conn, addr = super().get_request()
        conn.set_inheritable(False)
        _SOCKETS.add(conn)
        return conn, addr

    def handle_error(self, request, client_address):
        # a client that went away is not the run's business; anything else: one line
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            return
        print(f"fsms monitor: request from {client_address[0]} failed: "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)


class MonitorServer:
    """HTTP server over a :class:`~fsms.realtime.log.SampleRing` (see module docstring).

    Binds in the constructor (so a busy port is an input error before the run starts);
    :meth:`start` serves in a daemon thread.
    """

    def __init__(self, ring, opts: MonitorOptions, *, rate_hz: float, duration: float,
                 stop=None, info: dict[str, Any] | None = None):
        check_monitor(opts)
        self.opts = opts
        self.rate_hz = float(rate_hz)
        self.duration = float(duration)
        self._stop_cb = stop
        self.stop_requested = False
        self.info = dict(info or {})
        self.final_reason: str | None = None
        self.events: list[dict] = []
        self.token = secrets.token_urlsafe(24)
        if ring is not None:
            self.attach(ring, stop)
        self._step = max(1, int(round(self.rate_hz / opts.points_hz)))
        self._page = (resources.files(__package__) / "static" / "index.html").read_bytes()
        handler = self._handler()
        try:
            self.httpd = _Server((opts.host, opts.port), handler)
        except OSError as exc:
            raise InputError(f"--monitor: cannot listen on {opts.host}:{opts.port} "
                             f"({exc.strerror or exc})") from None
        self.port = self.httpd.server_address[1]
        self._thread: threading.Thread | None = None
        self._hosts = self._allowed_hosts()
        if not is_loopback(opts.host):
            print(f"fsms: WARNING: the monitor listens on {opts.host}:{self.port}, beyond "
                  "this machine: whoever has its URL can stop the run", file=sys.stderr)

    def _allowed_hosts(self) -> set[str]:
        """The names a ``Host`` header may give (with our port)."""
        names = {"localhost", "127.0.0.1", "[::1]", _url_host(self.opts.host)}
        if self.opts.host in ("0.0.0.0", "::"):
            names |= {socket.gethostname(), socket.getfqdn()}
        return {n.lower() for n in names}

    def host_ok(self, host: str | None) -> bool:
        """Is ``host`` (a ``Host`` header) one of ours?  IP literals are fine on a
        wildcard bind (no DNS, no rebinding)."""
        if not host:
            return False
        name, sep, port = host.strip().lower().rpartition(":")
        if not sep or port != str(self.port) or (name.count(":") and not name.startswith("[")):
            return False
        if name in self._hosts:
            return True
        if self.opts.host in ("0.0.0.0", "::"):
            try:
                ipaddress.ip_address(name.strip("[]"))
                return True
            except ValueError:
                return False
        return False

    def token_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def attach(self, ring, stop=None) -> None:
        """Serve ``ring`` (when the server was bound before the ring existed)."""
        self.ring = ring
        self._cols = {n: ring.column(n) for n in PLOTTED if n in ring.names}
        if stop is not None:
            self._stop_cb = stop

    @property
    def url(self) -> str:
        """The page's URL with the run's token (the host it really listens on; a wildcard
        bind shows this machine's name)."""
        host = self.opts.host if self.opts.host not in ("0.0.0.0", "::") \
            else socket.gethostname()
        return f"http://{_url_host(host)}:{self.port}/?token={self.token}"

    def start(self) -> None:
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="fsms-monitor",
                                        kwargs={"poll_interval": 0.1}, daemon=True)
        self._thread.start()

    def event(self, ev: dict) -> None:
        self.events.append(dict(ev))

    def finish(self, reason: str) -> None:
        self.final_reason = reason
        if self.opts.linger_s > 0:
            time.sleep(self.opts.linger_s)

    def close(self) -> None:
        try:
            if self._thread is not None:  # shutdown() waits for a serve_forever forever
                self.httpd.shutdown()
            self.httpd.server_close()
        except Exception:  # noqa: BLE001
            pass

    def request_stop(self) -> None:
        self.stop_requested = True
        if self._stop_cb is not None:
            self._stop_cb()

    # -- data ---------------------------------------------------------------------
    def payload(self, since: int) -> dict[str, Any]:
        """Decimated samples after row ``since`` (at most one window) and the status."""
        ring, step = self.ring, self._step
        count = ring.count
        window = int(self.opts.window_s * self.rate_hz)
        start = max(since, count - window, 0)
        start -= start % step
        rows, end, _ = ring.read_since(start)
        n = (len(rows) // step) * step
        out: dict[str, Any] = {"count": start + n}
        T = 1.0 / self.rate_hz
        if n:
            blk = rows[:n].reshape(-1, step, rows.shape[1])
            first = blk[:, 0, :]
            for name in ("tip_displacement", "q_r1", "Va"):
                if name in self._cols:
                    out[name] = _clean(first[:, self._cols[name]])
            out["t"] = _clean((start + np.arange(0, n, step)) * T)
            if "period" in self._cols:  # worst jitter in each block, not a sample of it
                jit = np.abs(blk[:, :, self._cols["period"]] - T) * 1e6
                out["jitter_us"] = _clean(np.nanmax(np.where(np.isfinite(jit), jit, 0), axis=1))
            if "compute" in self._cols:
                out["compute_us"] = _clean(np.max(blk[:, :, self._cols["compute"]], axis=1) * 1e6)
        last, _ = ring.latest(1)
        state = int(last[0, self._cols["state"]]) if len(last) and "state" in self._cols else 0
        running = self.final_reason is None
        out["status"] = {"running": running, "samples": count,
                         "t": count / self.rate_hz, "duration": self.duration,
                         "state": ("running", "stopping", "stopped")[min(state, 2)]
                         if running else "stopped",
                         "stop_reason": self.final_reason or next(
                             (e.get("reason") for e in self.events if e.get("kind") == "stop"),
                             None),
                         "stop_requested": self.stop_requested}
        return out

    def _handler(self):
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, fmt, *args):  # quiet
                pass

            def _send(self, code: int, body: bytes, ctype: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def _json(self, obj, code: int = 200) -> None:
                self._send(code, json.dumps(obj, allow_nan=False).encode(),
                           "application/json")

            def _refuse(self, code: int, why: str) -> None:
                self.close_connection = True
                self._send(code, why.encode() + b"\n", "text/plain; charset=utf-8")

            def _allowed(self, url, *, post: bool) -> bool:
                """Host, token and (POST) Origin checks; False after answering 403."""
                if not server.host_ok(self.headers.get("Host")):
                    self._refuse(403, "forbidden: unknown Host")
                    return False
                if not url.path.startswith("/api/"):
                    return True
                try:
                    q = parse_qs(url.query, max_num_fields=20)
                except ValueError:
                    q = {}
                given = self.headers.get("X-FSMS-Token") or (q.get("token") or [None])[0]
                if not server.token_ok(given):
                    self._refuse(403, "forbidden: missing or wrong token (use the URL "
                                      "the run printed)")
                    return False
                origin = self.headers.get("Origin")
                if post and origin is not None:
                    o = urlparse(origin)
                    if o.scheme != "http" or not server.host_ok(o.netloc) \
                            or o.netloc.lower() != (self.headers.get("Host") or "").lower():
                        self._refuse(403, "forbidden: cross-origin request")
                        return False
                return True

            def do_GET(self):  # noqa: N802 - http.server's naming
                url = urlparse(self.path)
                if not self._allowed(url, post=False):
                    return
                if url.path in ("/", "/index.html"):
                    self._send(200, server._page, "text/html; charset=utf-8")
                elif url.path == "/api/info":
                    self._json({**server.info, "rate_hz": server.rate_hz,
                                "duration": server.duration,
                                "window_s": server.opts.window_s})
                elif url.path == "/api/data":
                    q = parse_qs(url.query)
                    try:
                        since = int(q.get("since", ["0"])[0] or 0)
                    except ValueError:
                        self._refuse(400, "bad request: since must be an integer")
                        return
                    self._json(server.payload(max(since, 0)))
                elif url.path == "/api/stream":
                    self._stream()
                else:
                    self._send(404, b"not found", "text/plain")

            def do_POST(self):  # noqa: N802
                url = urlparse(self.path)
                try:
                    length = int(self.headers.get("Content-Length") or 0)
                except ValueError:
                    length = -1
                if not 0 <= length <= 65536:
                    self._refuse(400, "bad request: Content-Length")
                    return
                if length:
                    self.rfile.read(length)
                if not self._allowed(url, post=True):
                    return
                if url.path == "/api/stop":
                    server.request_stop()
                    self._json({"ok": True, "stop_requested": True})
                else:
                    self._send(404, b"not found", "text/plain")

            def _stream(self):
                self.send_response(200)
                self.send_header("Content-Type", "text/event-stream")
                self.send_header("Cache-Control", "no-store")
                self.send_header("Connection", "close")
                self.end_headers()
                self.close_connection = True
                cursor = 0
                try:
                    while True:
                        data = server.payload(cursor)
                        cursor = data["count"]
                        self.wfile.write(b"data: " + json.dumps(data, allow_nan=False).encode()
                                         + b"\n\n")
                        self.wfile.flush()
                        if not data["status"]["running"]:
                            break
                        time.sleep(0.1)
                except OSError:
                    pass

        return Handler


def _url_host(host: str) -> str:
    """``host`` as written in a URL (IPv6 in brackets)."""
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def _clean(a) -> list:
    return [None if not math.isfinite(v) else round(float(v), 9) for v in np.asarray(a)]
