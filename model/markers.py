"""What the cameras are to look for: the hand and target markers and the background behind them.

A :class:`Markers` is part of the hand-eye interface (:class:`lvs.plant.interface.HandEyePlant`
may offer one as ``markers``); the loop's and the recorder's trackers are configured from it.
:data:`DEFAULT_MARKERS` are the simulator's: a red sphere of 16 mm diameter on the hand, a green
ring of 33 mm inner and 47 mm outer diameter as the target; the background None (the
tracker estimates it around each marker: the simulator's is a shaded white). The same in
JSON (``--markers FILE.json``; colours RGB 0..255, sizes in mm)::

    {"hand":   {"shape": "sphere", "color": [200, 30, 30], "diameter_mm": 16},
     "target": {"shape": "ring", "color": [40, 190, 60], "inner_mm": 33, "outer_mm": 47},
     "background": [225, 225, 225]}

A grey-level marker for a monochrome camera gives ``"gray": "bright"`` or ``"gray": "dark"``
instead of ``"color"`` (a marker brighter or darker than its surroundings). numpy and json only.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Marker", "Markers", "DEFAULT_MARKERS", "MarkerError", "SHAPES", "GRAYS"]

#: Marker shapes and what their centre model is (lvs.vision.centres).
SHAPES = ("sphere", "ring", "disc")
#: Grey-level markers: brighter or darker than the background.
GRAYS = ("bright", "dark")


class MarkerError(ValueError):
    """A marker description that cannot be used (the message names the field)."""


@dataclass(frozen=True)
class Marker:
    """One marker.

    Attributes
    ----------
    shape : {"sphere", "ring", "disc"}
    color : (R, G, B) of float 0..255, or None for a grey-level marker
    gray : {"bright", "dark"} or None
        A grey-level marker (monochrome cameras) instead of a colour.
    diameter_mm : float
        Sphere or disc diameter [mm].
    inner_mm, outer_mm : float
        Ring's inner and outer diameter [mm].
    """

    shape: str
    color: tuple[float, float, float] | None = None
    gray: str | None = None
    diameter_mm: float = 16.0
    inner_mm: float = 33.0
    outer_mm: float = 47.0

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise MarkerError(f"marker shape {self.shape!r}: choose from {', '.join(SHAPES)}")
        if (self.color is None) == (self.gray is None):
            raise MarkerError("a marker needs exactly one of 'color': [R, G, B] or 'gray': 'bright'|'dark'")
        if self.color is not None:
            c = tuple(float(x) for x in self.color)
            if len(c) != 3 or not all(math.isfinite(x) and 0 <= x <= 255 for x in c):
                raise MarkerError(f"marker colour {list(self.color)}: need three numbers R, G, B in 0..255")
            object.__setattr__(self, "color", c)
        if self.gray is not None and self.gray not in GRAYS:
            raise MarkerError(f"marker gray {self.gray!r}: choose 'bright' or 'dark'")
        for name in ("diameter_mm", "inner_mm", "outer_mm"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise MarkerError(f"marker {name} {v}: must be a positive number of mm")
        if self.inner_mm >= self.outer_mm:
            raise MarkerError(f"ring inner_mm {self.inner_mm} must be below outer_mm {self.outer_mm}")

    @property
    def radius_m(self) -> float:
        """Sphere or disc radius [m]."""
        return 0.5e-3 * self.diameter_mm

    def to_dict(self) -> dict:
        """JSON-ready: only the fields of its shape."""
        d: dict = {"shape": self.shape}
        d.update({"color": list(self.color)} if self.color is not None else {"gray": self.gray})
        if self.shape == "ring":
            d.update(inner_mm=self.inner_mm, outer_mm=self.outer_mm)
        else:
            d.update(diameter_mm=self.diameter_mm)
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "marker") -> Marker:
        """From the JSON form (module docstring)."""
        if not isinstance(d, dict):
            raise MarkerError(f"{where}: expected an object with 'shape' and 'color' or 'gray'")
        known = {"shape", "color", "gray", "diameter_mm", "inner_mm", "outer_mm"}
        extra = set(d) - known
        if extra:
            raise MarkerError(f"{where}: unknown field(s) {', '.join(sorted(extra))}; "
                              f"known: {', '.join(sorted(known))}")
        if "shape" not in d:
            raise MarkerError(f"{where}: needs 'shape' ({', '.join(SHAPES)})")
        try:
            return cls(**d)
        except (MarkerError, TypeError, ValueError) as exc:
            raise MarkerError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class Markers:
    """Hand and target markers and the background (RGB, or None: estimated locally).

    Attributes
    ----------
    hand : Marker
    target : Marker
    background : (R, G, B) or None
    """

    hand: Marker = field(default_factory=lambda: Marker("sphere", (255.0, 0.0, 0.0), diameter_mm=16.0))
    target: Marker = field(default_factory=lambda: Marker("ring", (0.0, 255.0, 0.0), inner_mm=33.0,
                                                         outer_mm=47.0))
    background: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.background is not None:
            b = tuple(float(x) for x in self.background)
            if len(b) != 3 or not all(math.isfinite(x) and 0 <= x <= 255 for x in b):
                raise MarkerError(f"background {list(self.background)}: need R, G, B in 0..255")
            object.__setattr__(self, "background", b)
        if (self.hand.gray is None) != (self.target.gray is None):
            raise MarkerError("hand and target must both be coloured or both grey-level markers")

    @property
    def gray(self) -> bool:
        """Grey-level markers (a monochrome camera)."""
        return self.hand.gray is not None

    def to_dict(self) -> dict:
        return {"hand": self.hand.to_dict(), "target": self.target.to_dict(),
                "background": None if self.background is None else list(self.background)}

    @classmethod
    def from_dict(cls, d: dict, where: str = "markers") -> Markers:
        if not isinstance(d, dict) or not {"hand", "target"} <= set(d):
            raise MarkerError(f"{where}: expected an object with 'hand', 'target' (and 'background')")
        extra = set(d) - {"hand", "target", "background"}
        if extra:
            raise MarkerError(f"{where}: unknown field(s) {', '.join(sorted(extra))}")
        return cls(Marker.from_dict(d["hand"], f"{where}: hand"),
                   Marker.from_dict(d["target"], f"{where}: target"), d.get("background"))

    @classmethod
    def load(cls, path: str | Path) -> Markers:
        """Read the JSON file (module docstring); :class:`MarkerError` names the file."""
        try:
            d = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise MarkerError(f"--markers {path}: no such file") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise MarkerError(f"--markers {path}: not a readable JSON file ({exc})") from None
        return cls.from_dict(d, f"--markers {path}")

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")


#: The simulator's markers (lvs.plant.scene): red sphere, green ring, background estimated.
DEFAULT_MARKERS = Markers()
