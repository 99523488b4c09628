"""The PyBullet hand-eye system: a 3-DOF arm and a head with two pan-tilt cameras (paper Fig. 1).

Everything runs in PyBullet's DIRECT mode (no GUI). :class:`HandEyeSim` is the plant: it
implements :class:`lvs.plant.interface.HandEyePlant` (encoders, velocity commands, images) and
:class:`lvs.plant.interface.GroundTruth`; its bodies are built by :mod:`lvs.plant.scene`, its
images drawn by :mod:`lvs.plant.render` (full frames; windows too with ``renderer="tiny"`` or
``"egl"``) and :mod:`lvs.plant.raster` (windows with ``renderer="compiled"``).

Frames
------
Sigma_0 (the paper's): origin at the shoulder, x lateral, y *down*, z forward. PyBullet's world is
z-up. The one transform between them is :data:`lvs.model.frames.SIGMA_TO_WORLD`::

    world = (x0, z0, -y0)      i.e.  world X = Sigma x,  world Y = Sigma z,  world Z = -Sigma y

(a rotation of -90 deg about x); :func:`lvs.model.frames.sigma_to_world` and
:func:`~lvs.model.frames.world_to_sigma` apply it, and every argument and result here is in Sigma_0.

Arm
---
Joints ``j = (j0, j1, j2)`` as in eq (1) (:func:`lvs.model.kinematics.forward`): j0 turns the arm
plane about the lateral x axis (positive j0 moves the hand down, +y), j1 is the shoulder (from
+x towards +z in the arm plane), j2 the elbow; shoulder at the Sigma_0 origin, upper arm ``Lu``,
forearm ``Lf``. Joints are velocity controlled: a command set by
:meth:`HandEyeSim.set_joint_velocities` is held until changed, and PyBullet's velocity motor
tracks it with a force limit of :data:`ARM_FORCE_LIMIT` (50 N m; the gravity load of the 1.5 kg
upper arm and 1 kg forearm is at most 6.5 N m, so the motors never saturate). Joint limits
``Geometry.joint_lower/upper`` are enforced by the plant: a command pushing a joint past its
limit is replaced by zero for that joint (the joint stops within one physics step, 1/240 s, of it).

Head
----
A fixed base at the head centre ``(W, K, G)``, a neck joint zeta (vertical axis through the head
centre, positive turning the optical axes to +x; held still unless commanded by
:meth:`HandEyeSim.set_neck_velocity`, within ``Geometry.neck_limit``), a common tilt ``alpha_D``
about the baseline (x) axis, and two pans ``alpha_L``, ``alpha_R`` about each camera's own y axis,
within ``Geometry.pan_limit``. The optical centres lie on the gimbal axes, at ``head -+ (E, 0, 0)``;
camera frame x right, y down, z along the optical axis; rotation ``0_R_c = Rx(-alpha_D) Ry(alpha)``:
positive pan turns the optical axis to +x, positive tilt to +y (down). This is exactly
:func:`lvs.model.camera.stereo_poses`.

Faults
------
Objects can be added at run time: :meth:`HandEyeSim.add_sphere` (an achromatic occluder, or a red
distractor like the hand marker), :meth:`~HandEyeSim.move_body`, :meth:`~HandEyeSim.remove_body`;
``set_camera_angles(alpha, instant=True)`` jerks the head.

Ground truth (:meth:`HandEyeSim.joint_angles`, :meth:`~HandEyeSim.camera_angles`,
:meth:`~HandEyeSim.hand_position`, :meth:`~HandEyeSim.target_position`,
:meth:`~HandEyeSim.camera_pose`, :meth:`~HandEyeSim.project`) is for evaluation only; a controller
sees images.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from lvs.model.camera import CameraParameters, project
from lvs.model.frames import SIGMA_TO_WORLD, sigma_to_world, world_to_sigma
from lvs.model.geometry import Geometry
from lvs.model.markers import DEFAULT_MARKERS
from lvs.plant import DEFAULT_RENDERER
from lvs.plant.bullet import Client, pybullet, quiet_fds
from lvs.plant.interface import Frame, rate_within_limits
from lvs.plant.render import BACKGROUND_RGB_BY_RENDERER, RENDERER_OFFSET_PX, BulletRenderer, load_egl
from lvs.plant.scene import (
    ARM_JOINTS,
    CAMERA_JOINTS,
    CAMERA_LINK,
    HAND_LINK,
    LEFT,
    LINKS,
    NECK,
    RIGHT,
    TILT,
    PlantError,
    bounding_spheres,
    build_arm,
    build_clutter,
    build_head,
    sphere_body,
    target_pose,
    target_visual,
)

__all__ = ["HandEyeSim", "ARM_FORCE_LIMIT", "CAMERA_FORCE_LIMIT"]

ARM_FORCE_LIMIT = 50.0       # [N m] velocity-motor force limit of each arm joint
CAMERA_FORCE_LIMIT = 5.0     # [N m] for the head joints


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
        "compiled": windows drawn by the compiled rasteriser of :mod:`lvs.plant.raster`
        (TinyRenderer's rules, pixel for pixel but along some silhouette edges), full frames by
        TinyRenderer; lean scene and flat lighting only. "tiny": TinyRenderer (CPU) for
        everything. "egl": the EGL plugin (software Mesa here; colours are then lit by its own
        shader and not exactly flat). None (default): :data:`lvs.plant.DEFAULT_RENDERER` for a
        lean flat scene, else "tiny".
    scene : {"lean", "cluttered"}
        Markers, arm and head only; or add a floor, a table and seeded distractors
        (:mod:`lvs.plant.scene`).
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
        Both cameras' intrinsics, from the geometry's focal length, sensor and resolution.
    background_rgb : tuple of int
        Colour of empty pixels for this renderer (white for TinyRenderer).
    bullet : lvs.plant.render.BulletRenderer
        Draws the full frames (and the windows, unless compiled).
    FRAME_DT, PHYSICS_DT : float
        Control period 1/30 s, physics step 1/240 s (8 steps per frame).
    time : float
        Simulated time since the last reset [s].
    """

    FRAME_DT = 1.0 / 30.0
    #: What its cameras see (lvs.plant.scene's red sphere and green ring).
    markers = DEFAULT_MARKERS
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
        self.renderer = renderer
        self.background_rgb = BACKGROUND_RGB_BY_RENDERER[renderer]
        self.scene = scene
        self.lighting = lighting
        self.seed = int(seed)
        with quiet_fds((1, 2)):  # connecting prints "argv[0]=" on stdout
            self._p = Client(pybullet.DIRECT)
        self._p.setGravity(0, 0, -9.81)
        self._p.setTimeStep(self.PHYSICS_DT)
        # the motor constraints solved to convergence, so that a joint moves at its command
        # (docs/decisions.md, Plant)
        self._p.setPhysicsEngineParameter(fixedTimeStep=self.PHYSICS_DT, numSubSteps=0,
                                          deterministicOverlappingPairs=1,
                                          numSolverIterations=200, solverResidualThreshold=1e-12)
        if renderer == "egl":
            load_egl(self._p)
        with quiet_fds((1, 2)):  # quiet, in case the OBJ loader speaks
            self._arm = build_arm(self._p, geometry, draw_arm)
            self._head = build_head(self._p, geometry)
            self._target_visual = target_visual(self._p)
            if scene == "cluttered":
                build_clutter(self._p, self.seed)
        self._target_body: int | None = None
        self._extra_bodies: set[int] = set()
        self.bullet = BulletRenderer(self, bounding_spheres(self._arm, self._head, geometry, draw_arm))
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
            self._window = self.bullet.window
        self.time = 0.0
        self.reset(np.array([0.0, math.radians(40), math.radians(80)]))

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
        for i, q in zip(ARM_JOINTS, j, strict=True):
            self._p.resetJointState(self._arm, i, float(q), 0.0)
        self._p.resetJointState(self._head, NECK, float(neck), 0.0)
        self._neck_hold, self._w_neck = float(neck), 0.0
        for i, q in zip((LEFT, RIGHT, TILT), a, strict=True):
            self._p.resetJointState(self._head, i, float(q), 0.0)
        self._u = np.zeros(3)
        self._w = np.zeros(3)
        self._camera_mode = "velocity"
        self._alpha_cmd = a.copy()
        self._sent_arm = self._sent_head = self._sent_neck = None
        self.time, self._steps = 0.0, 0
        if target is None:
            if self._target_body is not None:
                self._p.removeBody(self._target_body)
                self.bullet.hidden.discard((self._target_body, -1))
                self._target_body = None
        else:
            self.set_target(target)
        self._changed()

    def set_target(self, P) -> None:
        """Move the target ring centre to ``P`` (3,) Sigma_0 [m], its axis pointing at the head centre."""
        pos, quat = target_pose(self.geometry.head, _vec3(P, "target"))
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
        return float(self._cached("neck", self._p.getJointState, self._head, NECK)[0])

    def set_camera_angles(self, alpha, instant: bool = False) -> None:
        """Servo the cameras to (alpha_L, alpha_R, alpha_D) [rad] (position mode; reached within a
        frame for steps of a few degrees).

        ``instant=True`` instead jumps the camera joints there at once, keeping their velocities
        and the current command mode: a sudden jerk of the head (fault injection) that the next
        rendered frame shows.
        """
        a = _vec3(alpha, "camera angles")
        if instant:
            for i, q in zip((LEFT, RIGHT, TILT), a, strict=True):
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
        being seen as one; :data:`lvs.plant.scene.HAND_RGB` makes a distractor."""
        P = _vec3(P, "sphere centre")
        if not (math.isfinite(radius) and 0 < radius <= 1.0):
            raise PlantError(f"add_sphere: radius {radius} m must be in (0, 1]")
        with quiet_fds((1, 2)):  # quiet, in case the OBJ loader speaks
            body = sphere_body(self._p, P, radius, rgb)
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
        same physics as sending them every step, for fewer calls (docs/decisions.md, Plant).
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
                p.setJointMotorControl2(self._head, NECK, pybullet.VELOCITY_CONTROL, targetVelocity=w_neck,
                                        force=CAMERA_FORCE_LIMIT)
            else:
                p.setJointMotorControl2(self._head, NECK, pybullet.POSITION_CONTROL,
                                        targetPosition=self._neck_hold, force=CAMERA_FORCE_LIMIT)
            self._sent_neck = neck
        if head != self._sent_head:
            cam_joints = [LEFT, RIGHT, TILT]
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
                states = joint_states(arm, ARM_JOINTS)
                for i, limit, up in moving:
                    q = states[i][0]
                    if (q >= limit) if up else (q <= limit):
                        if u is u_cmd:
                            u = list(u_cmd)
                        u[i] = 0.0
            if u != self._sent_arm:
                p.setJointMotorControlArray(self._arm, ARM_JOINTS, pybullet.VELOCITY_CONTROL,
                                            targetVelocities=u, forces=[ARM_FORCE_LIMIT] * 3)
                self._sent_arm = u
            step()
        self._steps += 1
        self.time = self._steps * self.FRAME_DT  # the clock of period k is k FRAME_DT exactly
        self._changed()

    @contextlib.contextmanager
    def posed_at(self, dt: float):
        """The arm, cameras and neck moved kinematically by ``dt`` [s] at their present joint
        velocities (``q + q' dt``), for a sub-frame render of the exposure
        (:mod:`lvs.plant.imaging`); on exit, every joint's angle and velocity is put back
        exactly, so the physics goes on as if nothing happened."""
        if dt == 0.0:
            yield
            return
        p = self._p
        joints = [(self._arm, ARM_JOINTS), (self._head, [*CAMERA_JOINTS, NECK])]
        saved = [(body, i, *s[:2]) for body, ids in joints
                 for i, s in zip(ids, p.getJointStates(body, ids), strict=True)]
        try:
            for body, i, q, qd in saved:
                p.resetJointState(body, i, q + qd * dt, qd)
            self._changed()
            yield
        finally:
            for body, i, q, qd in saved:
                p.resetJointState(body, i, q, qd)
            self._changed()

    # ----- ground truth ----------------------------------------------------------------------
    # Read from PyBullet once per simulation state: a loop period asks for the same poses many
    # times (log, projections, culling and view of both eyes). Whatever changes the state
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
        return self._cached("arm", self._p.getJointStates, self._arm, ARM_JOINTS)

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
        return np.array([s[0] for s in self._p.getJointStates(self._head, CAMERA_JOINTS)])

    def camera_angles(self) -> np.ndarray:
        """(alpha_L, alpha_R, alpha_D) [rad], shape (3,)."""
        return self._cached("head", self._camera_angles).copy()

    def _link_pose(self, body: int, link: int) -> np.ndarray:
        """``o_M_link`` (4, 4) in Sigma_0 (not a copy); all links of ``body`` are read at once."""
        return self._cached(body, self._link_poses, body)[link]

    def _link_poses(self, body: int) -> np.ndarray:
        p = self._p
        matrix = p.getMatrixFromQuaternion  # one client lookup, not one per link
        states = p.getLinkStates(body, LINKS, computeForwardKinematics=1)
        poses = np.zeros((len(states), 4, 4))
        poses[:, 3, 3] = 1.0
        poses[:, :3, :3] = SIGMA_TO_WORLD.T @ np.array([matrix(s[5]) for s in states]).reshape(-1, 3, 3)
        poses[:, :3, 3] = world_to_sigma([s[4] for s in states])
        return poses

    def hand_position(self) -> np.ndarray:
        """Centre of the hand marker = hand point of eq (1), Sigma_0 [m], shape (3,)."""
        return self._link_pose(self._arm, HAND_LINK)[:3, 3].copy()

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
        """Pixel (u, v) where Sigma_0 points ``P`` (..., 3) appear in the ``side`` image, (..., 2):
        the model's pinhole, :meth:`CameraParameters.meter_to_pixel` of
        :func:`lvs.model.camera.project` from the camera's pose."""
        return self.camera.meter_to_pixel(project(self._link_pose(self._head, self._camera_link(side)), P))

    # ----- images ----------------------------------------------------------------------------
    @staticmethod
    def _camera_link(side: str) -> int:
        if side not in CAMERA_LINK:
            raise PlantError(f"camera side {side!r}: choose 'left' or 'right'")
        return CAMERA_LINK[side]

    def render(self, side: str) -> np.ndarray:
        """Full frame of the ``side`` camera, uint8 (height, width, 3) RGB: a view of the
        renderer's fresh RGBA buffer (its colour channels; not C-contiguous), not a copy
        (docs/decisions.md, Plant)."""
        self._camera_link(side)
        return self.bullet.frame(side)

    def render_window(self, side: str, u0: int, v0: int, w: int, h: int, k: int = 8) -> np.ndarray:
        """Pixels ``u0..u0+w-1``, ``v0..v0+h-1`` of the ``side`` image, each the mean of k x k samples.

        Rendered through the off-axis sub-frustum of the same camera covering exactly those pixels,
        at ``k w x k h`` samples, box-filtered (:mod:`lvs.plant.render`). ``k = 1`` equals the crop
        of :meth:`render`. The window may reach past the image border (it then shows what a
        larger sensor would see).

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
                with quiet_fds((1, 2)):  # the EGL plugin says goodbye on stdout
                    self._p.disconnect()
            finally:
                self._p = None

    def __enter__(self) -> HandEyeSim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

