"""`rigctl serve --rotctld` with Hamlib's own client (`rotctl -m 2`, Debian libhamlib-utils via .ci/run)."""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.bus import Bus
from rigctl.live import LiveHead
from rigctl.rig import default_rig
from rigctl.rotctld import RotctldServer

ROOT = Path(__file__).parents[1]
ROTCTL = shutil.which("rotctl")


@pytest.fixture(scope="module")
def server():
    bus = Bus("sim")
    head = LiveHead(bus, default_rig(), 50).start()
    srv = RotctldServer(head, ("127.0.0.1", 0)).start()
    yield srv
    srv.stop()
    head.stop()
    bus.close()


def ask(srv, *lines):
    with socket.create_connection(srv.address, timeout=5) as s:
        f = s.makefile("rwb")
        out = []
        for line in lines:
            f.write(line.encode() + b"\n")
            f.flush()
            time.sleep(0.05)
        s.shutdown(socket.SHUT_WR)
        return f.read().decode()


needs_rotctl = pytest.mark.skipif(ROTCTL is None, reason="no rotctl here (.ci/run installs Debian's libhamlib-utils)")


def rotctl(srv, *args):
    host, port = srv.address
    return subprocess.run([ROTCTL, "-m", "2", "-r", f"{host}:{port}", *map(str, args)], capture_output=True,
                          text=True, timeout=30)


@needs_rotctl
def test_rotctl_set_then_get_reaches_the_position(server):
    r = rotctl(server, "P", -30, 45)  # az -30: 30° west of north = pan +30°
    assert r.returncode == 0, r.stderr
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        r = rotctl(server, "p")
        az, el = (float(x) for x in r.stdout.split()[:2])
        if abs(az + 30) < 0.5 and abs(el - 45) < 0.5:
            break
        time.sleep(0.2)
    assert az == pytest.approx(-30, abs=0.5) and el == pytest.approx(45, abs=0.5)
    assert math.degrees(server.head.pose()[0]) == pytest.approx(30, abs=0.5)


@needs_rotctl
def test_rotctl_out_of_range_is_refused(server):
    r = rotctl(server, "P", 100, 170)  # elevation beyond the rig's 150°
    assert r.returncode != 0
    assert ask(server, "P 400 10") == "RPRT -1\n"  # and by the server itself


def test_replies_mirror_hamlib_rotctld(server):
    assert ask(server, "_") == "rigctl sim pan-tilt (2x XM430-W350)\n"
    state = ask(server, "\\dump_state").splitlines()
    assert state[:2] == ["1", "2"] and state[-1] == "done"
    assert "min_az=-270.000000" in state and "max_el=150.000000" in state and "flip=1" in state
    ext = ask(server, "+p").splitlines()
    assert ext[0] == "get_pos:" and ext[1].startswith("Azimuth: ") and ext[-1] == "RPRT 0"
    assert ask(server, ";p").count(";") == 3
    assert ask(server, "S") == "RPRT 0\n" and ask(server, "\\stop") == "RPRT 0\n"
    assert ask(server, "M 8 50", "S") == "RPRT 0\nRPRT 0\n"
    assert ask(server, "X") == "RPRT -4\n" and ask(server, "P a b") == "RPRT -1\n"
    assert ask(server, "M 3 50") == "RPRT -1\n"


def test_continuous_move_and_stop(server):
    start = server.head.pose()
    ask(server, "M 16 100")  # right: clockwise, the pan decreases
    time.sleep(0.6)
    ask(server, "S")
    time.sleep(0.8)
    a = server.head.pose()
    time.sleep(0.4)
    b = server.head.pose()
    assert a[0] < start[0] - math.radians(10)
    assert abs(b[0] - a[0]) < math.radians(0.3)  # stopped


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet=st.characters(min_codepoint=0, max_codepoint=0x7F), max_size=40))
def test_fuzz_the_parser_never_crashes(server, line):
    if not line.strip():
        return
    reply, close = server.execute(line.strip())
    assert isinstance(reply, str) and isinstance(close, bool)
    assert reply == "" or reply.endswith("\n")


def test_serve_exits_0_on_sigterm_and_holds():
    proc = subprocess.Popen([sys.executable, "-m", "rigctl", "serve", "--rotctld", "127.0.0.1:0"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    line = proc.stdout.readline()
    if "rotctld (TCP) on 127.0.0.1:" not in line:
        proc.kill()
        pytest.fail(f"unexpected first line {line!r}: {proc.stderr.read()}")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(20) == 0
    r = subprocess.run([sys.executable, "-m", "rigctl", "serve"], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "--rotctld" in r.stderr and "--visca" in r.stderr
    r = subprocess.run([sys.executable, "-m", "rigctl", "serve", "--rotctld", "0.0.0.0:4533"], capture_output=True,
                       text=True, cwd=ROOT)
    assert r.returncode == 2 and "loopback" in r.stderr


def test_two_clients_at_once_the_last_command_wins(server):
    with socket.create_connection(server.address, timeout=5) as a, socket.create_connection(server.address, timeout=5) as b:
        fa, fb = a.makefile("rwb"), b.makefile("rwb")
        fa.write(b"P 10 20\n"); fa.flush()
        assert fa.readline() == b"RPRT 0\n"
        fb.write(b"P -20 30\n"); fb.flush()
        assert fb.readline() == b"RPRT 0\n"
        target = server.head.follower.target
        assert math.degrees(target[0]) == pytest.approx(20) and math.degrees(target[1]) == pytest.approx(30)
        fa.write(b"p\n"); fa.flush()
        assert len([fa.readline(), fa.readline()]) == 2  # both clients are still served
