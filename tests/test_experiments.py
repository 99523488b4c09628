"""`lvs experiment paper` on a tiny plan: one section per experiment with a verdict, and the
numbers in report.md against truths made without the code that produced them (the paper's
printed eq (6), the definitions of Sec 2.5 and of the metrics written out here)."""

import importlib
import json
import re

import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.servo.metrics import distance_to_path_mm, hand_path_distance_mm
from lvs.servo.scenarios import PLANTS, SCENARIOS
from lvs.studies.experiments import (
    PAPER,
    VERDICTS,
    PaperPlan,
    Run,
    fmt,
    run_paper,
)

G = Geometry()
TINY = PaperPlan(name="tiny", fit_step_deg=5.0, study_step_deg=10.0, attraction_step_deg=2.0,
                 basin_step_deg=20.0, image_basin_step_deg=None, scenarios=("region",),
                 laws=("lvs-atan", "cvs"), knob_scenarios=("region",), cvs_knobs=("baseline_pct=10",),
                 plants=(",".join(PLANTS["links"]),), turn_scenarios=("region",), turn_forms=("lvs-atan",),
                 turn_phases=("in-phase",), turn_cvs=(), max_time_s=2.0, turn_max_time_s=2.0)
KEYS = ("geometry", "neck", "design", "attraction", "trajectory", "calibration", "camera_turn")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    rep = run_paper(out, TINY, workers=2, progress_stream=None)
    return rep, out, (out / "report.md").read_text()


def _sections(text: str) -> dict[str, str]:
    parts = re.split(r"^## (?=\d+\. )", text, flags=re.M)[1:]
    return {p.split("\n", 1)[0]: p for p in parts}


def test_a_section_per_experiment_each_with_verdicts(report):
    rep, out, text = report
    assert [r.key for r in rep.results] == list(KEYS)
    sections = _sections(text)
    assert len(sections) == len(KEYS)
    for (title, body), r in zip(sections.items(), rep.results, strict=True):
        assert title.endswith(r.title)
        found = re.findall(r"\*\*Verdict: (HELD|PARTLY|DID NOT HOLD)\*\*", body)
        assert found == [c.verdict for c in r.claims] and found
    rows = [ln for ln in text.split("## 1.")[0].splitlines() if re.match(r"\| \d+\.\d+ \|", ln)]
    assert len(rows) == sum(len(r.claims) for r in rep.results)
    assert all(any(f"**{v}**" in row for v in VERDICTS) for row in rows)
    assert f"Total run time {fmt(rep.wall_time_s)} s" in text
    for r in rep.results:
        for f in r.figures:
            assert (out / f).stat().st_size > 10_000, f
    assert json.loads((out / "results.json").read_text())["episodes"] == len(rep.traces) == 5


def test_numbers_in_the_report_against_independent_truths(report):
    rep, _, text = report
    sections = dict(zip(KEYS, _sections(text).values(), strict=True))
    # eq (6) as the paper prints it: the 10-degree grid's R and C agree to those digits
    R10, C10 = rep.result("geometry").numbers["R_10deg"], rep.result("geometry").numbers["C_10deg"]
    assert np.allclose(R10, [[-12.1, -2.26], [22.9, 1.94]], rtol=0, atol=[[0.05, 0.005], [0.05, 0.005]])
    assert np.allclose(C10, [2.93, -1.98], rtol=0, atol=0.005)
    assert fmt(R10) in sections["geometry"]
    # Fig 7's optimum from the definition of Sec 2.5, written out here: for each W (K = -200 mm,
    # G = 0) the least-squares residual of (j1, j2) on (gamma, theta, 1) over the 10-degree
    # grid of the region, hand by eq (1), (gamma, theta) by eq (2)
    d = rep.result("design").numbers
    assert d["W_opt_mm"] == _w_opt_by_definition(TINY.study_step_deg)
    assert f"W_opt = {fmt(d['W_opt_mm'])} mm" in sections["design"]
    a = rep.result("attraction").numbers
    assert _pct_text(a["region_fraction_movable"]) in sections["attraction"]
    # the trajectory table against the episode's own logged truth: final error is the hand's
    # distance from the target at the last period, the joint path's deviation the largest
    # distance of its joints from the segment joining its ends
    tr = rep.traces[Run("region", "lvs-atan")]
    error_mm = 1e3 * np.linalg.norm(tr.hand[-1] - tr.target)
    a0, b0 = tr.joints[0], tr.joints[-1]
    s = np.clip((tr.joints - a0) @ (b0 - a0) / np.dot(b0 - a0, b0 - a0), 0.0, 1.0)
    deviation_deg = np.degrees(np.linalg.norm(tr.joints - a0 - s[:, None] * (b0 - a0), axis=1).max())
    ep = rep.result("trajectory").numbers["episodes"]["region lvs-atan"]
    assert ep["final_error_mm"] == pytest.approx(error_mm, abs=1e-6)
    assert ep["joint_path_deviation_deg"] == pytest.approx(deviation_deg, abs=1e-6)
    row = next(ln for ln in sections["trajectory"].splitlines() if ln.startswith("| region | yes | lvs-atan"))
    assert f"| {fmt(ep['final_error_mm'])} |" in row and f"| {fmt(ep['joint_path_deviation_deg'])} |" in row
    # L-VS's calibration run: the simulated plant is the perturbed one (its ground-truth target
    # is the region's end point under the longer links), the controller the nominal one's
    p = Run("region", "lvs-atan", plant=TINY.plants[0])
    tr = rep.traces[p]
    true_target = SCENARIOS["region"](G.with_overrides(PLANTS["links"])).target
    assert np.allclose(tr.target, true_target, atol=1e-9)
    assert not np.allclose(true_target, SCENARIOS["region"](G).target, atol=1e-3)
    assert tr.metrics["spec"]["model_geometry"] == G.to_cli_dict()
    c = rep.result("calibration").numbers
    assert c["lvs_plant_runs"] == 1 and c["lvs_plant_max_final_error_mm"] == tr.metrics["final_error_mm"]
    assert c["lvs_plant_runs_converged_within"] == tr.converged_within
    assert f"in {int(tr.converged_within)} of 1 runs on perturbed plants" in sections["calibration"]
    t = rep.result("camera_turn").numbers["episodes"]["region lvs-atan turn-in-phase"]
    assert f"| {fmt(t['deviation_from_fixed_mm'])} |" in sections["camera_turn"]


def _leaves(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _leaves(v)
    elif isinstance(x, list | tuple):
        for v in x:
            yield from _leaves(v)
    elif isinstance(x, int | float) and not isinstance(x, bool):
        yield x


def test_every_number_a_claim_states_is_one_the_experiment_measured(report):
    # the prose is formatted from `numbers` (or states a threshold or the paper's own value):
    # a number typed into the text by hand, which could drift from the run, fails here
    rep, _, _ = report
    number = re.compile(r"(?<![\w.=<>^-])-?\d+(?:\.\d+)?(?:e[+-]?\d+)?(?![\w.]|-[A-Za-z])")
    for r in rep.results:
        module = importlib.import_module(f"lvs.studies.experiments.{r.key}")
        thresholds = [v for k, v in vars(module).items() if k.isupper() and isinstance(v, int | float)]
        known = {f(v) for v in [*_leaves(r.numbers), *_leaves(PAPER), *thresholds]
                 for f in (fmt, lambda v: fmt(100 * v))}
        for c in r.claims:
            stated = number.findall(re.sub(r"eq \(\d+\)", "", c.ours))
            assert stated, c.ours
            assert set(stated) <= known, (r.key, sorted(set(stated) - known), c.ours)


def _pct_text(x: float) -> str:
    return f"{fmt(100 * x)} %"


def _w_opt_by_definition(step_deg: float) -> float:
    """Fig 7's W [mm] of least SSD over W = -300, -295, .. -60 mm, without lvs.calibration."""
    from lvs.model.binocular import binocular_from_point
    from lvs.model.kinematics import forward

    j1, j2 = np.meshgrid(np.arange(20.0, 60.0 + 1e-9, step_deg), np.arange(60.0, 100.0 + 1e-9, step_deg))
    j = np.radians(np.c_[np.zeros(j1.size), j1.ravel(), j2.ravel()])
    P = forward(j, G.Lu, G.Lf)
    ssd = {}
    for W_mm in np.arange(-300.0, -59.0, 5.0):
        V = binocular_from_point(P, np.array([W_mm * 1e-3, -0.2, 0.0]), G.E)
        A = np.c_[V[:, :2], np.ones(len(V))]
        residual = j[:, 1:] - A @ np.linalg.lstsq(A, j[:, 1:], rcond=None)[0]
        ssd[float(W_mm)] = float(np.sum(residual**2))
    return min(ssd, key=ssd.get)


def test_path_distances_against_geometry():
    s = np.linspace(0, 1, 11)[:, None]
    a = np.hstack([s * 0.1, 0 * s, 0 * s])             # 100 mm along x
    b = a + [0.0, 0.0, 0.01]                            # 10 mm away in z
    assert np.allclose(distance_to_path_mm(a, b), 10.0)
    assert hand_path_distance_mm(a, b) == pytest.approx(10.0)
    assert hand_path_distance_mm(a, a) == 0.0
    c = np.vstack([a, [[0.1, 0.0, 0.03]]])              # a detour at the end: 30 mm off a
    assert hand_path_distance_mm(a, c) == pytest.approx(30.0)
    # points between a path's samples count as on the path (point-to-segment)
    assert hand_path_distance_mm(a[::5], a) == pytest.approx(0.0, abs=1e-12)


def test_a_plant_run_out_of_view_is_not_run():
    """paper-1's hand and target are 400 mm apart; the all+ plant's 10 % longer focal length
    narrows the view so that, with the cameras centring both, the target's centre lies within
    15 px of the 320-px image's edge (u = 308 px in the right image; computed independently
    below), the margin lvs servo requires: the ring is cut by the edge there."""
    from lvs.model.camera import CameraParameters, project, stereo_poses
    from lvs.model.kinematics import forward
    from lvs.plant.kinematic import gaze_angles
    from lvs.studies.experiments.plan import out_of_view, plan_runs

    allp = ",".join(PLANTS["all+"])
    true = G.with_overrides(allp.split(","))
    sc = SCENARIOS["paper-1"](true)
    cam = CameraParameters.from_sensor(true.focal, true.sensor, true.resolution)
    poses = stereo_poses(gaze_angles(true, forward(sc.start_joints, true.Lu, true.Lf), sc.target),
                         true.head, true.E)
    u = [cam.meter_to_pixel(project(M, sc.target))[0] for M in poses]
    assert not all(15 <= x <= cam.width - 16 for x in u)
    assert "out of view" in out_of_view(Run("paper-1", "lvs-atan", plant=allp), G)
    assert out_of_view(Run("region", "lvs-atan", plant=allp), G) is None
    plan = PaperPlan(name="p", knob_scenarios=("region", "paper-1"), cvs_knobs=(), plants=(allp,))
    runs = plan_runs(plan, G)
    assert Run("region", "lvs-atan", plant=allp) in runs
    assert Run("paper-1", "lvs-atan", plant=allp) not in runs


def test_progress_note_shows_a_long_step_without_counting_it():
    """`lvs experiment paper` shows the robustness curves' sweeps on its bar as they finish
    (the bar stood still for two minutes before): a note rewrites the line, the count stays."""
    import io

    from lvs.studies.experiments.plan import Progress

    s = io.StringIO()
    bar = Progress(3, s)
    bar.tick("first")
    bar.note("robustness: 5 sweeps, image angle -30 cvs")
    last = s.getvalue().split("\r")[-1]
    assert " 1/3 " in last and "robustness: 5 sweeps" in last and bar.done == 1
    bar.tick("second"), bar.tick("third")
    assert s.getvalue().endswith("\n") and s.getvalue().count("\n") == 1


@pytest.mark.slow
def test_imaging_quick_runs_paper_1_alone(tmp_path):
    """``lvs experiment imaging --quick`` is the study on paper-1 alone: one row per effect, no
    other scenario (it ran every scenario, as the full study does)."""
    from lvs import cli
    from lvs.studies.experiments.imaging import EFFECTS

    assert cli.main(["experiment", "imaging", "--quick", "--out", str(tmp_path)]) == 0
    rows = [line for line in (tmp_path / "imaging.md").read_text().splitlines() if line.startswith("| ")]
    scenarios = [r.split("|")[1].strip() for r in rows]
    assert scenarios.count("paper-1") == len(EFFECTS)
    assert not {"paper-2", "region", "region-back"} & set(scenarios)
