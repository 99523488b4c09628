"""The episodes of a sweep on the kinematic plant (``lvs sweep --plant kinematic``), in batches.

Each task's episodes are the sweep's own (:func:`lvs.studies.sweep.episode_spec`: the same
draws, scenario, law, gain, stop rules and seed), closed by :class:`lvs.servo.loop.ServoLoop`
on a :class:`lvs.plant.kinematic.KinematicPlant` (pinhole model cameras reporting the exact
marker centres, the episode's feature noise drawn on the plant from the episode's seed) with
:class:`lvs.runtime.perception.PointPerception`. The episodes that share a law, a camera turn
and a plane run as one batch of the loop; ``batch=False`` runs each alone (the same rows but
for the timing columns). The metrics are :func:`lvs.servo.episode.episode_metrics` of each
episode's part of the batch's log.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from types import SimpleNamespace

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.kinematics import forward
from lvs.plant.kinematic import KinematicPlant, head_start
from lvs.runtime.log import MemoryLog
from lvs.runtime.perception import PointPerception
from lvs.servo.episode import build_law, episode_metrics
from lvs.servo.gaze import CameraTurns, GazeControl, GazeOff, NeckGaze
from lvs.servo.loop import ServoLoop
from lvs.servo.task import ServoTask

__all__ = ["run_kinematic_episodes"]

#: The run log's fields the metrics read.
_FIELDS = ("t", "joint_velocity_cmd", "hand_raw", "hand_smooth", "target_raw", "target_smooth",
           "truth_joints", "truth_hand", "truth_target", "truth_hand_px", "truth_target_px")


def run_kinematic_episodes(episodes: Sequence[tuple], batch: bool = True) -> list[dict]:
    """Metrics of a sweep's episodes on the kinematic plant: ``episodes`` are ``(id, spec,
    params)`` (:func:`lvs.studies.sweep.episode_spec`'s); one dict each, in their order, the
    keys of :func:`lvs.servo.episode.episode_metrics`."""
    out: dict[int, dict] = {}
    groups: dict[tuple, list] = {}
    for i, spec, p in episodes:
        key = (spec.law, tuple(p["miscalibrate"]), spec.scenario.planar)
        groups.setdefault(key, []).append((i, spec, p))
    for members in groups.values():
        for part in ([members] if batch else [[m] for m in members]):
            for (i, _, _), metrics in zip(part, _run_group(part, batched=batch), strict=True):
                out[i] = metrics
    return [out[i] for i, _, _ in episodes]


def _run_group(members: list, batched: bool) -> list[dict]:
    """One loop over the episodes ``members`` ((id, spec, params) sharing law, turn and plane):
    a batch, or (``batched`` False, one member) the single episode's unbatched loop."""
    spec = members[0][1]
    g = spec.geometry
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    starts = np.array([m[1].scenario.start_joints for m in members], dtype=float)
    targets = np.array([m[1].scenario.target for m in members], dtype=float)
    heads = [head_start(g, forward(s, g.Lu, g.Lf), t, spec.neck)
             for s, t in zip(starts, targets, strict=True)]
    alpha, zeta = np.array([a for a, _ in heads]), np.array([z for _, z in heads])
    noise = np.array([m[1].loop.noise_px for m in members])
    seeds = [m[1].loop.seed for m in members]
    if not batched:
        starts, targets, alpha, zeta, seeds = starts[0], targets[0], alpha[0], float(zeta[0]), seeds[0]
        noise = float(noise[0])
    plant = KinematicPlant(g, camera, joints=starts, camera_angles=alpha, neck=zeta, target=targets,
                           noise_px=noise, seed=seeds)
    gaze = GazeControl(camera) if spec.gaze else GazeOff()
    if spec.neck:
        gaze = NeckGaze(gaze)
    task = ServoTask(build_law(spec, camera), lambda_=spec.lambda_, vmax=spec.vmax,
                     joint_lower=g.joint_lower, joint_upper=g.joint_upper, dt=plant.FRAME_DT)
    config = dataclasses.replace(spec.loop, planar=spec.scenario.planar, noise_px=0.0)
    log = MemoryLog(fields=_FIELDS)
    t0 = time.perf_counter()
    turns = [m[1].camera_turn for m in members]
    turn = turns[0] if not batched else CameraTurns(turns) if any(turns) else None
    loop = ServoLoop(plant, PointPerception(), task, gaze, config, log, turn=turn)
    outcomes = loop.run()
    wall = time.perf_counter() - t0
    if not batched:
        fields, outcomes = {f: [log.array(f)] for f in _FIELDS}, [outcomes]
        conv = [loop.rules.convergence]
    else:
        fields = {f: log.episodes(f, len(members)) for f in _FIELDS}
        conv = [SimpleNamespace(**o.convergence) for o in outcomes]
    rows = []
    for k, (_, spec_k, _) in enumerate(members):
        o = outcomes[k]
        o.wall_time_s = wall / len(members)  # the batch's wall time, shared
        run_log = SimpleNamespace(**{f: fields[f][k] for f in _FIELDS})
        rows.append(episode_metrics(run_log, o, spec_k, conv[k]))
    return rows


