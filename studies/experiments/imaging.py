"""What a camera like a real one does to L-VS: each effect of :mod:`lvs.model.imaging` alone and
all together, on paper-1, paper-2, region and region-back (the PyBullet loop, L-VS arctangent).

A section of ``lvs experiment paper``'s report (:func:`imaging_study`, :func:`imaging_result`),
and ``docs/imaging.md`` by one command (:func:`write_page`, with the model's own checks,
:func:`checks`)::

    lvs experiment imaging --out docs [--workers 2]

For each run: convergence, the final 3-D error [mm], the final image error [px] as measured and
from ground truth, and the tracker's centre error against the ground-truth projection of each
marker centre in each eye (the distance of the raw tracked centre from the true, distorted
projection, median and 95th percentile over the run's tracked frames) [px].
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.imaging import IDEAL, REALISTIC, Imaging
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS
from lvs.studies.experiments.report import Claim, ExperimentResult, Table, fmt, verdict
from lvs.studies.runner import run_each

__all__ = ["EFFECTS", "ImagingRun", "imaging_runs", "imaging_plan_runs", "run_imaging", "imaging_study",
           "imaging_result", "imaging_markdown", "write_page", "checks"]

SCENARIO_NAMES = ("paper-1", "paper-2", "region", "region-back")

#: Each effect alone at the realistic preset's value (vignetting at a stronger one too), and all
#: together (the realistic preset, then over the procedural backdrop too). ``known``: the
#: believed camera knows the lens's kud.
EFFECTS: dict[str, tuple[Imaging | None, str | None, bool]] = {
    "ideal": (None, None, False),
    "sensor noise": (dataclasses.replace(IDEAL, noise=True), None, False),
    "exposure blur": (dataclasses.replace(IDEAL, blur_samples=REALISTIC.blur_samples,
                                          exposure_ms=REALISTIC.exposure_ms), None, False),
    "distortion, kud unknown": (dataclasses.replace(IDEAL, kud=REALISTIC.kud), None, False),
    "distortion, kud known": (dataclasses.replace(IDEAL, kud=REALISTIC.kud), None, True),
    "vignetting": (dataclasses.replace(IDEAL, vignetting=REALISTIC.vignetting), None, False),
    "vignetting, strong (0.6)": (dataclasses.replace(IDEAL, vignetting=0.6), None, False),
    "backdrop": (None, "texture", False),
    "realistic (all of the above, kud unknown)": (REALISTIC, None, False),
    "realistic + backdrop": (REALISTIC, "texture", False),
}


@dataclass(frozen=True)
class ImagingRun:
    """One episode of the study: a scenario under one effect."""

    scenario: str
    effect: str
    max_time_s: float = 20.0

    def spec(self, geometry: Geometry) -> EpisodeSpec:
        imaging, background, known = EFFECTS[self.effect]
        cam = None
        if known:
            cam = imaging.knowing_camera(CameraParameters.from_sensor(geometry.focal, geometry.sensor,
                                                                      geometry.resolution))
        return EpisodeSpec(geometry=geometry, scenario=SCENARIOS[self.scenario](geometry), imaging=imaging,
                           background=background, camera=cam, loop=LoopConfig(max_time_s=self.max_time_s))


def imaging_runs(scenarios=SCENARIO_NAMES, effects=tuple(EFFECTS)) -> list[ImagingRun]:
    """Every effect on every scenario."""
    return [ImagingRun(s, e) for s in scenarios for e in effects]


#: The study's scenarios in ``lvs experiment paper``'s plans (other plans: none).
SCENARIOS_BY_PLAN = {"full": SCENARIO_NAMES, "quick": ("paper-1",)}


def imaging_plan_runs(plan) -> list[ImagingRun]:
    """The study's runs in a :class:`lvs.studies.experiments.plan.PaperPlan` (by its name)."""
    return imaging_runs(SCENARIOS_BY_PLAN.get(plan.name, ()))


def _centre_errors(log) -> np.ndarray:
    """Per tracked frame, marker and eye, the raw centre's distance from the true projection [px]."""
    out = []
    for raw, truth in ((log.hand_raw, log.truth_hand_px), (log.target_raw, log.truth_target_px)):
        d = np.asarray(raw) - np.asarray(truth)  # (N, 4): (u^L, u^R, v^L, v^R)
        out += [np.hypot(d[:, 0], d[:, 2]), np.hypot(d[:, 1], d[:, 3])]
    e = np.concatenate(out)
    return e[np.isfinite(e)]


def run_imaging(run: ImagingRun, geometry: Geometry) -> dict:
    """Worker: one episode; its metrics and the tracker's centre errors (median, p95) [px]."""
    ep = run_episode(run.spec(geometry))
    e = _centre_errors(ep.log)
    m = ep.metrics
    return {"converged": m["converged"], "stop_reason": m["stop_reason"],
            "final_error_mm": m["final_error_mm"], "final_image_error_px": m["final_image_error_px"],
            "final_image_error_true_px": m["final_image_error_true_px"],
            "time_to_converge_s": m["time_to_converge_s"], "steps": m["steps"],
            "centre_error_median_px": float(np.median(e)) if len(e) else None,
            "centre_error_p95_px": float(np.percentile(e, 95)) if len(e) else None,
            "camera_knows_kud": m["spec"].get("imaging", {}).get("camera_knows_kud", False)}


def imaging_study(geometry: Geometry, executor=None, runs: list[ImagingRun] | None = None):
    """Submit every run (on ``executor``, or here): an iterator of ``(run, outcome)``."""
    return run_each(run_imaging, imaging_runs() if runs is None else runs, geometry, executor=executor)


def _table(outcomes: dict) -> Table:
    rows = [[r.scenario, r.effect, o["stop_reason"], o["final_error_mm"], o["final_image_error_px"],
             o["final_image_error_true_px"], o["centre_error_median_px"], o["centre_error_p95_px"]]
            for r, o in sorted(outcomes.items(), key=lambda ro: (SCENARIO_NAMES.index(ro[0].scenario)
                                                                  if ro[0].scenario in SCENARIO_NAMES else 99,
                                                                  list(EFFECTS).index(ro[0].effect)))]
    return Table("L-VS (arctangent form, model map, gaze on) under each imaging effect alone and all "
                 "together", ["scenario", "effect", "stop", "final error [mm]", "final image error [px]",
                              "true image error [px]", "centre error, median [px]",
                              "centre error, p95 [px]"], rows)


def imaging_result(outcomes: dict) -> ExperimentResult:
    """The report's section: one claim (L-VS converges under a realistic camera) and the table."""
    def group(prefix):
        return [o for r, o in outcomes.items() if r.effect.startswith(prefix)]

    real, back = group("realistic ("), group("realistic +")
    ok, ok_back = [o["converged"] for o in real], [o["converged"] for o in back]
    worst = max((o["final_error_mm"] for o in real if o["final_error_mm"] is not None), default=None)
    worst_back = max((o["final_error_mm"] for o in back if o["final_error_mm"] is not None), default=None)
    numbers = {"runs": {f"{r.scenario} {r.effect}": o for r, o in outcomes.items()},
               "realistic_converged": int(sum(ok)), "realistic_runs": len(ok),
               "realistic_worst_final_error_mm": worst,
               "realistic_backdrop_converged": int(sum(ok_back)), "realistic_backdrop_runs": len(ok_back),
               "realistic_backdrop_worst_final_error_mm": worst_back,
               "lost_at_the_first_period": sorted(
                   f"{r.scenario} {r.effect}" for r, o in outcomes.items()
                   if o["stop_reason"] == "feature_lost" and o.get("steps") == 1)}
    claim = Claim(
        "The paper's experiments ran on real cameras (Sec 5). Ours: the simulated cameras made like "
        "a typical 1/3-inch CMOS at 30 fps (`--imaging realistic`: shot and read noise, 10-bit "
        "quantisation, 10 ms exposure blur, barrel distortion kud = -0.05 the vision does not know, "
        f"vignetting {fmt(REALISTIC.vignetting)}).",
        "L-VS converges on real cameras",
        f"{sum(ok)} of {len(ok)} runs converged, worst final error {fmt(worst)} mm; over the "
        f"procedural backdrop too, {sum(ok_back)} of {len(ok_back)}, worst {fmt(worst_back)} mm",
        verdict(bool(ok) and all(ok), any(ok)),
        "held if every realistic run converges by the loop's criterion. An unknown kud bends the "
        "path but not the end: hand and target on the same pixel in both eyes are on the same "
        "rays whatever the lens does to the pixels. The backdrop biases the colour tracker's "
        "centres (the table's centre error), which the end error in mm shows"
        + (f"; {len(numbers['lost_at_the_first_period'])} run(s) stopped in the first period, "
           "where the tracker searches the whole image for hand and ring ("
           + ", ".join(numbers["lost_at_the_first_period"]) + ")" if numbers["lost_at_the_first_period"]
           else "") + ".")
    notes = ("Each effect alone at the realistic preset's value (`--imaging realistic` sets them "
             "all; `--set KEY=VALUE` one at a time), then all together over the procedural backdrop "
             "(`--background texture`). Centre error: the distance of the tracker's raw centre from "
             "the marker centre's true (distorted) projection, both markers, both eyes, every "
             "tracked frame. Regenerate: `lvs experiment imaging --out docs`.")
    return ExperimentResult("imaging", "A camera like a real one: noise, blur, distortion, clutter",
                            [claim], numbers, [_table(outcomes)], [], notes)


def imaging_markdown(result: ExperimentResult, model_checks: dict | None = None) -> str:
    """``docs/imaging.md``: the model's checks (:func:`checks`) and the report's section."""
    out = ["# Imaging effects on L-VS", "",
           "Written by `lvs experiment imaging --out docs` (the section below is also in `lvs "
           "experiment paper`'s report). Parameters and their reasons: `docs/decisions.md`, Issue 29.", ""]
    if model_checks:
        out += [Table("The model against its truths (tests/test_imaging.py asserts these)",
                      ["quantity", "value"], [[k, v] for k, v in model_checks.items()]).to_markdown(), ""]
    return "\n".join(out) + "\n" + result.to_markdown(1).replace("## 1. ", "## ", 1) + "\n"


def write_page(out_dir: str | Path, executor=None, scenarios=SCENARIO_NAMES) -> Path:
    """Run the study (on ``executor``) and write ``out_dir/imaging.md``."""
    outcomes = dict(imaging_study(Geometry(), executor, imaging_runs(tuple(scenarios))))
    path = Path(out_dir) / "imaging.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(imaging_markdown(imaging_result(outcomes), checks()))
    tmp.replace(path)
    return path


def checks(seed: int = 7) -> dict:
    """The model's figures against their truths (what ``tests/test_imaging.py`` asserts), for
    the docs: photon transfer of :data:`REALISTIC` (12 white levels up to 70 % of the well, two
    256 x 256 frames each: slope, intercept less 1/12, the level far past saturation), a streak
    (12 px per period, exposure_ms = 20, 16 samples: length from the variance, centroid) and a straight edge
    under kud = -0.05 (largest distance from ViSP's curve, and from a line once undistorted)."""
    from lvs.vision import synthetic as syn

    rng, im = np.random.default_rng(seed), REALISTIC
    flat = np.full((256, 256), 255.0)
    sat = im.full_well_e / im.mean_electrons(255.0)

    def pair(light):
        p = dataclasses.replace(im, light=light)
        return p.expose(flat, rng), p.expose(flat, rng)

    dark = np.mean(pair(0.0))
    levels = np.linspace(0.02, 0.7, 12) * sat
    mv = [(np.mean(ab) - dark, np.var(ab[0] - ab[1]) / 2) for ab in map(pair, levels)]
    slope, icpt = np.polyfit(*np.array(mv).T, 1)
    K, sd = im.gain_dn_per_e, im.read_noise_e
    out = {"photon transfer: slope / K - 1 [%]": 100 * (slope / K - 1),
           "photon transfer: (intercept - 1/12) / (sigma_d K)^2 - 1 [%]":
               100 * ((icpt - 1 / 12) / (sd * K) ** 2 - 1),
           "mean at 3x saturation [DN]": float(np.mean(pair(3 * sat)[0])),
           "min(K (full well + dark), top code) [DN]": min(K * (im.full_well_e + im.dark_e), im.top_code)}
    c0, period, T, v = np.array([100.3, 120.6]), 1 / 30, 0.020, 12.0

    def at(s):
        return syn.disc((320, 240), c0 + [v * s / period, 0], 5.0)

    def mom(cov):
        uu = np.arange(cov.shape[1])[None, :]
        vv = np.arange(cov.shape[0])[:, None]
        m = cov.sum()
        cu = (cov * uu).sum() / m
        return cu, (cov * vv).sum() / m, (cov * (uu - cu) ** 2).sum() / m

    blurred = syn.exposure(at, dataclasses.replace(IDEAL, exposure_ms=T * 1e3, blur_samples=16))
    cu, cv, var = mom(blurred)
    out.update({"streak length [px]": float(np.sqrt(12 * (var - mom(at(0.0))[2]))),
                "v T / period [px]": v * T / period,
                "streak centroid - mid-exposure position [px]": float(np.hypot(cu - c0[0], cv - c0[1]))})
    cam = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))
    kud, x0 = REALISTIC.kud, 0.45
    row = np.clip(np.arange(cam.width) + 0.5 - (cam.u0 + cam.px * x0), 0, 1) * 255
    ideal = np.repeat(np.repeat(row[None, :, None], cam.height, 0), 3, 2)
    img = syn.camera_image(ideal, dataclasses.replace(IDEAL, kud=kud), rng, cam)
    got = cam.width - 0.5 - img[..., 0].sum(axis=1) / 255
    y = np.linspace(-0.8, 0.8, 4001)
    sc = 1 + kud * (x0 ** 2 + y ** 2)
    expected = np.interp(np.arange(cam.height), cam.v0 + cam.py * y * sc, cam.u0 + cam.px * x0 * sc)
    xy = REALISTIC.knowing_camera(cam).pixel_to_meter(np.stack([got, np.arange(cam.height)], axis=1))
    line = np.polyval(np.polyfit(xy[:, 1], xy[:, 0], 1), xy[:, 1])
    out.update({"edge under kud: sag of ViSP's curve [px]": float(np.ptp(expected)),
                "edge under kud: largest distance from ViSP's curve [px]":
                    float(np.abs(got - expected).max()),
                "undistorted (fitted kdu): largest distance from a line [px]":
                    float(np.abs(xy[:, 0] - line).max() * cam.px)})
    return {k: round(float(x), 4) for k, x in out.items()}
