"""Sec 2.5 of the paper: the design criterion SSD against W (Fig 7) and against K, G (Fig 8)."""

from __future__ import annotations

import numpy as np

from lvs.calibration.design import GeometryStudy
from lvs.studies.experiments.report import PAPER, Claim, ExperimentResult, fmt, verdict

#: Thresholds of the verdicts (stated in the report beside each claim).
W_HELD_MM, W_PARTLY_MM = 10.0, 30.0           # |W_opt - (-160)|
KG_HELD_MM = 20.0                             # 1-D optima of K and G within this of (-200, 0)
SSD_FLAT = 1.25                               # SSD at the paper's point / grid minimum


def design_result(study: GeometryStudy, figures: list[str], study_step_deg: float) -> ExperimentResult:
    """Sec 2.5: the design criterion SSD against W (Fig 7), K and G (Fig 8)."""
    K, G = study.KG_mm[..., 0], study.KG_mm[..., 1]
    i_paper = np.unravel_index(np.argmin(np.abs(K - PAPER["KG_opt_mm"][0])
                                         + np.abs(G - PAPER["KG_opt_mm"][1])), K.shape)
    i_human = np.unravel_index(np.argmin(np.abs(K - PAPER["human_WKG_mm"][1])
                                         + np.abs(G - PAPER["human_WKG_mm"][2])), K.shape)
    ssd_min = float(np.min(study.ssd_KG))
    n = {"W_opt_mm": study.W_opt_mm,
         "K_opt_at_G0_mm": float(study.K_mm[np.argmin(study.ssd_K)]),
         "G_opt_at_Km200_mm": float(study.G_mm[np.argmin(study.ssd_G)]),
         "KG_grid_opt_mm": study.KG_opt_mm,
         "KG_grid_K_range_mm": [float(K.min()), float(K.max())],
         "KG_grid_G_range_mm": [float(G.min()), float(G.max())],
         "ssd_KG_min_rad2": ssd_min,
         "ssd_at_paper_KG_rad2": float(study.ssd_KG[i_paper]),
         "ssd_paper_over_min": float(study.ssd_KG[i_paper] / ssd_min),
         "ssd_human_over_min": float(study.ssd_KG[i_human] / ssd_min),
         "ssd_W_at_paper_over_min": float(study.ssd_W[np.argmin(np.abs(study.W_mm - PAPER["W_opt_mm"]))]
                                          / np.min(study.ssd_W)),
         "study_step_deg": float(study_step_deg),
         "W_grid_step_mm": float(study.W_mm[1] - study.W_mm[0])}
    dW = abs(n["W_opt_mm"] - PAPER["W_opt_mm"])
    kg_ok = (abs(n["K_opt_at_G0_mm"] - PAPER["KG_opt_mm"][0]) <= KG_HELD_MM
             and abs(n["G_opt_at_Km200_mm"] - PAPER["KG_opt_mm"][1]) <= KG_HELD_MM)
    at_edge = (n["KG_grid_opt_mm"][0] in n["KG_grid_K_range_mm"]
               or n["KG_grid_opt_mm"][1] in n["KG_grid_G_range_mm"])
    claims = [
        Claim("SSD against W at K = -200, G = 0 has its minimum at W = -160 mm (Fig 7).",
              "W_opt = -160 mm",
              f"W_opt = {fmt(n['W_opt_mm'])} mm on a {fmt(n['W_grid_step_mm'])} mm grid (SSD at "
              f"{fmt(PAPER['W_opt_mm'])} mm is "
              f"{fmt(n['ssd_W_at_paper_over_min'])} x the minimum)",
              verdict(dW <= W_HELD_MM, dW <= W_PARTLY_MM),
              f"held if within {fmt(W_HELD_MM)} mm (partly: {fmt(W_PARTLY_MM)} mm); the SSD curve "
              "is shallow around its minimum."),
        Claim("At W = -160 mm the optimal (K, G) is nearly (-200, 0) mm; (W, K, G) = "
              "(-200, -200, 0) is almost optimal and close to a human's (-200, -200, 50) (Fig 8).",
              "(K, G)_opt ~ (-200, 0) mm",
              f"along K (G = 0): K_opt = {fmt(n['K_opt_at_G0_mm'])} mm; along G (K = -200): "
              f"G_opt = {fmt(n['G_opt_at_Km200_mm'])} mm; (K, G) grid minimum "
              f"{fmt(n['KG_grid_opt_mm'])} mm on K {fmt(n['KG_grid_K_range_mm'])}, G "
              f"{fmt(n['KG_grid_G_range_mm'])} mm; SSD at (-200, 0) is "
              f"{fmt(n['ssd_paper_over_min'])} x the grid minimum, at the human (-200, 50) "
              f"{fmt(n['ssd_human_over_min'])} x",
              verdict(kg_ok, n["ssd_paper_over_min"] <= SSD_FLAT),
              f"held if both 1-D optima lie within {fmt(KG_HELD_MM)} mm of (-200, 0); partly if SSD "
              f"there is within {fmt(SSD_FLAT)} x the minimum. "
              + ("The grid minimum lies on the grid's edge: SSD keeps falling as the head moves "
                 "further from the shoulder in K, so our criterion has no interior optimum in K. "
                 if at_edge else "")
              + "Likely reason: the paper's SSD may weigh the data differently (its units, grid "
                "or region in y); in our eq (1)-(2) model the optimum in K and G is shallow and "
                "lies elsewhere.")]
    notes = (f"Model-based: the SSD of the eq (5) fit [rad^2] with the head moved, each on a "
             f"{fmt(n['study_step_deg'])}-degree joint grid over the fitting region; W, K, G in "
             "Sigma_0 (y down, so K = -200 mm is 200 mm above the shoulder).")
    return ExperimentResult("design", "Design study of Sec 2.5: Figs 7 and 8", claims, n,
                            figures=figures, notes=notes)
