"""The trackball page's server: steer the rig live from a browser, inside its limits.

One small HTTP server (loopback unless asked otherwise) and one control thread:

- the page (``GET /``) posts drags (``POST /drag`` ``{"type": "start"|"move"|"end", "x", "y"}`` in
  ball radii) and polls ``GET /state``; ``POST /capture`` keeps the current pose as a keyframe and
  ``POST /save`` writes the keyframes as a move file that ``rigctl drive`` accepts; ``GET
  /frame.png`` is the view through the rig's camera (rendered from the measured pose, when an
  offscreen GL backend works);
- a drag becomes a camera orientation (:mod:`rigctl.trackball`), the orientation joint angles
  (:mod:`rigctl.kinematics`: the branch nearest the present pose, within the limits), and the
  joint angles a target for the online trajectory (:class:`rigctl.follow.Follower`, Ruckig),
  streamed each cycle through :class:`rigctl.stream.Streamer`'s limit check, with the Bus
  Watchdog armed;
- when the page stops polling for :data:`DISCONNECT_AFTER` seconds, the head brakes and holds.

Malformed requests get a 400 reply with ``{"error": ...}``, never a crash.  Two pages at once
share one head: the last drag wins.
"""

from __future__ import annotations

import ipaddress
import json
import math
import os
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources

import numpy as np

from . import kinematics
from .bus import Bus
from .errors import RigctlError
from .frames import pan_tilt_to_quat
from .live import LiveHead
from .rig import Rig
from .trackball import MODES, Drag

__all__ = ["TrackballServer", "DISCONNECT_AFTER", "parse_listen"]

#: Seconds without a request from the page after which the head stops.
DISCONNECT_AFTER = 1.0


def parse_listen(text: str, allow_remote: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port); a non-loopback host only with `allow_remote`."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        port_number = int(port)
        if not 0 <= port_number <= 65535:
            raise ValueError
    except ValueError:
        raise RigctlError(f"--listen {text}: {port!r} is not a port number", hint="e.g. --listen 127.0.0.1:8765") from None
    host = host.strip("[]") or "127.0.0.1"
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        raise RigctlError(f"--listen {text}: {host!r} is not an IP address", hint="e.g. 127.0.0.1") from None
    if not loopback and not allow_remote:
        raise RigctlError(f"--listen {text}: {host} is not a loopback address; anyone on the network could steer the rig",
                          hint="add --allow-remote if that is what you want")
    return host, port_number


class TrackballServer:
    """Serve the trackball page for a rig on a bus.

    Parameters
    ----------
    bus : Bus
    rig : Rig
    listen : (host, port)
        Port 0 picks a free one (see :attr:`address`).
    rate : float
        Control rate, Hz.
    mode : {'shoemake', 'bell'}
    view : bool
        Offer the rendered camera view.
    allow_remote : bool
        Allow a non-loopback `listen` host.
    moves_dir : str
        Where ``POST /save`` writes move files.
    """

    def __init__(self, bus: Bus, rig: Rig, listen: tuple[str, int] = ("127.0.0.1", 8765), rate: float = 50.0,
                 mode: str = "shoemake", view: bool = True, allow_remote: bool = False, moves_dir: str = ".") -> None:
        parse_listen(f"{listen[0]}:{listen[1]}", allow_remote)
        if mode not in MODES:
            raise RigctlError(f"--mode {mode!r}: expected one of {', '.join(MODES)}", hint="--mode shoemake")
        self.bus, self.rig, self.rate, self.mode = bus, rig, float(rate), mode
        self.moves_dir = moves_dir
        self.head = LiveHead(bus, rig, rate, quiet_after=DISCONNECT_AFTER)
        self.follower = self.head.follower
        self._lock = self.head.lock
        here = self.head.pose()
        self.orientation = pan_tilt_to_quat(*here)
        self.roll_residual = 0.0
        self.keyframes: list[tuple[float, float]] = []
        self._drag: Drag | None = None
        self._renderer = None
        self._render_thread = None
        self._view = view
        server_class = ThreadingHTTPServer
        if ":" in listen[0]:
            import socket

            server_class = type("ThreadingHTTPServer6", (ThreadingHTTPServer,), {"address_family": socket.AF_INET6})
        try:
            self._httpd = server_class(listen, self._handler())
        except OSError as exc:
            raise RigctlError(f"cannot listen on {listen[0]}:{listen[1]}: {exc.strerror or exc}",
                              hint="choose another port with --listen 127.0.0.1:PORT") from None
        self._httpd.daemon_threads = True
        self._threads: list[threading.Thread] = []

    @property
    def measured(self) -> np.ndarray:
        """The head's measured (pan, tilt), rad."""
        return self.head.measured

    @property
    def address(self) -> tuple[str, int]:
        return self._httpd.server_address[:2]

    @property
    def url(self) -> str:
        host, port = self.address
        return f"http://{host}:{port}/"

    # ------------------------------------------------------------------ state

    def state(self) -> dict:
        with self._lock:
            pan, tilt = self.measured
            return {
                "pan_deg": math.degrees(pan), "tilt_deg": math.degrees(tilt),
                "target_pan_deg": math.degrees(self.follower.target[0]),
                "target_tilt_deg": math.degrees(self.follower.target[1]),
                "roll_residual_deg": math.degrees(self.roll_residual),
                "keyframes": len(self.keyframes), "dragging": self._drag is not None,
                "view": self._view, "error": self.head.error,
            }

    def drag(self, kind: str, x: float, y: float) -> dict:
        if kind not in ("start", "move", "end"):
            raise ValueError(f"drag type {kind!r}: expected start, move or end")
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError("x and y must be finite numbers")
        with self._lock:
            if kind == "start" or self._drag is None:
                self._drag = Drag(self.orientation, x, y, self.mode)
            q = self._drag.to(x, y)
            self.orientation = q
            target, roll = self._joint_target(q)
            self.roll_residual = roll
            clamped = self.follower.set_target(target)
            if kind == "end":
                self._drag = None
            return {"ok": True, "target_pan_deg": math.degrees(clamped[0]), "target_tilt_deg": math.degrees(clamped[1])}

    def _joint_target(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """The joint angles for orientation q nearest the present command, within the limits."""
        ik = kinematics.inverse(q)
        here = self.follower.position
        options = [(float(ik.pan), float(ik.tilt), float(ik.roll))]
        if self.rig.flip_over:
            options.append((float(ik.pan_b), float(ik.tilt_b), float(ik.roll_b)))
        best = None
        for pan, tilt, roll in options:
            pan = pan + 2 * math.pi * round((here[0] - pan) / (2 * math.pi))  # the nearest turn
            for p in (pan, pan - 2 * math.pi, pan + 2 * math.pi):
                inside = self.rig.pan.within(p) and self.rig.tilt.within(tilt)
                cost = (0 if inside else 1e3) + abs(p - here[0]) + abs(tilt - here[1])
                if best is None or cost < best[0]:
                    best = (cost, p, tilt, roll)
        return np.array(best[1:3]), best[3]

    def capture(self) -> dict:
        with self._lock:
            self.keyframes.append(tuple(float(v) for v in self.measured))
            return {"keyframes": len(self.keyframes)}

    def save(self, path: str | None = None) -> dict:
        with self._lock:
            keys = list(self.keyframes)
        if len(keys) < 2:
            raise ValueError("capture at least two keyframes first")
        if path is None:
            path = os.path.join(self.moves_dir, time.strftime("trackball-%Y%m%d-%H%M%S.toml"))
        lines = ['# Keyframes captured with rigctl trackball (2 s apart; edit the times as you like).',
                 'name = "trackball capture"', 'interpolation = "smooth"', 'easing = "rest"', ""]
        for k, (pan, tilt) in enumerate(keys):
            lines += ["[[keyframe]]", f"t = {2.0 * k:.1f}", f"pan = {math.degrees(pan):.3f}",
                      f"tilt = {math.degrees(tilt):.3f}", ""]
        tmp = path + ".part"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write("\n".join(lines))
        os.replace(tmp, path)
        return {"path": path, "keyframes": len(keys)}

    def frame_png(self) -> bytes:
        """The view through the rig's camera at the measured pose, PNG.

        A GL context belongs to the thread that made it, and each request has its own thread, so
        one render thread owns the renderer and the requests wait for it.
        """
        with self._lock:
            pan, tilt = self.measured
        return self._render_pool().submit(self._render_png, pan, tilt).result(timeout=30)

    def _render_pool(self):
        if self._render_thread is None:
            from concurrent.futures import ThreadPoolExecutor

            self._render_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rigctl-trackball-render")
        return self._render_thread

    def _render_png(self, pan: float, tilt: float) -> bytes:
        import io

        import matplotlib.image as mpimg

        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(400, 300, view="camera")
        buf = io.BytesIO()
        mpimg.imsave(buf, self._renderer.frame(pan, tilt), format="png")
        return buf.getvalue()

    def _handler(self):
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def _send(self, code: int, body: bytes, ctype: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def _json(self, code: int, obj: dict) -> None:
                self._send(code, json.dumps(obj).encode(), "application/json")

            def do_GET(self):  # noqa: N802 - http.server's name
                server.head.heartbeat()
                path = self.path.split("?")[0]
                if path == "/":
                    page = (resources.files("rigctl") / "web" / "trackball.html").read_bytes()
                    self._send(200, page, "text/html; charset=utf-8")
                elif path == "/state":
                    self._json(200, server.state())
                elif path == "/frame.png" and server._view:
                    try:
                        self._send(200, server.frame_png(), "image/png")
                    except RigctlError as exc:
                        server._view = False
                        self._json(503, {"error": exc.message})
                else:
                    self._json(404, {"error": f"no such page {path}"})

            def do_POST(self):  # noqa: N802 - http.server's name
                server.head.heartbeat()
                try:
                    n = int(self.headers.get("Content-Length") or 0)
                    if n > 65536:
                        raise ValueError("request too large")
                    raw = self.rfile.read(n) if n else b"{}"
                    body = json.loads(raw or b"{}")
                    if not isinstance(body, dict):
                        raise ValueError("expected a JSON object")
                    if self.path == "/drag":
                        x, y = body.get("x"), body.get("y")
                        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (x, y)):
                            raise ValueError("drag needs numbers x and y")
                        self._json(200, server.drag(str(body.get("type")), float(x), float(y)))
                    elif self.path == "/capture":
                        self._json(200, server.capture())
                    elif self.path == "/save":
                        self._json(200, server.save(body.get("path")))
                    else:
                        self._json(404, {"error": f"no such action {self.path}"})
                except (ValueError, TypeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
                    self._json(400, {"error": str(exc)})
                except OSError as exc:
                    self._json(500, {"error": f"cannot write: {exc.strerror or exc}"})

        return Handler

    # ------------------------------------------------------------------ running

    def start(self) -> "TrackballServer":
        """Serve and steer in background threads (returns at once)."""
        self.head.start()
        th = threading.Thread(target=self._httpd.serve_forever, name="rigctl-trackball-http", daemon=True)
        th.start()
        self._threads.append(th)
        return self

    def stop(self) -> None:
        """Stop steering (the head holds), stop serving."""
        self.head.stop()
        self._httpd.shutdown()
        self._httpd.server_close()
        for th in self._threads:
            th.join(10)
        if self._render_thread is not None:
            if self._renderer is not None:
                self._render_thread.submit(self._renderer.close).result(timeout=30)
            self._render_thread.shutdown()
