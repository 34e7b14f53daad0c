"""Pictures of runs: joint angles against time with the limits, commanded vs measured, and the error.

matplotlib with the headless Agg backend; PNG or SVG by the file's extension.
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["plot_run"]


def plot_run(path: str | os.PathLike, t: np.ndarray, commanded: np.ndarray, measured: np.ndarray, rig,
             title: str, error_deg: np.ndarray | None = None, replay: np.ndarray | None = None) -> str:
    """Draw pan and tilt (commanded, measured, replayed) with the rig's limits, and the error.

    Parameters
    ----------
    path : path-like
        ``.png`` or ``.svg``.
    t : numpy.ndarray, shape (n,)
        Seconds.
    commanded, measured : numpy.ndarray, shape (n, 2)
        Joint angles, rad (measured may hold NaN).
    rig : Rig
        For the limits.
    title : str
    error_deg : numpy.ndarray, shape (n,), optional
        A per-sample error to plot in the third panel (degrees).
    replay : numpy.ndarray, shape (n, 2), optional
        Measured joint angles of a replay, rad.

    Returns
    -------
    str
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    panels = 3 if error_deg is not None else 2
    fig, axes = plt.subplots(panels, 1, figsize=(8, 2.4 * panels), sharex=True, constrained_layout=True)
    for ax, j, joint in zip(axes, range(2), rig.joints):
        ax.plot(t, np.degrees(commanded[:, j]), lw=1.6, label="commanded", color="#1f77b4")
        ax.plot(t, np.degrees(measured[:, j]), lw=1.0, ls="--", label="measured", color="#d62728")
        if replay is not None:
            ax.plot(t[: len(replay)], np.degrees(replay[:, j]), lw=0.8, ls=":", label="replay", color="#2ca02c")
        for limit in (joint.min, joint.max):
            ax.axhline(math.degrees(limit), color="0.5", lw=0.8, ls="-.")
        ax.set_ylabel(f"{joint.name} (°)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    if error_deg is not None:
        axes[2].plot(t[: len(error_deg)], error_deg, color="#9467bd", lw=1.0)
        axes[2].set_ylabel("error (°)")
        axes[2].grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
