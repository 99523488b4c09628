"""A run log from a ROS 2 bag: stereo pairs by stamp, joints by name, the tracker per pair.

:func:`log_from_bag` reads the two image topics (``Image`` or ``CompressedImage``), pairs each
left image with the right image nearest in header stamp (mutually nearest, at most
``max_skew_s`` apart; the others are dropped and counted), interpolates the joint states
linearly at each pair's time (the mean of its two stamps) by joint name, and runs the stereo
tracker on each pair. It reads the bag twice: the stamps, joints and intrinsics first, then
the images of the pairs, each pair tracked as soon as both its images have come (a long
bag's images are never all in memory). The result is a :class:`lvs.runtime.log.RunLog` of kind ``record`` that
:func:`lvs.calibration.fit.calibrate` fits as any other: with camera joints the absolute fit
can use the logged camera angles; without them the log has none and the camera-angle-free
differential fit applies (the cameras are taken as still, ``cameras_moving`` False).

The intrinsics come from the first ``CameraInfo`` of the left camera when the bag has one,
unless a camera is given (both eyes are taken to share them, as the tracker does); the
markers from a ``--markers`` description (:class:`lvs.model.markers.Markers`). The pairs are not smoothed:
the log's smoothed features are its raw ones.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.markers import Markers
from lvs.runtime.bag import ARM_JOINTS, IMAGE_TYPES, JOINTS, Bag, BagError, camera_of, image_of
from lvs.runtime.log import FIELDS, SCHEMA_VERSION, RunLog, _unknown, package_version
from lvs.runtime.perception import tracker_for
from lvs.runtime.readout import WINDOW_FACTOR
from lvs.vision.centres import conic_from_moments, sphere_center_from_conic
from lvs.vision.stereo import StereoTracker

__all__ = ["BagPairs", "pair_stamps", "interpolate_joints", "log_from_bag"]

INFO = "sensor_msgs/msg/CameraInfo"
#: A camera joint that moved more than this between two pairs was moving [rad].
STILL_RAD = 1e-4


@dataclass
class BagPairs:
    """What :func:`log_from_bag` used and dropped."""

    used: int = 0
    dropped_skew: int = 0
    dropped_marker: int = 0
    dropped_joints: int = 0
    camera_source: str = ""
    notes: list[str] = field(default_factory=list)


def pair_stamps(left_ns: np.ndarray, right_ns: np.ndarray,
                max_skew_ns: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Indices (i_left, i_right) of the mutually nearest stamps at most ``max_skew_ns`` apart,
    and how many left images got none (dropped for skew).

    Parameters
    ----------
    left_ns, right_ns : ndarray (n,), (m,) int
        Header stamps [ns], each sorted.
    """
    left_ns, right_ns = np.asarray(left_ns, dtype=np.int64), np.asarray(right_ns, dtype=np.int64)
    if len(left_ns) == 0 or len(right_ns) == 0:
        return np.zeros(0, int), np.zeros(0, int), len(left_ns)

    def nearest(a, b):
        j = np.clip(np.searchsorted(b, a), 1, len(b) - 1) if len(b) > 1 else np.zeros(len(a), int)
        if len(b) > 1:
            j = np.where(np.abs(b[j - 1] - a) <= np.abs(b[j] - a), j - 1, j)
        return j

    jr = nearest(left_ns, right_ns)
    jl = nearest(right_ns, left_ns)
    mutual = jl[jr] == np.arange(len(left_ns))
    close = np.abs(right_ns[jr] - left_ns) <= max_skew_ns
    ok = mutual & close
    return np.flatnonzero(ok), jr[ok], int(np.sum(~ok))


def interpolate_joints(t_ns: np.ndarray, samples: dict[str, tuple[list, list]],
                       names: Sequence[str]) -> np.ndarray:
    """Joint positions (len(t_ns), len(names)) at ``t_ns`` by linear interpolation of each
    named joint's own samples ``name -> (stamps [ns], positions)``; NaN outside them."""
    out = np.full((len(t_ns), len(names)), np.nan)
    for c, name in enumerate(names):
        ts, xs = samples[name]
        order = np.argsort(ts, kind="stable")
        ts, xs = np.asarray(ts, dtype=np.int64)[order], np.asarray(xs, dtype=float)[order]
        inside = (t_ns >= ts[0]) & (t_ns <= ts[-1])
        out[inside, c] = np.interp((t_ns[inside] - ts[0]).astype(float), (ts - ts[0]).astype(float), xs)
    return out


def _lossy(msg) -> bool:
    """A JPEG-compressed image: its chroma ringing reads as an occluder to the tracker's
    occlusion test, so a blob it flags partial (but not on the border) is measured as whole
    (:func:`_whole_centre`)."""
    fmt = getattr(msg, "format", None)
    return fmt is not None and ("jpeg" in fmt.lower() or "jpg" in fmt.lower()
                                or bytes(msg.data[:2]) == b"\xff\xd8")


def _measure(tracker: StereoTracker, camera: CameraParameters, lossy: tuple[bool, bool],
             left: np.ndarray, right: np.ndarray) -> np.ndarray | None:
    """The hand's (u^L, u^R, v^L, v^R) [px] in one stereo pair, or None when an eye misses it
    or the tracker flags it unreliable (for JPEG images: see :func:`_lossy`)."""
    tracker.reset()
    feats = tracker.update(left=left, right=right)
    I = np.asarray(feats.I_px[0], dtype=float).copy()
    for e, eye in enumerate(("left", "right")):
        blob = feats.blobs[("hand", eye)]
        ok = blob is not None and bool(feats.reliable[0, e])
        if blob is not None and not ok and lossy[e] and not blob.border:
            I[[e, 2 + e]] = _whole_centre(blob, camera, tracker.trackers[("hand", eye)].shape)
            ok = True
        if not (ok and np.all(np.isfinite(I[[e, 2 + e]]))):
            return None
    return I


def _whole_centre(blob, camera: CameraParameters, shape: str) -> np.ndarray:
    """(u, v) [px] of a blob measured as whole from its moments: the sphere's centre by its
    conic (:func:`lvs.vision.centres.sphere_center_from_conic`), else the centroid."""
    if shape != "sphere":
        return np.array(blob.centroid)
    C = conic_from_moments(blob.centroid, blob.mu)
    return np.asarray(sphere_center_from_conic(C, camera), dtype=float)


def _names(option: str, names: Sequence[str], have: set[str], topic: str) -> None:
    missing = [n for n in names if n not in have]
    if missing:
        raise BagError(f"{option}: joint(s) {', '.join(missing)} not in {topic}; it names "
                       f"{', '.join(sorted(have)) or 'none'}")


def log_from_bag(path: str, left: str, right: str, joints: str, *,
                 arm_joints: Sequence[str] = ARM_JOINTS, camera_joints: Sequence[str] | None = None,
                 max_skew_s: float = 0.010, camera: CameraParameters | None = None,
                 markers: Markers | None = None, geometry: Geometry | None = None) -> tuple[RunLog, BagPairs]:
    """The run log of a bag's stereo pairs, and the counts of what was used and dropped.

    Parameters
    ----------
    path : str
        The bag (``.mcap``, ``.db3`` or a rosbag2 directory).
    left, right, joints : str
        Topics of the left and right images and of the ``JointState`` messages.
    arm_joints : sequence of 3 str
        Names of j0, j1, j2 in the joint states.
    camera_joints : sequence of 3 str, optional
        Names of alpha_L, alpha_R, alpha_D; without them no camera angle is logged.
    max_skew_s : float
        Largest stamp difference of a left-right pair [s].
    camera : CameraParameters, optional
        The intrinsics; default the left ``camera_info`` beside the image topic, if any.
    markers : lvs.model.markers.Markers, optional
        What the tracker looks for (``--markers``); default the simulator's markers.
    """
    g = geometry or Geometry()
    stats = BagPairs()
    arm_joints = list(arm_joints)
    if len(arm_joints) != 3 or (camera_joints is not None and len(camera_joints) != 3):
        raise ValueError("--arm-joints and --camera-joints name three joints each, e.g. j0,j1,j2")
    with Bag(path) as bag:
        bag.require("--left", left, IMAGE_TYPES)
        bag.require("--right", right, IMAGE_TYPES)
        bag.require("--joints", joints, (JOINTS,))
        info = [t for t in (left.rsplit("/", 2)[0] + "/camera_info", left.rsplit("/", 1)[0] + "/camera_info")
                if bag.topics.get(t) == INFO]
        stamps: dict[str, list] = {left: [], right: []}
        firsts: dict[str, object] = {}
        samples: dict[str, tuple[list, list]] = {}
        meta_lvs: dict = {}
        wanted = [left, right, joints] + info[:1] + (["/lvs/meta"] if "/lvs/meta" in bag.topics else [])
        for topic, ns, msg in bag.messages(wanted):  # first pass: stamps, joints, intrinsics
            if topic == joints:
                for name, x in zip(msg.name, msg.position, strict=False):
                    s = samples.setdefault(name, ([], []))
                    s[0].append(ns)
                    s[1].append(float(x))
            elif topic in stamps:
                stamps[topic].append(ns)
                firsts.setdefault(topic, msg)
            elif topic == "/lvs/meta":
                meta_lvs = json.loads(msg.data)
            elif camera is None and info and topic == info[0]:
                camera = camera_of(msg)
                stats.camera_source = f"{info[0]} (CameraInfo)"
                if np.any(np.asarray(msg.d, dtype=float) != 0):
                    stats.camera_source += ", its distortion ignored (give --camera CAM.json)"
        _names("--arm-joints", arm_joints, set(samples), joints)
        if camera_joints is not None:
            _names("--camera-joints", camera_joints, set(samples), joints)
        for topic in (left, right):
            if not stamps[topic]:
                raise BagError(f"{topic}: no image messages in {path}")
        first = image_of(firsts[left], left)
        if camera is None:
            camera = CameraParameters.from_sensor(g.focal, g.sensor, (first.shape[1], first.shape[0]))
            stats.camera_source = "the default camera model (no CameraInfo, no --camera)"
        elif not stats.camera_source:
            stats.camera_source = "--camera"
        if (camera.width, camera.height) != (first.shape[1], first.shape[0]):
            raise BagError(f"{left}: images are {first.shape[1]}x{first.shape[0]}, the camera "
                           f"{camera.width}x{camera.height}; give a --camera of that size")
        ln = np.sort(np.array(stamps[left], dtype=np.int64))
        rn = np.sort(np.array(stamps[right], dtype=np.int64))
        il, ir, stats.dropped_skew = pair_stamps(ln, rn, int(round(max_skew_s * 1e9)))
        t_ns = (ln[il] + rn[ir]) // 2
        q = interpolate_joints(t_ns, samples, arm_joints + list(camera_joints or []))
        have_joints = np.all(np.isfinite(q), axis=1)
        stats.dropped_joints = int(np.sum(~have_joints))
        keep = np.flatnonzero(have_joints)
        # second pass: each pair's images, decoded when both have come, then let go
        want = {left: {int(ln[il[k]]): k for k in keep}, right: {int(rn[ir[k]]): k for k in keep}}
        tracker = tracker_for(camera, markers, WINDOW_FACTOR)
        lossy = (_lossy(firsts[left]), _lossy(firsts[right]))
        pending: dict[int, dict] = {}
        rows = []
        for topic, ns, msg in bag.messages([left, right]):
            k = want[topic].get(ns)
            if k is None:
                continue
            got = pending.setdefault(k, {})
            got[topic] = image_of(msg, topic)
            if len(got) < 2:
                continue
            del pending[k]
            I = _measure(tracker, camera, lossy, got[left], got[right])
            if I is None:
                stats.dropped_marker += 1
            else:
                rows.append((int(t_ns[k]), q[k], I))
    if not rows and stats.dropped_marker:
        raise BagError(f"{path}: the hand marker was found in none of the {stats.dropped_marker} stereo "
                       f"pairs of {left} and {right}; give --markers M.json with the hand's colour "
                       f"(lvs track {path} --topic {left} --color R,G,B tries one)")
    rows.sort(key=lambda r: r[0])
    stats.used = len(rows)
    return _as_log(rows, camera, g, camera_joints is not None, meta_lvs, path), stats


def _as_log(rows: list, camera: CameraParameters, g: Geometry, with_cameras: bool, meta_lvs: dict,
            path: str) -> RunLog:
    """The pairs as a run log of kind ``record`` (the hand only; truth unknown)."""
    n = len(rows)
    data = {name: _unknown(spec, (n,)) for name, spec in FIELDS.items()}
    t0 = rows[0][0] if rows else 0
    data["t"] = np.array([(r[0] - t0) * 1e-9 for r in rows], dtype=float)
    q = np.array([r[1] for r in rows], dtype=float).reshape(n, 6 if with_cameras else 3)
    data["joints"] = q[:, :3].copy()
    if with_cameras:
        data["camera_angles"] = q[:, 3:6].copy()
    data["joint_velocity_cmd"] = np.zeros((n, 3))
    data["hand_raw"] = np.array([r[2] for r in rows], dtype=float).reshape(n, 4)
    data["hand_smooth"] = data["hand_raw"].copy()
    data["hand_valid"] = np.ones(n, dtype=bool)
    data["target_valid"] = np.zeros(n, dtype=bool)
    data["cameras_moving"] = np.zeros(n, dtype=bool)
    if with_cameras and n > 1:  # a camera that turned between two pairs: moving in that interval
        turned = np.abs(np.diff(data["camera_angles"], axis=0)) > STILL_RAD
        data["cameras_moving"][:-1] = np.any(turned, axis=1)
    extra = {"source": "bag", "bag": os.path.abspath(path)}
    region = (meta_lvs.get("extra") or {}).get("region_deg") if isinstance(meta_lvs, dict) else None
    if region is not None:
        extra["region_deg"] = region
    meta = {"schema_version": SCHEMA_VERSION, "kind": "record", "geometry": g.to_cli_dict(),
            "camera": camera.to_dict(), "seed": None, "package_version": package_version(),
            "created_utc": "", "extra": extra}
    return RunLog(meta=meta, data=data, path=path if os.path.isfile(path) else "")
