"""SLERP of 1 000 000 samples: rigctl vs scipy.spatial.transform.Slerp and numpy-quaternion.

Two cases: between two keyframes, and along a 10-keyframe path (piecewise SLERP,
no easing, so every library computes the same curve).  Also checks that the
results agree, so the comparison is of equal work.

Run: python benchmarks/bench_slerp.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

sys.path.insert(0, str(Path(__file__).parent))
from _timing import best_of, table  # noqa: E402

from rigctl import quat  # noqa: E402
from rigctl.path import Move  # noqa: E402

try:
    import quaternion as npq
except ImportError:  # optional
    npq = None

N = 1_000_000


def main() -> None:
    rng = np.random.default_rng(0)
    q0, q1 = quat.normalize(rng.normal(size=(2, 4)))
    t = np.linspace(0.0, 1.0, N)

    keys = [quat.normalize(rng.normal(size=4))]
    for _ in range(9):
        keys.append(quat.multiply(keys[-1], quat.from_rotvec(rng.normal(scale=0.7, size=3))))
    keys = np.array(keys)
    key_t = np.arange(10.0)
    path_t = np.linspace(0.0, 9.0, N)
    move = Move.from_keyframes(key_t, keys, "slerp", "linear")

    scipy_two = Slerp([0.0, 1.0], Rotation.from_quat(quat.to_xyzw(np.stack([q0, q1]))))
    scipy_path = Slerp(key_t, Rotation.from_quat(quat.to_xyzw(keys)))

    results = {}
    results[("two keyframes", "rigctl")] = best_of(lambda: quat.slerp(q0, q1, t))
    results[("two keyframes", "scipy Slerp")] = best_of(lambda: scipy_two(t), repeat=3)
    results[("10-keyframe path", "rigctl")] = best_of(lambda: move.orientation(path_t))
    results[("10-keyframe path", "scipy Slerp")] = best_of(lambda: scipy_path(path_t), repeat=3)

    # Agreement (same curve, up to sign).
    ours = quat.slerp(q0, q1, t)
    theirs = quat.from_xyzw(scipy_two(t).as_quat())
    agree_two = float(np.max(quat.angle_between(ours, theirs)))
    agree_path = float(np.max(quat.angle_between(move.orientation(path_t), quat.from_xyzw(scipy_path(path_t).as_quat()))))

    if npq is not None:
        a = npq.from_float_array(q0)
        b = npq.from_float_array(q1)
        # numpy-quaternion slerps the way it is given; align signs as rigctl does.
        if np.dot(q0, q1) < 0:
            b = -b
        results[("two keyframes", "numpy-quaternion")] = best_of(lambda: npq.slerp(a, b, 0.0, 1.0, t))
        aligned = move.quats  # sign-aligned keyframes
        qa = npq.from_float_array(aligned)

        def npq_path():
            seg = np.clip(np.searchsorted(key_t, path_t, side="right") - 1, 0, 8)
            tau = path_t - key_t[seg]
            return np.slerp_vectorized(qa[seg], qa[seg + 1], tau)  # numpy-quaternion registers this ufunc on numpy

        results[("10-keyframe path", "numpy-quaternion")] = best_of(npq_path)
        agree_npq = float(np.max(quat.angle_between(ours, npq.as_float_array(npq.slerp(a, b, 0.0, 1.0, t)))))
    rows = []
    for case in ("two keyframes", "10-keyframe path"):
        ours_t = results[(case, "rigctl")]
        for lib in ("rigctl", "scipy Slerp", "numpy-quaternion"):
            if (case, lib) not in results:
                rows.append([case, lib, "not installed", "", ""])
                continue
            dt = results[(case, lib)]
            rows.append([case, lib, f"{dt * 1e3:.1f}", f"{N / dt / 1e6:.1f}", f"{dt / ours_t:.2f}x"])
    print(f"SLERP, {N:,} samples, best of several runs (ratio = their time / rigctl's time)")
    print(table(["case", "library", "ms", "M samples/s", "rigctl speed-up"], rows))
    print(f"max disagreement with scipy: two keyframes {agree_two:.1e} rad, path {agree_path:.1e} rad"
          + (f"; with numpy-quaternion {agree_npq:.1e} rad" if npq is not None else ""))


if __name__ == "__main__":
    main()
