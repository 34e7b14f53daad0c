"""``rigctl replay FILE [--port P] [--speed X] [--json]``: replay a recording and measure repeatability."""

from __future__ import annotations

import argparse
import json

from ..progress import Progress
from ._common import add_rig_arguments, rig_from


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="replay a recording with its timing and report the repeatability")
    p.add_argument("file", metavar="FILE", help="a recording (rigctl drive --record, rigctl record --teach)")
    add_rig_arguments(p, rate=False)
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="time scale: 0.5 is half speed (default 1)")
    p.add_argument("--record", metavar="FILE", help="record the replay too")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..jobs import replay

    rig = rig_from(args)
    result = replay(args.file, rig, port=args.port, speed=args.speed, record=args.record, progress=Progress("replay"))
    s = result.summary()
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"replayed  {args.file}: {s['samples']} samples")
    print(f"repeat    joint error RMS {s['rms_error_deg']:.4f}° ({s['rms_error_ticks']:.2f} encoder ticks), "
          f"max {s['max_error_deg']:.4f}° against the recorded measurements")
    print(f"timing    missed deadlines {s['missed_deadlines']}, lost replies {s['lost_replies']}")
    return 0
