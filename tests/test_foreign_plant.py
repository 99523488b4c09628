"""A plant written outside the package (examples/opencv_plant.py: OpenCV drawings, not HandEyeSim)
through the public interface: every item of the plant interface against its own ground truth.

The truth here is the plant's: its exact hand and target positions (final error in mm), its
encoders (the joint metrics of a run without ground truth), its pixel geometry (what a camera
whose windows start on 8-px boundaries returns) and its image size.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lvs import cli
from lvs.model.geometry import Geometry
from lvs.model.markers import DEFAULT_MARKERS, Marker, MarkerError, Markers
from lvs.plant.factory import PlantOptionError, parse_plant
from lvs.plant.interface import GroundTruth, HandEyePlant, capabilities_of
from lvs.runtime.faults import parse_faults
from lvs.runtime.readout import CaptureError, Windows
from lvs.servo.episode import EpisodeError, EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS

PLANT = "examples.opencv_plant:make"
G = Geometry()
SC = SCENARIOS["paper-1"](G)


def _episode(*plant_args, markers=None, geometry=G, max_time=20.0, faults=()):
    spec = EpisodeSpec(geometry=geometry, scenario=SCENARIOS["paper-1"](geometry),
                       plant=parse_plant(PLANT, plant_args), markers=markers,
                       loop=LoopConfig(max_time_s=max_time), faults=list(faults))
    return run_episode(spec)


def _coasting(ep) -> int:
    return int((np.asarray(ep.log.marker_state) == 1).sum())


@pytest.fixture(scope="module")
def default_run():
    return _episode()


def test_the_example_plant_is_a_plant_with_ground_truth():
    plant = parse_plant(PLANT).build(G, joints=SC.start_joints, target=SC.target)
    assert isinstance(plant, HandEyePlant) and isinstance(plant, GroundTruth)
    assert not isinstance(parse_plant(PLANT, ["truth=0"]).build(G, joints=SC.start_joints), GroundTruth)
    assert type(plant).__mro__[-2].__name__ == "OpenCVPlant"  # nothing of HandEyeSim's


def test_default_converges_within_half_a_millimetre(default_run):
    m = default_run.metrics
    assert m["converged"] and m["final_error_mm"] < 0.5
    assert m["time_ms_per_frame"]["render"] > 0  # the capture timed around plant.capture


def test_windows_on_8_px_boundaries_coast_no_more_than_free_windows(default_run):
    ep = _episode("align=8")
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 0.5
    assert _coasting(ep) <= _coasting(default_run)
    u0 = np.asarray(ep.log.window_px)[..., 0]
    read = u0[np.isfinite(u0)]
    assert len(read) and np.all(read % 8 == 0)  # the origins the camera reported, not those asked


def test_a_window_is_used_where_the_camera_says_it_is():
    """The tracked centre in an 8-px-aligned window against the plant's exact projection."""
    from lvs.model.camera import CameraParameters
    from lvs.runtime.perception import tracker_for

    plant = parse_plant(PLANT, ["align=8"]).build(G, joints=SC.start_joints, target=SC.target,
                                                  camera_angles=np.radians([-10.0, -16.0, 20.0]))
    tracker = tracker_for(CameraParameters.from_sensor(G.focal, G.sensor, G.resolution), DEFAULT_MARKERS)
    tracker.update(plant.capture("left").image, plant.capture("right").image)
    frames = Windows(4).capture(plant, tracker, markers=("hand",))
    img, origin = frames["windows"][("hand", "left")]
    assert origin[0] % 8 == 0 and origin[1] % 8 == 0
    blob = tracker.trackers[("hand", "left")].track(img, origin)
    assert np.allclose(blob.center, plant.project("left", plant.hand_position()), atol=0.05)


def test_markers_from_a_json_file_on_grey(tmp_path):
    path = tmp_path / "markers.json"
    path.write_text(json.dumps({
        "hand": {"shape": "sphere", "color": [200, 30, 30], "diameter_mm": 16},
        "target": {"shape": "ring", "color": [40, 190, 60], "inner_mm": 33, "outer_mm": 47},
        "background": [225, 225, 225]}))
    markers = Markers.load(path)
    ep = _episode("hand=200,30,30", "target_color=40,190,60", "background=225,225,225", "declare=0",
                  markers=markers)
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 0.5
    assert ep.metrics["spec"]["markers"]["hand"]["color"] == [200.0, 30.0, 30.0]


def test_grey_level_markers_on_a_monochrome_camera(tmp_path):
    path = tmp_path / "gray.json"
    path.write_text(json.dumps({"hand": {"shape": "sphere", "gray": "bright", "diameter_mm": 16},
                                "target": {"shape": "ring", "gray": "dark", "inner_mm": 33, "outer_mm": 47},
                                "background": [128, 128, 128]}))
    plant = parse_plant(PLANT, ["gray=1"]).build(G, joints=SC.start_joints, target=SC.target)
    assert plant.capture("left").image.shape == (240, 320)  # one channel
    ep = _episode("gray=1", "declare=0", markers=Markers.load(path))
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 0.5
    with pytest.raises(EpisodeError, match="one-channel camera"):  # grey markers, an RGB camera
        _episode("declare=0", markers=Markers.load(path))


def test_plain_pixels_at_320x240_converge():
    ep = _episode("plain=1")
    assert capabilities_of(parse_plant(PLANT, ["plain=1"]).build(G, joints=SC.start_joints)).windows is False
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 0.5
    assert np.all(np.asarray(ep.log.window_px)[..., 4][np.isfinite(ep.log.window_px[..., 4])] == 1)
    # what ran, recorded: full frames at k = 1 (it said the default windows at k = 4)
    assert (ep.metrics["spec"]["render"], ep.metrics["spec"]["supersample"]) == ("full", 1)
    assert (ep.log.meta["extra"]["render"], ep.log.meta["extra"]["supersample"]) == ("full", 1)



def test_a_readout_the_plants_cameras_cannot_do_is_refused_when_asked(tmp_path, capsys):
    """``--supersample 8`` (or ``--render windows``) on a plant without windows would do
    nothing: one line, exit 2, nothing written (it was accepted and ignored). Left to its
    default, the readout is the plant's, recorded as run (test above)."""
    for extra in (["--supersample", "8"], ["--render", "windows"]):
        out = tmp_path / extra[0].strip("-")
        code = cli.main(["servo", "--plant", PLANT, "--plant-arg", "plain=1", *extra, "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and not out.exists(), err
        assert "have no windows" in err[0] and err[0].startswith("lvs servo: error: --render windows")


@pytest.mark.parametrize("period", [1 / 15, 1 / 60])
def test_15_and_60_hz_converge_with_the_same_options(period):
    ep = _episode(f"period={period!r}")
    m = ep.metrics
    assert m["converged"] and m["final_error_mm"] < 0.5
    assert np.allclose(np.diff(ep.log.t), period)  # the loop's clock is the plant's period


def test_the_loop_clock_is_the_plant_clock():
    """A plant whose clock starts at 7 s and skips one period (a dropped frame): the log's time
    is the plant's clock since the start, not a count of periods."""
    from lvs.model.kinematics import forward
    from lvs.plant.kinematic import head_start

    alpha = head_start(G, forward(SC.start_joints, G.Lu, G.Lf), SC.target)[0]
    plant = parse_plant(PLANT, ["smart=1"]).build(G, joints=SC.start_joints, target=SC.target,
                                                  camera_angles=alpha)
    plant.time = 7.0
    step = plant.step_frame

    def step_frame():
        step()
        if abs(plant.time - (7.0 + 10 * plant.FRAME_DT)) < 1e-9:
            plant.time += plant.FRAME_DT  # the camera's next frame comes one period late
    plant.step_frame = step_frame
    ep = run_episode(EpisodeSpec(geometry=G, scenario=SC, loop=LoopConfig(max_time_s=1.0)), plant=plant)
    t, dt = np.asarray(ep.log.t), plant.FRAME_DT
    assert t[0] == 0.0 and t[10] - t[9] == pytest.approx(2 * dt) and t[5] == pytest.approx(5 * dt)


def test_a_smart_camera_through_run_episode():
    ep = _episode("smart=1")
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 0.5


def test_a_colour_not_found_stops_at_period_1_naming_eye_and_colour():
    ep = _episode("hand=30,30,200", "declare=0")
    m = ep.metrics
    assert m["stop_reason"] == "feature_lost" and m["steps"] == 1
    assert "left eye: no blob of colour (255, 0, 0) in the 320x240 image" in m["stop_detail"]
    assert "right eye" in m["stop_detail"] and m["stop_detail"].endswith("with --markers FILE.json)")
    assert m["stop_detail"].count("(255, 0, 0)") == 2  # the colour once an eye, no third time


def test_without_ground_truth_the_joint_metrics_come_from_the_encoders(default_run):
    ep = _episode("truth=0")
    m = ep.metrics
    assert m["converged"] and m["final_error_mm"] is None  # a truth-only metric
    assert m["joints_within_limits"] is True
    # this plant's encoders are exact: the same number as the run with its ground truth
    assert m["joint_path_deviation_deg"] == pytest.approx(default_run.metrics["joint_path_deviation_deg"],
                                                          abs=1e-6)


def test_faults_needing_the_scene_are_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["servo", "--plant", PLANT, "--faults", "jerk:start=1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "jerk" in err and "set_camera_angles" in err
    assert not out.exists()  # nothing written: refused before the first period
    with pytest.raises(ValueError, match="occluder"):
        _episode(faults=parse_faults(["occluder:start=1"]))


def test_faults_count_in_the_plant_period():
    ep = _episode("period=0.0666666666666667", faults=parse_faults(["drop:start=1,frames=3"]), max_time=3)
    assert ep.metrics["fault_events"][0][0] == pytest.approx(1.0, abs=1e-6)
    dropped = np.flatnonzero(~np.isfinite(np.asarray(ep.log.hand_raw)[:, 0]))
    assert ep.log.t[dropped[0]] == pytest.approx(1.0, abs=1e-6)  # 1 s of the plant's clock


def test_settle_window_and_smoother_in_seconds():
    from lvs.runtime.perception import servo_smoother
    from lvs.servo.episode import in_periods

    assert in_periods(60, 1 / 30) == 60 and in_periods(60, 1 / 60) == 120 and in_periods(60, 1 / 15) == 30
    a, b = servo_smoother(1 / 30), servo_smoother(1 / 60)
    assert b.max_coast == 2 * a.max_coast  # the same 1/3 s of coasting at 60 Hz


def test_the_plant_is_the_truth_about_itself():
    with pytest.raises(EpisodeError, match="640x480"):  # before period 1
        _episode("width=640")
    g = G.with_overrides(["resolution=640x480"])
    assert _episode("width=640", geometry=g, max_time=0.2).metrics["steps"] >= 1
    with pytest.raises(EpisodeError, match="contradicts the plant's own markers"):
        _episode("hand=200,30,30", markers=DEFAULT_MARKERS)
    other = Markers(Marker("sphere", (0.0, 0.0, 255.0)), DEFAULT_MARKERS.target)
    with pytest.raises(EpisodeError, match="contradicts the plant's own markers"):  # the simulator too
        run_episode(EpisodeSpec(geometry=G, scenario=SC, markers=other, loop=LoopConfig(max_time_s=1)))
    with pytest.raises(EpisodeError, match="geometry differs"):
        _episode(geometry=G.with_overrides(["baseline_mm=65"]))


def test_captures_are_checked():
    class WrongSize:
        def __init__(self, plant):
            self._p = plant

        def __getattr__(self, name):
            return getattr(self._p, name)

        def capture(self, side, window=None, k=1):
            from lvs.plant.interface import Frame
            f = self._p.capture(side, window, k)
            return Frame(f.t, f.image[::2, ::2], f.origin)

    plant = parse_plant(PLANT).build(G, joints=SC.start_joints, target=SC.target)
    from lvs.model.camera import CameraParameters
    from lvs.runtime.perception import tracker_for
    from lvs.runtime.readout import FullFrames
    tracker = tracker_for(CameraParameters.from_sensor(G.focal, G.sensor, G.resolution))
    with pytest.raises(CaptureError, match="left camera: a 160x120 image"):
        FullFrames().capture(WrongSize(plant), tracker)


def test_kinematic_plant_by_name():
    spec = EpisodeSpec(geometry=G, scenario=SC, plant=parse_plant("kinematic"),
                       loop=LoopConfig(max_time_s=20))
    m = run_episode(spec).metrics
    assert m["converged"] and m["final_error_mm"] < 0.5


def test_plant_and_marker_options_refuse_bad_input(tmp_path):
    for text, args, match in (("nosuchmodule:make", (), "cannot import"),
                              ("examples.opencv_plant:nope", (), "no callable"),
                              ("justaname", (), "MODULE:FACTORY"), (PLANT, ["x"], "KEY=VALUE"),
                              ("sim", ["a=1"], "takes none")):
        with pytest.raises(PlantOptionError, match=match):
            parse_plant(text, args)
    bad = tmp_path / "m.json"
    bad.write_text('{"hand": {"shape": "cube", "color": [1, 2, 3]}, '
                   '"target": {"shape": "ring", "gray": "dark"}}')
    with pytest.raises(MarkerError, match="cube"):
        Markers.load(bad)
    with pytest.raises(MarkerError, match="no such file"):
        Markers.load(tmp_path / "none.json")
    assert Marker("disc", gray="bright").to_dict() == {"shape": "disc", "gray": "bright", "diameter_mm": 16.0}
    assert Markers.from_dict(DEFAULT_MARKERS.to_dict()) == DEFAULT_MARKERS


def test_record_stops_on_a_stalled_waypoint_and_keeps_the_frames(tmp_path, capsys):
    out = tmp_path / "st.npz"
    assert cli.main(["record", "--plant", PLANT, "--plant-arg", "stiction=0.2", "--out", str(out),
                     "--quiet"]) == 1
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert len(lines) == 1 and "waypoint 2 of 44" in lines[0] and "stalled" in lines[0]
    with np.load(out) as z:
        n = len(z["t"])
    assert 0 < n <= 2 * 30 + 5  # two waypoints' worth: the start and one stall of 1 s (plant time)


def test_record_looks_for_no_absent_target(tmp_path):
    from lvs.calibration.record import RecordSpec, record, start_pose

    spec = RecordSpec(geometry=G, samples=2, motion="random")
    joints, alpha = start_pose(spec)
    plant = parse_plant(PLANT).build(G, joints=joints, camera_angles=alpha)
    calls = []
    capture = plant.capture
    plant.capture = lambda side, window=None, k=1: calls.append((side, window)) or capture(side, window, k)
    n = record(spec, str(tmp_path / "r.npz"), plant=plant)
    assert n > 10 and len(calls) == 2 * n  # one window per eye a period: the hand's, never a target's


def test_record_start_pose_is_the_first_waypoint():
    from lvs.calibration.maps import PAPER_REGION
    from lvs.calibration.record import RecordSpec, start_pose, waypoints

    spec = RecordSpec(geometry=G)
    assert np.array_equal(spec.region, PAPER_REGION)
    joints, alpha = start_pose(spec)
    assert np.array_equal(joints, waypoints("grid", 44, PAPER_REGION, np.random.default_rng(0))[0])
    assert np.all(np.abs(alpha[:2]) < G.pan_limit)


def test_sweep_and_learn_take_the_plant_option(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "--out", str(out), "--episodes", "2", "--workers", "1", "--plant", "kinematic",
                     "--max-time", "10", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["all"]["success_rate"] == 1.0
    assert json.loads((out / "sweep.json").read_text())["settings"]["plant"] == "kinematic"  # batched
    out = tmp_path / "sweep2"  # a plant with arguments: each episode through run_episode
    assert cli.main(["sweep", "--out", str(out), "--episodes", "1", "--workers", "1", "--plant", "kinematic",
                     "--plant-arg", "noise_px=0.01", "--max-time", "10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["all"]["success_rate"] == 1.0
    assert json.loads((out / "sweep.json").read_text())["settings"]["plant"] == {
        "name": "kinematic", "args": {"noise_px": "0.01"}}
    start = tmp_path / "start.json"
    from lvs.calibration.design import model_map
    model_map(G, form="atan", dims="planar").save(str(start))
    assert cli.main(["learn", "--map", str(start), "--episodes", "1", "--out", str(tmp_path / "learn"),
                     "--plant", PLANT]) == 0
    assert "converged 1 of 1" in capsys.readouterr().out


def test_record_and_calibrate_on_the_foreign_plant(tmp_path):
    from lvs.calibration.design import model_map
    from lvs.calibration.maps import load_map, row_relative

    log, R = tmp_path / "rec.npz", tmp_path / "R.json"
    assert cli.main(["record", "--plant", PLANT, "--out", str(log), "--quiet"]) == 0
    with np.load(log) as z:  # the absent target was never looked for: no target window read
        assert "target_raw" in z.files
    assert cli.main(["calibrate", str(log), "--out", str(R)]) == 0
    fitted, model = load_map(str(R)), model_map(G, form="atan", dims="planar")
    with np.errstate(invalid="ignore"):  # row j0 of a planar map is zero
        err = row_relative(fitted.R, model.R)[1:, :2]
    assert np.max(err) < 0.05
    ep = run_episode(EpisodeSpec(geometry=G, scenario=SC, map=fitted, plant=parse_plant(PLANT),
                                 loop=LoopConfig(max_time_s=20)))
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 0.5
    assert math.isfinite(ep.metrics["joint_path_deviation_deg"])


def test_a_plant_module_in_the_current_folder_is_found_without_pythonpath(tmp_path, monkeypatch):
    """The ``lvs`` console script's ``sys.path`` has no current folder: a plant module beside the
    user's shell is still found by ``--plant MODULE:FACTORY`` (as ``python -m lvs.cli`` finds it)."""
    import sys

    (tmp_path / "my_toy_plant_mod.py").write_text("def make(**kw):\n    return kw\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    spec = parse_plant("my_toy_plant_mod:make")
    assert spec.factory()(joints=1) == {"joints": 1}



def test_a_factory_that_raises_is_the_plants_error_not_an_lvs_bug(tmp_path, monkeypatch, capsys):
    """A factory whose own code fails (a camera not connected) is one line naming the plant and
    the exception, exit 2, and no --out folder; it was reported as an internal lvs bug (exit 3)."""
    (tmp_path / "broken_plant_mod.py").write_text(
        "def make(**kw):\n    raise RuntimeError('camera not connected')\n")
    monkeypatch.chdir(tmp_path)
    code = cli.main(["servo", "--plant", "broken_plant_mod:make", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "o").exists()
    assert "broken_plant_mod:make" in err[0] and "RuntimeError (camera not connected)" in err[0]
    assert "internal error" not in err[0]

def test_a_plant_missing_interface_members_is_refused_naming_them(tmp_path):
    """A plant written from the interface but without ``time`` (and ``capture``) is refused
    before its first period, naming both (the command line prints it as one line, exit 2)."""
    from lvs.plant.interface import missing_members
    from lvs.servo.episode import EpisodeError, EpisodeSpec, check_plant
    from lvs.servo.scenarios import SCENARIOS

    class NoClock:
        FRAME_DT = 1 / 30
        image_size = (320, 240)

        def step_frame(self): ...
        def joint_angles(self): ...
        def joint_velocities(self): ...
        def camera_angles(self): ...
        def set_joint_velocities(self, u): ...
        def set_camera_velocities(self, w): ...

    assert missing_members(NoClock()) == ["capture", "time"]
    g = Geometry()
    with pytest.raises(EpisodeError, match="lacks capture, time"):
        check_plant(EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g)), NoClock())


def test_a_run_without_ground_truth_draws_its_video_and_its_plots(tmp_path):
    """No truth logged (NaN): ``--video`` draws every period (it raised a KeyError on the
    missing truth fields) and the plots are written."""
    import cv2

    from lvs.runtime.log import load_log

    out, video = tmp_path / "run", tmp_path / "v.mp4"
    code = cli.main(["servo", "--plant", PLANT, "--plant-arg", "truth=0", "--max-time", "1",
                     "--out", str(out), "--video", str(video)])
    log = load_log(str(out / "run.npz"))
    assert code in (0, 1) and np.isnan(log.truth_hand).all()
    assert int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT)) == len(log.t)
    assert (out / "fig12_hand_path.png").is_file() and (out / "fig13_joint_paths.png").is_file()
