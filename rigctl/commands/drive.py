"""``rigctl drive MOVE.toml [--port P] [--rig R] [--rate HZ] [--record FILE]``: perform a move."""

from __future__ import annotations

import argparse
import json

from ..path import load_move
from ..progress import Progress
from ._common import add_rig_arguments, check_rate, rig_from


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("drive", help="plan a move and perform it on the rig (the twin by default), recording it")
    p.add_argument("move", metavar="MOVE.toml", help="move file")
    add_rig_arguments(p)
    p.add_argument("--record", metavar="FILE", help="write a recording (rigctl-recording JSON Lines)")
    p.add_argument("--policy", choices=("strict", "fit"), default="fit",
                   help="fit: slow down where the rig needs it (default); strict: refuse such moves")
    p.add_argument("--release", action="store_true", help="torque off at the end instead of holding")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..jobs import drive

    check_rate(args.rate)
    rig = rig_from(args)
    move = load_move(args.move)
    result = drive(move, rig, port=args.port, rate=args.rate, record=args.record, policy=args.policy,
                   progress=Progress("drive"), release=args.release)
    s = result.summary()
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"drove     {move.name}: {s['duration_s']:.3f} s, {s['samples']} samples at {s['rate_hz']:g} Hz")
    print(f"tracking  pointing error max {s['max_pointing_error_deg']:.2f}°, RMS {s['rms_pointing_error_deg']:.2f}°")
    print(f"timing    missed deadlines {s['missed_deadlines']}, lost replies {s['lost_replies']}, "
          f"lateness p50 {s['jitter_p50_ms']:.2f} ms, p99 {s['jitter_p99_ms']:.2f} ms")
    if args.record:
        print(f"recorded  {args.record}")
    return 0
