"""lvs bench: the keys the issue names, consistent ratios, accuracies against ground truth."""

from __future__ import annotations

import json

import numpy as np

from lvs.cli import main
from lvs.studies.bench import bench_fit, bench_resolution
from lvs.vision import synthetic as syn
from lvs.vision.simpleblob import SimpleBlobCentres

KEYS = ("render_pair_ms", "loop_step_ms", "loop_over_render", "realtime_factor", "realtime_factor_windows",
        "realtime_factor_default", "realtime_factor_windows_tiny", "realtime_factor_default_tiny",
        "tracker_window_ms", "tracker_full_ms", "simpleblob_ms",
        "tracker_rms_px", "simpleblob_rms_px")


def test_simpleblob_baseline_finds_a_synthetic_disc_and_annulus():
    size = (160, 120)
    img = syn.compose(size, (255, 255, 255), [(syn.disc(size, (40.3, 60.7), 6.0), (255, 0, 0)),
                                              (syn.annulus(size, (110.2, 50.4), 10, 14), (0, 255, 0))])
    img = syn.to_uint8(img)
    (c,) = SimpleBlobCentres("hand")(img)
    np.testing.assert_allclose(c, (40.3, 60.7), atol=0.3)
    c = SimpleBlobCentres("target")(img)
    assert len(c) >= 1
    nearest = c[np.argmin(np.linalg.norm(c - (110.2, 50.4), axis=1))]
    np.testing.assert_allclose(nearest, (110.2, 50.4), atol=0.3)


def test_bench_resolution_keys_and_accuracy():
    row = bench_resolution((160, 120), episode_time_s=0.3, repeats=2, track_frames=4)
    for k in KEYS:
        assert np.isfinite(row[k]) and row[k] > 0, k
    assert abs(row["loop_over_render"] - row["loop_step_ms"] / row["render_pair_ms"]) < 1e-3
    assert row["tracker_rms_px"] < 0.3 and row["tracker_full_rms_px"] < 0.3  # vs true projections
    assert row["simpleblob_found"] > 0.9


def test_fit_timing_keyed_by_sample_count(capsys):
    ms = bench_fit((1000, 3000))
    assert list(ms) == ["1000", "3000"] and all(v > 0 for v in ms.values())
    assert main(["bench", "--resolution", "10x10"]) == 2
    assert "WxH" not in capsys.readouterr().out
    json.dumps(ms)
