"""Arguments and helpers shared by the commands that drive a rig."""

from __future__ import annotations

import argparse

from ..rig import Rig, default_rig, load_rig


def add_rig_arguments(p: argparse.ArgumentParser, rate: bool = True) -> None:
    p.add_argument("--port", metavar="PORT",
                   help="device path, pyserial URL, or 'sim' for the in-process twin (default: the rig's port; sim)")
    p.add_argument("--rig", metavar="RIG.toml", help="rig file (default: the simulated rig in sim/)")
    if rate:
        p.add_argument("--rate", type=float, metavar="HZ", help="control rate (default: the rig's, 100 Hz)")


def rig_from(args: argparse.Namespace) -> Rig:
    return load_rig(args.rig) if getattr(args, "rig", None) else default_rig()


def check_rate(rate: float | None) -> None:
    from ..errors import RigctlError

    if rate is not None and not 1.0 <= rate <= 1000.0:
        raise RigctlError(f"--rate {rate:g}: must be 1 … 1000 Hz", hint="100 Hz is typical; 200 Hz needs 1 Mbps or more")
