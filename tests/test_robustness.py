"""The robustness study: the model/plant framing, the errors' options, the break points.

Truths used: the pinhole model's principal point (u0 = (w - 1) / 2 moved by the offset),
the scale invariance of binocular angles (the model map of eq (5) does not depend on the
focal length), C-VS's believed-geometry route against the model route (the same Jacobians
from the same numbers), a linear interpolation worked by hand, and L-VS reading no camera
angle (the kinematic plant's exact features).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from lvs.calibration.design import model_map
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import fixation_angles, model_features_px
from lvs.servo.episode import ModelError, parse_model
from lvs.servo.laws import ConventionalVS, parse_miscalibration
from lvs.servo.task import Measurement
from lvs.studies.robustness import ERRORS, Point, RobustnessPlan, break_points

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)


def _point(m, ok, n=20, path=None):
    return Point("image", "focal", m, "lvs", n, ok, 0.1, path)


def test_parse_model_edits_the_true_geometry_and_the_principal_point():
    model, cam = parse_model(G, ["focal_mm=4.2", "principal_px=20,-8"])
    assert model.focal == pytest.approx(0.0042) and model.Lu == G.Lu
    # the model's own intrinsics with u0, v0 moved from the image centre by the offset
    assert cam.px == pytest.approx(0.0042 * 320 / 0.0048)
    assert (cam.u0, cam.v0) == (159.5 + 20, 119.5 - 8)
    assert parse_model(G, []) == (None, None)
    assert parse_model(G, ["principal_px=5"])[1].v0 == 124.5
    for bad in (["principal_px=a"], ["principal_px=1,2,3"], ["nope=3"], ["focal_mm=-1"]):
        with pytest.raises(ModelError):
            parse_model(G, bad)


def test_error_options_are_the_stated_edits():
    assert ERRORS["links"].options(60, G)["model_set"] == ["Lu_mm=400", "Lf_mm=608"]
    assert ERRORS["head"].options(-200, G)["model_set"] == ["W_mm=-400", "K_mm=-400", "G_mm=-200"]
    all_ = ERRORS["all"].options(-50, G)["model_set"]
    assert all_ == ["focal_mm=1.5", "Lu_mm=125", "Lf_mm=190", "baseline_mm=35", "W_mm=-300",
                    "K_mm=-300", "G_mm=-100"]
    assert ERRORS["frozen"].options(10, G) == {"model_set": [], "camera_turn": "10,1",
                                               "miscalibrate": ["camera_angles=frozen"]}
    assert ERRORS["focal"].options(0, G) == {"model_set": [], "miscalibrate": [], "camera_turn": None}
    assert RobustnessPlan.quick().magnitudes("focal") == (-80.0, 0.0, 150.0)


def test_focal_error_leaves_the_model_map_alone():
    # binocular angles (eq 2-3) are those of the point, not of the image: R cannot see focal
    model, _ = parse_model(G, ["focal_mm=1.2"])
    assert np.allclose(model_map(model, step_deg=5.0).R, model_map(G, step_deg=5.0).R, atol=1e-12)
    other, _ = parse_model(G, ["Lu_mm=300"])
    assert not np.allclose(model_map(other, step_deg=5.0).R, model_map(G, step_deg=5.0).R, atol=1e-3)


def test_miscalibrate_is_cvs_designed_for_the_model_it_names():
    j = np.radians([0.0, 50.0, 90.0])
    hand, target = forward(j, G.Lu, G.Lf), forward(np.radians([0.0, 30.0, 70.0]), G.Lu, G.Lf)
    alpha = fixation_angles(G, 0.5 * (hand + target))
    m = Measurement(model_features_px(G, CAM, alpha, hand), model_features_px(G, CAM, alpha, target),
                    alpha, j)
    knobs = ConventionalVS(G, CAM, miscalibration=parse_miscalibration(
        ["focal_pct=30", "link_pct=-20", "baseline_pct=10", "camera_position_mm=5,-10,15"]))
    model, _ = parse_model(G, ["focal_mm=3.9", "Lu_mm=200", "Lf_mm=304", "baseline_mm=77",
                               "W_mm=-195", "K_mm=-210", "G_mm=15"])
    mcam = CameraParameters.from_sensor(model.focal, model.sensor, model.resolution)
    u_knobs, u_model = knobs.control(m, 1.0), ConventionalVS(model, mcam).control(m, 1.0)
    assert np.allclose(u_knobs, u_model, rtol=1e-9, atol=1e-12)
    assert not np.allclose(u_model, ConventionalVS(G, CAM).control(m, 1.0), rtol=1e-3)


def test_break_points_interpolate_the_50_percent_crossing():
    curve = [_point(-40, 20), _point(-20, 18), _point(0, 20), _point(20, 16), _point(40, 4),
             _point(60, 0)]
    # + side: 0.8 at 20, 0.2 at 40 -> 20 + 20 * (0.8 - 0.5) / (0.8 - 0.2) = 30
    assert break_points(curve) == ("beyond -40", 30.0)
    assert break_points([_point(0, 20), _point(10, 10)]) == (None, "beyond 10")
    paths = [_point(0, 20, path=0.0), _point(20, 20, path=2.0), _point(40, 20, path=8.0)]
    assert break_points(paths, "path") == (None, 30.0)   # 5 mm between 2 and 8 mm


def test_lvs_reads_no_angle_on_the_kinematic_plant():
    from lvs.studies.robustness import _kinematic_point

    base = {"seed": 0, "vary": ["pair"], "faults": [], "max_time_s": 20.0, "render": "windows",
            "supersample": 4, "window_factor": 2.0, "set": [], "latency_frames": 0,
            "resume_on_reappear": False, "map": None, "gain": 1.5, "law": "lvs", "tol_px": 0.01,
            "resolution": None, "camera_turn": None, "model_set": None, "miscalibrate": None}
    ref = _kinematic_point(base, 2)
    off = _kinematic_point(base | {"miscalibrate": ["camera_angle_deg=-30"]}, 2)
    for (_, c0, e0, h0), (_, c1, _e1, h1) in zip(ref, off, strict=True):
        assert c0 and c1 and e0 < 2.0 and np.array_equal(h0, h1)
    cvs = _kinematic_point(base | {"law": "cvs", "miscalibrate": ["camera_angle_deg=-30"]}, 2)
    cvs_ref = _kinematic_point(base | {"law": "cvs"}, 2)
    assert all(c for _, c, _, _ in cvs_ref)
    assert not np.array_equal(cvs[0][3], cvs_ref[0][3])


def test_experiment_robustness_refuses_a_file_as_out(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    r = subprocess.run([sys.executable, "-m", "lvs.cli", "experiment", "robustness", "--out", str(f)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--out" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "lvs.cli", "servo", "--model-set", "principal_px=x"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--model-set principal_px=x" in r.stderr


def test_image_loop_points_lvs_unmoved_by_the_angle_readings_and_resumed(tmp_path):
    from lvs.studies.robustness import run_robustness

    plan = RobustnessPlan(name="quick", errors=("angle",), episodes=2, kinematic=False)
    res = run_robustness(tmp_path, plan, workers=1)
    rows = (tmp_path / "robustness.csv").read_text().splitlines()
    assert rows[0].startswith("plant,error,magnitude") and len(rows) == 1 + 6
    assert all(r.split(",")[5] == "2" for r in rows[1:])          # episodes per point
    ref, off = tmp_path / "image/reference/lvs/paths", tmp_path / "image/angle/-30/lvs/paths"
    for i in range(2):  # L-VS reads no angle: its image-loop path is the calibrated one, bit for bit
        assert np.array_equal(np.load(ref / f"{i}.npy"), np.load(off / f"{i}.npy"))
    lvs = res.curve("image", "angle", "lvs")
    assert [p.path_distance_mm_median for p in lvs] == [0.0, 0.0, 0.0]
    cvs = {p.magnitude: p for p in res.curve("image", "angle", "cvs")}
    assert cvs[0.0].successes == 2 and cvs[-30.0].path_distance_mm_median > 5.0
    table = (tmp_path / "image/angle/-30/cvs/episodes.csv").read_text()
    assert (res.sweeps, res.read_back) == (2 * 3, 0)  # per law the reference (= 0 deg) and +-30: run
    again = run_robustness(tmp_path, plan, workers=1)            # resumed: nothing run again
    assert (tmp_path / "image/angle/-30/cvs/episodes.csv").read_text() == table
    assert (again.sweeps, again.read_back) == (6, 6)  # and it says so
