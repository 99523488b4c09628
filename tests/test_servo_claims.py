"""Issue 5's Done-when claims that are cheap enough for the default suite (region-back pair,
~5 s of simulated time each): every figure is the simulator's ground truth."""

import dataclasses

import numpy as np
import pytest

from lvs.calibration.design import model_map
from lvs.model.geometry import Geometry
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.gaze import CameraTurn
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import PLANTS, SCENARIOS

G = Geometry()
BASE = EpisodeSpec(geometry=G, scenario=SCENARIOS["region-back"](G), loop=LoopConfig(max_time_s=8))


@pytest.fixture(scope="module")
def lvs():
    return run_episode(BASE).metrics


def _converged_within_bounds(m):
    assert m["stop_reason"] == "converged", m["stop_detail"]
    assert m["final_image_error_px"] <= 0.02
    assert m["final_error_mm"] <= 2.0


def test_lvs_path_is_straighter_than_cvs_in_the_region(lvs):
    cvs = run_episode(dataclasses.replace(BASE, law="cvs")).metrics
    _converged_within_bounds(lvs)
    _converged_within_bounds(cvs)
    # the paper's Sec 5.2 claim: L-VS nearly straight in joint space, C-VS not
    assert lvs["joint_path_deviation_deg"] <= cvs["joint_path_deviation_deg"] / 3


def _perturbed_episode(plant: str, R_sign: float = 1.0):
    """L-VS with R fixed (the nominal model map, sign ``R_sign``), the law's pixel
    normalisation the nominal camera's, on a true plant perturbed as ``PLANTS[plant]``."""
    true = G.with_overrides(PLANTS[plant])
    nominal = model_map(G, form="atan", dims="planar")
    spec = dataclasses.replace(BASE, geometry=true, model=G, scenario=SCENARIOS["region-back"](true),
                               map=dataclasses.replace(nominal, R=R_sign * nominal.R))
    return run_episode(spec).metrics


@pytest.mark.parametrize("plant", list(PLANTS))
def test_lvs_converges_on_a_plant_its_map_was_not_computed_for(plant):
    """The paper's claim that L-VS needs no calibration: the same R servos plants whose
    links, head, baseline and focal length are off by up to 10 % / 20 mm (ground truth)."""
    _converged_within_bounds(_perturbed_episode(plant))


def test_the_perturbation_test_fails_on_a_broken_law():
    """The same test with R's sign flipped: the run must not converge (the test can fail)."""
    m = _perturbed_episode("all+", R_sign=-1.0)
    assert m["stop_reason"] != "converged"
    assert m["final_error_mm"] is None or m["final_error_mm"] > 2.0


def test_lvs_converges_with_cameras_turning_unmeasured(lvs):
    spec = dataclasses.replace(BASE, camera_turn=CameraTurn(5.0, 1.0, "opposite"),
                               loop=LoopConfig(max_time_s=10))
    ep = run_episode(spec)
    _converged_within_bounds(ep.metrics)
    # the cameras did turn (+-5 deg about the gaze) while the law was not told
    assert np.degrees(np.ptp(ep.log.truth_camera_angles[:, 0])) > 5.0
