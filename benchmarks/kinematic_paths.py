"""Kinematic-model figures for the servo issue (no images): joint-path deviation of L-VS and
C-VS inside the fitting region and in the paper's situations, camera turning, frozen angle
readings and miscalibration knobs. Run: PYTHONPATH=. python benchmarks/kinematic_paths.py
"""

from __future__ import annotations

import time

import numpy as np

from lvs.calibration.design import model_fit
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward, inverse
from lvs.servo.gaze import CameraTurn, GazeControl
from lvs.servo.laws import ConventionalVS, LinearVS, parse_miscalibration
from lvs.servo.simulate import simulate
from lvs.servo.task import ServoTask

g = Geometry()
cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
R = model_fit(g).R
P1, P2 = np.array([-0.3, 0.0, 0.2]), np.array([0.1, 0.0, 0.3])
A, B = forward(np.radians([0, 55, 95]), g.Lu, g.Lf), forward(np.radians([0, 25, 65]), g.Lu, g.Lf)
PAIRS = {"region A->B": (A, B), "region B->A": (B, A), "paper-1": (P1, P2), "paper-2": (P2, P1)}


def run(law, a, b, turn=None):
    return simulate(ServoTask(law), g, inverse(a, g.Lu, g.Lf), b, camera=cam,
                    gaze=GazeControl(cam), turn=turn, max_time=30)


def worst_dev_mm(r, ref):
    """Largest distance of r's hand path from the reference hand path [mm]."""
    d = np.linalg.norm(r.hand[:, None, :] - ref.hand[None, :, :], axis=-1)
    return float(d.min(axis=1).max() * 1e3)


t0 = time.perf_counter()
laws = {"lvs-linear": lambda: LinearVS(R, form="linear", camera=cam),
        "lvs-atan": lambda: LinearVS(R, form="atan", camera=cam),
        "cvs": lambda: ConventionalVS(g, cam)}
print("joint_path_deviation_deg (gaze on, lambda 1.5, 30 Hz)")
for name, (a, b) in PAIRS.items():
    row = {k: run(f(), a, b) for k, f in laws.items()}
    print(f"  {name:12s} " + "  ".join(f"{k} {r.joint_path_deviation_deg:6.2f} ({r.stop_reason}, "
                                       f"{r.final_error_mm:.3f} mm)" for k, r in row.items()))
print("camera turning 5 deg, 1 Hz, unmeasured: worst hand deviation from fixed-camera path [mm]")
for name, (a, b) in PAIRS.items():
    cells = []
    for k in ("lvs-linear", "lvs-atan"):
        ref = run(laws[k](), a, b)
        for phase in ("in-phase", "opposite"):
            r = run(laws[k](), a, b, CameraTurn(5, 1, phase))
            cells.append(f"{k}/{phase} {worst_dev_mm(r, ref):5.2f} ({r.stop_reason}, "
                         f"{r.final_error_mm:.3f} mm)")
    print(f"  {name:12s} " + "  ".join(cells))
print("C-VS, frozen angle readings, cameras turning 5 deg 1 Hz:")
for name, (a, b) in PAIRS.items():
    for phase in ("in-phase", "opposite"):
        r = run(ConventionalVS(g, cam, miscalibration=parse_miscalibration(["camera_angles=frozen"])),
                a, b, CameraTurn(5, 1, phase))
        print(f"  {name:12s} {phase:9s} {r.stop_reason:12s} final {r.final_error_mm:.3f} mm, "
              f"jdev {r.joint_path_deviation_deg:.2f} deg, t {r.t[-1]:.1f} s")
print("C-VS miscalibration knobs (region A->B, paper-1): final_error_mm, jdev_deg")
for item in ("camera_position_mm=20", "baseline_pct=10", "focal_pct=10", "camera_angle_deg=3",
             "link_pct=10"):
    cells = []
    for name in ("region A->B", "paper-1"):
        a, b = PAIRS[name]
        r = run(ConventionalVS(g, cam, miscalibration=parse_miscalibration([item])), a, b)
        cells.append(f"{name}: {r.stop_reason} {r.final_error_mm:.3f} mm "
                     f"{r.joint_path_deviation_deg:.2f} deg")
    print(f"  {item:22s} " + "  ".join(cells))
print(f"total {time.perf_counter() - t0:.1f} s")
