"""ROS 2 bags: a recording written as a bag gives the run log's R; a bag of another writer too.

The truth for R is ``lvs calibrate`` on the same recording's ``run.npz`` (the same frames,
joints and tracker); the third-party bag is written here with rosbags' own ``Writer`` and
typestore (a sqlite3 rosbag2 directory): other topic names, ``bgr8`` and JPEG-90 images,
joint states at 100 Hz with +-2 ms jitter and shuffled names, 3 ms between the eyes.
"""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pytest

from lvs.cli import main
from lvs.runtime.log import load_log

needs_ros = pytest.mark.skipif(importlib.util.find_spec("rosbags") is None,
                               reason="rosbags not installed (pip install '.[ros]')")

TOPICS = ["--left", "/lvs/left/image/compressed", "--right", "/lvs/right/image/compressed",
          "--joints", "/lvs/joint_states"]
CAMS = ["--camera-joints", "alpha_L,alpha_R,alpha_D"]


def _row_error(R, ref):
    """Largest entry difference relative to its row's largest entry (rows of ref not zero)."""
    R, ref = np.asarray(R), np.asarray(ref)
    rows = np.abs(ref).max(axis=1) > 0
    return float(np.max(np.abs(R - ref)[rows] / np.abs(ref[rows]).max(axis=1, keepdims=True)))


def _R(path):
    with open(path) as f:
        return np.array(json.load(f)["R"])


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The default recording (44 waypoints, 874 periods) as run.npz and rec.mcap, and the
    R that lvs calibrate finds from the run log."""
    d = tmp_path_factory.mktemp("bag")
    assert main(["record", "--out", str(d / "rec.npz"), "--bag", str(d / "rec.mcap"),
                 "--quiet"]) == 0
    assert main(["calibrate", str(d / "rec.npz"), "--out", str(d / "npz.json")]) == 0
    return d, _R(d / "npz.json")


@pytest.mark.slow
@needs_ros
def test_recorded_bag_gives_the_run_logs_R(recording, capsys):
    d, R_log = recording
    assert main(["calibrate", str(d / "rec.mcap"), *TOPICS, *CAMS, "--out", str(d / "bag.json")]) == 0
    out = capsys.readouterr().out
    n = len(load_log(str(d / "rec.npz")))
    assert f"bag: {n} pairs used, 0 dropped for skew" in out
    assert "intrinsics from /lvs/left/camera_info" in out
    assert _row_error(_R(d / "bag.json"), R_log) < 0.005


def _third_party(d, rec_npz, rec_mcap, out):
    """The recording rewritten by rosbags' own Writer as another robot's bag would be."""
    import cv2
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    log = load_log(str(rec_npz))
    images = {"left": [], "right": []}
    with Reader(rec_mcap) as r:
        conns = [c for c in r.connections if c.topic.endswith("image/compressed")]
        for c, _, raw in r.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, c.msgtype)
            eye = "left" if "/left/" in c.topic else "right"
            images[eye].append(cv2.imdecode(msg.data, cv2.IMREAD_COLOR))
    info = None
    with Reader(rec_mcap) as r:
        conns = [c for c in r.connections if c.topic == "/lvs/left/camera_info"]
        for c, _, raw in r.messages(connections=conns):
            info = ts.deserialize_cdr(raw, c.msgtype)
            break
    t0 = 1_700_000_000 * 10**9  # an epoch stamp, as a robot's clock gives

    def header(ns, frame):
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    rng = np.random.default_rng(7)
    with Writer(out, version=8) as w:
        cl = w.add_connection("/stereo/left/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        cr = w.add_connection("/stereo/right/image_raw/compressed", "sensor_msgs/msg/CompressedImage",
                              typestore=ts)
        ci = w.add_connection("/stereo/left/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts)
        cj = w.add_connection("/robot/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k, t in enumerate(log.t):
            ns = t0 + int(round(t * 1e9))
            bgr = images["left"][k]
            left = T["sensor_msgs/msg/Image"](header=header(ns, "left"), height=bgr.shape[0],
                                              width=bgr.shape[1], encoding="bgr8", is_bigendian=0,
                                              step=3 * bgr.shape[1], data=bgr.reshape(-1))
            w.write(cl, ns, ts.serialize_cdr(left, "sensor_msgs/msg/Image"))
            info.header = header(ns, "left")
            w.write(ci, ns, ts.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
            ok, jpg = cv2.imencode(".jpg", images["right"][k], [cv2.IMWRITE_JPEG_QUALITY, 90])
            nr = ns + 3_000_000  # 3 ms after the left
            right = T["sensor_msgs/msg/CompressedImage"](header=header(nr, "right"), format="jpeg",
                                                         data=jpg.reshape(-1))
            w.write(cr, nr, ts.serialize_cdr(right, "sensor_msgs/msg/CompressedImage"))
        names = ["shoulder_yaw", "shoulder_pitch", "elbow", "pan_left", "pan_right", "tilt", "gripper"]
        q = np.column_stack([log.joints, log.camera_angles, np.zeros(len(log))])
        for i in range(int(log.t[-1] * 100) + 1):
            t = i * 0.01 + rng.uniform(-0.002, 0.002)
            pos = [float(np.interp(t, log.t, q[:, c])) for c in range(len(names))]
            order = rng.permutation(len(names))
            ns = t0 + int(round(t * 1e9))
            js = T["sensor_msgs/msg/JointState"](header=header(ns, ""), name=[names[o] for o in order],
                                                 position=np.array([pos[o] for o in order]),
                                                 velocity=np.zeros(0), effort=np.zeros(0))
            w.write(cj, ns, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))
    return out


THIRD = ["--left", "/stereo/left/image_raw", "--right", "/stereo/right/image_raw/compressed",
         "--joints", "/robot/joint_states", "--arm-joints", "shoulder_yaw,shoulder_pitch,elbow",
         "--camera-joints", "pan_left,pan_right,tilt"]


@pytest.mark.slow
@needs_ros
def test_third_party_bag_gives_R_within_2_percent_and_skew_is_counted(recording, capsys):
    d, R_log = recording
    bag = _third_party(d, d / "rec.npz", d / "rec.mcap", d / "other_bag")
    n = len(load_log(str(d / "rec.npz")))
    assert main(["calibrate", str(bag), *THIRD, "--out", str(d / "other.json")]) == 0
    out = capsys.readouterr().out
    assert "intrinsics from /stereo/left/camera_info" in out
    used = int(out.split("bag: ")[1].split(" pairs")[0])
    assert used >= n - 1  # the last pair may fall after the last joint state
    assert _row_error(_R(d / "other.json"), R_log) < 0.02
    # a tighter skew bound: every pair is 3 ms apart, each is dropped and counted
    assert main(["calibrate", str(bag), *THIRD, "--max-skew-ms", "1", "--out", str(d / "tight.json")]) == 2
    captured = capsys.readouterr()
    assert f"bag: 0 pairs used, {n} dropped for skew (> 1 ms)" in captured.out
    assert len(captured.err.strip().splitlines()) == 1 and "raise --max-skew-ms" in captured.err
    assert not (d / "tight.json").exists()


@pytest.mark.slow
@needs_ros
def test_a_missing_topic_names_the_topics_the_bag_has(recording, capsys):
    d, _ = recording
    code = main(["calibrate", str(d / "rec.mcap"), "--left", "/camera/left", "--right",
                 "/lvs/right/image/compressed", "--joints", "/lvs/joint_states", "--out", str(d / "x.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "--left /camera/left: no such topic" in err[0]
    assert "/lvs/left/image/compressed (CompressedImage)" in err[0]
    assert "/lvs/joint_states (JointState)" in err[0]



@pytest.mark.slow
@needs_ros
def test_a_hand_colour_the_bag_does_not_show_is_one_line_naming_markers(recording, capsys):
    """The recording's hand is red; a markers file that says blue finds it in no pair: one line
    that counts the pairs and points to --markers (it was two lines, one naming "log :")."""
    d, _ = recording
    m = d / "blue.json"
    m.write_text(json.dumps({"hand": {"shape": "sphere", "color": [0, 0, 255], "diameter_mm": 16},
                             "target": {"shape": "ring", "color": [0, 200, 0], "inner_mm": 33,
                                        "outer_mm": 47}}))
    code = main(["calibrate", str(d / "rec.mcap"), "--left", "/lvs/left/image/compressed", "--right",
                 "/lvs/right/image/compressed", "--joints", "/lvs/joint_states", "--markers", str(m),
                 "--out", str(d / "x.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (d / "x.json").exists()
    assert "the hand marker was found in none of the" in err[0] and "--markers" in err[0]

def test_without_rosbags_one_line_says_how_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags raises ImportError
    (tmp_path / "x.mcap").write_bytes(b"")
    code = main(["calibrate", str(tmp_path / "x.mcap"), *TOPICS, "--out", str(tmp_path / "m.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "install with pip install '.[ros]'" in err[0]


def _read_back(path):
    """topic -> (msgtype, [messages]) by rosbags' own reader, every message deserialised;
    and topic -> (message definition text, hash) as stored."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out, defs = {}, {}
    with Reader(path) as r:
        for c in r.connections:
            out[c.topic] = (c.msgtype, [])
            defs[c.topic] = (c.msgdef.data, c.digest)
        for c, _, raw in r.messages():
            out[c.topic][1].append(ts.deserialize_cdr(raw, c.msgtype))
    return out, defs, ts


@needs_ros
def test_servo_bag_reads_back_with_standard_schemas_and_the_run_logs_values(tmp_path, capsys):
    from lvs.runtime.bag import TOPICS

    plain = ["servo", "--max-time", "1", "--json"]
    assert main([*plain, "--out", str(tmp_path / "a")]) in (0, 1)
    assert main([*plain, "--out", str(tmp_path / "b"), "--bag", str(tmp_path / "run.mcap")]) in (0, 1)
    capsys.readouterr()
    a, b = load_log(str(tmp_path / "a" / "run.npz")), load_log(str(tmp_path / "b" / "run.npz"))
    for name in a.data:  # writing the bag does not change the run
        np.testing.assert_array_equal(a.data[name], b.data[name], err_msg=name)
    got, defs, ts = _read_back(tmp_path / "run.mcap")
    n = len(b)
    assert {t: m for t, (m, _) in got.items()} == TOPICS
    for topic, (msgtype, _) in got.items():  # the standard ROS 2 definitions, as rosbags knows them
        assert defs[topic][0] == ts.generate_msgdef(msgtype, ros_version=2)[0], topic
    for topic, (_, msgs) in got.items():
        if topic != "/lvs/meta":
            assert len(msgs) == n, topic
    js = got["/lvs/joint_states"][1]
    assert list(js[0].name) == ["j0", "j1", "j2", "alpha_L", "alpha_R", "alpha_D", "zeta"]
    np.testing.assert_array_equal(np.array([m.position for m in js]),
                                  np.column_stack([b.joints, b.camera_angles, b.neck_angle]))
    np.testing.assert_array_equal(np.array([m.velocity for m in got["/lvs/joint_command"][1]]),
                                  b.joint_velocity_cmd)
    uv = np.array([[m.point.x, m.point.y] for m in got["/lvs/features/target/right/smoothed"][1]])
    np.testing.assert_array_equal(uv, b.target_smooth[:, [1, 3]])
    P = np.array([[m.point.x, m.point.y, m.point.z] for m in got["/lvs/truth/hand"][1]])
    np.testing.assert_array_equal(P, b.truth_hand)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in js]
    np.testing.assert_allclose(stamps, b.t, atol=1e-9)
    import cv2
    img = cv2.imdecode(got["/lvs/left/image/compressed"][1][0].data, cv2.IMREAD_COLOR)
    info = got["/lvs/left/camera_info"][1][0]
    assert img.shape == (info.height, info.width, 3) == (240, 320, 3)
    np.testing.assert_allclose(info.k[[0, 2, 4, 5]], [b.camera.px, b.camera.u0, b.camera.py, b.camera.v0])


def _version_1(src, dst):
    """The run log as the previous release wrote it: schema version 1, without the fields
    version 2 added and without the neck (lvs.runtime.log.ADDED, LATER)."""
    from lvs.runtime.log import ADDED, LATER

    with np.load(src, allow_pickle=False) as d:
        content = {k: d[k] for k in d.files if k not in ADDED + LATER}
    meta = json.loads(str(content["meta"]))
    content["meta"] = np.array(json.dumps({**meta, "schema_version": 1}))
    np.savez(dst, **content)


@needs_ros
def test_convert_writes_a_version_1_log_as_a_bag(tmp_path, capsys):
    from lvs.calibration.record import RecordSpec, record
    from lvs.model.geometry import Geometry
    from lvs.runtime.bag import TOPICS

    spec = RecordSpec(geometry=Geometry(), samples=3, region=np.radians([[0, 0], [30, 40], [70, 80]]))
    record(spec, str(tmp_path / "rec.npz"))
    _version_1(tmp_path / "rec.npz", tmp_path / "v1.npz")
    log = load_log(str(tmp_path / "v1.npz"))
    assert log.meta["schema_version"] == 1
    assert main(["convert", str(tmp_path / "v1.npz"), str(tmp_path / "v1.mcap")]) == 0
    assert "schema version 1" in capsys.readouterr().out
    got, _, _ = _read_back(tmp_path / "v1.mcap")
    assert set(got) == set(TOPICS)
    assert not got["/lvs/left/image/compressed"][1]  # a run log holds no image
    js = got["/lvs/joint_states"][1]
    assert len(js) == len(log) and list(js[0].name) == ["j0", "j1", "j2", "alpha_L", "alpha_R", "alpha_D"]
    np.testing.assert_array_equal(np.array([m.position for m in js]),
                                  np.column_stack([log.joints, log.camera_angles]))
    uv = np.array([[m.point.x, m.point.y] for m in got["/lvs/features/hand/left/measured"][1]])
    np.testing.assert_array_equal(uv, log.hand_raw[:, [0, 2]])
    assert json.loads(got["/lvs/meta"][1][0].data)["schema_version"] == 1


@pytest.mark.slow
@needs_ros
def test_track_reads_a_bags_image_topic(recording, capsys):
    d, _ = recording
    log = load_log(str(d / "rec.npz"))
    assert main(["track", str(d / "rec.mcap"), "--topic", "/lvs/right/image/compressed", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == len(log) and rows[1]["image"] == "/lvs/right/image/compressed@0.033333333"
    uv = np.array([[r["u"], r["v"]] for r in rows])
    truth = log.truth_hand_px[:, [1, 3]]  # the simulator's exact projection of the hand's centre
    assert np.max(np.abs(uv - truth)) < 1.0


def test_pairs_are_mutually_nearest_stamps_within_the_skew():
    from lvs.calibration.bag import pair_stamps

    ms = 1_000_000
    left = np.array([0, 33, 67, 100, 133]) * ms
    right = np.array([2, 36, 68, 150]) * ms  # skews 2, 3, 1 ms; the 4th right is 17 ms off
    il, ir, dropped = pair_stamps(left, right, 2 * ms)
    assert il.tolist() == [0, 2] and ir.tolist() == [0, 2] and dropped == 3
    il, ir, dropped = pair_stamps(left, right, 3 * ms)
    assert il.tolist() == [0, 1, 2] and ir.tolist() == [0, 1, 2] and dropped == 2


def test_the_marker_file_configures_the_bags_tracker(tmp_path):
    """``calibrate BAG --markers`` reads the shared marker file: its colours reach the tracker."""
    from lvs.model.camera import CameraParameters
    from lvs.model.markers import MarkerError, Markers
    from lvs.runtime.perception import tracker_for

    f = tmp_path / "m.json"
    f.write_text(json.dumps({"hand": {"shape": "sphere", "color": [200, 0, 0], "diameter_mm": 16},
                             "target": {"shape": "ring", "color": [40, 190, 60], "inner_mm": 33,
                                        "outer_mm": 47}, "background": [225] * 3}))
    cam = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))
    t = tracker_for(cam, Markers.load(str(f)))
    for eye in ("left", "right"):
        assert tuple(t.trackers[("hand", eye)].color) == (200, 0, 0)
        assert tuple(t.trackers[("target", eye)].color) == (40, 190, 60)
    f.write_text('{"hand": {"color": "red"}}')
    with pytest.raises(MarkerError, match="--markers"):
        Markers.load(str(f))


class _Interrupt:
    """An observer behind the bag's that presses Ctrl-C at period ``at``."""

    def __init__(self, at):
        self.at = at

    def observe(self, k, plant, percept, frame, events):
        if k == self.at:
            raise KeyboardInterrupt

    def close(self):
        pass


@needs_ros
def test_an_interrupted_recording_keeps_its_bag(tmp_path):
    from lvs.calibration.record import RecordSpec, record
    from lvs.model.camera import CameraParameters
    from lvs.model.geometry import Geometry
    from lvs.runtime.bag import BagObserver, BagWriter

    g = Geometry()
    spec = RecordSpec(geometry=g, samples=3, region=np.radians([[0, 0], [30, 40], [70, 80]]))
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    writer = BagWriter(str(tmp_path / "cut.mcap"), camera)
    with pytest.raises(KeyboardInterrupt):
        record(spec, str(tmp_path / "cut.npz"), observer=BagObserver(writer, then=_Interrupt(20)))
    got, _, _ = _read_back(tmp_path / "cut.mcap")
    assert not (tmp_path / "cut.mcap.partial").exists()
    js = got["/lvs/joint_states"][1]
    assert len(js) == 21 and len(got["/lvs/left/image/compressed"][1]) == 21  # periods 0..20
    log = load_log(str(tmp_path / "cut.npz"))
    np.testing.assert_array_equal(np.array([m.position[:3] for m in js]), log.joints[:21])
    assert json.loads(got["/lvs/meta"][1][0].data)["kind"] == "record"


def test_the_readme_lists_every_topic_written():
    import itertools
    import re
    from pathlib import Path

    from lvs.runtime.bag import TOPICS

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text.split("## ROS 2 bags", 1)[1].split("\n## ", 1)[0]
    listed = set()
    for line in section.splitlines():
        if line.startswith("| `/"):
            for name in re.findall(r"`(/[^`]+)`", line.split("|")[1]):
                parts = [p.split(",") for p in re.split(r"[{}]", name)]  # /a/{b,c}/d -> /a/b/d, /a/c/d
                listed |= {"".join(p) for p in itertools.product(*parts)}
    assert listed == set(TOPICS)


def test_every_image_encoding_decodes_to_the_same_rgb():
    import cv2

    from lvs.vision.codec import CodecError, decode_compressed, decode_raw

    rgb = np.random.default_rng(3).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    grey = rgb[:, :, 1]
    pad = 3  # bytes of padding after every row
    for enc, pix in (("rgb8", rgb), ("bgr8", rgb[:, :, ::-1]), ("rgba8", np.dstack([rgb, grey])),
                     ("bgra8", np.dstack([rgb[:, :, ::-1], grey])), ("mono8", grey[:, :, None])):
        rows = pix.reshape(5, -1)
        data = np.hstack([rows, np.zeros((5, pad), np.uint8)]).reshape(-1)
        want = np.repeat(grey[:, :, None], 3, axis=2) if enc == "mono8" else rgb
        np.testing.assert_array_equal(decode_raw(data, enc, 5, 7, rows.shape[1] + pad), want, err_msg=enc)
    ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    np.testing.assert_array_equal(decode_compressed(png.reshape(-1), "png"), rgb)
    flat = np.full((16, 16, 3), (200, 30, 90), np.uint8)  # JPEG: lossy, a flat colour survives
    ok, jpg = cv2.imencode(".jpg", flat[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert np.abs(decode_compressed(jpg.reshape(-1), "jpeg").astype(int) - flat).max() <= 3
    with pytest.raises(CodecError, match="16UC1"):
        decode_raw(np.zeros(10, np.uint8), "16UC1", 1, 5, 10)
    with pytest.raises(CodecError, match="not readable"):
        decode_compressed(np.zeros(10, np.uint8), "jpeg")
