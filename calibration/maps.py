"""The calibrated map of eq (5)/(8) as a file (MAP.json), and the paper's fitting region.

A :class:`CalibrationMap` is what ``lvs calibrate`` writes and ``lvs servo --map`` reads:
``R`` (3x3, binocular coordinates -> joints, rad/rad), ``C`` (3, rad; ``None`` for the
differential mode, which has no intercept), ``R_px = R T`` (3x4, pixel features -> joints,
rad/px, eq 8), and how it was obtained. It is always stored 3x3: the planar fit of the
paper's level plane fills the (j1, j2) x (gamma, theta) block and leaves the j0 row and
the delta column zero, exactly as eq (6) writes it.

MAP.json keys (schema version :data:`MAP_SCHEMA_VERSION`): ``schema_version``, ``R``, ``C_rad``
(maps written before it was named ``C``: still read), ``R_px``, ``mode``
(absolute|differential|model|online), ``form`` (atan|linear), ``dims``
(planar|3d), ``robust`` (bool), ``residual_rms_deg`` (per joint j0..j2 for absolute and
model; per visual coordinate gamma, theta, delta for differential, see ``residual_space``),
``residual_space`` (joint|visual), ``condition_number``, ``samples``, ``coverage`` (share of
the region's 5-degree cells holding data, 0..1), ``region_deg`` ({"j0_deg": [lo, hi], ...}),
``camera`` (px, py, u0, v0, width, height: what R_px assumes), ``provenance`` (``source``,
``log_sha256``, ``log_path``, ``created_utc``, ``package_version``).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["MAP_SCHEMA_VERSION", "MapError", "CalibrationMap", "load_map", "PAPER_REGION",
           "PAPER_REGION_DEG", "REGION_3D", "in_region", "region_to_deg", "region_from_deg", "now_utc",
           "row_relative", "check_R", "MAX_R_CONDITION", "R_SCALE_RANGE"]

MAP_SCHEMA_VERSION = 1

PAPER_REGION = np.radians([[0.0, 0.0], [20.0, 60.0], [60.0, 100.0]])
"""The paper's fitting region (Sec 2.4): j0 = 0, 20 <= j1 <= 60 deg, 60 <= j2 <= 100 deg (the
arm in its level plane); rows j0, j1, j2, columns (low, high) [rad]. The one place these
numbers are written."""

PAPER_REGION_DEG = {f"j{i}": (round(float(lo), 9), round(float(hi), 9))
                    for i, (lo, hi) in enumerate(np.degrees(PAPER_REGION))}
""":data:`PAPER_REGION` in degrees: ``{"j0": (lo, hi), "j1": ..., "j2": ...}``."""

REGION_3D = PAPER_REGION + np.radians([[-20.0, 20.0], [0.0, 0.0], [0.0, 0.0]])
"""The paper's region with j0 in use (+-20 deg), for the 3-D map [rad]."""

MODES = ("absolute", "differential", "model", "online")
FORMS = ("atan", "linear")
DIMS = ("planar", "3d")


class MapError(ValueError):
    """A MAP.json that cannot be read or written (missing, corrupt, wrong schema, bad entry)."""


def now_utc() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def in_region(j: np.ndarray, region: np.ndarray = PAPER_REGION, tol: float = 1e-9,
              joints: tuple[int, ...] = (0, 1, 2)) -> np.ndarray | bool:
    """Whether joint vectors lie in a region (bounds included, widened by ``tol``).

    Parameters
    ----------
    j : array_like, shape (..., 3)
        Joint angles [rad].
    region : array_like, shape (3, 2)
        (low, high) of j0, j1, j2 [rad]; default :data:`PAPER_REGION`.
    tol : float
        Slack on every bound [rad].
    joints : tuple of int
        The joints checked (``(1, 2)``: the arm plane's joints only).

    Returns
    -------
    bool or ndarray of bool, shape (...)
    """
    j = np.asarray(j, dtype=float)[..., list(joints)]
    r = np.asarray(region, dtype=float)[list(joints)]
    inside = np.all((j >= r[:, 0] - tol) & (j <= r[:, 1] + tol), axis=-1)
    return bool(inside) if inside.ndim == 0 else inside


def region_to_deg(region: np.ndarray) -> dict[str, list[float]]:
    """Region (3, 2) [rad] -> ``{"j0_deg": [lo, hi], "j1_deg": ..., "j2_deg": ...}``."""
    r = np.degrees(np.asarray(region, dtype=float))
    return {f"j{i}_deg": [round(float(r[i, 0]), 6), round(float(r[i, 1]), 6)] for i in range(3)}


def region_from_deg(d: dict[str, Any]) -> np.ndarray:
    """Inverse of :func:`region_to_deg`; raises ValueError on a malformed region."""
    try:
        r = np.array([[float(d[f"j{i}_deg"][0]), float(d[f"j{i}_deg"][1])] for i in range(3)])
    except (KeyError, TypeError, IndexError, ValueError):
        raise ValueError("region must be {'j0_deg': [lo, hi], 'j1_deg': [...], 'j2_deg': [...]}") from None
    if not np.isfinite(r).all() or np.any(r[:, 1] < r[:, 0]):
        raise ValueError("region bounds must be finite with lo <= hi")
    return np.radians(r)


def row_relative(R: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """``|R - R_ref|`` per entry over the largest ``|entry|`` of that row of ``R_ref``."""
    R, R_ref = np.atleast_2d(R), np.atleast_2d(R_ref)
    return np.abs(R - R_ref) / np.max(np.abs(R_ref), axis=1, keepdims=True)


@dataclass(frozen=True)
class CalibrationMap:
    """A linear map of eq (5) with its pixel form (eq 8) and its provenance.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        ``j = R V + C``, V = (gamma, theta, delta) [rad], j = (j0, j1, j2) [rad].
    C : ndarray, shape (3,), or None
        Intercept [rad]; None when unknown (differential and online modes). With cameras fixed and
        their angles not logged, C includes the (constant) camera angles.
    R_px : ndarray, shape (3, 4)
        ``R T`` of eq (8) in pixels: joint step [rad] per pixel feature difference
        (u^L, u^R, v^L, v^R); for the atan form it is the linearisation at the image centre.
    mode, form, dims : str
    robust : bool
    residual_rms_deg : ndarray, shape (3,)
    residual_space : {"joint", "visual"}
    condition_number : float
    samples : int
    coverage : float
    region : ndarray, shape (3, 2) [rad]
    camera : dict
        px, py, u0, v0, width, height.
    provenance : dict
    """

    R: np.ndarray
    C: np.ndarray | None
    R_px: np.ndarray
    mode: str
    form: str
    dims: str
    robust: bool
    residual_rms_deg: np.ndarray
    residual_space: str
    condition_number: float
    samples: int
    coverage: float
    region: np.ndarray
    camera: dict[str, float]
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def R_condition_number(self) -> float:
        """Condition number of R's fitted block (planar: the (j1, j2) x (gamma, theta) block),
        the factor by which R amplifies a relative error of the image error into the step;
        not :attr:`condition_number`, which is the data's."""
        rows, cols = ([1, 2], [0, 1]) if self.dims == "planar" else ([0, 1, 2], [0, 1, 2])
        return float(np.linalg.cond(np.asarray(self.R)[np.ix_(rows, cols)]))

    def to_json_dict(self) -> dict[str, Any]:
        """The MAP.json object (plain lists and numbers)."""
        return {
            "schema_version": MAP_SCHEMA_VERSION,
            "R": np.asarray(self.R).tolist(),
            "C_rad": None if self.C is None else np.asarray(self.C).tolist(),
            "R_px": np.asarray(self.R_px).tolist(),
            "mode": self.mode, "form": self.form, "dims": self.dims, "robust": bool(self.robust),
            "residual_rms_deg": np.asarray(self.residual_rms_deg).tolist(),
            "residual_space": self.residual_space,
            "condition_number": float(self.condition_number), "samples": int(self.samples),
            "coverage": float(self.coverage), "region_deg": region_to_deg(self.region),
            "camera": dict(self.camera), "provenance": dict(self.provenance),
        }

    def save(self, path: str) -> None:
        """Write MAP.json atomically (temporary file, fsync, ``os.replace``)."""
        path = os.fspath(path)
        check_R(self.R, self.dims, f"map {path}: refusing to write it:")  # what is written can be read
        try:
            text = json.dumps(self.to_json_dict(), indent=2, allow_nan=False)
        except ValueError:
            raise MapError(f"map {path}: refusing to write a map with NaN or inf entries") from None
        tmp = f"{path}.tmp{os.getpid()}"
        try:
            with open(tmp, "w") as fh:
                fh.write(text + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except OSError as exc:
            raise MapError(f"map {path}: cannot write ({exc.strerror or exc})") from None

    @classmethod
    def from_json_dict(cls, d: Any, where: str = "map") -> CalibrationMap:
        """Validate a MAP.json object; raises :class:`MapError` naming the first problem."""
        if not isinstance(d, dict):
            raise MapError(f"{where}: top level is not a JSON object")
        if "schema_version" not in d and "R" not in d:
            raise MapError(f"{where}: not a map (no R in it); give the MAP.json written by lvs "
                           "calibrate, lvs learn or lvs analyze geometry --map-out")
        if d.get("schema_version") != MAP_SCHEMA_VERSION:
            raise MapError(f"{where}: schema version {d.get('schema_version')!r}, this lvs reads "
                           f"version {MAP_SCHEMA_VERSION}; re-run lvs calibrate")
        if "C" in d and "C_rad" not in d:  # maps written before C carried its unit
            d = {**d, "C_rad": d["C"]}
        required = ("R", "C_rad", "R_px", "mode", "form", "dims", "robust", "residual_rms_deg",
                    "residual_space", "condition_number", "samples", "coverage", "region_deg",
                    "camera", "provenance")
        missing = [k for k in required if k not in d]
        if missing:
            raise MapError(f"{where}: lacks key(s) {', '.join(missing)}")

        def matrix(key: str, shape: tuple[int, ...]) -> np.ndarray:
            try:
                a = np.array(d[key], dtype=float)
            except (TypeError, ValueError):
                raise MapError(f"{where}: {key} is not a numeric array") from None
            if a.shape != shape:
                raise MapError(f"{where}: {key} has shape {a.shape}, expected {shape}")
            if not np.isfinite(a).all():
                raise MapError(f"{where}: {key} contains NaN or inf")
            return a

        for key, allowed in (("mode", MODES), ("form", FORMS), ("dims", DIMS),
                             ("residual_space", ("joint", "visual"))):
            if d[key] not in allowed:
                raise MapError(f"{where}: {key} is {d[key]!r}, expected one of {allowed}")
        C = None if d["C_rad"] is None and d["mode"] in ("differential", "online") else matrix("C_rad", (3,))
        for key in ("condition_number", "coverage", "samples"):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise MapError(f"{where}: {key} is {v!r}, expected a finite non-negative number")
        if not isinstance(d["robust"], bool):
            raise MapError(f"{where}: robust must be true or false")
        try:
            region = region_from_deg(d["region_deg"]) if isinstance(d["region_deg"], dict) else None
        except ValueError as exc:
            raise MapError(f"{where}: region_deg: {exc}") from None
        if region is None:
            raise MapError(f"{where}: region_deg is not an object")
        cam = d["camera"]
        keys = ("px", "py", "u0", "v0", "width", "height")
        if (not isinstance(cam, dict) or not set(keys) <= set(cam) <= set(keys) | {"kud", "kdu"}
                or any(isinstance(cam[k], bool) or not isinstance(cam[k], (int, float))
                       or not math.isfinite(cam[k]) for k in keys)
                or cam["px"] <= 0 or cam["py"] <= 0):
            raise MapError(f"{where}: camera must hold finite {', '.join(keys)} with px, py > 0")
        if not isinstance(d["provenance"], dict):
            raise MapError(f"{where}: provenance is not an object")
        R = matrix("R", (3, 3))
        check_R(R, d["dims"], where)
        return cls(R=R, C=C, R_px=matrix("R_px", (3, 4)), mode=d["mode"],
                   form=d["form"], dims=d["dims"], robust=d["robust"],
                   residual_rms_deg=matrix("residual_rms_deg", (3,)),
                   residual_space=d["residual_space"],
                   condition_number=float(d["condition_number"]), samples=int(d["samples"]),
                   coverage=float(d["coverage"]), region=region, camera=dict(cam),
                   provenance=dict(d["provenance"]))

    def replace(self, **changes: Any) -> CalibrationMap:
        """A copy with some attributes changed."""
        return dataclasses.replace(self, **changes)


#: R's fitted block must have its largest singular value in this range [rad/rad]: the paper's
#: model map has about 20-27 (planar) and 21 (3-D); an R scaled far off (e.g. fitted with a
#: wrong focal length or distortion) makes eq (7) creep or overshoot.
R_SCALE_RANGE = (1.0, 1000.0)
#: The largest condition number of R's fitted block a map may have: the online learner's
#: bound (:class:`lvs.calibration.online.OnlineForwardMap` ``max_condition``); the model's is
#: about 20-25. Beyond it one direction of the image error hardly moves the joints and L-VS
#: idles in it until the timeout.
MAX_R_CONDITION = 200.0


def check_R(R: np.ndarray, dims: str, where: str = "map") -> None:
    """Refuse an R that would leave L-VS idle or wrong, with one line naming ``where``.

    ``R`` (3, 3) [rad/rad] must be finite; a planar map's j0 row and delta column must be zero
    (eq 6; a servo run would silently cut them); and the fitted block (planar: (j1, j2) x
    (gamma, theta), 3-D: all of it) must be neither zero, nor rank-deficient or ill-conditioned
    (condition number over :data:`MAX_R_CONDITION`), nor scaled out of :data:`R_SCALE_RANGE`.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise MapError(f"{where}: R must be a finite 3x3 matrix")
    rows, cols = ([1, 2], [0, 1]) if dims == "planar" else ([0, 1, 2], [0, 1, 2])
    block = R[np.ix_(rows, cols)]
    s = np.linalg.svd(block, compute_uv=False)
    if dims == "planar":
        rest = R.copy()
        rest[np.ix_(rows, cols)] = 0.0
        if np.abs(rest).max() > 1e-9 * max(s[0], 1e-300):
            raise MapError(f"{where}: a planar map must have a zero j0 row and delta column (eq 6), "
                           f"this one has {np.abs(rest).max():.3g}; write it as a 3d map or re-run "
                           "lvs calibrate")
    if s[0] == 0:
        raise MapError(f"{where}: R is zero, L-VS would not move; re-run lvs calibrate")
    cond = s[0] / s[-1] if s[-1] > 0 else math.inf
    if cond > MAX_R_CONDITION:
        raise MapError(f"{where}: R is {'rank-deficient' if cond > 1e10 else 'ill-conditioned'}"
                       f" (condition number {cond:.3g}, at most {MAX_R_CONDITION:g}), L-VS would idle "
                       "in one direction; record a motion that moves every joint and re-run lvs calibrate")
    lo, hi = R_SCALE_RANGE
    if not lo <= s[0] <= hi:
        raise MapError(f"{where}: R is badly scaled (largest singular value {s[0]:.3g} rad/rad, the "
                       f"model's is about 20; {lo:g} to {hi:g} allowed); check the camera file "
                       "(px, py, kud) it was calibrated with")


def load_map(path: str) -> CalibrationMap:
    """Read and validate MAP.json; raises :class:`MapError` with one line naming the problem."""
    path = os.fspath(path)
    where = f"map {path}"
    if os.path.isdir(path):
        raise MapError(f"{where}: is a directory; give the MAP.json file written by lvs calibrate")
    if not os.path.isfile(path):
        raise MapError(f"{where}: no such file")
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except UnicodeDecodeError:
        raise MapError(f"{where}: not a text (JSON) file; give the MAP.json written by "
                       "lvs calibrate") from None
    except OSError as exc:
        raise MapError(f"{where}: cannot read ({exc.strerror or exc})") from None
    if not text.strip():
        raise MapError(f"{where}: file is empty")

    def no_constants(name: str) -> float:
        raise MapError(f"{where}: contains {name}, which JSON does not allow")

    try:
        d = json.loads(text, parse_constant=no_constants)
    except json.JSONDecodeError as exc:
        raise MapError(f"{where}: not valid JSON (truncated or corrupt: {exc.msg} at line {exc.lineno})") \
            from None
    return CalibrationMap.from_json_dict(d, where)
