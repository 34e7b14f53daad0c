"""A one-line progress bar on stderr, only when stderr is a terminal."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Call with a fraction 0..1; draws ``label [#####     ] 50%  3.1 s`` and ends the line at 1."""

    def __init__(self, label: str, stream=None, width: int = 30) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._start = time.monotonic()
        self._done = False

    def __call__(self, fraction: float) -> None:
        if not self.enabled or self._done:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        filled = int(round(fraction * self.width))
        bar = "#" * filled + " " * (self.width - filled)
        elapsed = time.monotonic() - self._start
        self.stream.write(f"\r{self.label} [{bar}] {fraction * 100:3.0f}%  {elapsed:.1f} s")
        if fraction >= 1.0:
            self.stream.write("\n")
            self._done = True
        self.stream.flush()
