"""The main jobs, as library calls: drive a move, replay a recording, teach by hand, the demo.

The command line (:mod:`rigctl.commands`) is a thin layer over these; tests call them directly.
Each opens the bus on the rig's port (``sim``: the in-process twin on its virtual clock), sets the
servos up for streaming (:class:`rigctl.stream.Streamer`), approaches the first pose slowly,
streams, records, and holds at the end.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .bus import Bus
from .errors import RigctlError
from .frames import pan_tilt_to_look
from .path import Move
from .record import Recording, RecordingWriter, load_recording
from .rig import Rig
from .stream import StreamConfig, Streamer, StreamReport
from .trajectory import JointTrajectory, plan

__all__ = ["DriveResult", "ReplayResult", "drive", "replay", "teach", "pointing_error", "joint_error", "open_bus"]

TICK_DEG = 360.0 / 4096


def open_bus(rig: Rig, port: str | None = None, baud: int | None = None) -> Bus:
    """The bus of `rig` (its port and baud unless given)."""
    return Bus(port or rig.port, baud or rig.baud)


def pointing_error(commanded: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Angle between commanded and measured look directions, rad, per sample (NaN where unmeasured).

    Parameters
    ----------
    commanded, measured : numpy.ndarray, shape (n, 2)
        (pan, tilt) joint angles, rad.
    """
    a = pan_tilt_to_look(commanded[:, 0], commanded[:, 1])
    ok = np.all(np.isfinite(measured), axis=1)
    m = np.where(ok[:, None], measured, 0.0)
    b = pan_tilt_to_look(m[:, 0], m[:, 1])
    err = np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("ij,ij->i", a, b))
    return np.where(ok, err, np.nan)


def joint_error(reference: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Largest joint-angle difference per sample, rad (NaN where either is unmeasured)."""
    d = np.abs(np.asarray(measured) - np.asarray(reference))
    out = np.max(d, axis=1)
    out[~np.all(np.isfinite(d), axis=1)] = np.nan
    return out


def _stats_deg(x: np.ndarray) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if not x.size:
        return math.nan, math.nan
    return float(np.degrees(np.max(x))), float(np.degrees(np.sqrt(np.mean(x * x))))


@dataclass
class DriveResult:
    """A driven move: the trajectory, what the streamer saw, the tracking error."""

    trajectory: JointTrajectory
    report: StreamReport
    approach: StreamReport
    recording: str | None

    @property
    def pointing_error(self) -> np.ndarray:
        return pointing_error(self.report.commanded, self.report.measured)

    def summary(self) -> dict:
        mx, rms = _stats_deg(self.pointing_error)
        late50, late99 = self.report.jitter()
        return {
            "duration_s": float(self.trajectory.duration), "samples": self.report.samples,
            "rate_hz": float(self.trajectory.rate), "max_pointing_error_deg": mx, "rms_pointing_error_deg": rms,
            "missed_deadlines": self.report.missed_deadlines, "lost_replies": self.report.lost_replies,
            "jitter_p50_ms": late50 * 1e3, "jitter_p99_ms": late99 * 1e3, "recording": self.recording,
        }


@dataclass
class ReplayResult:
    """A replayed recording and its repeatability against the recorded measurements."""

    original: Recording
    report: StreamReport
    recording: str | None

    def summary(self) -> dict:
        ref = self.original.measured
        n = min(len(ref), self.report.samples)
        err = joint_error(ref[:n], self.report.measured[:n])
        mx, rms = _stats_deg(err)
        pmx, prms = _stats_deg(pointing_error(ref[:n], self.report.measured[:n]))
        return {
            "samples": self.report.samples, "rms_error_deg": rms, "max_error_deg": mx,
            "rms_error_ticks": rms / TICK_DEG if math.isfinite(rms) else math.nan,
            "rms_pointing_error_deg": prms, "max_pointing_error_deg": pmx,
            "missed_deadlines": self.report.missed_deadlines, "lost_replies": self.report.lost_replies,
            "recording": self.recording,
        }


def drive(move: Move, rig: Rig, *, port: str | None = None, rate: float | None = None,
          record: str | os.PathLike | None = None, policy: str = "fit", config: StreamConfig | None = None,
          bus: Bus | None = None, progress: Callable[[float], None] | None = None,
          release: bool = False) -> DriveResult:
    """Plan `move` for `rig`, approach its first pose, stream it, record it, hold.

    Raises :class:`rigctl.errors.InfeasibleMoveError` if the plan cannot be driven (never sent).
    """
    rate = float(rate or (config.rate if config else rig.rate))
    traj = plan(move, rig, rate=rate, policy=policy)
    if not traj.feasible:
        from .errors import InfeasibleMoveError

        first = traj.violations[0].describe() if traj.violations else "limits exceeded"
        raise InfeasibleMoveError(f"{move.name}: cannot be driven on {rig.name}: {first}",
                                  hint="rigctl plan MOVE --policy fit shows what it would take")
    cfg = replace(config, rate=rate) if config else StreamConfig(rate=rate)
    own = bus is None
    bus = bus or open_bus(rig, port)
    try:
        streamer = Streamer(bus, rig, cfg)
        streamer.setup()
        approach = streamer.approach(np.array([traj.pan[0], traj.tilt[0]]))
        writer = RecordingWriter(record, rig, rate, {"kind": "move", "name": move.name, "file": move.source}) if record else None
        try:
            report = streamer.play(traj.t - traj.t[0], traj.pan, traj.tilt, recorder=writer, progress=progress)
        finally:
            if writer:
                writer.close()
        streamer.hold()
        if release:
            streamer.release()
    finally:
        if own:
            bus.close()
    return DriveResult(traj, report, approach, os.fspath(record) if record else None)


def replay(path: str | os.PathLike, rig: Rig, *, port: str | None = None, speed: float = 1.0,
           record: str | os.PathLike | None = None, config: StreamConfig | None = None, bus: Bus | None = None,
           progress: Callable[[float], None] | None = None) -> ReplayResult:
    """Replay a recording's commands with its timing (÷ `speed`), then compare with what it measured."""
    rec = load_recording(path)
    if rec.samples < 2:
        raise RigctlError(f"{path}: only {rec.samples} samples: nothing to replay", hint="record a longer move")
    if not speed > 0 or not math.isfinite(speed):
        raise RigctlError(f"--speed {speed}: must be a positive number", hint="1 replays at the recorded speed")
    commands = rec.measured if rec.source.get("kind") == "teach" else rec.commanded
    good = np.all(np.isfinite(commands), axis=1)
    if not np.all(good):
        # lost measurements of a teach recording: bridge the gaps linearly
        idx = np.arange(len(commands))
        commands = np.column_stack([np.interp(idx, idx[good], commands[good, j]) for j in range(2)])
    t = (rec.t - rec.t[0]) / speed
    rate = rec.rate * speed
    cfg = config or StreamConfig(rate=rate)
    own = bus is None
    bus = bus or open_bus(rig, port)
    try:
        streamer = Streamer(bus, rig, cfg)
        streamer.setup()
        streamer.approach(commands[0])
        writer = RecordingWriter(record, rig, rate, {"kind": "replay", "of": os.fspath(path), "speed": speed}) if record else None
        try:
            report = streamer.play(t, commands[:, 0], commands[:, 1], recorder=writer, progress=progress)
        finally:
            if writer:
                writer.close()
        streamer.hold()
    finally:
        if own:
            bus.close()
    return ReplayResult(rec, report, os.fspath(record) if record else None)


def teach(path: str | os.PathLike, rig: Rig, *, port: str | None = None, rate: float | None = None,
          duration: float = 10.0, bus: Bus | None = None, progress: Callable[[float], None] | None = None,
          before_each: Callable[[float], None] | None = None) -> Recording:
    """Torque off and record the head's positions while it is moved by hand, for `duration` s.

    `before_each(t)` is called before each sample (tests use it to push the twin's joints).
    """
    from .stream import clock_for

    rate = float(rate or rig.rate)
    if not duration > 0:
        raise RigctlError(f"--duration {duration}: must be positive", hint="e.g. --duration 10")
    own = bus is None
    bus = bus or open_bus(rig, port)
    try:
        streamer = Streamer(bus, rig, StreamConfig(rate=rate))
        for joint in rig.joints:
            bus.expect(joint.servo_id, joint.model)
        streamer.release()
        clock = clock_for(bus)
        n = int(round(duration * rate)) + 1
        t0 = clock.now()
        with RecordingWriter(path, rig, rate, {"kind": "teach"}) as writer:
            for k in range(n):
                t = k / rate
                clock.sleep_until(t0 + t)
                if before_each:
                    before_each(t)
                state = bus.sync_read_positions(streamer.ids, velocity=True)
                q = streamer.to_joint(state.position)
                rates = (float(rig.pan.direction * state.velocity[0]), float(rig.tilt.direction * state.velocity[1]))
                writer.add(t, (math.nan, math.nan), q, rates, state.errors)
                if progress and (k % 10 == 0 or k == n - 1):
                    progress((k + 1) / n)
    finally:
        if own:
            bus.close()
    return load_recording(path)
