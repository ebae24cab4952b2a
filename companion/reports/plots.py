"""PNG plots of a run (the only importer of matplotlib; Agg backend, no display needed)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from companion.controllers.fractional.plant_model import SoiPlant
from companion.controllers.fractional.stability import crb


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


def plot_errors(
    time_s: Mapping[str, np.ndarray], errors_ned_m: Mapping[str, np.ndarray], path: Path,
    title: str = "position error (measured - reference)",
) -> Path:
    """Per-axis and total position error over time."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    fig.suptitle(title)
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
    time_s: np.ndarray, euler_rad: np.ndarray, euler_sp_rad: np.ndarray, thrust_sp: np.ndarray, path: Path,
    title: str = "attitude setpoint vs achieved, thrust setpoint",
) -> Path:
    """Roll/pitch/yaw setpoints vs achieved, and the thrust setpoint."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    fig.suptitle(title)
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


def plot_histogram(
    samples_us: Mapping[str, np.ndarray], path: Path, xlabel: str = "solve time [µs]",
    title: str = "controller solve time per tick (log scale)",
) -> Path:
    """Histogram of timing samples on log-spaced bins and a log time axis (the tail is what matters)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    finite = {name: s[np.isfinite(s) & (s > 0)] for name, s in samples_us.items()}
    every = np.concatenate([s for s in finite.values() if s.size]) if any(s.size for s in finite.values()) else None
    plotted = every is not None
    if every is not None:
        lo, hi = float(every.min()), float(every.max())
        bins = np.geomspace(lo, hi * 1.0001 if hi > lo else lo * 1.1, 60).tolist()
        for name, s in finite.items():
            if s.size:
                ax.hist(s, bins=bins, alpha=0.6, label=name)
        ax.set_xscale("log")
    else:
        ax.text(0.5, 0.5, "no solve times: this controller has no solver", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("ticks")
    if plotted:  # controllers without a solver (PID, LQR) have no solve times
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_ball_catch(
    side_paths: Mapping[str, tuple[np.ndarray, str]],
    relative_ne_m: np.ndarray,
    caught: np.ndarray,
    cup_radius_m: float,
    path: Path,
    title: str,
) -> Path:
    """Seed 002 Fig. 5: side view of one throw, and where each ball crossed the cup plane (top view).

    ``side_paths`` maps a label to ((n, 2) points along the throw / up, matplotlib format);
    ``relative_ne_m`` (n, 2) is the ball's north/east offset from the cup centre at the crossing.
    """
    fig, (side, top) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.6, 1.0]})
    for label, (xy, fmt) in side_paths.items():
        if len(xy):
            side.plot(xy[:, 0], xy[:, 1], fmt, ms=3, lw=1.2, label=label)
    side.set_xlabel("along the throw [m]")
    side.set_ylabel("up [m]")
    side.set_aspect("equal", adjustable="datalim")
    side.grid(alpha=0.3)
    side.legend(fontsize=8, loc="upper right")
    side.set_title(title, fontsize=10)
    ok = np.asarray(caught, dtype=bool)
    rel = np.asarray(relative_ne_m, dtype=float).reshape(-1, 2)
    top.add_patch(plt.Circle((0.0, 0.0), cup_radius_m, fill=False, color="k", lw=1.5, label="cup opening"))
    top.plot(rel[ok, 1], rel[ok, 0], "o", color="tab:green", ms=4, label=f"caught ({int(ok.sum())})")
    top.plot(rel[~ok, 1], rel[~ok, 0], "x", color="tab:red", ms=5, label=f"missed ({int((~ok).sum())})")
    top.set_xlabel("east of cup centre [m]")
    top.set_ylabel("north of cup centre [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.legend(fontsize=8, loc="upper right")
    top.set_title("ball at the cup plane", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_tube(
    time_s: np.ndarray,
    state_ned: np.ndarray,
    nominal_ned: np.ndarray,
    reference_ned_m: np.ndarray,
    half_widths: np.ndarray,
    path: Path,
    title: str,
) -> Path:
    """Tube MPC: x and the nominal x̄ ± the tube S per NED axis, and e = x − x̄ against S's box.

    ``state_ned`` and ``nominal_ned`` are [p (3), v (3)] per tick, ``half_widths`` (6,) the bounding
    box of S (h_S(±e_i)).
    """
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for i, lab in enumerate(("north", "east", "down")):
        ax = axes[i, 0]
        lo, hi = nominal_ned[:, i] - half_widths[i], nominal_ned[:, i] + half_widths[i]
        ax.fill_between(time_s, lo, hi, alpha=0.3, label="x̄ ⊕ S (position)")
        ax.plot(time_s, reference_ned_m[:, i], "k--", lw=0.8, label="reference")
        ax.plot(time_s, nominal_ned[:, i], lw=0.9, label="nominal x̄")
        ax.plot(time_s, state_ned[:, i], lw=0.9, label="vehicle x")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
        ax = axes[i, 1]
        for k, name in ((i, "position error [m]"), (i + 3, "velocity error [m/s]")):
            (line,) = ax.plot(time_s, state_ned[:, k] - nominal_ned[:, k], lw=0.8, label=name)
            ax.axhline(half_widths[k], color=line.get_color(), ls="--", lw=0.8)
            ax.axhline(-half_widths[k], color=line.get_color(), ls="--", lw=0.8)
        ax.set_ylabel(f"{lab}: x − x̄ (dashed: ±h_S)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 1].legend(fontsize=7, loc="upper right")
    axes[2, 0].set_xlabel("time [s]")
    axes[2, 1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_panels(
    panels: Sequence[tuple[str, Sequence[tuple[np.ndarray, np.ndarray, str, str]]]],
    path: Path,
    title: str,
    *,
    xlabel: str = "time [s]",
) -> Path:
    """Stacked panels on one x axis: each a y label and lines (x, y, label, matplotlib format) — seed 002 Figs. 2–4."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.6 * len(panels) + 0.8), sharex=True, squeeze=False)
    for ax, (ylabel, lines) in zip(axes[:, 0], panels, strict=True):
        for x, y, label, fmt in lines:
            ax.plot(x, y, fmt, lw=1.0, ms=4, label=label)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if any(label for _, _, label, _ in lines):
            ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_region(
    plant: SoiPlant,
    lam: float,
    t_df: float,
    path: Path,
    points: Mapping[str, tuple[float, float]] | None = None,
) -> Path:
    """K_p–K_i stability region (CRB + RRB) for one λ and T_df; ``points`` are marked and labelled."""
    curve = crb(plant, lam, t_df)
    poly = curve.polygon()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.fill(poly[:, 0], poly[:, 1], color="tab:green", alpha=0.2, label="stable (CRB/RRB)")
    ax.plot(curve.kp, curve.ki, "tab:green", lw=1.5, label="CRB (eq. 29)")
    ax.axhline(0.0, color="k", lw=1.0, label="RRB: $K_i = 0$")
    for i, (name, (kp, ki)) in enumerate((points or {}).items()):
        ax.plot([kp], [ki], "o", ms=6)
        ax.annotate(name, (kp, ki), textcoords="offset points", xytext=(5, 5 + 12 * i), fontsize=8)
    ax.set_xlabel("$K_p$")
    ax.set_ylabel("$K_i$")
    ax.set_title(
        f"{plant.name}: $k$={plant.gain:g}, $\\theta_t$={plant.delay_s:g} s, $\\lambda$={lam:g}, $T_{{df}}$={t_df:g}"
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_surface(plant: SoiPlant, t_df: float, path: Path, lams: np.ndarray | None = None, points: int = 300) -> Path:
    """Stability boundary surface: the CRB over λ (default 0.05..0.5, Table 1's λ range) for one T_df."""
    lam_grid = np.linspace(0.05, 0.5, 30) if lams is None else np.asarray(lams, dtype=float)
    curves = [crb(plant, float(lam), t_df, points) for lam in lam_grid]
    kp = np.vstack([c.kp for c in curves])
    ki = np.vstack([c.ki for c in curves])
    lam = np.repeat(lam_grid[:, None], points, axis=1)
    fig = plt.figure(figsize=(7.0, 5.6))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(kp, ki, lam, cmap="viridis", linewidth=0, antialiased=True, alpha=0.85)
    ax.set_xlabel("$K_p$")
    ax.set_ylabel("$K_i$")
    ax.set_zlabel("$\\lambda$")
    ax.set_title(f"{plant.name}: stability boundary surface, $T_{{df}}$={t_df:g}")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = [
    "plot_attitude",
    "plot_ball_catch",
    "plot_errors",
    "plot_histogram",
    "plot_panels",
    "plot_paths_3d",
    "plot_region",
    "plot_surface",
    "plot_tube",
]
