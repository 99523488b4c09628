"""Synthetic run logs from the analytic model, for the calibration tests and benchmarks.

The arm moves at constant joint speed between random waypoints of a region (eq 1 gives the
hand); the two pan-tilt cameras project it (lvs.model.camera) into pixel features with seeded
Gaussian noise; optionally the cameras are re-pointed between segments while the arm holds
still (``saccade``), and a share of frames gets a tracker outlier.
"""

from __future__ import annotations

import numpy as np

from lvs.model.binocular import angles_from_binocular, binocular_from_point
from lvs.model.camera import CameraParameters, project, stereo_poses
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.runtime.log import RunLogWriter


def pixel_features(P: np.ndarray, alpha: np.ndarray, g: Geometry, cam: CameraParameters) -> np.ndarray:
    """Exact (u^L, u^R, v^L, v^R) [px] of point P for camera angles alpha."""
    o_M_l, o_M_r = stereo_poses(alpha, g.head, g.E)
    uvL = cam.meter_to_pixel(project(o_M_l, P))
    uvR = cam.meter_to_pixel(project(o_M_r, P))
    return np.array([uvL[0], uvR[0], uvL[1], uvR[1]])


def waypoints(region, motion, rng, segments=60, step_deg=4.0):
    """Joint waypoints: ``random`` points of the region, or ``raster`` sweeps along each
    moving joint in turn over a ``step_deg`` grid of the others (uniform cover)."""
    if motion == "random":
        return [rng.uniform(region[:, 0], region[:, 1]) for _ in range(segments)]
    moving = [i for i in range(3) if region[i, 1] > region[i, 0]]
    grids = {i: np.linspace(region[i, 0], region[i, 1],
                            int(round(np.degrees(np.ptp(region[i])) / step_deg)) + 1) for i in moving}
    out = []
    for a in moving:
        others = [i for i in moving if i != a]
        mesh = np.meshgrid(*[grids[i] for i in others], indexing="ij")
        for r, combo in enumerate(zip(*[m.ravel() for m in mesh], strict=True)):
            for end in ((0, 1) if r % 2 == 0 else (1, 0)):
                p = region[:, 0].copy()
                p[others] = combo
                p[a] = region[a, end]
                out.append(p)
    return out


def synthetic_log(path, *, region, seed=0, motion="raster", segments=60, step_deg=4.0,
                  speed_deg_s=20.0, rate_hz=30.0,
                  noise_px=0.1, cameras="fixed", log_angles=True, outlier_share=0.0,
                  outlier_px=20.0, g: Geometry | None = None, hold_frames=0, saccade_deg=(6.0, 4.0),
                  saccade_every=8, extra=None):
    """Write a synthetic run log to ``path``; returns the number of frames."""
    g = g or Geometry()
    cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    rng = np.random.default_rng(seed)
    region = np.asarray(region, dtype=float)
    centre = region.mean(axis=1)
    alpha0 = angles_from_binocular(binocular_from_point(forward(centre, g.Lu, g.Lf), g.head, g.E))
    alpha = alpha0.copy()
    dt = 1.0 / rate_hz
    step = np.radians(speed_deg_s) * dt
    t = 0.0
    j = centre.copy()
    ex = {"region_deg": {f"j{i}_deg": np.degrees(region[i]).tolist() for i in range(3)}}
    ex.update(extra or {})
    with RunLogWriter(path, kind="record", geometry=g, camera=cam, seed=seed, extra=ex) as w:
        def frame(j, vel, moving):
            nonlocal t
            P = forward(j, g.Lu, g.Lf)
            px_true = pixel_features(P, alpha, g, cam)
            raw = px_true + rng.normal(0.0, noise_px, 4)
            if outlier_share and rng.random() < outlier_share:
                raw[rng.integers(4)] += outlier_px * rng.choice([-1.0, 1.0])
            valid = bool(0 <= raw[0] <= cam.width - 1 and 0 <= raw[1] <= cam.width - 1
                         and 0 <= raw[2] <= cam.height - 1 and 0 <= raw[3] <= cam.height - 1)
            feat = raw if valid else np.full(4, np.nan)
            w.append(t=t, joints=j, joint_velocity_cmd=vel,
                     camera_angles=alpha if log_angles else None,
                     hand_raw=feat, hand_smooth=feat, target_raw=np.full(4, np.nan),
                     target_smooth=np.full(4, np.nan), hand_valid=valid, target_valid=False,
                     cameras_moving=moving, truth_joints=j, truth_camera_angles=alpha,
                     truth_hand=P, truth_hand_px=px_true)
            t += dt

        for w_index, goal in enumerate(waypoints(region, motion, rng, segments, step_deg)):
            n = max(1, int(np.ceil(np.max(np.abs(goal - j)) / step)))
            vel = (goal - j) / (n * dt)
            for k in range(n):
                frame(j + (goal - j) * k / n, vel, False)
            j = goal
            for _ in range(hold_frames):
                frame(j, np.zeros(3), False)
            if cameras == "saccade" and w_index % saccade_every == saccade_every - 1:  # arm holds still
                pan, tilt = np.radians(saccade_deg)
                new = alpha0 + rng.uniform([-pan, -pan, -tilt], [pan, pan, tilt])
                new[1] = new[0] - (alpha0[0] - alpha0[1])  # keep the vergence of the fixation
                for k in range(1, 6):
                    frame(j, np.zeros(3), True)
                    alpha = alpha + (new - alpha) / (6 - k)
        frame(j, np.zeros(3), False)
        return len(w)
