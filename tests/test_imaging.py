"""The imaging model (lvs.model.imaging) against independent truths: EMVA 1288's photon transfer,
the kinematics of a streak, ViSP's distortion formula, the simulator's ground truth."""

import dataclasses
import math

import numpy as np
import pytest

from lvs.model.camera import CameraParameters
from lvs.model.imaging import IDEAL, REALISTIC, Imaging, fit_kdu
from lvs.vision import synthetic as syn

CAM = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))  # the plant's camera


# ----- photon transfer (EMVA 1288) --------------------------------------------------------------
def _photon_transfer(im: Imaging, lights):
    """Mean above dark and temporal variance var(A - B)/2 of flat white patches [DN, DN^2]."""
    rng = np.random.default_rng(7)
    flat = np.full((256, 256), 255.0)

    def pair(light):
        p = dataclasses.replace(im, light=light)
        return p.expose(flat, rng), p.expose(flat, rng)

    a, b = pair(0.0)
    dark = 0.5 * (a.mean() + b.mean())
    mean, var = [], []
    for light in lights:
        a, b = pair(light)
        mean.append(0.5 * (a.mean() + b.mean()) - dark)
        var.append(np.var(a - b) / 2)
    return np.array(mean), np.array(var), dark


def test_photon_transfer_gives_the_gain_and_the_read_noise():
    im = REALISTIC
    sat_light = im.full_well_e / im.mean_electrons(255.0)  # light at which white fills the well
    lights = np.linspace(0.02, 0.7, 12) * sat_light  # the standard's range: dark to 70 % of saturation
    mean, var, _ = _photon_transfer(im, lights)
    slope, intercept = np.polyfit(mean, var, 1)
    K = im.gain_dn_per_e
    assert abs(slope / K - 1) < 0.03
    # the intercept is K^2 sigma_d^2 plus the quantisation's 1/12 DN^2
    assert abs((intercept - 1 / 12) / (im.read_noise_e * K) ** 2 - 1) < 0.10


@pytest.mark.parametrize(("gain", "dark"), [(REALISTIC.gain_dn_per_e, REALISTIC.dark_e),
                                            (0.12, REALISTIC.dark_e), (0.12, 0.0)])
def test_saturation_at_the_full_well_or_the_top_code(gain, dark):
    im = dataclasses.replace(REALISTIC, gain_dn_per_e=gain, dark_e=dark)
    rng = np.random.default_rng(3)
    sat_light = im.full_well_e / im.mean_electrons(255.0)
    y = dataclasses.replace(im, light=3 * sat_light).expose(np.full((128, 128), 255.0), rng)
    expected = min(gain * (im.full_well_e + im.dark_e), im.top_code)
    assert abs(y.mean() - expected) < 0.05 + 0.01 * gain * im.read_noise_e
    mean, var, _ = _photon_transfer(im, [0.6 * sat_light, 3 * sat_light])
    assert var[1] < 0.5 * var[0]  # the variance collapses once the output clips


# ----- exposure blur ----------------------------------------------------------------------------
def test_a_streak_is_v_times_T_long_and_centred_at_mid_exposure():
    period, T, v = 1 / 30, 0.020, 12.0  # [s], [s], [px per period]
    im = dataclasses.replace(IDEAL, exposure_ms=T * 1e3, blur_samples=16)
    c0, r = np.array([100.3, 120.6]), 5.0

    def at(s):  # the disc s seconds after the capture time, moving along u
        return syn.compose((320, 240), (0, 0, 0), [(syn.disc((320, 240), c0 + [v * s / period, 0], r),
                                                   (255, 255, 255))])[..., 0] / 255

    def moments(cov):
        vv, uu = np.mgrid[0:cov.shape[0], 0:cov.shape[1]]
        m = cov.sum()
        cu, cv = (cov * uu).sum() / m, (cov * vv).sum() / m
        return np.array([cu, cv]), (cov * (uu - cu) ** 2).sum() / m

    static_c, static_var = moments(at(0.0))
    blurred = syn.exposure(at, im)
    c, var = moments(blurred)
    length = math.sqrt(12 * (var - static_var))  # a box of length L adds L^2/12 to the variance
    assert abs(length - v * T / period) < 0.3
    assert np.abs(c - c0).max() < 0.1  # the position at the capture time, mid-exposure
    assert abs(static_c - c0).max() < 0.01


# ----- lens distortion --------------------------------------------------------------------------
def _edge_u(img):
    """Per row, the u of a dark-left, bright-right edge from the row's white share."""
    w = img.shape[1]
    return w - 0.5 - img[..., 0].sum(axis=1) / 255


def test_a_straight_edge_curves_as_kud_says_and_undistortion_straightens_it():
    kud, x0 = -0.05, 0.45
    u_edge = CAM.u0 + CAM.px * x0
    u = np.arange(CAM.width)
    row = np.clip(u + 0.5 - u_edge, 0, 1) * 255  # exact pixel coverage of u > u_edge
    ideal = np.repeat(np.repeat(row[None, :, None], CAM.height, 0), 3, 2)
    im = dataclasses.replace(IDEAL, kud=kud)
    got = _edge_u(syn.camera_image(ideal, im, np.random.default_rng(0), CAM))
    # ViSP's kud of the line x = x0: u = u0 + px x0 (1 + kud r^2), v = v0 + py y (1 + kud r^2)
    y = np.linspace(-0.8, 0.8, 4001)
    s = 1 + kud * (x0 ** 2 + y ** 2)
    v_line, u_line = CAM.v0 + CAM.py * y * s, CAM.u0 + CAM.px * x0 * s
    expected = np.interp(np.arange(CAM.height), v_line, u_line)
    assert np.ptp(expected) > 1.5  # it does curve
    assert np.abs(got - expected).max() < 0.1
    # the vision's undistortion with the same kud (ViSP's kdu fitted to it) straightens it
    believed = im.knowing_camera(CAM)
    xy = believed.pixel_to_meter(np.stack([got, np.arange(CAM.height)], axis=1))
    line = np.polyval(np.polyfit(xy[:, 1], xy[:, 0], 1), xy[:, 1])
    assert np.abs(xy[:, 0] - line).max() * CAM.px < 0.1  # straight: within 0.1 px of a line
    assert np.abs(xy[:, 0] - x0).max() * CAM.px < 0.15  # and where the pinhole puts it
    assert believed.kdu == pytest.approx(fit_kdu(kud, CAM)) and abs(believed.kdu + kud) < 0.02


# ----- the plant's captures ---------------------------------------------------------------------
def test_the_plant_captures_through_the_model():
    """Under kud and exposure blur, the tracked hand is where the plant's ground truth puts it
    (its distorted projection at the capture time), its streak is as long as its image velocity
    times T, and the ideal model leaves the plant alone."""
    from lvs.plant.imaging import ImagedPlant, imaged
    from lvs.plant.sim import HandEyeSim
    from lvs.vision.blob import BlobTracker

    def red_moments(img, d):  # centroid and variance along d of the red marker's coverage
        c = np.clip((img[..., 0] - img[..., 1]) / 255, 0, 1)
        vv, uu = np.mgrid[0:c.shape[0], 0:c.shape[1]]
        x = uu * d[0] + vv * d[1]
        m = (c * x).sum() / c.sum()
        return m, (c * (x - m) ** 2).sum() / c.sum()

    with HandEyeSim() as sim:
        assert imaged(sim, IDEAL) is sim
        sim.reset(np.radians([0, 40, 80]))
        T = 0.020
        im = dataclasses.replace(IDEAL, kud=-0.05, exposure_ms=T * 1e3, blur_samples=16)
        plant, still = ImagedPlant(sim, im), ImagedPlant(sim, dataclasses.replace(im, blur_samples=1))
        sim.set_joint_velocities([0, 1.0, 0])
        sim.step_frame()
        q = sim.joint_angles()
        for side in ("left", "right"):
            uv_pin = sim.project(side, sim.hand_position())
            uv = plant.project(side, sim.hand_position())
            assert np.linalg.norm(uv - uv_pin) > 1.0  # distortion moves it
            ends = []
            for s in (-0.002, 0.002):
                with sim.posed_at(s):
                    ends.append(plant.project(side, sim.hand_position()))
            vel = (ends[1] - ends[0]) / 0.004  # [px/s]
            d = vel / np.linalg.norm(vel)
            u0, v0 = int(uv[0]) - 15, int(uv[1]) - 15
            f = plant.capture(side, (u0, v0, 30, 30), 4)
            blob = BlobTracker("hand").track(f.image)
            assert np.abs(np.array(blob.center) + (u0, v0) - uv).max() < 0.15
            _, var = red_moments(f.image, d)
            _, var0 = red_moments(still.capture(side, (u0, v0, 30, 30), 4).image, d)
            length = math.sqrt(12 * (var - var0))
            assert np.linalg.norm(vel) * T > 3.0  # a streak worth measuring
            assert abs(length - np.linalg.norm(vel) * T) < 0.3
        assert np.array_equal(sim.joint_angles(), q)  # the sub-frame poses are undone


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-1", "paper-2", "region", "region-back"])
def test_servo_converges_under_the_realistic_camera(scenario):
    from lvs.model.geometry import Geometry
    from lvs.servo.episode import EpisodeSpec, run_episode
    from lvs.servo.loop import LoopConfig
    from lvs.servo.scenarios import SCENARIOS

    g = Geometry()
    ep = run_episode(EpisodeSpec(geometry=g, scenario=SCENARIOS[scenario](g), imaging=REALISTIC,
                                 loop=LoopConfig(max_time_s=15.0)))
    m = ep.metrics
    assert m["converged"], m["stop_detail"]
    assert m["final_error_mm"] < 2.0  # the report's FINAL_MM, from the simulator's ground truth
    assert m["spec"]["imaging"]["kud"] == REALISTIC.kud and not m["spec"]["imaging"]["camera_knows_kud"]


def test_the_report_section_counts_what_the_runs_gave():
    from lvs.studies.experiments.imaging import ImagingRun, imaging_markdown, imaging_result

    def outcome(ok, mm):
        return {"converged": ok, "stop_reason": "converged" if ok else "feature_lost", "final_error_mm": mm,
                "final_image_error_px": 0.01, "final_image_error_true_px": 0.02, "time_to_converge_s": 5.0,
                "centre_error_median_px": 0.01, "centre_error_p95_px": 0.05, "camera_knows_kud": False}

    runs = {ImagingRun("paper-1", "ideal"): outcome(True, 0.1),
            ImagingRun("paper-1", "realistic (all of the above, kud unknown)"): outcome(True, 0.2),
            ImagingRun("region", "realistic (all of the above, kud unknown)"): outcome(False, 400.0),
            ImagingRun("region", "realistic + backdrop"): outcome(True, 3.0)}
    r = imaging_result(runs)
    assert (r.numbers["realistic_converged"], r.numbers["realistic_runs"]) == (1, 2)
    assert r.numbers["realistic_worst_final_error_mm"] == 400.0
    assert r.claims[0].verdict == "PARTLY"
    md = imaging_markdown(r, {"x": 1.0})
    assert md.count("| paper-1 |") == 2 and "| region | realistic + backdrop | converged | 3 |" in md


def test_the_run_says_whether_the_believed_camera_knows_kud():
    from lvs.model.geometry import Geometry
    from lvs.studies.experiments.imaging import ImagingRun

    g = Geometry()
    known = ImagingRun("paper-1", "distortion, kud known").spec(g).describe()["imaging"]
    unknown = ImagingRun("paper-1", "distortion, kud unknown").spec(g).describe()["imaging"]
    assert known["camera_knows_kud"] and known["camera_kud"] == -0.05 and known["camera_kdu"] > 0
    assert not unknown["camera_knows_kud"] and unknown["camera_kdu"] == 0
    assert "imaging" not in ImagingRun("paper-1", "ideal").spec(g).describe()


def test_a_plant_without_images_cannot_take_the_imaging_model():
    from lvs.model.geometry import Geometry
    from lvs.plant.imaging import imaged
    from lvs.plant.kinematic import KinematicPlant
    from lvs.plant.scene import PlantError

    plant = KinematicPlant(Geometry(), joints=np.radians([0, 40, 80]))
    assert imaged(plant, IDEAL) is plant
    with pytest.raises(PlantError, match="imaging"):
        imaged(plant, REALISTIC)


def test_an_extra_capture_leaves_the_next_captures_noise_alone():
    from lvs.plant.imaging import ImagedPlant
    from lvs.plant.sim import HandEyeSim

    with HandEyeSim() as sim:
        sim.reset(np.radians([0, 40, 80]))
        a, b = ImagedPlant(sim, REALISTIC, seed=3), ImagedPlant(sim, REALISTIC, seed=3)
        b.capture("left")  # what a video observer does
        w1 = a.capture("left", (100, 100, 20, 20), 4).image
        assert np.array_equal(w1, b.capture("left", (100, 100, 20, 20), 4).image)
        sim.step_frame()
        assert not np.array_equal(w1, a.capture("left", (100, 100, 20, 20), 4).image)  # a new period's noise
