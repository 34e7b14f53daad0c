"""``rigctl plot FILE [-o out.png|out.svg]``: a picture of a move or a recording."""

from __future__ import annotations

import argparse
import os

from ..errors import RigctlError
from ._common import rig_from


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="draw a move or a recording: angles, rates, limits, tracking, the sky path")
    p.add_argument("file", metavar="FILE", help="a move file (.toml) or a recording")
    p.add_argument("-o", "--output", metavar="OUT", help="out.png or out.svg (default: FILE with .png)")
    p.add_argument("--rig", metavar="RIG.toml", help="rig file for the limits (default: the simulated rig)")
    p.add_argument("--rate", type=float, metavar="HZ", help="sample rate for a move (default: the rig's)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..plot import plot_path
    from ..runs import load_joint_path

    out = args.output or os.path.splitext(args.file)[0] + ".png"
    if os.path.splitext(out)[1].lower() not in (".png", ".svg"):
        raise RigctlError(f"-o {out}: expected a .png or .svg file", hint="e.g. -o move.png")
    rig = rig_from(args)
    jp = load_joint_path(args.file, rig, rate=args.rate)
    tmp = out + ".part" + os.path.splitext(out)[1]
    try:
        plot_path(tmp, jp, rig)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"wrote {out}")
    return 0
