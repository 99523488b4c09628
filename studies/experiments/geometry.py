"""Sec 2.4 of the paper: eq (5) fitted over the fitting region against eq (6) (Figs 2, 4, 6 are
drawn by :meth:`lvs.calibration.design.GeometryStudy.plot`)."""

from __future__ import annotations

import numpy as np

from lvs.calibration.design import GeometryStudy
from lvs.studies.experiments.report import PAPER, Claim, ExperimentResult, fmt, verdict

#: Thresholds of the verdicts (stated in the report beside each claim).
EQ6_HELD_PCT, EQ6_PARTLY_PCT = 2.0, 10.0      # largest relative deviation of R from eq (6)


def geometry_result(study: GeometryStudy, figures: list[str]) -> ExperimentResult:
    """Sec 2.4: eq (5) over the fitting region against the paper's eq (6)."""
    f10, fd = study.fit_paper_grid, study.fit
    R_p = np.array(PAPER["R"])
    dev10 = float(np.max(np.abs(f10.R - R_p) / np.abs(R_p)) * 100)
    devd = float(np.max(np.abs(fd.R - R_p) / np.abs(R_p)) * 100)
    n = {"R_10deg": np.round(f10.R, 3).tolist(), "C_10deg": np.round(f10.C, 3).tolist(),
         "R_dense": np.round(fd.R, 3).tolist(), "C_dense": np.round(fd.C, 3).tolist(),
         "dense_step_deg": study.step_deg, "max_dev_R_10deg_pct": dev10,
         "max_dev_R_dense_pct": devd, "rms_dense_deg": np.degrees(fd.rms).round(3).tolist(),
         "samples_dense": fd.samples}
    claims = [Claim(
        "The least-squares fit of j = R V + C (eq 5) over j0 = 0, 20 <= j1 <= 60, 60 <= j2 <= 100 "
        "deg in the level plane gives eq (6) (Sec 2.4).",
        f"R = {PAPER['R']}, C = {PAPER['C']}",
        f"10-degree grid: R = {fmt(n['R_10deg'])}, C = {fmt(n['C_10deg'])} (largest relative "
        f"deviation of R {fmt(dev10)} %); {fmt(study.step_deg)}-degree grid ({fd.samples} samples): "
        f"R = {fmt(n['R_dense'])}, C = {fmt(n['C_dense'])} ({fmt(devd)} %), rms residual "
        f"(j1, j2) = {fmt(n['rms_dense_deg'])} deg",
        verdict(dev10 <= EQ6_HELD_PCT, dev10 <= EQ6_PARTLY_PCT),
        f"held if R deviates by at most {fmt(EQ6_HELD_PCT)} % (partly: {fmt(EQ6_PARTLY_PCT)} %). "
        "The paper's digits come out on a 10-degree joint grid; a dense grid weighs the region "
        f"evenly and moves R by up to {fmt(devd)} %, so the paper most likely sampled every 10 "
        "degrees. Our geometry is the paper's Sec 2.1 numbers.")]
    notes = ("Model-based: eq (1) and eq (2) on joint grids over the fitting region, no images. "
             "Fig 2: lines of constant j1 and j2 in x-z, true (solid) and through eq (5) "
             "(dotted); Fig 4: binocular visual space (solid) and the linear retina space of eq (4) "
             "around (9, 0, 0) deg (dotted); Fig 6: the joint grid in (gamma, theta).")
    return ExperimentResult("geometry", "Geometry of Sec 2: eq (6), Figs 2, 4 and 6", claims, n,
                            figures=figures, notes=notes)
