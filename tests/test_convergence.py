"""lvs.servo.stop.SettledError: converged when the error has settled within what noisy features
resolve, and not before (synthetic error sequences with a known offset)."""

from __future__ import annotations

import numpy as np
import pytest

from lvs.servo.stop import SettledError, image_error_px, servo_error


class _P:
    def __init__(self, raw, smooth) -> None:
        self.raw, self.smooth = raw, smooth


def _first_stop(offset_px, noise_px, frames=300, decay_from=0.0, seed=0):
    """Frame at which the test fires on hand - target = offset (+ a decaying start) + noise."""
    rng = np.random.default_rng(seed)
    test = SettledError(0.02, frames=60, z=3.0, planar=True)
    for k in range(frames):
        d = offset_px + decay_from * np.exp(-k / 30.0)
        hand = np.array([d, -d, 0.0, 0.0]) + rng.normal(0, noise_px, 4)
        target = rng.normal(0, noise_px, 4)
        I = np.stack([hand, target])
        if test.update(float("nan"), _P(I, I)):
            return k
    return None


@pytest.mark.parametrize("noise", [0.0, 0.1, 0.4])
def test_at_the_target_it_converges_after_one_window_whatever_the_noise(noise):
    assert _first_stop(0.0, noise) == 59


@pytest.mark.parametrize("noise", [0.1, 0.4])
def test_a_resolvable_offset_never_converges(noise):
    # 5 standard errors of the window's mean away: the noise cannot hide it
    se = noise * np.sqrt(2) / np.sqrt(60)
    assert _first_stop(0.02 + 5 * se, noise) is None


def test_without_noise_it_is_the_threshold_held_over_the_window():
    assert _first_stop(0.015, 0.0) == 59
    assert _first_stop(0.025, 0.0) is None


def test_a_decaying_error_converges_only_once_settled():
    k = _first_stop(0.0, 0.2, decay_from=20.0)  # 20 px falling with a 1 s time constant
    assert k is not None and 20.0 * np.exp(-(k - 59) / 30.0) < 1.0


def test_reset_forgets_the_window():
    t = SettledError(frames=3)
    I = np.zeros((2, 4))
    assert [t.update(0.0, _P(I, I)) for _ in range(3)] == [False, False, True]
    t.reset()
    assert t.update(0.0, _P(I, I)) is False


def test_one_periods_errors_by_numbers_equal_the_array_rule():
    """servo_error and image_error_px of one (2, 4) period work on numbers; they equal the
    array arithmetic (d = hand - target; |du^L|, |du^R| and |(dv^L + dv^R)/2|; NaN in, NaN out)
    bit for bit, and image_error_px of a stack of periods (its array path) row by row."""
    rng = np.random.default_rng(5)
    I = rng.normal(0.0, 100.0, (2000, 2, 4))
    I[::7, 1, 2] = np.nan
    I[::11, 0, 0] = np.nan
    for planar in (True, False):
        d = I[:, 0] - I[:, 1]
        signed = d[:, :2] if planar else np.concatenate([d[:, :2], 0.5 * (d[:, 2:3] + d[:, 3:4])], axis=1)
        err = np.abs(signed).max(axis=1)
        assert np.array_equal(np.array([servo_error(x, planar) for x in I]), signed, equal_nan=True)
        assert np.array_equal(np.array([image_error_px(x, planar) for x in I]), err, equal_nan=True)
        assert np.array_equal(image_error_px(I, planar), err, equal_nan=True)
        assert np.isnan(err).sum() == (np.isnan(I[:, :, :2]).any(axis=(1, 2)) if planar
                                       else np.isnan(I).any(axis=(1, 2))).sum() > 0
