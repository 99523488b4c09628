"""Sec 5.3 of the paper: cameras turning (unmeasured) against fixed cameras, L-VS in both forms
of eq (4) and C-VS with frozen or measured angle readings: the claims and Figs 13-15."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import math
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from lvs.servo.metrics import distance_to_path_mm, hand_path_distance_mm
from lvs.studies.experiments.plan import FINAL_MM, PaperPlan, Run, Trace
from lvs.studies.experiments.plotting import (
    COLUMN_IN,
    STYLE,
    distance_axis,
    draw_xz,
    figure_legend,
    mark_ends,
    mark_stop,
    panels,
    plt,
    save,
    save_with_legend,
    styled,
)
from lvs.studies.experiments.report import Claim, ExperimentResult, Table, fmt, verdict

#: Thresholds of the verdicts (stated in the report beside each claim).
TURN_SMALL_PCT, TURN_PARTLY_PCT = 2.0, 10.0   # worst turning deviation / fixed path length


def _ended_within(tr: Trace) -> bool:
    """The run ended with the true 3-D error <= :data:`FINAL_MM` (converged or timed out)."""
    e = tr.metrics["final_error_mm"]
    return e is not None and e <= FINAL_MM and tr.metrics["stop_reason"] in ("converged", "timeout")


def _edge_px(tr: Trace) -> float:
    """Smallest distance of the target's true projection from an image's left or right border
    over the run [px] (pixel centres 0..W-1)."""
    W = tr.image_width
    u = tr.target_true_px[:, :2]
    return float(np.nanmin(np.minimum(u, W - 1 - u)))


def camera_turn_result(traces: dict[Run, Trace], plan: PaperPlan,
                       figures: list[str]) -> ExperimentResult:
    """Sec 5.3: cameras turning (unmeasured) against fixed cameras."""
    rows, n = [], {"episodes": {}}
    lvs_dev_pct, lvs_dev_mm, lvs_ok, lvs_close = [], [], [], []
    cvs_rows = {"frozen": [], "measured": []}

    def add(tr: Trace, ref: Trace, group: str):
        m = tr.metrics
        d = hand_path_distance_mm(tr.hand, ref.hand)
        pct = 100 * d / ref.metrics["hand_path_length_mm"] if ref.metrics["hand_path_length_mm"] else None
        tail = tr.tail_image_error_px()
        dev = distance_to_path_mm(tr.hand, ref.hand)
        t_worst = float(tr.t[int(np.argmax(dev))])
        t_drop, sep = tr.dropouts()
        n["episodes"][tr.run.name] = {"stop_reason": m["stop_reason"], "final_error_mm": m["final_error_mm"],
                                      "final_image_error_px": m["final_image_error_px"],
                                      "tail_image_error_px": tail,
                                      "deviation_from_fixed_mm": d, "deviation_pct_of_path": pct,
                                      "t_worst_deviation_s": t_worst,
                                      "dropout_frames": len(t_drop),
                                      "dropout_t_s": t_drop.round(3).tolist(),
                                      "dropout_separation_px": sep.round(2).tolist()}
        rows.append([tr.run.scenario, tr.run.law + ("" if tr.run.knob is None else " frozen"),
                     group, tr.run.turn, m["stop_reason"], m["final_error_mm"],
                     m["final_image_error_px"], tail, m["time_to_converge_s"], d, pct, t_worst,
                     len(t_drop), f"{fmt(float(t_drop.min()))}-{fmt(float(t_drop.max()))}"
                     if len(t_drop) else "-"])
        return d, pct

    for s in plan.turn_scenarios:
        for phase in plan.turn_phases:
            for f in plan.turn_forms:
                tr = traces[Run(s, f, turn=phase)]
                d, pct = add(tr, traces[Run(s, f)], "gaze on")
                lvs_dev_mm.append(d)
                lvs_dev_pct.append(pct)
                lvs_ok.append(tr.converged_within)
                e = tr.metrics["final_error_mm"]
                lvs_close.append(e is not None and e <= FINAL_MM)
            for variant in plan.turn_cvs:
                knob = "camera_angles=frozen" if variant == "frozen" else None
                tr = traces[Run(s, "cvs", knob=knob, turn=phase)]
                d, pct = add(tr, traces[Run(s, "cvs", knob=knob)], "gaze on")
                cvs_rows[variant].append((tr, d))
    off_dev, off_ok = [], []
    for s in plan.gaze_off_scenarios:
        for phase in plan.turn_phases:
            tr = traces[Run(s, "lvs-atan", turn=phase, gaze=False)]
            d, _ = add(tr, traces[Run(s, "lvs-atan", gaze=False)], "gaze off")
            off_dev.append(d)
            off_ok.append(tr.converged_within)
    n["lvs_worst_deviation_mm"] = max(lvs_dev_mm) if lvs_dev_mm else None
    n["lvs_worst_deviation_pct"] = max(lvs_dev_pct) if lvs_dev_pct else None
    n["lvs_turn_runs"] = len(lvs_ok)
    n["lvs_turn_converged_within"] = int(sum(lvs_ok))
    n["lvs_turn_final_within"] = int(sum(lvs_close))
    n["lvs_turn_max_final_error_mm"] = max((traces[Run(s, f, turn=p)].metrics["final_error_mm"] or math.inf)
                                           for s in plan.turn_scenarios for p in plan.turn_phases
                                           for f in plan.turn_forms) if lvs_ok else None
    timeouts = [n["episodes"][Run(s, f, turn=p).name] for s in plan.turn_scenarios
                for p in plan.turn_phases for f in plan.turn_forms]
    timeouts = [e for e in timeouts if e["stop_reason"] == "timeout"]
    n["lvs_turn_timeouts"] = len(timeouts)
    n["lvs_turn_timeout_tail_px_max"] = max((e["tail_image_error_px"] for e in timeouts), default=None)
    n["lvs_turn_timeout_final_mm_max"] = max((e["final_error_mm"] for e in timeouts), default=None)
    n["cvs_measured_turn_timeouts"] = sum(tr.metrics["stop_reason"] == "timeout"
                                          for tr, _ in cvs_rows["measured"])
    for variant, items in cvs_rows.items():
        n[f"cvs_{variant}_turn_runs"] = len(items)
        n[f"cvs_{variant}_turn_converged_within"] = int(sum(t.converged_within for t, _ in items))
        n[f"cvs_{variant}_worst_deviation_mm"] = max((d for _, d in items), default=None)
    n["gaze_off_runs"] = len(off_ok)
    n["gaze_off_converged_within"] = int(sum(off_ok))
    n["gaze_off_worst_deviation_mm"] = max(off_dev) if off_dev else None
    by = lambda f: max((n["episodes"][Run(s, f, turn=p).name]["deviation_from_fixed_mm"]  # noqa: E731
                        for s in plan.turn_scenarios for p in plan.turn_phases), default=None)
    n["lvs_worst_deviation_by_form_mm"] = {f: by(f) for f in plan.turn_forms}
    worst_pct = n["lvs_worst_deviation_pct"]
    near, seps, n_drop = 0, [], 0
    for s in plan.turn_scenarios:
        for p in plan.turn_phases:
            for f in plan.turn_forms:
                e = n["episodes"][Run(s, f, turn=p).name]
                n_drop += e["dropout_frames"] > 0
                seps += e["dropout_separation_px"]
                near += any(0 <= e["t_worst_deviation_s"] - t <= 1.0 for t in e["dropout_t_s"])
    fixed_drop = sum(len(traces[Run(s, f)].dropouts()[0]) > 0 for s in plan.turn_scenarios
                     for f in plan.turn_forms)
    n["lvs_turn_runs_with_dropouts"] = n_drop
    n["lvs_turn_worst_within_1s_of_dropout"] = near
    n["lvs_fixed_runs_with_dropouts"] = fixed_drop
    n["dropout_separation_px_range"] = [min(seps), max(seps)] if seps else None
    amp = f"+-{fmt(plan.turn_amp_deg)} deg at {fmt(plan.turn_freq_hz)} Hz"
    claims = [
        Claim(f"Turning the cameras (about 1 Hz, by hand, angles not measured) has a very small "
              f"influence on the hand's trajectory (Sec 5.3, Fig 13). Ours: {amp}, gaze on.",
              "influence very small (figure)",
              f"worst deviation from the fixed-camera path over {len(lvs_dev_mm)} L-VS runs: "
              f"{fmt(n['lvs_worst_deviation_mm'])} mm ({fmt(worst_pct)} % of the path length); by "
              "form: " + ", ".join(f"{f} {fmt(v)} mm"
                                  for f, v in n["lvs_worst_deviation_by_form_mm"].items()),
              verdict(worst_pct is not None and worst_pct <= TURN_SMALL_PCT,
                       worst_pct is not None and worst_pct <= TURN_PARTLY_PCT),
              f"held if the worst deviation is at most {fmt(TURN_SMALL_PCT)} % of the fixed-camera "
              f"path length (partly: {fmt(TURN_PARTLY_PCT)} %); the paper gives no number. L-VS "
              "reads no camera angle; turning enters only through eq (4)'s conversion of image "
              "offsets, exact in the atan form for the pans, approximate in the linear one. "
              + (f"Besides, in {n_drop} of {len(lvs_dev_mm)} turning runs (and {fixed_drop} of "
                 f"{len(plan.turn_scenarios) * len(plan.turn_forms)} fixed-camera runs) the tracker "
                 "lost a feature for a few frames (true hand-target separation in the image "
                 f"{fmt(n['dropout_separation_px_range'][0])} to "
                 f"{fmt(n['dropout_separation_px_range'][1])} px there); the smoother's coast then "
                 "kicks the law, more so with the cameras moving. In "
                 f"{near} of {len(lvs_dev_mm)} turning runs the worst deviation came within 1 s "
                 "after such a dropout (table; Fig 13, lower panels)." if n_drop else "")),
        Claim("The image error between hand and target converges to zero smoothly while the "
              "cameras turn (Sec 5.3, Fig 15).",
              "converges smoothly (figure)",
              f"{n['lvs_turn_converged_within']} of {n['lvs_turn_runs']} L-VS turning runs met the "
              f"loop's convergence criterion with final_error_mm <= {fmt(FINAL_MM)}; "
              f"{n['lvs_turn_final_within']} ended within {fmt(FINAL_MM)} mm in 3-D (largest "
              f"{fmt(n['lvs_turn_max_final_error_mm'])} mm)",
              verdict(bool(lvs_ok) and all(lvs_ok), bool(lvs_close) and all(lvs_close)),
              "held if every run converges by the loop's criterion (lvs.servo.stop.SettledError: the "
              "smoothed image error settled below the tolerance and its noise allowance) within 2 mm; "
              "partly if every run ends within 2 mm in 3-D but some never settle. "
              + (f"The {n['lvs_turn_timeouts']} timed-out run(s) ended with a median measured image "
                 f"error of at most {fmt(n['lvs_turn_timeout_tail_px_max'])} px over their last 2 s "
                 f"(tolerance 0.02 px) and at most {fmt(n['lvs_turn_timeout_final_mm_max'])} mm in "
                 "3-D: the hand sits on the target and the tracker's noise with moving cameras "
                 "keeps the error flickering across the tolerance (Fig 15)"
                 + (f"; C-VS with measured angles timed out the same way in "
                    f"{n['cvs_measured_turn_timeouts']} of {len(cvs_rows['measured'])} turning runs."
                    if cvs_rows["measured"] else ".")
                 if timeouts else ""))]
    cvs_f = [tr for tr, _ in cvs_rows["frozen"]]
    if cvs_f:
        fails = [tr for tr in cvs_f if not _ended_within(tr)]
        n["cvs_frozen_turn_failed"] = [tr.run.name for tr in fails]
        n["cvs_frozen_turn_failure_details"] = sorted({tr.metrics["stop_detail"] for tr in fails})
        n["cvs_frozen_worst_deviation_ok_mm"] = max((d for tr, d in cvs_rows["frozen"]
                                                     if _ended_within(tr)), default=None)
        n["cvs_measured_turn_ended_within"] = sum(_ended_within(tr) for tr, _ in cvs_rows["measured"])
        k, bad = len(cvs_f), len(fails)
        claims.append(Claim(
            "Conventional schemes require that the cameras are fixed or that their angles are "
            f"measured accurately (Sec 6). Ours: C-VS with frozen angle readings, cameras turning {amp}.",
            "C-VS needs fixed cameras or measured angles",
            f"C-VS with frozen readings failed (did not end within {fmt(FINAL_MM)} mm) in {bad} of {k} "
            f"runs ({', '.join(n['cvs_frozen_turn_failed']) or 'none'}); the others deviated from "
            f"their fixed-camera path by at most {fmt(n['cvs_frozen_worst_deviation_ok_mm'])} mm"
            + (f"; with measured angles {n['cvs_measured_turn_ended_within']} of "
               f"{n['cvs_measured_turn_runs']} ended within {fmt(FINAL_MM)} mm, worst deviation "
               f"{fmt(n['cvs_measured_worst_deviation_mm'])} mm" if cvs_rows["measured"] else ""),
            verdict(2 * bad > k, bad > 0),
            "held if most frozen-angle runs fail, partly if some do. "
            + (f"The failures stopped with: {'; '.join(n['cvs_frozen_turn_failure_details'])}. "
               "When the pans turn in opposite directions the vergence changes, and depth "
               "triangulated from stale angles is wrong enough to send the hand off. "
               if fails else "")
            + "Otherwise C-VS's error is the image difference, right whatever the readings; stale "
              "angles only bend its Jacobian."))
    if off_ok:
        offs = [traces[Run(s, "lvs-atan", turn=p, gaze=False)] for s in plan.gaze_off_scenarios
                for p in plan.turn_phases]
        lost = [tr for tr in offs if not _ended_within(tr)]
        n["gaze_off_ended_within"] = len(offs) - len(lost)
        n["gaze_off_failed"] = [tr.run.name for tr in lost]
        n["gaze_off_worst_deviation_ok_mm"] = max((n["episodes"][tr.run.name]["deviation_from_fixed_mm"]
                                                   for tr in offs if _ended_within(tr)), default=None)
        n["gaze_off_lost_target_edge_px"] = min((_edge_px(tr) for tr in lost), default=None)
        claims.append(Claim(
            "The paper's own setting: cameras fixed against turned by hand only, no gaze control "
            f"(Sec 5.3). Ours: L-VS arctangent form, gaze off, {amp}.",
            "influence very small",
            f"{n['gaze_off_ended_within']} of {n['gaze_off_runs']} runs ended within {fmt(FINAL_MM)} mm "
            f"({n['gaze_off_converged_within']} by the loop's criterion), deviating from the fixed-camera "
            f"path by at most {fmt(n['gaze_off_worst_deviation_ok_mm'])} mm; failed: "
            f"{', '.join(n['gaze_off_failed']) or 'none'}",
            verdict(not lost, len(lost) < len(offs)),
            "held if every run ends within 2 mm. "
            + (f"The failed runs lost the target when the turn brought it within "
               f"{fmt(n['gaze_off_lost_target_edge_px'])} px of the image border (true projection), "
               "where the marker is cut and the tracker gives it up: without gaze control the "
               "paper's situations start with the target some 40 px from the border (gaze on "
               "keeps both markers near the centre)." if lost else "")))
    table = Table(f"Camera turning {amp}, unmeasured, against the same run with fixed cameras "
                  "(deviation = Hausdorff distance between the hand paths)",
                  ["scenario", "law", "gaze", "turn", "stop", "final error [mm]",
                   "final image error [px]", "median image error, last 2 s [px]", "time [s]",
                   "deviation [mm]", "deviation [% of path]", "t of worst deviation [s]",
                   "feature dropouts [frames]", "dropouts at t [s]"],
                  rows)
    notes = ("PyBullet loop, `--camera-turn 5,1` (in-phase: both pans together; opposite: the "
             "right pan mirrored, vergence changes). With gaze on, the fixed-camera reference is "
             "the same run without the disturbance (the gaze still centres hand and target); with "
             "gaze off the cameras are literally fixed.")
    return ExperimentResult("camera_turn", "Camera turning of Sec 5.3: Figs 13-15", claims, n,
                            [table], figures, notes)


@styled
def plot_turning(traces, plan, g, out: Path) -> list[str]:
    """fig13_turning_hand_paths.png, fig14_left_image_x.png, fig15_parallax.png."""
    if not plan.turn_scenarios:
        return []
    names = []
    fig, top, bottom = panels(len(plan.turn_scenarios), rows_per=2)
    colors = {"in-phase": "tab:orange", "opposite": "tab:green"}
    for ax, bx, s in zip(top, bottom, plan.turn_scenarios, strict=True):
        draw_xz(ax, g, with_region=False, with_head=False)
        curves, stopped = [], False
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
                curves.append(distance_to_path_mm(tr.hand, ref.hand))
                bx.plot(tr.t, curves[-1], color=colors[p], lw=1.0, ls=ls, label=f"{STYLE[f]['label']} {p}")
                stopped |= mark_stop(ax, bx, tr, curves[-1], colors[p])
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
                curves.append(distance_to_path_mm(tr.hand, ref.hand))
                bx.plot(tr.t, curves[-1], color="tab:red", lw=1.0, ls=ls, label=f"C-VS frozen {p}")
                stopped |= mark_stop(ax, bx, tr, curves[-1], "tab:red")
        if stopped:
            ax.plot([], [], "kx", ms=7, mew=1.6, ls="", label="stopped without converging")
        mark_ends(ax, traces[Run(s, plan.turn_forms[0])])
        ax.set_title(s)
        distance_axis(bx, curves, "fixed-camera")
    amp = f"{plan.turn_amp_deg:g} deg at {plan.turn_freq_hz:g} Hz"
    names.append(save_with_legend(
        fig, top, out, "fig13_turning_hand_paths.png",
        f"Fig 13 analogue: hand paths, cameras turning {amp} (unmeasured) vs fixed, gaze on"))

    s = "paper-1" if "paper-1" in plan.turn_scenarios else plan.turn_scenarios[0]
    f, p = plan.turn_forms[0], plan.turn_phases[0]
    fixed, turn = traces[Run(s, f)], traces[Run(s, f, turn=p)]
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 3.0), layout="constrained")
    for tr, ls, what in ((fixed, "--", "fixed"), (turn, "-", f"turning {p}")):
        ax.plot(tr.t, tr.hand_px[:, 0], "b", ls=ls, lw=1.2, label=f"hand, {what}")
        ax.plot(tr.t, tr.target_px[:, 0], "r", ls=ls, lw=1.2, label=f"target, {what}")
    ax.set(xlabel="t [s]", ylabel="u^L [px]", title=f"{s}, {STYLE[f]['label']}")
    figure_legend(fig, ax, ncol=2)
    names.append(save(fig, out, "fig14_left_image_x.png",
                       "Fig 14 analogue: X of hand and target in the left image"))

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(COLUMN_IN, 4.8), sharex=True, layout="constrained")
    for tr, ls in ((fixed, "--"), (turn, "-")):
        d = tr.hand_px - tr.target_px
        a1.plot(tr.t, d[:, 0] - d[:, 1], "m", ls=ls, lw=1.2)
        a1.plot(tr.t, (d[:, 0] + d[:, 1]) / 2, "g", ls=ls, lw=1.2)
        err = np.max(np.abs(d[:, :2]), axis=1)
        a2.semilogy(tr.t, np.maximum(err, 1e-4), "k", ls=ls, lw=1.2)
    tol = turn.metrics["spec"]["tol_px"]
    a2.axhline(tol, color="0.5", lw=0.8)
    a1.set(ylabel="hand - target [px]", title=f"{s}, {STYLE[f]['label']}")
    a2.set(xlabel="t [s]", ylabel="servoed error\nmax |u_hand - u_target| [px]")
    key = [("m", "-", "u^L - u^R"), ("g", "-", "(u^L + u^R)/2"), ("k", "-", "servoed error"),
           ("0.5", "-", f"tolerance {tol:g} px"), ("0.3", "--", "fixed cameras"),
           ("0.3", "-", f"turning {p}")]
    fig.legend([Line2D([], [], color=c, ls=ls) for c, ls, _ in key], [t for *_, t in key],
               loc="outside lower center", ncol=2, frameon=False)
    names.append(save(fig, out, "fig15_parallax.png",
                       "Fig 15 analogue: parallaxes between hand and target"))
    return names
