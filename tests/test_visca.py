"""`rigctl serve --visca` driven by the PyPI client `visca-over-ip`, plus the protocol's edges."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rigctl.bus import Bus
from rigctl.live import LiveHead
from rigctl.rig import default_rig
from rigctl.visca import BUFFER_FULL, SYNTAX_ERROR, ViscaServer

visca_over_ip = pytest.importorskip("visca_over_ip", reason="the visca-over-ip client is a test extra")
ROOT = Path(__file__).parents[1]
UNITS = 2448 / 170


@pytest.fixture
def visca(tmp_path):
    bus = Bus("sim")
    head = LiveHead(bus, default_rig(), 50).start()
    # The client binds the same UDP port on the wildcard address: serve on another loopback address.
    srv = ViscaServer(head, ("127.0.0.2", 0), presets=str(tmp_path / "presets.json")).start()
    cam = visca_over_ip.Camera("127.0.0.2", port=srv.address[1])
    yield cam, srv, head
    cam.close_connection()
    srv.stop()
    head.stop()
    bus.close()


def wait_until(fn, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if fn():
            return True
        time.sleep(0.1)
    return False


def test_absolute_move_and_position_inquiry(visca):
    cam, srv, head = visca
    assert cam.get_pantilt_position() == (0, 0) or max(map(abs, cam.get_pantilt_position())) < 10
    cam.pantilt(20, 20, round(45 * UNITS), round(30 * UNITS))
    assert wait_until(lambda: abs(cam.get_pantilt_position()[0] - 45 * UNITS) < 10)
    pan, tilt = cam.get_pantilt_position()
    assert pan / UNITS == pytest.approx(45, abs=0.7) and tilt / UNITS == pytest.approx(30, abs=0.7)
    assert math.degrees(head.pose()[0]) == pytest.approx(45, abs=0.7)  # positive VISCA pan is rigctl's (left)


def test_continuous_drive_and_stop(visca):
    cam, srv, head = visca
    cam.pantilt(-12, 0)  # the client's sign; one axis moving, the other at speed 0
    time.sleep(0.6)
    cam.pantilt(0, 0)
    time.sleep(0.8)
    a = cam.get_pantilt_position()
    time.sleep(0.4)
    b = cam.get_pantilt_position()
    assert abs(a[0]) > 5 * UNITS  # it moved
    assert abs(b[0] - a[0]) <= 3  # and stopped


def test_presets_survive_a_restart(visca, tmp_path):
    cam, srv, head = visca
    cam.pantilt(20, 20, round(-30 * UNITS), round(10 * UNITS))
    assert wait_until(lambda: abs(cam.get_pantilt_position()[0] + 30 * UNITS) < 10)
    cam.save_preset(5)
    cam.pantilt_home()
    assert wait_until(lambda: abs(cam.get_pantilt_position()[0]) < 10)
    saved = json.loads((tmp_path / "presets.json").read_text())
    assert "5" in saved
    restarted = ViscaServer(head, ("127.0.0.3", 0), presets=str(tmp_path / "presets.json"))
    assert restarted.presets["5"] == pytest.approx(saved["5"])
    restarted._sock.close()
    cam.recall_preset(5)
    assert wait_until(lambda: abs(cam.get_pantilt_position()[0] + 30 * UNITS) < 10)


def raw(srv, payload_type: int, payload: bytes, seq: int = 7, length: int | None = None):
    n = len(payload) if length is None else length
    return srv.handle(payload_type.to_bytes(2, "big") + n.to_bytes(2, "big") + seq.to_bytes(4, "big") + payload,
                      ("127.0.0.1", 9))


def test_protocol_edges(visca):
    cam, srv, head = visca
    ack, done = raw(srv, 0x0100, bytes.fromhex("81 01 06 01 05 05 03 03 FF"), seq=42)
    assert ack[:2] == b"\x01\x11" and ack[4:8] == (42).to_bytes(4, "big")  # the sequence number is echoed
    assert (ack[8:], done[8:]) == (bytes.fromhex("90 41 FF"), bytes.fromhex("90 51 FF"))
    assert raw(srv, 0x0200, b"\x01")[0][8:] == b"\x01"  # sequence reset acknowledged
    assert raw(srv, 0x0100, bytes.fromhex("81 01 06 01 05 05 03"))[0][8:] == SYNTAX_ERROR  # no terminator
    assert raw(srv, 0x0100, bytes.fromhex("81 01 06 01 05 FF"), length=9)[0][8:] == SYNTAX_ERROR  # length lies
    assert raw(srv, 0x0100, bytes.fromhex("81 01 06 77 FF"))[0][8:] == SYNTAX_ERROR
    assert raw(srv, 0x0100, bytes.fromhex("81 01 04 07 02 FF"))[0][8:] == bytes.fromhex("90 61 41 FF")  # zoom
    move = bytes.fromhex("81 01 06 02 01 01 00 05 00 00 00 00 00 00 FF")  # slowly, far
    first = raw(srv, 0x0100, move, seq=1)[0][8:]
    second = raw(srv, 0x0100, move, seq=2)[0][8:]
    third = raw(srv, 0x0100, move, seq=3)[0][8:]
    assert (first, second, third) == (bytes.fromhex("90 41 FF"), bytes.fromhex("90 42 FF"), BUFFER_FULL)
    assert raw(srv, 0x0100, bytes.fromhex("81 01 00 01 FF"))[0][8:] == bytes.fromhex("90 50 FF")  # clears


def test_cancel_stops_the_move_and_frees_its_socket(visca):
    cam, srv, head = visca
    move = bytes.fromhex("81 01 06 02 01 01 00 05 00 00 00 00 00 00 FF")  # slowly, to pan +5 * 16^3 units
    assert raw(srv, 0x0100, move, seq=1)[0][8:] == bytes.fromhex("90 41 FF")
    assert wait_until(lambda: head.pose()[0] > math.radians(1))
    assert raw(srv, 0x0100, bytes.fromhex("81 21 FF"))[0][8:] == bytes.fromhex("90 61 04 FF")  # canceled
    assert raw(srv, 0x0100, bytes.fromhex("81 21 FF"))[0][8:] == bytes.fromhex("90 61 05 FF")  # nothing left
    assert raw(srv, 0x0100, bytes.fromhex("81 23 FF"))[0][8:] == SYNTAX_ERROR  # there is no socket 3
    time.sleep(1.0)
    stopped = head.pose()[0]
    time.sleep(0.5)
    assert head.pose()[0] == pytest.approx(stopped, abs=math.radians(0.2))  # holding
    assert stopped < math.radians(5 * 16**3 / UNITS) - math.radians(10)  # well short of the target
    assert raw(srv, 0x0100, move, seq=2)[0][8:] == bytes.fromhex("90 41 FF")  # socket 1 is free again


def test_cancelling_a_replaced_move_leaves_the_newer_one_running(visca):
    cam, srv, head = visca
    left = bytes.fromhex("81 01 06 02 01 01 00 05 00 00 00 00 00 00 FF")  # slowly, pan +
    right = bytes.fromhex("81 01 06 02 01 01 0F 0B 00 00 00 00 00 00 FF")  # slowly, pan −
    assert raw(srv, 0x0100, left, seq=1)[0][8:] == bytes.fromhex("90 41 FF")
    assert raw(srv, 0x0100, right, seq=2)[0][8:] == bytes.fromhex("90 42 FF")  # replaces it
    assert raw(srv, 0x0100, bytes.fromhex("81 21 FF"))[0][8:] == bytes.fromhex("90 61 04 FF")
    assert wait_until(lambda: head.pose()[0] < math.radians(-3))  # still on its way to the newer target
    assert 2 in srv._pending and 1 not in srv._pending
    # Cancelling the move the head is making stops it, and nothing is left pending.
    assert raw(srv, 0x0100, left, seq=3)[0][8:] == bytes.fromhex("90 41 FF")
    assert raw(srv, 0x0100, bytes.fromhex("81 21 FF"))[0][8:] == bytes.fromhex("90 61 04 FF")
    assert srv._pending == {}


def test_identity_power_and_speed_inquiries(visca):
    cam, srv, head = visca
    version = raw(srv, 0x0110, bytes.fromhex("81 09 00 02 FF"))[0][8:]
    assert version[:2] == b"\x90\x50" and version[2:4] == b"\x00\x20" and version[-2:] == b"\x02\xff"
    assert len(version) == 10
    assert raw(srv, 0x0110, bytes.fromhex("81 09 04 00 FF"))[0][8:] == bytes.fromhex("90 50 02 FF")
    assert raw(srv, 0x0110, bytes.fromhex("81 09 06 11 FF"))[0][8:] == bytes.fromhex("90 50 18 17 FF")
    assert raw(srv, 0x0110, bytes.fromhex("81 09 04 47 FF"))[0][8:] == bytes.fromhex("90 60 41 FF")  # no zoom


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=40))
def test_fuzz_never_crashes(visca, data):
    cam, srv, head = visca
    for reply in srv.handle(data, ("127.0.0.1", 9)):
        assert isinstance(reply, bytes) and len(reply) >= 8


def test_serve_both_front_ends_and_sigterm(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "rigctl", "serve", "--visca", "127.0.0.2:0", "--rotctld", "127.0.0.1:0",
                             "--visca-presets", str(tmp_path / "p.json")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    line = proc.stdout.readline()
    if not ("VISCA (UDP) on 127.0.0.2:" in line and "rotctld (TCP) on 127.0.0.1:" in line):
        proc.kill()
        pytest.fail(f"unexpected first line {line!r}: {proc.stderr.read()}")
    proc.terminate()
    assert proc.wait(20) == 0
