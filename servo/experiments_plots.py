"""Figures of ``lvs experiment paper`` for the PyBullet experiments: analogues of the paper's
Fig 12 (hand paths of L-VS and C-VS overlaid, and their joint paths) and Figs 13-15 (camera
turning: hand paths, the left image's X over time, parallaxes over time). Drawing only; every
line is a :class:`servo.experiments.Trace` of the same run.
"""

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


def _grid(k: int, rows_per: int = 1):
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


def _save(fig, out: Path, name: str, title: str, legend_rows: int = 0) -> str:
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.035 * legend_rows, 1, 1))
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def _xz(ax, g, with_region: bool = True, with_head: bool = True):
    if with_region:
        r = forward(region_outline(), g.Lu, g.Lf) * 1e3
        ax.fill(r[:, 0], r[:, 2], color="0.92", zorder=0, label="fitting region")
    if with_head:
        ax.plot([g.W * 1e3], [g.G * 1e3], "k^", ms=7, label="head")
    ax.set(xlabel="x [mm]", ylabel="z [mm]")
    ax.set_aspect("equal", adjustable="datalim")


def _figure_legend(fig, ax, ncol: int = 4):
    """One legend for the whole figure, below the panels, from ``ax``'s labelled lines."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    return len(labels)


def _ends(ax, tr, xz=True):
    if xz:
        h = tr.hand * 1e3
        ax.plot(h[0, 0], h[0, 2], "ko", ms=5)
        ax.plot(tr.target[0] * 1e3, tr.target[2] * 1e3, "k+", ms=14, mew=2)
    else:
        j = np.degrees(tr.joints)
        ax.plot(j[0, 1], j[0, 2], "ko", ms=5)


def plot_trajectories(traces, plan, g, out: Path) -> list[str]:
    """fig12_hand_paths.png (x-z) and fig12_joint_paths.png (j1-j2), one panel per scenario."""
    from servo.experiments import Run, fmt

    names = []
    fig, axes = _grid(len(plan.scenarios))
    for ax, s in zip(axes, plan.scenarios, strict=True):
        _xz(ax, g)
        for law in plan.laws:
            tr = traces[Run(s, law)]
            h = tr.hand * 1e3
            ax.plot(h[:, 0], h[:, 2], **STYLE[law])
        _ends(ax, traces[Run(s, plan.laws[0])])
        ax.set_title(f"{s} (o start, + target)", fontsize=10)
        ax.legend(fontsize=8, loc="best")
    names.append(_save(fig, out, "fig12_hand_paths.png",
                       "Fig 12 analogue: hand paths in x-z, PyBullet loop (gaze on)"))

    fig, axes = _grid(len(plan.scenarios))
    rj = np.degrees(region_outline())
    for ax, s in zip(axes, plan.scenarios, strict=True):
        ax.fill(rj[:, 1], rj[:, 2], color="0.92", zorder=0, label="fitting region")
        for law in plan.laws:
            tr = traces[Run(s, law)]
            j = np.degrees(tr.joints)
            st = dict(STYLE[law])
            st["label"] = f"{st['label']}: dev {fmt(tr.metrics['joint_path_deviation_deg'])} deg"
            ax.plot(j[:, 1], j[:, 2], **st)
        j = np.degrees(traces[Run(s, plan.laws[0])].joints)
        ax.plot(j[[0, -1], 1], j[[0, -1], 2], "k:", lw=1, label="straight segment")
        _ends(ax, traces[Run(s, plan.laws[0])], xz=False)
        ax.set(xlabel="j1 [deg]", ylabel="j2 [deg]", title=f"{s} (o start)")
        ax.legend(fontsize=8, loc="best")
    names.append(_save(fig, out, "fig12_joint_paths.png",
                       "Sec 5.2: joint paths (j1, j2) of L-VS and C-VS, PyBullet loop"))
    return names


def plot_calibration(traces, plan, g, out: Path) -> list[str]:
    """fig12_calibration_error.png: each knob's hand path over the calibrated one (x-z), and
    its distance from the calibrated path over time."""
    from servo.experiments import Run, distance_to_path_mm

    if not plan.knob_scenarios or not (plan.cvs_knobs or plan.lvs_knobs):
        return []
    fig, top, bottom = _grid(len(plan.knob_scenarios), rows_per=2)
    colors = plt.get_cmap("tab10").colors
    for ax, bx, s in zip(top, bottom, plan.knob_scenarios, strict=True):
        _xz(ax, g)
        base = {law: traces[Run(s, law)] for law in ("cvs", "lvs-atan")}
        for law in ("cvs", "lvs-atan"):
            h = base[law].hand * 1e3
            st = dict(STYLE[law])
            st.update(lw=4, alpha=0.3, label=st["label"] + " calibrated")
            ax.plot(h[:, 0], h[:, 2], **st)
        for i, k in enumerate(plan.cvs_knobs):
            tr = traces[Run(s, "cvs", knob=k)]
            h = tr.hand * 1e3
            c = colors[(i + 2) % len(colors)]
            ax.plot(h[:, 0], h[:, 2], color=c, lw=1.0, label=f"C-VS {k}")
            bx.plot(tr.t, distance_to_path_mm(tr.hand, base["cvs"].hand), color=c, lw=1.0)
        for k in plan.lvs_knobs:
            tr = traces[Run(s, "lvs-atan", knob=k)]
            h = tr.hand * 1e3
            ax.plot(h[:, 0], h[:, 2], color="tab:blue", lw=0.8, ls="--")
            bx.plot(tr.t, distance_to_path_mm(tr.hand, base["lvs-atan"].hand), color="tab:blue",
                    lw=1.0, ls="--")
        if plan.lvs_knobs:
            ax.plot([], [], color="tab:blue", lw=0.8, ls="--", label="L-VS under each knob")
        _ends(ax, base["cvs"])
        ax.set_title(s, fontsize=10)
        bx.set(xlabel="t [s]", ylabel="distance from the\ncalibrated path [mm]", yscale="symlog",
               ylim=(0, None))
        bx.grid(alpha=0.3)
    nc = min(4, 2 * len(top))
    k = _figure_legend(fig, top[0], ncol=nc)
    return [_save(fig, out, "fig12_calibration_error.png",
                  "Fig 12 analogue with calibration error: C-VS under each knob (L-VS dashed: unchanged)",
                  legend_rows=-(-k // nc))]


def plot_turning(traces, plan, g, out: Path) -> list[str]:
    """fig13_turning_hand_paths.png, fig14_left_image_x.png, fig15_parallax.png."""
    from servo.experiments import Run, distance_to_path_mm

    if not plan.turn_scenarios:
        return []
    names = []
    fig, top, bottom = _grid(len(plan.turn_scenarios), rows_per=2)
    colors = {"in-phase": "tab:orange", "opposite": "tab:green"}
    for ax, bx, s in zip(top, bottom, plan.turn_scenarios, strict=True):
        _xz(ax, g, with_region=False, with_head=False)
        for f in plan.turn_forms:
            ref = traces[Run(s, f)]
            h = ref.hand * 1e3
            ax.plot(h[:, 0], h[:, 2], color="k", lw=4 if f == "lvs-atan" else 2.5, alpha=0.25,
                    label=f"{STYLE[f]['label']} fixed cameras")
            for p in plan.turn_phases:
                tr = traces[Run(s, f, turn=p)]
                h = tr.hand * 1e3
                ls = "-" if f == "lvs-atan" else "--"
                ax.plot(h[:, 0], h[:, 2], color=colors[p], lw=1.0, ls=ls,
                        label=f"{STYLE[f]['label']} turning {p}")
                bx.plot(tr.t, distance_to_path_mm(tr.hand, ref.hand), color=colors[p], lw=1.0, ls=ls,
                        label=f"{STYLE[f]['label']} {p}")
        if "frozen" in plan.turn_cvs:
            ref = traces[Run(s, "cvs", knob="camera_angles=frozen")]
            h = ref.hand * 1e3
            ax.plot(h[:, 0], h[:, 2], color="tab:red", lw=4, alpha=0.25, label="C-VS fixed cameras")
            for p in plan.turn_phases:
                tr = traces[Run(s, "cvs", knob="camera_angles=frozen", turn=p)]
                h = tr.hand * 1e3
                ls = ":" if p == "opposite" else "-"
                ax.plot(h[:, 0], h[:, 2], color="tab:red", lw=1.0, ls=ls,
                        label=f"C-VS frozen angles, turning {p}")
                bx.plot(tr.t, distance_to_path_mm(tr.hand, ref.hand), color="tab:red", lw=1.0, ls=ls,
                        label=f"C-VS frozen {p}")
        _ends(ax, traces[Run(s, plan.turn_forms[0])])
        ax.set_title(s, fontsize=10)
        bx.set(xlabel="t [s]", ylabel="distance from the\nfixed-camera path [mm]", yscale="symlog",
               ylim=(0, None))
        bx.grid(alpha=0.3)
    nc = min(4, 2 * len(top))
    k = _figure_legend(fig, top[0], ncol=nc)
    amp = f"{plan.turn_amp_deg:g} deg at {plan.turn_freq_hz:g} Hz"
    names.append(_save(fig, out, "fig13_turning_hand_paths.png",
                       f"Fig 13 analogue: hand paths, cameras turning {amp} (unmeasured) vs fixed, gaze on",
                       legend_rows=-(-k // nc)))

    s = "paper-1" if "paper-1" in plan.turn_scenarios else plan.turn_scenarios[0]
    f, p = plan.turn_forms[0], plan.turn_phases[0]
    fixed, turn = traces[Run(s, f)], traces[Run(s, f, turn=p)]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for tr, ls, what in ((fixed, "--", "fixed"), (turn, "-", f"turning {p}")):
        ax.plot(tr.t, tr.hand_px[:, 0], "b", ls=ls, lw=1.2, label=f"hand, {what}")
        ax.plot(tr.t, tr.target_px[:, 0], "r", ls=ls, lw=1.2, label=f"target, {what}")
    ax.set(xlabel="t [s]", ylabel="u^L [px]", title=f"{s}, {STYLE[f]['label']}")
    ax.legend(fontsize=8)
    names.append(_save(fig, out, "fig14_left_image_x.png",
                       "Fig 14 analogue: X of hand and target in the left image"))

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for tr, ls, what in ((fixed, "--", "fixed"), (turn, "-", f"turning {p}")):
        d = tr.hand_px - tr.target_px
        a1.plot(tr.t, d[:, 0] - d[:, 1], "m", ls=ls, lw=1.2, label=f"(u^L - u^R) hand - target, {what}")
        a1.plot(tr.t, (d[:, 0] + d[:, 1]) / 2, "g", ls=ls, lw=1.2,
                label=f"(u^L + u^R)/2 hand - target, {what}")
        err = np.max(np.abs(d[:, :2]), axis=1)
        a2.semilogy(tr.t, np.maximum(err, 1e-4), "k", ls=ls, lw=1.2, label=what)
    a2.axhline(turn.metrics["spec"]["tol_px"], color="0.5", lw=0.8, label="tolerance")
    a1.set(ylabel="px", title=f"{s}, {STYLE[f]['label']}")
    a1.legend(fontsize=7)
    a2.set(xlabel="t [s]", ylabel="max |u_hand - u_target| [px]")
    a2.legend(fontsize=7)
    names.append(_save(fig, out, "fig15_parallax.png",
                       "Fig 15 analogue: parallaxes between hand and target"))
    return names
