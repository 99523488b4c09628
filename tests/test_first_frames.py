"""The first windows of a moving arm hold the hand (issue 12: before, the window of frame 1
was centred on a zero-velocity prediction while the arm started moving, and the hand went
unmeasured there in nearly every windowed run). Truth: the tracker measured the hand."""

import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS


@pytest.mark.parametrize("resolution", ["320x240", "640x480"])
def test_hand_measured_in_every_one_of_the_first_10_frames(resolution):
    g = Geometry().with_overrides([f"resolution={resolution}"])
    ep = run_episode(EpisodeSpec(geometry=g, scenario=SCENARIOS["region"](g),
                                 loop=LoopConfig(max_time_s=0.4)))
    assert len(ep.log.t) == 13
    assert ep.log.hand_valid[:10].all(), np.flatnonzero(~ep.log.hand_valid[:10])
    # and the arm did move fast in them: several pixels a frame in the left image
    assert np.max(np.abs(np.diff(ep.log.truth_hand_px[:10, 0]))) > 3.0


def test_the_lowest_documented_resolution_converges():
    """The bottom of the range the help states (240x180): the run reaches the target, by the
    simulator's ground truth (final 3-D error of the hand)."""
    g = Geometry().with_overrides(["resolution=240x180"])
    m = run_episode(EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g))).metrics
    assert m["converged"] and m["final_error_mm"] < 1.0
