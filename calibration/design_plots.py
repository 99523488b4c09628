"""Figures of ``lvs analyze geometry``: analogues of the paper's Figs 2, 4, 6, 7 and 8.

Drawing only; every number comes from a :class:`lvs.calibration.design.GeometryStudy`.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lvs.calibration.maps import PAPER_REGION_DEG  # noqa: E402
from lvs.model.binocular import (  # noqa: E402
    angles_from_binocular,
    binocular_from_angles,
    binocular_from_point,
    point_from_binocular,
)
from lvs.model.geometry import Geometry  # noqa: E402
from lvs.model.kinematics import forward  # noqa: E402


def _joint_lines(n: int = 40) -> list[np.ndarray]:
    """Lines of constant j1 and constant j2 over the fitting region, (n, 3) joints [rad]."""
    (a1, b1), (a2, b2) = PAPER_REGION_DEG["j1"], PAPER_REGION_DEG["j2"]
    lines = []
    for c in np.arange(a1, b1 + 0.1, 5.0):
        lines.append(np.radians(np.c_[np.zeros(n), np.full(n, c), np.linspace(a2, b2, n)]))
    for c in np.arange(a2, b2 + 0.1, 5.0):
        lines.append(np.radians(np.c_[np.zeros(n), np.linspace(a1, b1, n), np.full(n, c)]))
    return lines


def plot_all(study, out_dir: Path) -> list[Path]:
    """Write the five figures into ``out_dir``; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    g, fit = study.geometry, study.fit
    paths = []

    def save(fig, name):  # PNG (returned) and, like Figs 9-15, a PDF beside it
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=150)
        fig.savefig(p.with_suffix(".pdf"))
        plt.close(fig)
        paths.append(p)

    def approx_joints(j):  # eq (5): the joints the linear map assigns to the hand's V
        V = binocular_from_point(forward(j, g.Lu, g.Lf), g.head, g.E)
        ja = j.copy()
        ja[:, 1:] = V[:, :2] @ fit.R.T + fit.C
        return ja

    # Fig 2: joint space in the x-z plane, true (solid) and by eq (5) (dotted)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for j in _joint_lines():
        p = forward(j, g.Lu, g.Lf) * 1e3
        pa = forward(approx_joints(j), g.Lu, g.Lf) * 1e3
        ax.plot(p[:, 0], p[:, 2], "b-", lw=0.8)
        ax.plot(pa[:, 0], pa[:, 2], "r:", lw=0.9)
    ax.plot([g.W * 1e3], [g.G * 1e3], "ks", label="head (W, G)")
    ax.plot([0], [0], "ko", label="shoulder")
    ax.set(xlabel="x [mm]", ylabel="z [mm]", aspect="equal",
           title="Fig 2: joint space in x-z (solid) and eq (5) (dotted)")
    ax.legend(loc="center", fontsize=8)
    save(fig, "fig2_joint_space_xz.png")

    # Fig 4: binocular visual space (solid) and linear retina space around (9, 0, 0) deg
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for line in binocular_grid_lines(g):
        ax.plot(line[:, 0] * 1e3, line[:, 2] * 1e3, "b-", lw=0.8)
    for line in binocular_grid_lines(g, fix_V=np.radians([9.0, 0.0, 0.0])):
        ax.plot(line[:, 0] * 1e3, line[:, 2] * 1e3, "r:", lw=0.9)
    ax.set(xlabel="x [mm]", ylabel="z [mm]", aspect="equal", ylim=(0, 1000),
           title="Fig 4: binocular space (solid), eq (4) linear\naround (9, 0, 0) deg (dotted)")
    save(fig, "fig4_binocular_space_xz.png")

    # Fig 6: joint space in (gamma, theta), true (solid) and eq (5) inverted (dotted)
    Rinv = np.linalg.inv(fit.R)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for j in _joint_lines():
        V = binocular_from_point(forward(j, g.Lu, g.Lf), g.head, g.E)
        Va = (j[:, 1:] - fit.C) @ Rinv.T
        ax.plot(np.degrees(V[:, 1]), np.degrees(V[:, 0]), "b-", lw=0.8)
        ax.plot(np.degrees(Va[:, 1]), np.degrees(Va[:, 0]), "r:", lw=0.9)
    ax.set(xlabel="theta [deg]", ylabel="gamma [deg]",
           title="Fig 6: joint space in binocular space (solid), eq (5) (dotted)")
    save(fig, "fig6_joint_space_in_V.png")

    # Fig 7: SSD against W
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(study.W_mm, study.ssd_W, "b.-")
    ax.axvline(study.W_opt_mm, color="r", ls="--", label=f"minimum W = {study.W_opt_mm:.0f} mm")
    ax.set(xlabel="W [mm]", ylabel="SSD [rad^2]", title="Fig 7: SSD against W (K = -200, G = 0)")
    ax.legend()
    save(fig, "fig7_ssd_W.png")

    # Fig 8: SSD against K and G, and the (K, G) map
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(study.K_mm, study.ssd_K, "b.-", label="K (G = 0)")
    a1.plot(study.G_mm, study.ssd_G, "g.-", label="G (K = -200)")
    a1.set(xlabel="K or G [mm]", ylabel="SSD [rad^2]",
           title=f"Fig 8: SSD against K and G (W = {study.W_fig8_mm:.0f})")
    a1.legend()
    K, G = study.KG_mm[..., 0], study.KG_mm[..., 1]
    cs = a2.contourf(K, G, np.log10(study.ssd_KG), levels=20)
    fig.colorbar(cs, ax=a2, label="log10 SSD")
    ko, go = study.KG_opt_mm
    a2.plot([ko], [go], "r*", ms=12, label=f"grid minimum ({ko:.0f}, {go:.0f})")
    a2.plot([-200], [0], "wo", label="paper (-200, 0)")
    a2.set(xlabel="K [mm]", ylabel="G [mm]", title="SSD over (K, G)")
    a2.legend(fontsize=8)
    save(fig, "fig8_ssd_KG.png")
    return paths


def binocular_grid_lines(geometry: Geometry, fix_V: np.ndarray | None = None, n: int = 60):
    """Lines of constant gamma and constant theta in the x-z plane (Fig 4).

    With ``fix_V`` the lines are those of the *binocular retina space* of eq (4) in its
    linear form around that fixation: image offsets taken as angles, ``x ~ tan^-1 x``.

    Returns
    -------
    list of ndarray, each shape (n, 3)
        Points in Sigma_0 [m] (level plane through the head's tilt 0).
    """
    gammas = np.radians(np.arange(4.0, 16.1, 2.0))
    thetas = np.radians(np.arange(-30.0, 30.1, 10.0))
    lines = []
    for which, values, other in ((0, gammas, thetas), (1, thetas, gammas)):
        for v in values:
            t = np.linspace(other.min(), other.max(), n)
            V = np.zeros((n, 3))
            V[:, which] = v
            V[:, 1 - which] = t
            if fix_V is not None:  # retina space: V_lin = fix + x, true angle = fix + atan(x)
                a_fix = angles_from_binocular(np.asarray(fix_V, dtype=float))
                a = angles_from_binocular(V)
                a[:, :2] = a_fix[:2] + np.arctan(a[:, :2] - a_fix[:2])
                V = binocular_from_angles(a)
            lines.append(point_from_binocular(V, geometry.head, geometry.E))
    return lines
