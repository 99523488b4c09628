"""Figures of one servo episode: analogues of the paper's Figs 12-15, sized for a paper column
(3.4 in wide), each written as PNG (300 dpi) and PDF. Drawing only.

Every time plot marks the frames where a marker coasted (the smoother predicted) or was
lost, and the fault events; a run whose cameras were turned gets a camera-angle plot, and a
3-D run's hand path is shown in x-z and x-y.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lvs.model.geometry import Geometry  # noqa: E402
from lvs.model.kinematics import forward  # noqa: E402
from lvs.runtime.log import MARKER_STATES  # noqa: E402
from lvs.servo.metrics import joints_or_truth  # noqa: E402
from lvs.servo.stop import image_error_px  # noqa: E402

#: Width of a paper column [in] and the type sizes of every episode figure.
COLUMN_IN = 3.4
STYLE = {"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "xtick.labelsize": 7,
         "ytick.labelsize": 7, "legend.fontsize": 7, "lines.linewidth": 1.0,
         "axes.grid": True, "grid.alpha": 0.3, "savefig.dpi": 300}
FORMATS = ("png", "pdf")
_COAST, _LOST = MARKER_STATES.index("coasting"), MARKER_STATES.index("lost")


def save(fig, out_dir: Path, stem: str) -> list[Path]:
    """Write ``stem`` in every format of :data:`FORMATS`; close the figure; return the paths."""
    paths = []
    for ext in FORMATS:
        p = out_dir / f"{stem}.{ext}"
        fig.savefig(p)
        paths.append(p)
    plt.close(fig)
    return paths


def marker_states(log) -> np.ndarray:
    """Per frame, hand and target: 0 measured, 1 coasting, 2 lost, shape (N, 2).

    From the logged ``marker_state``; for a log that predates it, from which features are
    finite (raw NaN and smoothed finite = coasting), which misses rejected measurements.
    """
    s = np.asarray(log.marker_state)
    if len(s) and (s >= 0).all():
        return s
    raw = np.stack([log.hand_raw, log.target_raw], axis=1)
    smooth = np.stack([log.hand_smooth, log.target_smooth], axis=1)
    measured, predicted = np.isfinite(raw).all(axis=2), np.isfinite(smooth).all(axis=2)
    return np.where(~predicted, _LOST, np.where(measured, 0, _COAST))


def fault_events(log) -> list[tuple[float, str]]:
    """The faults' events of the run (not the loop's own), ``(t_s, text)``."""
    return [(float(t), str(w)) for t, w in log.meta.get("extra", {}).get("events", [])
            if not str(w).startswith("loop:")]


def _spans(mask: np.ndarray, t: np.ndarray, dt: float) -> list[tuple[float, float]]:
    """Time intervals [s] of the runs of True frames (each frame covers t +- dt/2)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [(t[a] - dt / 2, t[b - 1] + dt / 2) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def mark_events(ax, log, labels: bool = True) -> None:
    """Shade coasting (orange) and lost (red) frames, draw fault events (dashed grey)."""
    t = log.t
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1 / 30
    s = marker_states(log)
    for state, colour, name in ((_COAST, "tab:orange", "coasting"), (_LOST, "tab:red", "lost")):
        for i, (a, b) in enumerate(_spans((s == state).any(axis=1), t, dt)):
            ax.axvspan(a, b, color=colour, alpha=0.25, lw=0, label=name if i == 0 and labels else None)
    for i, (te, _) in enumerate(fault_events(log)):
        ax.axvline(te, color="0.35", ls="--", lw=0.8, label="fault event" if i == 0 and labels else None)


def _legend_below(fig, axes, ncol: int = 3) -> None:
    """One legend under the panels (never over the data), from every labelled artist."""
    seen: dict[str, object] = {}
    for ax in np.atleast_1d(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=ncol,
                   frameon=False, handlelength=1.6, columnspacing=1.0)


#: The markers' colours in the plots, as in the scene (lvs.plant.scene.HAND_RGB red, TARGET_RGB green).
HAND_C, TARGET_C = "tab:red", "tab:green"


def _path_panel(ax, hand, target, i: int, j: int, names: tuple[str, str], legend: bool) -> None:
    ax.plot(hand[:, i], hand[:, j], "-", color=HAND_C, label="hand path" if legend else None)
    ax.plot(hand[0, i], hand[0, j], "o", color=HAND_C, ms=5, label="start" if legend else None)
    ax.plot(hand[-1, i], hand[-1, j], "s", color=HAND_C, ms=4, mfc="none",
            label="end" if legend else None)
    ax.plot(target[-1, i], target[-1, j], "+", color=TARGET_C, ms=10, mew=1.5,
            label="target" if legend else None)
    ax.set(xlabel=f"{names[0]} [mm]", ylabel=f"{names[1]} [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)


def _planar(spec: dict, log) -> bool:
    """The run stayed in the arm's level plane (j0 = 0, target y = 0), as the scenario says
    (:attr:`lvs.servo.scenarios.Scenario.planar`); from the logged truth without a spec."""
    if "start_joints_deg" in spec and "target_mm" in spec:
        return abs(spec["start_joints_deg"][0]) < 1e-9 and abs(spec["target_mm"][1]) < 1e-6
    return bool(np.allclose(log.truth_joints[:, 0], 0.0, atol=1e-6)
                and np.allclose(log.truth_target[:, 1], 0.0, atol=1e-6))


def plot_episode(ep, out_dir: Path) -> list[Path]:
    """Write ``fig12_hand_path``, ``fig13_joint_paths``, ``fig14_left_image_x``,
    ``fig15_parallax`` and, when the cameras were turned, ``fig13_camera_angles``, each as
    PNG and PDF, into ``out_dir``; return their paths."""
    log, m = ep.log, ep.metrics
    spec = m.get("spec", {})
    out_dir.mkdir(parents=True, exist_ok=True)
    planar = _planar(spec, log)
    err = "n/a" if m["final_error_mm"] is None else f"{m['final_error_mm']:.3f} mm"
    title = f"{m['law'].upper()} {m['scenario']}: {m['stop_reason']}, final error {err}"
    t = log.t
    paths: list[Path] = []
    with plt.rc_context(STYLE):
        hand, target = log.truth_hand * 1e3, log.truth_target * 1e3
        if not np.isfinite(hand).any():  # no ground truth: the encoders through eq (1)
            g = Geometry.from_cli_dict(log.meta["geometry"])
            hand = forward(np.asarray(log.joints, float), g.Lu, g.Lf) * 1e3
            title += "\n(no truth: the hand from the encoders, eq (1))"
        if planar:
            fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.3), layout="constrained")
            _path_panel(ax, hand, target, 0, 2, ("x", "z"), True)
            axes = [ax]
        else:  # a 3-D run: the path seen from above (x-z) and from the front (x-y, y down)
            fig, axes = plt.subplots(2, 1, figsize=(COLUMN_IN, 5.4), layout="constrained")
            _path_panel(axes[0], hand, target, 0, 2, ("x", "z"), True)
            _path_panel(axes[1], hand, target, 0, 1, ("x", "y"), False)
            axes[1].invert_yaxis()
            axes[0].set_title("from above", fontsize=7)
            axes[1].set_title("from the head (y down)", fontsize=7)
        fig.suptitle(f"Fig 12: hand path\n{title}", fontsize=7)
        _legend_below(fig, axes, ncol=4)
        paths += save(fig, out_dir, "fig12_hand_path")

        j = np.degrees(joints_or_truth(log))
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(COLUMN_IN, 5.0), layout="constrained",
                                     height_ratios=[3, 2])
        a1.plot(j[:, 1], j[:, 2], "b-", label="joint path")
        a1.plot([j[0, 1], j[-1, 1]], [j[0, 2], j[-1, 2]], "k:", label="straight segment")
        a1.plot(j[0, 1], j[0, 2], "bo", ms=5, label="start")
        a1.plot(j[-1, 1], j[-1, 2], "bs", ms=4, mfc="none", label="end")
        a1.set(xlabel="j1 [deg]", ylabel="j2 [deg]",
               title=f"deviation from the segment {m['joint_path_deviation_deg']:.2f} deg")
        a1.margins(0.08)
        for i in range(3):
            a2.plot(t, j[:, i], label=f"j{i}")
        if spec.get("neck"):  # lvs servo --neck on
            a2.plot(t, np.degrees(log.neck_angle), "k--", label="neck zeta")
        mark_events(a2, log)
        a2.set(xlabel="t [s]", ylabel="joint [deg]")
        fig.suptitle(f"Fig 13: joint path\n{title}", fontsize=7)
        _legend_below(fig, [a1, a2], ncol=3)
        paths += save(fig, out_dir, "fig13_joint_paths")

        fig, ax = plt.subplots(figsize=(COLUMN_IN, 2.8), layout="constrained")
        ax.plot(t, log.hand_smooth[:, 0], "-", color=HAND_C, label="hand")
        ax.plot(t, log.target_smooth[:, 0], "-", color=TARGET_C, label="target")
        mark_events(ax, log)
        ax.set(xlabel="t [s]", ylabel="u^L [px]")
        fig.suptitle(f"Fig 14: X in the left image (smoothed)\n{title}", fontsize=7)
        _legend_below(fig, ax, ncol=3)
        paths += save(fig, out_dir, "fig14_left_image_x")

        d = log.hand_smooth - log.target_smooth
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(COLUMN_IN, 4.6), sharex=True,
                                     layout="constrained")
        a1.plot(t, d[:, 0] - d[:, 1], label="(u^L - u^R)")
        a1.plot(t, (d[:, 0] + d[:, 1]) / 2, label="(u^L + u^R)/2")
        if not planar:
            a1.plot(t, (d[:, 2] + d[:, 3]) / 2, label="(v^L + v^R)/2")
        mark_events(a1, log, labels=False)
        a1.set(ylabel="hand - target [px]")
        e = image_error_px(np.stack([log.hand_smooth, log.target_smooth], axis=1), planar)
        e_true = image_error_px(np.stack([log.truth_hand_px, log.truth_target_px], axis=1), planar)
        a2.semilogy(t, np.maximum(e, 1e-4), "k-", label="servoed error, measured")
        a2.semilogy(t, np.maximum(e_true, 1e-4), "g--", label="servoed error, true")
        tol = m.get("converge_tolerance_px")  # what the settled mean was held to, noise included
        if tol:
            a2.axhline(tol, color="0.5", lw=0.8, ls=":", label=f"tolerance {tol:.2g} px (2 s mean)")
        elif spec.get("tol_px"):
            a2.axhline(spec["tol_px"], color="0.5", lw=0.8, ls=":", label=f"tolerance {spec['tol_px']:g} px")
        mark_events(a2, log)
        a2.set(xlabel="t [s]", ylabel="image error [px]")
        fig.suptitle(f"Fig 15: parallaxes and the servoed image error\n{title}", fontsize=7)
        _legend_below(fig, [a1, a2], ncol=2)
        paths += save(fig, out_dir, "fig15_parallax")

        if spec.get("camera_turn") or any(f.get("kind") == "jerk" for f in spec.get("faults", [])):
            a = np.degrees(log.truth_camera_angles)
            fig, ax = plt.subplots(figsize=(COLUMN_IN, 2.8), layout="constrained")
            for i, (name, c) in enumerate((("alpha_L (left pan)", "tab:blue"),
                                           ("alpha_R (right pan)", "tab:red"),
                                           ("alpha_D (tilt)", "tab:green"))):
                ax.plot(t, a[:, i], color=c, label=name)
            mark_events(ax, log)
            ax.set(xlabel="t [s]", ylabel="camera angle [deg]")
            turn = spec.get("camera_turn") or {}
            what = (f"{turn['amp_deg']:g} deg at {turn['freq_hz']:g} Hz, {turn['phase']}" if turn
                    else "a jerk")
            fig.suptitle(f"Camera angles, true (pan disturbance {what})\n{title}", fontsize=7)
            _legend_below(fig, ax, ncol=3)
            paths += save(fig, out_dir, "fig13_camera_angles")
    return paths
