"""The trackball server end to end over HTTP, as the page talks to it, against the twin."""

from __future__ import annotations

import json
import math
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from rigctl.bus import Bus
from rigctl.errors import RigctlError
from rigctl.path import load_move
from rigctl.rig import default_rig
from rigctl.trackball_server import TrackballServer, parse_listen


def call(url, path, body=None):
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    req = urllib.request.Request(url.rstrip("/") + path, data=data, method="POST" if data is not None else "GET",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


@pytest.fixture
def server(tmp_path):
    bus = Bus("sim")
    srv = TrackballServer(bus, default_rig(), ("127.0.0.1", 0), rate=50, view=False, moves_dir=str(tmp_path)).start()
    yield srv
    srv.stop()
    bus.close()


def state(srv):
    code, body = call(srv.url, "/state")
    assert code == 200
    return json.loads(body)


def test_the_page_is_served(server):
    code, body = call(server.url, "/")
    assert code == 200 and b"rigctl trackball" in body and b"/drag" in body


def test_a_drag_to_the_right_pans_the_head_left(server):
    assert call(server.url, "/drag", {"type": "start", "x": 0.0, "y": 0.0})[0] == 200
    for k in range(1, 11):
        code, body = call(server.url, "/drag", {"type": "move", "x": 0.05 * k, "y": 0.0})
        assert code == 200
    reply = json.loads(body)
    assert reply["target_pan_deg"] == pytest.approx(60.0, abs=0.5)  # 2 × asin(0.5)
    call(server.url, "/drag", {"type": "end", "x": 0.5, "y": 0.0})
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        s = state(server)
        if abs(s["pan_deg"] - 60.0) < 1.0:
            break
        time.sleep(0.1)
    assert s["pan_deg"] == pytest.approx(60.0, abs=1.0) and abs(s["tilt_deg"]) < 1.0


def test_targets_are_clamped_to_the_limits(server):
    call(server.url, "/drag", {"type": "start", "x": 0.0, "y": 0.0})
    code, body = call(server.url, "/drag", {"type": "move", "x": 0.0, "y": 0.99})  # far down
    assert code == 200
    assert json.loads(body)["target_tilt_deg"] >= -60.0 - 1e-9  # the rig's tilt minimum


def test_capture_and_save_write_a_move_file_rigctl_drive_accepts(server, tmp_path):
    assert json.loads(call(server.url, "/capture", {})[1])["keyframes"] == 1
    code, body = call(server.url, "/save", {})
    assert code == 400 and b"two keyframes" in body
    call(server.url, "/drag", {"type": "start", "x": 0.0, "y": 0.0})
    call(server.url, "/drag", {"type": "end", "x": 0.3, "y": 0.2})
    time.sleep(1.5)
    call(server.url, "/capture", {})
    code, body = call(server.url, "/save", {"path": str(tmp_path / "taught.toml")})
    assert code == 200
    move = load_move(tmp_path / "taught.toml")
    assert len(move.keyframes) == 2 and move.duration == pytest.approx(2.0)


@pytest.mark.parametrize("body", [b"not json", b"[1, 2]", json.dumps({"type": "move", "x": "a", "y": 0}).encode(),
                                  json.dumps({"type": "spin", "x": 0, "y": 0}).encode(),
                                  json.dumps({"type": "move", "x": 1e400, "y": 0}).encode().replace(b"Infinity", b"1e999")])
def test_malformed_messages_get_an_error_reply_not_a_crash(server, body):
    code, reply = call(server.url, "/drag", body)
    assert code == 400 and "error" in json.loads(reply)
    assert state(server)["error"] is None  # still steering


def test_motion_stops_when_the_page_goes_away(server):
    call(server.url, "/drag", {"type": "start", "x": 0.0, "y": 0.0})
    call(server.url, "/drag", {"type": "move", "x": 0.95, "y": 0.0})  # a big turn
    time.sleep(0.3)
    server.head.last_seen = time.monotonic() - 5  # the page stopped polling
    time.sleep(1.5)
    a = server.follower.position.copy()
    time.sleep(0.5)
    assert np.allclose(server.follower.position, a, atol=1e-6)  # braked and at rest
    assert abs(math.degrees(a[0])) < 100  # well short of the 144° target: it stopped


def test_non_loopback_addresses_need_asking():
    with pytest.raises(RigctlError, match="not a loopback"):
        parse_listen("0.0.0.0:8765")
    assert parse_listen("0.0.0.0:8765", allow_remote=True) == ("0.0.0.0", 8765)
    assert parse_listen("127.0.0.1:0") == ("127.0.0.1", 0)
    assert parse_listen("[::1]:9000") == ("::1", 9000)
    with pytest.raises(RigctlError, match="port"):
        parse_listen("127.0.0.1:http")


def test_the_live_camera_view(tmp_path):
    bus = Bus("sim")
    srv = TrackballServer(bus, default_rig(), ("127.0.0.1", 0), view=True, moves_dir=str(tmp_path)).start()
    try:
        code, body = call(srv.url, "/frame.png")
        if code == 503:
            pytest.skip("no offscreen OpenGL here: " + json.loads(body)["error"])
        assert code == 200 and body[:8] == b"\x89PNG\r\n\x1a\n"
        import io

        import matplotlib.image as mpimg

        img = mpimg.imread(io.BytesIO(body))
        assert img.shape[:2] == (300, 400) and img.std() > 0.02
        assert call(srv.url, "/frame.png")[0] == 200  # again, from another request thread
    finally:
        srv.stop()
        bus.close()
