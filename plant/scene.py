"""The simulated scene: the arm, the head and the markers as PyBullet bodies, their sizes and colours.

Both multibodies have their base frames oriented as Sigma_0 (a rotation of -90 deg about x
from PyBullet's z-up world, :data:`lvs.model.frames.SIGMA_TO_WORLD`), so every link frame and
joint axis here is written in Sigma_0 axes. No body has a collision shape.

Arm
---
Links: the arm plane turned by j0 about the lateral x axis, the upper arm ``Lu`` and the
forearm ``Lf`` turned by j1 and j2 (:class:`lvs.model.geometry.Geometry`), and a fixed "hand"
link at the forearm tip: its origin is the hand point of eq (1) and the centre of the hand
marker. Masses 0.2, 1.5, 1.0 and 0.05 kg, each link a solid rod (its inertia). The upper arm
is drawn as a cylinder of radius :data:`UPPER_ARM_RADIUS`, the forearm as a truncated cone
(14 mm radius at the elbow, 4 mm near the wrist) ending :data:`FOREARM_GAP` short of the hand
centre, so that it does not hide the hand marker.

Head
----
A fixed base at the head centre ``(W, K, G)``; links: the neck (vertical axis through the head
centre), the tilt bar (the baseline, x axis) and the two cameras on it at ``-+ (E, 0, 0)``,
each panning about its own y axis; each link drawn as a box (:func:`build_head`).

Markers
-------
Hand: a sphere of radius :data:`HAND_RADIUS`, a level-3 icosphere (every face about the same
size). Target: a torus of ring radius :data:`RING_RADIUS` and tube :data:`RING_TUBE_RADIUS`
whose axis points from its centre to the head centre (:func:`target_pose`: it faces the head;
at convergence the hand sphere sits in its hole and neither hides the other). The meshes are
``plant/assets/*.obj`` (written by ``plant/assets/make_meshes.py``).

Colours
-------
Flat: hand marker pure red :data:`HAND_RGB`, target ring pure green :data:`TARGET_RGB`, every
other object of the lean scene achromatic (arm :data:`ARM_RGB`, head :data:`HEAD_RGB`,
background white). Lit flat, a pixel covered by a marker has exactly the marker's colour, like
an emissive LED, and in a supersampled window :func:`coverage` recovers each marker's covered
fraction from the colour.

Scenes
------
``"lean"``: arm, head and markers, nothing else (a renderer's cost grows with the pixels the
bodies cover, so no big surfaces). ``"cluttered"``: also a floor, a table and seeded
distractors of other colours behind the workspace (:func:`build_clutter`). Spheres added at
run time (:func:`sphere_body`) are the occluders and distractors of fault injection.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from lvs.model.frames import SIGMA_TO_WORLD, sigma_to_world
from lvs.model.geometry import Geometry
from lvs.plant.bullet import pybullet

__all__ = ["PlantError", "coverage", "ASSETS", "HAND_RGB", "TARGET_RGB", "ARM_RGB", "HEAD_RGB",
           "HAND_RADIUS", "RING_RADIUS", "RING_TUBE_RADIUS", "UPPER_ARM_RADIUS", "FOREARM_GAP"]

ASSETS = Path(__file__).resolve().parent / "assets"

SIGMA_TO_WORLD_QUAT = (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # (x, y, z, w): Rx(-90 deg)

HAND_RGB = (255, 0, 0)
TARGET_RGB = (0, 255, 0)
ARM_RGB = (128, 128, 128)
HEAD_RGB = (96, 96, 96)

HAND_RADIUS = 0.008          # hand marker sphere [m]
RING_RADIUS = 0.020          # target torus ring radius [m] (must match assets/torus.obj)
RING_TUBE_RADIUS = 0.0035    # target torus tube radius [m]
UPPER_ARM_RADIUS = 0.018     # [m] (must match assets/rod.obj)
FOREARM_GAP = 0.045          # the drawn forearm ends this far short of the hand centre [m]

# Link indices of the two multibodies.
ARM_JOINTS = (0, 1, 2)
HAND_LINK = 3
NECK, TILT, LEFT, RIGHT = 0, 1, 2, 3
CAMERA_LINK = {"left": LEFT, "right": RIGHT}
CAMERA_JOINTS = (LEFT, RIGHT, TILT)  # read in the order (alpha_L, alpha_R, alpha_D)
LINKS = [0, 1, 2, 3]  # every link of either multibody


class PlantError(ValueError):
    """A bad argument to the simulated plant (shape, side, window, option)."""


def coverage(window: np.ndarray, marker: str) -> np.ndarray:
    """Fraction of each pixel covered by the hand or the target marker, from its colour.

    ``c_hand = (R - B) / 255`` and ``c_target = (G - B) / 255``. In flat lighting this is exact for
    any mixture, within a pixel, of the red hand, the green ring and achromatic surfaces (the
    background, arm and head have equal R, G, B), because both markers have B = 0 and one full
    channel. (Projecting ``pixel - background`` onto ``marker - background`` instead would count a
    grey arm pixel as half covered.) In the cluttered scene or with ``lighting="lit"`` it is an
    approximation.

    Parameters
    ----------
    window : ndarray, shape (h, w, 3)
        RGB values 0..255 (uint8 or float), e.g. from :meth:`lvs.plant.sim.HandEyeSim.render_window`.
    marker : {"hand", "target"}

    Returns
    -------
    ndarray, float64, shape (h, w), clipped to 0..1.
    """
    if marker not in ("hand", "target"):
        raise PlantError(f"coverage: marker {marker!r}: choose 'hand' or 'target'")
    win = np.asarray(window, dtype=float)
    ch = 0 if marker == "hand" else 1
    return np.clip((win[..., ch] - win[..., 2]) / 255.0, 0.0, 1.0)


def rgba(rgb) -> list[float]:
    """PyBullet's ``rgbaColor`` (0..1, opaque) of a colour 0..255."""
    return [c / 255.0 for c in rgb] + [1.0]


def _quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix -> PyBullet quaternion (x, y, z, w)."""
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2
    y = math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2
    z = math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2
    x = math.copysign(x, R[2, 1] - R[1, 2])
    y = math.copysign(y, R[0, 2] - R[2, 0])
    z = math.copysign(z, R[1, 0] - R[0, 1])
    return (x, y, z, w)


def target_pose(head: np.ndarray, P: np.ndarray) -> tuple[list[float], tuple[float, float, float, float]]:
    """World position and quaternion (x, y, z, w) of the target ring centred at ``P`` (3,)
    Sigma_0 [m] with its axis (the torus' z) pointing at ``head`` (3,)."""
    n = head - P
    n /= np.linalg.norm(n)
    ref = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, n)
    x /= np.linalg.norm(x)
    R = SIGMA_TO_WORLD @ np.column_stack([x, np.cross(n, x), n])
    return sigma_to_world(P).tolist(), _quat_from_matrix(R)


def _link_inertia(p, body: int, link: int, mass: float, length: float, radius: float) -> None:
    """Give a link the inertia of a solid rod along its x axis (no collision shape to derive it)."""
    ixx = 0.5 * mass * radius ** 2
    iyy = mass * (3 * radius ** 2 + length ** 2) / 12
    p.changeDynamics(body, link, localInertiaDiagonal=[ixx, iyy, iyy],
                     linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)


def build_arm(p, g: Geometry, draw_arm: bool) -> int:
    """The arm multibody (module docstring) on client ``p``; its body id. ``draw_arm`` False
    draws the hand marker alone."""
    forearm_len = g.Lf - FOREARM_GAP
    if draw_arm:
        # cut meshes, not GEOM_CYLINDER: TinyRenderer's cost follows triangle bounding boxes
        upper = p.createVisualShape(
            pybullet.GEOM_MESH, fileName=str(ASSETS / "rod.obj"), meshScale=[g.Lu, 1, 1],
            rgbaColor=rgba(ARM_RGB))
        fore = p.createVisualShape(
            pybullet.GEOM_MESH, fileName=str(ASSETS / "taper.obj"), meshScale=[forearm_len, 1, 1],
            rgbaColor=rgba(ARM_RGB))
    else:
        upper = fore = -1
    hand = p.createVisualShape(pybullet.GEOM_MESH, fileName=str(ASSETS / "icosphere3.obj"),
                               meshScale=[HAND_RADIUS] * 3, rgbaColor=rgba(HAND_RGB))
    revolute, fixed = pybullet.JOINT_REVOLUTE, pybullet.JOINT_FIXED
    # link:            plane       upper arm     forearm      hand
    masses = [0.2, 1.5, 1.0, 0.05]
    visuals = [-1, upper, fore, hand]
    positions = [[0, 0, 0], [0, 0, 0], [g.Lu, 0, 0], [g.Lf, 0, 0]]
    inertial = [[0, 0, 0], [g.Lu / 2, 0, 0], [g.Lf / 2, 0, 0], [0, 0, 0]]
    parents = [0, 1, 2, 3]
    types = [revolute, revolute, revolute, fixed]
    # j0: Rx(-j0) turns z towards +y (eq 1: y = z~ sin j0); j1, j2: turn x towards +z, about -y.
    axes = [[-1, 0, 0], [0, -1, 0], [0, -1, 0], [0, 0, 1]]
    n = len(masses)
    body = p.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
        basePosition=[0, 0, 0], baseOrientation=SIGMA_TO_WORLD_QUAT,
        linkMasses=masses, linkCollisionShapeIndices=[-1] * n, linkVisualShapeIndices=visuals,
        linkPositions=positions, linkOrientations=[[0, 0, 0, 1]] * n,
        linkInertialFramePositions=inertial, linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
        linkParentIndices=parents, linkJointTypes=types, linkJointAxis=axes,
        useMaximalCoordinates=False)
    for link, (m, length) in enumerate(zip(masses, [0.05, g.Lu, g.Lf, 0.016], strict=True)):
        _link_inertia(p, body, link, m, length, 0.02)
    return body


def head_boxes(g: Geometry) -> list[tuple[list[float], list[float]]]:
    """(visual frame position, half extents) [m] of the box drawn for each head link: the neck,
    the bar and each camera."""
    E = g.E
    return [([0, -0.05, -0.03], [0.02, 0.03, 0.02]), ([0, 0, -0.035], [E + 0.012, 0.006, 0.006]),
            ([0, 0, -0.016], [0.012, 0.012, 0.01]), ([0, 0, -0.016], [0.012, 0.012, 0.01])]


def build_head(p, g: Geometry) -> int:
    """The head multibody (module docstring) on client ``p``; its body id."""
    E = g.E
    box = pybullet.GEOM_BOX
    neck, bar, cam = (p.createVisualShape(box, halfExtents=half, rgbaColor=rgba(HEAD_RGB),
                                          visualFramePosition=pos)
                      for pos, half in head_boxes(g)[:3])
    revolute = pybullet.JOINT_REVOLUTE
    masses = [0.5, 0.2, 0.05, 0.05]
    body = p.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
        basePosition=sigma_to_world(g.head).tolist(), baseOrientation=SIGMA_TO_WORLD_QUAT,
        linkMasses=masses, linkCollisionShapeIndices=[-1] * 4,
        linkVisualShapeIndices=[neck, bar, cam, cam],
        linkPositions=[[0, 0, 0], [0, 0, 0], [-E, 0, 0], [E, 0, 0]],
        linkOrientations=[[0, 0, 0, 1]] * 4,
        linkInertialFramePositions=[[0, 0, 0]] * 4, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
        linkParentIndices=[0, 1, 2, 2], linkJointTypes=[revolute] * 4,
        # neck about the vertical; tilt Rx(-alpha_D); pans Ry(alpha) about each camera's y axis
        linkJointAxis=[[0, 1, 0], [-1, 0, 0], [0, 1, 0], [0, 1, 0]])
    for link, m in enumerate(masses):
        _link_inertia(p, body, link, m, 0.03, 0.02)
    return body


def build_clutter(p, seed: int) -> None:
    """Floor, table and eight distractor boxes laid out by ``seed``, all in Sigma_0 (y down);
    their colours avoid the markers'."""
    rng = np.random.default_rng(seed)

    def box(centre, half, rgb):
        vis = p.createVisualShape(pybullet.GEOM_BOX, halfExtents=list(half), rgbaColor=rgba(rgb))
        p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis,
                          basePosition=sigma_to_world(centre).tolist(),
                          baseOrientation=SIGMA_TO_WORLD_QUAT)

    box([0.0, 0.60, 0.5], [1.5, 0.01, 1.5], (150, 140, 120))            # floor, 600 mm down
    box([-0.1, 0.15, 0.55], [0.5, 0.01, 0.35], (170, 120, 80))          # table top, 150 mm down
    palette = [(255, 140, 0), (200, 0, 200), (0, 160, 200), (230, 230, 0), (40, 40, 220),
               (90, 60, 30), (220, 220, 220), (180, 40, 60)]
    for i in range(8):
        half = rng.uniform(0.015, 0.05, size=3)
        x, z = rng.uniform(-0.55, 0.35), rng.uniform(0.55, 0.85)
        box([x, 0.14 - half[1], z], half, palette[i % len(palette)])


def target_visual(p) -> int:
    """The target torus' visual shape (one for every placement of the ring)."""
    return p.createVisualShape(pybullet.GEOM_MESH, fileName=str(ASSETS / "torus.obj"),
                               rgbaColor=rgba(TARGET_RGB))


def sphere_body(p, P: np.ndarray, radius: float, rgb) -> int:
    """A massless flat-coloured sphere (the hand marker's icosphere) of ``radius`` [m] centred
    at ``P`` (3,) Sigma_0 [m]; its body id."""
    vis = p.createVisualShape(pybullet.GEOM_MESH, fileName=str(ASSETS / "icosphere3.obj"),
                              meshScale=[float(radius)] * 3, rgbaColor=rgba(rgb))
    return p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=sigma_to_world(P).tolist())


def bounding_spheres(arm: int, head: int, g: Geometry, draw_arm: bool
                     ) -> list[tuple[int, int, np.ndarray, float, list[float]]]:
    """(body, link, centre in the link frame (3,) [m], radius [m], rgba) of each drawn link of
    the arm and head bodies (the culling of :mod:`lvs.plant.render`)."""
    fore = g.Lf - FOREARM_GAP
    links = [(HAND_LINK, np.zeros(3), HAND_RADIUS, HAND_RGB)]
    if draw_arm:
        links += [(1, np.array([g.Lu / 2, 0, 0]), math.hypot(g.Lu / 2, UPPER_ARM_RADIUS), ARM_RGB),
                  (2, np.array([fore / 2, 0, 0]), math.hypot(fore / 2, 0.014), ARM_RGB)]
    out = [(arm, link, c, r, rgba(rgb)) for link, c, r, rgb in links]
    for link, (c, half) in enumerate(head_boxes(g)):
        out.append((head, link, np.array(c), float(np.linalg.norm(half)), rgba(HEAD_RGB)))
    return out
