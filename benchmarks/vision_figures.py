"""The vision package's Done-when figures of issue 3, measured in one run on synthetic truth.

Run: ``PYTHONPATH=. python benchmarks/vision_figures.py [--json]`` (~20 s). Prints centre RMS
on random discs (clean, sigma 5), sphere and ring centre errors under perspective (centroid vs
shape model), the smoother's noise reduction and lag, and eq (4) vs eq (2) errors.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from lvs.model.binocular import angles_from_binocular, binocular_from_image, binocular_from_point
from lvs.model.camera import CameraParameters, project, stereo_poses
from lvs.vision import synthetic as syn
from lvs.vision.blob import BlobTracker
from lvs.vision.centres import ring_normal_in_camera
from lvs.vision.smoother import FeatureSmoother, rts_smooth

CAM = CameraParameters.from_sensor(0.003, (0.0048, 0.0036), (320, 240))
HEAD, E = np.array([-0.2, -0.2, 0.0]), 0.035


def _rms(e) -> float:
    e = np.asarray(e, dtype=float).reshape(len(e), -1)
    return float(np.sqrt((e ** 2).sum(axis=1).mean()))


def discs(rng, sigma, n=500):
    err = []
    for _ in range(n):
        f = syn.random_disc_frame(rng, (320, 240), (4, 20), sigma=sigma)
        err.append(BlobTracker("hand").track(f.image).center - f.center)
    return {"rms_px": _rms(err), "max_px": float(np.abs(err).max())}


def _scene(rng):
    P = HEAD + np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.2), rng.uniform(0.3, 0.5)])
    alpha = angles_from_binocular(binocular_from_point(P, HEAD, E)) + rng.uniform(-0.3, 0.3, 3) * [1, 1, 0.6]
    return P, stereo_poses(alpha, HEAD, E)


def shapes(rng, n=10):
    out = {}
    cent, cone = [], []
    for _ in range(n):
        P, (Ml, Mr) = _scene(rng)
        sc = syn.stereo_scene(CAM, Ml, Mr, [syn.Sphere(P, rng.uniform(0.008, 0.02))])
        for eye, img in enumerate((sc.left, sc.right)):
            b = BlobTracker("hand", shape="sphere", camera=CAM).track(img)
            cent.append(np.array(b.centroid) - sc.truth[0][eye])
            cone.append(b.center - sc.truth[0][eye])
    out["sphere"] = {"centroid_rms_px": _rms(cent), "cone_axis_rms_px": _rms(cone),
                     "cone_axis_max_px": float(np.abs(cone).max())}
    for kind in ("annulus", "torus", "annulus+forearm"):
        cent, pole = [], []
        for _ in range(n if kind != "torus" else 4):
            P, (Ml, Mr) = _scene(rng)
            mk = syn.Torus(P, 0.02, 0.0035) if kind == "torus" else syn.Ring(P, 0.02, 0.0035)
            sc = syn.stereo_scene(CAM, Ml, Mr, [mk], head=HEAD)
            for eye, (img, M) in enumerate(((sc.left, Ml), (sc.right, Mr))):
                tr = sc.truth[0][eye]
                if kind.endswith("forearm"):
                    a = rng.uniform(0, 2 * np.pi)
                    bar = syn.capsule((320, 240), tr + 5 * np.array([np.cos(a), np.sin(a)]),
                                      tr + 40 * np.array([np.cos(a + 0.2), np.sin(a + 0.2)]), 1.5)
                    img = img + bar[..., None] * (np.array([60.0, 60.0, 190.0]) - img)
                b = BlobTracker("target", shape="ring", camera=CAM).track(
                    img, normal=ring_normal_in_camera(P, HEAD, M))
                cent.append(np.array(b.centroid) - tr)
                pole.append(b.center - tr)
        out[f"ring_{kind}"] = {"centroid_rms_px": _rms(cent), "pole_rms_px": _rms(pole),
                               "pole_max_px": float(np.abs(pole).max())}
    return out


def smoother(rng):
    T = 600
    t = np.arange(T, dtype=float)
    truth = np.column_stack([20 + t, 200 - t, 60 + 0.6 * t, 100 - 0.8 * t])
    z = truth + rng.normal(0, 0.5, truth.shape)
    sm = FeatureSmoother(n=4)
    est = np.array([sm.update(zi) for zi in z])
    e = (est - truth)[60:]
    lag = -(e.mean(axis=0) / np.array([1.0, -1.0, 0.6, -0.8]))
    rs = rts_smooth(z)
    step = np.where(t < 50, 100.0, 100.0 + (t - 50))[:, None] * np.ones(4)
    sm2 = FeatureSmoother(n=4)
    es = np.array([sm2.update(zi) for zi in step])
    return {"raw_rms_px": _rms(z[60:] - truth[60:]) / 2, "kf_rms_px": _rms(e) / 2,
            "noise_reduction": _rms(z[60:] - truth[60:]) / _rms(e),
            "ramp_lag_frames_max": float(np.abs(lag).max()), "rts_rms_px": _rms(rs[60:] - truth[60:]) / 2,
            "velocity_step_max_lag_px": float((step - es)[:, 0].max())}


def eq4(rng):
    lin, atan_ep = 0.0, 0.0
    for _ in range(300):
        while True:
            P = HEAD + np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.3), rng.uniform(0.25, 0.6)])
            V = binocular_from_point(P, HEAD, E)
            a = angles_from_binocular(V)
            if np.abs(a[:2]).max() < np.radians(20):
                break
        for kind in ("linear", "atan"):
            off = (np.r_[rng.uniform(-10, 10, 2), rng.uniform(-2, 2)] / CAM.px if kind == "linear"
                   else np.r_[rng.uniform(-0.3, 0.3, 2), 0.0])
            Ml, Mr = stereo_poses(a + off, HEAD, E)
            (xl, yl), (xr, yr) = project(Ml, P), project(Mr, P)
            err = np.degrees(np.abs(binocular_from_image([xl, xr, yl, yr], a + off, kind) - V)).max()
            if kind == "linear":
                lin = max(lin, err)
            else:
                atan_ep = max(atan_ep, err)
    return {"linear_within_10x2_px_max_deg": lin, "atan_epipolar_max_deg": atan_ep}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    res = {"discs_clean": discs(rng, 0.0), "discs_sigma5": discs(rng, 5.0), **shapes(rng),
           "smoother": smoother(rng), "eq4": eq4(rng)}
    print(json.dumps(res, indent=None if args.json else 1))


if __name__ == "__main__":
    main()
