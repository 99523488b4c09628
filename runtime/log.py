"""The run log: one format for recordings (``lvs record``) and servo runs (``lvs servo``).

Format
------
One ``.npz`` file (a zip of ``.npy`` arrays) that numpy alone reads without pickle::

    d = np.load("run.npz", allow_pickle=False)
    meta = json.loads(str(d["meta"]))      # metadata, JSON text in a 0-d unicode array
    t, joints = d["t"], d["joints"]        # per-frame fields, first axis = frame

Per-frame fields (N = number of frames; SI units, pixels for features):

============================  ========  ==========================================================
field                         shape     meaning
============================  ========  ==========================================================
``t``                         (N,)      time [s], non-decreasing
``joints``                    (N, 3)    arm joints (j0, j1, j2) as the encoders report [rad]
``joint_velocity_cmd``        (N, 3)    joint velocity commanded for the interval t[k]..t[k+1]
                                        [rad/s]
``camera_angles``             (N, 3)    (alpha_L, alpha_R, alpha_D) as the encoders report [rad];
                                        NaN when not measured (and possibly wrong)
``neck_angle``                (N,)      neck zeta as its encoder reports [rad]; NaN for a head
                                        without a neck and in logs written before it existed
``hand_raw``, ``hand_smooth`` (N, 4)    hand features (u^L, u^R, v^L, v^R) [px] in the order of
                                        eq (8), raw tracker output and smoother output; NaN when
                                        invalid
``target_raw``,               (N, 4)    the same for the target
``target_smooth``
``hand_valid``,               (N,)      bool: the (smoothed) feature of this frame is usable
``target_valid``
``cameras_moving``            (N,)      bool: the camera joints were commanded to move during
                                        the interval t[k]..t[k+1] (the differential fit uses
                                        only pairs of frames between which they were still)
``truth_joints``              (N, 3)    simulator ground truth, for evaluation only [rad]
``truth_camera_angles``       (N, 3)    [rad]
``truth_hand``,               (N, 3)    hand / target position in Sigma_0 [m]
``truth_target``
``truth_hand_px``,            (N, 4)    exact projections (u^L, u^R, v^L, v^R) [px]
``truth_target_px``
``marker_state``              (N, 2)    int, hand and target: 0 measured, 1 coasting (the smoother
                                        predicted: missed, rejected or ambiguous measurement),
                                        2 lost or not yet acquired; -1 unknown (a v1 log)
``blob_state``                (N, 2, 2) int, [marker, eye]: 0 found, 1 found but partial (hidden
                                        in part, cut, on the border), 2 ambiguous (a look-alike
                                        nearby), 3 not found; -1 unknown
``window_px``                 (N, 2, 2, [marker, eye]: (u0, v0, w, h, k) of the image the tracker
                              5)        read (a window rendered at k x k samples a pixel, or the
                                        whole image at k = 1) [px]; NaN where it read none
``predicted_px``              (N, 2, 4) the smoothers' prediction of hand and target for this frame,
                                        made before its measurement [px]; NaN without a track
``occluder_position``,        (N, 3)    centre of a fault's occluder / distractor sphere in
``distractor_position``                 Sigma_0 [m]; NaN while there is none
============================  ========  ==========================================================

``truth_*`` fields are NaN when no ground truth exists (a real robot); nothing but evaluation
code may read them. ``meta`` holds ``schema_version``, ``kind`` (``record`` or ``servo``),
``geometry`` (:meth:`lvs.model.geometry.Geometry.to_cli_dict`), ``camera`` (px, py, u0, v0, width,
height), ``seed``, ``package_version``, ``created_utc`` and a free-form ``extra`` dict (a servo run puts
its spec there, and ``events``, ``[[t_s, text], ...]``, the loop's and the faults' events,
rewritten as they happen), and ``complete``: false in every rewrite while the run goes on and
in the last one of a run cut short (Ctrl-C, an error; a kill leaves the last periodic rewrite),
true once the run ended as planned (absent in logs written before it existed).

Schema version 2 added ``marker_state``, ``blob_state``, ``window_px``, ``predicted_px`` and the two sphere
positions; a version-1 log still loads, with those fields unknown (-1) or NaN.

Durability: :class:`RunLogWriter` keeps the frames in memory and rewrites the whole file
atomically (temporary file + ``os.replace``) at most about once a second and at close, so a
Ctrl-C or a kill leaves the last complete file, missing at most about the last second. The
interval grows when a rewrite gets expensive: the next rewrite waits at least ten times as
long as the last one took, so writing takes at most about a tenth of the run's time.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import time
import zipfile
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import numpy as np

from lvs.model.camera import CameraParameters

__all__ = ["SCHEMA_VERSION", "FIELDS", "MARKER_STATES", "BLOB_STATES", "LogError", "RunLog",
           "RunLogWriter", "MemoryLog", "load_log",
           "package_version"]

SCHEMA_VERSION = 2
#: Versions :func:`load_log` reads; fields added since an older one are filled (:data:`ADDED`).
READABLE_VERSIONS = (1, 2)
KINDS = ("record", "servo")


class LogError(ValueError):
    """A run log that cannot be written or read (missing, corrupt, wrong version, bad field)."""


@dataclass(frozen=True)
class _Field:
    shape: tuple[int, ...]  # trailing shape of one frame
    dtype: type             # float, int or bool
    nan: str                # 'never', 'invalid' (NaN allowed only where *_valid is False), 'allowed'
    required: bool          # must be given to RunLogWriter.append


FIELDS: dict[str, _Field] = {
    "t": _Field((), float, "never", True),
    "joints": _Field((3,), float, "never", True),
    "joint_velocity_cmd": _Field((3,), float, "never", True),
    "camera_angles": _Field((3,), float, "allowed", False),
    "neck_angle": _Field((), float, "allowed", False),
    "hand_raw": _Field((4,), float, "invalid", True),
    "hand_smooth": _Field((4,), float, "invalid", True),
    "target_raw": _Field((4,), float, "invalid", True),
    "target_smooth": _Field((4,), float, "invalid", True),
    "hand_valid": _Field((), bool, "never", True),
    "target_valid": _Field((), bool, "never", True),
    "cameras_moving": _Field((), bool, "never", True),
    "truth_joints": _Field((3,), float, "allowed", False),
    "truth_camera_angles": _Field((3,), float, "allowed", False),
    "truth_hand": _Field((3,), float, "allowed", False),
    "truth_target": _Field((3,), float, "allowed", False),
    "truth_hand_px": _Field((4,), float, "allowed", False),
    "truth_target_px": _Field((4,), float, "allowed", False),
    "marker_state": _Field((2,), int, "never", False),
    "blob_state": _Field((2, 2), int, "never", False),
    "window_px": _Field((2, 2, 5), float, "allowed", False),
    "predicted_px": _Field((2, 4), float, "allowed", False),
    "occluder_position": _Field((3,), float, "allowed", False),
    "distractor_position": _Field((3,), float, "allowed", False),
}
#: Fields added in schema version 2: absent from a version-1 file, read as unknown.
ADDED = ("marker_state", "blob_state", "window_px", "predicted_px", "occluder_position",
         "distractor_position")
#: Codes of ``marker_state`` and ``blob_state``.
MARKER_STATES = ("measured", "coasting", "lost")
BLOB_STATES = ("found", "partial", "ambiguous", "missing")
_STRICT = [name for name, spec in FIELDS.items() if spec.dtype is float and spec.nan != "allowed"]
_LOOSE = [name for name, spec in FIELDS.items() if spec.dtype is float and spec.nan == "allowed"]
#: Fields added within version 2: a file of any version written before them lacks them, read
#: as unknown (NaN).
LATER = ("neck_angle",)
_VALIDITY = {"hand_raw": "hand_valid", "hand_smooth": "hand_valid",
             "target_raw": "target_valid", "target_smooth": "target_valid"}
_CAMERA_KEYS = ("px", "py", "u0", "v0", "width", "height")
#: What an omitted optional field is stored as (one frame): NaN for floats, -1 for integers.
_UNKNOWN = {name: -1 if spec.dtype is int else np.nan for name, spec in FIELDS.items()}
_FIELD_NAMES = frozenset(FIELDS)
#: Columns of each float field in the writer's row of one frame's floats: the fields where
#: NaN is not allowed first (_STRICT), then the others, so that checking a frame is two
#: slices of one row (RunLogWriter.append).
_COLUMNS: dict[str, int] = {}
for _name in _STRICT + _LOOSE:
    _COLUMNS[_name] = sum(math.prod(FIELDS[n].shape) for n in _COLUMNS)
_N_STRICT = sum(math.prod(FIELDS[n].shape) for n in _STRICT)
_N_FLOATS = sum(math.prod(FIELDS[n].shape) for n in _COLUMNS)
del _name
#: The float fields in column order, with what an omitted one writes: a frame's floats are
#: gathered as numbers and written as one row (RunLogWriter.append).
_FLOAT_PLAN = [(n, FIELDS[n].shape, FIELDS[n].required, [math.nan] * math.prod(FIELDS[n].shape))
               for n in _COLUMNS]
_OTHER_PLAN = [(n, spec.shape, spec.required) for n, spec in FIELDS.items() if spec.dtype is not float]


def package_version() -> str:
    """Installed version of binocular-lvs, or ``"source"`` when run from a source tree."""
    try:
        return version("binocular-lvs")
    except PackageNotFoundError:
        return "source"


@dataclass(frozen=True)
class RunLog:
    """A loaded run log: ``meta`` (dict) and ``data`` (field name -> array, see module doc).

    Fields are also attributes: ``log.joints`` is ``log.data["joints"]``.
    """

    meta: dict[str, Any]
    data: dict[str, np.ndarray]
    path: str = ""

    def __getattr__(self, name: str) -> np.ndarray:
        data = object.__getattribute__(self, "data")
        if name in data:
            return data[name]
        raise AttributeError(name)

    def __len__(self) -> int:
        return len(self.data["t"])

    @property
    def camera(self):
        """The intrinsics of the metadata as :class:`lvs.model.camera.CameraParameters`."""
        return CameraParameters(**self.meta["camera"])


# ----- validation shared by writer and reader --------------------------------------------------
def _check_meta(meta: dict[str, Any], where: str) -> None:
    if not isinstance(meta, dict):
        raise LogError(f"{where}: metadata is not a JSON object")
    version = meta.get("schema_version")
    if version not in READABLE_VERSIONS:
        raise LogError(f"{where}: schema version {version!r}, this lvs reads versions "
                       f"{', '.join(map(str, READABLE_VERSIONS))};"
                       f" re-record the run or use the lvs version that wrote it")
    if meta.get("kind") not in KINDS:
        raise LogError(f"{where}: metadata 'kind' is {meta.get('kind')!r}, expected one of {KINDS}")
    if not isinstance(meta.get("geometry"), dict):
        raise LogError(f"{where}: metadata has no 'geometry' object")
    cam = meta.get("camera")
    if not isinstance(cam, dict) or not set(_CAMERA_KEYS) <= set(cam) <= set(_CAMERA_KEYS) | {"kud", "kdu"}:
        raise LogError(f"{where}: metadata 'camera' must hold exactly {', '.join(_CAMERA_KEYS)} "
                       "(and optionally kud, kdu)")
    for k in cam:
        v = cam[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise LogError(f"{where}: camera {k} is {v!r}, not a finite number")
    if cam["px"] <= 0 or cam["py"] <= 0 or cam["width"] < 1 or cam["height"] < 1:
        raise LogError(f"{where}: camera px, py, width, height must be positive")


def _check_field(name: str, a: np.ndarray, n: int, where: str) -> None:
    spec = FIELDS[name]
    if a.shape != (n, *spec.shape):
        raise LogError(f"{where}: field {name!r} has shape {a.shape}, expected {(n, *spec.shape)}")
    if spec.dtype is bool:
        if a.dtype != np.bool_:
            raise LogError(f"{where}: field {name!r} has dtype {a.dtype}, expected bool")
        return
    if spec.dtype is int:
        if a.dtype.kind not in "iu":
            raise LogError(f"{where}: field {name!r} has dtype {a.dtype}, expected integer")
        return
    if a.dtype.kind != "f":
        raise LogError(f"{where}: field {name!r} has dtype {a.dtype}, expected float")
    if np.isinf(a).any():
        raise LogError(f"{where}: field {name!r} contains inf")
    if spec.nan == "never" and np.isnan(a).any():
        k = int(np.argwhere(np.isnan(a))[0][0])
        raise LogError(f"{where}: field {name!r} contains NaN (frame {k}); it must always be finite")


def _check_frames(data: dict[str, np.ndarray], where: str) -> None:
    n = len(data["t"]) if data["t"].ndim == 1 else -1
    if n < 0:
        raise LogError(f"{where}: field 't' must be one-dimensional, got shape {data['t'].shape}")
    for name in FIELDS:
        _check_field(name, data[name], n, where)
    if n > 1 and np.any(np.diff(data["t"]) < 0):
        k = int(np.argmax(np.diff(data["t"]) < 0)) + 1
        raise LogError(f"{where}: time goes backwards at frame {k}")
    for name, valid in _VALIDITY.items():
        bad = data[valid] & ~np.isfinite(data[name]).all(axis=1)
        if bad.any():
            raise LogError(f"{where}: field {name!r} is NaN in frame {int(np.argmax(bad))} "
                           f"although {valid} is True")


# ----- writing ----------------------------------------------------------------------------------
class RunLogWriter:
    """Append frames to a run log that survives Ctrl-C and kills.

    Parameters
    ----------
    path : str
        Output ``.npz`` file; written at once (with zero frames), then rewritten atomically.
    kind : {"record", "servo"}
    geometry : lvs.model.geometry.Geometry
        Stored as ``geometry.to_cli_dict()``.
    camera : lvs.model.camera.CameraParameters
        Intrinsics of both cameras.
    seed : int or None
    extra : dict, optional
        Free-form JSON-serialisable metadata (the motion, the region, the law, ...).
    flush_interval_s : float
        Longest wall time between rewrites (default 1 s), stretched so that rewriting
        stays below ~10 % of the wall time.

    Use as a context manager, or call :meth:`close`; :meth:`append` takes one frame.
    """

    def __init__(self, path: str, *, kind: str, geometry, camera, seed: int | None = None,
                 extra: dict[str, Any] | None = None, flush_interval_s: float = 1.0) -> None:
        self.path = os.fspath(path)
        self.meta: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION, "kind": kind,
            "geometry": geometry.to_cli_dict(),
            "camera": camera.to_dict(),
            "seed": seed, "package_version": package_version(),
            "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "extra": extra or {},
            "complete": False,
        }
        _check_meta(self.meta, f"log {self.path}")
        try:
            self._meta_text = json.dumps(self.meta, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise LogError(f"log {self.path}: metadata is not JSON-serialisable ({exc})") from None
        self.flush_interval_s = float(flush_interval_s)
        self._n = 0
        self._allocate(64)
        self._last_flush = time.monotonic()
        self._interval = self.flush_interval_s
        self._closed = False
        self.flush()

    def __len__(self) -> int:
        return self._n

    def _allocate(self, rows: int) -> None:
        """Buffers for ``rows`` frames, the frames so far copied in. The float fields are
        views of one (rows, :data:`_N_FLOATS`) array, so one frame's floats are one row."""
        floats = np.empty((rows, _N_FLOATS))
        buf = {}
        for name, spec in FIELDS.items():
            if spec.dtype is float:
                inner = tuple(floats.itemsize * math.prod(spec.shape[i + 1:]) for i in range(len(spec.shape)))
                buf[name] = np.lib.stride_tricks.as_strided(
                    floats[:, _COLUMNS[name]:], (rows, *spec.shape), (floats.strides[0], *inner))
            else:
                buf[name] = np.empty((rows, *spec.shape), dtype=spec.dtype)
            if self._n:
                buf[name][: self._n] = self._buf[name][: self._n]
        self._floats, self._buf = floats, buf

    def update_extra(self, **items: Any) -> None:
        """Add JSON-ready entries to ``meta["extra"]`` (e.g. fault events); written at the
        next flush."""
        extra = {**self.meta["extra"], **items}
        try:
            text = json.dumps({**self.meta, "extra": extra}, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise LogError(f"log {self.path}: extra metadata is not JSON-serialisable ({exc})") from None
        self.meta["extra"], self._meta_text = extra, text

    def append(self, **frame: Any) -> None:
        """Append one frame; keyword names and shapes are those of :data:`FIELDS`.

        ``camera_angles`` and the ``truth_*`` fields may be omitted (stored as NaN); the
        features of an invalid marker may be NaN. Raises :class:`LogError` on a missing or
        unknown field, a wrong shape, or a NaN/inf where it is not allowed.
        """
        if self._closed:
            raise LogError(f"log {self.path}: append after close")
        if not frame.keys() <= _FIELD_NAMES:
            unknown = frame.keys() - _FIELD_NAMES
            raise LogError(f"log {self.path}: unknown field(s) {sorted(unknown)}; known: {list(FIELDS)}")
        if self._n == len(self._floats):
            self._allocate(2 * self._n)
        n, buf = self._n, self._buf
        usual = True  # every value an array of its field's shape (or a number for a scalar field)
        floats = []   # the float fields' numbers in column order: row n of the float buffer
        for name, shape, required, unknown in _FLOAT_PLAN:
            value = frame.get(name)
            if value is None:
                if required:
                    raise LogError(f"log {self.path}: frame {n} lacks required field {name!r}")
                floats += unknown
            elif not shape and isinstance(value, (float, int)):
                floats.append(value)
            elif isinstance(value, (np.ndarray, np.generic)) and value.shape == shape:
                floats += (value if value.ndim == 1 else value.reshape(-1)).tolist()
            else:
                usual = False  # written below, after the field-by-field check
        if usual:
            self._floats[n] = floats
        for name, shape, required in _OTHER_PLAN:
            value = frame.get(name)
            if value is None:
                if required:  # (frame n is not counted yet: what was written is dropped)
                    raise LogError(f"log {self.path}: frame {n} lacks required field {name!r}")
                value = _UNKNOWN[name]
            elif not (value.shape == shape if isinstance(value, (np.ndarray, np.generic))
                      else not shape and isinstance(value, (float, int))):
                usual = False
            if usual:
                buf[name][n] = value
        # such a frame with finite numbers where NaN is not allowed (a finite sum; one that
        # overflowed is checked below) and no inf is valid at a glance; any other field by field
        loose = floats[_N_STRICT:]
        if not (usual and math.isfinite(sum(floats[:_N_STRICT]))
                and math.inf not in loose and -math.inf not in loose):
            row = {name: _unknown(spec, ()) if frame.get(name) is None
                   else np.asarray(frame[name], dtype=spec.dtype) for name, spec in FIELDS.items()}
            _check_frames({name: a[None] for name, a in row.items()}, f"log {self.path}, frame {n}")
            for name, a in row.items():
                buf[name][n] = a
        if n and buf["t"][n] < buf["t"][n - 1]:
            raise LogError(f"log {self.path}: frame {n} has t={float(buf['t'][n])}, "
                           f"before the previous frame")
        self._n += 1
        if time.monotonic() - self._last_flush >= self._interval:
            self.flush()

    def flush(self) -> None:
        """Rewrite the file atomically with every frame so far."""
        tmp = f"{self.path}.tmp{os.getpid()}"
        t0 = time.monotonic()
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, meta=np.array(self._meta_text),
                         **{name: a[: self._n] for name, a in self._buf.items()})
            os.replace(tmp, self.path)
        except BaseException as exc:  # a Ctrl-C mid-write included: no temporary file left
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            if isinstance(exc, OSError):
                raise LogError(f"log {self.path}: cannot write ({exc.strerror or exc})") from None
            raise
        now = time.monotonic()
        self._interval = max(self.flush_interval_s, 10.0 * (now - t0))
        self._last_flush = now

    def close(self, complete: bool = True) -> None:
        """Write every frame and close; further appends are an error. ``complete`` marks the
        header (``meta["complete"]``): True for a run that ended as planned, False for one cut
        short (an exception, Ctrl-C). A run that fails before its first frame leaves no file."""
        if self._closed:
            return
        self._closed = True
        if not complete and self._n == 0:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            return
        self.meta["complete"] = bool(complete)
        self._meta_text = json.dumps(self.meta, allow_nan=False)
        self.flush()

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, exc_type, *exc: object) -> None:
        self.close(complete=exc_type is None)


# ----- reading ----------------------------------------------------------------------------------
def load_log(path: str) -> RunLog:
    """Read and validate a run log written by :class:`RunLogWriter`.

    Raises
    ------
    LogError
        One line naming the problem: missing or empty file, not an npz (truncated or
        corrupt), no or unreadable metadata, wrong schema version, a missing field, a
        wrong shape or dtype, NaN or inf where not allowed, time going backwards.
    """
    path = os.fspath(path)
    where = f"log {path}"
    if not os.path.exists(path):
        raise LogError(f"{where}: no such file")
    if os.path.isdir(path):
        raise LogError(f"{where}: is a directory, expected an .npz run log")
    if os.path.getsize(path) == 0:
        raise LogError(f"{where}: file is empty")
    with open(path, "rb") as fh:
        magic = fh.read(6)
    if magic == b"\x93NUMPY":
        raise LogError(f"{where}: is a single .npy array, not an .npz run log")
    if not magic.startswith(b"PK"):
        raise LogError(f"{where}: not an .npz (zip) file (truncated or corrupt); "
                       f"expected a run log written by lvs record or lvs servo")
    try:
        z = np.load(path, allow_pickle=False)
        with z:
            names = set(z.files)
            if "meta" not in names:
                raise LogError(f"{where}: has no 'meta' entry; not an lvs run log")
            old = _version_of(z["meta"]) == 1
            missing = [n for n in FIELDS
                       if n not in names and not (old and n in ADDED) and n not in LATER]
            if missing:
                raise LogError(f"{where}: lacks field(s) {', '.join(missing)}")
            meta_arr = z["meta"]
            data = {n: z[n] for n in FIELDS if n in names}
    except LogError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        text = " ".join(str(exc).split()) or type(exc).__name__
        if "pickle" in text.lower() or "object arrays" in text.lower():
            raise LogError(f"{where}: holds pickled (object) data; lvs reads plain arrays only, "
                           f"never pickle") from None
        raise LogError(f"{where}: not a readable .npz file (truncated or corrupt: {text})") from None
    if meta_arr.shape != () or meta_arr.dtype.kind != "U":
        raise LogError(f"{where}: 'meta' is not a JSON text entry")
    try:
        meta = json.loads(str(meta_arr))
    except json.JSONDecodeError as exc:
        raise LogError(f"{where}: metadata is not valid JSON ({exc.msg})") from None
    _check_meta(meta, where)
    n = len(data["t"])
    for name in ADDED + LATER:  # an older log: the fields it predates are unknown
        if name not in data:
            data[name] = _unknown(FIELDS[name], (n,))
    _check_frames(data, where)
    return RunLog(meta=meta, data=data, path=path)


def _unknown(spec: _Field, lead: tuple[int, ...]) -> np.ndarray:
    """An omitted or predated field: NaN for floats, -1 for integers."""
    return np.full((*lead, *spec.shape), -1 if spec.dtype is int else np.nan, dtype=spec.dtype)


def _version_of(meta_arr: np.ndarray):
    """The schema version in a file's meta entry, or None if unreadable (reported later)."""
    try:
        return json.loads(str(meta_arr)).get("schema_version")
    except (ValueError, AttributeError):
        return None


class MemoryLog:
    """A run log kept in memory (the kinematic loop's many short runs): the same ``append``
    as :class:`lvs.runtime.log.RunLogWriter`, frames as lists of arrays in :attr:`frames`.

    A batch of episodes appends with ``row``, the (R,) episodes whose rows the period's fields
    hold (a field without that leading axis, such as ``t``, is every row's): :meth:`episodes`
    gives one field per episode, its periods in order, and :attr:`extras` one dict each.
    ``fields`` keeps only the fields named (a basin of a thousand episodes needs its joints).
    """

    def __init__(self, fields: tuple[str, ...] | None = None) -> None:
        self.frames: dict[str, list] = {}
        self.extra: dict = {}
        self.rows: list[np.ndarray] = []
        self.extras: dict[int, dict] = {}
        self.fields = None if fields is None else frozenset(fields)  # None: every field

    def append(self, row: np.ndarray | None = None, **frame) -> None:
        if row is not None:
            self.rows.append(np.asarray(row))
        for name, value in frame.items():
            if self.fields is None or name in self.fields:
                self.frames.setdefault(name, []).append(value)

    def update_extra(self, row: int | None = None, **items) -> None:
        (self.extra if row is None else self.extras.setdefault(row, {})).update(items)

    def flush(self) -> None:
        """Nothing to write."""

    def array(self, name: str) -> np.ndarray:
        """One field over all frames, first axis = frame."""
        return np.array(self.frames[name], dtype=float)

    def episodes(self, name: str, n: int | None = None) -> list[np.ndarray]:
        """A batch's field per episode: ``[episode 0's (frames_0, ...), ...]`` (``n``: the
        number of episodes, default one past the largest row)."""
        if getattr(self, "_order", (None,))[0] != (len(self.rows), n):  # one sort for every field
            rows = np.concatenate(self.rows)
            m = int(rows.max()) + 1 if n is None else n
            ends = np.cumsum(np.bincount(rows, minlength=m)).tolist()
            self._order = ((len(self.rows), n), np.argsort(rows, kind="stable"),
                           list(zip([0] + ends[:-1], ends, strict=True)))
        _, order, bounds = self._order
        values = [np.broadcast_to(np.asarray(v, dtype=float), (len(r),) + np.shape(v)[1:])
                  if np.ndim(v) == 0 or np.shape(v)[0] != len(r) else np.asarray(v, dtype=float)
                  for v, r in zip(self.frames[name], self.rows, strict=True)]
        every = np.concatenate(values)[order]
        return [every[a:b] for a, b in bounds]  # np.split's views, without its per-piece overhead
