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


def _servo_like(noise_frames=30):
    """The loop's tuning (lvs.runtime.perception.servo_smoother at 320 px, 30 Hz)."""
    return FeatureSmoother(n=4, sigma_z=0.05, sigma_a=3.0, v0_sigma=30.0, gate_floor=2.0, reacquire=2,
                           max_coast=10, noise_frames=noise_frames, noise_threshold=0.25)


@pytest.mark.parametrize("sigma", [0.4, 0.7, 1.0])
def test_measurement_noise_estimated_from_the_innovations(sigma):
    rng = np.random.default_rng(int(sigma * 100))
    t = np.arange(300, dtype=float)
    # a servo-like approach: an exponential settle of 60 px with a 1 s time constant
    truth = np.column_stack([100 + 60 * np.exp(-t / 30), 140 + 50 * np.exp(-t / 30),
                             80 - 40 * np.exp(-t / 30), 90 - 45 * np.exp(-t / 30)])
    z = truth + rng.normal(0, sigma, truth.shape)
    sm, fixed = _servo_like(), _servo_like(0)
    out, out_fixed, pred, pred_fixed, r = [], [], [], [], []
    for k in range(len(t)):
        pred.append(sm.predict_next() if k else z[0])
        pred_fixed.append(fixed.predict_next() if k else z[0])
        out.append(sm.update(z[k]))
        out_fixed.append(fixed.update(z[k]))
        assert sm.missed == 0, k  # noise alone is never rejected
        r.append(sm.r_estimate)
    # the truth's variance, to within a quarter (the median over the last 5 s), and R is it
    assert np.median(r[150:]) == pytest.approx(sigma ** 2, rel=0.25)
    assert sm.kf.R[0, 0] == sm.r_estimate
    def rms(a):
        return float(np.sqrt(np.mean((np.array(a)[150:] - truth[150:]) ** 2)))

    assert rms(out) < sigma and rms(out) <= rms(out_fixed)
    # the next frame's prediction (where the tracker's window goes): R = 0.05^2 extrapolates
    # the noise with the velocity it takes from it
    assert rms(pred) < 0.8 * rms(pred_fixed), (rms(pred), rms(pred_fixed))


def test_noise_free_features_keep_the_assumed_noise_and_a_real_miss_is_lost():
    t = np.arange(200, dtype=float)
    truth = np.column_stack([100 + 60 * np.exp(-t / 30), 140 - 50 * np.exp(-t / 20),
                             80 + 0.3 * t, 90 - 45 * np.exp(-t / 30)])
    sm = _servo_like()
    for k in range(len(t)):
        sm.update(truth[k] + 0.01 * np.sin(k))  # ~0.01 px: a supersampled measurement
    assert sm.kf.R[0, 0] == 0.05 ** 2  # below (2 sigma_z)^2: R stays the assumed one
    noisy = _servo_like()
    rng = np.random.default_rng(5)
    for k in range(len(t)):
        noisy.update(truth[k] + rng.normal(0, 0.8, 4))
    assert noisy.update(truth[-1] + [30.0, 0, 0, 0]) is not None and noisy.missed == 1  # an outlier
    with pytest.raises(SmootherLostError):
        for _ in range(11):  # an occluder: no measurement for 11 frames
            noisy.update(None)
