"""The PyBullet hand-eye system: a 3-DOF arm and a head with two pan-tilt cameras (paper Fig. 1).

Everything runs in PyBullet's DIRECT mode (no GUI); the meshes are shipped in ``plant/assets/``
(written once by ``plant/assets/make_meshes.py``, committed).

Frames
------
Sigma_0 (the paper's): origin at the shoulder, x lateral, y *down*, z forward. PyBullet's world is
z-up. The one transform between them is :data:`lvs.model.frames.SIGMA_TO_WORLD`::

    world = (x0, z0, -y0)      i.e.  world X = Sigma x,  world Y = Sigma z,  world Z = -Sigma y

(a rotation of -90 deg about x). Both multibodies have their base frames oriented as Sigma_0, so
every link frame and joint axis below is written in Sigma_0 axes; :func:`sigma_to_world` and
:func:`world_to_sigma` are the only places the transform is applied.

Arm
---
Joints ``j = (j0, j1, j2)`` as in eq (1) (:func:`lvs.model.kinematics.forward`): j0 turns the arm plane
about the lateral x axis (positive j0 moves the hand down, +y), j1 is the shoulder (from +x towards
+z in the arm plane), j2 the elbow. Shoulder at the Sigma_0 origin, upper arm ``Lu``, forearm ``Lf``
(from :class:`lvs.model.geometry.Geometry`). A fixed "hand" link sits at the forearm tip: its origin is
the hand point of eq (1) and the centre of the hand marker. Joints are velocity controlled: a
command set by :meth:`HandEyeSim.set_joint_velocities` is held until changed, PyBullet's velocity
motor tracks it with a force limit of :data:`ARM_FORCE_LIMIT` (50 Nm; the gravity load of the
1.5 kg upper arm and 1 kg forearm is at most 6.5 Nm, so the motors never saturate). Joint limits
``Geometry.joint_lower/upper`` are enforced by the plant: a command pushing a joint past its limit
is replaced by zero for that joint (the joint stops within one physics step, 1/240 s, of it).
No collisions are simulated.

Head
----
A fixed base at the head centre ``(W, K, G)``, a neck joint zeta (vertical axis through the head
centre, positive turning the optical axes to +x; held still unless commanded by
:meth:`HandEyeSim.set_neck_velocity`, within ``Geometry.neck_limit``), a common tilt
``alpha_D`` about the baseline (x) axis, and two pans ``alpha_L``, ``alpha_R`` about each camera's own
y axis, within ``Geometry.pan_limit``. The optical centres lie on the gimbal axes, at
``head -+ (E, 0, 0)``; camera frame x right,
y down, z along the optical axis; rotation ``0_R_c = Rx(-alpha_D) Ry(alpha)``: positive pan turns the
optical axis to +x, positive tilt to +y (down). This is exactly ``lvs.model.camera.stereo_poses``.

Rendering
---------
Pinhole intrinsics from focal length, sensor size and resolution (:class:`Intrinsics`, the formula of
``lvs.model.camera.CameraParameters.from_sensor``: ``px = focal W / sensor_w``, ``u0 = (W - 1)/2``;
pixel centres at integer coordinates). The projection matrix is a frustum computed from them with
``pybullet.computeProjectionMatrix(left, right, bottom, top, near, far)``, never a free field of
view. TinyRenderer draws its image +0.5 px right and -0.5 px up of the frustum it is given
(measured; EGL draws it where OpenGL says); the frustum is shifted by the opposite amount
(:data:`RENDERER_OFFSET_PX`) so the rendered image is the ideal pinhole image, and
:meth:`HandEyeSim.project` is what is drawn (the tests prove it).

Colours are flat and unlit by default (ambient 1, diffuse 0, specular 0, no shadow): a pixel
covered by a marker has exactly the marker's colour, so a marker acts like an emissive LED. Hand
marker pure red :data:`HAND_RGB` (255, 0, 0), target ring pure green :data:`TARGET_RGB` (0, 255, 0);
every other object of the lean scene is achromatic: arm grey :data:`ARM_RGB` (128), head
:data:`HEAD_RGB` (96), background white :data:`BACKGROUND_RGB` (TinyRenderer's clear colour). In a
supersampled window a pixel is a mixture of these, and :func:`coverage` recovers each marker's
covered fraction exactly: ``(R - B)/255`` for the hand, ``(G - B)/255`` for the ring.
``lighting="lit"`` shades with a directional light instead (for robustness tests).

:meth:`HandEyeSim.render_window` renders a window of pixels through an off-axis sub-frustum of the
same camera, ``k x k`` supersampled and box-filtered: each output pixel is the average of ``k**2``
samples over its area, like a real pixel integrating light. With ``k = 1`` it equals the crop of
:meth:`HandEyeSim.render` pixel for pixel.

Markers
-------
Hand: a sphere of radius :data:`HAND_RADIUS` (8 mm), a level-3 icosphere. Target: a torus, ring radius
20 mm, tube 3.5 mm, whose axis points from its centre to the head centre ``(W, K, G)`` (it faces the
head; at convergence the hand sphere sits in its hole and neither hides the other). The upper arm
is drawn as a cylinder of radius :data:`UPPER_ARM_RADIUS` (18 mm), the forearm as a truncated cone,
14 mm radius at the elbow, 4 mm near the wrist, ending
:data:`FOREARM_GAP` (45 mm) short of the hand centre, so that it does not hide the hand marker.

Scenes
------
``scene="lean"`` (default): arm, head, markers and nothing else: rendering cost grows with the pixels
covered, so no big surfaces. ``scene="cluttered"``: a floor, a table and seeded distractor objects
of other colours behind the workspace.
Objects can be added at run time (fault injection): :meth:`HandEyeSim.add_sphere` (an achromatic
occluder, or a red distractor like the hand marker), :meth:`~HandEyeSim.move_body`,
:meth:`~HandEyeSim.remove_body`; ``set_camera_angles(alpha, instant=True)`` jerks the head.

Ground truth (:meth:`HandEyeSim.joint_angles`, :meth:`~HandEyeSim.camera_angles`,
:meth:`~HandEyeSim.hand_position`, :meth:`~HandEyeSim.target_position`,
:meth:`~HandEyeSim.camera_pose`, :meth:`~HandEyeSim.project`) is for evaluation only; a controller
sees images.

Size: over 500 lines because :class:`HandEyeSim` is one PyBullet client's state (the arm and head
bodies, the markers, the camera and its render buffers, the window cache) and nearly all of its
methods read or change that state together; cut into modules, each would have to reach into the
same client and bodies. The parts that need none of it (frames, coverage, intrinsics) are small
module-level functions here.
"""

from __future__ import annotations

import functools
import importlib.util
import inspect
import math
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from lvs.model.camera import CameraParameters, to_camera
from lvs.model.frames import FAR, NEAR, SIGMA_TO_WORLD, sigma_to_world, world_to_sigma
from lvs.model.geometry import Geometry
from lvs.plant import DEFAULT_RENDERER
from lvs.plant.interface import RENDER_CLOCK, Frame, rate_within_limits


@contextmanager
def _quiet_fds(fds: tuple[int, ...] = (2,)):
    """Send C-level output on the given file descriptors to /dev/null (Python's sys.stderr
    redirection does not catch what a C extension prints)."""
    sys.stdout.flush()
    sys.stderr.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    saved = [os.dup(fd) for fd in fds]
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        for fd, s in zip(fds, saved, strict=True):
            os.dup2(s, fd)
            os.close(s)
        os.close(devnull)


with _quiet_fds():  # pybullet prints "pybullet build time: ..." on stderr when imported
    import pybullet
    from pybullet_utils import bullet_client

__all__ = [
    "HandEyeSim", "PlantError", "SIGMA_TO_WORLD", "sigma_to_world", "world_to_sigma",
    "coverage", "BACKGROUND_RGB", "BACKGROUND_RGB_BY_RENDERER", "HAND_RGB", "TARGET_RGB", "ARM_RGB",
    "HEAD_RGB", "HAND_RADIUS",
    "RING_RADIUS", "RING_TUBE_RADIUS", "FOREARM_GAP", "ARM_FORCE_LIMIT", "RENDERER_OFFSET_PX",
    "RENDER_CLOCK", "DEFAULT_RENDERER",
]

ASSETS = Path(__file__).resolve().parent / "assets"

_SIGMA_TO_WORLD_QUAT = (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # (x, y, z, w): Rx(-90 deg)

BACKGROUND_RGB = (255, 255, 255)  # TinyRenderer's clear colour, measured (checked by a test)
#: Background colour per renderer (EGL clears to PyBullet's blue-grey and shades with its own light).
BACKGROUND_RGB_BY_RENDERER = {"tiny": BACKGROUND_RGB, "compiled": BACKGROUND_RGB, "egl": (178, 178, 204)}
HAND_RGB = (255, 0, 0)
TARGET_RGB = (0, 255, 0)
ARM_RGB = (128, 128, 128)
HEAD_RGB = (96, 96, 96)

HAND_RADIUS = 0.008          # hand marker sphere [m]
RING_RADIUS = 0.020          # target torus ring radius [m] (must match assets/torus.obj)
RING_TUBE_RADIUS = 0.0035    # target torus tube radius [m]
UPPER_ARM_RADIUS = 0.018     # [m]
FOREARM_GAP = 0.045          # the drawn forearm ends this far short of the hand centre [m]
ARM_FORCE_LIMIT = 50.0       # [N m] velocity-motor force limit of each arm joint
CAMERA_FORCE_LIMIT = 5.0     # [N m] for the head joints

#: Where each renderer draws its image relative to the frustum it is given, in pixels of the
#: rendered image (u right, v down); the frustum is shifted by the opposite amount.
RENDERER_OFFSET_PX = {"tiny": (0.5, -0.5), "compiled": (0.5, -0.5), "egl": (0.0, 0.0)}

# Link indices of the two multibodies.
_ARM_JOINTS = (0, 1, 2)
_HAND_LINK = 3
_NECK, _TILT, _LEFT, _RIGHT = 0, 1, 2, 3
_CAMERA_LINK = {"left": _LEFT, "right": _RIGHT}
_CAMERA_JOINTS = (_LEFT, _RIGHT, _TILT)
_LINKS = [0, 1, 2, 3]  # every link of either multibody


class PlantError(ValueError):
    """A bad argument to the simulated plant (shape, side, window, option)."""


class _Client(bullet_client.BulletClient):
    """pybullet_utils' client with pybullet's functions bound to its client id once, when it
    connects. ``BulletClient.__getattr__`` runs ``inspect.isbuiltin`` and builds a new
    ``functools.partial`` on every call (~15 calls a period); here a call is one instance
    attribute lookup. ``disconnect`` still goes through ``__getattr__``, which marks the
    client closed."""

    def __init__(self, connection_mode: int) -> None:
        super().__init__(connection_mode=connection_mode)
        for name, f in vars(pybullet).items():
            if name != "disconnect" and inspect.isbuiltin(f):
                self.__dict__[name] = functools.partial(f, physicsClientId=self._client)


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
        RGB values 0..255 (uint8 or float), e.g. from :meth:`HandEyeSim.render_window`.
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


def _vec3(a, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=float).reshape(-1)
    if v.shape != (3,) or not all(map(math.isfinite, v.tolist())):
        raise PlantError(f"{name} must be 3 finite numbers, got {a!r}")
    return v


class HandEyeSim:
    """The simulated hand-eye system (see the module docstring for frames and conventions).

    It implements both :class:`lvs.plant.interface.HandEyePlant` (what a controller uses:
    encoders, velocity commands, :meth:`capture`, :meth:`step_frame`) and
    :class:`lvs.plant.interface.GroundTruth` (what evaluation reads).

    Parameters
    ----------
    geometry : Geometry
        Link lengths, head position, baseline, camera (focal, sensor, resolution), joint limits.
    renderer : {"compiled", "tiny", "egl"} or None
        "compiled": windows drawn by the compiled rasteriser of :mod:`lvs.plant.raster` (TinyRenderer's
        rules, pixel for pixel but along some edges, ~10x faster), full frames by TinyRenderer;
        lean scene and flat lighting only. "tiny": TinyRenderer (CPU) for everything. "egl": the
        EGL plugin (software Mesa here; colours are then lit by its own shader and not exactly
        flat). None (default): :data:`DEFAULT_RENDERER` for a lean flat scene, else "tiny".
    scene : {"lean", "cluttered"}
        Markers, arm and head only; or add a floor, a table and seeded distractors.
    lighting : {"flat", "lit"}
        Flat unlit colours (default; coverage recoverable from colour) or directional lighting.
    draw_arm : bool
        Draw the upper arm and forearm (the hand marker is always drawn). ``False`` gives a
        markers-only reference image, used to measure what the arm hides.
    seed : int
        Seeds the distractor layout of the cluttered scene; nothing else is random.

    Attributes
    ----------
    camera : lvs.model.camera.CameraParameters
    background_rgb : tuple of int
        Colour of empty pixels for this renderer (:data:`BACKGROUND_RGB` for TinyRenderer).
    FRAME_DT, PHYSICS_DT : float
        Control period 1/30 s, physics step 1/240 s (8 steps per frame).
    time : float
        Simulated time since the last reset [s].
    """

    FRAME_DT = 1.0 / 30.0
    PHYSICS_DT = 1.0 / 240.0
    STEPS_PER_FRAME = 8

    def __init__(self, geometry: Geometry = Geometry(), *, renderer: str | None = None,  # noqa: B008 (frozen)
                 scene: str = "lean", lighting: str = "flat", draw_arm: bool = True,
                 seed: int = 0) -> None:
        if scene not in ("lean", "cluttered"):
            raise PlantError(f"scene {scene!r}: choose 'lean' or 'cluttered'")
        if lighting not in ("flat", "lit"):
            raise PlantError(f"lighting {lighting!r}: choose 'flat' or 'lit'")
        if renderer is None:
            renderer = DEFAULT_RENDERER if (scene, lighting) == ("lean", "flat") else "tiny"
        if renderer not in RENDERER_OFFSET_PX:
            raise PlantError(f"renderer {renderer!r}: choose 'compiled', 'tiny' or 'egl'")
        if renderer == "compiled" and (scene, lighting) != ("lean", "flat"):
            raise PlantError(f"renderer 'compiled' draws the lean scene in flat light, not scene {scene!r} "
                             f"with lighting {lighting!r}; use renderer='tiny'")
        self.geometry = geometry
        self.camera = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
        self._focal_px = np.array([self.camera.px, self.camera.py])  # (px, py) and (u0, v0) of project
        self._centre_px = np.array([self.camera.u0, self.camera.v0])
        self.renderer = renderer
        self.background_rgb = BACKGROUND_RGB_BY_RENDERER[renderer]
        self.scene = scene
        self.lighting = lighting
        self.seed = int(seed)
        with _quiet_fds((1, 2)):  # connecting prints "argv[0]=" on stdout
            self._p = _Client(pybullet.DIRECT)
        self._p.setGravity(0, 0, -9.81)
        self._p.setTimeStep(self.PHYSICS_DT)
        self._p.setPhysicsEngineParameter(fixedTimeStep=self.PHYSICS_DT, numSubSteps=0,
                                          deterministicOverlappingPairs=1,
                                          # solve the motor constraints fully: the default residual
                                          # threshold left the elbow 5e-4 rad/s off its command
                                          numSolverIterations=200, solverResidualThreshold=1e-12)
        if renderer == "egl":
            origin = importlib.util.find_spec("eglRenderer").origin
            with _quiet_fds((1, 2)):
                self._egl_plugin = self._p.loadPlugin(origin, "_eglRendererPlugin")
            self._render_flag = pybullet.ER_BULLET_HARDWARE_OPENGL
        else:
            self._render_flag = pybullet.ER_TINY_RENDERER
        with _quiet_fds((1, 2)):  # quiet, in case the OBJ loader speaks
            self._arm = self._build_arm(draw_arm)
            self._head = self._build_head()
            self._target_visual = self._p.createVisualShape(
                pybullet.GEOM_MESH, fileName=str(ASSETS / "torus.obj"), rgbaColor=_rgba(TARGET_RGB))
            if scene == "cluttered":
                self._build_clutter()
        self._target_body: int | None = None
        self._extra_bodies: set[int] = set()
        # TinyRenderer processes every triangle of every drawn object on each call (~0.14 us a
        # triangle, the torus alone ~0.4 ms): objects that cannot reach a window are hidden for
        # that call (alpha 0, which TinyRenderer skips), by a conservative sphere-frustum test.
        self.cull = renderer != "egl" and scene == "lean"
        self._spheres = self._bounding_spheres(draw_arm)
        self._hidden: set[tuple[int, int]] = set()
        self._u = np.zeros(3)
        self._w = np.zeros(3)
        self._camera_mode = "velocity"
        self._alpha_cmd = np.zeros(3)
        self._sent_arm: list[float] | None = None  # motor commands PyBullet holds (step_frame)
        self._sent_head: tuple | None = None
        self._cache: dict = {}  # ground truth read from the current simulation state (_cached)
        if renderer == "compiled":
            from lvs.plant.raster import CompiledWindows
            self._window = CompiledWindows(self)
        else:
            self._window = self._tiny_window
        self.time = 0.0
        self.reset(np.array([0.0, math.radians(40), math.radians(80)]))

    # ----- construction ----------------------------------------------------------------------
    def _link_inertia(self, body: int, link: int, mass: float, length: float, radius: float) -> None:
        """Give a link the inertia of a solid rod along its x axis (no collision shape to derive it)."""
        ixx = 0.5 * mass * radius ** 2
        iyy = mass * (3 * radius ** 2 + length ** 2) / 12
        self._p.changeDynamics(body, link, localInertiaDiagonal=[ixx, iyy, iyy],
                               linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)

    def _build_arm(self, draw_arm: bool) -> int:
        g = self.geometry
        p = self._p
        forearm_len = g.Lf - FOREARM_GAP
        if draw_arm:
            # a cut mesh, not GEOM_CYLINDER: TinyRenderer's cost follows triangle bounding boxes
            upper = p.createVisualShape(
                pybullet.GEOM_MESH, fileName=str(ASSETS / "rod.obj"), meshScale=[g.Lu, 1, 1],
                rgbaColor=_rgba(ARM_RGB))
            fore = p.createVisualShape(
                pybullet.GEOM_MESH, fileName=str(ASSETS / "taper.obj"), meshScale=[forearm_len, 1, 1],
                rgbaColor=_rgba(ARM_RGB))
        else:
            upper = fore = -1
        hand = p.createVisualShape(pybullet.GEOM_MESH, fileName=str(ASSETS / "icosphere3.obj"),
                                   meshScale=[HAND_RADIUS] * 3, rgbaColor=_rgba(HAND_RGB))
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
            basePosition=[0, 0, 0], baseOrientation=_SIGMA_TO_WORLD_QUAT,
            linkMasses=masses, linkCollisionShapeIndices=[-1] * n, linkVisualShapeIndices=visuals,
            linkPositions=positions, linkOrientations=[[0, 0, 0, 1]] * n,
            linkInertialFramePositions=inertial, linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=parents, linkJointTypes=types, linkJointAxis=axes,
            useMaximalCoordinates=False)
        for link, (m, length) in enumerate(zip(masses, [0.05, g.Lu, g.Lf, 0.016], strict=True)):
            self._link_inertia(body, link, m, length, 0.02)
        return body

    def _bounding_spheres(self, draw_arm: bool) -> list[tuple[int, int, np.ndarray, float, list[float]]]:
        """(body, link, centre in the link frame (3,) [m], radius [m], rgba) of each drawn link."""
        g = self.geometry
        fore = g.Lf - FOREARM_GAP
        arm = [(3, np.zeros(3), HAND_RADIUS, HAND_RGB)]
        if draw_arm:
            arm += [(1, np.array([g.Lu / 2, 0, 0]), math.hypot(g.Lu / 2, UPPER_ARM_RADIUS), ARM_RGB),
                    (2, np.array([fore / 2, 0, 0]), math.hypot(fore / 2, 0.014), ARM_RGB)]
        out = [(self._arm, link, c, r, _rgba(rgb)) for link, c, r, rgb in arm]
        for link, (c, half) in enumerate(self._head_boxes):
            out.append((self._head, link, np.array(c), float(np.linalg.norm(half)), _rgba(HEAD_RGB)))
        return out

    def _cull(self, side: str, x0: float, x1: float, y0: float, y1: float) -> None:
        """Hide (alpha 0) every link and the target whose bounding sphere misses the frustum
        ``x0 <= X/Z <= x1``, ``y0 <= Y/Z <= y1``, ``NEAR <= Z <= FAR`` of the ``side`` camera;
        show the others. Exact: a hidden object could not have drawn a pixel. With
        ``self.cull`` False, everything is shown."""
        if not self.cull:
            for key in list(self._hidden):
                rgba = next(c for b, lk, _, _, c in self._spheres if (b, lk) == key) if key[1] >= 0 \
                    else _rgba(TARGET_RGB)
                self._p.changeVisualShape(key[0], key[1], rgbaColor=rgba)
            self._hidden.clear()
            return
        M = self._link_pose(self._head, self._camera_link(side))
        centres, r, keys, colours = self._cached("spheres", self._sphere_centres)
        X, Y, Z = to_camera(M, centres).T
        inside = ((Z > NEAR - r) & (Z < FAR + r)
                  & ((X - x0 * Z) / math.hypot(1, x0) > -r) & ((x1 * Z - X) / math.hypot(1, x1) > -r)
                  & ((Y - y0 * Z) / math.hypot(1, y0) > -r) & ((y1 * Z - Y) / math.hypot(1, y1) > -r))
        for key, rgba, show in zip(keys, colours, inside, strict=True):
            if show == (key in self._hidden):  # state changes only
                self._p.changeVisualShape(key[0], key[1], rgbaColor=rgba if show else rgba[:3] + [0.0])
                (self._hidden.discard if show else self._hidden.add)(key)

    def _sphere_centres(self) -> tuple[np.ndarray, np.ndarray, list, list]:
        """The bounding spheres of :meth:`_cull` in the current state, the target's last:
        centres (n, 3) Sigma_0 [m], radii (n,) [m] with a margin, (body, link) keys, colours."""
        centres, radii, keys, colours = [], [], [], []
        for b, lk, c, r, rgba in self._spheres:
            M = self._link_pose(b, lk)
            centres.append(M[:3, :3] @ c + M[:3, 3])
            radii.append(r)
            keys.append((b, lk))
            colours.append(rgba)
        if self._target_body is not None:
            centres.append(self.target_position())
            radii.append(RING_RADIUS + RING_TUBE_RADIUS)
            keys.append((self._target_body, -1))
            colours.append(_rgba(TARGET_RGB))
        r = np.array(radii) * 1.05 + 0.002  # margin for the meshes' facets and round-off
        return np.array(centres), r, keys, colours

    def _build_head(self) -> int:
        g = self.geometry
        p = self._p
        E = g.E
        box = pybullet.GEOM_BOX
        # (visual frame position, half extents) of the neck, the bar and each camera's box
        self._head_boxes = [([0, -0.05, -0.03], [0.02, 0.03, 0.02]),
                            ([0, 0, -0.035], [E + 0.012, 0.006, 0.006]),
                            ([0, 0, -0.016], [0.012, 0.012, 0.01]), ([0, 0, -0.016], [0.012, 0.012, 0.01])]
        neck, bar, cam = (p.createVisualShape(box, halfExtents=half, rgbaColor=_rgba(HEAD_RGB),
                                              visualFramePosition=pos)
                          for pos, half in self._head_boxes[:3])
        revolute = pybullet.JOINT_REVOLUTE
        masses = [0.5, 0.2, 0.05, 0.05]
        body = p.createMultiBody(
            baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
            basePosition=sigma_to_world(g.head).tolist(), baseOrientation=_SIGMA_TO_WORLD_QUAT,
            linkMasses=masses, linkCollisionShapeIndices=[-1] * 4,
            linkVisualShapeIndices=[neck, bar, cam, cam],
            linkPositions=[[0, 0, 0], [0, 0, 0], [-E, 0, 0], [E, 0, 0]],
            linkOrientations=[[0, 0, 0, 1]] * 4,
            linkInertialFramePositions=[[0, 0, 0]] * 4, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
            linkParentIndices=[0, 1, 2, 2], linkJointTypes=[revolute] * 4,
            # neck about the vertical; tilt Rx(-alpha_D); pans Ry(alpha) about each camera's y axis
            linkJointAxis=[[0, 1, 0], [-1, 0, 0], [0, 1, 0], [0, 1, 0]])
        for link, m in enumerate(masses):
            self._link_inertia(body, link, m, 0.03, 0.02)
        return body

    def _build_clutter(self) -> None:
        """Floor, table and distractors, all in Sigma_0 (y down); colours avoid the markers'."""
        rng = np.random.default_rng(self.seed)
        p = self._p

        def box(centre, half, rgb):
            vis = p.createVisualShape(pybullet.GEOM_BOX, halfExtents=list(half), rgbaColor=_rgba(rgb))
            p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis,
                              basePosition=sigma_to_world(centre).tolist(),
                              baseOrientation=_SIGMA_TO_WORLD_QUAT)

        box([0.0, 0.60, 0.5], [1.5, 0.01, 1.5], (150, 140, 120))            # floor, 600 mm down
        box([-0.1, 0.15, 0.55], [0.5, 0.01, 0.35], (170, 120, 80))          # table top, 150 mm down
        palette = [(255, 140, 0), (200, 0, 200), (0, 160, 200), (230, 230, 0), (40, 40, 220),
                   (90, 60, 30), (220, 220, 220), (180, 40, 60)]
        for i in range(8):
            half = rng.uniform(0.015, 0.05, size=3)
            x, z = rng.uniform(-0.55, 0.35), rng.uniform(0.55, 0.85)
            box([x, 0.14 - half[1], z], half, palette[i % len(palette)])

    # ----- state -----------------------------------------------------------------------------
    def reset(self, joints, camera_angles=(0.0, 0.0, 0.0), target=None, neck: float = 0.0) -> None:
        """Put the arm at ``joints`` (3,) [rad], the cameras at ``camera_angles``
        (alpha_L, alpha_R, alpha_D) [rad], the neck at ``neck`` [rad], all at rest, commands
        zero; ``target`` (3,) Sigma_0 [m] places the ring, ``None`` draws no target."""
        j = _vec3(joints, "joints")
        lo, hi = np.array(self.geometry.joint_lower), np.array(self.geometry.joint_upper)
        if np.any(j < lo - 1e-9) or np.any(j > hi + 1e-9):
            raise PlantError(f"joints {np.degrees(j).round(2).tolist()} deg outside the limits "
                             f"{np.degrees(lo).round(1).tolist()} .. {np.degrees(hi).round(1).tolist()} deg")
        a = _vec3(camera_angles, "camera_angles")
        for i, q in zip(_ARM_JOINTS, j, strict=True):
            self._p.resetJointState(self._arm, i, float(q), 0.0)
        self._p.resetJointState(self._head, _NECK, float(neck), 0.0)
        self._neck_hold, self._w_neck = float(neck), 0.0
        for i, q in zip((_LEFT, _RIGHT, _TILT), a, strict=True):
            self._p.resetJointState(self._head, i, float(q), 0.0)
        self._u = np.zeros(3)
        self._w = np.zeros(3)
        self._camera_mode = "velocity"
        self._alpha_cmd = a.copy()
        self._sent_arm = self._sent_head = self._sent_neck = None
        self.time = 0.0
        if target is None:
            if self._target_body is not None:
                self._p.removeBody(self._target_body)
                self._hidden.discard((self._target_body, -1))
                self._target_body = None
        else:
            self.set_target(target)
        self._changed()

    def set_target(self, P) -> None:
        """Move the target ring centre to ``P`` (3,) Sigma_0 [m], its axis pointing at the head centre."""
        P = _vec3(P, "target")
        n = self.geometry.head - P
        n /= np.linalg.norm(n)
        ref = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x = np.cross(ref, n)
        x /= np.linalg.norm(x)
        R = SIGMA_TO_WORLD @ np.column_stack([x, np.cross(n, x), n])
        pos, quat = sigma_to_world(P).tolist(), _quat_from_matrix(R)
        if self._target_body is None:
            self._target_body = self._p.createMultiBody(
                baseMass=0, baseVisualShapeIndex=self._target_visual, basePosition=pos,
                baseOrientation=quat)
        else:
            self._p.resetBasePositionAndOrientation(self._target_body, pos, quat)
        self._changed()

    def set_joint_velocities(self, u) -> None:
        """Command arm joint velocities ``u`` (3,) [rad/s], held until changed."""
        self._u = _vec3(u, "joint velocities")

    def set_camera_velocities(self, w) -> None:
        """Command camera velocities (d alpha_L, d alpha_R, d alpha_D)/dt (3,) [rad/s], held until changed."""
        self._w = _vec3(w, "camera velocities")
        self._camera_mode = "velocity"

    def set_neck_velocity(self, w: float) -> None:
        """Command the neck's velocity zeta' [rad/s], held until changed; at 0 the neck holds
        its angle (position control)."""
        w = float(w)
        if not math.isfinite(w):
            raise PlantError(f"neck velocity {w}: must be finite")
        self._w_neck = w

    def neck_angle(self) -> float:
        """Neck angle zeta [rad]."""
        return float(self._cached("neck", self._p.getJointState, self._head, _NECK)[0])

    def set_camera_angles(self, alpha, instant: bool = False) -> None:
        """Servo the cameras to (alpha_L, alpha_R, alpha_D) [rad] (position mode; reached within a
        frame for steps of a few degrees).

        ``instant=True`` instead jumps the camera joints there at once, keeping their velocities
        and the current command mode: a sudden jerk of the head (fault injection) that the next
        rendered frame shows.
        """
        a = _vec3(alpha, "camera angles")
        if instant:
            for i, q in zip((_LEFT, _RIGHT, _TILT), a, strict=True):
                self._p.resetJointState(self._head, i, float(q), self._p.getJointState(self._head, i)[1])
            self._changed()
            return
        self._alpha_cmd = a
        self._camera_mode = "position"

    # ----- extra scene objects (faults: occluders, distractors) ------------------------------
    def add_sphere(self, P, radius: float, rgb) -> int:
        """Add a flat-coloured sphere (no mass, no collision) centred at ``P`` (3,) Sigma_0 [m]
        of ``radius`` [m] and colour ``rgb`` (0..255); return its body id for
        :meth:`move_body` and :meth:`remove_body`. An achromatic colour hides markers without
        being seen as one; :data:`HAND_RGB` makes a distractor."""
        P = _vec3(P, "sphere centre")
        if not (math.isfinite(radius) and 0 < radius <= 1.0):
            raise PlantError(f"add_sphere: radius {radius} m must be in (0, 1]")
        with _quiet_fds((1, 2)):  # the same icosphere as the hand marker
            vis = self._p.createVisualShape(pybullet.GEOM_MESH, fileName=str(ASSETS / "icosphere3.obj"),
                                            meshScale=[float(radius)] * 3, rgbaColor=_rgba(rgb))
        body = self._p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis,
                                       basePosition=sigma_to_world(P).tolist())
        self._extra_bodies.add(body)
        self._changed()
        return body

    def move_body(self, body: int, P) -> None:
        """Move an object made by :meth:`add_sphere` to ``P`` (3,) Sigma_0 [m] (kinematically)."""
        if body not in self._extra_bodies:
            raise PlantError(f"move_body: {body} is not an object added by add_sphere")
        self._p.resetBasePositionAndOrientation(body, sigma_to_world(_vec3(P, "position")).tolist(),
                                                [0, 0, 0, 1])
        self._changed()

    def remove_body(self, body: int) -> None:
        """Remove an object made by :meth:`add_sphere`."""
        if body not in self._extra_bodies:
            raise PlantError(f"remove_body: {body} is not an object added by add_sphere")
        self._p.removeBody(body)
        self._extra_bodies.discard(body)
        self._changed()

    def step_frame(self) -> None:
        """Advance one frame, 1/30 s = 8 physics steps, holding the commands.

        A joint at a limit gets zero velocity against it, checked every physics step. Motor
        commands reach PyBullet only when they change (it holds them between steps): the
        same physics as sending them every step, at a quarter of the cost.
        """
        p = self._p
        g = self.geometry
        lo, hi = g.joint_lower, g.joint_upper
        if self._camera_mode == "velocity":  # pans and neck stop at their limits
            w = self._w.copy()
            w[:2] = rate_within_limits(w[:2], self.camera_angles()[:2], g.pan_limit, self.FRAME_DT)
            head = ("velocity", tuple(w.tolist()))
        else:
            a = self._alpha_cmd.copy()
            a[:2] = np.clip(a[:2], -g.pan_limit, g.pan_limit)
            head = ("position", tuple(a.tolist()))
        w_neck = (float(rate_within_limits(self._w_neck, self.neck_angle(), g.neck_limit, self.FRAME_DT))
                  if self._w_neck != 0.0 else 0.0)
        if w_neck == 0.0 and self._sent_neck is not None and self._sent_neck[0] == "velocity":
            self._neck_hold = self.neck_angle()  # stopped (commanded, or at its limit): hold here
        neck = ("velocity", w_neck) if w_neck != 0.0 else ("position", self._neck_hold)
        if neck != self._sent_neck:
            if neck[0] == "velocity":
                p.setJointMotorControl2(self._head, _NECK, pybullet.VELOCITY_CONTROL, targetVelocity=w_neck,
                                        force=CAMERA_FORCE_LIMIT)
            else:
                p.setJointMotorControl2(self._head, _NECK, pybullet.POSITION_CONTROL,
                                        targetPosition=self._neck_hold, force=CAMERA_FORCE_LIMIT)
            self._sent_neck = neck
        if head != self._sent_head:
            cam_joints = [_LEFT, _RIGHT, _TILT]
            if head[0] == "velocity":
                p.setJointMotorControlArray(self._head, cam_joints, pybullet.VELOCITY_CONTROL,
                                            targetVelocities=list(head[1]),
                                            forces=[CAMERA_FORCE_LIMIT] * 3)
            else:
                p.setJointMotorControlArray(self._head, cam_joints, pybullet.POSITION_CONTROL,
                                            targetPositions=list(head[1]),
                                            forces=[CAMERA_FORCE_LIMIT] * 3, positionGains=[0.5] * 3)
            self._sent_head = head
        joint_states, step, arm = p.getJointStates, p.stepSimulation, self._arm
        u_cmd = self._u.tolist()
        # the joints commanded to move, and the limit each one moves towards: only those can
        # be stopped by a limit (a joint commanded to stand still needs no reading)
        moving = [(i, hi[i] if ui > 0 else lo[i], ui > 0) for i, ui in enumerate(u_cmd) if ui != 0]
        for _ in range(self.STEPS_PER_FRAME):
            u = u_cmd
            if moving:
                states = joint_states(arm, _ARM_JOINTS)
                for i, limit, up in moving:
                    q = states[i][0]
                    if (q >= limit) if up else (q <= limit):
                        if u is u_cmd:
                            u = list(u_cmd)
                        u[i] = 0.0
            if u != self._sent_arm:
                p.setJointMotorControlArray(self._arm, _ARM_JOINTS, pybullet.VELOCITY_CONTROL,
                                            targetVelocities=u, forces=[ARM_FORCE_LIMIT] * 3)
                self._sent_arm = u
            step()
        self.time += self.FRAME_DT
        self._changed()

    # ----- ground truth ----------------------------------------------------------------------
    # Read from PyBullet once per simulation state: a loop period asks for the same poses about
    # ten times (log, projections, culling and view of both eyes). Whatever changes the state
    # (step_frame, reset, set_target, an instant set_camera_angles, the add/move/remove_body of
    # extra objects) calls _changed(), which forgets what was read.
    def _changed(self) -> None:
        """The simulation state changed: forget the ground truth read from the old one."""
        self._cache.clear()

    def _cached(self, key, read, *args):
        """``read(*args)`` on the current simulation state, called once per state (not a copy)."""
        value = self._cache.get(key)
        if value is None:
            value = self._cache[key] = read(*args)
        return value

    def _arm_states(self) -> list:
        return self._cached("arm", self._p.getJointStates, self._arm, _ARM_JOINTS)

    def _joint_angles(self) -> np.ndarray:
        return np.array([s[0] for s in self._arm_states()])

    def joint_angles(self) -> np.ndarray:
        """Arm joints (j0, j1, j2) [rad], shape (3,)."""
        return self._cached("joints", self._joint_angles).copy()

    def joint_velocities(self) -> np.ndarray:
        """Measured arm joint velocities [rad/s], shape (3,)."""
        return np.array([s[1] for s in self._arm_states()])

    def joint_torques(self) -> np.ndarray:
        """Motor torques applied in the last physics step [N m], shape (3,) (limit ARM_FORCE_LIMIT)."""
        return np.array([s[3] for s in self._arm_states()])

    def at_joint_limit(self) -> np.ndarray:
        """Which arm joints are at (or past) a limit, shape (3,) bool."""
        q = self.joint_angles()
        return (q <= np.array(self.geometry.joint_lower)) | (q >= np.array(self.geometry.joint_upper))

    def _camera_angles(self) -> np.ndarray:
        return np.array([s[0] for s in self._p.getJointStates(self._head, _CAMERA_JOINTS)])

    def camera_angles(self) -> np.ndarray:
        """(alpha_L, alpha_R, alpha_D) [rad], shape (3,)."""
        return self._cached("head", self._camera_angles).copy()

    def _link_pose(self, body: int, link: int) -> np.ndarray:
        """``o_M_link`` (4, 4) in Sigma_0 (not a copy); all links of ``body`` are read at once."""
        return self._cached(body, self._link_poses, body)[link]

    def _link_poses(self, body: int) -> np.ndarray:
        p = self._p
        matrix = p.getMatrixFromQuaternion  # one client lookup, not one per link
        states = p.getLinkStates(body, _LINKS, computeForwardKinematics=1)
        poses = np.zeros((len(states), 4, 4))
        poses[:, 3, 3] = 1.0
        poses[:, :3, :3] = SIGMA_TO_WORLD.T @ np.array([matrix(s[5]) for s in states]).reshape(-1, 3, 3)
        poses[:, :3, 3] = world_to_sigma([s[4] for s in states])
        return poses

    def hand_position(self) -> np.ndarray:
        """Centre of the hand marker = hand point of eq (1), Sigma_0 [m], shape (3,)."""
        return self._link_pose(self._arm, _HAND_LINK)[:3, 3].copy()

    def _target_position(self) -> np.ndarray:
        return world_to_sigma(self._p.getBasePositionAndOrientation(self._target_body)[0])

    def target_position(self) -> np.ndarray | None:
        """Centre of the target ring, Sigma_0 [m], shape (3,); None when no target is drawn."""
        if self._target_body is None:
            return None
        return self._cached("target", self._target_position).copy()

    def camera_pose(self, side: str) -> np.ndarray:
        """``o_M_c`` (4, 4): pose of the left/right camera frame in Sigma_0, from the link state."""
        return self._link_pose(self._head, self._camera_link(side)).copy()

    def project(self, side: str, P) -> np.ndarray:
        """Pixel (u, v) where Sigma_0 points ``P`` (..., 3) appear in the ``side`` image, (..., 2)."""
        M = self._link_pose(self._head, self._camera_link(side))
        Pc = to_camera(M, P)
        return self._focal_px * Pc[..., :2] / Pc[..., 2:] + self._centre_px  # u = px X/Z + u0, ...

    # ----- rendering -------------------------------------------------------------------------
    @staticmethod
    def _camera_link(side: str) -> int:
        if side not in _CAMERA_LINK:
            raise PlantError(f"camera side {side!r}: choose 'left' or 'right'")
        return _CAMERA_LINK[side]

    def _view_matrix(self, side: str) -> list[float]:
        """OpenGL view matrix (column-major 16 floats) of a camera: eye axes (x, -y, -z) of the camera."""
        M = self._link_pose(self._head, self._camera_link(side))
        R = SIGMA_TO_WORLD @ M[:3, :3] @ np.diag([1.0, -1.0, -1.0])
        t = sigma_to_world(M[:3, 3])
        V = np.eye(4)
        V[:3, :3] = R.T
        V[:3, 3] = -R.T @ t
        return V.T.reshape(-1).tolist()

    def _draw(self, side: str, u_first: float, v_first: float, w: int, h: int, k: int) -> np.ndarray:
        """Render pixels u_first.., v_first.. (w x h of the full image) at k x k samples each:
        the renderer's uint8 RGBA buffer, (k h, k w, 4)."""
        t0, c0 = time.perf_counter(), time.process_time()
        c = self.camera
        ox, oy = RENDERER_OFFSET_PX[self.renderer]
        # frustum edges in normalised image coordinates (x right, y down), shifted against the
        # renderer's own offset (ox, oy) measured in rendered pixels (1/k of a camera pixel)
        (x0, y0), (x1, y1) = c.pixel_to_meter([[u_first - 0.5 + ox / k, v_first - 0.5 + oy / k],
                                               [u_first + w - 0.5 + ox / k, v_first + h - 0.5 + oy / k]])
        proj = pybullet.computeProjectionMatrix(x0 * NEAR, x1 * NEAR, -y1 * NEAR, -y0 * NEAR, NEAR, FAR)
        self._cull(side, x0, x1, y0, y1)
        if self.lighting == "flat":
            light = dict(lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0, shadow=0)
        else:
            light = dict(lightAmbientCoeff=0.45, lightDiffuseCoeff=0.55, lightSpecularCoeff=0.1,
                         shadow=0, lightDirection=sigma_to_world([-0.4, -1.0, -0.5]).tolist())
        args = (k * w, k * h, self._view_matrix(side), proj)
        kwargs = dict(renderer=self._render_flag, flags=pybullet.ER_NO_SEGMENTATION_MASK, **light)
        if self.renderer == "egl":
            with _quiet_fds((1, 2)):  # the EGL plugin prints "ven = Mesa/X.org" on stdout
                img = self._p.getCameraImage(*args, **kwargs)[2]
        else:
            img = self._p.getCameraImage(*args, **kwargs)[2]
        out = np.asarray(img, dtype=np.uint8).reshape(k * h, k * w, 4)
        RENDER_CLOCK["calls"] += 1
        RENDER_CLOCK["wall_s"] += time.perf_counter() - t0
        RENDER_CLOCK["cpu_s"] += time.process_time() - c0
        return out

    def render(self, side: str) -> np.ndarray:
        """Full frame of the ``side`` camera, uint8 (height, width, 3) RGB.

        A view of the renderer's fresh RGBA buffer (its colour channels; not C-contiguous):
        copying it would cost ~0.3 ms a frame at 320x240, 4 % of the render, for nothing.
        """
        self._camera_link(side)
        c = self.camera
        return self._draw(side, 0, 0, c.width, c.height, 1)[..., :3]

    def render_window(self, side: str, u0: int, v0: int, w: int, h: int, k: int = 8) -> np.ndarray:
        """Pixels ``u0..u0+w-1``, ``v0..v0+h-1`` of the ``side`` image, each the mean of k x k samples.

        Rendered through the off-axis sub-frustum of the same camera covering exactly those pixels,
        at ``k w x k h`` samples, box-filtered. ``k = 1`` equals the crop of :meth:`render`. The
        window may reach past the image border (it then shows what a larger sensor would see).

        Returns
        -------
        ndarray, float32, shape (h, w, 3), values 0..255.
        """
        self._camera_link(side)
        for n in (u0, v0, w, h, k):
            if not isinstance(n, (int, np.integer)):
                raise PlantError("render_window: u0, v0, w, h, k must be integers (pixel indices)")
        if w < 1 or h < 1 or k < 1 or k * w > 4096 or k * h > 4096:
            raise PlantError(f"render_window: window {w}x{h} at k={k} is empty or larger than 4096 "
                             "samples per side; use a smaller window or k")
        return self._window(side, int(u0), int(v0), int(w), int(h), int(k))

    def _tiny_window(self, side: str, u0: int, v0: int, w: int, h: int, k: int) -> np.ndarray:
        """:meth:`render_window` by the PyBullet renderer: k w x k h samples, box-filtered."""
        rgba = self._draw(side, u0, v0, w, h, k)
        if k == 1:
            return rgba[..., :3].astype(np.float32)
        # exact integer sums of the k x k samples of each pixel, on the contiguous RGBA buffer: the
        # k sample rows in one reduction, then the k sample columns added one by one (a numpy
        # reduction over that short, strided axis is several times slower)
        acc = np.uint16 if k <= 16 else np.uint32
        rows = rgba.reshape(h, k, k * w * 4).sum(axis=1, dtype=acc).reshape(h, w, k, 4)
        s = rows[:, :, 0, :3].copy()
        for i in range(1, k):
            s += rows[:, :, i, :3]
        return s.astype(np.float32) / np.float32(k * k)

    # ----- the plant interface (lvs.plant.interface.HandEyePlant, GroundTruth) --------------------
    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` of each camera's image [px]."""
        return (self.camera.width, self.camera.height)

    def capture(self, side: str, window: tuple[int, int, int, int] | None = None,
                k: int = 1) -> Frame:
        """:meth:`render` (``window`` None) or :meth:`render_window` ``(u0, v0, w, h)`` at
        ``k``, stamped with the simulated time."""
        if window is None:
            return Frame(self.time, self.render(side))
        u0, v0, w, h = window
        return Frame(self.time, self.render_window(side, u0, v0, w, h, k), (int(u0), int(v0)))

    def true_joint_angles(self) -> np.ndarray:
        """The simulated joints are measured exactly: :meth:`joint_angles`."""
        return self.joint_angles()

    def true_camera_angles(self) -> np.ndarray:
        """The simulated camera joints are measured exactly: :meth:`camera_angles`."""
        return self.camera_angles()

    # ----- lifetime --------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect from the physics server (idempotent)."""
        if getattr(self, "_p", None) is not None:
            try:
                with _quiet_fds((1, 2)):  # the EGL plugin says goodbye on stdout
                    self._p.disconnect()
            finally:
                self._p = None

    def __enter__(self) -> HandEyeSim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _rgba(rgb) -> list[float]:
    return [c / 255.0 for c in rgb] + [1.0]
