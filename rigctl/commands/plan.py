"""``rigctl plan MOVE.toml``: plan a move and summarise it (no hardware involved)."""

from __future__ import annotations

import argparse
import csv
import json
import math

import numpy as np

from ..atomic import atomic_write
from ..errors import RigctlError
from ..path import Move, load_move
from .. import quat


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan a move file and print a summary")
    p.add_argument("move", metavar="MOVE.toml", help="move file (see examples/moves/)")
    p.add_argument("--rate", type=float, default=200.0, metavar="HZ", help="sample rate (default 200)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("-o", "--output", metavar="samples.csv", help="write the samples as CSV")
    p.set_defaults(run=run)


def summarise(move: Move, rate: float) -> dict:
    """Numbers people want to know about a move, sampled at ``rate``."""
    s = move.sample(rate)
    speed = np.linalg.norm(s.omega, axis=1)
    turns = quat.angle_between(move.quats[:-1], move.quats[1:])
    return {
        "move": move.name,
        "interpolation": move.interpolation,
        "easing": move.easing,
        "keyframes": len(move.keyframes),
        "duration_s": move.duration,
        "rate_hz": rate,
        "samples": int(len(s.t)),
        "total_turn_deg": math.degrees(float(turns.sum())),
        "peak_angular_speed_dps": math.degrees(float(speed.max())),
    }


def write_csv(path: str, move: Move, rate: float) -> None:
    s = move.sample(rate)
    with atomic_write(path) as f:
        w = csv.writer(f)
        w.writerow(["t_s", "qw", "qx", "qy", "qz", "omega_x_rad_s", "omega_y_rad_s", "omega_z_rad_s"])
        for row in np.column_stack([s.t, s.quat, s.omega]):
            w.writerow([f"{v:.9g}" for v in row])


def run(args: argparse.Namespace) -> int:
    if not (args.rate > 0 and math.isfinite(args.rate)):
        raise RigctlError(f"--rate must be a positive number of Hz, got {args.rate:g}", hint="e.g. --rate 200")
    move = load_move(args.move)
    summary = summarise(move, args.rate)
    if args.output:
        write_csv(args.output, move, args.rate)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"move          {summary['move']}")
        print(f"interpolation {summary['interpolation']}, easing {summary['easing']}")
        print(f"keyframes     {summary['keyframes']}")
        print(f"duration      {summary['duration_s']:.3f} s ({summary['samples']} samples at {args.rate:g} Hz)")
        print(f"total turn    {summary['total_turn_deg']:.1f}°")
        print(f"peak speed    {summary['peak_angular_speed_dps']:.1f}°/s")
    return 0
