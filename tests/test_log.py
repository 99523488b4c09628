"""The run log: round trips, what numpy alone reads, every bad file, a killed writer."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.runtime.log import FIELDS, SCHEMA_VERSION, LogError, RunLogWriter, load_log

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def frame(k: int, rng: np.random.Generator) -> dict:
    valid = k % 7 != 3
    feat = rng.uniform(0, 300, 4) if valid else np.full(4, np.nan)
    return dict(t=k / 30, joints=rng.normal(size=3), joint_velocity_cmd=rng.normal(size=3),
                camera_angles=None if k % 5 == 0 else rng.normal(size=3),
                hand_raw=feat, hand_smooth=feat + 0.5, target_raw=rng.uniform(0, 300, 4),
                target_smooth=rng.uniform(0, 300, 4), hand_valid=valid, target_valid=True,
                cameras_moving=k % 11 == 0, truth_hand=rng.normal(size=3))


def write(path, n=50, seed=0, **kw):
    rng = np.random.default_rng(seed)
    frames = [frame(k, rng) for k in range(n)]
    with RunLogWriter(path, kind="record", geometry=G, camera=CAM, seed=seed,
                      extra={"motion": "grid"}, **kw) as w:
        for f in frames:
            w.append(**f)
    return frames


def test_round_trip(tmp_path):
    path = tmp_path / "run.npz"
    frames = write(path)
    log = load_log(path)
    assert len(log) == 50
    for name in ("t", "joints", "joint_velocity_cmd", "hand_raw", "target_smooth", "truth_hand"):
        np.testing.assert_array_equal(log.data[name], np.array([f[name] for f in frames], dtype=float))
    np.testing.assert_array_equal(log.hand_valid, [f["hand_valid"] for f in frames])
    assert log.hand_valid.dtype == bool
    assert np.isnan(log.camera_angles[0]).all() and np.isfinite(log.camera_angles[1]).all()
    assert np.isnan(log.truth_joints).all()  # not given: NaN, not zero
    assert log.meta["schema_version"] == SCHEMA_VERSION and log.meta["kind"] == "record"
    assert log.meta["geometry"] == G.to_cli_dict()
    assert log.camera == CAM
    assert log.meta["seed"] == 0 and log.meta["extra"] == {"motion": "grid"}


def test_numpy_alone_reads_it(tmp_path):
    path = tmp_path / "run.npz"
    write(path, n=5)
    with np.load(path, allow_pickle=False) as d:
        meta = json.loads(str(d["meta"]))
        assert set(d.files) == set(FIELDS) | {"meta"}
        assert d["joints"].shape == (5, 3) and d["hand_raw"].shape == (5, 4)
    assert meta["camera"]["px"] == pytest.approx(CAM.px)


def test_writer_file_exists_and_reads_before_first_flush(tmp_path):
    path = tmp_path / "run.npz"
    w = RunLogWriter(path, kind="servo", geometry=G, camera=CAM, flush_interval_s=1e9)
    assert len(load_log(path)) == 0          # written at once, with zero frames
    w.append(**frame(0, np.random.default_rng(0)))
    assert len(load_log(path)) == 0          # not yet rewritten
    w.close()
    assert len(load_log(path)) == 1
    with pytest.raises(LogError, match="after close"):
        w.append(**frame(1, np.random.default_rng(0)))


@pytest.mark.parametrize("change, message", [
    ({"joints": np.zeros(2)}, "shape"),
    ({"joints": [0.0, np.nan, 0.0]}, "NaN"),
    ({"hand_raw": [1.0, np.inf, 1.0, 1.0]}, "inf"),
    ({"hand_raw": [1.0, np.nan, 1.0, 1.0], "hand_valid": True}, "hand_valid is True"),
    ({"bogus": 1.0}, "unknown field"),
    ({"t": None}, "lacks required field 't'"),
])
def test_writer_refuses_bad_frames(tmp_path, change, message):
    w = RunLogWriter(tmp_path / "run.npz", kind="record", geometry=G, camera=CAM)
    f = frame(1, np.random.default_rng(0))
    f.update(change)
    with pytest.raises(LogError, match=message):
        w.append(**f)


def test_writer_refuses_time_going_back_and_bad_kind(tmp_path):
    w = RunLogWriter(tmp_path / "run.npz", kind="record", geometry=G, camera=CAM)
    rng = np.random.default_rng(0)
    w.append(**frame(5, rng))
    with pytest.raises(LogError, match="before the previous frame"):
        w.append(**frame(4, rng))
    with pytest.raises(LogError, match="kind"):
        RunLogWriter(tmp_path / "x.npz", kind="replay", geometry=G, camera=CAM)


def _rewrite(src, dst, changes=None, **arrays):
    """Copy log src to dst with the metadata replaced by ``changes`` and some arrays replaced
    (or removed when None)."""
    with np.load(src, allow_pickle=False) as d:
        content = {k: d[k] for k in d.files}
    if changes is not None:
        content["meta"] = np.array(json.dumps(changes))
    for k, v in arrays.items():
        if v is None:
            content.pop(k)
        else:
            content[k] = v
    np.savez(dst, **content)


@pytest.fixture
def good(tmp_path):
    path = tmp_path / "good.npz"
    write(path, n=20)
    return path


def test_bad_files(tmp_path, good):
    meta = load_log(good).meta
    n = 20
    cases = {}
    (tmp_path / "empty.npz").write_bytes(b"")
    cases["empty.npz"] = "file is empty"
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    cases["trunc.npz"] = "truncated or corrupt"
    (tmp_path / "junk.npz").write_bytes(bytes(range(256)) * 10)
    cases["junk.npz"] = "truncated or corrupt"
    np.save(tmp_path / "single.npy", np.zeros(3))
    cases["single.npy"] = "single .npy array"
    _rewrite(good, tmp_path / "v99.npz", {**meta, "schema_version": 99})
    cases["v99.npz"] = "schema version 99"
    _rewrite(good, tmp_path / "nometa.npz", meta=None)
    cases["nometa.npz"] = "no 'meta' entry"
    _rewrite(good, tmp_path / "nojoints.npz", joints=None)
    cases["nojoints.npz"] = "lacks field"
    _rewrite(good, tmp_path / "shape.npz", joints=np.zeros((n, 2)))
    cases["shape.npz"] = "shape"
    _rewrite(good, tmp_path / "short.npz", t=np.arange(n - 1) / 30.0)
    cases["short.npz"] = "shape"
    j = np.zeros((n, 3))
    j[4, 1] = np.nan
    _rewrite(good, tmp_path / "nan.npz", joints=j)
    cases["nan.npz"] = "NaN"
    f = np.ones((n, 4))
    f[2, 0] = np.inf
    _rewrite(good, tmp_path / "inf.npz", target_raw=f)
    cases["inf.npz"] = "inf"
    _rewrite(good, tmp_path / "dtype.npz", hand_valid=np.ones(n))
    cases["dtype.npz"] = "dtype"
    _rewrite(good, tmp_path / "back.npz", t=np.arange(n)[::-1] / 30.0)
    cases["back.npz"] = "backwards"
    _rewrite(good, tmp_path / "cam.npz", {**meta, "camera": {**meta["camera"], "px": -1}})
    cases["cam.npz"] = "positive"
    _rewrite(good, tmp_path / "badjson.npz", meta=np.array("{not json"))
    cases["badjson.npz"] = "not valid JSON"
    _rewrite(good, tmp_path / "pickled.npz", joints=np.array([{"a": 1}] * n, dtype=object))
    cases["pickled.npz"] = "pickled"
    cases["missing.npz"] = "no such file"
    for name, message in cases.items():
        with pytest.raises(LogError, match=message) as info:
            load_log(tmp_path / name)
        assert "\n" not in str(info.value), name


KILLED_WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    sys.path.insert(0, {root!r})
    from lvs.runtime.log import RunLogWriter
    from lvs.model.geometry import Geometry
    from lvs.model.camera import CameraParameters
    g = Geometry()
    cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    w = RunLogWriter(sys.argv[1], kind="record", geometry=g, camera=cam, flush_interval_s=0.1)
    k = 0
    while True:
        w.append(t=k / 30, joints=[0.0, k * 1e-3, 1.0], joint_velocity_cmd=np.zeros(3),
                 hand_raw=np.full(4, float(k)), hand_smooth=np.full(4, float(k)),
                 target_raw=np.full(4, np.nan), target_smooth=np.full(4, np.nan),
                 hand_valid=True, target_valid=False, cameras_moving=False)
        k += 1
        if k == 20:
            print("running", flush=True)
        time.sleep(0.002)
""")


def test_killed_writer_leaves_a_readable_log(tmp_path):
    path = tmp_path / "killed.npz"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER.format(root=ROOT), str(path)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "running"
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # wait for a few rewrites, then kill mid-run
            try:
                if len(load_log(path)) >= 100:
                    break
            except LogError:
                pass  # a reader may race the very first write; never the later ones
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = load_log(path)
    n = len(log)
    assert n >= 100
    k = np.arange(n)
    np.testing.assert_array_equal(log.t, k / 30)      # every frame up to the last rewrite
    np.testing.assert_array_equal(log.hand_raw[:, 0], k)


def test_a_version_1_log_still_reads_with_the_later_fields_unknown(tmp_path):
    good = tmp_path / "good.npz"
    write(good, n=6)
    with np.load(good, allow_pickle=False) as d:
        meta = json.loads(str(d["meta"]))
    added = ("marker_state", "blob_state", "window_px", "predicted_px", "occluder_position",
             "distractor_position")
    _rewrite(good, tmp_path / "v1.npz", {**meta, "schema_version": 1}, **dict.fromkeys(added))
    log = load_log(tmp_path / "v1.npz")
    assert log.marker_state.shape == (6, 2) and (log.marker_state == -1).all()
    assert log.window_px.shape == (6, 2, 2, 5) and np.isnan(log.window_px).all()
    np.testing.assert_array_equal(log.hand_raw, load_log(good).hand_raw)
    # a version-2 log must hold them
    _rewrite(good, tmp_path / "v2.npz", None, marker_state=None)
    with pytest.raises(LogError, match="lacks field.*marker_state"):
        load_log(tmp_path / "v2.npz")


def test_every_field_round_trips_past_the_buffers_growth(tmp_path):
    """200 frames (the writer starts with room for 64 and grows twice), every field given
    with its own numbers: each reads back exactly, in its shape (the float fields share one
    row per frame inside the writer)."""
    rng = np.random.default_rng(5)
    frames = []
    for k in range(200):
        f = {name: (rng.normal(size=spec.shape) if spec.shape else float(rng.normal()))
             for name, spec in FIELDS.items() if spec.dtype is float}
        f.update(t=k / 30, hand_valid=True, target_valid=bool(k % 2), cameras_moving=k % 3 == 0,
                 marker_state=rng.integers(0, 3, 2), blob_state=rng.integers(0, 4, (2, 2)))
        frames.append(f)
    with RunLogWriter(tmp_path / "run.npz", kind="servo", geometry=G, camera=CAM) as w:
        for f in frames:
            w.append(**f)
    log = load_log(tmp_path / "run.npz")
    assert len(log) == 200
    for name, spec in FIELDS.items():
        want = np.array([f[name] for f in frames])
        assert log.data[name].shape == (200, *spec.shape)
        np.testing.assert_array_equal(log.data[name], want, err_msg=name)
