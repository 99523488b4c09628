"""ROS 2 bags (MCAP, sqlite3): runs written as bags, and bags read for calibration and tracking.

The one module that imports ``rosbags`` (the optional extra ``.[ros]``); without it every bag
operation raises :class:`BagError` with the line that says how to install it. Only the
standard ROS 2 message types are written (their definitions from rosbags' Humble typestore),
so ``ros2 bag``, Foxglove and any other ROS 2 tool read what is written.

Topics written (:data:`TOPICS`), stamps = the run's time from 0 (header stamp = log time):

=======================================  ==================================  ===============================
topic                                    type                                content
=======================================  ==================================  ===============================
``/lvs/meta``                            ``std_msgs/msg/String``             the run log's metadata (JSON),
                                                                             once, first
``/lvs/{left,right}/image/compressed``   ``sensor_msgs/msg/CompressedImage`` PNG: the full frame with the
                                                                             windows the tracker read pasted
                                                                             in (the pixels it saw)
``/lvs/{left,right}/camera_info``        ``sensor_msgs/msg/CameraInfo``      K, P of the intrinsics; ViSP's
                                                                             kud as plumb_bob's k1
``/lvs/joint_states``                    ``sensor_msgs/msg/JointState``      j0 j1 j2 [, alpha_L alpha_R
                                                                             alpha_D] [, zeta] positions [rad]
``/lvs/joint_command``                   ``sensor_msgs/msg/JointState``      j0 j1 j2 velocity commanded
                                                                             [rad/s]
``/lvs/features/{hand,target}/``         ``geometry_msgs/msg/PointStamped``  (u, v, 0) [px]; NaN when invalid
``{left,right}/{measured,smoothed}``
``/lvs/truth/joint_states``              ``sensor_msgs/msg/JointState``      simulated truth, arm and cameras
``/lvs/truth/{hand,target}``             ``geometry_msgs/msg/PointStamped``  positions in Sigma_0 [m]
=======================================  ==================================  ===============================

Images are written by the loop's observer (:class:`BagObserver`) and by ``lvs record``; a
run log converted afterwards (:func:`convert_log`) has every topic but the images. The bag
is written into a rosbag2 directory beside the output and its ``.mcap`` file moved to the
output name at :meth:`BagWriter.close`, which runs on Ctrl-C and on errors too (a killed
process leaves the ``OUT.partial`` directory, readable by nothing).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.vision.codec import CodecError, decode_compressed, decode_raw, encode_png, to_grey

__all__ = ["BagError", "INSTALL", "TOPICS", "ARM_JOINTS", "CAMERA_JOINTS", "NECK_JOINT", "BagWriter",
           "BagObserver", "Bag", "open_bag", "is_bag", "convert_log", "stamp_ns", "image_of", "camera_of",
           "image_frames", "IMAGE_TYPES"]

INSTALL = "install with pip install '.[ros]'"
EYES = ("left", "right")
MARKERS = ("hand", "target")
ARM_JOINTS = ("j0", "j1", "j2")
CAMERA_JOINTS = ("alpha_L", "alpha_R", "alpha_D")
NECK_JOINT = "zeta"
STRING, IMAGE = "std_msgs/msg/String", "sensor_msgs/msg/Image"
COMPRESSED, INFO = "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo"
JOINTS, POINT = "sensor_msgs/msg/JointState", "geometry_msgs/msg/PointStamped"

#: The image messages read.
IMAGE_TYPES = (IMAGE, COMPRESSED)
#: Topic -> message type of what :class:`BagWriter` writes.
TOPICS: dict[str, str] = {"/lvs/meta": STRING}
for _eye in EYES:
    TOPICS[f"/lvs/{_eye}/image/compressed"] = COMPRESSED
    TOPICS[f"/lvs/{_eye}/camera_info"] = INFO
TOPICS["/lvs/joint_states"] = JOINTS
TOPICS["/lvs/joint_command"] = JOINTS
for _m in MARKERS:
    for _eye in EYES:
        for _kind in ("measured", "smoothed"):
            TOPICS[f"/lvs/features/{_m}/{_eye}/{_kind}"] = POINT
TOPICS["/lvs/truth/joint_states"] = JOINTS
TOPICS["/lvs/truth/hand"] = POINT
TOPICS["/lvs/truth/target"] = POINT
del _eye, _m, _kind


class BagError(ValueError):
    """A bag that cannot be written or read (rosbags missing, a topic absent, bad messages)."""


def _rosbags():
    """(rosbag2 module, typestore), or BagError with the install line."""
    try:
        from rosbags import rosbag2
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise BagError(f"ROS 2 bags need the rosbags package: {INSTALL}") from None
    return rosbag2, get_typestore(Stores.ROS2_HUMBLE)


def stamp_ns(t: float) -> int:
    """Time [s] -> integer nanoseconds."""
    return int(round(float(t) * 1e9))


def is_bag(path: str) -> bool:
    """A ROS 2 bag: an ``.mcap`` or ``.db3`` file, or a rosbag2 directory (``metadata.yaml``)."""
    p = Path(path)
    return p.suffix in (".mcap", ".db3") or (p.is_dir() and (p / "metadata.yaml").exists())


# ----- writing ----------------------------------------------------------------------------------
class BagWriter:
    """A run written as one MCAP file, period by period (the side writer of a run log).

    Parameters
    ----------
    path : str
        Output ``.mcap`` file; must not exist.
    camera : CameraParameters
        Intrinsics of both cameras (the ``camera_info`` topics).
    meta : dict, optional
        The run log's metadata, written once on ``/lvs/meta``.
    """

    def __init__(self, path: str, camera: CameraParameters, meta: dict | None = None) -> None:
        rosbag2, self._ts = _rosbags()
        self.path = self.check_path(path)
        self._dir = Path(self.path + ".partial")
        if self._dir.exists():
            shutil.rmtree(self._dir)
        self.camera = camera
        self._writer = rosbag2.Writer(self._dir, version=9, storage_plugin=rosbag2.StoragePlugin.MCAP)
        self._writer.open()
        self._conn = {topic: self._writer.add_connection(topic, msgtype, typestore=self._ts)
                      for topic, msgtype in TOPICS.items()}
        self._types = self._ts.types
        self.messages = 0
        self._meta_written = False
        if meta is not None:
            self.write_meta(meta)

    @staticmethod
    def check_path(path: str) -> str:
        """``path`` if a bag may be written there (an ``.mcap`` name, new, in a directory that
        exists), else BagError."""
        path = os.fspath(path)
        if not path.endswith(".mcap"):
            raise BagError(f"{path}: give a bag file name ending in .mcap")
        if os.path.exists(path):
            raise BagError(f"{path}: exists already; choose another name or remove it")
        if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            raise BagError(f"{path}: its directory does not exist")
        return path

    def write_meta(self, meta: dict) -> None:
        """The run log's metadata on ``/lvs/meta`` (once)."""
        if not self._meta_written:
            self._write("/lvs/meta", 0, self._types[STRING](data=json.dumps(meta, allow_nan=False)))
            self._meta_written = True

    def _write(self, topic: str, ns: int, msg: Any) -> None:
        self._writer.write(self._conn[topic], ns, self._ts.serialize_cdr(msg, TOPICS[topic]))
        self.messages += 1

    def _header(self, ns: int, frame_id: str):
        T = self._types
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                                             nanosec=ns % 10**9),
                                        frame_id=frame_id)

    def _joints(self, ns: int, names: list[str], position=(), velocity=()):
        return self._types[JOINTS](header=self._header(ns, ""), name=names,
                                   position=np.asarray(position, dtype=float),
                                   velocity=np.asarray(velocity, dtype=float), effort=np.zeros(0))

    def _point(self, ns: int, frame_id: str, xyz) -> Any:
        T = self._types
        x, y, z = (float(v) for v in xyz)
        return T[POINT](header=self._header(ns, frame_id), point=T["geometry_msgs/msg/Point"](x=x, y=y, z=z))

    def _camera_info(self, ns: int, eye: str):
        T, c = self._types, self.camera
        K = np.array([c.px, 0, c.u0, 0, c.py, c.v0, 0, 0, 1], dtype=float)
        P = np.array([c.px, 0, c.u0, 0, 0, c.py, c.v0, 0, 0, 0, 1, 0], dtype=float)
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                    do_rectify=False)
        return T[INFO](header=self._header(ns, f"lvs_{eye}_camera"), height=c.height, width=c.width,
                       distortion_model="plumb_bob", d=np.array([c.kud, 0, 0, 0, 0.0]), k=K,
                       r=np.eye(3).reshape(-1), p=P, binning_x=0, binning_y=0, roi=roi)

    def write(self, frame: dict[str, Any], images: dict[str, np.ndarray] | None = None) -> None:
        """One period: ``frame`` is the run log's row (:data:`lvs.runtime.log.FIELDS` names),
        ``images`` the RGB frames per eye (none for a converted log)."""
        ns = stamp_ns(frame["t"])
        for eye, img in (images or {}).items():
            data = encode_png(np.clip(np.rint(img), 0, 255).astype(np.uint8))
            self._write(f"/lvs/{eye}/image/compressed", ns, self._types[COMPRESSED](
                header=self._header(ns, f"lvs_{eye}_camera"), format="rgb8; png compressed bgr8", data=data))
            self._write(f"/lvs/{eye}/camera_info", ns, self._camera_info(ns, eye))
        names, pos = list(ARM_JOINTS), list(np.asarray(frame["joints"], dtype=float))
        alpha = frame.get("camera_angles")
        if alpha is not None and np.all(np.isfinite(alpha)):
            names += CAMERA_JOINTS
            pos += list(np.asarray(alpha, dtype=float))
        zeta = frame.get("neck_angle")
        if zeta is not None and math.isfinite(float(zeta)):
            names.append(NECK_JOINT)
            pos.append(float(zeta))
        self._write("/lvs/joint_states", ns, self._joints(ns, names, pos))
        self._write("/lvs/joint_command", ns, self._joints(ns, list(ARM_JOINTS),
                                                          velocity=frame["joint_velocity_cmd"]))
        for marker in MARKERS:
            for kind, field in (("measured", "raw"), ("smoothed", "smooth")):
                I = np.asarray(frame.get(f"{marker}_{field}", np.full(4, np.nan)), dtype=float)
                for i, eye in enumerate(EYES):  # (u^L, u^R, v^L, v^R)
                    self._write(f"/lvs/features/{marker}/{eye}/{kind}", ns,
                                self._point(ns, f"lvs_{eye}_camera", (I[i], I[2 + i], 0.0)))
        tj, ta = frame.get("truth_joints"), frame.get("truth_camera_angles")
        if tj is not None and np.all(np.isfinite(tj)):
            names, pos = list(ARM_JOINTS), list(np.asarray(tj, dtype=float))
            if ta is not None and np.all(np.isfinite(ta)):
                names += CAMERA_JOINTS
                pos += list(np.asarray(ta, dtype=float))
            self._write("/lvs/truth/joint_states", ns, self._joints(ns, names, pos))
        for marker in MARKERS:
            P = frame.get(f"truth_{marker}")
            if P is not None and np.all(np.isfinite(P)):
                self._write(f"/lvs/truth/{marker}", ns, self._point(ns, "sigma0", P))

    def close(self) -> None:
        """Finish the MCAP file and move it to :attr:`path` (idempotent)."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.close()
        inner = next(self._dir.glob("*.mcap"))
        os.replace(inner, self.path)
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class BagObserver:
    """The loop's observer (``observe(k, plant, percept, frame, events)``) that writes each
    period to a :class:`BagWriter`: the windows the tracker read pasted into a full frame
    of each eye (the whole image rendered at k = 1 by the plant's window renderer, or the
    full frame the tracker read)."""

    def __init__(self, writer: BagWriter, then=None) -> None:
        self.writer, self.then = writer, then

    def start(self, meta: dict) -> None:
        """The run log's metadata, before the first period."""
        self.writer.write_meta(meta)

    def observe(self, k: int, plant, percept, frame: dict, events: list) -> None:
        read = getattr(percept, "images", None) or {}
        windows = read.get("windows") or {}
        images = {}
        for eye in EYES:
            base = read.get(eye)
            if base is None:  # the whole image at k = 1, by the plant's window renderer (fast)
                W, H = plant.image_size
                base = plant.capture(eye, (0, 0, W, H), 1).image
            img = np.array(base, dtype=np.float32)
            H, W = img.shape[:2]
            for (_, e), (win, (u0, v0)) in windows.items():
                if e == eye:
                    h, w = win.shape[:2]
                    a, b = max(int(u0), 0), max(int(v0), 0)
                    a1, b1 = min(int(u0) + w, W), min(int(v0) + h, H)
                    if a1 > a and b1 > b:
                        img[b:b1, a:a1] = win[b - int(v0): b1 - int(v0), a - int(u0): a1 - int(u0), :3]
            images[eye] = img
        self.writer.write(frame, images)
        if self.then is not None:
            self.then.observe(k, plant, percept, frame, events)

    def close(self) -> None:
        try:
            if self.then is not None:
                self.then.close()
        finally:
            self.writer.close()


def convert_log(log, out: str) -> int:
    """Write a :class:`lvs.runtime.log.RunLog` as a bag without images; return the messages."""
    from lvs.runtime.log import FIELDS

    with BagWriter(out, log.camera, meta=log.meta) as w:
        for k in range(len(log)):
            w.write({name: log.data[name][k] for name in FIELDS if name in log.data})
        return w.messages


# ----- reading ----------------------------------------------------------------------------------
class Bag:
    """A bag opened for reading: :attr:`topics` (topic -> message type) and :meth:`messages`."""

    def __init__(self, path: str) -> None:
        rosbag2, self._ts = _rosbags()
        self.path = os.fspath(path)
        if not os.path.exists(self.path):
            raise BagError(f"bag {self.path}: no such file or directory")
        try:
            self._reader = rosbag2.Reader(self.path)
            self._reader.open()
        except (rosbag2.ReaderError, OSError, ValueError) as exc:
            text = " ".join(str(exc).split())
            raise BagError(f"bag {self.path}: not a readable ROS 2 bag ({text})") from None
        self.topics = {c.topic: c.msgtype for c in self._reader.connections}

    def require(self, option: str, topic: str, types: Sequence[str]) -> str:
        """The message type of ``topic``; BagError naming the topics the bag has when absent."""
        if topic not in self.topics:
            have = ", ".join(f"{t} ({m.rsplit('/', 1)[-1]})" for t, m in sorted(self.topics.items()))
            raise BagError(f"{option} {topic}: no such topic in {self.path}; it has {have or 'no topics'}")
        if self.topics[topic] not in types:
            raise BagError(f"{option} {topic}: is {self.topics[topic]}, expected "
                           f"{' or '.join(types)}")
        return self.topics[topic]

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, header stamp [ns] or log time when there is no header, message) in log-time order."""
        conns = [c for c in self._reader.connections if c.topic in set(topics)]
        for conn, t_log, raw in self._reader.messages(connections=conns):
            msg = self._ts.deserialize_cdr(raw, conn.msgtype)
            header = getattr(msg, "header", None)
            ns = t_log if header is None else header.stamp.sec * 10**9 + header.stamp.nanosec
            yield conn.topic, ns, msg

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_bag(path: str) -> Bag:
    """:class:`Bag` of ``path`` (``.mcap``, ``.db3`` or a rosbag2 directory)."""
    return Bag(path)


def image_frames(path: str, topic: str, grey: bool = False) -> Iterator[tuple[str, np.ndarray]]:
    """``(name, image)`` per message of an image topic, in log-time order, named
    ``TOPIC@SEC.NANOSEC`` by its header stamp: RGB (h, w, 3) uint8, or grey (h, w) uint8."""
    with Bag(path) as bag:
        bag.require("--topic", topic, IMAGE_TYPES)
        for _, ns, msg in bag.messages([topic]):
            img = image_of(msg, topic)
            yield f"{topic}@{ns // 10**9}.{ns % 10**9:09d}", to_grey(img) if grey else img


def image_of(msg: Any, where: str) -> np.ndarray:
    """RGB uint8 (h, w, 3) of an ``Image`` or ``CompressedImage`` message."""
    try:
        if hasattr(msg, "encoding"):
            return decode_raw(msg.data, msg.encoding, int(msg.height), int(msg.width), int(msg.step))
        return decode_compressed(msg.data, msg.format)
    except CodecError as exc:
        raise BagError(f"{where}: {exc}") from None


def camera_of(msg: Any) -> CameraParameters:
    """The intrinsics of a ``CameraInfo`` (K's px, py, u0, v0 and the image size); its
    distortion is not read (:func:`lvs.calibration.bag.log_from_bag` says so when it is not 0)."""
    K = np.asarray(msg.k, dtype=float)
    return CameraParameters(px=float(K[0]), py=float(K[4]), u0=float(K[2]), v0=float(K[5]),
                            width=int(msg.width), height=int(msg.height))


