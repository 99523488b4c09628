"""Drawing helpers shared by the figures of ``lvs experiment paper`` (Figs 12-15): the panel grid,
the x-z axes with the fitting region and the head, one legend per figure right under the
panels, distance axes whose ticks can be read, the save step (PNG and PDF). Figures are a
paper column wide (two columns for several panels side by side), in the type sizes of
:data:`lvs.servo.episode_plots.STYLE` (:func:`styled`)."""

from __future__ import annotations

import functools
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lvs.calibration.design import region_outline  # noqa: E402
from lvs.model.kinematics import forward  # noqa: E402
from lvs.servo.episode_plots import COLUMN_IN, FORMATS  # noqa: E402
from lvs.servo.episode_plots import STYLE as TYPE  # noqa: E402

#: Width of a figure spanning both columns of a page [in].
PAGE_IN = 7.0

STYLE = {"lvs-atan": dict(color="tab:blue", lw=1.8, label="L-VS (atan)"),
         "lvs-linear": dict(color="tab:cyan", lw=1.4, ls="--", label="L-VS (linear)"),
         "cvs": dict(color="tab:red", lw=1.8, label="C-VS")}


def styled(plot):
    """Draw ``plot``'s figures in the paper type sizes (a local rc context, nothing global)."""
    @functools.wraps(plot)
    def wrapper(*args, **kwargs):
        with plt.rc_context(TYPE):
            return plot(*args, **kwargs)
    return wrapper


def panels(k: int, rows_per: int = 1):
    """k panels side by side (2 per row when k > 2 and rows_per == 1); with rows_per = 2 each
    panel gets a second axis below it (k columns). One panel is a column wide, more span
    the page."""
    width = COLUMN_IN if k == 1 else PAGE_IN
    if rows_per == 2:
        fig, axes = plt.subplots(2, k, figsize=(width, 4.8 if k > 1 else 5.2), squeeze=False,
                                 height_ratios=[3, 2], layout="constrained")
        return fig, list(axes[0]), list(axes[1])
    cols = 2 if k > 1 else 1
    rows = (k + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(width, 3.2 * rows + 0.6), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[k:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:k])


def save(fig, out: Path, name: str, title: str) -> str:
    """Write ``name`` (a .png) and its PDF twin; return ``name``."""
    fig.suptitle(textwrap.fill(title, int(17 * fig.get_figwidth())), fontsize=8)
    for ext in FORMATS:
        fig.savefig(out / Path(name).with_suffix(f".{ext}"))
    plt.close(fig)
    return name


def distance_axis(bx, curves, reference: str) -> None:
    """A lower panel: the distance from the ``reference`` path over time [mm], on a linear
    axis from 0 to just above the highest of ``curves`` (the plotted distances), so that its
    ticks can be read and no run is clipped."""
    peaks = [float(np.nanmax(c)) for c in curves if len(c) and np.isfinite(c).any()]
    top = max(peaks, default=0.0)
    bx.set_ylim(0, top * 1.08 if top > 0 else 1.0)
    bx.set(xlabel="t [s]", ylabel=f"distance from the\n{reference} path [mm]")


def draw_xz(ax, g, with_region: bool = True, with_head: bool = True):
    if with_region:
        r = forward(region_outline(), g.Lu, g.Lf) * 1e3
        ax.fill(r[:, 0], r[:, 2], color="0.92", zorder=0, label="fitting region")
    if with_head:
        ax.plot([g.W * 1e3], [g.G * 1e3], "k^", ms=7, label="head")
    ax.set(xlabel="x [mm]", ylabel="z [mm]")
    ax.set_aspect("equal", adjustable="datalim")


def figure_legend(fig, ax, ncol: int = 4):
    """One legend for the whole figure, right under the panels, from ``ax``'s labelled lines
    (one column in a figure a column wide)."""
    handles, labels = ax.get_legend_handles_labels()
    if fig.get_figwidth() <= COLUMN_IN:
        ncol = 1
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, frameon=False)
    return len(labels)


def mark_stop(ax, bx, tr, distance, colour) -> bool:
    """An x where a run that did not converge stopped, on its path (``ax``, x-z) and its
    distance curve (``bx``); return whether it was drawn."""
    if tr.metrics["stop_reason"] == "converged":
        return False
    h = tr.hand[-1] * 1e3
    ax.plot(h[0], h[2], "x", color=colour, ms=7, mew=1.6)
    bx.plot(tr.t[-1], distance[-1], "x", color=colour, ms=7, mew=1.6)
    return True


def mark_ends(ax, tr, xz=True):
    if xz:
        h = tr.hand * 1e3
        ax.plot(h[0, 0], h[0, 2], "ko", ms=5)
        ax.plot(tr.target[0] * 1e3, tr.target[2] * 1e3, "k+", ms=14, mew=2)
    else:
        j = np.degrees(tr.joints)
        ax.plot(j[0, 1], j[0, 2], "ko", ms=5)


def save_with_legend(fig, top: list, out: Path, name: str, title: str) -> str:
    """One legend right under the panels (from the first upper panel's lines), then :func:`save`."""
    figure_legend(fig, top[0], ncol=min(4, 2 * len(top)))
    return save(fig, out, name, title)
