"""The figure of :mod:`lvs.studies.robustness`: one panel per error, the success rate against the
error's magnitude for both laws, the image-in-the-loop plant solid and the kinematic plant
dashed, the 50 % line and each point's episode count. Drawing only; every number comes from a
:class:`lvs.studies.robustness.RobustnessResult`."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lvs.servo.episode_plots import STYLE as TYPE  # noqa: E402

__all__ = ["plot_robustness", "FIGURE"]

FIGURE = "robustness_success.png"
_COLOUR = {"lvs": "tab:blue", "cvs": "tab:red"}
_NAME = {"lvs": "L-VS", "cvs": "C-VS"}


def plot_robustness(result, out: str | Path, labels: dict[str, str] | None = None) -> list[Path]:
    """``robustness_success.png`` (and .pdf): success rate [%] against magnitude, one panel per
    error of the plan (``labels``: error -> axis label, default the error's name); return the
    paths."""
    labels = labels or {}
    out = Path(out)
    errors = list(result.plan.errors)
    plants = [p for p in ("image", "kinematic") if any(q.plant == p for q in result.points)]
    cols = 4 if len(errors) > 4 else len(errors)
    rows = (len(errors) + cols - 1) // cols
    with plt.rc_context(TYPE):
        fig, axes = plt.subplots(rows, cols, figsize=(2.1 * cols + 0.4, 2.1 * rows + 0.8), squeeze=False,
                                 sharey=True, layout="constrained")
        for ax in axes.flat[len(errors):]:
            ax.set_visible(False)
        for ax, e in zip(axes.flat, errors, strict=False):
            for law in ("lvs", "cvs"):
                for plant in plants:
                    c = result.curve(plant, e, law)
                    if not c:
                        continue
                    image = plant == "image"  # L-VS wide under C-VS: both show where they agree
                    ax.plot([p.magnitude for p in c], [100 * p.success_rate for p in c],
                            color=_COLOUR[law], ls="-" if image else "--", marker="o" if image else "x",
                            ms=(5 if law == "lvs" else 3) if image else 4,
                            lw=(3.2 if law == "lvs" else 1.3) if image else 1.0,
                            alpha=0.55 if law == "lvs" and image else 1.0, zorder=3 if law == "cvs" else 2,
                            label=f"{_NAME[law]}, {'image loop' if image else 'kinematic'}")
            ax.axhline(50, color="0.5", lw=0.6, ls=":")
            n = sorted({p.episodes for p in result.points if p.error == e})
            ax.set_title(e + f" (n = {'/'.join(str(k) for k in n)})")
            ax.set_xlabel(labels.get(e, e), fontsize="small")
            ax.set_ylim(-5, 105)
            ax.grid(alpha=0.3)
        for ax in axes[:, 0]:
            ax.set_ylabel("success [%]")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=4, frameon=False)
        fig.suptitle("Success (converged, within 2 mm) against the model's error, per law")
        paths = [out / FIGURE, out / FIGURE.replace(".png", ".pdf")]
        for p in paths:
            fig.savefig(p, dpi=150)
        plt.close(fig)
    return paths
