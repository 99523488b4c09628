"""Issue 5's Done-when claims that are cheap enough for the default suite (region-back pair,
~5 s of simulated time each): every figure is the simulator's ground truth."""

import dataclasses

import numpy as np
import pytest

from plant.geometry import Geometry
from servo.episode import EpisodeSpec, run_episode
from servo.gaze import CameraTurn
from servo.laws import Miscalibration
from servo.loop import LoopConfig
from servo.scenarios import SCENARIOS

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


def test_lvs_ignores_what_cvs_believes_wrongly(lvs):
    wrong = Miscalibration(baseline_pct=10.0, camera_angle=(0.035, 0.035, 0.0), link_pct=5.0)
    m = run_episode(dataclasses.replace(BASE, miscalibration=wrong)).metrics
    _converged_within_bounds(m)
    assert abs(m["final_error_mm"] - lvs["final_error_mm"]) <= 0.2


def test_lvs_converges_with_cameras_turning_unmeasured(lvs):
    spec = dataclasses.replace(BASE, camera_turn=CameraTurn(5.0, 1.0, "opposite"),
                               loop=LoopConfig(max_time_s=10))
    ep = run_episode(spec)
    _converged_within_bounds(ep.metrics)
    # the cameras did turn (+-5 deg about the gaze) while the law was not told
    assert np.degrees(np.ptp(ep.log.truth_camera_angles[:, 0])) > 5.0
