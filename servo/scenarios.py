"""Start and target of a servo episode: the paper's scenarios and user-given ones.

The paper's Sec 5.2 situations: ``paper-1`` moves the hand from
(x, z) = (-300, 200) mm to (100, 300) mm in the level plane y = 0; ``paper-2`` is the
reverse. ``region`` is the pair inside the fitting region used for the joint-path
comparison: (j1, j2) = (55, 95) deg to (25, 65) deg; ``region-back`` the reverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lvs.model.camera import CameraParameters, project, stereo_poses, to_camera
from lvs.model.geometry import Geometry
from lvs.model.kinematics import UnreachableError, forward, inverse
from lvs.plant.kinematic import gaze_angles

__all__ = ["Scenario", "SCENARIOS", "PLANTS", "scenario_from_args", "parse_triple", "OutOfViewError",
           "check_in_view"]


class OutOfViewError(ValueError):
    """A start or target the cameras cannot both see (:func:`check_in_view`)."""


@dataclass(frozen=True)
class Scenario:
    """Start joints and target point of an episode.

    Attributes
    ----------
    name : str
    start_joints : ndarray, shape (3,)
        Arm joints at the start [rad].
    target : ndarray, shape (3,)
        Target point in Sigma_0 [m].
    """

    name: str
    start_joints: np.ndarray
    target: np.ndarray

    @property
    def planar(self) -> bool:
        """True when start and target lie in the arm's level plane (j0 = 0, y = 0)."""
        return abs(float(self.start_joints[0])) < 1e-12 and abs(float(self.target[1])) < 1e-9

    def target_joints(self, geometry: Geometry) -> np.ndarray:
        """Joints that put the hand on the target (elbow branch of eq 1) [rad]."""
        return inverse(self.target, geometry.Lu, geometry.Lf)


def _mm(x, y, z) -> np.ndarray:
    return np.array([x, y, z], dtype=float) * 1e-3


def _joints_deg(*j) -> np.ndarray:
    return np.radians(np.array(j, dtype=float))


def _paper(geometry: Geometry, start: np.ndarray, target: np.ndarray, name: str) -> Scenario:
    return Scenario(name, inverse(start, geometry.Lu, geometry.Lf), target)


#: True plants that differ from the nominal one an L-VS map was computed for, as ``--set``
#: overrides of the default :class:`~lvs.model.geometry.Geometry`: links +-10 %, head +-20 mm,
#: baseline +-10 %, focal length +-10 %, apart and together (the paper's claim that L-VS
#: needs no calibration; ``tests/test_servo_claims.py`` and claim 5.1 of ``lvs experiment
#: paper``).
PLANTS: dict[str, tuple[str, ...]] = {
    "links": ("Lu_mm=275", "Lf_mm=342"),
    "head": ("W_mm=-180", "K_mm=-220", "G_mm=20"),
    "baseline": ("baseline_mm=63",),
    "focal": ("focal_mm=3.3",),
    "all+": ("Lu_mm=275", "Lf_mm=418", "W_mm=-180", "K_mm=-180", "G_mm=20", "baseline_mm=77",
             "focal_mm=3.3"),
    "all-": ("Lu_mm=225", "Lf_mm=342", "W_mm=-220", "K_mm=-220", "G_mm=-20", "baseline_mm=63",
             "focal_mm=2.7"),
}

SCENARIOS = {
    "paper-1": lambda g: _paper(g, _mm(-300, 0, 200), _mm(100, 0, 300), "paper-1"),
    "paper-2": lambda g: _paper(g, _mm(100, 0, 300), _mm(-300, 0, 200), "paper-2"),
    "region": lambda g: Scenario("region", _joints_deg(0, 55, 95),
                                 forward(_joints_deg(0, 25, 65), g.Lu, g.Lf)),
    "region-back": lambda g: Scenario("region-back", _joints_deg(0, 25, 65),
                                      forward(_joints_deg(0, 55, 95), g.Lu, g.Lf)),
}


def parse_triple(text: str, what: str) -> np.ndarray:
    """``"X,Y,Z"`` -> array of three finite floats; one-line ValueError otherwise."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what} {text!r}: expected three numbers X,Y,Z, for example {what} -300,0,200")
    return np.array(values)


def scenario_from_args(geometry: Geometry, scenario: str | None = None, start: str | None = None,
                       target: str | None = None, start_joints: str | None = None,
                       target_joints: str | None = None) -> Scenario:
    """The episode's scenario from command-line strings (mm and deg), checked.

    Raises
    ------
    ValueError
        Malformed numbers, a start or target out of reach or outside the joint limits.
    """
    given = [x is not None for x in (start, target, start_joints, target_joints)]
    if scenario is not None and any(given):
        raise ValueError("give either --scenario or --start/--target (or --start-joints/--target-joints)")
    if not any(given):
        name = scenario or "paper-1"
        if name not in SCENARIOS:
            raise ValueError(f"--scenario {name}: unknown; choose from {', '.join(SCENARIOS)}")
        sc = SCENARIOS[name](geometry)
    else:
        if (start is None) == (start_joints is None) or (target is None) == (target_joints is None):
            raise ValueError("give one start (--start X,Y,Z or --start-joints J0,J1,J2) and one target "
                             "(--target X,Y,Z or --target-joints J0,J1,J2)")
        try:
            j_start = (np.radians(parse_triple(start_joints, "--start-joints")) if start_joints
                       else inverse(parse_triple(start, "--start") * 1e-3, geometry.Lu, geometry.Lf))
            P_target = (forward(np.radians(parse_triple(target_joints, "--target-joints")),
                                geometry.Lu, geometry.Lf) if target_joints
                        else parse_triple(target, "--target") * 1e-3)
            inverse(P_target, geometry.Lu, geometry.Lf)
        except UnreachableError as exc:
            raise ValueError(str(exc)) from None
        sc = Scenario("custom", j_start, P_target)
    lo, hi = np.array(geometry.joint_lower), np.array(geometry.joint_upper)
    for label, j in (("start", sc.start_joints), ("target", sc.target_joints(geometry))):
        if np.any(j < lo) or np.any(j > hi):
            raise ValueError(
                f"the {label} needs joints {np.round(np.degrees(j), 1).tolist()} deg, outside the "
                f"joint limits {np.degrees(lo).round().tolist()}..{np.degrees(hi).round().tolist()}")
    return sc


def check_in_view(g: Geometry, sc: Scenario, margin_px: float = 15.0) -> None:
    """Raise :class:`OutOfViewError` unless hand (at the start) and target are both in front of
    both cameras and ``margin_px`` inside both images when the cameras centre them
    (:func:`lvs.plant.kinematic.gaze_angles`): what an episode needs to start."""
    cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    hand = forward(sc.start_joints, g.Lu, g.Lf)
    poses = stereo_poses(gaze_angles(g, hand, sc.target), g.head, g.E)
    points = np.array([sc.target, hand])
    depth = [to_camera(o_M_c, points)[:, 2] for o_M_c in poses]  # (2,) per camera
    with np.errstate(divide="ignore", invalid="ignore"):
        pixels = [cam.meter_to_pixel(project(o_M_c, points)) for o_M_c in poses]  # (2, 2) per camera
    for i, (label, P) in enumerate((("target", sc.target), ("hand at the start", hand))):
        for c in range(2):
            if depth[c][i] <= 0.05:
                raise OutOfViewError(f"the {label} {np.round(P * 1e3).tolist()} mm is behind or too "
                                     "close to the cameras; choose a point in front of the head")
            u, v = pixels[c][i].tolist()
            inside = (margin_px <= u <= cam.width - 1 - margin_px
                      and margin_px <= v <= cam.height - 1 - margin_px)
            if not inside:
                raise OutOfViewError(f"the {label} {np.round(P * 1e3).tolist()} mm is out of view when "
                                     "the cameras centre hand and target; bring them closer together")
