"""``rigctl gimbal-lock [--out DIR] [--json]``: the gimbal-lock demonstration, numbers and figures.

Writes three PNG figures and a rendered video (Euler angles vs SLERP over the top, the rig
side by side; skipped with the reason when no offscreen GL works) into DIR (default
``./rigctl-gimbal-lock/``) and prints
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
    p.add_argument("--no-video", action="store_true", help="skip the rendered Euler-vs-SLERP video")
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
    if s.get("video_skipped"):
        print(f"video       skipped: {s['video_skipped']}")


def render_video(out_dir: str, size: tuple[int, int] = (480, 180), fps: float = 25.0) -> str:
    """The over-the-top move planned with Euler angles (left) and with SLERP (right), rendered.

    The rig seen from outside for each; both plans take the same time, frame for frame.
    """
    import os

    import numpy as np

    from ..gimbal_lock import euler_vs_slerp
    from ..render import Renderer, write_video

    ev = euler_vs_slerp()
    w, h = size
    renderer = Renderer(w // 2, h, view="rig")
    try:
        t_end = max(ev.euler.t[-1], ev.slerp.t[-1])
        times = np.arange(0.0, t_end + 1e-9, 1.0 / fps)

        def poses(traj):
            return np.column_stack([np.interp(times, traj.t, traj.pan), np.interp(times, traj.t, traj.tilt)])

        left, right = poses(ev.euler), poses(ev.slerp)
        frames = (np.concatenate([renderer.frame(*a), renderer.frame(*b)], axis=1) for a, b in zip(left, right))
        path = os.path.join(out_dir, "euler_vs_slerp.mp4")
        return write_video(path, frames, (2 * (w // 2), h), fps)
    finally:
        renderer.close()


def run(args: argparse.Namespace) -> int:
    from ..render import RenderUnavailable, choose_gl

    unavailable = None
    if not args.no_video:
        try:
            choose_gl()  # before MuJoCo is imported (the Jacobian below imports it)
        except RenderUnavailable as exc:
            unavailable = exc
    from ..gimbal_lock import run as demonstrate

    summary = demonstrate(args.out)
    if not args.no_video:
        try:
            if unavailable:
                raise unavailable
            summary["files"].append(render_video(args.out))
        except RenderUnavailable as exc:
            summary["video_skipped"] = f"{exc.message} ({exc.hint})"
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
    return 0
