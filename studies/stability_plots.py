"""Figures of ``lvs analyze attraction``: analogues of the paper's Fig 9 (x-z) and Fig 10
(joint space), sized for a paper column, PNG and PDF. Drawing only; every number comes from
a :class:`lvs.studies.stability.AttractionAnalysis`.

The domain within the movable area is shaded light; the strict domain (clear of every
``dU/dt > 0`` point and of the grid's edge) is drawn over it, hatched and outlined, so that
it shows even where the two coincide; the key is a legend, not title text.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from lvs.calibration.design import region_outline  # noqa: E402
from lvs.model.kinematics import forward  # noqa: E402
from lvs.servo.episode_plots import COLUMN_IN, STYLE, save  # noqa: E402

STRICT = "tab:blue"
MOVABLE = "0.78"
RISING = "tab:red"


def _draw(ax, X, Y, a, to_xy, labelled: int = 3) -> list:
    """Shade the domains, draw U levels (the ``labelled`` outermost with their values),
    rising cells, region and target on (X, Y); return the legend's handles."""
    ax.contourf(X, Y, a.omega_movable.astype(float), levels=[0.5, 1.5], colors=[MOVABLE])
    ax.contourf(X, Y, a.omega.astype(float), levels=[0.5, 1.5], colors="none", hatches=["////"])
    ax.contour(X, Y, a.omega.astype(float), levels=[0.5], colors=STRICT, linewidths=1.4)
    ax.contourf(X, Y, (a.dUdt > 0).astype(float), levels=[0.5, 1.5], colors=[RISING], alpha=0.35)
    hi = a.U0_movable if a.U0_movable > 4 * a.U0 else 64 * a.U0
    levels = sorted({float(f"{v:.2g}") for v in np.geomspace(a.U0, hi, 4)[1:]} - {0.0})
    if levels:
        cs = ax.contour(X, Y, a.U, levels=levels, colors="k", linewidths=0.6)
        ax.clabel(cs, levels=levels[-labelled:], fmt=lambda v: f"{v:.2g}", fontsize=6.5, inline=True,
                  inline_spacing=2)
    r = to_xy(region_outline())
    ax.plot(r[:, 0], r[:, 1], "-", color="tab:purple", lw=1.2)
    t = to_xy(a.target_joints[None])
    ax.plot(t[:, 0], t[:, 1], "ko", ms=5)
    return [Patch(facecolor="white", edgecolor=STRICT, hatch="////", lw=1.4,
                  label=f"strict domain, U < {a.U0:.3g}"),
            Patch(facecolor=MOVABLE, label=f"within the movable area, U < {a.U0_movable:.3g}"),
            Patch(facecolor=RISING, alpha=0.35, label="dU/dt > 0"),
            Line2D([], [], color="k", lw=0.6, label="U levels [rad^2]"),
            Line2D([], [], color="tab:purple", lw=1.2, label="fitting region"),
            Line2D([], [], color="k", marker="o", ls="", ms=5, label="target")]


def plot_all(a, out_dir: Path) -> list[Path]:
    """Write fig9_attraction_xz and fig10_attraction_joints (PNG and PDF); return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    J = np.stack(np.meshgrid(np.zeros(1), a.j1_grid, a.j2_grid, indexing="ij"), axis=-1)[0]
    g = a.geometry
    paths: list[Path] = []

    def xz(j):
        p = forward(j, g.Lu, g.Lf) * 1e3
        return np.stack([p[..., 0], p[..., 2]], axis=-1)

    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.6), layout="constrained")
        P = xz(J)
        handles = _draw(ax, P[..., 0], P[..., 1], a, xz, labelled=1)  # the inner ones crowd here
        ax.plot([g.W * 1e3], [g.G * 1e3], "g^", ms=7)
        ax.annotate("head", (g.W * 1e3, g.G * 1e3), xytext=(6, -3), textcoords="offset points",
                    fontsize=7, color="g")
        handles.append(Line2D([], [], color="g", marker="^", ls="", ms=7, label="head"))
        ax.set(xlabel="x [mm]", ylabel="z [mm]", aspect="equal",
               title="Fig 9 analogue: domain of attraction (x-z)")
        ax.grid(False)
        fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
        paths += save(fig, out_dir, "fig9_attraction_xz")

        fig, ax = plt.subplots(figsize=(COLUMN_IN, 4.4), layout="constrained")
        D = np.degrees(J)
        handles = _draw(ax, D[..., 1], D[..., 2], a, lambda j: np.degrees(j[..., 1:]))
        ax.set(xlabel="j1 [deg]", ylabel="j2 [deg]",
               title="Fig 10 analogue: domain of attraction (joint space)")
        ax.grid(False)
        fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
        paths += save(fig, out_dir, "fig10_attraction_joints")
    return paths
