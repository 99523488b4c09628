"""`lvs analyze geometry` reproduces eq (6) and Fig 7 (paper Sec 2.4-2.5)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lvs.calibration.design import model_fit
from lvs.model.geometry import Geometry


def test_ten_degree_grid_reproduces_eq6_digits():
    fit = model_fit(Geometry(), step_deg=10.0)
    # the paper prints three significant figures
    assert np.array_equal(np.array([[float(f"{v:.3g}") for v in row] for row in fit.R]),
                          [[-12.1, -2.26], [22.9, 1.94]])
    assert np.array_equal([float(f"{v:.3g}") for v in fit.C], [2.93, -1.98])


def test_fit_is_exact_on_a_truly_linear_map():
    # independent truth: data generated from a known R, C must give them back
    from lvs.calibration.fit import fit_R
    rng = np.random.default_rng(1)
    R, C = np.array([[-12.0, -2.0], [23.0, 2.0]]), np.array([3.0, -2.0])
    V = rng.uniform(0, 0.3, (200, 2))
    fit = fit_R(V, V @ R.T + C)
    assert np.allclose(fit.R, R) and np.allclose(fit.C, C) and fit.rms.max() < 1e-12


@pytest.mark.slow
def test_cli_json_and_plots(tmp_path):
    out = subprocess.run([sys.executable, "-m", "lvs.cli", "analyze", "geometry", "--grid-deg", "10",
                          "--json", "--out", str(tmp_path)], capture_output=True, text=True, check=True)
    result = json.loads(out.stdout)
    assert abs(result["W_opt_mm"] - (-160)) <= 10
    assert np.allclose(result["R"], [[-12.1, -2.26], [22.9, 1.94]], atol=0.05)
    for key in ("C", "rms_deg", "KG_opt_mm"):
        assert key in result
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "fig2_joint_space_xz.png", "fig4_binocular_space_xz.png", "fig6_joint_space_in_V.png",
        "fig7_ssd_W.png", "fig8_ssd_KG.png", "neck_R_and_vergence.png"]
    assert json.loads((tmp_path / "result.json").read_text())["W_opt_mm"] == result["W_opt_mm"]


def test_cli_bad_override_is_one_line():
    out = subprocess.run([sys.executable, "-m", "lvs.cli", "analyze", "geometry", "--set", "W_mm=x"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "W_mm" in out.stderr


@pytest.mark.slow
def test_cli_map_out_and_the_neck_claim(tmp_path):
    """--map-out writes the believed geometry's model map (default: eq 6's R in the planar
    block); the neck claim is in the JSON."""
    from lvs.calibration.maps import load_map
    m = tmp_path / "believed.json"
    out = subprocess.run([sys.executable, "-m", "lvs.cli", "analyze", "geometry", "--grid-deg", "10",
                          "--set", "Lu_mm=250", "--json", "--map-out", str(m)],
                         capture_output=True, text=True, check=True)
    cal = load_map(str(m))
    assert cal.mode == "model" and cal.dims == "planar" and cal.provenance["geometry"]["Lu_mm"] == 250
    assert np.allclose(cal.R[1:, :2], [[-12.1, -2.26], [22.9, 1.94]], atol=0.05)
    assert np.allclose(cal.C[1:], [2.93, -1.98], atol=0.01)
    neck = json.loads(out.stdout)["neck"]
    assert [r["zeta_deg"] for r in neck["per_angle"]] == [-20, 0, 20]
    assert neck["worst_gamma_change_deg"] > 0.5
    bad = subprocess.run([sys.executable, "-m", "lvs.cli", "analyze", "geometry", "--map-out",
                          str(tmp_path / "no" / "m.json")], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "does not exist" in bad.stderr
