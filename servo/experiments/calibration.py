"""Sec 5.2 and the abstract: each miscalibration knob of C-VS, and L-VS under the same knobs
(it uses none of them): the claims and the figure of the hand paths under each knob."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import math
from pathlib import Path

import numpy as np

from servo.experiments.plan import FINAL_MM, PATH_CHANGED_MM, PaperPlan, Run, Trace
from servo.experiments.plotting import (
    STYLE,
    distance_axis,
    draw_xz,
    mark_ends,
    panels,
    plt,
    save_with_legend,
    styled,
)
from servo.experiments.report import Claim, ExperimentResult, Table, fmt, verdict
from servo.metrics import distance_to_path_mm, hand_path_distance_mm

#: Thresholds of the verdicts (stated in the report beside each claim).
UNCHANGED_MM = 0.2                            # L-VS final error and path under a knob (issue 5)


def calibration_result(traces: dict[Run, Trace], plan: PaperPlan,
                       figures: list[str]) -> ExperimentResult:
    """Abstract and Sec 5.2: each miscalibration knob for C-VS, and L-VS under the same knobs."""
    rows, n = [], {"episodes": {}}
    lvs_dm, lvs_dp, cvs_dp, cvs_ok, cvs_n = [], [], [], 0, 0
    cvs_by_knob: dict[str, list[float]] = {}
    for s in plan.knob_scenarios:
        base = {law: traces[Run(s, law)] for law in ("lvs-atan", "cvs")}
        for law, knobs in (("cvs", plan.cvs_knobs), ("lvs-atan", plan.lvs_knobs)):
            b = base[law]
            rows.append([s, law, "none (calibrated)", b.metrics["stop_reason"],
                         b.metrics["final_error_mm"], b.metrics["joint_path_deviation_deg"], 0.0, 0.0])
            for k in knobs:
                tr = traces[Run(s, law, knob=k)]
                m = tr.metrics
                dm = (abs(m["final_error_mm"] - b.metrics["final_error_mm"])
                      if m["final_error_mm"] is not None and b.metrics["final_error_mm"] is not None
                      else None)
                dp = hand_path_distance_mm(tr.hand, b.hand)
                n["episodes"][tr.run.name] = {"stop_reason": m["stop_reason"],
                                              "final_error_mm": m["final_error_mm"],
                                              "final_error_change_mm": dm, "path_change_mm": dp,
                                              "joint_path_deviation_deg": m["joint_path_deviation_deg"]}
                rows.append([s, law, k, m["stop_reason"], m["final_error_mm"],
                             m["joint_path_deviation_deg"], dm, dp])
                if law == "lvs-atan":
                    lvs_dm.append(dm if dm is not None else math.inf)
                    lvs_dp.append(dp)
                else:
                    cvs_dp.append(dp)
                    cvs_by_knob.setdefault(k, []).append(dp)
                    cvs_n += 1
                    cvs_ok += tr.converged_within
    n["lvs_max_final_error_change_mm"] = max(lvs_dm) if lvs_dm else None
    n["lvs_max_path_change_mm"] = max(lvs_dp) if lvs_dp else None
    n["cvs_max_path_change_mm"] = max(cvs_dp) if cvs_dp else None
    n["cvs_median_path_change_mm"] = float(np.median(cvs_dp)) if cvs_dp else None
    n["cvs_knob_runs_changed"] = int(sum(d > PATH_CHANGED_MM for d in cvs_dp))
    n["cvs_knob_runs"] = cvs_n
    n["cvs_knob_runs_converged_within"] = int(cvs_ok)
    n["cvs_knobs_without_effect"] = [k for k, v in cvs_by_knob.items() if max(v) < 1e-6]
    n["cvs_knob_largest_effect"] = (max(cvs_by_knob, key=lambda k: max(cvs_by_knob[k]))
                                    if cvs_by_knob else None)
    lv_ok = bool(lvs_dm) and max(lvs_dm) <= UNCHANGED_MM and max(lvs_dp) <= UNCHANGED_MM
    claims = [
        Claim("L-VS uses neither camera nor arm parameters nor angle readings, so its positioning "
              "precision is unchanged by calibration error (abstract, Sec 3).",
              "precision unchanged despite calibration error",
              f"over {len(lvs_dm)} knob runs: largest change of L-VS's final error "
              f"{fmt(n['lvs_max_final_error_change_mm'])} mm, of its hand path "
              f"{fmt(n['lvs_max_path_change_mm'])} mm",
              verdict(lv_ok, bool(lvs_dm) and max(lvs_dm) <= UNCHANGED_MM),
              f"held if both stay within {fmt(UNCHANGED_MM)} mm (issue 5). The knobs change only "
              "what C-VS believes; L-VS's law never reads them, and the episodes are "
              "deterministic, so its runs repeat exactly." if lvs_dm else "no L-VS knob runs"),
        Claim("C-VS's trajectories change with calibration error (they differ between simulation "
              "and experiment, Sec 5.2).",
              "C-VS trajectories differ",
              f"C-VS's hand path moved by more than {fmt(PATH_CHANGED_MM)} mm in "
              f"{n['cvs_knob_runs_changed']} of {cvs_n} knob runs (median "
              f"{fmt(n['cvs_median_path_change_mm'])} mm, largest {fmt(n['cvs_max_path_change_mm'])} mm)",
              verdict(cvs_n > 0 and 2 * n["cvs_knob_runs_changed"] >= cvs_n,
                       n["cvs_knob_runs_changed"] > 0),
              "held if at least half of the knob runs move C-VS's path beyond "
              f"{fmt(PATH_CHANGED_MM)} mm. A wrong Jacobian in eq (14) changes the direction C-VS "
              "moves in, not the image goal it moves to; small errors bend the path little"
              + (f"; the largest effect is {n['cvs_knob_largest_effect']}" if cvs_by_knob else "")
              + (f". {', '.join(n['cvs_knobs_without_effect'])} leave(s) C-VS exactly unchanged: "
                 "eq (14)'s image Jacobian depends on the point relative to the cameras, and a "
                 "wrongly believed head position shifts the triangulated point and the cameras "
                 "alike." if any(k.startswith("camera_position") for k in n["cvs_knobs_without_effect"])
                 else ".")),
        Claim("Conventional (image-Jacobian) servoing needs an accurate estimate of the parameters "
              "for stable convergence (Sec 1).",
              "convergence sensitive to parameter changes",
              f"C-VS converged within {fmt(FINAL_MM)} mm in {n['cvs_knob_runs_converged_within']} of "
              f"{cvs_n} knob runs",
              verdict(cvs_n > 0 and 2 * n["cvs_knob_runs_converged_within"] < cvs_n,
                       n["cvs_knob_runs_converged_within"] < cvs_n),
              "held if most knob runs fail; partly if some do. Eq (14) drives the measured image "
              "difference to zero; a wrong Jacobian only has to keep -J_true J_believed^-1 "
              "positive definite along the path for the loop to converge to the same image goal, "
              "which these error sizes do.")]
    table = Table("Calibration error: each knob changes only what C-VS believes (PyBullet loop, "
                  "gaze on); changes against the calibrated run of the same law",
                  ["scenario", "law", "knob", "stop", "final error [mm]", "joint path dev [deg]",
                   "final error change [mm]", "hand path change [mm]"], rows)
    notes = ("Knobs as `lvs servo --miscalibrate`: camera_position_mm (offset of the believed "
             "head on x, y and z), baseline_pct, focal_pct, camera_angle_deg (offset of every "
             "angle reading), link_pct, camera_angles=frozen (first reading kept).")
    return ExperimentResult("calibration", "Calibration error (abstract, Secs 3 and 5.2)", claims, n,
                            [table], figures, notes)


@styled
def plot_calibration(traces, plan, g, out: Path) -> list[str]:
    """fig12_calibration_error.png: each knob's hand path over the calibrated one (x-z), and
    its distance from the calibrated path over time."""
    if not plan.knob_scenarios or not (plan.cvs_knobs or plan.lvs_knobs):
        return []
    fig, top, bottom = panels(len(plan.knob_scenarios), rows_per=2)
    colors = plt.get_cmap("tab10").colors
    for ax, bx, s in zip(top, bottom, plan.knob_scenarios, strict=True):
        draw_xz(ax, g)
        curves = []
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
            curves.append(distance_to_path_mm(tr.hand, base["cvs"].hand))
            bx.plot(tr.t, curves[-1], color=c, lw=1.0)
        for k in plan.lvs_knobs:
            tr = traces[Run(s, "lvs-atan", knob=k)]
            h = tr.hand * 1e3
            ax.plot(h[:, 0], h[:, 2], color="tab:blue", lw=0.8, ls="--")
            curves.append(distance_to_path_mm(tr.hand, base["lvs-atan"].hand))
            bx.plot(tr.t, curves[-1], color="tab:blue", lw=1.0, ls="--")
        if plan.lvs_knobs:
            ax.plot([], [], color="tab:blue", lw=0.8, ls="--", label="L-VS under each knob")
        mark_ends(ax, base["cvs"])
        ax.set_title(s)
        distance_axis(bx, curves, "calibrated")
    return [save_with_legend(fig, top, out, "fig12_calibration_error.png",
                             "Fig 12 analogue with calibration error: C-VS under each knob "
                             "(L-VS dashed: unchanged)")]
