"""Sec 4 of the paper: the domain of attraction of eq (13) around the centre of the fitting
region (Figs 9, 10, drawn by :meth:`lvs.studies.stability.AttractionAnalysis.plot`)."""

from __future__ import annotations

from lvs.studies.experiments.report import Claim, ExperimentResult, fmt, pct, verdict
from lvs.studies.stability import AttractionAnalysis


def attraction_result(a: AttractionAnalysis, figures: list[str]) -> ExperimentResult:
    """Sec 4: the domain of attraction around the centre of the fitting region."""
    d = a.to_dict()
    img = d["simulated_basin_image_loop"]
    n = {k: d[k] for k in ("U0", "U0_movable", "region_fraction", "region_fraction_movable",
                           "dUdt_nonpositive_in_region", "max_dUdt_in_region",
                           "simulated_basin_fraction", "simulated_basin_fraction_in_region",
                           "basin_starts", "target_joints_deg", "movable", "grid_deg")}
    n["image_loop_fraction"] = img["fraction"] if img else None
    n["image_loop_fraction_in_region"] = img["fraction_in_region"] if img else None
    n["image_loop_starts"] = img["starts"] if img else None
    full = n["region_fraction_movable"] >= 0.999
    sim_all = n["simulated_basin_fraction_in_region"] >= 0.999
    claims = [
        Claim("The domain of attraction found with the manipulator's movable area and the flow on "
              "its boundary (the dark shade of Figs 9, 10) is large enough to include the region "
              "where the linearisation is carried out (Sec 4).",
              "the dark-shaded domain contains the fitting region",
              f"U0 = {fmt(n['U0_movable'])} rad^2 within the movable area "
              f"({', '.join(n['movable']) or 'joint limits'}), covering "
              f"{pct(n['region_fraction_movable'])} of the region; strictly (no movable area) "
              f"U0 = {fmt(n['U0'])} rad^2, {pct(n['region_fraction'])}",
              verdict(full, sim_all or n["dUdt_nonpositive_in_region"]),
              "held if the certified level set covers the whole region; partly if it does not but "
              "dU/dt <= 0 in the whole region or every simulated start in it converges. A level "
              "set of U = |e_V|^2/2 is a disc in (gamma, theta); the region is long and thin "
              "there, so the largest disc that avoids dU/dt > 0 and the flow leaving the movable "
              "area cannot hold all of it."),
        Claim("The light-shaded set (dU/dt <= 0) is presumably in the domain of attraction too: "
              "trajectories from anywhere in the region converge to the target (Sec 4).",
              "dU/dt <= 0 on the light-shaded region; convergence from the region",
              f"dU/dt <= 0 at every grid point of the region: {fmt(n['dUdt_nonpositive_in_region'])} "
              f"(largest {fmt(n['max_dUdt_in_region'])}); kinematic closed loop of eq (7): "
              f"{pct(n['simulated_basin_fraction'])} of {n['basin_starts']} starts over the joint "
              f"limits converge, {pct(n['simulated_basin_fraction_in_region'])} of those in the "
              "region" + (f"; image-feature kinematic loop (gaze on): {pct(n['image_loop_fraction'])} "
                          f"of {fmt(n['image_loop_starts'])} starts, "
                          f"{pct(n['image_loop_fraction_in_region'])} in the region"
                          if n["image_loop_starts"] else ""),
              verdict(n["dUdt_nonpositive_in_region"] and sim_all, sim_all),
              "held if dU/dt <= 0 throughout the region and every simulated start there converges.")]
    notes = (f"Planar eq (10)-(13) with the servo's model-based R (1-degree grid), target at the "
             f"centre of the fitting region j = {fmt(n['target_joints_deg'])} deg (the paper does "
             f"not give its target), grid {fmt(n['grid_deg'])} deg. Light grey: U < U0 strictly; "
             "dark grey: within the movable area; red: dU/dt > 0.")
    return ExperimentResult("attraction", "Domain of attraction of Sec 4: Figs 9 and 10", claims, n,
                            figures=figures, notes=notes)
