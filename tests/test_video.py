"""What the cameras saw: the video of a run (decoded with OpenCV) and the replay of a logged
run, checked against the log and against the windows the loop really read."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.plant.sim import HandEyeSim
from lvs.runtime.faults import parse_faults
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS
from lvs.studies.video import ReplayScene, VideoObserver
from lvs.vision.overlay import HEADER_PX, layout

G = Geometry().with_overrides(["resolution=160x120"])
SAMPLED = range(2, 40, 3)


def _spec(max_time=1.0, faults=(), k=4):
    return EpisodeSpec(geometry=G, scenario=SCENARIOS["paper-1"](G), supersample=k,
                       faults=parse_faults(list(faults)), loop=LoopConfig(max_time_s=max_time))


class Keep:
    """An observer that keeps copies of the windows the trackers read on sampled periods."""

    def __init__(self):
        self.read = {}

    def observe(self, k, sim, percept, frame, events):
        if k in SAMPLED:
            win = percept.images.get("windows") or {}
            self.read[k] = {key: np.array(img, dtype=np.float32) for key, (img, _) in win.items()}
            for eye in ("left", "right"):
                if percept.images.get(eye) is not None:
                    for marker in ("hand", "target"):
                        self.read[k].setdefault((marker, eye),
                                                np.array(percept.images[eye], dtype=np.float32))

    def close(self):
        pass


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    out = tmp_path_factory.mktemp("video")
    ep = run_episode(_spec(), out / "run", observer=VideoObserver(out / "run.mp4"))
    return ep, out / "run.mp4"


def _magenta_centre(frame, x0, y0, half):
    """Centroid (x, y) of the magenta pixels in the box of half-width ``half`` around (x0, y0)."""
    ys, xs = np.mgrid[:frame.shape[0], :frame.shape[1]]
    b, g, r = (frame[..., i].astype(int) for i in range(3))
    box = (abs(xs - x0) <= half) & (abs(ys - y0) <= half)
    mask = box & (b > 150) & (r > 150) & (g < 110)
    assert mask.sum() >= 8, "no measurement marker drawn there"
    return xs[mask].mean(), ys[mask].mean()


def test_video_one_frame_per_period_eyes_side_by_side_marks_on_the_measurement(video):
    ep, path = video
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    cap.release()
    assert len(frames) == ep.metrics["steps"] == len(ep.log)
    W, H = G.resolution
    scale, (pw, ph) = layout(W, H)
    assert frames[0].shape == (ph, pw, 3) and pw == 2 * W * scale
    checked = 0
    for k in (5, 12, 20, 28):
        raw = np.stack([ep.log.hand_raw[k], ep.log.target_raw[k]])
        for m in range(2):
            for e in range(2):  # the right eye's marks sit in the right half of the picture
                u, v = raw[m, e], raw[m, 2 + e]
                if not np.isfinite([u, v]).all():
                    continue
                x0 = e * W * scale + (u + 0.5) * scale - 0.5
                y0 = HEADER_PX + (v + 0.5) * scale - 0.5
                x, y = _magenta_centre(frames[k], x0, y0, half=3 * scale)
                assert abs((x - x0) / scale) <= 1.0 and abs((y - y0) / scale) <= 1.0
                checked += 1
    assert checked >= 12


def test_the_observer_changes_nothing_the_loop_does(video):
    ep, _ = video
    plain = run_episode(_spec())
    for name in ("hand_raw", "target_raw", "joint_velocity_cmd", "window_px"):
        np.testing.assert_array_equal(plain.log.data[name], ep.log.data[name])


@pytest.mark.parametrize("fault, k", [("occluder:start=0.4,frames=8", 4),
                                      ("occluder:start=0.4,frames=8", 1),
                                      ("distractor:start=0.2,travel_s=0.5", 4),
                                      ("distractor:start=0.2,travel_s=0.5", 1)])
def test_replay_renders_the_windows_the_loop_read(fault, k):
    keep = Keep()
    ep = run_episode(_spec(1.3, [fault], k), observer=keep)
    kind = fault.split(":")[0]
    assert np.isfinite(getattr(ep.log, f"{kind}_position")[list(keep.read)]).all(axis=1).any()
    with HandEyeSim(G) as sim:
        scene = ReplayScene(sim, ep.log)
        for f, read in keep.read.items():
            scene.set_state(f)
            again = scene.windows(f)
            assert set(again) == set(read)
            for key, img in read.items():
                assert again[key][2] == (k if img.shape[:2] != (G.resolution[1], G.resolution[0]) else 1)
                np.testing.assert_array_equal(np.asarray(again[key][0], dtype=np.float32), img,
                                              err_msg=f"frame {f} {key}")


@pytest.mark.slow
def test_cli_replay_writes_the_periods_asked_for(video, tmp_path):
    ep, path = video
    run = path.parent / "run" / "run.npz"
    out = subprocess.run([sys.executable, "-m", "lvs.cli", "replay", str(run), "--video",
                          str(tmp_path / "r.mp4"), "--periods", "3:9"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    cap = cv2.VideoCapture(str(tmp_path / "r.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    cap.release()
    bad = subprocess.run([sys.executable, "-m", "lvs.cli", "replay", str(run), "--video",
                          str(tmp_path / "r.mp4"), "--periods", "50:60"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--periods" in bad.stderr
    pngs = subprocess.run([sys.executable, "-m", "lvs.cli", "replay", str(run), "--frames",
                           str(tmp_path / "pics"), "--periods", "0:3"], capture_output=True, text=True)
    assert pngs.returncode == 0, pngs.stderr
    assert len(list((tmp_path / "pics").glob("*.png"))) == 3
    old = subprocess.run([sys.executable, "-m", "lvs.cli", "replay", str(run), "--frames", "3:9"],
                         capture_output=True, text=True)  # the slice of the former --frames
    assert old.returncode == 2 and "--periods 3:9" in old.stderr
