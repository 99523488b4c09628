"""Smoother: noise reduction, lag, outlier gating, coasting and declared loss, RTS."""

import numpy as np
import pytest

from lvs.vision.blob import FeatureLostError
from lvs.vision.smoother import FeatureSmoother, SmootherLostError, rts_smooth

T = 600


def _ramp(rng, sigma=0.5):
    t = np.arange(T, dtype=float)
    truth = np.column_stack([20 + t, 200 - t, 60 + 0.6 * t, 100 - 0.8 * t])  # 1 px/frame
    return truth, truth + rng.normal(0, sigma, truth.shape)


def test_noise_halved_with_at_most_one_frame_of_lag():
    truth, z = _ramp(np.random.default_rng(20))
    sm = FeatureSmoother(n=4, sigma_z=0.5)
    est = np.array([sm.update(zi) for zi in z])
    settle = 60
    raw = np.sqrt(((z - truth)[settle:] ** 2).mean())
    err = (est - truth)[settle:]
    assert np.sqrt((err ** 2).mean()) <= 0.5 * raw
    speed = np.array([1.0, -1.0, 0.6, -0.8])
    lag_frames = -(err.mean(axis=0) / speed)  # a lag of L frames leaves the estimate L * speed behind
    assert np.abs(lag_frames).max() <= 1.0


def test_twenty_px_outlier_is_rejected():
    truth, z = _ramp(np.random.default_rng(21))
    sm = FeatureSmoother(n=4)
    for zi in z[:100]:
        sm.update(zi)
    bad = z[100].copy()
    bad[1] += 20.0
    x = sm.update(bad)
    assert sm.rejected == 1 and sm.coasting
    assert np.abs(x - truth[100]).max() < 1.0
    sm.update(z[101])
    assert not sm.coasting


def test_five_missed_frames_coasted_then_loss_declared():
    truth, z = _ramp(np.random.default_rng(22))
    sm = FeatureSmoother(n=4, max_coast=5)
    for zi in z[:100]:
        sm.update(zi)
    for k in range(5):
        x = sm.update(None)
        assert sm.coasting and np.abs(x - truth[100 + k]).max() < 1.0
    with pytest.raises(SmootherLostError):
        sm.update(None)
    assert sm.lost and isinstance(SmootherLostError("x"), FeatureLostError)
    sm.reset()
    assert np.allclose(sm.update(z[0]), z[0])


def test_missing_coordinate_is_a_missed_frame_and_first_frame_needs_a_measurement():
    sm = FeatureSmoother(n=4)
    with pytest.raises(FeatureLostError):
        sm.update(None)
    sm.update([1.0, 2.0, 3.0, 4.0])
    sm.update([1.0, np.nan, 3.0, 4.0])
    assert sm.missed == 1


def test_rts_smoother_beats_the_filter_and_bridges_gaps():
    truth, z = _ramp(np.random.default_rng(23))
    z[200:205] = np.nan
    sm = FeatureSmoother(n=4)
    est = np.array([sm.update(zi) for zi in z])
    smooth = rts_smooth(z)
    e_f = np.sqrt(((est - truth)[60:] ** 2).mean())
    e_s = np.sqrt(((smooth - truth)[60:] ** 2).mean())
    assert e_s < 0.7 * e_f
    assert np.abs(smooth[200:205] - truth[200:205]).max() < 0.5


def test_predict_first_is_the_same_frame_as_update_alone():
    """predict() makes the frame's prior once (F x, F P F^T + Q, from the posterior before
    it); the update after it fuses into that prior and gives exactly what update alone gives,
    outliers and missed frames included; a second predict() changes nothing."""
    truth, z = _ramp(np.random.default_rng(23))
    z[150, 2] += 40.0   # rejected
    z[200] = np.nan     # missed
    alone, first = FeatureSmoother(n=4), FeatureSmoother(n=4)
    for zi in z[:300]:
        before_x, before_P = first.kf.x.copy(), first.kf.P.copy()
        first.predict()
        if first.initialised:
            F, Q = first.kf.F, first.kf.Q
            assert np.array_equal(first.kf.P, F @ before_P @ F.T + Q)
            assert np.array_equal(first.predict_next(), (F @ before_x)[:4, 0])
            first.predict()
            assert np.array_equal(first.kf.P, F @ before_P @ F.T + Q)
            assert first.gate_distance(zi) == alone.gate_distance(zi) or np.isnan(zi).any()
        assert np.array_equal(first.update(zi), alone.update(zi))
        assert np.array_equal(first.kf.P, alone.kf.P)
    assert first.rejected == alone.rejected == 1


def test_the_gate_accepts_by_its_bound_exactly_as_by_the_solve():
    """A measurement whose |y|^2 is below half the gate times (gate_floor^2 + sigma_z^2) is
    accepted without solving S; the smoother then gives exactly what one that always solves
    gives, over jumps from well inside to well outside the gate, and last_d2 is the solved
    distance whenever it is read."""
    rng = np.random.default_rng(24)
    truth, z = _ramp(rng)
    z[:, 1] += rng.uniform(0, 25, T) * (rng.random(T) < 0.15)  # one-frame jumps
    fast, solving = FeatureSmoother(n=4, max_coast=T), FeatureSmoother(n=4, max_coast=T)
    solving._surely_inside = 0.0
    assert fast._surely_inside > 0
    shortcut = 0
    for zi in z:
        assert np.array_equal(fast.update(zi), solving.update(zi))
        shortcut += fast._last_d2 is None and fast._gate_terms is not None
        assert fast.last_d2 == solving.last_d2
    assert fast.rejected == solving.rejected > 10 and shortcut > 100
