"""Open a viewer page in a real headless Chromium and report what a person would see: a screenshot, the console's
errors, every URL the page asked for, and how long the scene took to arrive and draw.

Driven over the Chrome DevTools protocol (a websocket; ``websockets`` comes with viser), so nothing but the Debian
``chromium`` package is needed. Used by ``graspfactory view --png``, the viewer's browser tests and
``benchmarks/perf/viewer_load.py``. WebGL runs on SwiftShader (``--enable-unsafe-swiftshader``: Chromium's software
renderer, which it no longer falls back to silently).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import tempfile
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from typing import Any

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu",
                  "--disable-background-networking", "--disable-component-update", "--no-first-run",
                  "--disable-sync", "--disable-default-apps", "--disable-extensions", "--hide-scrollbars",
                  "--mute-audio", "--no-default-browser-check", "--remote-debugging-port=0")
#: The scene's data has arrived: viser's embedded page logs this once it decoded the embedded scene.
EMBED_READY = "Embedded data loaded"
#: Hides viser's pop-up notifications (e.g. "software WebGL rendering detected") before a screenshot.
HIDE_NOTIFICATIONS = ("document.querySelectorAll('.mantine-Notifications-root,.mantine-Notification-root')"
                      ".forEach(function(e){e.style.display='none'});")


class BrowserError(Exception):
    """Chromium is missing, did not start, or the page did not load in time."""


def chromium() -> str:
    """Path of the Chromium executable (Debian package ``chromium``)."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        raise BrowserError("no Chromium found: apt-get install chromium (scripts/install.sh installs it)")
    return exe


def is_local(url: str) -> bool:
    """Whether the page fetching ``url`` stays on this machine (file, data, blob, about, loopback http/ws)."""
    u = urllib.parse.urlparse(url)
    if u.scheme in ("file", "data", "blob", "about", "chrome", "devtools"):
        return True
    return u.scheme in ("http", "https", "ws", "wss") and (u.hostname or "") in ("127.0.0.1", "localhost", "::1")


@dataclass
class PageResult:
    """What one page load showed. ``load_s``: navigation start → the scene's data received and two frames drawn;
    ``data_s``: navigation start → the scene's data received (embedded data decoded, or the last websocket message
    of the initial burst); ``canvas``: (left, top, width, height) CSS px of the largest canvas."""

    png: bytes
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    load_s: float = float("nan")
    data_s: float = float("nan")
    ws_frames: int = 0
    canvas: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @property
    def external(self) -> list[str]:
        return [u for u in self.requests if not is_local(u)]


class _Cdp:
    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        self.ws = connect(ws_url, max_size=None, open_timeout=30)
        self.next_id = 0
        self.events: list[tuple[float, dict[str, Any]]] = []

    def send(self, method: str, params: dict[str, Any] | None = None, timeout: float = 300.0,
             session: str | None = None) -> dict[str, Any]:
        self.next_id += 1
        my = self.next_id
        msg_out: dict[str, Any] = {"id": my, "method": method, "params": params or {}}
        if session:
            msg_out["sessionId"] = session
        self.ws.send(json.dumps(msg_out))
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise BrowserError(f"Chromium did not answer {method} in {timeout:.0f} s")
            msg = json.loads(self.ws.recv(timeout=left))
            if msg.get("id") == my:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append((time.monotonic(), msg))

    def pump(self, seconds: float) -> None:
        """Collect events for ``seconds``."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                msg = json.loads(self.ws.recv(timeout=left))
            except TimeoutError:
                return
            if "method" in msg:
                self.events.append((time.monotonic(), msg))

    def attach_workers(self) -> None:
        """Enable network and console events in every worker attached since the last call (viser's websocket
        lives in a Web Worker, whose traffic the page's own session does not see)."""
        seen = getattr(self, "_sessions", set())
        for _, e in list(self.events):
            if e["method"] == "Target.attachedToTarget":
                sid = e["params"]["sessionId"]
                if sid not in seen:
                    seen.add(sid)
                    for dom in ("Network", "Runtime"):
                        self.send(f"{dom}.enable", session=sid)
                    self.send("Runtime.runIfWaitingForDebugger", session=sid)
        self._sessions = seen

    def close(self) -> None:
        self.ws.close()


def _launch(width: int, height: int, profile: str) -> tuple[subprocess.Popen[str], str]:
    cmd = [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}", "about:blank"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    assert proc.stderr is not None
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            break
        m = re.search(r"DevTools listening on (ws://\S+)", line)
        if m:
            port = urllib.parse.urlparse(m.group(1)).port
            return proc, f"http://127.0.0.1:{port}"
    proc.kill()
    raise BrowserError("Chromium did not start (no 'DevTools listening' line within 60 s)")


def _page_ws(http: str) -> str:
    with urllib.request.urlopen(f"{http}/json/list", timeout=10) as r:  # loopback only
        targets = json.loads(r.read())
    pages = [t for t in targets if t.get("type") == "page"]
    if not pages:
        raise BrowserError("Chromium has no page target")
    return pages[0]["webSocketDebuggerUrl"]


def _msg_text(ev: dict[str, Any]) -> str:
    p = ev.get("params", {})
    if ev["method"] == "Runtime.consoleAPICalled":
        return " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
    if ev["method"] == "Log.entryAdded":
        e = p.get("entry", {})
        return f"{e.get('text', '')} ({e.get('url', '')})"
    if ev["method"] == "Runtime.exceptionThrown":
        d = p.get("exceptionDetails", {})
        return str(d.get("exception", {}).get("description") or d.get("text", ""))
    return json.dumps(p)[:500]


def _small_shot(cdp: _Cdp) -> bytes:
    got = cdp.send("Page.captureScreenshot", {"format": "jpeg", "quality": 30})
    return base64.b64decode(got["data"])


def _wait_drawn(cdp: _Cdp, end: float) -> float:
    """The moment the picture stopped changing: low-quality screenshots until two in a row are identical (and
    the page is not blank); returns the time of the first of the two."""
    prev, prev_t = None, time.monotonic()
    while time.monotonic() < end:
        t = time.monotonic()
        shot = _small_shot(cdp)
        if prev is not None and shot == prev and _not_blank(shot):
            return prev_t
        prev, prev_t = shot, t
        cdp.pump(0.1)
    raise BrowserError("the page did not settle on a picture within the time limit")


def _not_blank(png: bytes) -> bool:
    import io

    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float32)
    return bool(a.std() > 8)


def _wait_data(cdp: _Cdp, end: float, quiet_s: float) -> float | None:
    """Pump the page until its scene data is in: the embedded page's ready message on the console, or no
    websocket frame for ``quiet_s`` after the last one; returns that moment (``time.monotonic``), None at ``end``."""
    data_t = None
    while time.monotonic() < end and data_t is None:
        cdp.pump(0.05)
        cdp.attach_workers()
        if any(e["method"] == "Runtime.consoleAPICalled" and EMBED_READY in _msg_text(e) for _, e in cdp.events):
            data_t = next(t for t, e in cdp.events if e["method"] == "Runtime.consoleAPICalled"
                          and EMBED_READY in _msg_text(e))
            break
        frames = [t for t, e in cdp.events if e["method"] == "Network.webSocketFrameReceived"]
        if frames and time.monotonic() - frames[-1] >= quiet_s:
            data_t = frames[-1]
    return data_t


def _collect_events(res: PageResult, events: list[tuple[float, dict[str, Any]]]) -> None:
    """Fill ``res`` from the page's CDP events: request and websocket URLs, websocket frames received,
    exceptions and console / log errors, warnings."""
    for _, e in events:
        m, p = e["method"], e.get("params", {})
        if m == "Network.requestWillBeSent":
            res.requests.append(p.get("request", {}).get("url", ""))
        elif m == "Network.webSocketCreated":
            res.requests.append(p.get("url", ""))
        elif m == "Network.webSocketFrameReceived":
            res.ws_frames += 1
        elif m == "Runtime.exceptionThrown":
            res.errors.append(_msg_text(e))
        elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            res.errors.append(_msg_text(e))
        elif m == "Runtime.consoleAPICalled" and p.get("type") == "warning":
            res.warnings.append(_msg_text(e))
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            res.errors.append(_msg_text(e))
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "warning":
            res.warnings.append(_msg_text(e))


def open_page(url: str, *, width: int = 1280, height: int = 800, timeout: float = 300.0, settle_s: float = 1.5,
              hide_notifications: bool = True, quiet_s: float = 1.0,
              click: tuple[float, float] | None = None) -> PageResult:
    """Load ``url`` in a fresh headless Chromium (own temporary profile), wait for the scene (the embedded data
    decoded, or the websocket's initial burst over: no message for ``quiet_s``), let it draw for ``settle_s`` and
    take a screenshot of the ``width`` × ``height`` viewport. ``click``: a left click at these CSS pixels once the
    scene is drawn (before the screenshot), as a person selecting a grasp would."""
    with tempfile.TemporaryDirectory(prefix="gf-chromium-", ignore_cleanup_errors=True) as profile:
        proc, http = _launch(width, height, profile)
        cdp = None
        try:
            cdp = _Cdp(_page_ws(http))
            for dom in ("Page", "Runtime", "Log", "Network"):
                cdp.send(f"{dom}.enable")
            cdp.send("Target.setAutoAttach", {"autoAttach": True, "waitForDebuggerOnStart": True, "flatten": True})
            cdp.send("Emulation.setDeviceMetricsOverride",
                     {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})
            t0 = time.monotonic()
            cdp.send("Page.navigate", {"url": url})
            end = t0 + timeout
            data_t = _wait_data(cdp, end, quiet_s)
            if data_t is None:
                raise BrowserError(f"{url}: the scene did not arrive within {timeout:.0f} s")
            data_s = data_t - t0
            draw_t = _wait_drawn(cdp, end)
            cdp.pump(settle_s)
            if click is not None:
                for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
                    cdp.send("Input.dispatchMouseEvent", {"type": kind, "x": float(click[0]), "y": float(click[1]),
                                                          "button": "left" if kind != "mouseMoved" else "none",
                                                          "clickCount": 1 if kind != "mouseMoved" else 0})
                    cdp.pump(0.3)
                cdp.pump(settle_s)
            if hide_notifications:
                cdp.send("Runtime.evaluate", {"expression": HIDE_NOTIFICATIONS})
                cdp.pump(0.2)
            got = cdp.send("Runtime.evaluate", {"expression": (
                "JSON.stringify(Array.from(document.querySelectorAll('canvas')).map(function(c){"
                "var r=c.getBoundingClientRect();return [r.left,r.top,r.width,r.height]}))"), "returnByValue": True})
            rects = json.loads(got.get("result", {}).get("value", "[]") or "[]")
            canvas = tuple(max(rects, key=lambda r: r[2] * r[3])) if rects else (0.0, 0.0, 0.0, 0.0)
            shot = cdp.send("Page.captureScreenshot", {"format": "png"})
            png = base64.b64decode(shot["data"])
            res = PageResult(png=png, load_s=draw_t - t0, data_s=data_s, canvas=canvas)  # type: ignore[arg-type]
            _collect_events(res, cdp.events)
            return res
        finally:
            if cdp is not None:
                cdp.close()
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
