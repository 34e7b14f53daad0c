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


def sky_coordinates(pan: np.ndarray, tilt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (rad) and zenith distance (degrees) of the optical axis, for a sky plot centred on the zenith."""
    from .frames import pan_tilt_to_look

    look = pan_tilt_to_look(pan, tilt)
    azimuth = np.arctan2(look[..., 1], look[..., 0])
    elevation = np.degrees(np.arctan2(look[..., 2], np.hypot(look[..., 0], look[..., 1])))
    return azimuth, 90.0 - elevation


def plot_path(path: str | os.PathLike, jp, rig, title: str | None = None) -> str:
    """The picture of a move or a recording (:class:`rigctl.runs.JointPath`).

    Left: pan and tilt against time with the rig's limits (commanded and measured), their rates
    with the velocity limits, and the tracking (pointing) error when there is a measurement.
    Right: the optical axis's path on a sky plot centred on the zenith, where the keyhole shows.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    t = jp.t
    measured = jp.measured
    has_meas = measured is not None and np.any(np.isfinite(measured))
    rows = 4 if has_meas else 3
    fig = plt.figure(figsize=(12, 2.3 * rows + 0.6), constrained_layout=True)
    grid = fig.add_gridspec(rows, 2, width_ratios=(1.6, 1))
    cmd = jp.commanded
    for j, joint in enumerate(rig.joints):
        ax = fig.add_subplot(grid[j, 0])
        if np.any(np.isfinite(cmd[:, j])):
            ax.plot(t, np.degrees(cmd[:, j]), lw=1.5, label="planned" if jp.kind == "move" else "commanded")
        if has_meas:
            ax.plot(t, np.degrees(measured[:, j]), lw=1.0, ls="--", color="#d62728", label="measured")
        for limit in (joint.min, joint.max):
            ax.axhline(math.degrees(limit), color="0.4", lw=0.8, ls="-.")
        ax.set_ylabel(f"{joint.name} (°)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    ax = fig.add_subplot(grid[2, 0])
    for j, joint in enumerate(rig.joints):
        line, = ax.plot(t, np.degrees(jp.rates[:, j]), lw=1.0, label=f"{joint.name} rate")
        ax.axhline(math.degrees(joint.max_velocity), color=line.get_color(), lw=0.7, ls=":")
        ax.axhline(-math.degrees(joint.max_velocity), color=line.get_color(), lw=0.7, ls=":")
    ax.set_ylabel("rate (°/s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    if has_meas:
        from .jobs import pointing_error

        ax = fig.add_subplot(grid[3, 0])
        if np.any(np.isfinite(cmd)):
            ax.plot(t, np.degrees(pointing_error(cmd, measured)), color="#9467bd", lw=1.0)
        ax.set_ylabel("tracking error (°)")
        ax.grid(alpha=0.3)
    fig.axes[-1].set_xlabel("time (s)")
    sky = fig.add_subplot(grid[:, 1], projection="polar")
    for data, style, label in ((cmd, "-", "planned" if jp.kind == "move" else "commanded"),
                               (measured if has_meas else None, "--", "measured")):
        if data is None or not np.any(np.isfinite(data)):
            continue
        az, zd = sky_coordinates(data[:, 0], data[:, 1])
        sky.plot(az, zd, style, lw=1.2, label=label)
    theta = np.linspace(0, 2 * np.pi, 100)
    sky.plot(theta, np.full_like(theta, 5.0), color="#ff7f0e", lw=0.8, label="5° from the zenith (keyhole)")
    sky.set_rlim(0, 90 if np.nanmax(sky_coordinates(jp.pose()[:, 0], jp.pose()[:, 1])[1]) <= 90 else 150)
    sky.set_title("optical axis on the sky (centre: zenith)", fontsize=10)
    sky.legend(loc="lower left", bbox_to_anchor=(0.0, -0.15), fontsize=8)
    fig.suptitle(title or f"{jp.kind}: {jp.name}")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
