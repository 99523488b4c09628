"""Figures of ``lvs analyze attraction``: analogues of the paper's Fig 9 (x-z) and Fig 10
(joint space). Drawing only; every number comes from a
:class:`servo.stability.AttractionAnalysis`."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from calibration.design import region_outline  # noqa: E402
from plant.kinematics import forward  # noqa: E402


def _draw(ax, X, Y, a, to_xy):
    """Shade the domains, draw U levels, rising cells, region and target on (X, Y)."""
    ax.contourf(X, Y, a.omega.astype(float), levels=[0.5, 1.5], colors=["0.85"])
    ax.contourf(X, Y, a.omega_movable.astype(float), levels=[0.5, 1.5], colors=["0.55"])
    ax.contourf(X, Y, (a.dUdt > 0).astype(float), levels=[0.5, 1.5], colors=["tab:red"], alpha=0.35)
    levels = sorted({float(v) for v in a.U0 * np.array([0.25, 0.5, 1.0, 2.0, 4.0])} - {0.0})
    if levels:
        cs = ax.contour(X, Y, a.U, levels=levels, colors="k", linewidths=0.6)
        ax.clabel(cs, fmt="%.2g", fontsize=6)
    r = to_xy(region_outline())
    ax.plot(r[:, 0], r[:, 1], "b-", lw=1.2, label="fitting region")
    t = to_xy(a.target_joints[None])
    ax.plot(t[:, 0], t[:, 1], "ko", ms=6, label="target")
    ax.legend(loc="upper right", fontsize=7)


def plot_all(a, out_dir: Path) -> list[Path]:
    """Write fig9_attraction_xz.png and fig10_attraction_joints.png; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    J = np.stack(np.meshgrid(np.zeros(1), a.j1_grid, a.j2_grid, indexing="ij"), axis=-1)[0]
    g = a.geometry
    paths = []
    title = (f"light: U < U0 = {a.U0:.3g}, dark: movable area, U < {a.U0_movable:.3g}; "
             "red: dU/dt > 0")

    def save(fig, name: str) -> Path:
        fig.suptitle(title, fontsize=8)
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=120)
        plt.close(fig)
        return out_dir / name

    def xz(j):
        p = forward(j, g.Lu, g.Lf) * 1e3
        return np.stack([p[..., 0], p[..., 2]], axis=-1)

    fig, ax = plt.subplots(figsize=(6.5, 6))
    P = xz(J)
    _draw(ax, P[..., 0], P[..., 1], a, xz)
    ax.plot([g.W * 1e3], [g.G * 1e3], "g^", label="head")
    ax.set(xlabel="x [mm]", ylabel="z [mm]", title="Fig 9 analogue: domain of attraction (x-z)",
           aspect="equal")
    paths.append(save(fig, "fig9_attraction_xz.png"))

    fig, ax = plt.subplots(figsize=(6.5, 6))
    D = np.degrees(J)
    _draw(ax, D[..., 1], D[..., 2], a, lambda j: np.degrees(j[..., 1:]))
    ax.set(xlabel="j1 [deg]", ylabel="j2 [deg]",
           title="Fig 10 analogue: domain of attraction (joint space)")
    paths.append(save(fig, "fig10_attraction_joints.png"))
    return paths
