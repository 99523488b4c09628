"""Drawing helpers shared by the figures of ``lvs experiment paper`` (Figs 12-15): the panel grid,
the x-z axes with the fitting region and the head, one legend per figure, the save step."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from calibration.design import region_outline  # noqa: E402
from plant.kinematics import forward  # noqa: E402

STYLE = {"lvs-atan": dict(color="tab:blue", lw=1.8, label="L-VS (atan)"),
         "lvs-linear": dict(color="tab:cyan", lw=1.4, ls="--", label="L-VS (linear)"),
         "cvs": dict(color="tab:red", lw=1.8, label="C-VS")}


def panels(k: int, rows_per: int = 1):
    """k panels side by side (2 per row when k > 2 and rows_per == 1); with rows_per = 2 each
    panel gets a second axis below it (k columns)."""
    if rows_per == 2:
        fig, axes = plt.subplots(2, k, figsize=(max(5.2 * k, 7.5), 9.0), squeeze=False,
                                 gridspec_kw={"height_ratios": [3, 1.4]})
        return fig, list(axes[0]), list(axes[1])
    cols = 2 if k > 1 else 1
    rows = (k + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.6 * cols if k > 1 else 7.5, 4.8 * rows + 0.6 * (k == 1)),
                             squeeze=False)
    for ax in axes.flat[k:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:k])


def save(fig, out: Path, name: str, title: str, legend_rows: int = 0) -> str:
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.035 * legend_rows, 1, 1))
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def draw_xz(ax, g, with_region: bool = True, with_head: bool = True):
    if with_region:
        r = forward(region_outline(), g.Lu, g.Lf) * 1e3
        ax.fill(r[:, 0], r[:, 2], color="0.92", zorder=0, label="fitting region")
    if with_head:
        ax.plot([g.W * 1e3], [g.G * 1e3], "k^", ms=7, label="head")
    ax.set(xlabel="x [mm]", ylabel="z [mm]")
    ax.set_aspect("equal", adjustable="datalim")


def figure_legend(fig, ax, ncol: int = 4):
    """One legend for the whole figure, below the panels, from ``ax``'s labelled lines."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    return len(labels)


def mark_ends(ax, tr, xz=True):
    if xz:
        h = tr.hand * 1e3
        ax.plot(h[0, 0], h[0, 2], "ko", ms=5)
        ax.plot(tr.target[0] * 1e3, tr.target[2] * 1e3, "k+", ms=14, mew=2)
    else:
        j = np.degrees(tr.joints)
        ax.plot(j[0, 1], j[0, 2], "ko", ms=5)


def distance_axis(bx, reference: str) -> None:
    """A lower panel: the distance from the ``reference`` path over time [mm], symlog."""
    bx.set(xlabel="t [s]", ylabel=f"distance from the\n{reference} path [mm]", yscale="symlog",
           ylim=(0, None))
    bx.grid(alpha=0.3)


def save_with_legend(fig, top: list, out: Path, name: str, title: str) -> str:
    """One legend below the panels (from the first upper panel's lines), then :func:`save`."""
    nc = min(4, 2 * len(top))
    k = figure_legend(fig, top[0], ncol=nc)
    return save(fig, out, name, title, legend_rows=-(-k // nc))
