"""The kinematic plant under the one loop, against an independent integration of eq (7).

Truth: with the head level with the arm plane (K = 0) and the cameras still at zero tilt,
the hand stays in the epipolar plane, where eq (4)'s arctangent form is exact: the L-VS
error the loop computes from the plant's reported pixels is ``V(j) - V_d`` of eq (2)
(:func:`lvs.model.binocular.binocular_from_point` of eq (1)'s hand). The closed loop is then
the ODE ``dj/dt = -lambda R (V(j) - V_d)``, integrated here by classical RK4 without the
loop, the plant, the task or any pixel.
"""

from __future__ import annotations

import numpy as np
import pytest

from lvs.calibration.design import model_fit
from lvs.model.binocular import binocular_from_point
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.interface import GroundTruth, HandEyePlant
from lvs.plant.kinematic import AngularCameras, KinematicPlant, PinholeCameras
from lvs.runtime.log import MemoryLog
from lvs.runtime.perception import PointPerception
from lvs.servo.gaze import GazeOff
from lvs.servo.laws import LinearVS
from lvs.servo.loop import LoopConfig, ServoLoop
from lvs.servo.simulate import simulate
from lvs.servo.task import ServoTask

G = Geometry(K=0.0)
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
R = model_fit(G, 2.0).R
J_START, J_TARGET = np.radians([0.0, 30.0, 95.0]), np.radians([0.0, 45.0, 75.0])
LAMBDA, DT, T_END = 1.5, 1.0 / 2000.0, 1.0


def _V(j):
    """(gamma, theta) of the hand at joints j, eq (1)-(2)."""
    return binocular_from_point(forward(j, G.Lu, G.Lf), G.head, G.E)[:2]


def _rk4(j0, t_end, dt, R_):
    V_d = _V(J_TARGET)

    def f(j):
        return np.concatenate([[0.0], -LAMBDA * R_ @ (_V(j) - V_d)])

    out, j = [j0.copy()], j0.copy()
    for _ in range(int(round(t_end / dt))):
        k1 = f(j)
        k2 = f(j + 0.5 * dt * k1)
        k3 = f(j + 0.5 * dt * k2)
        k4 = f(j + dt * k3)
        j = j + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(j)
    return np.array(out)


def _loop(R_):
    target = forward(J_TARGET, G.Lu, G.Lf)
    task = ServoTask(LinearVS(R_, camera=CAM), lambda_=LAMBDA, vmax=None, dt=DT)
    return simulate(task, G, J_START, target, camera=CAM, gaze=GazeOff(), alpha_start=np.zeros(3),
                    max_time=T_END, tol_px=1e-9)


@pytest.mark.parametrize("law", ["lvs", "lvs-sign-flipped"])
def test_closed_loop_matches_rk4_of_eq7(law):
    """ServoLoop on the kinematic plant follows dj/dt = -lambda R (V(j) - V_d) within 1e-4
    rad (at a 2 kHz period: the command held over a period makes the loop Euler's method,
    measured 4.5e-5 rad off RK4 here, 9e-5 at 1 kHz, 3e-3 at 30 Hz); the loop with R's sign
    flipped does not (the comparison can fail)."""
    R_ = R if law == "lvs" else -R
    run = _loop(R_)
    ref = _rk4(J_START, T_END, DT, R)
    n = min(len(run.joints), len(ref))
    dev = float(np.max(np.abs(run.joints[:n] - ref[:n])))
    if law == "lvs":
        assert n == len(ref) and run.stop_reason == "timeout"  # the whole horizon
        assert dev < 1e-4, dev
        assert np.abs(ref[-1] - ref[0]).max() > 0.1  # the arm moved far (a real trajectory)
    else:
        assert dev > 1e-2, dev


def test_kinematic_plant_implements_both_interfaces_and_reports_exact_pixels():
    target = forward(J_TARGET, G.Lu, G.Lf)
    plant = KinematicPlant(Geometry(), joints=J_START, camera_angles=np.radians([5.0, -3.0, 10.0]),
                           target=target)
    assert isinstance(plant, HandEyePlant) and isinstance(plant, GroundTruth)
    f = plant.capture("left")
    assert f.image is None and f.t == 0.0
    assert np.allclose(f.points["hand"], plant.project("left", plant.hand_position()), atol=1e-12)
    # ideal tracking: the held command integrates exactly
    plant.set_joint_velocities([0.0, 0.3, -0.2])
    plant.step_frame()
    assert plant.joint_angles() == pytest.approx(J_START + np.array([0, 0.3, -0.2]) / 30, abs=1e-15)
    assert plant.time == pytest.approx(1 / 30)


@pytest.mark.parametrize("cameras", [PinholeCameras, AngularCameras])
def test_kinematic_plant_projects_points_of_any_leading_shape(cameras):
    """GroundTruth.project takes points (..., 3): a stack of points projects as each alone."""
    plant = KinematicPlant(G, joints=J_START, camera_angles=np.radians([5.0, -3.0, 10.0]),
                           target=forward(J_TARGET, G.Lu, G.Lf), cameras=cameras())
    P = np.stack([forward(J_START, G.Lu, G.Lf), forward(J_TARGET, G.Lu, G.Lf), [0.05, 0.1, 0.4]])
    for side in ("left", "right"):
        one = np.array([plant.project(side, p) for p in P])
        assert one.shape == (3, 2) and np.isfinite(one).all()
        assert np.array_equal(plant.project(side, P), one)
        assert np.array_equal(plant.project(side, P.reshape(3, 1, 3)), one.reshape(3, 1, 2))


def test_kinematic_plant_latency_and_seeded_noise():
    target = forward(J_TARGET, G.Lu, G.Lf)

    def pixels(**kw):
        p = KinematicPlant(G, joints=J_START, target=target, **kw)
        p.set_joint_velocities([0.0, 0.5, 0.0])
        rows = []
        for _ in range(4):
            rows.append(p.capture("left").points["hand"])
            p.step_frame()
        return np.array(rows), p

    exact, p = pixels()
    late, _ = pixels(latency_frames=2)
    assert np.array_equal(late[2:], exact[:2])  # two periods old
    a, _ = pixels(noise_px=0.5, seed=3)
    b, _ = pixels(noise_px=0.5, seed=3)
    assert np.array_equal(a, b) and 0.05 < np.std(a - exact) < 2.0


def test_loop_runs_without_ground_truth():
    """A plant with no GroundTruth (a real robot): the loop servos and logs NaN truth."""
    target = forward(J_TARGET, G.Lu, G.Lf)

    class Robot:  # the controller's view of the kinematic plant, nothing else
        def __init__(self):
            self._p = KinematicPlant(G, joints=J_START, target=target)
            self.FRAME_DT = self._p.FRAME_DT

        time = property(lambda self: self._p.time)
        image_size = property(lambda self: self._p.image_size)

        def __getattr__(self, name):
            if name in ("step_frame", "joint_angles", "joint_velocities", "camera_angles",
                        "set_joint_velocities", "set_camera_velocities", "capture"):
                return getattr(self._p, name)
            raise AttributeError(name)

    robot = Robot()
    assert isinstance(robot, HandEyePlant) and not isinstance(robot, GroundTruth)
    log = MemoryLog()
    out = ServoLoop(robot, PointPerception(), ServoTask(LinearVS(R, camera=CAM)), GazeOff(),
                    LoopConfig(max_time_s=20, tol_px=0.01), log).run()
    assert out.stop_reason == "converged"
    assert "truth_hand" not in log.frames
    assert np.abs(robot._p.joint_angles() - J_TARGET).max() < 1e-3
