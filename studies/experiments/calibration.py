"""Sec 5.2 and the abstract: L-VS with R fixed to the nominal model map on true plants that
differ from the nominal one, and each miscalibration knob of C-VS: the claims and the figure
of the hand paths."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
from pathlib import Path

import numpy as np

from lvs.model.geometry import Geometry
from lvs.servo.metrics import distance_to_path_mm, hand_path_distance_mm
from lvs.servo.scenarios import PLANTS
from lvs.studies.experiments.plan import FINAL_MM, PATH_CHANGED_MM, PaperPlan, Run, Trace, out_of_view
from lvs.studies.experiments.plotting import (
    STYLE,
    distance_axis,
    draw_xz,
    mark_ends,
    panels,
    plt,
    save_with_legend,
    styled,
)
from lvs.studies.experiments.report import Claim, ExperimentResult, Table, fmt, verdict

#: Run.plant string -> the name of the perturbation in :data:`lvs.servo.scenarios.PLANTS`.
PLANT_NAMES = {",".join(v): k for k, v in PLANTS.items()}


def calibration_result(traces: dict[Run, Trace], plan: PaperPlan, geometry: Geometry,
                       figures: list[str]) -> ExperimentResult:
    """Abstract and Secs 3, 5.2: L-VS on each perturbed true plant (R fixed to the nominal
    model map), and C-VS under each miscalibration knob. A plant run that cannot start
    (:func:`lvs.studies.experiments.plan.out_of_view`) is not run; the claim lists it."""
    rows, n = [], {"episodes": {}}
    not_run: dict[str, str] = {}
    cvs_dp, cvs_ok, cvs_n = [], 0, 0
    cvs_by_knob: dict[str, list[float]] = {}
    lvs_err, lvs_ok, lvs_nominal, lvs_lost_at_start = [], 0, [], []
    for s in plan.knob_scenarios:
        base = {law: traces[Run(s, law)] for law in ("lvs-atan", "cvs")}
        plant_runs = []
        for p in plan.plants:
            r = Run(s, "lvs-atan", plant=p)
            why = out_of_view(r, geometry)
            if why is None:
                plant_runs.append(r)
            else:
                not_run[f"{PLANT_NAMES.get(p, p)} on {s}"] = why
                rows.append([s, "lvs-atan", f"true plant {PLANT_NAMES.get(p, p)}: {p}",
                             "not run (out of view)", None, None, None, None])
        for law, runs in (("lvs-atan", plant_runs),
                          ("cvs", [Run(s, "cvs", knob=k) for k in plan.cvs_knobs])):
            b = base[law]
            if law == "lvs-atan":
                lvs_nominal.append(b.metrics["final_error_mm"])
            rows.append([s, law, "none (calibrated, nominal plant)", b.metrics["stop_reason"],
                         b.metrics["final_error_mm"], b.metrics["joint_path_deviation_deg"], 0.0, 0.0])
            for r in runs:
                tr = traces[r]
                m = tr.metrics
                dm = (abs(m["final_error_mm"] - b.metrics["final_error_mm"])
                      if m["final_error_mm"] is not None and b.metrics["final_error_mm"] is not None
                      else None)
                # a perturbed plant moves the target too: its path is not compared
                dp = None if r.plant else hand_path_distance_mm(tr.hand, b.hand)
                what = (f"true plant {PLANT_NAMES.get(r.plant, r.plant)}: {r.plant}" if r.plant
                        else r.knob)
                n["episodes"][tr.run.name] = {"stop_reason": m["stop_reason"],
                                              "final_error_mm": m["final_error_mm"],
                                              "final_error_change_mm": dm, "path_change_mm": dp,
                                              "converged_within": tr.converged_within,
                                              "joint_path_deviation_deg": m["joint_path_deviation_deg"]}
                rows.append([s, law, what, m["stop_reason"], m["final_error_mm"],
                             m["joint_path_deviation_deg"], dm, dp])
                if r.plant:
                    lvs_err.append(m["final_error_mm"])
                    lvs_ok += tr.converged_within
                    if m["stop_reason"] == "feature_lost" and tr.t.size == 1:
                        lvs_lost_at_start.append(f"{PLANT_NAMES.get(r.plant, r.plant)} on {s}")
                else:
                    cvs_dp.append(dp)
                    cvs_by_knob.setdefault(r.knob, []).append(dp)
                    cvs_n += 1
                    cvs_ok += tr.converged_within
    lvs_n = len(lvs_err)
    measured = [e for e in lvs_err if e is not None]
    n["lvs_plant_runs"] = lvs_n
    n["lvs_plant_runs_converged_within"] = int(lvs_ok)
    n["lvs_plant_runs_without_final_error"] = lvs_n - len(measured)
    n["lvs_plant_min_final_error_mm"] = min(measured) if measured else None
    n["lvs_plant_max_final_error_mm"] = max(measured) if measured else None
    n["lvs_nominal_final_error_mm"] = lvs_nominal
    n["lvs_plant_runs_lost_in_first_frame"] = lvs_lost_at_start
    n["lvs_plant_runs_not_run"] = not_run
    n["cvs_max_path_change_mm"] = max(cvs_dp) if cvs_dp else None
    n["cvs_median_path_change_mm"] = float(np.median(cvs_dp)) if cvs_dp else None
    n["cvs_knob_runs_changed"] = int(sum(d > PATH_CHANGED_MM for d in cvs_dp))
    n["cvs_knob_runs"] = cvs_n
    n["cvs_knob_runs_converged_within"] = int(cvs_ok)
    n["cvs_knobs_without_effect"] = [k for k, v in cvs_by_knob.items() if max(v) < 1e-6]
    n["cvs_knob_largest_effect"] = (max(cvs_by_knob, key=lambda k: max(cvs_by_knob[k]))
                                    if cvs_by_knob else None)
    missing = (f" ({n['lvs_plant_runs_without_final_error']} without a final error)"
               if n["lvs_plant_runs_without_final_error"] else "")
    lost = (". Stopped in the first frame with a point not found, before the law acted: "
            + ", ".join(lvs_lost_at_start) if lvs_lost_at_start else "")
    if not_run:  # what lvs servo refuses to start is not run, and not counted
        lost += (". Not run, because on that true plant " + "; ".join(
            f"{k}: {v.replace('; bring them closer together', '')}" for k, v in not_run.items())
            + " (the check lvs servo makes before it starts)")
    claims = [
        Claim("L-VS needs no calibration: with R fixed to the nominal model map (nominal "
              "intrinsics), it positions the hand on true plants whose links (+-10 %), head "
              "(+-20 mm), baseline (+-10 %) and focal length (+-10 %) differ, apart and together "
              "(abstract, Sec 3).",
              "no calibration of camera or arm parameters needed",
              f"L-VS converged within {fmt(FINAL_MM)} mm in {lvs_ok} of {lvs_n} runs on perturbed "
              f"plants; final errors from {fmt(n['lvs_plant_min_final_error_mm'])} to "
              f"{fmt(n['lvs_plant_max_final_error_mm'])} mm{missing}, against "
              + ", ".join(f"{fmt(e)} mm ({s})" for e, s in zip(lvs_nominal, plan.knob_scenarios,
                                                               strict=True))
              + " on the nominal plant",
              verdict(lvs_n > 0 and lvs_ok == lvs_n, lvs_ok > 0),
              f"held if every run converges with a final error within {fmt(FINAL_MM)} mm; partly if "
              "some do. The true plant is built with the `--set` overrides of each perturbation "
              "while the map and the pixel normalisation stay those of the nominal geometry. The "
              "check can fail: with R's sign flipped, L-VS on the all+ plant (scenario "
              "region-back) does not converge (tests/test_servo_claims.py, "
              "test_the_perturbation_test_fails_on_a_broken_law)" + lost + "."
              if lvs_n else "no L-VS runs on perturbed plants"),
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
    table = Table("Calibration error: L-VS on perturbed true plants (R fixed to the nominal "
                  "map), C-VS under each knob (which changes only what C-VS believes); PyBullet "
                  "loop, gaze on; changes against the nominal-plant, calibrated run of the same "
                  "law (a perturbed plant moves the target, so its path is not compared)",
                  ["scenario", "law", "knob or true plant", "stop", "final error [mm]",
                   "joint path dev [deg]", "final error change [mm]", "hand path change [mm]"], rows)
    notes = ("True plants as `lvs servo --set` (the nominal geometry's links Lu_mm, Lf_mm; "
             "head W_mm, K_mm, G_mm; baseline_mm; focal_mm); the controller is designed for the "
             "nominal geometry. C-VS knobs as `lvs servo --miscalibrate`: camera_position_mm "
             "(offset of the believed head on x, y and z), baseline_pct, focal_pct, "
             "camera_angle_deg (offset of every angle reading), link_pct, "
             "camera_angles=frozen (first reading kept).")
    return ExperimentResult("calibration", "Calibration error (abstract, Secs 3 and 5.2)", claims, n,
                            [table], figures, notes)


@styled
def plot_calibration(traces, plan, g, out: Path) -> list[str]:
    """fig12_calibration_error.png: each C-VS knob's hand path over the calibrated one (x-z),
    and its distance from the calibrated path over time; L-VS's paths on the perturbed plants
    in the x-z panel only (each plant has its own target)."""
    if not plan.knob_scenarios or not (plan.cvs_knobs or plan.plants):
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
        for p in plan.plants:
            if Run(s, "lvs-atan", plant=p) not in traces:  # not run: out of view
                continue
            h = traces[Run(s, "lvs-atan", plant=p)].hand * 1e3
            ax.plot(h[:, 0], h[:, 2], color="tab:blue", lw=0.8, ls="--")
        if plan.plants:
            ax.plot([], [], color="tab:blue", lw=0.8, ls="--", label="L-VS on each perturbed plant")
        mark_ends(ax, base["cvs"])
        ax.set_title(s)
        distance_axis(bx, curves, "calibrated")
    return [save_with_legend(fig, top, out, "fig12_calibration_error.png",
                             "Fig 12 analogue with calibration error: C-VS under each knob; "
                             "L-VS dashed on each perturbed true plant, R unchanged")]
