"""The streaming controller: a joint trajectory onto the servos at a fixed rate, safely.

Each cycle, at a monotonic deadline: check the goal against the rig's joint limits (the last step
before the bus — a goal outside them is never sent), one Sync Write of both goals, one (Fast)
Sync Read of both present positions and velocities, a sample to the recording.  Missed deadlines
and the lateness of each cycle are counted.

How the servos are set up for streaming (:meth:`Streamer.setup`):

- **Profile Velocity 0 (no profile): each goal is a step** for the servo's position controller.
  The host's trajectory is already smooth and sampled at the control rate, so a step of one
  sample is small; a servo-side profile would only add lag.  The alternative — a time-based
  profile whose move time equals the period, so the servo interpolates each step — is available
  (``StreamConfig(profile="time")``); ``benchmarks/bench_stream.py`` measures both: the step
  tracks with less error at every rate we stream at.
- **Bus Watchdog armed** (:attr:`StreamConfig.watchdog`, 100 ms by default), so the servos stop
  by themselves if the host dies mid-move; disarmed again when streaming ends in a hold.
- Pan in extended-position mode when the rig's pan range is more than one turn, else position
  mode; in position mode the servo's Min/Max Position Limit are set to the rig's limits too, so
  the servo itself refuses anything beyond them.  Return Delay Time 0.  EEPROM is written only
  where it differs (it wears).

Before a move, :meth:`Streamer.approach` goes from wherever the head is to the move's first pose
on a smooth path capped at :attr:`StreamConfig.approach_speed` — never a jump.  On the end, an
error or Ctrl-C the streamer holds position (torque stays on unless asked to release).  A
hardware error or a servo that stops answering stops the move within a cycle with a clear
message.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .bus import Bus, BusError, NoResponseError, ServoHardwareError
from .errors import RigctlError
from .rig import Rig

__all__ = ["StreamConfig", "StreamReport", "Streamer", "LimitError", "StreamStopped", "WallClock", "BusClock"]


class LimitError(RigctlError):
    """A goal outside the rig's joint limits reached the last check before the bus (never sent)."""


class StreamStopped(RigctlError):
    """Streaming stopped early: a hardware error, a lost servo, a limit."""


@dataclass(frozen=True)
class StreamConfig:
    """How to stream.

    Attributes
    ----------
    rate : float
        Control rate, Hz (default 100).
    watchdog : float
        Bus Watchdog while streaming, s (0.02 … 2.54; default 0.1).
    approach_speed : float
        Speed cap of the approach to a move's first pose, rad/s (default 30°/s).
    settle : float
        Time to hold the first pose after the approach, s.
    max_silence : float
        Time without a complete reply after which the move stops, s (default 0.1, the watchdog's;
        at least 3 cycles).  Lost replies below it are counted and the samples recorded without
        a measurement.
    profile : {'step', 'time'}
        Servo-side profile: Profile Velocity 0 (default) or a time-based profile of one period.
    """

    rate: float = 100.0
    watchdog: float = 0.1
    approach_speed: float = math.radians(30.0)
    settle: float = 0.3
    max_silence: float = 0.1
    profile: str = "step"

    @property
    def max_lost(self) -> int:
        """Consecutive cycles without a reply after which the move stops."""
        return max(3, math.ceil(self.max_silence * self.rate - 1e-9))


@dataclass
class StreamReport:
    """What happened while streaming one trajectory.

    Attributes
    ----------
    samples : int
        Cycles run.
    missed_deadlines : int
        Cycles that finished after the next cycle's deadline.
    lateness : numpy.ndarray
        Start of each cycle minus its deadline, s.
    lost_replies : int
        Cycles whose Sync Read got no (complete) answer.
    commanded, measured : numpy.ndarray, shape (n, 2)
        Joint angles, rad (measured NaN where lost).
    t : numpy.ndarray, shape (n,)
        Deadline of each cycle from the start, s.
    stopped : str or None
        Why streaming stopped early, or None.
    """

    samples: int = 0
    missed_deadlines: int = 0
    lateness: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lost_replies: int = 0
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    commanded: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    measured: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    stopped: str | None = None

    def jitter(self) -> tuple[float, float]:
        """p50 and p99 of the cycles' lateness, s."""
        if not self.lateness.size:
            return 0.0, 0.0
        return float(np.percentile(self.lateness, 50)), float(np.percentile(self.lateness, 99))


class WallClock:
    """Real time: ``time.monotonic``."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class BusClock:
    """The virtual clock of a ``rigsim://`` bus: waiting is declared to the twin."""

    def __init__(self, bus: Bus) -> None:
        self._ser = bus.serial

    def now(self) -> float:
        return self._ser.clock

    def sleep_until(self, t: float) -> None:
        delay = t - self._ser.clock
        if delay > 0:
            self._ser.sleep(delay)


def clock_for(bus: Bus):
    """The clock a bus runs on: virtual for ``rigsim://``, else the wall clock."""
    return BusClock(bus) if bus.port_handler.virtual else WallClock()


class Streamer:
    """Streams joint trajectories of a rig over a bus.

    Parameters
    ----------
    bus : Bus
    rig : Rig
    config : StreamConfig, optional
    clock : optional
        ``now()`` / ``sleep_until(t)``; default :func:`clock_for` the bus.
    """

    def __init__(self, bus: Bus, rig: Rig, config: StreamConfig | None = None, clock=None) -> None:
        self.bus = bus
        self.rig = rig
        self.config = config or StreamConfig()
        self.clock = clock or clock_for(bus)
        self.ids = (rig.pan.servo_id, rig.tilt.servo_id)
        self._armed = False

    # ------------------------------------------------------------------ setup

    def setup(self) -> None:
        """Check the servos against the rig and configure them for streaming (see the module doc)."""
        bus, cfg = self.bus, self.config
        for joint in self.rig.joints:
            sid = joint.servo_id
            bus.expect(sid, joint.model)
            profile = bus.profile(sid)
            if bus.watchdog_tripped(sid):
                bus.set_watchdog(sid, 0)
            bus.torque(sid, False)
            span = max(abs(joint.to_servo(joint.min)), abs(joint.to_servo(joint.max)))
            mode = "extended_position" if span >= math.pi - 1e-9 else "position"
            self._ensure(sid, "Operating Mode", profile.mode_number(mode))
            self._ensure(sid, "Return Delay Time", 0)
            drive = bus.read_raw(sid, "Drive Mode")
            want_drive = (drive | 0x04) if cfg.profile == "time" else (drive & ~0x04)
            self._ensure(sid, "Drive Mode", want_drive)
            if mode == "position":
                lo, hi = sorted((float(joint.to_servo(joint.min)), float(joint.to_servo(joint.max))))
                self._ensure(sid, "Min Position Limit", int(profile.rad_to_pulses(lo)))
                self._ensure(sid, "Max Position Limit", int(profile.rad_to_pulses(hi)))
            bus.torque(sid, True)
            if cfg.profile == "time":
                period = round(1000.0 / cfg.rate)
                bus.write_raw(sid, "Profile Velocity", period)
                bus.write_raw(sid, "Profile Acceleration", period // 4)
            else:
                bus.write_raw(sid, "Profile Velocity", 0)
                bus.write_raw(sid, "Profile Acceleration", 0)
        self.arm()

    def _ensure(self, sid: int, name: str, value: int) -> None:
        if self.bus.read_raw(sid, name) != value:
            self.bus.write_raw(sid, name, value)

    def arm(self) -> None:
        for sid in self.ids:
            self.bus.set_watchdog(sid, self.config.watchdog)
        self._armed = True

    def disarm(self) -> None:
        for sid in self.ids:
            try:
                self.bus.set_watchdog(sid, 0)
            except BusError:
                pass
        self._armed = False

    # ------------------------------------------------------------------ measuring

    def measure(self) -> np.ndarray:
        """Present (pan, tilt) joint angles, rad, shape (2,)."""
        state = self.bus.sync_read_positions(self.ids)
        return self.to_joint(state.position)

    def to_joint(self, servo: np.ndarray) -> np.ndarray:
        """Joint (pan, tilt) from servo-frame angles, rad, shape (2,)."""
        return np.array([float(self.rig.pan.from_servo(servo[0])), float(self.rig.tilt.from_servo(servo[1]))])

    def to_servo(self, joint: np.ndarray) -> np.ndarray:
        """Servo-frame angles from joint (pan, tilt), rad, shape (2,)."""
        return np.array([float(self.rig.pan.to_servo(joint[0])), float(self.rig.tilt.to_servo(joint[1]))])

    def _joint_name(self, sid: int) -> str:
        return "pan" if sid == self.rig.pan.servo_id else "tilt"

    def check_limits(self, pan: float, tilt: float, t: float | None = None) -> None:
        """Raise :class:`LimitError` unless (pan, tilt) is within the rig's limits (rad)."""
        for joint, value in ((self.rig.pan, pan), (self.rig.tilt, tilt)):
            if not math.isfinite(value) or not joint.within(value, tol=1e-9):
                when = f" at t = {t:.3f} s" if t is not None else ""
                raise LimitError(
                    f"{joint.name} goal {math.degrees(value):.2f}°{when} is outside the rig's "
                    f"{math.degrees(joint.min):.1f}° … {math.degrees(joint.max):.1f}°: not sent",
                    hint="plan the move for this rig (rigctl plan MOVE --rig RIG) and drive the planned trajectory",
                )

    # ------------------------------------------------------------------ moving

    def approach(self, target: np.ndarray, recorder=None) -> StreamReport:
        """Go from the present pose to `target` (pan, tilt, rad) at no more than the approach speed.

        A cosine-eased straight line in joint space whose peak speed is the cap; then the pose is
        held for :attr:`StreamConfig.settle` seconds.
        """
        cfg = self.config
        start = self.measure()
        target = np.asarray(target, dtype=np.float64)
        self.check_limits(*target)
        delta = target - start
        duration = float(np.max(np.abs(delta))) * math.pi / (2 * cfg.approach_speed)
        dt = 1.0 / cfg.rate
        n_move = int(math.ceil(duration / dt)) if duration > 0 else 0
        n_settle = int(math.ceil(cfg.settle / dt))
        t = np.arange(n_move + n_settle + 1) * dt
        s = np.ones_like(t) if n_move == 0 else np.clip(t / (n_move * dt), 0, 1)
        ease = 0.5 - 0.5 * np.cos(np.pi * s)
        path = start[None, :] + ease[:, None] * delta[None, :]
        return self.play(t, path[:, 0], path[:, 1], recorder=recorder)

    def play(self, t: np.ndarray, pan: np.ndarray, tilt: np.ndarray, recorder=None,
             progress: Callable[[float], None] | None = None, t_offset: float = 0.0) -> StreamReport:
        """Stream goals (pan[k], tilt[k]) at times t[k] (s from now); return what happened.

        Raises :class:`StreamStopped` (after holding) when a servo reports a hardware error or stops
        answering, :class:`LimitError` (after holding) for a goal beyond the rig's limits.
        """
        t = np.asarray(t, dtype=np.float64)
        pan = np.asarray(pan, dtype=np.float64)
        tilt = np.asarray(tilt, dtype=np.float64)
        n = len(t)
        rep = StreamReport(t=t.copy(), commanded=np.column_stack([pan, tilt]), measured=np.full((n, 2), np.nan))
        lateness = np.zeros(n)
        clock = self.clock
        bus = self.bus
        ids = self.ids
        lost_in_row = 0
        t0 = clock.now() - t[0]
        k = 0
        try:
            for k in range(n):
                deadline = t0 + t[k]
                clock.sleep_until(deadline)
                lateness[k] = clock.now() - deadline
                self.check_limits(pan[k], tilt[k], t[k])
                bus.sync_write_positions(ids, self.to_servo(np.array([pan[k], tilt[k]])))
                try:
                    state = bus.sync_read_positions(ids, velocity=True)
                except NoResponseError as exc:
                    lost_in_row += 1
                    rep.lost_replies += 1
                    if recorder is not None:
                        recorder.add(t[k] + t_offset, (pan[k], tilt[k]), None)
                    if lost_in_row >= self.config.max_lost:
                        streaks = bus.silent_streaks()
                        longest = max(streaks.get(i, 0) for i in ids)
                        gone = [i for i in ids if streaks.get(i, 0) == longest]
                        names = " and ".join(f"servo {i} ({self._joint_name(i)})" for i in gone)
                        raise StreamStopped(
                            f"stopped at t = {t[k] + t_offset:.3f} s: {names} stopped answering "
                            f"({longest} cycles, {longest / self.config.rate * 1000:.0f} ms, without a reply)",
                            hint=exc.hint,
                        ) from exc
                    continue
                lost_in_row = 0
                measured = self.to_joint(state.position)
                rep.measured[k] = measured
                if recorder is not None:
                    rates = (float(self.rig.pan.direction * state.velocity[0]),
                             float(self.rig.tilt.direction * state.velocity[1]))
                    recorder.add(t[k] + t_offset, (pan[k], tilt[k]), measured, rates, state.errors)
                if state.alerts:
                    sid = state.alerts[0]
                    try:
                        bus.read(sid, "Present Position")
                    except ServoHardwareError as exc:
                        raise StreamStopped(f"stopped at t = {t[k] + t_offset:.3f} s: {exc.message}", hint=exc.hint) from exc
                    raise StreamStopped(f"stopped at t = {t[k] + t_offset:.3f} s: servo {sid} raised its alert bit",
                                        hint="rigctl info shows its Hardware Error Status")
                if k + 1 < n and clock.now() > t0 + t[k + 1]:
                    rep.missed_deadlines += 1
                if progress is not None and (k % 10 == 0 or k == n - 1):
                    progress((k + 1) / n)
        except BaseException as exc:
            rep.samples = k + 1
            rep.lateness = lateness[: k + 1]
            rep.stopped = str(exc) or type(exc).__name__
            self.hold()
            raise
        rep.samples = n
        rep.lateness = lateness
        return rep

    def hold(self) -> None:
        """Stop streaming and hold where the head is (torque stays on); best effort on a failing bus."""
        held = []
        for joint, sid in zip(self.rig.joints, self.ids):
            try:
                here = self.bus.read(sid, "Present Position")
                limited = min(max(float(joint.from_servo(here)), joint.min), joint.max)
                self.bus.write(sid, "Goal Position", float(joint.to_servo(limited)))
                held.append(sid)
            except BusError:
                continue
        if self._armed:
            for sid in held:
                try:
                    self.bus.set_watchdog(sid, 0)
                except BusError:
                    pass
            self._armed = False

    def release(self) -> None:
        """Torque off (the head can be moved by hand)."""
        self.disarm()
        for sid in self.ids:
            try:
                self.bus.torque(sid, False)
            except BusError:
                pass
