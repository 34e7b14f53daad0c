"""A head steered live: the latest target, followed smoothly and inside the limits, streamed in the background.

Front ends that take targets from people or programs — the trackball page, rotctld clients —
share this: :class:`LiveHead` sets the servos up for streaming (:class:`rigctl.stream.Streamer`:
the rig's limits, the Bus Watchdog armed), and a control thread, every cycle, advances a
:class:`rigctl.follow.Follower` (Ruckig, jerk-limited, targets clamped to the limits) towards the
latest target, checks the goal against the limits one last time, writes it and reads the pose
back.  Optionally it brakes when its clients go quiet (:meth:`LiveHead.heartbeat`).  On stop or
error the head holds.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .bus import Bus, BusError
from .follow import Follower
from .rig import Rig
from .stream import StreamConfig, Streamer

__all__ = ["LiveHead"]


class LiveHead:
    """Stream a moving target to a rig.

    Parameters
    ----------
    bus : Bus
    rig : Rig
    rate : float
        Control rate, Hz.
    quiet_after : float or None
        Brake and hold when :meth:`heartbeat` has not been called for this long (s); None: never.
    speed : float
        Fraction of the rig's velocity and acceleration limits to use.
    """

    def __init__(self, bus: Bus, rig: Rig, rate: float = 50.0, quiet_after: float | None = None, speed: float = 0.5) -> None:
        self.bus, self.rig, self.rate = bus, rig, float(rate)
        self.quiet_after = quiet_after
        self.streamer = Streamer(bus, rig, StreamConfig(rate=rate))
        self.streamer.setup()
        self.lock = threading.Lock()
        here = self.streamer.measure()
        self.follower = Follower(rig, rate, here, speed=speed)
        self.measured = here
        self.error: str | None = None
        #: ``time.monotonic()`` of the last :meth:`heartbeat`.
        self.last_seen = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ targets

    def heartbeat(self) -> None:
        """A client is still there."""
        self.last_seen = time.monotonic()

    def set_target(self, pan: float, tilt: float) -> np.ndarray:
        """Aim at (pan, tilt) rad; returns the target clamped to the rig's limits."""
        with self.lock:
            return self.follower.set_target(np.array([pan, tilt]))

    def set_speed(self, fraction: float | None = None) -> None:
        """Follow at this fraction of the limits (None: the default)."""
        with self.lock:
            self.follower.set_speed(self.follower.default_speed if fraction is None else fraction)

    def stop_motion(self) -> None:
        """Brake to rest and hold there."""
        with self.lock:
            self.follower.stop()

    def pose(self) -> np.ndarray:
        """The measured (pan, tilt), rad."""
        with self.lock:
            return self.measured.copy()

    # ------------------------------------------------------------------ the loop

    def _run(self) -> None:
        dt = 1.0 / self.rate
        virtual = self.bus.port_handler.virtual
        next_t = time.monotonic()
        braked = False
        try:
            while not self._stop.is_set():
                next_t += dt
                quiet = self.quiet_after is not None and time.monotonic() - self.last_seen > self.quiet_after
                if quiet and not braked:
                    self.stop_motion()
                braked = quiet
                with self.lock:
                    goal = self.follower.step()
                self.streamer.check_limits(*goal)
                self.bus.sync_write_positions(self.streamer.ids, self.streamer.to_servo(goal))
                try:
                    state = self.bus.sync_read_positions(self.streamer.ids)
                    with self.lock:
                        self.measured = self.streamer.to_joint(state.position)
                except BusError:
                    pass  # a lost reply: the next cycle reads again
                if virtual:
                    self.bus.sleep(dt)  # the twin's clock keeps pace with the clients'
                delay = next_t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_t = time.monotonic()
        except Exception as exc:  # noqa: BLE001 - reported to the clients
            self.error = str(exc)
        finally:
            try:
                self.streamer.hold()
            except BusError:
                pass

    def start(self) -> "LiveHead":
        self.heartbeat()
        self._thread = threading.Thread(target=self._run, name="rigctl-live-head", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop streaming; the head holds where it is."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10)
        with self.lock:
            self.follower.close()
