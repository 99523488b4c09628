"""lvs bench: the keys the issue names, its ratios on stage times set by hand, accuracies against
ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lvs.cli import main
from lvs.studies.bench import _loop_numbers, bench_fit, bench_resolution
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
    assert row["tracker_rms_px"] < 0.3 and row["tracker_full_rms_px"] < 0.3  # vs true projections
    assert row["simpleblob_found"] > 0.9


def test_loop_numbers_from_stage_times_set_by_hand():
    """A full-frame episode of 400 periods in 2 s of wall time, 4 ms of them rendering, 6 ms of CPU
    a period of which 3 ms render, at a 30 ms control period; windows at 10 and 15 ms of CPU."""
    full = ({"time_ms_per_frame": {"render": 4.0, "track": 0.5}, "wall_time_s": 2.0, "steps": 400,
             "realtime_factor": 6.0}, 6.0, 3.0)
    windows, default = ({"realtime_factor": 20.0}, 10.0, 1.0), ({"realtime_factor": 12.0}, 15.0, 1.0)
    tiny = ({"realtime_factor": 8.0}, 99.0, 1.0), ({"realtime_factor": 4.0}, 99.0, 1.0)
    row = _loop_numbers(full, windows, default, *tiny, frame_dt_s=0.03)
    assert row["loop_step_ms"] == 5.0 and row["loop_over_render"] == 1.25
    assert row["render_pair_ms"] == 4.0 and row["loop_breakdown_ms"] == {"render": 4.0, "track": 0.5}
    assert row["loop_step_cpu_ms"] == 6.0 and row["render_pair_cpu_ms"] == 3.0
    assert row["loop_over_render_cpu"] == 2.0
    cpu = [row[f"realtime_factor{k}_cpu"] for k in ("", "_windows", "_default")]
    assert cpu == pytest.approx([5.0, 3.0, 2.0], rel=1e-12)
    keys = ("", "_windows", "_default", "_windows_tiny", "_default_tiny")
    assert [row["realtime_factor" + k] for k in keys] == [6.0, 20.0, 12.0, 8.0, 4.0]


def test_fit_timing_keyed_by_sample_count(capsys):
    ms = bench_fit((1000, 3000))
    assert list(ms) == ["1000", "3000"] and all(v > 0 for v in ms.values())
    assert main(["bench", "--resolution", "10x10"]) == 2
    assert "WxH" not in capsys.readouterr().out
    json.dumps(ms)
