"""See what the cameras saw: a loop observer that draws every period (``lvs servo --video``,
``--frames``) and the replay of a logged run from its logged state (``lvs replay``).

Both draw one :class:`lvs.vision.overlay.OverlayFrame` per period from the same logged
quantities (the fields of :mod:`lvs.runtime.log`): the measurement (``*_raw``), the smoother's
output and prediction, the ground truth, the marker states, the events, and the image each
tracker read. The observer takes those images from the perception block as it read them; a
replay re-renders them from the logged state (joints, camera angles, target, the faults'
spheres) at the logged window rectangles and supersampling, which the simulator renders
bit-identically, so that the replayed windows are the loop's pixel for pixel.
"""

from __future__ import annotations

import numpy as np

from lvs.plant.scene import HAND_RADIUS, HAND_RGB
from lvs.runtime.faults import OCCLUDER_RGB
from lvs.runtime.log import MARKER_STATES
from lvs.servo.stop import image_error_px
from lvs.vision.overlay import FrameSink, OverlayFrame, draw

__all__ = ["VideoObserver", "overlay_frame", "ReplayScene", "replay"]

_MARKERS, _EYES = ("hand", "target"), ("left", "right")


def _state_names(marker_state, blob_state) -> tuple[str, str]:
    """Per marker: "measured", "coasting", "lost", or "ambiguous" when a look-alike stopped
    its measurement in either eye (blob state 2)."""
    names = []
    for m in range(2):
        s = int(marker_state[m])
        name = MARKER_STATES[s] if 0 <= s < len(MARKER_STATES) else "unknown"
        if s != 0 and np.any(np.asarray(blob_state)[m] == 2):
            name = "ambiguous"
        names.append(name)
    return tuple(names)


def overlay_frame(k: int, row: dict, images: tuple, windows: dict, events: list,
                  planar: bool) -> OverlayFrame:
    """One period's :class:`OverlayFrame` from the log's fields of that period (``row``),
    the eyes' whole images, the windows the trackers read (``(marker, eye) -> (image,
    (u0, v0), k)``) and the events so far."""
    measured = np.stack([row["hand_raw"], row["target_raw"]])
    smooth = np.stack([row["hand_smooth"], row["target_smooth"]])
    nan4 = np.full(4, np.nan)  # a plant without ground truth logs none: nothing to draw
    truth = np.stack([row.get("truth_hand_px", nan4), row.get("truth_target_px", nan4)])
    predicted = np.asarray(row.get("predicted_px", np.full((2, 4), np.nan)))
    return OverlayFrame(
        k=k, t=float(row["t"]), images=images, windows=windows, measured=measured, smooth=smooth,
        predicted=predicted, truth=truth,
        states=_state_names(row.get("marker_state", (-1, -1)), row.get("blob_state", np.full((2, 2), -1))),
        error_px=float(image_error_px(smooth, planar)), error_true_px=float(image_error_px(truth, planar)),
        events=[(float(t), str(w)) for t, w in events])


def _whole(image, width: int, height: int) -> np.ndarray:
    """A whole view as uint8 RGB, blank (white) for a camera without images."""
    if image is None:
        return np.full((height, width, 3), 255, np.uint8)
    return np.asarray(image)


class VideoObserver:
    """A :class:`lvs.servo.loop.ServoLoop` observer: draws each period into a video and/or PNGs.

    Captures both whole views each period (for the picture only, not the loop's readout; a
    camera that reports points only gives a blank view) and takes the windows from the
    perception block's :attr:`Percept.images`.

    Parameters
    ----------
    video : path, optional
        ``OUT.mp4`` (mp4v, 30 frames a second: one per control period).
    frames_dir : path, optional
        One PNG per period.
    planar : bool
        Which image error to print (:func:`lvs.servo.loop.image_error_px`).
    """

    def __init__(self, video=None, frames_dir=None, planar: bool = True) -> None:
        self.sink = FrameSink(video, frames_dir, fps=30.0)
        self.planar = planar

    def observe(self, k: int, plant, percept, frame: dict, events: list) -> None:
        W, H = plant.image_size
        images = tuple(_whole(plant.capture(eye).image, W, H) for eye in _EYES)
        read = {}
        images_read = percept.images or {}
        win = images_read.get("windows") or {}
        for m, marker in enumerate(_MARKERS):
            for e, eye in enumerate(_EYES):
                kk = percept.window_px[m, e, 4]
                if (marker, eye) in win:
                    img, origin = win[(marker, eye)]
                    read[(marker, eye)] = (img, origin, int(kk))
                elif images_read.get(eye) is not None:
                    read[(marker, eye)] = (images_read[eye], (0, 0), 1)
        self.sink.write(draw(overlay_frame(k, frame, images, read, events, self.planar)), k)

    def close(self) -> None:
        self.sink.close()


class ReplayScene:
    """Put a simulator into a logged run's state, period by period, and re-render what the
    trackers read.

    Parameters
    ----------
    sim : lvs.plant.sim.HandEyeSim
        Built with the run's geometry and renderer.
    log : lvs.runtime.log.RunLog
        A servo run log of schema version 2 (with ``window_px``).
    """

    def __init__(self, sim, log) -> None:
        if not np.isfinite(log.window_px).any():
            raise ValueError(f"{log.path}: the log holds no window rectangles (written before "
                             "schema version 2); rerun the episode with this lvs to replay it")
        self.sim, self.log = sim, log
        faults = log.meta.get("extra", {}).get("faults", [])
        radius = {f["kind"]: f.get("radius_mm", 25.0) * 1e-3 for f in faults}
        self._looks = {"occluder": (radius.get("occluder", 0.025), OCCLUDER_RGB),
                       "distractor": (HAND_RADIUS, HAND_RGB)}
        self._bodies: dict[str, int] = {}

    def set_state(self, k: int) -> None:
        """The simulator in the state the loop perceived in period ``k``."""
        log, sim = self.log, self.sim
        zeta = float(log.neck_angle[k])  # NaN in a log without a neck: held at 0
        sim.reset(log.truth_joints[k], log.truth_camera_angles[k], log.truth_target[k],
                  neck=zeta if np.isfinite(zeta) else 0.0)
        for kind, (radius, rgb) in self._looks.items():
            P = getattr(log, f"{kind}_position")[k]
            body = self._bodies.get(kind)
            if np.isfinite(P).all():
                if body is None:
                    self._bodies[kind] = sim.add_sphere(P, radius, rgb)
                else:
                    sim.move_body(body, P)
            elif body is not None:
                sim.remove_body(body)
                del self._bodies[kind]

    def windows(self, k: int) -> dict:
        """Re-render what each tracker read in period ``k`` (after :meth:`set_state`):
        ``(marker, eye) -> (image float32 (h, w, 3), (u0, v0), k)``; identical rectangles
        are rendered once."""
        out, done = {}, {}
        for m, marker in enumerate(_MARKERS):
            for e, eye in enumerate(_EYES):
                r = self.log.window_px[k, m, e]
                if not np.isfinite(r).all():
                    continue
                u0, v0, w, h, kk = (int(x) for x in r)
                key = (eye, u0, v0, w, h, kk)
                if key not in done:
                    done[key] = self.sim.render_window(eye, u0, v0, w, h, kk)
                out[(marker, eye)] = (done[key], (u0, v0), kk)
        return out


def replay(log, sim, frames: range | None = None, video=None, frames_dir=None) -> int:
    """Draw a logged run's periods ``frames`` (default all) into a video and/or PNGs from
    its logged state; return the number of pictures written."""
    scene = ReplayScene(sim, log)
    spec = log.meta.get("extra", {})
    planar = (abs(spec.get("start_joints_deg", [0.0])[0]) < 1e-9
              and abs(spec.get("target_mm", [0.0, 0.0, 0.0])[1]) < 1e-6)
    events = [(float(t), str(w)) for t, w in spec.get("events", [])]
    sink = FrameSink(video, frames_dir, fps=30.0)
    try:
        for k in frames if frames is not None else range(len(log)):
            scene.set_state(k)
            images = (np.asarray(sim.render("left")), np.asarray(sim.render("right")))
            row = {name: a[k] for name, a in log.data.items()}
            sink.write(draw(overlay_frame(k, row, images, scene.windows(k), events, planar)), k)
    finally:
        sink.close()
    return sink.written
