"""The summary plots of a sweep (``lvs sweep``): what happened, never an empty axis."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_summary", "column_floats"]


def column_floats(rows: list[dict], key: str) -> np.ndarray:
    """The non-empty values of column ``key`` of table rows, as floats."""
    return np.array([float(r[key]) for r in rows if r[key] != ""], dtype=float)


def plot_summary(rows: list[dict], out: str | Path) -> list[Path]:
    """What happened in a sweep, per law; return the paths.

    ``success_rate.png``: per law, a bar split into converged and each stop reason of the
    failures, with the counts. ``final_error.png``: the true final 3-D error of every episode
    (log scale), converged and not apart, with the 1 mm and 5 mm marks. ``time_to_converge.png``:
    time to converge of the converged episodes and, beside it, the time at which the others
    stopped. An axis with nothing to show says so in words.
    """
    if not rows:
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    groups = {"all": rows} | ({law: [r for r in rows if r["law"] == law]
                               for law in sorted({r["law"] for r in rows})}
                              if len({r["law"] for r in rows}) > 1 else {})
    reasons = ["converged"] + sorted({r["stop_reason"] for r in rows} - {"converged"})
    colours = dict(zip(reasons, ["tab:green", "tab:orange", "tab:red", "tab:purple", "tab:brown",
                                 "tab:gray", "tab:pink"], strict=False))
    paths = []

    fig, ax = plt.subplots(figsize=(6, 1.2 + 0.5 * len(groups)))
    for y, rs in enumerate(groups.values()):
        left = 0
        for reason in reasons:
            n = sum(r["stop_reason"] == reason for r in rs)
            if n:
                ax.barh(y, n, left=left, color=colours.get(reason, "k"),
                        label=reason if y == 0 or reason not in ax.get_legend_handles_labels()[1] else None)
                ax.text(left + n / 2, y, str(n), ha="center", va="center", fontsize=8)
                left += n
        ok = sum(r["converged"] == "1" for r in rs)
        ax.text(left, y, f"  {ok}/{len(rs)} converged ({100 * ok / len(rs):.0f} %)", va="center", fontsize=8)
    ax.set_yticks(range(len(groups)), list(groups))
    ax.invert_yaxis()
    ax.set_xlim(0, 1.45 * max(len(rs) for rs in groups.values()))
    ax.set_xlabel("episodes, by stop reason")
    ax.legend(fontsize=7, loc="lower right")
    paths.append(_save(fig, out / "success_rate.png"))

    fig, ax = plt.subplots(figsize=(6, 3.2))
    e = {c: column_floats([r for r in rows if (r["converged"] == "1") == c], "final_error_mm")
         for c in (True, False)}
    finite = np.concatenate(list(e.values()))
    if finite.size:
        lo, hi = np.log10(max(finite.min(), 1e-3)), np.log10(max(finite.max(), 10.0))
        bins = np.logspace(lo - 0.05, hi + 0.05, 30)
        for c, label, colour in ((True, "converged", "tab:green"), (False, "not converged", "tab:red")):
            if e[c].size:
                ax.hist(np.maximum(e[c], 1e-3), bins=bins, alpha=0.6, color=colour,
                        label=f"{label} ({e[c].size})")
        for mm in (1.0, 5.0):
            ax.axvline(mm, color="k", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.legend(fontsize=8)
    else:
        _nothing(ax, f"no episode of {len(rows)} has a final error (all errors)")
    ax.set_xlabel("true final 3-D error [mm] (dashed: 1 and 5 mm)")
    ax.set_ylabel("episodes")
    paths.append(_save(fig, out / "final_error.png"))

    fig, ax = plt.subplots(figsize=(6, 3.2))
    t_conv = column_floats([r for r in rows if r["converged"] == "1"], "time_to_converge_s")
    t_stop = column_floats([r for r in rows if r["converged"] != "1"], "sim_time_s")
    if t_conv.size or t_stop.size:
        bins = np.linspace(0, max(np.r_[t_conv, t_stop].max(), 1e-3) * 1.02, 30)
        if t_conv.size:
            ax.hist(t_conv, bins=bins, alpha=0.6, color="tab:green",
                    label=f"time to converge ({t_conv.size} converged)")
        if t_stop.size:
            ax.hist(t_stop, bins=bins, alpha=0.6, color="tab:red",
                    label=f"time at the stop ({t_stop.size} not converged)")
        ax.legend(fontsize=8)
        if not t_conv.size:
            ax.set_title(f"none of {len(rows)} episodes converged", fontsize=9)
    else:
        _nothing(ax, f"no episode of {len(rows)} ran (all errors)")
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("episodes")
    paths.append(_save(fig, out / "time_to_converge.png"))
    return paths


def _nothing(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
