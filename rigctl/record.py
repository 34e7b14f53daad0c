"""Recordings: what the rig was told and what it did, sample by sample — format ``rigctl-recording`` v1.

A recording is a UTF-8 text file in JSON Lines: the first line is a header object, every further
line one sample, a JSON array of numbers in the order the header's ``columns`` names::

    {"format": "rigctl-recording", "version": 1, "rig": {...}, "rate_hz": 100.0,
     "units": {"t": "s", "angles": "rad", "rates": "rad/s"}, "joints": ["pan", "tilt"],
     "columns": ["t", "cmd_pan", "cmd_tilt", "pan", "tilt", "pan_rate", "tilt_rate", "err_pan", "err_tilt"],
     "start_time": "2026-12-13T06:40:00+00:00", "source": {"kind": "move", "name": "..."}}
    [0.0, 0.0, 1.3962634, 0.0001, 1.3961, 0.0, 0.0, 0, 0]
    ...

- ``t`` is seconds from the start of the recording; angles are joint angles in radians (the rig's
  frame, :mod:`rigctl.frames`), rates rad/s; ``err_*`` are the servos' status ERR bytes (bit 7:
  hardware alert).  A measurement that did not arrive (a lost reply) is ``null``.
- ``source.kind`` is ``move`` (a planned move), ``teach`` (moved by hand) or ``replay``.
- The writer flushes at least every :data:`FLUSH_INTERVAL` seconds of samples, so a crash or a
  power loss loses at most about the last second; the reader accepts a torn last line with a
  warning and rejects a file whose header is missing, of another format or a newer version, or
  with a damaged line in the middle, with one error naming the file and line.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from .errors import RigctlError

__all__ = [
    "FORMAT", "VERSION", "COLUMNS", "FLUSH_INTERVAL", "RecordingError", "TornRecordingWarning",
    "Recording", "RecordingWriter", "is_recording", "load_recording", "rig_summary",
]

FORMAT = "rigctl-recording"
VERSION = 1
COLUMNS = ("t", "cmd_pan", "cmd_tilt", "pan", "tilt", "pan_rate", "tilt_rate", "err_pan", "err_tilt")
#: Longest stretch of samples (s) held in memory before the file is flushed to the OS.
FLUSH_INTERVAL = 0.5


class RecordingError(RigctlError, ValueError):
    """A recording that cannot be read (missing, corrupt, another format or version)."""


class TornRecordingWarning(UserWarning):
    """The last line of a recording was cut short (a crash while writing); it was skipped."""


def rig_summary(rig) -> dict[str, Any]:
    """The rig description a recording's header carries (for people and for checks on replay)."""
    return {
        "name": rig.name,
        "source": rig.source,
        "joints": {
            j.name: {"id": j.servo_id, "model": j.model, "min_rad": j.min, "max_rad": j.max,
                     "max_velocity_rad_s": j.max_velocity}
            for j in rig.joints
        },
    }


@dataclass
class Recording:
    """A loaded recording.

    Attributes
    ----------
    header : dict
    data : numpy.ndarray, shape (n, len(COLUMNS))
        NaN where a measurement was missing.
    path : str
    torn : bool
        Whether a torn last line was skipped.
    """

    header: dict
    data: np.ndarray
    path: str = ""
    torn: bool = False

    def column(self, name: str) -> np.ndarray:
        return self.data[:, list(self.header["columns"]).index(name)]

    @property
    def t(self) -> np.ndarray:
        return self.column("t")

    @property
    def commanded(self) -> np.ndarray:
        """Commanded (pan, tilt), rad, shape (n, 2)."""
        return np.column_stack([self.column("cmd_pan"), self.column("cmd_tilt")])

    @property
    def measured(self) -> np.ndarray:
        """Measured (pan, tilt), rad, shape (n, 2); NaN where a reply was lost."""
        return np.column_stack([self.column("pan"), self.column("tilt")])

    @property
    def rate(self) -> float:
        return float(self.header["rate_hz"])

    @property
    def samples(self) -> int:
        return int(self.data.shape[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.samples else 0.0

    @property
    def source(self) -> dict:
        return dict(self.header.get("source", {}))


class RecordingWriter:
    """Write a recording incrementally.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create (replaced if it exists).
    rig : Rig
    rate : float
        Control rate, Hz.
    source : dict
        ``{"kind": "move" | "teach" | "replay", ...}`` — what was played.
    fsync : bool, optional
        Also ``os.fsync`` at each flush (survives a power loss, not just a crash); default True.
    """

    def __init__(self, path, rig, rate: float, source: dict, fsync: bool = True) -> None:
        self.path = os.fspath(path)
        self._fsync = fsync
        try:
            self._f: IO[str] = open(self.path, "w", encoding="utf-8")
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot write the recording: {exc.strerror}",
                                 hint="check that the folder exists and is writable") from None
        header = {
            "format": FORMAT, "version": VERSION, "rig": rig_summary(rig), "rate_hz": float(rate),
            "units": {"t": "s", "angles": "rad", "rates": "rad/s", "errors": "status ERR byte"},
            "joints": ["pan", "tilt"], "columns": list(COLUMNS),
            "start_time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "source": source,
        }
        self._f.write(json.dumps(header) + "\n")
        self.samples = 0
        self._last_flush_t: float | None = None
        self._flush()

    def add(self, t: float, commanded: Sequence[float], measured: Sequence[float] | None,
            rates: Sequence[float] | None = None, errors: Sequence[int] | None = None) -> None:
        """Append one sample: time (s), commanded and measured (pan, tilt) in rad, rates, ERR bytes."""
        def num(x):
            return None if x is None or not math.isfinite(x) else round(float(x), 9)

        meas = measured if measured is not None else (None, None)
        rt = rates if rates is not None else (None, None)
        err = errors if errors is not None else (None, None)
        row = [num(t), num(commanded[0]), num(commanded[1]), num(meas[0]), num(meas[1]), num(rt[0]), num(rt[1]),
               None if err[0] is None else int(err[0]), None if err[1] is None else int(err[1])]
        self._f.write(json.dumps(row, separators=(",", ":")) + "\n")
        self.samples += 1
        if self._last_flush_t is None:
            self._last_flush_t = t
        elif t - self._last_flush_t >= FLUSH_INTERVAL:
            self._flush()
            self._last_flush_t = t

    def _flush(self) -> None:
        self._f.flush()
        if self._fsync:
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass

    def close(self) -> None:
        if not self._f.closed:
            self._flush()
            self._f.close()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def is_recording(path) -> bool:
    """Whether `path` looks like a recording (JSON Lines, a header object) rather than a move file (TOML)."""
    with open(path, "rb") as f:
        return f.read(64).lstrip().startswith(b"{")


def load_recording(path) -> Recording:
    """Read a recording; a torn last line is skipped with a :class:`TornRecordingWarning`."""
    path = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such recording", hint="record one with rigctl drive --record FILE") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"{path}: cannot read it: {exc}", hint="is this a rigctl recording?") from None
    lines = text.split("\n")
    ends_cleanly = text.endswith("\n")
    if ends_cleanly:
        lines = lines[:-1]
    if not lines or not lines[0].strip():
        raise RecordingError(f"{path}: empty file, not a recording", hint="record one with rigctl drive --record FILE")
    try:
        header = json.loads(lines[0])
    except json.JSONDecodeError:
        raise RecordingError(f"{path}:1: the header is not JSON: not a {FORMAT} file",
                             hint="rigctl info FILE reads recordings and move files") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RecordingError(f"{path}:1: not a {FORMAT} file", hint="rigctl info FILE reads recordings and move files")
    version = header.get("version")
    if not isinstance(version, int) or version > VERSION or version < 1:
        raise RecordingError(f"{path}:1: {FORMAT} version {version!r}; this rigctl reads version {VERSION}",
                             hint="upgrade rigctl to read it")
    columns = header.get("columns")
    if not isinstance(columns, list) or columns[: len(COLUMNS)] != list(COLUMNS) or "rate_hz" not in header:
        raise RecordingError(f"{path}:1: the header's columns or rate are missing or wrong",
                             hint="the file was edited or is damaged")
    rows = []
    torn = False
    for k, line in enumerate(lines[1:], start=2):
        last = k == len(lines)
        try:
            row = json.loads(line)
            if not isinstance(row, list) or len(row) != len(columns):
                raise ValueError("wrong number of values")
            rows.append([math.nan if v is None else float(v) for v in row])
        except (ValueError, TypeError) as exc:
            if last and not ends_cleanly:
                torn = True
                warnings.warn(f"{path}:{k}: torn last line skipped (the recording was cut short)", TornRecordingWarning,
                              stacklevel=2)
                break
            raise RecordingError(f"{path}:{k}: damaged sample: {exc}", hint="the file is corrupt; record it again") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(columns))
    if data.shape[0] > 1 and np.any(np.diff(data[:, 0]) <= 0):
        bad = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 3
        raise RecordingError(f"{path}:{bad}: sample times do not increase", hint="the file is corrupt; record it again")
    return Recording(header, data, path, torn)
