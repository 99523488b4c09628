"""Image-in-the-loop episodes on the PyBullet plant, checked against the simulator's ground truth."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.servo.episode import METRIC_KEYS, EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS, scenario_from_args
from lvs.servo.stop import image_error_px

G = Geometry()


@pytest.fixture(scope="module")
def region_back(tmp_path_factory):
    out = tmp_path_factory.mktemp("ep")
    spec = EpisodeSpec(geometry=G, scenario=SCENARIOS["region-back"](G), loop=LoopConfig(max_time_s=8))
    return run_episode(spec, out), out


def test_lvs_converges_in_3d_truth(region_back):
    ep, _ = region_back
    m = ep.metrics
    assert m["stop_reason"] == "converged" and m["converged"]
    # the simulator's truth, not the tracker: hand on target within 1 mm, images within 0.05 px
    assert m["final_error_mm"] <= 1.0
    assert m["final_image_error_true_px"] <= 0.05
    assert m["final_image_error_px"] <= 0.02
    assert m["command_finite"] and m["max_abs_joint_velocity_rad_s"] <= 1.0 + 1e-9
    assert set(METRIC_KEYS) <= set(m)


def test_episode_round_trips_through_its_files(region_back):
    ep, out = region_back
    ep.save(out)
    again = type(ep).load(out)
    assert again.metrics == json.loads(json.dumps(ep.metrics))
    assert np.array_equal(again.log.truth_joints, ep.log.truth_joints)
    assert len(again.log) == ep.metrics["steps"]


def test_image_error_is_the_servoed_coordinates():
    I = np.array([[10.0, 12.0, 50.0, 54.0], [10.5, 11.0, 51.0, 53.0]])
    assert image_error_px(I, planar=True) == pytest.approx(1.0)  # u only
    assert image_error_px(I, planar=False) == pytest.approx(1.0)  # (dv_L + dv_R)/2 = 0
    I[0, 2:] += 3.0
    assert image_error_px(I, planar=False) == pytest.approx(3.0)


def test_scenarios_and_bad_requests():
    sc = scenario_from_args(G, "paper-1")
    assert np.allclose(sc.target, [0.1, 0.0, 0.3]) and sc.planar
    with pytest.raises(ValueError, match="out of the arm's reach"):
        scenario_from_args(G, start="-300,0,200", target="0,0,900")
    with pytest.raises(ValueError, match="three numbers"):
        scenario_from_args(G, start="-300,0", target="0,0,300")
    with pytest.raises(ValueError, match="either --scenario"):
        scenario_from_args(G, "paper-1", target="0,0,300")


def test_cli_rejects_unreachable_target_before_running():
    out = subprocess.run([sys.executable, "-m", "lvs.cli", "servo", "--start", "-300,0,200",
                          "--target", "0,0,900"], capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "reach" in out.stderr
