"""The seed talk's efficiency table, measured: quaternion vs 3x3 matrix, vectorised numpy.

For each operation the talk's operation count is printed beside the measured time
for N = 1 000 000 independent operations.  Numpy's per-element overhead (memory
traffic, temporaries) dominates at this size, so measured ratios differ from the
operation-count ratios — that difference is the point of measuring.

Run: python benchmarks/bench_seed_claims.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import best_of, table  # noqa: E402

from rigctl import quat  # noqa: E402

N = 1_000_000


def matrix_log(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis and angle of rotation matrices (the 'extract axis-angle' step)."""
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis, angle


def rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices from axis-angle (the seed's matrix formula)."""
    c, s = np.cos(angle)[..., None, None], np.sin(angle)[..., None, None]
    k = np.zeros(axis.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = axis[..., 2], -axis[..., 1], axis[..., 0]
    outer = axis[..., :, None] * axis[..., None, :]
    return c * np.eye(3) + s * k + (1.0 - c) * outer


def gram_schmidt(m: np.ndarray) -> np.ndarray:
    """Re-orthonormalise rotation matrices (the matrix analogue of renormalising)."""
    x = m[..., :, 0]
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = m[..., :, 1] - np.einsum("...i,...i->...", x, m[..., :, 1])[..., None] * x
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def main() -> None:
    rng = np.random.default_rng(0)
    p = quat.normalize(rng.normal(size=(N, 4)))
    q = quat.normalize(rng.normal(size=(N, 4)))
    mp, mq = quat.to_matrix(p), quat.to_matrix(q)
    v = rng.normal(size=(N, 3))
    t = rng.uniform(size=N)
    q0, q1 = p[0], q[0]
    m0 = quat.to_matrix(q0)
    axis, angle = matrix_log(m0.T @ quat.to_matrix(q1))
    drifted_q = p * (1.0 + 1e-6 * rng.normal(size=(N, 1)))
    drifted_m = mp + 1e-6 * rng.normal(size=(N, 3, 3))

    rows = []

    def add(name, counts_q, counts_m, fq, fm):
        tq, tm = best_of(fq, repeat=3), best_of(fm, repeat=3)
        rows.append([name, counts_q, counts_m, f"{tq * 1e3:.1f}", f"{tm * 1e3:.1f}", f"{tm / tq:.2f}x"])

    add("chaining (N products)", "16M + 12A", "27M + 18A",
        lambda: quat.multiply(p, q), lambda: np.matmul(mp, mq))
    add("rotating (N vectors)", "15M + 15A", "9M + 6A",
        lambda: quat.rotate(p, v), lambda: np.einsum("nij,nj->ni", mp, v))
    add("interpolating (N samples)", "16M 8A 1D 4T", "77M 58A 1D 4T",
        lambda: quat.slerp(q0, q1, t), lambda: m0 @ rodrigues(np.broadcast_to(axis, (N, 3)), t * angle))
    add("renormalising (N)", "normalise 4", "Gram-Schmidt 3x3",
        lambda: quat.normalize(drifted_q), lambda: gram_schmidt(drifted_m))
    rows.append(["storage (floats)", "4", "9", f"{p.nbytes / 2**20:.0f} MiB", f"{mp.nbytes / 2**20:.0f} MiB", "2.25x"])

    print(f"The seed's efficiency claims, measured: N = {N:,}, best of 3, vectorised numpy")
    print(table(["operation", "quat ops (talk)", "matrix ops (talk)", "quat ms", "matrix ms", "matrix/quat"], rows))


if __name__ == "__main__":
    main()
