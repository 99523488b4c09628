"""Monte Carlo campaigns of servo episodes on a process pool, one CSV row per episode.

A sweep is ``episodes`` independent episodes, each :func:`servo.episode.run_episode` on
its own :class:`plant.sim.HandEyeSim` in a worker process. Episode ``i`` draws every
random choice from ``numpy.random.default_rng([seed, i])`` (:func:`episode_params`), so
its parameters and its result depend on the sweep seed and ``i`` only, never on the
number of workers or the order in which they finish.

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
    Gaussian feature noise, sigma U(0, 0.5) px.

Faults: ``faults`` is a list of spec strings handed, in each worker and for each
episode, to ``servo.faults.parse_faults(list[str]) -> list``.
A fault object has ``before_frame(k, sim)``, ``corrupt(k, raw, rng) -> raw`` with raw the
(2, 4) pixel features, and ``describe() -> dict``; the loop's seeded generator is the
episode's, so faults are reproducible too.

Files in ``out``: ``sweep.json`` (the sweep's settings; a rerun must match them),
``episodes.csv`` (:data:`COLUMNS`; a row is appended and flushed as each episode
finishes, so a killed sweep keeps every finished row; a rerun skips the episode ids
already there and, once all are done, rewrites the table sorted by id),
``summary.json`` and the plots of :func:`plot_summary`. Only ``wall_time_s`` and
``realtime_factor`` differ between two runs of the same sweep.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from pathlib import Path

import numpy as np

from calibration.maps import PAPER_REGION_DEG
from calibration.perception import SUPERSAMPLE, WINDOW_FACTOR
from plant.geometry import Geometry
from plant.kinematics import forward
from servo.episode import EpisodeSpec, run_episode
from servo.faults import parse_faults
from servo.gaze import CameraTurn
from servo.laws import parse_miscalibration
from servo.loop import LoopConfig
from servo.runner import local_pool, run_each
from servo.scenarios import SCENARIOS, Scenario, check_in_view

__all__ = ["VARY", "COLUMNS", "TIMING_COLUMNS", "SweepError", "episode_params", "run_sweep",
           "load_table", "summarise", "plot_summary"]

VARY = ("pair", "law", "miscalibration", "camera_turn", "noise")

#: Columns of episodes.csv: id and seed, the drawn parameters (mm, deg), the metrics.
COLUMNS = ("episode", "seed", "law", "start_j0_deg", "start_j1_deg", "start_j2_deg",
           "target_x_mm", "target_y_mm", "target_z_mm", "miscalibrate", "camera_turn_amp_deg",
           "camera_turn_freq_hz", "noise_px", "faults", "render", "supersample", "max_time_s",
           "converged", "stop_reason", "stop_detail", "final_error_mm", "final_image_error_px",
           "final_image_error_true_px", "time_to_converge_s", "sim_time_s", "steps",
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


def episode_params(i: int, seed: int, vary: Sequence[str], geometry=None) -> dict:
    """The random choices of episode ``i`` of a sweep seeded ``seed`` (SI units).

    Returns a dict: ``seed`` (the episode's own seed, for the loop's noise and faults),
    ``scenario`` (:class:`servo.scenarios.Scenario`), ``law``, ``miscalibrate`` (list of
    ``KEY=VALUE`` strings), ``camera_turn`` (``"AMP,FREQ"`` or None), ``noise_px``.
    """
    g = geometry or Geometry()
    rng = np.random.default_rng([int(seed), int(i)])
    p = {"seed": int(rng.integers(2**31 - 1)), "law": "lvs", "miscalibrate": [],
         "camera_turn": None, "noise_px": 0.0}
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
        p["noise_px"] = round(float(rng.uniform(0, 0.5)), 4)
    return p


def _faults(specs: Sequence[str]) -> list:
    """Fault objects from spec strings through ``servo.faults.parse_faults``."""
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


def _run_one(i: int, settings: dict) -> dict:
    """Worker: episode ``i`` of the sweep; returns its CSV row (strings)."""
    g = Geometry().with_overrides(settings.get("set", []))
    p = episode_params(i, settings["seed"], settings["vary"], g)
    sc = p["scenario"]
    row = {"episode": i, "seed": p["seed"], "law": p["law"],
           **{f"start_j{k}_deg": round(math.degrees(v), 6) for k, v in enumerate(sc.start_joints)},
           **{f"target_{a}_mm": round(v * 1e3, 6) for a, v in zip("xyz", sc.target, strict=True)},
           "miscalibrate": ";".join(p["miscalibrate"]),
           "camera_turn_amp_deg": float(p["camera_turn"].split(",")[0]) if p["camera_turn"] else 0.0,
           "camera_turn_freq_hz": float(p["camera_turn"].split(",")[1]) if p["camera_turn"] else 0.0,
           "noise_px": p["noise_px"], "faults": ";".join(settings["faults"]),
           "render": settings["render"], "supersample": settings["supersample"],
           "max_time_s": settings["max_time_s"], "latency_frames": settings["latency_frames"],
           "error": ""}
    try:
        spec = EpisodeSpec(
            geometry=g, scenario=sc, law=p["law"],
            miscalibration=parse_miscalibration(p["miscalibrate"]),
            camera_turn=CameraTurn.parse(p["camera_turn"]) if p["camera_turn"] else None,
            render=settings["render"], supersample=settings["supersample"],
            window_factor=settings["window_factor"],
            loop=LoopConfig(max_time_s=settings["max_time_s"], noise_px=p["noise_px"], seed=p["seed"],
                            latency_frames=settings["latency_frames"],
                            resume_on_reappear=settings["resume_on_reappear"]),
            faults=_faults(settings["faults"]))
        m = run_episode(spec).metrics
        row.update({k: m.get(k) for k in COLUMNS if k in m})
    except Exception as exc:  # one bad episode is a row, not the end of the sweep
        row.update(converged=False, stop_reason="error", error=" ".join(str(exc).split())[:300]
                   or type(exc).__name__)
    return {k: _fmt(row.get(k)) for k in COLUMNS}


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
    for r in rows[1:]:
        if len(r) == len(COLUMNS) and r[0].isdigit():
            out.append(dict(zip(COLUMNS, r, strict=True)))
    return out


def _write_table(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def run_sweep(out: str | Path, episodes: int = 100, workers: int | None = None, seed: int = 0,
              vary: Sequence[str] = ("pair",), faults: Sequence[str] = (), max_time_s: float = 20.0,
              render: str = "windows", supersample: int = SUPERSAMPLE, window_factor: float = WINDOW_FACTOR,
              overrides: Sequence[str] = (), start_method: str = "spawn", latency_frames: int = 0,
              resume_on_reappear: bool = False,
              progress: Callable[[int, int, dict], None] | None = None,
              executor: Executor | None = None) -> dict:
    """Run (or resume) a sweep in ``out``; return :func:`summarise` of the full table.

    Parameters
    ----------
    out : folder of sweep.json, episodes.csv, summary.json and the plots.
    episodes : number of episodes, ids 0 .. episodes - 1.
    workers : processes (default ``os.cpu_count()``); 1 runs in this process.
    seed : the sweep seed.
    vary : subset of :data:`VARY`.
    faults : fault spec strings for ``servo.faults.parse_faults``.
    max_time_s, render, supersample, window_factor : the episodes' loop and cameras.
    overrides : geometry ``KEY=VALUE`` overrides of the true system.
    latency_frames, resume_on_reappear : as ``lvs servo``'s options, for every episode.
    start_method : "spawn" or "fork".
    progress : called ``(done, total, row)`` after each finished episode.
    executor : where the episodes run instead of a local pool of ``workers`` processes: any
        :class:`concurrent.futures.Executor` (e.g. a Dask ``Client.get_executor()``); see
        :func:`servo.runner.run_each`.
    """
    bad = [v for v in vary if v not in VARY]
    if bad:
        raise SweepError(f"--vary {','.join(bad)}: unknown; choose from {', '.join(VARY)}")
    for name, value in (("--episodes", episodes), ("--workers", workers)):
        if value is not None and value < 1:
            raise SweepError(f"{name} {value}: must be at least 1")
    _faults(faults)  # fail before any work if the faults do not parse
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = {"seed": int(seed), "vary": sorted(set(vary)), "faults": list(faults),
                "max_time_s": float(max_time_s), "render": render, "supersample": int(supersample),
                "window_factor": float(window_factor), "set": list(overrides),
                "latency_frames": int(latency_frames), "resume_on_reappear": bool(resume_on_reappear)}
    cfg = out / "sweep.json"
    if cfg.exists():
        old = json.loads(cfg.read_text())
        if old.get("settings") != settings:
            raise SweepError(f"{out} holds a sweep with other settings ({json.dumps(old.get('settings'))}); "
                             "rerun with the same options or use another --out")
    cfg.write_text(json.dumps({"settings": settings, "episodes": int(episodes)}, indent=1))
    table = out / "episodes.csv"
    rows = load_table(table)
    _write_table(table, rows)  # drop a cut last line before appending
    done = {int(r["episode"]) for r in rows}
    todo = [i for i in range(episodes) if i not in done]
    workers = workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    with open(table, "a", newline="") as fh:
        writer = csv.DictWriter(fh, COLUMNS)

        def keep(row: dict) -> None:
            writer.writerow(row)
            fh.flush()
            rows.append(row)
            if progress:
                progress(len(rows), episodes, row)

        if executor is not None:
            for _, row in run_each(_run_one, todo, settings, executor=executor):
                keep(row)
        else:
            with local_pool(min(workers, len(todo)), start_method) as pool:
                for _, row in run_each(_run_one, todo, settings, executor=pool):
                    keep(row)
    wall = time.perf_counter() - t0
    rows = [r for r in rows if int(r["episode"]) < episodes]
    if len({r["episode"] for r in rows}) == episodes:
        rows.sort(key=lambda r: int(r["episode"]))
        _write_table(table, rows)
    summary = summarise(rows)
    summary.update(wall_time_s=round(wall, 3), episodes_run=len(todo), workers=workers)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot_summary(rows, out)
    return summary


def _floats(rows: list[dict], key: str) -> np.ndarray:
    return np.array([float(r[key]) for r in rows if r[key] != ""], dtype=float)


def summarise(rows: list[dict]) -> dict:
    """Success rate, final error and time-to-converge statistics of a table, per law too."""
    def stats(rs: list[dict]) -> dict:
        e, t = _floats(rs, "final_error_mm"), _floats([r for r in rs if r["converged"] == "1"],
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


def plot_summary(rows: list[dict], out: str | Path) -> list[Path]:
    """success_rate.png, final_error.png, time_to_converge.png (per law); return the paths."""
    if not rows:
        return []
    import matplotlib  # matplotlib.pyplot: 0.6-1.5 s to import (-X importtime)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    laws = sorted({r["law"] for r in rows})
    paths = []
    fig, ax = plt.subplots(figsize=(4, 3))
    rates = [np.mean([r["converged"] == "1" for r in rows if r["law"] == law]) for law in laws]
    ax.bar(laws, rates)
    ax.set_ylim(0, 1)
    ax.set_ylabel("success rate (converged)")
    ax.set_title(f"{len(rows)} episodes")
    paths.append(out / "success_rate.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    for key, name, xlabel, log in (("final_error_mm", "final_error.png", "final 3-D error [mm]", True),
                                   ("time_to_converge_s", "time_to_converge.png",
                                    "time to converge [s] (converged episodes)", False)):
        fig, ax = plt.subplots(figsize=(5, 3))
        for law in laws:
            rs = [r for r in rows
                  if r["law"] == law and (key != "time_to_converge_s" or r["converged"] == "1")]
            a = _floats(rs, key)
            if log:
                a = np.log10(np.maximum(a, 1e-4))
            if a.size:
                ax.hist(a, bins=30, alpha=0.6, label=f"{law} ({a.size})")
        ax.set_xlabel(("log10 " if log else "") + xlabel)
        ax.set_ylabel("episodes")
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
        paths.append(out / name)
        fig.tight_layout()
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    return paths
