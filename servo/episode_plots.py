"""Figures of one servo episode: analogues of the paper's Figs 12-15. Drawing only."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_episode(ep, out_dir: Path) -> list[Path]:
    """Write ``fig12_hand_path_xz.png``, ``fig13_joint_paths.png``, ``fig14_left_image_x.png``
    and ``fig15_parallax.png`` into ``out_dir``; return their paths."""
    log, m = ep.log, ep.metrics
    out_dir.mkdir(parents=True, exist_ok=True)
    t = log.t
    err = "n/a" if m["final_error_mm"] is None else f"{m['final_error_mm']:.3f}"
    title = f"{m['law'].upper()} {m['scenario']}: {m['stop_reason']}, final 3-D error {err} mm"
    paths = []

    def save(fig, name):
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        p = out_dir / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    hand, target = log.truth_hand * 1e3, log.truth_target * 1e3
    fig, ax = plt.subplots(figsize=(5, 4.5))
    ax.plot(hand[:, 0], hand[:, 2], "b-", label="hand")
    ax.plot(hand[0, 0], hand[0, 2], "bo", label="start")
    ax.plot(target[-1, 0], target[-1, 2], "r+", ms=12, label="target")
    ax.set(xlabel="x [mm]", ylabel="z [mm]", aspect="equal", title="Fig 12: hand path in x-z")
    ax.legend(fontsize=8)
    save(fig, "fig12_hand_path_xz.png")

    j = np.degrees(log.truth_joints)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 4))
    a1.plot(j[:, 1], j[:, 2], "b-")
    a1.plot([j[0, 1], j[-1, 1]], [j[0, 2], j[-1, 2]], "k:", label="straight segment")
    a1.plot(j[0, 1], j[0, 2], "bo")
    a1.set(xlabel="j1 [deg]", ylabel="j2 [deg]",
           title=f"Fig 13: joint path (deviation {m['joint_path_deviation_deg']:.2f} deg)")
    a1.legend(fontsize=8)
    for i in range(3):
        a2.plot(t, j[:, i], label=f"j{i}")
    if np.isfinite(log.neck_angle).any():  # a head with a neck (lvs servo --neck on)
        a2.plot(t, np.degrees(log.neck_angle), "k--", label="neck zeta")
    a2.set(xlabel="t [s]", ylabel="joint [deg]", title="joints (and neck) over time")
    a2.legend(fontsize=8)
    save(fig, "fig13_joint_paths.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(t, log.hand_smooth[:, 0], "b-", label="hand u^L")
    ax.plot(t, log.target_smooth[:, 0], "r-", label="target u^L")
    ax.set(xlabel="t [s]", ylabel="u [px]", title="Fig 14: X in the left image")
    ax.legend(fontsize=8)
    save(fig, "fig14_left_image_x.png")

    d = log.hand_smooth - log.target_smooth
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    a1.plot(t, d[:, 0] - d[:, 1], label="(u^L - u^R) hand - target")
    a1.plot(t, d[:, 0] + d[:, 1], label="(u^L + u^R) hand - target")
    a1.plot(t, d[:, 2] + d[:, 3], label="(v^L + v^R) hand - target")
    a1.set(ylabel="px", title="Fig 15: parallaxes between hand and target")
    a1.legend(fontsize=8)
    err = np.max(np.abs(d), axis=1)
    a2.semilogy(t, np.maximum(err, 1e-4), label="measured max |I_hand - I_target|")
    te = np.max(np.abs(log.truth_hand_px - log.truth_target_px), axis=1)
    a2.semilogy(t, np.maximum(te, 1e-4), "--", label="ground truth")
    a2.set(xlabel="t [s]", ylabel="image error [px]")
    a2.legend(fontsize=8)
    save(fig, "fig15_parallax.png")
    return paths
