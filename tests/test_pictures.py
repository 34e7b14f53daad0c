"""Pictures: plots of moves and recordings are valid images; renders have real content."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
MOVES = ROOT / "examples" / "moves"


def rigctl(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "rigctl", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_plot_of_a_move_and_of_a_recording_are_valid_images(tmp_path):
    import matplotlib.image as mpimg

    out = tmp_path / "orbit.png"
    r = rigctl("plot", MOVES / "zenith_orbit.toml", "-o", out)
    assert r.returncode == 0, r.stderr
    img = mpimg.imread(out)
    assert img.shape[0] > 300 and img.shape[1] > 600 and img.std() > 0.05
    rec = tmp_path / "sweep.rec"
    assert rigctl("drive", MOVES / "pan_sweep.toml", "--record", rec).returncode == 0
    svg = tmp_path / "sweep.svg"
    r = rigctl("plot", rec, "-o", svg)
    assert r.returncode == 0, r.stderr
    text = svg.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text and "measured" in text
    r = rigctl("plot", rec, "-o", tmp_path / "x.jpg")
    assert r.returncode == 2 and ".png or .svg" in r.stderr and not (tmp_path / "x.jpg").exists()


def _render(tmp_path, *args):
    r = rigctl("render", *args)
    if r.returncode == 2 and "no offscreen OpenGL" in r.stderr:
        pytest.skip("no offscreen OpenGL here (EGL or OSMesa): " + r.stderr.strip().splitlines()[-1])
    assert r.returncode == 0, r.stderr
    return r


def _frames(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader], (w, h)


def test_render_gives_frames_of_the_requested_size_with_the_rig_in_them(tmp_path):
    out = tmp_path / "sweep.mp4"
    _render(tmp_path, MOVES / "pan_sweep.toml", "-o", out, "--size", "320x120", "--fps", "5")
    frames, size = _frames(out)
    assert size == (320, 120)
    assert len(frames) == 41  # 8 s at 5 fps, both ends
    rig_view = np.stack([f[:, :160] for f in frames]).astype(float)
    cam_view = np.stack([f[:, 160:] for f in frames]).astype(float)
    assert rig_view.std() > 10 and cam_view.std() > 5  # not blank
    # the rig (dark servo boxes, black camera) sits in the middle of the outside view...
    centre = rig_view[:, 30:90, 50:110]
    assert (centre.max(axis=-1) < 50).mean() > 0.02
    # ...and it moves: the pan sweep changes the outside view and the camera's view over time
    assert np.abs(rig_view[0] - rig_view[20]).mean() > 1.0
    assert np.abs(cam_view[0] - cam_view[20]).mean() > 1.0


def test_render_a_recording_to_a_gif_camera_view(tmp_path):
    rec = tmp_path / "r.rec"
    assert rigctl("drive", MOVES / "pan_sweep.toml", "--record", rec).returncode == 0
    out = tmp_path / "cam.gif"
    _render(tmp_path, rec, "-o", out, "--view", "camera", "--size", "96x64", "--fps", "2")
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    frames, size = _frames(out)
    assert size == (96, 64) and len(frames) >= 10


def test_render_refuses_bad_options_without_writing(tmp_path):
    for args, words in ((["-o", tmp_path / "x.avi"], ".mp4 or .gif"), (["-o", tmp_path / "x.mp4", "--size", "big"], "WIDTHxHEIGHT"),
                        (["-o", tmp_path / "x.mp4", "--fps", "0"], "--fps")):
        r = rigctl("render", MOVES / "pan_sweep.toml", *args)
        assert r.returncode == 2 and words in r.stderr
    assert list(tmp_path.iterdir()) == []
