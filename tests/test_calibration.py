"""Calibration of R from synthetic logs of the analytic model, against the model-based R.

Truths: the model-based fit of eq (5) over the paper's region (Sec 2.4, and the paper's own
eq 6); logs built from eq (1) and the pinhole stereo head with 0.1 px seeded noise.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _synthlog import pixel_features, synthetic_log

from lvs.calibration.design import model_dataset, model_map
from lvs.calibration.fit import (
    CalibrationError,
    calibrate,
    differential_samples,
    fit_mean_forward,
    fit_R,
)
from lvs.calibration.maps import PAPER_REGION, REGION_3D, MapError, load_map
from lvs.model.binocular import (
    angles_from_binocular,
    binocular_error,
    binocular_from_image,
    binocular_from_point,
)
from lvs.model.camera import CameraParameters, normalise_features
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.runtime.log import load_log

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
PLANAR = (slice(1, 3), slice(0, 2))  # the (j1, j2) x (gamma, theta) block


def row_error(R, R_ref):
    """Largest |R - R_ref| of each row relative to the largest |entry| of that row of R_ref."""
    R, R_ref = np.atleast_2d(R), np.atleast_2d(R_ref)
    return float(np.max(np.abs(R - R_ref) / np.max(np.abs(R_ref), axis=1, keepdims=True)))


@pytest.fixture(scope="module")
def model():
    return model_map(G)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    out = {}
    for name, kw in {
        "fixed": dict(cameras="fixed", log_angles=True),
        "fixed_noangles": dict(cameras="fixed", log_angles=False),
        "saccade": dict(cameras="saccade", log_angles=False),
        "outliers": dict(cameras="fixed", log_angles=True, outlier_share=0.05, seed=3),
    }.items():
        kw.setdefault("seed", 1)
        synthetic_log(d / f"{name}.npz", region=PAPER_REGION, speed_deg_s=10.0, **kw)
        out[name] = load_log(d / f"{name}.npz")
    return out


def test_model_map_reproduces_the_papers_eq6(model):
    # eq (6): R = [[-12.1, -2.26], [22.9, 1.94]], C = (2.93, -1.98) for (j1, j2)
    assert row_error(model.R[PLANAR], [[-12.1, -2.26], [22.9, 1.94]]) < 0.05
    np.testing.assert_allclose(model.C[1:], [2.93, -1.98], atol=0.1)
    assert model.dims == "planar" and model.samples == 41 * 41 and model.coverage == 1.0
    assert not model.R[0].any() and not model.R[:, 2].any()


@pytest.mark.slow
def test_absolute_atan_matches_model(logs, model):
    m = calibrate(logs["fixed"], "absolute", "atan")
    assert m.dims == "planar" and m.samples == len(logs["fixed"]) and m.coverage == 1.0
    assert row_error(m.R[PLANAR], model.R[PLANAR]) < 0.05
    # C: both maps predict nearly the same joints over the region (V of the grid)
    _, _, V = model_dataset(G, PAPER_REGION, 2.0)
    diff = (V @ m.R.T + m.C) - (V @ model.R.T + model.C)
    assert np.degrees(np.sqrt(np.mean(diff**2))) < 1.0
    # cameras fixed, angles not logged: same R, C absorbs the constant camera angles
    m2 = calibrate(logs["fixed_noangles"], "absolute", "atan")
    assert row_error(m2.R[PLANAR], m.R[PLANAR]) < 1e-9
    assert m2.provenance["camera_angles_measured"] is False


@pytest.mark.parametrize("name", ["fixed", "saccade"])
def test_differential_atan_matches_model(logs, model, name):
    log = logs[name]
    if name == "saccade":
        assert np.isnan(log.camera_angles).all() and log.cameras_moving.sum() >= 20
    m = calibrate(log, "differential", "atan")
    assert m.C is None and m.residual_space == "visual"
    assert row_error(m.R[PLANAR], model.R[PLANAR]) < 0.05


def test_linear_form_is_further_off_than_atan(logs, model):
    """The paper's tan^-1(X/f) ~ X/f degrades away from the image centre (theta spans 50 deg)."""
    atan = row_error(calibrate(logs["fixed"], "absolute", "atan").R[PLANAR], model.R[PLANAR])
    linear = row_error(calibrate(logs["fixed"], "absolute", "linear").R[PLANAR], model.R[PLANAR])
    assert linear > atan + 0.03


def test_regressing_dj_on_dV_is_biased(logs, model):
    """dV = M dj (noise in the regressand) lands near R; dj on dV is off by tens of percent."""
    dV, dj, _ = differential_samples(logs["fixed"], "atan")
    forward_fit = np.linalg.inv(fit_mean_forward(dj[:, 1:], dV[:, :2]).R)
    inverse_fit = fit_mean_forward(dV[:, :2], dj[:, 1:]).R  # dj = R dV, the wrong way round
    assert row_error(forward_fit, model.R[PLANAR]) < 0.05
    assert row_error(inverse_fit, model.R[PLANAR]) > 0.2
    # and without any noise: the mean of the local inverse Jacobians is itself ~25 % off
    j, _, V = model_dataset(G, PAPER_REGION, 2.0)
    h = 1e-6
    Js = np.stack([(binocular_from_point(forward(j + h * np.eye(3)[i], G.Lu, G.Lf), G.head, G.E)
                    - V)[:, :2] / h for i in (1, 2)], axis=-1)
    assert row_error(np.linalg.inv(Js).mean(axis=0), model.R[PLANAR]) > 0.2
    assert row_error(np.linalg.inv(Js.mean(axis=0)), model.R[PLANAR]) < 0.05


@pytest.mark.parametrize("mode", ["absolute", "differential"])
def test_robust_resists_outliers(logs, model, mode):
    log = logs["outliers"]
    plain = row_error(calibrate(log, mode).R[PLANAR], model.R[PLANAR])
    robust = row_error(calibrate(log, mode, robust=True).R[PLANAR], model.R[PLANAR])
    assert plain > 0.1
    assert robust < 0.05


def test_3d_absolute_matches_the_model_in_its_form(tmp_path):
    """With j0 in use R is 3x3 and delta enters. The atan form of eq (4) is exact only for the
    pan; the truth here is the model fit of the image-form V of the same grid and camera."""
    synthetic_log(tmp_path / "3d.npz", region=REGION_3D, speed_deg_s=40.0, step_deg=8.0, seed=2)
    m = calibrate(load_log(tmp_path / "3d.npz"), "absolute", "atan")
    assert m.dims == "3d" and m.R.shape == (3, 3) and np.all(m.R != 0)
    j, P, _ = model_dataset(G, REGION_3D, 2.0)
    alpha = angles_from_binocular(binocular_from_point(forward(REGION_3D.mean(axis=1), G.Lu, G.Lf),
                                                       G.head, G.E))
    I = normalise_features(np.array([pixel_features(p, alpha, G, CAM) for p in P]), CAM)
    truth = fit_R(binocular_from_image(I, alpha, "atan"), j).R
    assert row_error(m.R, truth) < 0.05


def test_R_px_is_R_T_of_eq8(logs):
    m = calibrate(logs["fixed"], "absolute", "linear")
    rng = np.random.default_rng(0)
    a, b = rng.uniform(50, 250, (2, 4))
    e_V = binocular_error(normalise_features(a, CAM), normalise_features(b, CAM), "linear")
    np.testing.assert_allclose(m.R_px @ (a - b), m.R @ e_V, rtol=1e-12, atol=1e-15)


# ----- degenerate data -------------------------------------------------------------------------
def _variant(log, tmp_path, name, n=None, **arrays):
    """The fixed log, cut to n frames and with some arrays replaced, written and re-loaded."""
    from lvs.runtime.log import RunLogWriter
    n = len(log) if n is None else n
    data = {k: v[:n] for k, v in log.data.items()}
    data.update(arrays)
    with RunLogWriter(tmp_path / name, kind="record", geometry=G, camera=CAM) as w:
        for k in range(n):
            w.append(**{f: v[k] for f, v in data.items()})
    return load_log(tmp_path / name)


def test_degenerate_inputs(logs, tmp_path):
    log = logs["fixed"]
    n = len(log)
    nan4 = np.full((n, 4), np.nan)
    cases = [
        (_variant(log, tmp_path, "none.npz", n=0), "absolute", "has no frames"),
        (_variant(log, tmp_path, "invalid.npz", hand_valid=np.zeros(n, bool), hand_raw=nan4,
                  hand_smooth=nan4), "absolute", "invalid in every one"),
        (_variant(log, tmp_path, "few.npz", n=12), "absolute", "only 12 usable frames"),
        (_variant(log, tmp_path, "j1only.npz", joints=np.column_stack(
            [log.joints[:, :2], np.full(n, 1.4)])), "absolute", "j2 spans only"),
        (_variant(log, tmp_path, "moving.npz", cameras_moving=np.ones(n, bool)), "differential",
         "cameras still"),
        (logs["saccade"], "absolute", "use --mode differential"),
    ]
    for lg, mode, message in cases:
        with pytest.raises(CalibrationError, match=message) as info:
            calibrate(lg, mode)
        assert "\n" not in str(info.value)
    with pytest.raises(CalibrationError, match="j0 spans only"):
        calibrate(log, "absolute", dims="3d")
    # both joints move, but always together: dj spans one direction only
    line = log.joints.copy()
    line[:, 2] = 1.0 + 0.5 * line[:, 1]
    for mode in ("absolute", "differential"):
        with pytest.raises(CalibrationError, match="undetermined"):
            calibrate(_variant(log, tmp_path, "line.npz", joints=line), mode)


# ----- MAP.json ----------------------------------------------------------------------------------
def test_map_round_trip_and_bad_maps(logs, tmp_path):
    for mode in ("absolute", "differential"):
        m = calibrate(logs["fixed"], mode)
        m.save(tmp_path / "m.json")
        back = load_map(tmp_path / "m.json")
        np.testing.assert_array_equal(back.R, m.R)
        np.testing.assert_array_equal(back.R_px, m.R_px)
        assert (back.C is None) == (mode == "differential")
        assert back.mode == mode and back.samples == m.samples
        assert len(back.provenance["log_sha256"]) == 64
    good = json.loads((tmp_path / "m.json").read_text())
    text = (tmp_path / "m.json").read_text()
    cases = {
        "empty": ("", "empty"),
        "trunc": (text[: len(text) // 2], "not valid JSON"),
        "v2": (json.dumps({**good, "schema_version": 2}), "schema version 2"),
        "shape": (json.dumps({**good, "R": [[1, 2], [3, 4]]}), "R has shape"),
        "nan": (text.replace('"condition_number": ', '"condition_number": NaN, "x": '), "NaN"),
        "strR": (json.dumps({**good, "R": "eye"}), "R"),
        "mode": (json.dumps({**good, "mode": "magic"}), "mode"),
        "Cnull": (json.dumps({**good, "mode": "absolute"}), "C"),
        "lacks": (json.dumps({k: v for k, v in good.items() if k != "R_px"}), "lacks key"),
        "list": ("[1, 2]", "not a JSON object"),
        "metrics": (json.dumps({"converged": True, "final_error_mm": 0.1}), "not a map"),
    }
    for name, (content, message) in cases.items():
        (tmp_path / f"{name}.json").write_text(content)
        with pytest.raises(MapError, match=message) as info:
            load_map(tmp_path / f"{name}.json")
        assert "\n" not in str(info.value), name
    with pytest.raises(MapError, match="no such file"):
        load_map(tmp_path / "missing.json")


# ----- the command line ---------------------------------------------------------------------------
@pytest.fixture
def lvs(monkeypatch):
    import lvs.cli as cli
    monkeypatch.setattr(cli, "COMMANDS", {"calibrate": "calibrate"})
    return cli.main


def test_cli_calibrate(logs, tmp_path, lvs, capsys, model):
    out = tmp_path / "MAP.json"
    assert lvs(["calibrate", logs["saccade"].path, "--out", str(out), "--mode", "differential"]) == 0
    text = capsys.readouterr().out
    for word in ("residual RMS", "condition number", "coverage: 100 %", "frame pairs used"):
        assert word in text
    assert row_error(load_map(out).R[PLANAR], model.R[PLANAR]) < 0.05
    bad = [
        (["calibrate", str(tmp_path / "nope.npz"), "--out", str(out)], "no such file"),
        (["calibrate", logs["saccade"].path, "--out", str(out)], "use --mode differential"),
        (["calibrate", logs["fixed"].path, "--out", str(tmp_path / "no" / "m.json")], "does not exist"),
        (["calibrate", logs["fixed"].path, "--out", str(out), "--lag", "0"], "at least 1"),
        (["calibrate", logs["fixed"].path, "--out", str(out), "--lag", "3"], "differential only"),
        (["calibrate", logs["fixed"].path, "--out", str(out), "--mode", "sideways"], "invalid choice"),
        (["calibrate", logs["fixed"].path, "--out", logs["fixed"].path], "is the input log"),
    ]
    for argv, message in bad:
        try:
            status = lvs(argv)
        except SystemExit as exc:  # argparse usage errors
            status = exc.code
        err = capsys.readouterr().err
        assert status != 0 and message in err, (argv, err)
        assert err.count("\n") == 1, err


KILLED_RECORDING = """
import sys, time
sys.path.insert(0, {root!r}); sys.path.insert(0, {tests!r})
import lvs.runtime.log as L
from lvs.calibration.maps import PAPER_REGION
from _synthlog import synthetic_log
append = L.RunLogWriter.append
def slow(self, **frame):  # a recording runs at camera rate, not as fast as numpy
    append(self, **frame)
    time.sleep(0.002)
L.RunLogWriter.append = slow
synthetic_log(sys.argv[1], region=PAPER_REGION, speed_deg_s=10.0, seed=4)
"""


@pytest.mark.slow
def test_a_killed_recording_calibrates(tmp_path, lvs, capsys):
    import os
    import signal
    import subprocess
    import sys
    import time

    tests = os.path.dirname(os.path.abspath(__file__))
    path = tmp_path / "killed.npz"
    code = KILLED_RECORDING.format(root=os.path.dirname(tests), tests=tests)
    proc = subprocess.Popen([sys.executable, "-c", code, str(path)])
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and len(load_log(path)) >= 700:
                break
            time.sleep(0.1)
        assert proc.poll() is None, "the recording ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    n = len(load_log(path))
    assert 700 <= n < 3000
    assert lvs(["calibrate", str(path), "--out", str(tmp_path / "m.json")]) == 0
    m = load_map(tmp_path / "m.json")
    assert m.samples == n and 0 < m.coverage < 1 and np.isfinite(m.R).all()


# ----- the defects a new user met (issue 15, part 4) -------------------------------------------------
def test_coverage_never_exceeds_one():
    """Every cell of the region once, plus samples a hair below the lower edges: still 100 %."""
    from lvs.calibration.fit import coverage
    lo, hi = PAPER_REGION[1:, 0], PAPER_REGION[1:, 1]
    centres = np.radians(np.arange(2.5, 40, 5.0))
    grid = np.stack(np.meshgrid(*(lo[i] + centres for i in range(2)), indexing="ij"), -1).reshape(-1, 2)
    hair = np.array([[lo[0] - 1e-10, lo[1] + 0.1], [lo[0] + 0.1, lo[1] - 1e-10], [hi[0] + 1e-10, hi[1]]])
    j = np.column_stack([np.zeros(len(grid) + 3), np.vstack([grid, hair])])
    assert coverage(j, PAPER_REGION) == 1.0
    assert coverage(j[:32], PAPER_REGION) == 0.5  # j1's lower half of the 8 x 8 cells


def test_planar_fit_of_3d_data_is_refused_or_warned(tmp_path):
    from lvs.calibration.fit import CalibrationWarning
    synthetic_log(tmp_path / "3d.npz", region=REGION_3D, speed_deg_s=40.0, step_deg=8.0, seed=2)
    log = load_log(tmp_path / "3d.npz")
    with pytest.raises(CalibrationError, match="j0 spans 40.0 deg.*--dims 3d"):
        calibrate(log, "absolute", dims="planar")
    with pytest.warns(CalibrationWarning, match="j0 spans"):
        m = calibrate(log, "absolute", dims="planar", force=True)
    assert m.dims == "planar"
    assert calibrate(log, "absolute").dims == "3d"  # auto stays quiet


def _thin(logs, tmp_path):
    """The raster's frames with j2 below 64 deg: sweeps of j1 along the region's lower edge,
    as thin as a servo path (the 8 cells of the first j2 row, of the region's 64)."""
    log = logs["fixed"]
    keep = np.flatnonzero(log.joints[:, 2] < np.radians(64.0))
    return _variant(log, tmp_path, "thin.npz", n=len(keep), **{k: v[keep] for k, v in log.data.items()})


def test_a_single_path_is_refused_or_warned(logs, tmp_path):
    from lvs.calibration.fit import CalibrationWarning
    thin = _thin(logs, tmp_path)
    with pytest.raises(CalibrationError, match="only 12 % of the region.*--force"):
        calibrate(thin, "absolute")
    with pytest.warns(CalibrationWarning, match="only 12 %"):
        m = calibrate(thin, "absolute", force=True)
    assert m.coverage == 8 / 64


def test_cli_thin_data_condition_numbers_and_C_unit(logs, tmp_path, lvs, capsys, model):
    thin, out = _thin(logs, tmp_path), tmp_path / "m.json"
    assert lvs(["calibrate", thin.path, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "only 12 % of the region" in err and "--force" in err
    assert lvs(["calibrate", thin.path, "--out", str(out), "--force"]) == 0
    assert "WARNING (--force)" in capsys.readouterr().err
    assert lvs(["calibrate", logs["fixed"].path, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    m = load_map(out)
    data = m.condition_number
    R_cond = np.linalg.cond(m.R[PLANAR])
    assert f"condition number: data (centred V) {data:.3g}, R {R_cond:.3g}" in text
    assert abs(R_cond - np.linalg.cond(model.R[PLANAR])) < 0.1 * R_cond  # R's own, not the data's
    d = json.loads(out.read_text())
    assert "C_rad" in d and "C" not in d
    old = {("C" if k == "C_rad" else k): v for k, v in d.items()}  # a map of the older key
    (tmp_path / "old.json").write_text(json.dumps(old))
    np.testing.assert_array_equal(load_map(tmp_path / "old.json").C, m.C)


def test_in_region_is_the_papers_region_with_its_bounds():
    from lvs.calibration.maps import in_region

    d = np.radians
    assert in_region(d([0.0, 20.0, 60.0])) and in_region(d([0.0, 60.0, 100.0]))
    assert not in_region(d([0.0, 19.9, 80.0])) and not in_region(d([0.0, 40.0, 100.1]))
    assert not in_region(d([1.0, 40.0, 80.0])) and in_region(d([1.0, 40.0, 80.0]), joints=(1, 2))
    assert in_region(d([15.0, 40.0, 80.0]), REGION_3D)
    grid = d([[0.0, 40.0, 80.0], [0.0, 70.0, 80.0]])
    assert in_region(grid).tolist() == [True, False]
