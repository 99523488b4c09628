"""Sec 5.2 of the paper: L-VS against C-VS in the PyBullet loop and in the kinematic model of
:mod:`lvs.plant.kinematic`: the claims and the Fig 12 analogue."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from lvs.calibration.design import region_outline
from lvs.calibration.maps import in_region
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.servo.episode import build_law
from lvs.servo.gaze import GazeControl, GazeOff
from lvs.servo.metrics import hand_path_distance_mm, joint_path_deviation_deg
from lvs.servo.scenarios import SCENARIOS
from lvs.servo.simulate import simulate
from lvs.servo.task import LAMBDA, ServoTask
from lvs.studies.experiments.plan import FINAL_MM, PATH_CHANGED_MM, PaperPlan, Run, Trace
from lvs.studies.experiments.plotting import STYLE, draw_xz, figure_legend, mark_ends, panels, save, styled
from lvs.studies.experiments.report import Claim, ExperimentResult, Table, fmt, verdict

#: Thresholds of the verdicts (stated in the report beside each claim).
STRAIGHT_RATIO = 1 / 3                        # L-VS jdev <= this x C-VS jdev


def _kinematic_run(run: Run, geometry: Geometry, plan: PaperPlan):
    """The same episode in the kinematic model of :mod:`lvs.plant.kinematic` (no images)."""
    spec = run.spec(geometry, plan)
    cam = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
    task = ServoTask(build_law(spec, cam), lambda_=spec.lambda_, vmax=spec.vmax,
                     joint_lower=geometry.joint_lower, joint_upper=geometry.joint_upper)
    return simulate(task, geometry, spec.scenario.start_joints, spec.scenario.target, camera=cam,
                    gaze=GazeControl(cam) if spec.gaze else GazeOff(), turn=spec.camera_turn,
                    max_time=spec.loop.max_time_s, tol_px=spec.loop.tol_px)


def trajectory_result(traces: dict[Run, Trace], plan: PaperPlan, geometry: Geometry,
                      kinematic: dict[Run, object], figures: list[str]) -> ExperimentResult:
    """Sec 5.2: joint-path straightness of L-VS against C-VS, and simulation vs 'experiment'."""
    rows, n = [], {"episodes": {}}
    ratios: dict[str, dict[str, float]] = {}
    for s in plan.scenarios:
        sc = SCENARIOS[s](geometry)
        inside = all(in_region(j, tol=math.radians(1e-6), joints=(1, 2))
                     for j in (sc.start_joints, sc.target_joints(geometry)))
        for law in plan.laws:
            r = Run(s, law)
            m, k = traces[r].metrics, kinematic.get(r)
            kd = joint_path_deviation_deg(k.joints) if k is not None else None
            dk = hand_path_distance_mm(traces[r].hand, k.hand) if k is not None else None
            n["episodes"][r.name] = {"stop_reason": m["stop_reason"], "final_error_mm": m["final_error_mm"],
                                     "joint_path_deviation_deg": m["joint_path_deviation_deg"],
                                     "kinematic_joint_path_deviation_deg": kd,
                                     "loop_vs_kinematic_mm": dk,
                                     "time_to_converge_s": m["time_to_converge_s"],
                                     "hand_path_length_mm": m["hand_path_length_mm"]}
            rows.append([s, "yes" if inside else "no", law, m["stop_reason"], m["final_error_mm"],
                         m["time_to_converge_s"], m["joint_path_deviation_deg"], kd,
                         m["hand_path_length_mm"], dk])
        cvs = traces[Run(s, "cvs")].metrics["joint_path_deviation_deg"] if "cvs" in plan.laws else None
        for law in plan.laws:
            if law != "cvs" and cvs:
                ratios.setdefault(s, {})[law] = traces[Run(s, law)].metrics["joint_path_deviation_deg"] / cvs
    n["ratio_lvs_over_cvs"] = ratios
    region_s = [s for s in plan.scenarios if s in ("region", "region-back")]
    paper_s = [s for s in plan.scenarios if s.startswith("paper")]

    def ratio_text(ss):
        return "; ".join(f"{s} {law}: {fmt(ratios[s][law])}" for s in ss for law in ratios.get(s, {}))

    def straight(ss):
        v = [ratios[s][law] for s in ss for law in ratios.get(s, {})]
        return (all(x <= STRAIGHT_RATIO for x in v) and bool(v), any(x <= STRAIGHT_RATIO for x in v))

    claims = []
    if region_s:
        held, partly = straight(region_s)
        claims.append(Claim(
            "L-VS's joint trajectories are almost straight, C-VS's tortuous, because L-VS works in "
            "(a linear image of) joint space and C-VS in Cartesian space (Sec 5.2); checked inside "
            "the fitting region, both directions, both forms of eq (4).",
            "qualitative (figure of joint motions not printed)",
            f"joint_path_deviation_deg L-VS / C-VS: {ratio_text(region_s)}",
            verdict(held, partly),
            f"held if L-VS's deviation is at most {fmt(STRAIGHT_RATIO)} of C-VS's on every pair. "
            "Inside the region the map of eq (6) is accurate, so eq (7) moves the "
            "joints nearly along a line; C-VS moves the hand nearly along a line in space, "
            "which bows in joint space."))
    if paper_s:
        held, partly = straight(paper_s)
        claims.append(Claim(
            "The same in the paper's two situations, (x, z) = (-300, 200) <-> (100, 300) mm (Sec 5.2).",
            "L-VS almost straight, C-VS tortuous",
            f"joint_path_deviation_deg L-VS / C-VS: {ratio_text(paper_s)}",
            verdict(held, partly),
            f"same threshold ({fmt(STRAIGHT_RATIO)}). These start and end points lie outside the "
            "fitting region (see the table), where eq (6) is a poor fit of the true map, so "
            "L-VS's path in joint space bows as well."))
    conv = [traces[Run(s, law)].converged_within for s in plan.scenarios for law in plan.laws]
    n["converged_within"] = int(sum(conv))
    n["episodes_total"] = len(conv)
    claims.append(Claim(
        "Both schemes bring the hand to the target in both situations (Fig 12).",
        "both converge (figure)",
        f"{n['converged_within']} of {n['episodes_total']} episodes converged with final_error_mm "
        f"<= {fmt(FINAL_MM)}",
        verdict(all(conv), any(conv)),
        f"converged = the loop's criterion (lvs.servo.stop.SettledError: the smoothed image error "
        f"settled below the tolerance and its noise allowance) and the true "
        f"3-D error <= {fmt(FINAL_MM)} mm (the bound at 320x240)."))
    if kinematic:
        lv = [n["episodes"][r.name]["loop_vs_kinematic_mm"] for r in kinematic if r.law != "cvs"]
        cv = [n["episodes"][r.name]["loop_vs_kinematic_mm"] for r in kinematic if r.law == "cvs"]
        n["loop_vs_kinematic_lvs_max_mm"] = max(lv) if lv else None
        n["loop_vs_kinematic_cvs_max_mm"] = max(cv) if cv else None
        lv_ok = bool(lv) and max(lv) <= PATH_CHANGED_MM
        cv_diff = bool(cv) and max(cv) > PATH_CHANGED_MM
        claims.append(Claim(
            "The trajectories of L-VS do not differ between simulation and experiment, whereas "
            "those of C-VS do: L-VS is robust to calibration error (Sec 5.2). Our analogue: the "
            "kinematic model (simulation) against the PyBullet image loop (experiment).",
            "L-VS: same; C-VS: different",
            f"largest hand-path distance, PyBullet loop vs kinematic model: L-VS "
            f"{fmt(n['loop_vs_kinematic_lvs_max_mm'])} mm, C-VS {fmt(n['loop_vs_kinematic_cvs_max_mm'])} mm",
            verdict(lv_ok and cv_diff, lv_ok),
            f"held if L-VS's paths agree within {fmt(PATH_CHANGED_MM)} mm and C-VS's do not. Our "
            "C-VS is told the true parameters here, so it has no calibration error to expose "
            "(the calibration experiment below gives it one)"
            + ("; and C-VS's paths agree even more closely than L-VS's. Not investigated; a "
               "plausible cause: C-VS drives its error along a straight line, which lag (tracker "
               "smoothing, motor tracking) only slows, while L-VS's path curves and the same lag "
               "shifts it." if lv and cv and max(cv) < max(lv) else ".")))
    table = Table("Trajectory comparison in the PyBullet loop (gaze on, 320x240); kinematic model "
                  "beside it", ["scenario", "in region", "law", "stop", "final error [mm]",
                                "time [s]", "joint path dev [deg]", "kinematic model dev [deg]",
                                "hand path [mm]", "loop vs model [mm]"], rows)
    notes = ("PyBullet, image in the loop: `lvs servo` defaults (320x240, supersampled marker "
             f"windows, gain {fmt(LAMBDA)}/s, gaze on). joint_path_deviation_deg = largest distance of the "
             "(j0, j1, j2) path from the straight segment between its ends. `region` is (j1, j2) = "
             "(55, 95) -> (25, 65) deg, `region-back` the reverse; `paper-1` is the paper's first "
             "situation, `paper-2` the second. Distances between hand paths are symmetric "
             "Hausdorff distances.")
    return ExperimentResult("trajectory", "Trajectory comparison of Sec 5.2: L-VS against C-VS "
                            "(Fig 12)", claims, n, [table], figures, notes)


@styled
def plot_trajectories(traces, plan, g, out: Path) -> list[str]:
    """fig12_hand_paths.png (x-z) and fig12_joint_paths.png (j1-j2), one panel per scenario."""
    names = []
    fig, axes = panels(len(plan.scenarios))
    for ax, s in zip(axes, plan.scenarios, strict=True):
        draw_xz(ax, g)
        for law in plan.laws:
            tr = traces[Run(s, law)]
            h = tr.hand * 1e3
            ax.plot(h[:, 0], h[:, 2], **STYLE[law])
        mark_ends(ax, traces[Run(s, plan.laws[0])])
        ax.set_title(f"{s} (o start, + target)")
    figure_legend(fig, axes[0], ncol=5)
    names.append(save(fig, out, "fig12_hand_paths.png",
                       "Fig 12 analogue: hand paths in x-z, PyBullet loop (gaze on)"))

    fig, axes = panels(len(plan.scenarios))
    rj = np.degrees(region_outline())
    for ax, s in zip(axes, plan.scenarios, strict=True):
        ax.fill(rj[:, 1], rj[:, 2], color="0.92", zorder=0, label="fitting region")
        for law in plan.laws:
            tr = traces[Run(s, law)]
            j = np.degrees(tr.joints)
            ax.plot(j[:, 1], j[:, 2], **STYLE[law])
        j = np.degrees(traces[Run(s, plan.laws[0])].joints)
        ax.plot(j[[0, -1], 1], j[[0, -1], 2], "k:", lw=1, label="straight segment")
        mark_ends(ax, traces[Run(s, plan.laws[0])], xz=False)
        short = {"lvs-atan": "atan", "lvs-linear": "linear", "cvs": "C-VS"}
        dev = ", ".join(f"{short.get(law, law)} "
                        f"{fmt(traces[Run(s, law)].metrics['joint_path_deviation_deg'])}"
                        for law in plan.laws)
        ax.set(xlabel="j1 [deg]", ylabel="j2 [deg]")
        ax.set_title(f"{s} (o start)\ndeviation [deg]: {dev}", fontsize=7)
    figure_legend(fig, axes[0], ncol=5)
    names.append(save(fig, out, "fig12_joint_paths.png",
                       "Sec 5.2: joint paths (j1, j2) of L-VS and C-VS, PyBullet loop"))
    return names
