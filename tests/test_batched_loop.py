"""The batched loop on the kinematic plant against the loop of one episode.

Truth: ``tests/data/kinematic_reference.npz``, 20 seeded episodes recorded one by one by
``benchmarks/kinematic_reference.py`` on the loop before it carried a batch axis (noise,
latency, gaze, neck, camera turn, saturation, joint limits, an adaptive gain and angle
cameras among them). A batch of one must give each of them to the last digit, and a batch of
64 each of its 64 episodes exactly as they run alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from lvs.model.kinematics import forward
from lvs.servo.gaze import CameraTurn, GazeControl, NeckGaze
from lvs.servo.simulate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from kinematic_reference import CAM, FIELDS, G, episodes, simulate_kwargs, task_of  # noqa: E402

REF = np.load(Path(__file__).parent / "data" / "kinematic_reference.npz")


def _same(run, fields: dict, reason: str) -> list[str]:
    """Names of the fields (and the stop reason) where ``run`` differs from ``fields``."""
    out = [f for f, want in fields.items() if getattr(run, f).shape != want.shape
           or not np.array_equal(getattr(run, f), want, equal_nan=True)]
    return out + (["stop_reason"] if run.stop_reason != reason else [])


def test_batch_of_one_is_the_recorded_single_episode():
    """Each of the 20 recorded episodes, run as a batch of one (every signal with a leading
    axis of length 1), gives every joint, command, camera angle, neck angle, hand position and
    image error of the recording, and its stop reason; and so does the unbatched call."""
    for i, kw in enumerate(episodes()):
        want = {f: REF[f"{i}_{f}"] for f in FIELDS}
        reason = str(REF[f"{i}_stop_reason"])
        k = simulate_kwargs(kw)
        single = simulate(task_of(kw), **k)
        k.update(j_start=k["j_start"][None], target=k["target"][None], seed=[k["seed"]])
        (batched,) = simulate(task_of(kw), **k)
        assert _same(single, want, reason) == [], (i, "single")
        assert _same(batched, want, reason) == [], (i, "batch of one")
    assert {str(REF[f"{i}_stop_reason"]) for i in range(20)} == {"converged", "timeout"}


@pytest.mark.parametrize("variant", [0, 1])
def test_batch_of_64_is_64_single_runs(variant):
    """64 episodes at once equal the same 64 run one by one, to the last digit in joints (and
    every other field) and in stop reason: noise drawn per episode from its own seed, each
    episode stopping on its own rules while the others go on. Variant 0: gaze, joint limits,
    no noise (some converge, some time out); variant 1: noise, latency, saturation, the neck
    and an adaptive gain."""
    rng = np.random.default_rng(7 + variant)
    n = 64
    a = np.radians(np.c_[np.zeros(n), rng.uniform(20, 60, n), rng.uniform(60, 100, n)])
    b = np.radians(np.c_[np.zeros(n), rng.uniform(20, 60, n), rng.uniform(60, 100, n)])
    target = forward(b, G.Lu, G.Lf)
    kw = dict(vmax=0.8 if variant else None, limits=not variant, adaptive=bool(variant))

    def run(j, tg, seed):
        gaze = NeckGaze(GazeControl(CAM)) if variant else GazeControl(CAM)
        return simulate(task_of(kw), G, j, tg, camera=CAM, gaze=gaze, neck=bool(variant),
                        turn=CameraTurn(2.0, 0.5) if variant else None, max_time=4.0,
                        tol_px=0.05 if variant else 0.01, planar=not variant,
                        noise_px=0.2 if variant else 0.0, latency_frames=2 if variant else 0, seed=seed)

    batch = run(a, target, 100 + np.arange(n))
    reasons = set()
    for i in range(n):
        single = run(a[i], target[i], 100 + i)
        fields = {f: getattr(single, f) for f in (*FIELDS, "t")}
        assert _same(batch[i], fields, single.stop_reason) == [], i
        reasons.add(single.stop_reason)
    if not variant:
        assert reasons == {"converged", "timeout"}  # episodes stop at different periods


def test_attraction_basin_batched_equals_one_by_one():
    """The simulated basin of Sec 4 from a coarse start grid: every start's convergence, and
    whether it stayed in the movable area, the same as a batch and one by one."""
    from lvs.calibration.design import model_fit
    from lvs.studies.stability import _simulate_basin, parse_movable

    R = model_fit(G, 2.0).R
    lower, upper = np.array(G.joint_lower), np.array(G.joint_upper)
    b1, b2 = np.arange(lower[1], upper[1] + 1e-9, np.radians(20)), np.arange(lower[2], upper[2] + 1e-9,
                                                                             np.radians(20))
    starts = np.stack(np.meshgrid([0.0], b1, b2, indexing="ij"), axis=-1).reshape(-1, 3)
    args = (starts, G, R, np.radians([0.0, 40.0, 80.0]), parse_movable("j2>=30"), 1.5, 1 / 30, 6.0)
    batched, single = _simulate_basin(*args, batch=True), _simulate_basin(*args, batch=False)
    assert np.array_equal(batched[0], single[0]) and np.array_equal(batched[1], single[1])
    assert 0 < batched[0].sum() < len(starts)  # some starts converge within 6 s, some do not


def test_kinematic_sweep_batched_rows_equal_one_by_one(tmp_path):
    """lvs sweep --plant kinematic: the rows of a batch (pairs and noise drawn per episode)
    equal those of each episode run alone but for the timing columns, and converged episodes
    end near the target (the plant's ground truth): within 1 mm plus 10 mm per pixel of the
    episode's feature noise (no smoother between the noisy centres and the law)."""
    from lvs.studies.sweep import TIMING_COLUMNS, load_table, run_sweep

    kw = dict(episodes=12, workers=1, vary=("pair", "noise"), plant="kinematic", max_time_s=8.0)
    run_sweep(tmp_path / "a", **kw)
    run_sweep(tmp_path / "b", batch_loop=False, **kw)
    a, b = (load_table(tmp_path / x / "episodes.csv") for x in "ab")
    strip = [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in a + b]
    assert strip[:12] == strip[12:]
    assert all(float(r["final_error_mm"]) < 1.0 + 10 * float(r["noise_px"])
               for r in a if r["converged"] == "1")
    assert sum(r["converged"] == "1" for r in a) >= 6
