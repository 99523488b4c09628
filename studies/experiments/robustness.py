"""Where each law breaks (Sec 1, Sec 5.2, the abstract): the robustness curves of
:mod:`lvs.studies.robustness` in the report, and claims 6.2 and 6.3 judged from them.

A claim that C-VS needs calibration and L-VS does not holds where C-VS breaks at a smaller
error than L-VS on the parameters both depend on (:data:`lvs.studies.robustness.SHARED`: the
model's focal length, principal point, link lengths, baseline, head position and their
combination). The camera angle readings are C-VS's alone; L-VS reads none.
"""

from __future__ import annotations

import math

from lvs.studies.experiments.report import Claim, ExperimentResult, Table, fmt, verdict
from lvs.studies.robustness import ERRORS, FINAL_MM, PATH_CHANGED_MM, SHARED, RobustnessResult

__all__ = ["robustness_result", "robustness_claims", "first_to_break", "write_report"]

_SIDES = ("-", "+")


def _size(b) -> float | None:
    """A break point's distance from 0: a number, inf for "beyond", None if not tried."""
    if b is None:
        return None
    return math.inf if isinstance(b, str) else abs(float(b))


def _show(b, unit: str) -> str:
    if b is None:
        return "-"
    return (f"{b} {unit}" if isinstance(b, str) else f"{fmt(b)} {unit}").strip()


def first_to_break(res: RobustnessResult, what: str = "success", plant: str = "image") -> dict:
    """Per shared error and side: which law breaks at the smaller magnitude.

    Returns ``{error: {"-": w, "+": w}}`` with ``w`` one of ``"cvs"``, ``"lvs"``, ``"neither"``
    (both beyond the largest tried) or ``"same"`` (equal break points), or None where that side
    was not tried.
    """
    b = res.breaks(plant, what)
    out = {}
    for e in (e for e in SHARED if e in res.plan.errors):
        out[e] = {}
        for k, side in enumerate(_SIDES):
            c, l = _size(b[(e, "cvs")][k]), _size(b[(e, "lvs")][k])
            if c is None or l is None:
                out[e][side] = None
            elif math.isinf(c) and math.isinf(l):
                out[e][side] = "neither"
            else:
                out[e][side] = "cvs" if c < l else "lvs" if l < c else "same"
    return out


def _judge(first: dict) -> tuple[str, list[str], list[str], list[str]]:
    """Verdict from :func:`first_to_break`: held if C-VS breaks first on every side where a law
    breaks, partly if on some; and the errors (with sides) of each outcome."""
    cvs = [f"{e} {s}" for e, d in first.items() for s, w in d.items() if w == "cvs"]
    lvs = [f"{e} {s}" for e, d in first.items() for s, w in d.items() if w == "lvs"]
    neither = [f"{e} {s}" for e, d in first.items() for s, w in d.items() if w in ("neither", "same")]
    return verdict(bool(cvs) and not lvs, bool(cvs)), cvs, lvs, neither


def robustness_claims(res: RobustnessResult) -> tuple[Claim, Claim, dict]:
    """Claims 6.2 (trajectories) and 6.3 (convergence) judged from the curves; their numbers."""
    conv, path = first_to_break(res, "success"), first_to_break(res, "path")
    v3, c3, l3, n3 = _judge(conv)
    v2, c2, l2, n2 = _judge(path)
    b, bp = res.breaks("image", "success"), res.breaks("image", "path")
    shared = [e for e in SHARED if e in res.plan.errors]

    def listing(bb: dict) -> str:
        return "; ".join(f"{e}: C-VS {' / '.join(_show(x, ERRORS[e].unit) for x in bb[(e, 'cvs')])}, "
                         f"L-VS {' / '.join(_show(x, ERRORS[e].unit) for x in bb[(e, 'lvs')])}"
                         for e in shared)
    numbers = {"first_to_break_success": conv, "first_to_break_path": path,
               "breaks_success": {f"{e}/{law}": list(v) for (e, law), v in b.items()},
               "breaks_path": {f"{e}/{law}": list(v) for (e, law), v in bp.items()},
               "shared_errors": shared, "episodes_per_point": res.plan.episodes}
    word = {"cvs": "C-VS first", "lvs": "L-VS first"}
    c62 = Claim(
        "C-VS's trajectories change with calibration error, L-VS's do not (Sec 5.2).",
        "C-VS trajectories differ between simulation and experiment; L-VS's do not",
        f"median hand-path distance from the same pair's calibrated path crosses "
        f"{fmt(PATH_CHANGED_MM)} mm (negative / positive error side, {res.plan.episodes} pairs a "
        f"point): {listing(bp)}",
        v2,
        f"held if, on the parameters both laws depend on ({', '.join(shared)}), C-VS's path "
        f"moves beyond {fmt(PATH_CHANGED_MM)} mm at a smaller error than L-VS's wherever either "
        f"does; partly if on some. {word['cvs']}: {', '.join(c2) or 'none'}; {word['lvs']}: "
        f"{', '.join(l2) or 'none'}; neither within the range tried: {', '.join(n2) or 'none'} "
        "(section Robustness).")
    c63 = Claim(
        "Conventional (image-Jacobian) servoing needs an accurate estimate of the parameters for "
        "stable convergence (Sec 1); L-VS needs no calibration (abstract).",
        "convergence sensitive to parameter changes",
        f"success (converged within {fmt(FINAL_MM)} mm) falls below 50 % at (negative / positive "
        f"side): {listing(b)}",
        v3,
        f"held if, on the parameters both laws depend on, C-VS breaks at a smaller error than "
        f"L-VS wherever either breaks; partly if on some. {word['cvs']}: {', '.join(c3) or 'none'}; "
        f"{word['lvs']}: {', '.join(l3) or 'none'}; neither breaks within the range tried: "
        f"{', '.join(n3) or 'none'}. The angle readings, which only C-VS reads, are not compared "
        "(section Robustness).")
    return c62, c63, numbers


def _angle_claim(res: RobustnessResult) -> Claim | None:
    """L-VS reads no camera angle: its angle-offset curve is its calibrated one, exactly."""
    if "angle" not in res.plan.errors:
        return None
    pts = res.curve("image", "angle", "lvs")
    ref = next(p for p in pts if p.magnitude == 0)
    same = all(p.successes == ref.successes and (p.path_distance_mm_median or 0.0) == 0.0 for p in pts)
    c = res.breaks("image", "success")[("angle", "cvs")]
    return Claim(
        "L-VS uses neither camera angles nor joint angles (abstract): an offset of the angle "
        "readings cannot move it, while C-VS reads them.",
        "robust to calibration error, especially to camera turning",
        f"L-VS: {ref.successes} of {ref.episodes} at every offset "
        f"({', '.join(fmt(p.magnitude) for p in pts)} deg), median path distance from the "
        f"calibrated path {'0 mm at all of them' if same else 'not 0'}; C-VS's success falls "
        f"below 50 % at {' / '.join(_show(x, 'deg') for x in c)}",
        verdict(same, False),
        "held if L-VS's success and path are those of the calibrated run at every offset (the "
        "law never reads the readings; this is the test that it does not).")


def robustness_result(res: RobustnessResult, figures: list[str]) -> ExperimentResult:
    """The section of the report: the figure, the break-point table, the points; its claim is
    the angle readings' (the plan must hold the ``angle`` error)."""
    bs, bp = res.breaks("image", "success"), res.breaks("image", "path")
    kin = any(p.plant == "kinematic" for p in res.points)
    bk = res.breaks("kinematic", "success") if kin else {}
    header = ["error", "unit", "L-VS success", "C-VS success", "L-VS path", "C-VS path"]
    if kin:
        header += ["L-VS kinematic", "C-VS kinematic"]
    rows = []
    for e in res.plan.errors:
        u = ERRORS[e].unit
        row = [e + ("" if ERRORS[e].shared else " (C-VS reads)"), u]
        row += [" / ".join(_show(x, "") for x in d[(e, law)]) for d in (bs, bp) for law in ("lvs", "cvs")]
        if kin:
            row += [" / ".join(_show(x, "") for x in bk[(e, law)]) for law in ("lvs", "cvs")]
        rows.append(row)
    table = Table(f"Break points (negative / positive side of the error): where success falls "
                  f"below 50 % (success) and where the median hand-path distance from the calibrated "
                  f"path exceeds {fmt(PATH_CHANGED_MM)} mm (path), linearly interpolated between the "
                  f"magnitudes tried, or beyond the largest; image-in-the-loop plant unless named",
                  header, rows)
    pts = Table("Every point (image loop | kinematic plant): successes of episodes, median final "
                "error [mm], median path distance [mm]",
                ["error", "magnitude", "law", "image", "kinematic"],
                [[p.error, p.magnitude, p.law, _cell(p), _cell(_twin(res, p))]
                 for p in res.points if p.plant == "image"])
    claims = [c for c in (_angle_claim(res),) if c is not None]
    numbers = {"wall_time_s": res.wall_time_s, "timings_s": res.timings_s,
               "points": len(res.points), "episodes_per_point": res.plan.episodes}
    notes = ("The controller is designed for a model (`EpisodeSpec.model`, `model_camera`) and "
             "runs on the paper's plant; the model differs by one error (or the stated "
             "combination `all`: focal length, both links and baseline by p %, head by 2p mm on "
             "each axis). C-VS's Jacobians come from the model, L-VS's R is the model's map, both "
             "laws and the gaze normalise pixels with the model's intrinsics. The angle errors are "
             "C-VS's readings (`--miscalibrate camera_angle_deg`, `camera_angles=frozen` with the "
             "cameras turning in phase at 1 Hz); L-VS runs them too. Every point is "
             f"{res.plan.episodes} start/target pairs from the paper's region (the same pairs at "
             "every point, seeded), through `lvs.studies.sweep` on the runner's pool; the "
             "kinematic plant runs the same specs without images. A point again by hand: "
             "`lvs servo --law lvs|cvs --start-joints ... --target-joints ... --seed S "
             "--model-set KEY=VALUE` with the pair and seed of the point's episodes.csv and the "
             "model_set of its sweep.json.")
    return ExperimentResult("robustness", "Robustness: where each law breaks (Sec 1, Sec 5.2)",
                            claims, numbers, [table, pts], figures, notes)


def _twin(res: RobustnessResult, p):
    return next((q for q in res.points if q.plant == "kinematic" and (q.error, q.magnitude, q.law)
                 == (p.error, p.magnitude, p.law)), None)


def _cell(p) -> str:
    if p is None:
        return "-"
    return (f"{p.successes}/{p.episodes}, {fmt(p.final_error_mm_median)}, "
            f"{fmt(p.path_distance_mm_median)}")


def write_report(res: RobustnessResult, out) -> str:
    """``report.md`` of ``lvs experiment robustness``: claims 6.2 and 6.3 judged from the curves,
    then the section (figure, break points, every point); returns the path."""
    from pathlib import Path

    from lvs.studies.robustness_plots import FIGURE

    c62, c63, _ = robustness_claims(res)
    sec = robustness_result(res, [FIGURE])
    lines = ["# Robustness of L-VS and C-VS to calibration error", "",
             f"`lvs experiment robustness` ({res.plan.name} plan), {res.plan.episodes} episodes a "
             f"point, {len(res.points)} points; this invocation took {fmt(res.wall_time_s)} s "
             f"and read {res.read_back} of its {res.sweeps} sweeps back from the folder (an earlier "
             "run's), running the others.", ""]
    for name, c in (("6.2", c62), ("6.3", c63)):
        lines += [f"**Claim {name}.** {c.claim}", "", f"- Paper: {c.paper}", f"- Ours: {c.ours}",
                  f"- **Verdict: {c.verdict}** - {c.reason}", ""]
    lines.append(sec.to_markdown(1))
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines))
    return str(path)
