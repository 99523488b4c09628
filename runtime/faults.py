"""Faults injected into a servo episode: what goes wrong, when, seeded and logged.

A fault is a small object with three methods that :class:`lvs.servo.loop.ServoLoop` calls:

* ``before_frame(k, sim)``: plant-side actions before period ``k`` is perceived (a camera
  jerk, an occluder or a distractor moving in the scene: real geometry the cameras render;
  these need the simulator's scene methods, :class:`lvs.plant.sim.HandEyeSim`);
* ``corrupt(k, raw, rng) -> raw``: feature-side actions on the raw tracker output, shape
  (2, 4) = hand, target x (u^L, u^R, v^L, v^R) [px], NaN = not measured; ``rng`` is the
  episode's seeded ``numpy.random.Generator``, and :class:`FeatureCorruption` (noise, then
  every fault's ``corrupt``) is the perception's corruption port built from them;
* ``describe() -> dict``: the fault as JSON (it goes into the log meta and metrics.json);
  ``events`` lists ``(t_s, text)`` of what it did, in the order it did it.

Spec strings (``lvs servo --faults SPEC``, repeatable; ``lvs sweep``), ``KIND:KEY=VALUE,...``,
times in seconds of simulated time (a frame is 1/30 s), angles in degrees, sizes in mm:

=================================================  ==========================================
``occlusion:marker=hand,start=2.0,frames=10``      the marker unmeasured for ``frames`` frames
                                                   (``eye=both|left|right``, default both)
``drop:start=2,frames=3``                          whole frames lost: no feature at all
``outlier:start=1.5,px=30``                        one frame, one coordinate jumps by ``px``
                                                   (``marker=hand|target``, ``feature=uL|uR|
                                                   vL|vR|any``; sign and ``any`` drawn from rng)
``jerk:start=2,deg=5``                             sudden unmeasured pan of the cameras
                                                   (``eye=both|left|right``; negative = left)
``occluder:start=3``                               a grey sphere in the scene hides a marker
                                                   (``marker``, ``frames`` default forever,
                                                   ``radius_mm=25``, ``gap_mm=60`` in front of it)
``distractor:start=1``                             a red sphere like the hand marker flies into
                                                   view and stops ``offset_mm`` (default 40)
                                                   beside the target (``travel_s=1``, ``frames``)
=================================================  ==========================================

Latency and Gaussian feature noise are loop settings (``--latency-frames``, ``--noise-px``,
:class:`lvs.servo.loop.LoopConfig`), not faults.

Which faults the smoother bridges (:func:`lvs.runtime.perception.servo_smoother`: it coasts up
to ``max_coast = 10`` frames, gates jumps beyond ~2 px, restarts on two agreeing rejected
measurements): occlusions and drops of at most 5 frames (the hand crossing the ring may
add up to 6 hidden frames of its own), any one-frame outlier, camera jerks (the L-VS error
is free of camera angles). Losses of more than 10 frames stop the arm with
``stop_reason = "feature_lost"`` unless the loop may resume on reappearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from lvs.plant.scene import HAND_RADIUS, HAND_RGB

__all__ = ["FaultError", "FeatureCorruption", "Fault", "Occlusion", "Drop", "Outlier", "Jerk",
           "Occluder", "Distractor", "parse_fault", "parse_faults", "check_faults",
           "FAULT_KINDS", "FRAME_DT", "CAMPAIGN"]

FRAME_DT = 1.0 / 30.0  # the loop's period [s] (lvs.plant.sim.HandEyeSim.FRAME_DT)
_MARKERS = {"hand": 0, "target": 1}
_EYE_COLUMNS = {"both": [0, 1, 2, 3], "left": [0, 2], "right": [1, 3]}
_FEATURES = {"uL": 0, "uR": 1, "vL": 2, "vR": 3}


class FaultError(ValueError):
    """A malformed fault spec string."""


@dataclass
class Fault:
    """Common part: the first faulty frame and the event list.

    Attributes
    ----------
    start_s : float
        Simulated time of the first faulty frame [s].
    """

    start_s: float
    events: list = field(default_factory=list, init=False, repr=False, compare=False)

    kind = "fault"

    #: What the fault needs of the plant beyond :class:`lvs.plant.interface.HandEyePlant`
    #: (the simulator's scene methods), checked before the run by :func:`check_faults`.
    needs: ClassVar[tuple[str, ...]] = ()

    @property
    def dt(self) -> float:
        """The plant's period [s] (:meth:`use_period`; default the paper's 1/30 s)."""
        return getattr(self, "_period_s", FRAME_DT)

    def use_period(self, dt: float) -> None:
        """Count frames in periods of ``dt`` [s], the plant's ``FRAME_DT``."""
        self._period_s = float(dt)

    @property
    def k0(self) -> int:
        """Index of the first faulty frame."""
        return int(round(self.start_s / self.dt))

    def _event(self, k: int, text: str) -> None:
        self.events.append((round(k * self.dt, 6), f"{self.kind}: {text}"))

    @property
    def position(self) -> np.ndarray | None:
        """Centre of the fault's sphere in the scene, Sigma_0 [m], or None (none in the scene):
        the loop logs it as ``<kind>_position`` so that a replay can put it back."""
        return getattr(self, "_position", None) if getattr(self, "_body", None) is not None else None

    def reset(self) -> None:
        """Forget the events and any scene object of a previous episode (the loop calls this
        at its start, so one fault object may serve several episodes)."""
        self.events = []
        for name in ("_body", "_path", "_position"):
            if hasattr(self, name):
                setattr(self, name, None)

    def before_frame(self, k: int, sim) -> None:
        """Plant-side action before frame ``k`` is perceived (default none)."""

    def corrupt(self, k: int, raw: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Feature-side action on frame ``k``'s raw features (2, 4) [px] (default none)."""
        return raw

    def describe(self) -> dict:
        """The fault as JSON-ready parameters (``kind`` plus the spec's keys)."""
        d = {"kind": self.kind}
        for k, v in self.__dict__.items():
            if k != "events" and not k.startswith("_"):
                d[k] = v
        return d


@dataclass
class Occlusion(Fault):
    """A marker unmeasured in ``eye`` for ``frames`` frames from ``start_s``."""

    marker: str = "hand"
    frames: int = 1
    eye: str = "both"
    kind = "occlusion"

    def corrupt(self, k, raw, rng):
        if self.k0 <= k < self.k0 + self.frames:
            raw = raw.copy()
            raw[_MARKERS[self.marker], _EYE_COLUMNS[self.eye]] = np.nan
            if k == self.k0:
                self._event(k, f"{self.marker} hidden in {self.eye} eye(s) for {self.frames} frames")
        return raw


@dataclass
class Drop(Fault):
    """``frames`` whole frames lost from ``start_s``: no feature of either marker."""

    frames: int = 1
    kind = "drop"

    def corrupt(self, k, raw, rng):
        if self.k0 <= k < self.k0 + self.frames:
            if k == self.k0:
                self._event(k, f"{self.frames} frame(s) dropped")
            return np.full_like(raw, np.nan)
        return raw


@dataclass
class Outlier(Fault):
    """One frame at ``start_s``: one coordinate of a marker jumps by ``px`` (random sign)."""

    px: float = 20.0
    marker: str = "hand"
    feature: str = "any"
    kind = "outlier"

    def corrupt(self, k, raw, rng):
        if k != self.k0:
            return raw
        col = int(rng.integers(4)) if self.feature == "any" else _FEATURES[self.feature]
        sign = 1.0 if rng.random() < 0.5 else -1.0
        raw = raw.copy()
        raw[_MARKERS[self.marker], col] += sign * self.px
        name = [n for n, c in _FEATURES.items() if c == col][0]
        self._event(k, f"{self.marker} {name} jumped by {sign * self.px:+g} px")
        return raw


@dataclass
class Jerk(Fault):
    """A sudden pan of ``deg`` degrees of one or both cameras at ``start_s``, which no law is
    told about (the plant jumps its pan joints within one physics step)."""

    deg: float = 5.0
    eye: str = "both"
    kind = "jerk"
    needs = ("set_camera_angles",)

    def before_frame(self, k, sim):
        if k != self.k0:
            return
        alpha = sim.camera_angles()
        d = math.radians(self.deg)
        if self.eye in ("both", "left"):
            alpha[0] += d
        if self.eye in ("both", "right"):
            alpha[1] += d
        sim.set_camera_angles(alpha, instant=True)
        self._event(k, f"{self.eye} camera(s) panned by {self.deg:+g} deg")


@dataclass
class Occluder(Fault):
    """A grey sphere of ``radius_mm`` placed ``gap_mm`` in front of a marker, on its line to the
    head centre, that follows the marker for ``frames`` frames (0 = to the end of the run):
    real geometry that hides the marker from both cameras."""

    marker: str = "hand"
    frames: int = 0
    radius_mm: float = 25.0
    gap_mm: float = 60.0
    kind = "occluder"
    needs = ("add_sphere", "move_body", "remove_body", "target_position", "hand_position", "geometry")
    _body: int | None = field(default=None, init=False, repr=False, compare=False)

    def _place(self, sim) -> np.ndarray:
        P = sim.hand_position() if self.marker == "hand" else sim.target_position()
        n = sim.geometry.head - P
        return P + n / np.linalg.norm(n) * (self.gap_mm * 1e-3)

    def before_frame(self, k, sim):
        end = self.k0 + self.frames if self.frames > 0 else None
        if k == self.k0:
            self._position = self._place(sim)
            self._body = sim.add_sphere(self._position, self.radius_mm * 1e-3, OCCLUDER_RGB)
            self._event(k, f"occluder in front of the {self.marker}")
        elif self._body is not None and end is not None and k >= end:
            sim.remove_body(self._body)
            self._body = None
            self._event(k, "occluder removed")
        elif self._body is not None:
            self._position = self._place(sim)
            sim.move_body(self._body, self._position)


@dataclass
class Distractor(Fault):
    """A red sphere like the hand marker that enters the view from the left at ``start_s``,
    flies for ``travel_s`` in the target's depth and stops ``offset_mm`` to the left of the
    target; it stays ``frames`` frames (0 = to the end)."""

    offset_mm: float = 40.0
    travel_s: float = 1.0
    frames: int = 0
    kind = "distractor"
    needs = ("add_sphere", "move_body", "remove_body", "target_position")
    _body: int | None = field(default=None, init=False, repr=False, compare=False)
    _path: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def before_frame(self, k, sim):
        if k < self.k0 or (self.frames > 0 and k > self.k0 + self.frames):
            return
        if self.frames > 0 and k == self.k0 + self.frames:
            if self._body is not None:
                sim.remove_body(self._body)
                self._body = None
                self._event(k, "distractor removed")
            return
        if k == self.k0:
            T = sim.target_position()
            end = T - np.array([self.offset_mm * 1e-3, 0.0, 0.0])
            start = end - np.array([0.4, 0.0, 0.0])  # 400 mm further left: out of both views
            self._path = (start, end)
            self._body = sim.add_sphere(start, HAND_RADIUS, HAND_RGB)
            self._event(k, f"red distractor enters, stopping {self.offset_mm:g} mm left of the target")
        s = min(1.0, (k - self.k0) * self.dt / max(self.travel_s, self.dt))
        a, b = self._path
        self._position = a + s * (b - a)
        sim.move_body(self._body, self._position)


#: Colour of the occluder: achromatic, so no marker's coverage (lvs.plant.scene.coverage) sees it.
OCCLUDER_RGB = (160, 160, 160)

FAULT_KINDS = {"occlusion": Occlusion, "drop": Drop, "outlier": Outlier, "jerk": Jerk,
               "occluder": Occluder, "distractor": Distractor}

# key -> (type, lo, hi) for numbers, or the set of choices
_KEYS = {
    "start": (float, 0.0, 3600.0), "frames": (int, 0, 100000), "px": (float, 0.0, 1000.0),
    "deg": (float, -45.0, 45.0), "radius_mm": (float, 1.0, 200.0), "gap_mm": (float, 10.0, 300.0),
    "offset_mm": (float, -300.0, 300.0), "travel_s": (float, 0.0, 60.0),
    "marker": set(_MARKERS), "eye": set(_EYE_COLUMNS), "feature": set(_FEATURES) | {"any"},
}
_ALLOWED = {
    "occlusion": {"start", "marker", "frames", "eye"}, "drop": {"start", "frames"},
    "outlier": {"start", "px", "marker", "feature"}, "jerk": {"start", "deg", "eye"},
    "occluder": {"start", "marker", "frames", "radius_mm", "gap_mm"},
    "distractor": {"start", "offset_mm", "travel_s", "frames"},
}
_HINT = ("e.g. occlusion:marker=hand,start=2,frames=10 | drop:start=2,frames=3 | "
         "outlier:start=1.5,px=30 | jerk:start=2,deg=5 | occluder:start=3 | distractor:start=1")


#: The fault campaign of docs/fault-campaign.md (for ``lvs sweep``): name -> (extra ``lvs servo``
#: arguments, expected outcome). "converged": the smoother bridges it; "feature_lost": the
#: arm must stop safely. Vary ``--seed`` and the scenario (and shift ``start``) per episode.
CAMPAIGN: dict[str, tuple[list[str], str]] = {
    **{f"occlusion-hand-{n}f": (["--faults", f"occlusion:marker=hand,start=1.0,frames={n}"], "converged")
       for n in (1, 3, 5)},
    "occlusion-target-5f": (["--faults", "occlusion:marker=target,start=1.0,frames=5"], "converged"),
    "occlusion-hand-left-5f": (["--faults", "occlusion:marker=hand,start=1.0,frames=5,eye=left"],
                               "converged"),
    **{f"drop-{n}f": (["--faults", f"drop:start=1.0,frames={n}"], "converged") for n in (1, 3, 5)},
    **{f"outlier-hand-{px}px": (["--faults", f"outlier:start=1.0,px={px}"], "converged")
       for px in (10, 30, 50)},
    "outlier-target-50px": (["--faults", "outlier:start=1.0,px=50,marker=target"], "converged"),
    **{f"jerk-{d}deg": (["--faults", f"jerk:start=1.0,deg={d}"], "converged") for d in (2, -5, 10)},
    "jerk-left-5deg": (["--faults", "jerk:start=1.0,deg=5,eye=left"], "converged"),
    **{f"latency-{n}f": (["--latency-frames", str(n)], "converged") for n in (1, 2, 3)},
    "distractor-40mm": (["--faults", "distractor:start=0.5,offset_mm=40"], "converged"),
    "occlusion-20f-resume": (["--faults", "occlusion:marker=hand,start=1.0,frames=20",
                              "--resume-on-reappear"], "converged"),
    "occluder-20f-resume": (["--faults", "occluder:start=1.0,frames=20", "--resume-on-reappear"],
                            "converged"),
    **{f"occlusion-{m}-{n}f": (["--faults", f"occlusion:marker={m},start=1.0,frames={n}"], "feature_lost")
       for m in ("hand", "target") for n in (15, 30)},
    "drop-15f": (["--faults", "drop:start=1.0,frames=15"], "feature_lost"),
    "occluder-hand": (["--faults", "occluder:start=1.0"], "feature_lost"),
    "occluder-target": (["--faults", "occluder:start=1.0,marker=target"], "feature_lost"),
    "distractor-on-target": (["--faults", "distractor:start=0.5,offset_mm=0"], "feature_lost"),
}


def check_faults(plant, faults) -> None:
    """Refuse, before the run, a fault that needs what the plant lacks (:attr:`Fault.needs`).

    Raises
    ------
    FaultError
        ``--faults jerk: needs a plant with set_camera_angles (the simulator's scene); <plant> has none``.
    """
    for fault in faults:
        missing = [name for name in fault.needs if not hasattr(plant, name)]
        if missing:
            raise FaultError(f"--faults {fault.kind}: needs a plant with {', '.join(missing)} (the "
                             f"simulator's scene); {type(plant).__name__} has none")


class FeatureCorruption:
    """The perception's corruption port for an episode: Gaussian noise then the faults'
    ``corrupt``, in that order, on one seeded random source.

    Parameters
    ----------
    noise_px : float
        Standard deviation of the noise on every raw feature [px] (0: none).
    faults : sequence of Fault
    seed : int
        Seeds ``numpy.random.default_rng``.
    """

    def __init__(self, noise_px: float = 0.0, faults=(), seed: int = 0) -> None:
        self.noise_px, self.faults = float(noise_px), list(faults)
        self.rng = np.random.default_rng(seed)

    def __call__(self, k: int, raw: np.ndarray) -> np.ndarray:
        """Corrupted copy of period ``k``'s raw features (2, 4) [px]."""
        if self.noise_px > 0:
            raw = raw + self.rng.normal(0.0, self.noise_px, raw.shape)
        for fault in self.faults:
            raw = fault.corrupt(k, raw, self.rng)
        return raw


def parse_fault(text: str) -> Fault:
    """One spec string ``KIND:KEY=VALUE,...`` -> fault object (see the module table).

    Raises
    ------
    FaultError
        Unknown kind or key, a value of the wrong type, out of range, NaN or inf.
    """
    where = f"--faults {text!r}"
    kind, _, rest = str(text).strip().partition(":")
    kind = kind.strip()
    if kind in ("latency", "noise"):
        raise FaultError(f"{where}: {kind} is a loop setting; use --latency-frames N or --noise-px S")
    if kind not in FAULT_KINDS:
        raise FaultError(f"{where}: unknown fault kind {kind!r}; choose one of "
                         f"{', '.join(FAULT_KINDS)} ({_HINT})")
    kwargs: dict = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not value:
            raise FaultError(f"{where}: {item!r} is not KEY=VALUE ({_HINT})")
        if key not in _ALLOWED[kind]:
            raise FaultError(f"{where}: {kind} takes {', '.join(sorted(_ALLOWED[kind]))}, not {key!r}")
        rule = _KEYS[key]
        if isinstance(rule, set):
            if value not in rule:
                raise FaultError(f"{where}: {key}={value}: choose one of {', '.join(sorted(rule))}")
            kwargs[key] = value
            continue
        typ, lo, hi = rule
        try:
            number = typ(value) if typ is int else float(value)
        except ValueError:
            raise FaultError(f"{where}: {key}={value} is not a {'whole ' if typ is int else ''}"
                             "number") from None
        if not (math.isfinite(number) and lo <= number <= hi):
            raise FaultError(f"{where}: {key}={value} out of range {lo:g}..{hi:g}")
        kwargs[key] = number
    if "start" not in kwargs:
        raise FaultError(f"{where}: needs start=SECONDS ({_HINT})")
    kwargs["start_s"] = kwargs.pop("start")
    if kind in ("occlusion", "drop") and kwargs.get("frames", 1) < 1:
        raise FaultError(f"{where}: frames must be at least 1")
    return FAULT_KINDS[kind](**kwargs)


def parse_faults(specs) -> list[Fault]:
    """A list of spec strings -> fault objects, in order (``lvs servo --faults``, ``lvs sweep``).

    Parameters
    ----------
    specs : iterable of str or None
    """
    if specs is None:
        return []
    if isinstance(specs, str):
        specs = [specs]
    return [parse_fault(s) for s in specs]
