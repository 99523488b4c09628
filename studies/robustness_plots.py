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


def plot_robustness(result, out: str | Path) -> list[Path]:
    """``robustness_success.png`` (and .pdf): success rate [%] against magnitude, one panel per
    error of the plan; return the paths."""
    from lvs.studies.robustness import ERRORS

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
                    ax.plot([p.magnitude for p in c], [100 * p.success_rate for p in c],
                            color=_COLOUR[law], ls="-" if plant == "image" else "--",
                            marker="o" if plant == "image" else "x", ms=3.5,
                            lw=1.4 if plant == "image" else 1.0,
                            label=f"{_NAME[law]}, {'image loop' if plant == 'image' else 'kinematic'}")
            ax.axhline(50, color="0.5", lw=0.6, ls=":")
            n = sorted({p.episodes for p in result.points if p.error == e})
            ax.set_title(ERRORS[e].key + f" (n = {'/'.join(str(k) for k in n)})")
            ax.set_xlabel(ERRORS[e].label, fontsize="small")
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
