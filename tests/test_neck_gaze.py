"""The neck in use: pans and neck within their limits, the neck's view, and gaze with the neck
keeping in view what the pans alone cannot (kinematic plant, L-VS with R fitted at zeta = 0)."""

import math

import numpy as np
import pytest

from lvs.calibration.design import model_map
from lvs.model.binocular import angles_from_binocular
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import inverse
from lvs.model.neck import binocular_from_point_neck
from lvs.plant.kinematic import KinematicPlant
from lvs.runtime.log import RunLogWriter, load_log
from lvs.servo.gaze import GazeControl, NeckGaze
from lvs.servo.laws import LinearVS
from lvs.servo.simulate import simulate
from lvs.servo.task import ServoTask

G = Geometry(pan_limit=math.radians(30.0))  # the neck demonstration's head (--set pan_limit_deg=30)
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)

# Directions beyond the pans' reach: the pans at 30 deg plus the half field of view (38.5 deg,
# less the tracker's margin) cover about 65 deg; these targets need pans of 70-74 deg.
LEVEL = ((300, 0, 350), (550, 0, 150))
THREE_D = ((250, -100, 350), (400, -200, 200))


def test_neck_turns_the_view_as_the_paper_s_polar_coordinate_says():
    P, zeta = np.array([0.1, -0.1, 0.35]), math.radians(25)  # pans 19, 11 deg: within limits
    alpha = angles_from_binocular(binocular_from_point_neck(P, G.head, G.E, zeta))
    plant = KinematicPlant(G, CAM, camera_angles=alpha, neck=zeta)
    centre = ((CAM.width - 1) / 2, (CAM.height - 1) / 2)
    for side in ("left", "right"):
        np.testing.assert_allclose(plant.project(side, P), centre, atol=1e-6)


def test_rendered_plant_turns_its_neck_on_command_within_the_limits():
    from lvs.plant.sim import HandEyeSim

    P, zeta = np.array([0.1, -0.1, 0.35]), math.radians(25)  # pans 19, 11 deg: within limits
    alpha = angles_from_binocular(binocular_from_point_neck(P, G.head, G.E, zeta))
    centre = ((CAM.width - 1) / 2, (CAM.height - 1) / 2)
    with HandEyeSim(G) as sim:
        sim.reset(np.radians([0, 40, 80]), camera_angles=alpha, neck=zeta)
        sim.step_frame()  # held still at zero command
        assert sim.neck_angle() == pytest.approx(zeta, abs=1e-4)
        for side in ("left", "right"):
            np.testing.assert_allclose(sim.project(side, P), centre, atol=0.05)
        sim.set_neck_velocity(0.6)
        for _ in range(15):
            sim.step_frame()
        assert sim.neck_angle() == pytest.approx(zeta + 0.3, abs=0.01)
        sim.set_camera_velocities([3.0, -3.0, 0.0])
        sim.set_neck_velocity(3.0)
        for _ in range(20):
            sim.step_frame()
        assert sim.neck_angle() == pytest.approx(G.neck_limit, abs=0.01)
        np.testing.assert_allclose(sim.camera_angles()[:2], [G.pan_limit, -G.pan_limit], atol=0.01)
        sim.set_neck_velocity(0.0)
        held = sim.neck_angle()
        for _ in range(10):
            sim.step_frame()
        assert sim.neck_angle() == pytest.approx(held, abs=1e-3)


def test_pans_and_neck_stop_at_their_limits():
    plant = KinematicPlant(G, CAM, camera_angles=(0.4, -0.4, 0.1), neck=0.9)
    plant.set_camera_velocities([3.0, -3.0, 0.5])
    plant.set_neck_velocity(2.0)
    for _ in range(30):
        plant.step_frame()
    a = plant.camera_angles()
    np.testing.assert_allclose(a[:2], [G.pan_limit, -G.pan_limit], atol=1e-12)
    assert a[2] == pytest.approx(0.1 + 0.5, abs=1e-9)  # the tilt has no limit here
    assert plant.neck_angle() == pytest.approx(G.neck_limit, abs=1e-12)
    plant.set_neck_velocity(-0.3)
    plant.step_frame()
    assert plant.neck_angle() == pytest.approx(G.neck_limit - 0.3 / 30, abs=1e-12)


def _run(start_mm, target_mm, neck):
    start, target = np.array(start_mm) * 1e-3, np.array(target_mm) * 1e-3
    planar = start[1] == 0 and target[1] == 0
    R = np.asarray(model_map(G, dims="planar" if planar else "3d").R)  # zeta = 0
    task = ServoTask(LinearVS(R[1:, :2] if planar else R, camera=CAM), lambda_=1.5, vmax=1.0,
                     joint_lower=G.joint_lower, joint_upper=G.joint_upper, dt=1 / 30)
    gaze = NeckGaze(GazeControl(CAM)) if neck else GazeControl(CAM)
    return simulate(task, G, inverse(start, G.Lu, G.Lf), target, camera=CAM, gaze=gaze, neck=neck,
                    planar=planar, tol_px=0.02, max_time=20)


@pytest.mark.parametrize("pair", [LEVEL, THREE_D], ids=["level", "3d"])
def test_neck_keeps_in_view_what_the_pans_alone_cannot(pair):
    off = _run(*pair, neck=False)
    assert off.stop_reason == "feature_lost"
    on = _run(*pair, neck=True)
    assert on.converged and on.final_error_mm < 2.0
    assert np.all(np.abs(on.camera_angles[:, :2]) <= G.pan_limit + 1e-9)
    assert math.degrees(on.neck[-1]) > 40  # the neck did the turning


def test_paper_scenario_with_the_neck_recentres_the_pans():
    on = _run((-300, 0, 200), (100, 0, 300), neck=True)
    assert on.converged and on.final_error_mm < 2.0
    # the mean pan decays with the neck's time constant: well inside the limits at the end
    assert abs(np.mean(on.camera_angles[-1, :2])) < math.radians(5)
    assert on.neck[-1] > on.neck[0] + math.radians(20)


def test_logs_from_before_the_neck_read_back_with_nan(tmp_path):
    path = tmp_path / "run.npz"
    with RunLogWriter(str(path), kind="servo", geometry=G, camera=CAM) as log:
        for k in range(3):
            log.append(t=k / 30, joints=np.zeros(3), joint_velocity_cmd=np.zeros(3),
                       hand_raw=np.zeros(4), hand_smooth=np.zeros(4), target_raw=np.zeros(4),
                       target_smooth=np.zeros(4), hand_valid=True, target_valid=True,
                       cameras_moving=False, neck_angle=0.1 * k)
    np.testing.assert_allclose(load_log(str(path)).neck_angle, [0.0, 0.1, 0.2])
    with np.load(path) as z:
        old = {n: z[n] for n in z.files if n != "neck_angle"}
    np.savez(path, **old)
    assert np.isnan(load_log(str(path)).neck_angle).all()


def test_neck_gaze_turns_the_neck_by_the_mean_pan_and_takes_it_off_the_pans():
    from lvs.servo.task import Measurement

    centre = np.array([(CAM.width - 1) / 2] * 2 + [(CAM.height - 1) / 2] * 2)
    gaze = NeckGaze(GazeControl(CAM), gain=0.8)
    m = Measurement(centre, centre, np.array([0.4, 0.2, 0.1]), np.zeros(3))  # fixated
    assert gaze.neck_rate(m) == pytest.approx(0.8 * 0.3)
    np.testing.assert_allclose(gaze.control(m), [-0.24, -0.24, 0.0], atol=1e-12)
    blind = Measurement(centre, centre, np.full(3, np.nan), np.zeros(3))
    assert gaze.neck_rate(blind) == 0.0


def test_rendered_episode_with_the_neck_reaches_a_target_beyond_the_pans(tmp_path):
    """The one rendered episode: a 3-D pair beyond the pans' reach, images in the loop, R at
    zeta = 0; the neck angle is logged and plotted."""
    from lvs.servo.episode import EpisodeSpec, run_episode
    from lvs.servo.scenarios import Scenario

    start, target = np.array([300, -150, 300]) * 1e-3, np.array([450, -200, 200]) * 1e-3
    sc = Scenario("custom", inverse(start, G.Lu, G.Lf), target)
    ep = run_episode(EpisodeSpec(geometry=G, scenario=sc, neck=True), tmp_path)
    assert ep.metrics["converged"] and ep.metrics["final_error_mm"] < 2.0
    assert ep.metrics["spec"]["neck"] is True
    assert math.degrees(np.min(ep.log.neck_angle)) > 40
    assert np.all(np.abs(ep.log.camera_angles[:, :2]) <= G.pan_limit + 0.01)
    assert any(p.name.startswith("fig13") for p in ep.plot(tmp_path))
    from lvs.plant.sim import HandEyeSim
    from lvs.studies.video import ReplayScene

    k = len(ep.log.t) // 2  # lvs replay puts the neck where the loop had it
    with HandEyeSim(G) as sim:
        ReplayScene(sim, ep.log).set_state(k)
        assert sim.neck_angle() == pytest.approx(ep.log.neck_angle[k], abs=1e-9)
        np.testing.assert_allclose(sim.project("left", ep.log.truth_hand[k]),
                                   ep.log.truth_hand_px[k, [0, 2]], atol=1e-6)
