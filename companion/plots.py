"""PNG plots of a run (the only importer of matplotlib; Agg backend, no display needed)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _up(ned: np.ndarray) -> np.ndarray:
    """NED to a right-handed x-north, y-east, z-up view for plotting."""
    out = ned.copy()
    out[:, 2] = -out[:, 2]
    return out


def plot_paths_3d(paths: Mapping[str, np.ndarray], reference_ned_m: np.ndarray, path: Path, title: str) -> Path:
    """3-D paths (north, east, up) of one or more runs against the reference."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ref = _up(reference_ned_m)
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference")
    for name, p in paths.items():
        q = _up(p)
        ax.plot(q[:, 0], q[:, 1], q[:, 2], lw=1.0, label=name)
    ax.set_xlabel("north [m]")
    ax.set_ylabel("east [m]")
    ax.set_zlabel("up [m]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_errors(time_s: Mapping[str, np.ndarray], errors_ned_m: Mapping[str, np.ndarray], path: Path) -> Path:
    """Per-axis and total position error over time."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    labels = ("north", "east", "down")
    for name, err in errors_ned_m.items():
        t = time_s[name]
        for i in range(3):
            axes[i].plot(t, err[:, i], lw=0.9, label=name)
        axes[3].plot(t, np.linalg.norm(err, axis=1), lw=0.9, label=name)
    for i, lab in enumerate(labels):
        axes[i].set_ylabel(f"{lab} err [m]")
        axes[i].grid(alpha=0.3)
    axes[3].set_ylabel("|err| [m]")
    axes[3].set_xlabel("time [s]")
    axes[3].grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_attitude(
    time_s: np.ndarray, euler_rad: np.ndarray, euler_sp_rad: np.ndarray, thrust_sp: np.ndarray, path: Path
) -> Path:
    """Roll/pitch/yaw setpoints vs achieved, and the thrust setpoint."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        axes[i].plot(time_s, np.degrees(euler_sp_rad[:, i]), lw=0.9, label="setpoint")
        axes[i].plot(time_s, np.degrees(euler_rad[:, i]), lw=0.9, label="achieved")
        axes[i].set_ylabel(f"{lab} [deg]")
        axes[i].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[3].plot(time_s, thrust_sp, lw=0.9)
    axes[3].set_ylabel("thrust [0..1]")
    axes[3].set_xlabel("time [s]")
    axes[3].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_histogram(samples_us: Mapping[str, np.ndarray], path: Path, xlabel: str = "solve time [µs]") -> Path:
    """Histogram of timing samples."""
    fig, ax = plt.subplots(figsize=(7, 4))
    plotted = False
    for name, s in samples_us.items():
        s = s[np.isfinite(s)]
        if s.size:
            ax.hist(s, bins=60, alpha=0.6, label=name)
            plotted = True
    ax.set_xlabel(xlabel)
    ax.set_ylabel("ticks")
    if plotted:  # controllers without a solver (PID, LQR) have no solve times
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["plot_attitude", "plot_errors", "plot_histogram", "plot_paths_3d"]
