"""Record (or check) 20 seeded kinematic episodes, the reference of the batched loop's test.

``python benchmarks/kinematic_reference.py record tests/data/kinematic_reference.npz`` runs the
episodes of :func:`episodes` one by one through :func:`lvs.servo.simulate.simulate` and keeps
each one's joints, commands, camera angles, image error and stop reason.
``tests/test_batched_loop.py`` replays them batched (N = 1, and all at once) and asks for every
number to the last digit. The file was recorded on the loop before it carried a batch axis.
"""

from __future__ import annotations

import sys

import numpy as np

from lvs.calibration.design import model_fit
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import AngularCameras
from lvs.servo.gaze import CameraTurn, GazeControl, GazeOff, NeckGaze
from lvs.servo.laws import LinearVS
from lvs.servo.simulate import simulate
from lvs.servo.task import AdaptiveGain, ServoTask

G = Geometry()
CAM = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
FIELDS = ("joints", "u", "camera_angles", "neck", "image_error_px", "hand")


def episodes(n: int = 20) -> list[dict]:
    """``n`` seeded episodes: start and target in the paper's region, with noise, latency,
    gaze, a neck, a camera turn, saturation, joint limits, an adaptive gain and angle
    cameras in turn (each a ``simulate`` keyword dict, the task built by :func:`task_of`)."""
    rng = np.random.default_rng(30)
    out = []
    for i in range(n):
        a = np.radians([0.0, rng.uniform(20, 60), rng.uniform(60, 100)])
        b = np.radians([0.0, rng.uniform(20, 60), rng.uniform(60, 100)])
        kw = dict(j_start=a, target=forward(b, G.Lu, G.Lf), max_time=6.0, seed=1000 + i,
                  noise_px=0.3 if i % 3 == 1 else 0.0, latency_frames=2 if i % 4 == 2 else 0,
                  tol_px=0.05 if i % 3 == 1 else 0.01, planar=i % 2 == 0,
                  gaze=("on", "off", "neck", "on")[i % 4], neck=i % 4 == 2,
                  turn=(3.0, 0.5) if i % 5 == 3 else None, angular=i % 6 == 5,
                  vmax=0.8 if i % 2 else None, limits=i % 3 == 0, adaptive=i % 7 == 4)
        out.append(kw)
    return out


def task_of(kw: dict) -> ServoTask:
    R = model_fit(G).R
    lam = AdaptiveGain() if kw["adaptive"] else 1.5
    lim = (np.array(G.joint_lower), np.array(G.joint_upper)) if kw["limits"] else (None, None)
    return ServoTask(LinearVS(R, camera=CAM), lambda_=lam, vmax=kw["vmax"], joint_lower=lim[0],
                     joint_upper=lim[1])


def simulate_kwargs(kw: dict) -> dict:
    """``simulate``'s keyword arguments of an episode (all but the task)."""
    gaze = {"on": GazeControl(CAM), "off": GazeOff(), "neck": NeckGaze(GazeControl(CAM))}[kw["gaze"]]
    turn = CameraTurn(*kw["turn"]) if kw["turn"] else None
    return dict(geometry=G, j_start=kw["j_start"], target=kw["target"], camera=CAM, gaze=gaze,
                turn=turn, neck=kw["neck"], max_time=kw["max_time"], tol_px=kw["tol_px"],
                planar=kw["planar"], noise_px=kw["noise_px"], latency_frames=kw["latency_frames"],
                seed=kw["seed"], cameras=AngularCameras() if kw["angular"] else None)


def record(path: str) -> None:
    arrays = {}
    for i, kw in enumerate(episodes()):
        run = simulate(task_of(kw), **simulate_kwargs(kw))
        for f in FIELDS:
            arrays[f"{i}_{f}"] = getattr(run, f)
        arrays[f"{i}_stop_reason"] = np.array(run.stop_reason)
        print(i, run.stop_reason, len(run.t))
    np.savez_compressed(path, **arrays)


if __name__ == "__main__":
    record(sys.argv[2])
