"""PNG plots of the PI^λ-D stability boundaries (seed 001, Fig. 3–4): the K_p–K_i region and the surfaces.

The only matplotlib importer of the fractional package (Agg backend, no display). The region plot draws
the CRB (eq. 29, as derived in :mod:`.stability`) and the RRB K_i = 0 for one (λ, T_df), with the
points given (e.g. Table 2's gains); the surface plot stacks the CRB over λ into the stability
boundary surface (K_p, K_i, λ) for one T_df, as Fig. 4 draws it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from companion.controllers.fractional.plant_model import SoiPlant
from companion.controllers.fractional.stability import crb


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
