"""Sec 2.4's neck claim: zeta folded into theta (:func:`lvs.studies.neck.neck_study`), with
its verdict; the figure is drawn by :meth:`lvs.studies.neck.NeckStudy.plot`."""

from __future__ import annotations

from lvs.studies.experiments.report import Claim, ExperimentResult, fmt, verdict
from lvs.studies.neck import NeckStudy

__all__ = ["neck_result", "NECK_HELD_PCT", "NECK_PARTLY_PCT"]

#: Verdict thresholds on the largest change of an entry of R (relative to its row's largest)
#: against R at zeta = 0, for the per-angle fits and for one R over every angle: held when
#: both are within the tolerance the report allows a learned R, partly within twice it.
NECK_HELD_PCT, NECK_PARTLY_PCT = 5.0, 10.0


def neck_result(study: NeckStudy, figures: list[str] | None = None) -> ExperimentResult:
    """The claim "zeta can be combined into theta" (Sec 2.4) with its measured verdict."""
    d = study.to_dict()
    turns = [r for r in d["per_angle"] if r["zeta_deg"] != 0]
    worst = max(d["worst_R_change_pct"], d["pooled_R_change_pct"])
    per = "; ".join(f"zeta {fmt(r['zeta_deg'])} deg: R = {fmt(r['R'])}, entries up to "
                    f"{fmt(max(max(row) for row in r['R_change_pct']))} % off, vergence up to "
                    f"{fmt(r['gamma_change_max_deg'])} deg ({fmt(r['gamma_change_max_pct'])} %) off"
                    for r in turns)
    claim = Claim(
        "When the neck joint zeta is used, it can be combined into the viewing direction theta, "
        "because both indicate a direction of a polar coordinate (Sec 2.4).",
        "stated, not measured (\"we are currently investigating these subjects\")",
        f"R at zeta = 0: {fmt(d['R_zeta0'])}; with zeta folded into theta, {per}; one R fitted over "
        f"all angles: entries up to {fmt(d['pooled_R_change_pct'])} % off, rms "
        f"{fmt(d['pooled']['rms_deg'])} deg (at zeta = 0: {fmt(d['rms_zeta0_deg'])} deg)",
        verdict(worst <= NECK_HELD_PCT, worst <= NECK_PARTLY_PCT),
        f"held if every entry of R stays within {fmt(NECK_HELD_PCT)} % of its row's largest, per "
        f"angle and for one R over all angles (partly: {fmt(NECK_PARTLY_PCT)} %). The neck turns "
        "about the baseline's centre, not about the fixated point: the angle the baseline subtends "
        "at the hand (the vergence, ~2E cos(theta)/r) changes with the direction, and a turn about "
        "the vertical changes the tilt of a point below the head; R's large vergence column turns "
        "that into joint error. One constant R therefore serves one neck angle.")
    notes = ("Model-based: eq (1) on a joint grid over the paper's level-plane region; the camera "
             "angles fixating the hand with the head's base turned by zeta about the vertical "
             "through the baseline's centre; eq (5) fitted to (gamma, theta + zeta) at each angle.")
    return ExperimentResult("neck", "The neck joint folded into theta (Sec 2.4)", [claim],
                            d, figures=list(figures or study.figures), notes=notes)
