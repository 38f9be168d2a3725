"""The live monitor: its HTTP API, and the page in a real headless browser (Debian chromium,
driven over the DevTools protocol with a minimal standard-library websocket client)."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import tempfile
import threading
import time
import urllib.error
import urllib.request

import pytest

from fsms.control.base import ZeroController
from fsms.realtime import run
from fsms.realtime.log import read_log
from fsms.realtime.monitor import MonitorOptions


def _start_run(tmp_path, duration=20.0):
    """A run with the monitor on a free port, in a thread; returns (box, thread, url)."""
    box: dict = {}
    started = threading.Event()

    def on_start(info):
        box.update(info)
        started.set()

    def target():
        try:
            box["result"] = run(rig="unitau", controller=ZeroController(1e-3), rate_hz=1000.0,
                                duration=duration, log=tmp_path / "mon.h5",
                                monitor=MonitorOptions(port=0), on_start=on_start)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            box["error"] = exc
            started.set()

    th = threading.Thread(target=target, daemon=True)
    th.start()
    assert started.wait(60), "the run did not start"
    assert "error" not in box, box.get("error")
    return box, th, box["monitor_url"]


def _get(url):
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


def _split(url):
    """The page URL printed by the run -> (base 'http://host:port/', token)."""
    m = re.fullmatch(r"(http://[^/]+/)\?token=([A-Za-z0-9_-]{20,})", url)
    assert m, url
    return m[1], m[2]


def _status(url, data=None, headers=(), method=None):
    """HTTP status of a request (urllib raises on 4xx: return its code)."""
    req = urllib.request.Request(url, data=data, headers=dict(headers), method=method)
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            r.read()
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_monitor_api_serves_live_data_and_stops_the_run(tmp_path):
    box, th, page = _start_run(tmp_path)
    url, token = _split(page)
    assert url.startswith("http://127.0.0.1:")
    info = _get(url + f"api/info?token={token}")
    assert info["rig"] == "unitau" and info["rate_hz"] == 1000.0
    time.sleep(0.5)
    d1 = _get(url + f"api/data?since=0&token={token}")
    time.sleep(0.4)
    d2 = _get(url + f"api/data?since={d1['count']}&token={token}")
    assert d1["status"]["running"] and d1["status"]["samples"] > 0
    assert d2["status"]["samples"] > d1["status"]["samples"]  # live
    assert len(d1["t"]) == len(d1["tip_displacement"]) == len(d1["Va"]) == len(d1["jitter_us"]) > 10
    with urllib.request.urlopen(urllib.request.Request(
            url + "api/stop", data=b"", headers={"X-FSMS-Token": token},
            method="POST"), timeout=5) as r:
        assert json.loads(r.read())["stop_requested"]
    th.join(30)
    res = box["result"]
    assert res.stop_reason == "stop button (monitor)"
    assert res.outputs_at_stop["Va"] == 0.0
    assert read_log(tmp_path / "mon.h5").stop_reason == "stop button (monitor)"


def test_monitor_refuses_a_busy_port(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        with pytest.raises(ValueError, match="cannot listen"):
            run(duration=1.0, log=tmp_path / "x.h5", monitor=MonitorOptions(
                port=s.getsockname()[1]))
    finally:
        s.close()
    assert not (tmp_path / "x.h5").exists()


# ---------------------------------------------------------------- real browser


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


class _WebSocket:
    """Just enough RFC 6455 for the DevTools protocol (text frames, client masking)."""

    def __init__(self, url: str):
        m = re.match(r"ws://([^:/]+):(\d+)(/.*)", url)
        self.sock = socket.create_connection((m[1], int(m[2])), timeout=20)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {m[3]} HTTP/1.1\r\nHost: {m[1]}:{m[2]}\r\n"
                           "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
                           ).encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        assert b" 101 " in head.split(b"\r\n")[0], head
        self._id = 0

    def _recv_exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("websocket closed")
            buf += chunk
        return buf

    def send(self, obj) -> None:
        data = json.dumps(obj).encode()
        mask = os.urandom(4)
        n = len(data)
        hdr = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                               bytes([0x80 | 126]) + struct.pack(">H", n) if n < 65536 else
                               bytes([0x80 | 127]) + struct.pack(">Q", n))
        self.sock.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def recv(self):
        while True:
            b0, b1 = self._recv_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._recv_exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._recv_exact(8))[0]
            payload = self._recv_exact(n)
            if b0 & 0x0F == 1:
                return json.loads(payload)

    def call(self, method: str, **params):
        self._id += 1
        self.send({"id": self._id, "method": method, "params": params})
        while True:
            msg = self.recv()
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(msg["error"])
                return msg.get("result", {})

    def evaluate(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return r.get("result", {}).get("value")

    def close(self):
        self.sock.close()


@pytest.fixture()
def browser():
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium/chrome found (the CI installs Debian's chromium)")
    profile = tempfile.mkdtemp(prefix="fsms-chromium-")
    proc = subprocess.Popen([exe, "--headless=new", "--no-sandbox", "--disable-gpu",
                             "--disable-dev-shm-usage", "--no-first-run",
                             "--remote-debugging-address=127.0.0.1",
                             "--remote-debugging-port=0", f"--user-data-dir={profile}",
                             "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    port = None
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and port is None:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            break
        m = re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line)
        if m:
            port = int(m[1])
    if port is None:
        proc.kill()
        shutil.rmtree(profile, ignore_errors=True)
        pytest.skip("chromium did not start its DevTools endpoint")
    threading.Thread(target=proc.stderr.read, daemon=True).start()  # drain
    yield port
    proc.kill()
    proc.wait(10)
    shutil.rmtree(profile, ignore_errors=True)


def test_monitor_page_in_a_headless_browser(browser, tmp_path):
    box, th, url = _start_run(tmp_path)
    req = urllib.request.Request(f"http://127.0.0.1:{browser}/json/new?{url}", method="PUT")
    with urllib.request.urlopen(req, timeout=10) as r:
        target = json.loads(r.read())
    ws = _WebSocket(target["webSocketDebuggerUrl"])
    try:
        ws.call("Page.enable")
        # live data: the page's sample counter and its plotted points grow
        seen = []
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            v = ws.evaluate("JSON.stringify({s: document.getElementById('status').dataset,"
                            " n: (typeof W === 'undefined') ? 0 : W.t.length})")
            if v:
                d = json.loads(v)
                if d["s"].get("samples"):
                    seen.append((int(d["s"]["samples"]), int(d["s"].get("received", 0)),
                                 d["n"], d["s"].get("state")))
            if len(seen) >= 2 and seen[-1][0] > seen[0][0] + 300 and seen[-1][2] > 50:
                break
            time.sleep(0.3)
        assert len(seen) >= 2, seen
        assert seen[-1][0] > seen[0][0] + 300, seen  # the counter moves: data is live
        assert seen[-1][2] > 50 and seen[-1][3] == "running", seen
        # something was drawn on the tip-displacement canvas
        inked = ws.evaluate("(() => { const c = document.getElementById('plot_qf');"
                            " const d = c.getContext('2d').getImageData(0, 0, c.width,"
                            " c.height).data; let n = 0; for (let i = 3; i < d.length;"
                            " i += 4) if (d[i]) n++; return n; })()")
        assert inked > 100
        # a real click on the stop button
        rect = json.loads(ws.evaluate("JSON.stringify(document.getElementById('stop')"
                                      ".getBoundingClientRect())"))
        x, y = rect["x"] + rect["width"] / 2, rect["y"] + rect["height"] / 2
        for kind in ("mousePressed", "mouseReleased"):
            ws.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left",
                    clickCount=1)
        th.join(30)
        assert not th.is_alive()
        res = box["result"]
        assert res.stop_reason == "stop button (monitor)"
        assert res.outputs_at_stop["Va"] == 0.0
        log = read_log(tmp_path / "mon.h5")
        assert log["Va"][-1] == 0.0 and log.stop_reason == "stop button (monitor)"
        assert ws.evaluate("document.getElementById('stop').disabled") is True
    finally:
        ws.close()


# ---------------------------------------------------------------- who may stop a run


def test_hostile_requests_are_refused_and_the_run_goes_on(tmp_path, capfd):
    """Cross-origin, wrong-token, tokenless and foreign-Host stops: 403, the run goes on;
    bad queries 400; a client hanging up prints nothing; the right token stops it."""
    box, th, page = _start_run(tmp_path)
    url, token = _split(page)
    port = url.rsplit(":", 1)[1].rstrip("/")
    stop = url + "api/stop"
    # a web page elsewhere: text/plain "simple request", no preflight, with or without token
    evil = {"Origin": "http://evil.example", "Content-Type": "text/plain"}
    assert _status(stop, b"x", evil, "POST") == 403
    assert _status(stop, b"x", {**evil, "X-FSMS-Token": token}, "POST") == 403
    assert _status(stop + f"?token={token}", b"x", evil, "POST") == 403
    assert _status(stop, b"", {"X-FSMS-Token": "wrong" + token[5:]}, "POST") == 403
    assert _status(stop, b"", {}, "POST") == 403
    assert _status(stop + "?token=", b"", {}, "POST") == 403
    # DNS rebinding: the right token but a foreign Host
    assert _status(stop, b"", {"X-FSMS-Token": token, "Host": f"evil.example:{port}"},
                   "POST") == 403
    assert _status(url + f"api/data?token={token}", headers={"Host": "evil.example"}) == 403
    assert _status(url + "api/data?since=0") == 403
    assert _status(url + "api/info?token=nope") == 403
    assert _status(url + f"api/data?since=abc&token={token}") == 400
    assert _status(url + f"api/data?since={'9' * 5000}&token={token}") == 400
    # clients that hang up mid-request and mid-stream
    for raw in (b"GET /api/stream?token=" + token.encode() + b" HTTP/1.1\r\nHost: 127.0.0.1:"
                + port.encode() + b"\r\n\r\n", b"GET / HTTP/1.1\r\nHo"):
        s = socket.create_connection(("127.0.0.1", int(port)), timeout=5)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST
        s.sendall(raw)
        time.sleep(0.3)
        s.close()
    time.sleep(0.5)
    d = _get(url + f"api/data?token={token}")
    assert d["status"]["running"] and not d["status"]["stop_requested"]
    assert th.is_alive()
    # the page's own origin with the token: stops
    same = {"Origin": url.rstrip("/"), "X-FSMS-Token": token}
    assert _status(stop, b"", same, "POST") == 200
    th.join(30)
    res = box["result"]
    assert res.stop_reason == "stop button (monitor)" and res.outputs_at_stop["Va"] == 0.0
    err = capfd.readouterr().err
    assert "Traceback" not in err and "ConnectionResetError" not in err, err


def _socket_inodes(pid):
    out = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            out.add(link)
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc")
def test_the_listening_socket_is_not_inherited(tmp_path):
    box, th, page = _start_run(tmp_path)
    url, token = _split(page)
    port = int(url.rsplit(":", 1)[1].rstrip("/"))
    # the supervisor's listening socket, by its inode
    ours = {l for l in _socket_inodes(os.getpid())}
    listening = set()
    with open("/proc/net/tcp") as fh:
        for line in fh.readlines()[1:]:
            f = line.split()
            if int(f[1].split(":")[1], 16) == port and f[3] == "0A":
                listening.add(f"socket:[{f[9]}]")
    assert listening and listening <= ours
    try:
        for role in ("loop_pid", "logger_pid", "plant_pid"):
            pid = box.get(role)
            assert pid, role
            assert not (_socket_inodes(pid) & listening), role
    finally:
        _status(url + "api/stop", b"", {"X-FSMS-Token": token}, "POST")
        th.join(30)


def test_a_remote_monitor_host_needs_an_explicit_opt_in(tmp_path, capsys):
    from fsms.errors import InputError
    from fsms.realtime.monitor import MonitorServer, check_monitor

    with pytest.raises(InputError, match="--monitor-allow-remote"):
        check_monitor(MonitorOptions(host="0.0.0.0", port=0))
    srv = MonitorServer(None, MonitorOptions(host="0.0.0.0", port=0, allow_remote=True),
                        rate_hz=1000.0, duration=1.0)
    try:
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "WARNING" in err and "0.0.0.0" in err
        assert "127.0.0.1" not in srv.url and f":{srv.port}/?token={srv.token}" in srv.url
        assert srv.host_ok(f"127.0.0.1:{srv.port}") and srv.host_ok(f"10.1.2.3:{srv.port}")
        assert not srv.host_ok(f"evil.example:{srv.port}")
        assert not srv.host_ok(f"127.0.0.1:{srv.port + 1}") and not srv.host_ok(None)
    finally:
        srv.close()
    loop = MonitorServer(None, MonitorOptions(port=0), rate_hz=1000.0, duration=1.0)
    try:
        assert capsys.readouterr().err == ""
        assert loop.url.startswith("http://127.0.0.1:")
        assert loop.host_ok(f"localhost:{loop.port}") and not loop.host_ok("localhost")
        assert not loop.host_ok(f"attacker.localhost.evil:{loop.port}")
    finally:
        loop.close()
    # the CLI: one line, exit 2
    from fsms.cli import main

    code = main(["rt", "run", "-T", "1", "--log", str(tmp_path / "a.h5"), "--monitor",
                 "--monitor-host", "0.0.0.0"])
    err = capsys.readouterr().err
    assert code == 2 and "--monitor-allow-remote" in err and err.count("\n") == 1, err
    assert not (tmp_path / "a.h5").exists()
