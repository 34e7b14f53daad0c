"""``rigctl gimbal-lock [--out DIR] [--json]``: the gimbal-lock demonstration, numbers and figures.

Writes three PNG figures into DIR (default ``./rigctl-gimbal-lock/``) and prints
the singular values of the three-ring gimbal's Jacobian, the pan-tilt keyhole's
numbers and Euler vs SLERP over the zenith — or one JSON object with ``--json``.
Exit status 0, or 2 when DIR cannot be created or written.
"""

from __future__ import annotations

import argparse
import json

DEFAULT_OUT = "rigctl-gimbal-lock"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gimbal-lock", help="show gimbal lock: Jacobian rank, the keyhole, Euler vs SLERP (figures)")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"folder for the figures, created if missing (default: ./{DEFAULT_OUT}/)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(run=run)


def print_summary(s: dict) -> None:
    """The summary of :func:`rigctl.gimbal_lock.run` for people."""
    print("three-ring gimbal (MuJoCo): singular values of the rotational Jacobian")
    print("  pitch      σ1        σ2        σ3    rank")
    for row in s["singular_values"]:
        a, b, c = row["values"]
        print(f"  {row['pitch_deg']:4.0f}°  {a:8.5f}  {b:8.5f}  {c:9.2e}  {row['rank']}")
    k = s["keyhole"]
    print(f"keyhole     following {k['sky_rate_dps']:g}°/s across the sky needs {k['sky_rate_dps']:g}°/s / cos(tilt) of pan:")
    print("            " + ", ".join(f"{v:.0f}°/s at {t}°" for t, v in k["pan_rate_dps_at_tilt"].items()))
    print(f"            the {k['pan_limit_dps']:.0f}°/s pan limit is reached at tilt {k['limit_reached_at_tilt_deg']:.2f}°")
    e = s["euler_vs_slerp"]
    keys = " → ".join(f"({p:g}°, {t:g}°)" for p, t in e["keyframes_pan_tilt_deg"])
    print(f"over the top  (pan, tilt) {keys} in {e['keyframe_times_s'][-1]:g} s "
          f"(tilt past 90°: the image upside down), policy {e['policy']}:")
    for which in ("euler", "slerp"):
        w = e[which]
        print(f"  {which:<6} peak pan {w['peak_pan_rate_dps']:6.1f}°/s  peak tilt {w['peak_tilt_rate_dps']:5.1f}°/s  "
              f"sky path {w['sky_travel_deg']:5.1f}°  duration {w['duration_s']:.3f} s")
    print(f"  the two look directions are up to {e['max_separation_deg']:.1f}° apart")
    print("files       " + "\n            ".join(s["files"]))


def run(args: argparse.Namespace) -> int:
    from ..gimbal_lock import run as demonstrate

    summary = demonstrate(args.out)
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
    return 0
