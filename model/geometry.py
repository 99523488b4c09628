"""Every parameter of the hand-eye system, in one dataclass (paper Sec 2.1).

Units inside the code are SI (metre, radian). The command line names parameters in
millimetres (``Lu_mm``, ``W_mm``, ...); :meth:`Geometry.with_overrides` translates
``KEY=VALUE`` strings, and :meth:`Geometry.to_cli_dict` goes back.

Frame Sigma_0 (the paper's): origin at the shoulder, x lateral, y vertical pointing
*down*, z forward. It has the axes of a camera frame looking forward (x right, y down,
z along the optical axis), so a camera at zero pan and tilt has the orientation of
Sigma_0 itself.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Geometry", "GeometryError", "OVERRIDE_KEYS"]


class GeometryError(ValueError):
    """A geometry override that cannot be applied (unknown key, bad value)."""


@dataclass(frozen=True)
class Geometry:
    """The humanlike hand-eye system of the paper's Fig. 1.

    Attributes
    ----------
    Lu, Lf : float
        Upper-arm and forearm lengths [m] (paper: 0.250, 0.380).
    W, K, G : float
        Centre of the camera baseline in Sigma_0 [m] (paper: -0.2, -0.2, 0).
        K = -0.2 puts the head 200 mm *above* the shoulder (y points down).
    baseline : float
        Distance between the two optical centres [m] (paper: 0.070); ``E = baseline/2``.
    focal : float
        Focal length [m] (paper: 0.003).
    sensor : tuple of float
        Sensor width and height [m] (1/3 inch: 0.0048 x 0.0036, 77 x 62 deg field).
    resolution : tuple of int
        Image width and height [px] (default 320 x 240).
    joint_lower, joint_upper : tuple of float
        Arm joint limits (j0, j1, j2) [rad].
    pan_limit : float
        Each camera's pan is held within ``-pan_limit .. +pan_limit`` [rad] (default 60 deg,
        beyond the 43 deg the paper's scenarios ask for, so that they run as in the paper;
        ``--set pan_limit_deg=30`` gives a head whose pans alone see directions up to about
        65 deg, with the 15 px margin the tracker needs: the head of the neck's demonstration).
    neck_limit : float
        The neck zeta is held within ``-neck_limit .. +neck_limit`` [rad] (60 deg).
        With the half field of view (38.5 deg), pans and neck see directions up to about
        128 deg from straight ahead.
    """

    Lu: float = 0.250
    Lf: float = 0.380
    W: float = -0.200
    K: float = -0.200
    G: float = 0.0
    baseline: float = 0.070
    focal: float = 0.003
    sensor: tuple[float, float] = (0.0048, 0.0036)
    resolution: tuple[int, int] = (320, 240)
    joint_lower: tuple[float, float, float] = (
        math.radians(-60.0), math.radians(-30.0), math.radians(5.0))
    joint_upper: tuple[float, float, float] = (
        math.radians(60.0), math.radians(135.0), math.radians(160.0))
    pan_limit: float = math.radians(60.0)
    neck_limit: float = math.radians(60.0)

    def __post_init__(self) -> None:
        positive = {"Lu": self.Lu, "Lf": self.Lf, "baseline": self.baseline,
                    "focal": self.focal, "sensor width": self.sensor[0],
                    "sensor height": self.sensor[1], "pan limit": self.pan_limit,
                    "neck limit": self.neck_limit}
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise GeometryError(f"geometry: {name} must be a positive finite number, got {value}")
        for name in ("W", "K", "G"):
            if not math.isfinite(getattr(self, name)):
                raise GeometryError(f"geometry: {name} must be finite")
        w, h = self.resolution
        if not (16 <= w <= 4096 and 16 <= h <= 4096):
            raise GeometryError(f"geometry: resolution {w}x{h} out of range (16..4096 per side)")

    # ----- derived quantities -------------------------------------------------------
    @property
    def E(self) -> float:
        """Half baseline [m] (the E of eq 3)."""
        return 0.5 * self.baseline

    @property
    def head(self) -> np.ndarray:
        """Baseline centre (W, K, G) in Sigma_0 [m], shape (3,)."""
        return np.array([self.W, self.K, self.G])

    @property
    def pixel_size(self) -> tuple[float, float]:
        """Pixel pitch (width, height) on the sensor [m]."""
        return self.sensor[0] / self.resolution[0], self.sensor[1] / self.resolution[1]

    @property
    def px(self) -> float:
        """Horizontal focal length in pixels (ViSP's ``px``)."""
        return self.focal / self.pixel_size[0]

    @property
    def py(self) -> float:
        """Vertical focal length in pixels (ViSP's ``py``)."""
        return self.focal / self.pixel_size[1]

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Full horizontal and vertical field of view [deg]."""
        return (math.degrees(2 * math.atan(0.5 * self.sensor[0] / self.focal)),
                math.degrees(2 * math.atan(0.5 * self.sensor[1] / self.focal)))

    # ----- command-line names -------------------------------------------------------
    def with_overrides(self, items: dict[str, str] | list[str]) -> Geometry:
        """Return a copy with command-line overrides applied.

        Parameters
        ----------
        items : list of ``"KEY=VALUE"`` strings, or a dict KEY -> VALUE string.
            Keys are those of :data:`OVERRIDE_KEYS` (``Lu_mm``, ``W_mm``, ``sensor_mm`` as
            ``WxH``, ``resolution`` as ``WxH``, ...).

        Raises
        ------
        GeometryError
            Unknown key, malformed or non-finite value, or a value out of range.
        """
        if isinstance(items, dict):
            pairs = list(items.items())
        else:
            pairs = []
            for item in items:
                if "=" not in item:
                    raise GeometryError(f"--set {item!r}: expected KEY=VALUE, for example W_mm=-160")
                key, value = item.split("=", 1)
                pairs.append((key.strip(), value.strip()))
        changes: dict[str, object] = {}
        for key, value in pairs:
            if key not in OVERRIDE_KEYS:
                raise GeometryError(
                    f"--set {key}: unknown geometry key; known keys: {', '.join(OVERRIDE_KEYS)}")
            field, parse = OVERRIDE_KEYS[key]
            try:
                changes[field] = parse(str(value))
            except (ValueError, TypeError):
                raise GeometryError(f"--set {key}={value}: not a valid value "
                                    f"({'WxH' if 'x' in _EXAMPLES[key] else 'a number'},"
                                    f" for example {key}={_EXAMPLES[key]})") from None
        try:
            return dataclasses.replace(self, **changes)
        except GeometryError as exc:  # name the overrides, in the units they were given in
            given = ", ".join(f"{k}={v}" for k, v in pairs)
            raise GeometryError(f"--set {given}: {exc}") from None

    def to_cli_dict(self) -> dict[str, object]:
        """The parameters under their command-line names and units (mm, px)."""
        return {
            "Lu_mm": self.Lu * 1e3, "Lf_mm": self.Lf * 1e3,
            "W_mm": self.W * 1e3, "K_mm": self.K * 1e3, "G_mm": self.G * 1e3,
            "baseline_mm": self.baseline * 1e3, "focal_mm": self.focal * 1e3,
            "sensor_mm": f"{self.sensor[0] * 1e3:g}x{self.sensor[1] * 1e3:g}",
            "resolution": f"{self.resolution[0]}x{self.resolution[1]}",
        }

    @classmethod
    def from_cli_dict(cls, d: dict[str, object]) -> Geometry:
        """Inverse of :meth:`to_cli_dict` (unknown keys are an error)."""
        return cls().with_overrides({k: str(v) for k, v in d.items()})


def _finite(value: str) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(value)
    return x


def _mm(value: str) -> float:
    return _finite(value) / 1e3


def _pair(value: str, cast):
    parts = value.lower().split("x")
    if len(parts) != 2:
        raise ValueError(value)
    return cast(parts[0]), cast(parts[1])


def _resolution(value: str) -> tuple[int, int]:
    w, h = _pair(value, int)
    return int(w), int(h)


def _deg(value: str) -> float:
    return math.radians(_finite(value))


def _sensor(value: str) -> tuple[float, float]:
    return _pair(value, _mm)


OVERRIDE_KEYS = {
    "Lu_mm": ("Lu", _mm),
    "Lf_mm": ("Lf", _mm),
    "W_mm": ("W", _mm),
    "K_mm": ("K", _mm),
    "G_mm": ("G", _mm),
    "baseline_mm": ("baseline", _mm),
    "focal_mm": ("focal", _mm),
    "sensor_mm": ("sensor", _sensor),
    "resolution": ("resolution", _resolution),
    "pan_limit_deg": ("pan_limit", _deg),
    "neck_limit_deg": ("neck_limit", _deg),
}
_EXAMPLES = {"Lu_mm": "250", "Lf_mm": "380", "W_mm": "-160", "K_mm": "-200", "G_mm": "0",
             "baseline_mm": "65", "focal_mm": "3", "sensor_mm": "4.8x3.6",
             "resolution": "640x480", "pan_limit_deg": "30", "neck_limit_deg": "60"}
