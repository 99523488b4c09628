"""The calibrated map of eq (5)/(8) as a file (MAP.json), and the model-based dataset.

A :class:`CalibrationMap` is what ``lvs calibrate`` writes and ``lvs servo --map`` reads:
``R`` (3x3, binocular coordinates -> joints, rad/rad), ``C`` (3, rad; ``None`` for the
differential mode, which has no intercept), ``R_px = R T`` (3x4, pixel features -> joints,
rad/px, eq 8), and how it was obtained. It is always stored 3x3: the planar fit of the
paper's level plane fills the (j1, j2) x (gamma, theta) block and leaves the j0 row and
the delta column zero, exactly as eq (6) writes it.

MAP.json keys (schema version :data:`MAP_SCHEMA_VERSION`): ``schema_version``, ``R``, ``C``,
``R_px``, ``mode`` (absolute|differential|model), ``form`` (atan|linear), ``dims``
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

from calibration.log import package_version
from plant.kinematics import forward
from vision.binocular import binocular_from_point
from vision.camera import CameraParameters

__all__ = ["MAP_SCHEMA_VERSION", "MapError", "CalibrationMap", "load_map", "PAPER_REGION",
           "REGION_3D", "region_to_deg", "region_from_deg", "model_dataset", "model_map", "now_utc"]

MAP_SCHEMA_VERSION = 1

PAPER_REGION = np.radians([[0.0, 0.0], [20.0, 60.0], [60.0, 100.0]])
"""The paper's fitting region (Sec 2.4): rows j0, j1, j2; columns (low, high) [rad]."""

REGION_3D = np.radians([[-20.0, 20.0], [20.0, 60.0], [60.0, 100.0]])
"""The paper's region with j0 in use (+-20 deg), for the 3-D map [rad]."""

MODES = ("absolute", "differential", "model")
FORMS = ("atan", "linear")
DIMS = ("planar", "3d")


class MapError(ValueError):
    """A MAP.json that cannot be read or written (missing, corrupt, wrong schema, bad entry)."""


def now_utc() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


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


@dataclass(frozen=True)
class CalibrationMap:
    """A linear map of eq (5) with its pixel form (eq 8) and its provenance.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        ``j = R V + C``, V = (gamma, theta, delta) [rad], j = (j0, j1, j2) [rad].
    C : ndarray, shape (3,), or None
        Intercept [rad]; None when unknown (differential mode). With cameras fixed and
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

    def to_json_dict(self) -> dict[str, Any]:
        """The MAP.json object (plain lists and numbers)."""
        return {
            "schema_version": MAP_SCHEMA_VERSION,
            "R": np.asarray(self.R).tolist(),
            "C": None if self.C is None else np.asarray(self.C).tolist(),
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
        if d.get("schema_version") != MAP_SCHEMA_VERSION:
            raise MapError(f"{where}: schema version {d.get('schema_version')!r}, this lvs reads "
                           f"version {MAP_SCHEMA_VERSION}; re-run lvs calibrate")
        required = ("R", "C", "R_px", "mode", "form", "dims", "robust", "residual_rms_deg",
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
        C = None if d["C"] is None and d["mode"] == "differential" else matrix("C", (3,))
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
        return cls(R=matrix("R", (3, 3)), C=C, R_px=matrix("R_px", (3, 4)), mode=d["mode"],
                   form=d["form"], dims=d["dims"], robust=d["robust"],
                   residual_rms_deg=matrix("residual_rms_deg", (3,)),
                   residual_space=d["residual_space"],
                   condition_number=float(d["condition_number"]), samples=int(d["samples"]),
                   coverage=float(d["coverage"]), region=region, camera=dict(cam),
                   provenance=dict(d["provenance"]))

    def replace(self, **changes: Any) -> CalibrationMap:
        """A copy with some attributes changed."""
        return dataclasses.replace(self, **changes)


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


def model_dataset(geometry, region: np.ndarray = PAPER_REGION,
                  step_deg: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid of joint angles over a region, with hand points and binocular coordinates.

    The model-based data of the paper's Sec 2.4: joints on a ``step_deg`` grid (both
    bounds included), hand positions by eq (1) (:func:`plant.kinematics.forward`), and the
    binocular coordinates of the hand (:func:`vision.binocular.binocular_from_point`).

    Parameters
    ----------
    geometry : plant.geometry.Geometry
    region : array_like, shape (3, 2)
        (low, high) of j0, j1, j2 [rad]; a joint with low == high is held there.
    step_deg : float
        Grid step [deg].

    Returns
    -------
    j : ndarray, shape (N, 3) [rad]
    P : ndarray, shape (N, 3), hand in Sigma_0 [m]
    V : ndarray, shape (N, 3), (gamma, theta, delta) [rad]
    """
    region = np.asarray(region, dtype=float)
    if region.shape != (3, 2) or not np.isfinite(region).all() or np.any(region[:, 1] < region[:, 0]):
        raise ValueError("region must be (3, 2) finite (low, high) pairs with low <= high")
    if not (math.isfinite(step_deg) and step_deg > 0):
        raise ValueError(f"step_deg must be positive, got {step_deg}")
    step = math.radians(step_deg)
    axes = [np.linspace(lo, hi, int(round((hi - lo) / step)) + 1) if hi > lo else np.array([lo])
            for lo, hi in region]
    j = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=-1)
    P = forward(j, geometry.Lu, geometry.Lf)
    return j, P, binocular_from_point(P, geometry.head, geometry.E)


def model_map(geometry, form: str = "atan", step_deg: float = 1.0, region: np.ndarray | None = None,
              dims: str = "auto") -> CalibrationMap:
    """The model-based map of the paper's Sec 2.4, as a :class:`CalibrationMap`.

    :func:`model_dataset` over ``region``, then :func:`calibration.fit.fit_R` of the exact
    binocular coordinates (what eq (4) gives in the atan form for points in the epipolar
    plane). ``form`` only records which image-to-V conversion a servo using this map should
    apply; R does not depend on it.

    Parameters
    ----------
    geometry : plant.geometry.Geometry
    form : {"atan", "linear"}
    step_deg : float
        Grid step [deg] (1 deg: 41 x 41 points on the paper's region).
    region : array_like, shape (3, 2), optional
        (low, high) of j0, j1, j2 [rad]; default :data:`PAPER_REGION` (j0 = 0, j1 20..60,
        j2 60..100 deg), or :data:`REGION_3D` when ``dims="3d"``.
    dims : {"auto", "planar", "3d"}
        ``auto``: 3-D when j0 spans more than a degree in the region.
    """
    from calibration import fit  # fit imports this module; import it at call time

    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    if region is None:
        region = REGION_3D if dims == "3d" else PAPER_REGION
    region = np.asarray(region, dtype=float)
    j, _, V = model_dataset(geometry, region, step_deg)
    d = fit.choose_dims(j, dims)
    rows, cols = fit.FIT_JOINTS[d], fit.FIT_VISUAL[d]
    f = fit.fit_R(V[:, cols], j[:, rows])
    R = np.zeros((3, 3))
    R[np.ix_(rows, cols)] = f.R
    C = j.mean(axis=0)  # a joint the planar fit does not move is held where it is
    C[rows] = f.C
    rms = np.zeros(3)
    rms[rows] = f.rms
    camera = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
    return CalibrationMap(
        R=R, C=C, R_px=fit.R_pixels(R, camera), mode="model", form=form, dims=d, robust=False,
        residual_rms_deg=np.degrees(rms), residual_space="joint",
        condition_number=f.condition_number, samples=f.samples, coverage=fit.coverage(j, region),
        region=region, camera=camera.to_dict(),
        provenance={"source": "model", "geometry": geometry.to_cli_dict(), "step_deg": step_deg,
                    "created_utc": now_utc(), "package_version": package_version()})
