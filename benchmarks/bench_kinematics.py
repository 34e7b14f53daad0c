"""Inverse kinematics of 1 000 000 orientations, and planning a 10-keyframe move at 200 Hz.

Compared with what a user would otherwise write: SciPy's Rotation.as_euler('ZYX')
for the IK (pan = yaw, tilt = −pitch, roll = roll).  Targets on this machine:
IK ≥ 10 M orientations/s; planning < 50 ms.

Run: python benchmarks/bench_kinematics.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent))
from _timing import best_of, table  # noqa: E402

from rigctl import kinematics, quat  # noqa: E402
from rigctl.path import Move  # noqa: E402
from rigctl.rig import default_rig  # noqa: E402
from rigctl.trajectory import plan  # noqa: E402

N = 1_000_000


def main() -> None:
    rng = np.random.default_rng(0)
    q = quat.normalize(rng.normal(size=(N, 4)))
    xyzw = quat.to_xyzw(q)
    t_ours = best_of(lambda: kinematics.inverse(q))
    t_scipy = best_of(lambda: Rotation.from_quat(xyzw).as_euler("ZYX"), repeat=3)
    ik = kinematics.inverse(q)
    ref = Rotation.from_quat(xyzw).as_euler("ZYX")
    agree = np.max(np.abs(kinematics.wrap_angle(ik.pan - ref[:, 0])))

    pans = np.cumsum(rng.uniform(-40, 40, 10))
    tilts = rng.uniform(-20, 70, 10)
    rig = default_rig()
    rows = [
        ["IK, 1M orientations", "rigctl.kinematics.inverse", f"{t_ours * 1e3:.1f} ms", f"{N / t_ours / 1e6:.1f} M/s", "1.00x"],
        ["", "scipy as_euler('ZYX')", f"{t_scipy * 1e3:.1f} ms", f"{N / t_scipy / 1e6:.1f} M/s", f"{t_scipy / t_ours:.2f}x"],
    ]
    for interp in ("slerp", "smooth"):
        move = Move.from_pan_tilt(np.arange(10.0) * 1.5, np.radians(pans), np.radians(tilts), interp, "rest")
        tp = best_of(lambda: plan(move, rig, 200, "strict"), repeat=5)
        traj = plan(move, rig, 200, "strict")
        rows.append([f"plan 10 keyframes, {interp}", f"{traj.samples} samples at 200 Hz", f"{tp * 1e3:.1f} ms", "", ""])
    print("Kinematics (ratio = scipy time / rigctl time)")
    print(table(["case", "what", "time", "rate", "speed-up"], rows))
    print(f"max pan disagreement with scipy: {agree:.1e} rad")


if __name__ == "__main__":
    main()
