"""Monte Carlo campaigns of servo episodes on a process pool or a Dask cluster, one CSV row each.

A sweep is ``episodes`` independent episodes, each :func:`lvs.servo.episode.run_episode` on
its own :class:`lvs.plant.sim.HandEyeSim` in a worker process. Episode ``i`` draws every
random choice from ``numpy.random.default_rng([seed, i])`` (:func:`episode_params`), so
its parameters and its result depend on the sweep seed and ``i`` only, never on the
engine, the number of workers or the order in which they finish. The episodes go out in
batches (:func:`batch_size`) through :func:`lvs.studies.runner.run_each` to the executor of
``engine`` (:func:`lvs.studies.runner.open_executor`: a local process pool, or a Dask cluster,
local on 127.0.0.1 or at ``scheduler``); this process writes each batch's rows as it
arrives. A batch lost with its worker is rerun by Dask; a row whose episode is already in
the table is not written again.

Fixed choices for every episode (recorded in sweep.json and in each row; a resume with
another value is refused, naming the option): ``map`` (L-VS's map file, its SHA-256 too),
``gain``, ``law`` (when not drawn), ``tol_px``, ``resolution``, ``camera_turn`` (when not
drawn), ``render``, ``supersample``, ``max_time_s``, ``latency_frames``, the faults and
geometry overrides.

What varies (``vary``; the rest stays at the ``lvs servo`` defaults):

``pair``
    Start and target joints each uniform over the paper's fitting region in the level
    plane (j0 = 0, 20 <= j1 <= 60 deg, 60 <= j2 <= 100 deg); the target point is the
    hand at the target joints. Redrawn (same generator) until start and target are
    both at least 15 px inside both images when the cameras centre them
    (``lvs servo``'s check) and at least 30 mm apart. Without ``pair``: paper-1.
``law``
    ``lvs`` or ``cvs`` with equal probability.
``miscalibration``
    What C-VS believes wrongly: baseline and focal length each off by U(-10, 10) %,
    head position off by U(-10, 10) mm on each axis (L-VS ignores it).
``camera_turn``
    In-phase pan disturbance, amplitude U(0, 5) deg, frequency U(0.2, 1) Hz.
``noise``
    Gaussian feature noise, sigma U(0, NOISE_MAX_PX) px (1 px: a real camera's centres under
    poor light).

Faults: ``faults`` is a list of spec strings handed, in each worker and for each
episode, to ``lvs.runtime.faults.parse_faults(list[str]) -> list``.
A fault object has ``before_frame(k, sim)``, ``corrupt(k, raw, rng) -> raw`` with raw the
(2, 4) pixel features, and ``describe() -> dict``; the loop's seeded generator is the
episode's, so faults are reproducible too.

Files in ``out``: ``sweep.json`` (the sweep's settings; a rerun must match them),
``episodes.csv`` (:data:`COLUMNS`; a row is appended and flushed as each episode
finishes, so a killed sweep keeps every finished row; a rerun skips the episode ids
already there and, once all are done, rewrites the table sorted by id),
``summary.json`` and the plots of :func:`lvs.studies.sweep_plots.plot_summary`. Only
``wall_time_s`` and ``realtime_factor`` differ between two runs of the same sweep.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from pathlib import Path

import numpy as np

from lvs.calibration.maps import PAPER_REGION_DEG, load_map
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.model.markers import Markers
from lvs.plant.factory import PlantSpec
from lvs.runtime.faults import parse_faults
from lvs.runtime.readout import SUPERSAMPLE, WINDOW_FACTOR
from lvs.servo.episode import EpisodeSpec, parse_model, run_episode
from lvs.servo.gaze import CameraTurn
from lvs.servo.laws import parse_miscalibration
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS, Scenario, check_in_view
from lvs.servo.stop import TOL_PX
from lvs.servo.task import LAMBDA
from lvs.studies.runner import check_engine, open_executor, run_each
from lvs.studies.sweep_plots import column_floats, plot_summary

__all__ = ["VARY", "COLUMNS", "TIMING_COLUMNS", "OPTION_OF", "SweepError", "episode_params",
           "episode_spec", "batch_size", "run_sweep", "load_table", "summarise"]

#: Largest feature noise sigma ``--vary noise`` draws [px].
NOISE_MAX_PX = 1.0

VARY = ("pair", "law", "miscalibration", "camera_turn", "noise")

#: Columns of episodes.csv: id and seed, the drawn parameters (mm, deg), the metrics.
COLUMNS = ("episode", "seed", "law", "start_j0_deg", "start_j1_deg", "start_j2_deg",
           "target_x_mm", "target_y_mm", "target_z_mm", "miscalibrate", "camera_turn", "camera_turn_amp_deg",
           "camera_turn_freq_hz", "noise_px", "faults", "map", "gain", "tol_px", "resolution",
           "render", "supersample", "max_time_s",
           "converged", "stop_reason", "stop_detail", "final_error_mm", "final_image_error_px",
           "final_image_error_true_px", "final_image_error_raw_px", "settled_image_error_px",
           "converge_tolerance_px", "time_to_converge_s", "sim_time_s", "steps",
           "joint_path_deviation_deg", "hand_path_length_mm", "latency_frames",
           "command_finite", "command_within_limit", "joints_within_limits",
           "joint_speed_after_stop_rad_s", "wall_time_s", "realtime_factor", "error")
#: The only columns that differ between two runs of one sweep.
TIMING_COLUMNS = ("wall_time_s", "realtime_factor")



class SweepError(ValueError):
    """A sweep that cannot run as asked (bad option, settings that differ from the folder's)."""


def _pair(g, rng: np.random.Generator, tries: int = 200):
    """A random reachable, in-view start/target pair (see the module docstring)."""
    for _ in range(tries):
        (a1, b1), (a2, b2) = PAPER_REGION_DEG["j1"], PAPER_REGION_DEG["j2"]
        js, jt = (np.radians(np.r_[0.0, rng.uniform(a1, b1), rng.uniform(a2, b2)]) for _ in range(2))
        sc = Scenario("random", js, forward(jt, g.Lu, g.Lf))
        if np.linalg.norm(forward(js, g.Lu, g.Lf) - sc.target) < 0.03:
            continue
        try:
            check_in_view(g, sc)
        except ValueError:
            continue
        return sc
    raise SweepError(f"no in-view start/target pair found in {tries} draws; check the geometry")


def episode_params(i: int, seed: int, vary: Sequence[str], geometry=None, law: str = "lvs",
                   camera_turn: str | None = None) -> dict:
    """The random choices of episode ``i`` of a sweep seeded ``seed`` (SI units).

    Returns a dict: ``seed`` (the episode's own seed, for the loop's noise and faults),
    ``scenario`` (:class:`lvs.servo.scenarios.Scenario`), ``law``, ``miscalibrate`` (list of
    ``KEY=VALUE`` strings), ``camera_turn`` (``"AMP,FREQ[,PHASE]"`` or None), ``noise_px``.
    ``law`` and ``camera_turn`` are the fixed values used when they are not in ``vary``.
    """

    g = geometry or Geometry()
    rng = np.random.default_rng([int(seed), int(i)])
    p = {"seed": int(rng.integers(2**31 - 1)), "law": law, "miscalibrate": [],
         "camera_turn": camera_turn, "noise_px": 0.0}
    p["scenario"] = _pair(g, rng) if "pair" in vary else SCENARIOS["paper-1"](g)
    if "law" in vary:
        p["law"] = "cvs" if rng.random() < 0.5 else "lvs"
    if "miscalibration" in vary:
        d = rng.uniform(-10, 10, 5)
        p["miscalibrate"] = [f"baseline_pct={d[0]:.3f}", f"focal_pct={d[1]:.3f}",
                             f"camera_position_mm={d[2]:.3f},{d[3]:.3f},{d[4]:.3f}"]
    if "camera_turn" in vary:
        p["camera_turn"] = f"{rng.uniform(0, 5):.4f},{rng.uniform(0.2, 1.0):.4f}"
    if "noise" in vary:
        p["noise_px"] = round(float(rng.uniform(0, NOISE_MAX_PX)), 4)
    return p


def _faults(specs: Sequence[str]) -> list:
    """Fault objects from spec strings through ``lvs.runtime.faults.parse_faults``."""
    if not specs:
        return []
    return list(parse_faults(list(specs)))


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    if isinstance(x, bool):
        return "1" if x else "0"
    if isinstance(x, float):
        return f"{x:.9g}"
    return str(x)


def _geometry(settings: dict):
    """The sweep's true geometry: the defaults with ``--set`` and ``--resolution``."""
    res = settings.get("resolution")
    return _geometry_of(tuple(settings.get("set", [])) + ((f"resolution={res}",) if res else ()))


@functools.lru_cache(maxsize=8)
def _geometry_of(overrides: tuple[str, ...]) -> Geometry:
    """:func:`_geometry` of the overrides, built once (every episode of a sweep shares it)."""
    return Geometry().with_overrides(list(overrides))


_MAPS: dict[str, object] = {}  # a worker loads each map file once


def episode_spec(i: int, settings: dict):
    """Episode ``i`` of a sweep with ``settings`` (as in sweep.json) -> (EpisodeSpec, params).

    ``params`` is :func:`episode_params`'s dict. Everything the episode runs with is in the
    spec; the CSV row is written from it.
    """

    g = _geometry(settings)
    p = episode_params(i, settings["seed"], settings["vary"], g, law=settings.get("law", "lvs"),
                       camera_turn=settings.get("camera_turn"))
    path = settings.get("map")
    if path and path not in _MAPS:
        _MAPS[path] = load_map(path)
    p["miscalibrate"] = p["miscalibrate"] + list(settings.get("miscalibrate") or [])
    model, model_camera = parse_model(g, settings.get("model_set") or [])  # the controller's model
    spec = EpisodeSpec(
        geometry=g, scenario=p["scenario"], law=p["law"], map=_MAPS[path] if path else None,
        model=model, model_camera=model_camera,
        miscalibration=parse_miscalibration(p["miscalibrate"]),
        camera_turn=CameraTurn.parse(p["camera_turn"]) if p["camera_turn"] else None,
        render=settings["render"], supersample=settings["supersample"],
        window_factor=settings["window_factor"], lambda_=settings.get("gain", LAMBDA),
        loop=LoopConfig(max_time_s=settings["max_time_s"], tol_px=settings.get("tol_px", TOL_PX),
                        noise_px=p["noise_px"], seed=p["seed"],
                        latency_frames=settings["latency_frames"],
                        resume_on_reappear=settings["resume_on_reappear"]),
        faults=_faults(settings["faults"]),
        plant=PlantSpec(**settings["plant"]) if isinstance(settings.get("plant"), dict) else None,
        markers=Markers.from_dict(settings["markers"]) if settings.get("markers") else None)
    return spec, p


def _row_head(spec, p: dict, settings: dict) -> dict:
    """The columns of a row that the episode's spec and draws give (before it runs)."""
    sc, turn = spec.scenario, spec.camera_turn
    return {
            "seed": spec.loop.seed, "law": spec.law,
            **{f"start_j{k}_deg": round(math.degrees(v), 6) for k, v in enumerate(sc.start_joints)},
            **{f"target_{a}_mm": round(v * 1e3, 6) for a, v in zip("xyz", sc.target, strict=True)},
            "miscalibrate": ";".join(p["miscalibrate"]),
            "camera_turn": p["camera_turn"] or "",
            "camera_turn_amp_deg": turn.amp_deg if turn else 0.0,
            "camera_turn_freq_hz": turn.freq_hz if turn else 0.0,
            "noise_px": spec.loop.noise_px, "faults": ";".join(settings["faults"]),
            "map": settings.get("map") or "", "gain": spec.lambda_, "tol_px": spec.loop.tol_px,
            "resolution": "x".join(str(n) for n in spec.geometry.resolution),
            "render": spec.render, "supersample": spec.supersample,
            "max_time_s": spec.loop.max_time_s, "latency_frames": spec.loop.latency_frames}


def _run_one(i: int, settings: dict) -> dict:
    """Worker: episode ``i`` of the sweep; returns its CSV row (strings)."""

    row = {"episode": i, "error": ""}
    try:
        spec, p = episode_spec(i, settings)
        row.update(_row_head(spec, p, settings))
        ep = run_episode(spec)
        m = ep.metrics
        if settings.get("paths"):  # the true hand path, for comparisons between sweeps
            np.save(Path(settings["paths"]) / f"{i}.npy", ep.log.truth_hand)
        row.update({k: m.get(k) for k in COLUMNS if k in m})
    except Exception as exc:  # one bad episode is a row, not the end of the sweep
        row.update(converged=False, stop_reason="error", error=" ".join(str(exc).split())[:300]
                   or type(exc).__name__)
    return {k: _fmt(row.get(k)) for k in COLUMNS}


def _run_batch(ids: Sequence[int], settings: dict) -> list[dict]:
    """Worker: the episodes ``ids`` one after the other (on the kinematic plant: as batches of
    the loop, :mod:`lvs.studies.sweep_kinematic`); their CSV rows."""
    if settings.get("plant", "sim") != "kinematic":
        return [_run_one(i, settings) for i in ids]
    from lvs.studies.sweep_kinematic import run_kinematic_episodes  # a worker's import

    rows, ready = {}, []
    for i in ids:
        rows[i] = {"episode": i, "error": ""}
        try:
            spec, p = episode_spec(i, settings)
            rows[i].update(_row_head(spec, p, settings), render="kinematic", supersample=None)
            ready.append((i, spec, p))
        except Exception as exc:  # one bad episode is a row, not the end of the sweep
            rows[i].update(converged=False, stop_reason="error",
                           error=" ".join(str(exc).split())[:300] or type(exc).__name__)
    for (i, _, _), m in zip(ready, run_kinematic_episodes(ready, settings.get("batch_loop", True)),
                            strict=True):
        rows[i].update({k: m.get(k) for k in COLUMNS if k in m})
    return [{k: _fmt(rows[i].get(k)) for k in COLUMNS} for i in ids]


def load_table(path: str | Path) -> list[dict]:
    """Rows of an episodes.csv (strings), dropping a last line cut by a kill."""
    path = Path(path)
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(rows[0]) != COLUMNS:
        raise SweepError(f"{path}: not an episodes table of this version (header differs); "
                         "use another --out")
    out = []
    for k, r in enumerate(rows[1:], start=2):
        if len(r) == len(COLUMNS) and r[0].isdigit():
            row = dict(zip(COLUMNS, r, strict=True))
            _check_row(row, f"{path}: line {k}")
            out.append(row)
        elif k < len(rows):  # only the last line may be cut (by a kill while it was written)
            raise SweepError(f"{path}: line {k} has {len(r)} fields, expected {len(COLUMNS)}; "
                             "the table is damaged: use another --out")
    return out


#: Columns of episodes.csv that hold a number or nothing.
_NUMERIC = tuple(c for c in COLUMNS if c.endswith(("_deg", "_mm", "_px", "_s", "_hz", "_rad_s"))
                 or c in ("seed", "gain", "supersample", "steps", "latency_frames", "realtime_factor"))


def _check_row(row: dict, where: str) -> None:
    """A row of episodes.csv: booleans 0/1, numbers finite or empty, a known stop reason."""
    for c in ("converged", "command_finite", "command_within_limit", "joints_within_limits"):
        if row[c] not in ("0", "1", ""):
            raise SweepError(f"{where}: {c} is {row[c]!r}, expected 0 or 1")
    for c in _NUMERIC:
        if row[c]:
            try:
                ok = math.isfinite(float(row[c]))
            except ValueError:
                ok = False
            if not ok:
                raise SweepError(f"{where}: {c} is {row[c]!r}, expected a finite number or nothing")


def _write_table(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


#: The option of ``lvs sweep`` behind each key of the settings in sweep.json.
OPTION_OF = {"seed": "--seed", "vary": "--vary", "faults": "--faults", "max_time_s": "--max-time",
             "render": "--render", "supersample": "--supersample", "window_factor": "window_factor",
             "set": "--set", "latency_frames": "--latency-frames",
             "resume_on_reappear": "--resume-on-reappear", "map": "--map", "map_sha256": "--map",
             "gain": "--gain", "law": "--law", "tol_px": "--tol-px", "resolution": "--resolution",
             "camera_turn": "--camera-turn", "model_set": "model_set", "miscalibrate": "miscalibrate",
             "paths": "paths"}


def _check_settings(settings: dict, vary: Sequence[str], episodes: int, workers: int | None,
                    batch: int | None) -> None:
    """Refuse bad options with one line naming the option, before any work."""

    bad = [v for v in vary if v not in VARY]
    if bad:
        raise SweepError(f"--vary {','.join(bad)}: unknown; choose from {', '.join(VARY)}")
    for name, value in (("--episodes", episodes), ("--workers", workers), ("--batch", batch)):
        if value is not None and value < 1:
            raise SweepError(f"{name} {value}: must be at least 1")
    for name, value, lo, hi in (("--gain", settings["gain"], 1e-3, 100),
                                ("--tol-px", settings["tol_px"], 1e-4, 100),
                                ("--max-time", settings["max_time_s"], 0.1, 3600)):
        if not (math.isfinite(value) and lo <= value <= hi):
            raise SweepError(f"{name} {value}: must be between {lo:g} and {hi:g}")
    if settings["law"] not in ("lvs", "cvs"):
        raise SweepError(f"--law {settings['law']}: choose lvs or cvs")
    if settings["render"] not in ("windows", "full"):
        raise SweepError(f"--render {settings['render']}: choose windows or full")
    if "law" in vary and settings["law"] != "lvs":
        raise SweepError("--law with --vary law: the law is either fixed or drawn; drop one")
    if settings["camera_turn"] is not None:
        if "camera_turn" in vary:
            raise SweepError("--camera-turn with --vary camera_turn: the turn is either fixed or "
                             "drawn; drop one")
        CameraTurn.parse(settings["camera_turn"])
    if settings["resolution"] is not None:
        try:
            _geometry(settings)
        except ValueError:
            raise SweepError(f"--resolution {settings['resolution']}: expected WxH, 16 to 4096 pixels "
                             "a side, for example 640x480") from None
    if settings["map"]:
            load_map(settings["map"])  # raises MapError (a ValueError) naming the problem
    _faults(settings["faults"])  # fail before any work if the faults do not parse
    parse_model(_geometry(settings), settings["model_set"] or [])
    parse_miscalibration(settings["miscalibrate"] or [])
    try:  # a sweep whose first episode cannot start (e.g. an image too small) would only fail
        episode_spec(0, settings)
    except ValueError as exc:
        given = " ".join([f"--resolution {settings['resolution']}"] * bool(settings["resolution"])
                         + [f"--set {o}" for o in settings["set"]])
        raise SweepError(f"episode 0 cannot start{' with ' + given if given else ''}: "
                         f"{' '.join(str(exc).split())}") from None


def _refuse_other_settings(out: Path, old: dict, new: dict) -> None:
    """One line naming the first option that differs from the sweep in ``out``."""
    for key in new:
        if old.get(key) != new[key]:
            name = OPTION_OF.get(key, key)
            def show(v):
                return "the default" if v is None else json.dumps(v)
            what = "the map file changed" if key == "map_sha256" else \
                f"{show(new[key])} here, {show(old.get(key))} in the sweep on disk"
            raise SweepError(f"{name} differs from the sweep in {out} ({what}); rerun with the same "
                             "options or use another --out")


def batch_size(episodes: int, workers: int, task_overhead_s: float = 0.03, episode_s: float = 2.0,
               share: float = 0.02, max_tasks: int = 10_000) -> int:
    """Episodes per task: the fewest that keep the engine's overhead below ``share`` of the work.

    ``task_overhead_s / (b * episode_s) <= share``; the defaults are a no-op task's round trip
    through a local Dask cluster (the dearer engine) and an episode's cost, as measured once
    (docs/decisions.md), and no more than ``max_tasks`` tasks in all
    (a scheduler's memory and bookkeeping grow with the number of tasks), but no more than
    ``episodes / (4 workers)`` so that every worker gets several tasks.
    """
    need = max(math.ceil(task_overhead_s / (share * episode_s)), math.ceil(episodes / max_tasks))
    return max(1, min(need, episodes // (4 * max(1, workers)) or 1))


def _kinematic_batch(episodes: int, workers: int, most: int = 2500) -> int:
    """Episodes per task on the kinematic plant: each task one batch of the loop, several tasks
    per worker, at most ``most`` episodes (the batch's log in memory)."""
    return max(1, min(most, math.ceil(episodes / (4 * max(1, workers)))))


def run_sweep(out: str | Path, episodes: int = 100, workers: int | None = None, seed: int = 0,
              vary: Sequence[str] = ("pair",), faults: Sequence[str] = (), max_time_s: float = 20.0,
              render: str = "windows", supersample: int = SUPERSAMPLE, window_factor: float = WINDOW_FACTOR,
              overrides: Sequence[str] = (), start_method: str = "spawn", latency_frames: int = 0,
              resume_on_reappear: bool = False, map_path: str | None = None, gain: float = LAMBDA,
              law: str | None = None, tol_px: float = TOL_PX, resolution: str | None = None,
              camera_turn: str | None = None, engine: str = "pool", scheduler: str | None = None,
              batch: int | None = None, executor: Executor | None = None,
              progress: Callable[[int, int, dict], None] | None = None, plant="sim",
              batch_loop: bool = True, model_set: Sequence[str] = (), miscalibrate: Sequence[str] = (),
              keep_paths: bool = False, plots: bool = True, markers=None) -> dict:
    """Run (or resume) a sweep in ``out``; return :func:`summarise` of the full table.

    Parameters
    ----------
    out : folder of sweep.json, episodes.csv, summary.json and the plots.
    episodes : number of episodes, ids 0 .. episodes - 1.
    workers : processes (default ``os.cpu_count()``); 1 runs in this process.
    seed : the sweep seed.
    vary : subset of :data:`VARY`.
    faults : fault spec strings for ``lvs.runtime.faults.parse_faults``.
    max_time_s, render, supersample, window_factor : the episodes' loop and cameras.
    overrides : geometry ``KEY=VALUE`` overrides of the true system.
    latency_frames, resume_on_reappear : as ``lvs servo``'s options, for every episode.
    map_path : L-VS map file (``lvs calibrate``); default the model-based map.
    gain : lambda [1/s]; tol_px : the convergence threshold [px]; resolution : ``WxH``.
    law : the fixed law when ``law`` is not in ``vary`` (default lvs).
    camera_turn : a fixed pan disturbance ``AMP_DEG,FREQ_HZ[,PHASE]`` for every episode.
    engine : "pool" (a local process pool of ``workers``) or "dask" (a Dask cluster: the one at
        ``scheduler``, or a local one of ``workers`` processes on loopback); the table is the
        same either way, but for the timing columns.
    batch : episodes per task (default :func:`batch_size` for the engine's workers).
    executor : an Executor to use instead of ``engine`` (e.g. a Dask ``Client.get_executor()``
        of the caller's); see :func:`lvs.studies.runner.run_each`.
    start_method : "spawn" or "fork".
    progress : called ``(done, total, row)`` after each finished episode.
    plant : "sim" (PyBullet, images), "kinematic" (:mod:`lvs.studies.sweep_kinematic`: a
        task's episodes as batches of the loop; ``batch_loop`` False runs them one by one, the
        same rows), or a :class:`lvs.plant.factory.PlantSpec` (``--plant``; ``sim`` and
        ``kinematic`` without ``--plant-arg`` are those two; any other plant runs each episode
        through :func:`lvs.servo.episode.run_episode`).
    markers : lvs.model.markers.Markers, optional
        What the trackers look for (``--markers``); default the plant's own.
    model_set : the model the controller is designed for, as edits of the true system
        (:func:`lvs.servo.episode.parse_model`; default calibrated).
    miscalibrate : ``--miscalibrate`` knobs of C-VS for every episode (after any drawn ones).
    keep_paths : save each episode's true hand path, shape (N, 3) [m], as ``paths/<id>.npy``.
    plots : draw :func:`lvs.studies.sweep_plots.plot_summary`'s figures.
    """
    out = Path(out)
    settings = {"seed": int(seed), "vary": sorted(set(vary)), "faults": list(faults),
                "max_time_s": float(max_time_s), "render": render, "supersample": int(supersample),
                "window_factor": float(window_factor), "set": list(overrides),
                "latency_frames": int(latency_frames), "resume_on_reappear": bool(resume_on_reappear),
                "map": os.fspath(map_path) if map_path else None, "map_sha256": None,
                "gain": float(gain), "law": law or "lvs", "tol_px": float(tol_px),
                "resolution": resolution, "camera_turn": camera_turn,
                # None when unused: a sweep on disk from before these keys still resumes
                "model_set": list(model_set) or None, "miscalibrate": list(miscalibrate) or None,
                "paths": os.fspath(Path(out) / "paths") if keep_paths else None}
    if isinstance(plant, PlantSpec) and plant.name in ("sim", "kinematic") and not plant.args:
        plant = plant.name  # the built-in plants, by name
    if isinstance(plant, PlantSpec):  # any other plant: each episode through run_episode
        settings["plant"] = plant.describe()
    elif plant != "sim":
        if plant != "kinematic":
            raise SweepError(f"--plant {plant}: choose sim or kinematic")
        if faults:
            raise SweepError("--faults: scene and feature faults need the simulator; drop them or "
                             "use --plant sim")
        settings["plant"] = plant
    if markers is not None:
        settings["markers"] = markers.to_dict()
    _check_settings(settings, vary, episodes, workers, batch)
    if executor is None:
        check_engine(engine, scheduler)
    if settings["map"]:
        settings["map_sha256"] = hashlib.sha256(Path(settings["map"]).read_bytes()).hexdigest()
    cfg = out / "sweep.json"
    if cfg.exists():
        _refuse_other_settings(out, json.loads(cfg.read_text()).get("settings", {}), settings)
    table = out / "episodes.csv"
    # a row of an episode that raised is a failure, not a result: it is run again
    rows = [r for r in load_table(table) if r["stop_reason"] != "error"]
    done = {int(r["episode"]) for r in rows}
    todo = [i for i in range(episodes) if i not in done]
    workers = workers or os.cpu_count() or 1
    sizer = _kinematic_batch if plant == "kinematic" else batch_size
    b = batch or sizer(len(todo), workers)
    tasks = [tuple(todo[j:j + b]) for j in range(0, len(todo), b)]
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:  # the engine first: one that cannot start writes nothing
        ex = executor if executor is not None or not tasks else \
            stack.enter_context(open_executor(engine, min(workers, len(tasks)), scheduler, start_method))
        out.mkdir(parents=True, exist_ok=True)
        if keep_paths:
            (out / "paths").mkdir(exist_ok=True)
        cfg.write_text(json.dumps({"settings": settings, "episodes": int(episodes)}, indent=1))
        _write_table(table, rows)  # drop a cut last line and the failed rows before appending
        fh = stack.enter_context(open(table, "a", newline=""))
        writer = csv.DictWriter(fh, COLUMNS)

        def keep(row: dict) -> None:
            if int(row["episode"]) in done:  # a task run twice (a lost worker's, resubmitted)
                return
            done.add(int(row["episode"]))
            writer.writerow(row)
            fh.flush()
            rows.append(row)
            if progress:
                progress(len(rows), episodes, row)

        if ex is not None and not batch:  # size the batches for the cluster's workers
            b = sizer(len(todo), getattr(ex, "workers", workers))
            tasks = [tuple(todo[j:j + b]) for j in range(0, len(todo), b)]
        task_settings = settings if batch_loop else {**settings, "batch_loop": False}
        for _, batch_rows in run_each(_run_batch, tasks, task_settings, executor=ex):
            for row in batch_rows:
                keep(row)
    wall = time.perf_counter() - t0
    rows = [r for r in rows if int(r["episode"]) < episodes]
    if len({r["episode"] for r in rows}) == episodes:
        rows.sort(key=lambda r: int(r["episode"]))
        _write_table(table, rows)
    summary = summarise(rows)
    failed = [r for r in rows if r["stop_reason"] == "error"]
    summary.update(wall_time_s=round(wall, 3), episodes_run=len(todo), workers=workers, batch=b,
                   failed=len(failed), first_failure=(f"episode {failed[0]['episode']}: {failed[0]['error']}"
                                                      if failed else None))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if plots:
        plot_summary(rows, out)
    return summary


def summarise(rows: list[dict]) -> dict:
    """Success rate, final error and time-to-converge statistics of a table, per law too."""
    def stats(rs: list[dict]) -> dict:
        e, t = column_floats(rs, "final_error_mm"), column_floats([r for r in rs if r["converged"] == "1"],
                                                      "time_to_converge_s")
        reasons: dict[str, int] = {}
        for r in rs:
            reasons[r["stop_reason"]] = reasons.get(r["stop_reason"], 0) + 1

        def q(a: np.ndarray, p: float) -> float | None:
            return round(float(np.percentile(a, p)), 6) if a.size else None
        return {"episodes": len(rs),
                "success_rate": round(sum(r["converged"] == "1" for r in rs) / len(rs), 6) if rs else None,
                "stop_reasons": reasons, "final_error_mm_median": q(e, 50), "final_error_mm_p90": q(e, 90),
                "time_to_converge_s_median": q(t, 50)}
    out = {"all": stats(rows)}
    for law in sorted({r["law"] for r in rows}):
        out[law] = stats([r for r in rows if r["law"] == law])
    return out
