"""Learning over episodes: L-VS that learns its R while it servoes, episode after episode.

:class:`lvs.servo.laws.OnlineLVS` is eq (7) with R taken, every control period, from a
:class:`lvs.calibration.online.OnlineForwardMap` that it feeds with the period's joint readings
and ``e_V``; the loop around it does not change (any loop that calls ``error`` and
``control`` of a law, and ``reset`` between episodes). The learned map is carried from one
episode to the next by keeping the same object.

:func:`learn_episodes` runs successive episodes between random start and target joints of
the paper's region on the kinematic model (:func:`lvs.servo.simulate.simulate`: ideal joint
velocity tracking, exact features of the model cameras, gaze on), so that what it measures
is the learner, not the tracker, at a small part of a rendered episode's cost. It returns a
:class:`LearningRun` (``learning.csv``, its plot) and writes ``map.json`` after every episode.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lvs.calibration.maps import PAPER_REGION, CalibrationMap, row_relative
from lvs.calibration.online import ESTIMATORS, OnlineForwardMap, learned_map
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.servo.laws import OnlineLVS
from lvs.servo.task import LAMBDA

__all__ = ["random_pairs", "LearningRun", "learn_episodes", "fixed_map_episodes",
           "CSV_COLUMNS", "row_relative_error", "save_state", "load_state"]

#: learning.csv's columns (R entries row-major, rad/rad), one row per episode.
CSV_COLUMNS = (["episode", "converged", "stop_reason", "final_error_mm", "joint_path_deviation_deg",
                "updates", "refused"] + [f"R_{r}{c}" for r in range(3) for c in range(3)]
               + ["within_joint_limits"])


def row_relative_error(R: np.ndarray, R_ref: np.ndarray) -> float:
    """Largest ``|R - R_ref|`` of an entry over the largest ``|entry|`` of its row of R_ref,
    over the rows and columns R_ref uses (non-zero rows and columns)."""
    R, R_ref = np.asarray(R, dtype=float), np.asarray(R_ref, dtype=float)
    rows = np.flatnonzero(np.abs(R_ref).max(axis=1) > 0)
    cols = np.flatnonzero(np.abs(R_ref).max(axis=0) > 0)
    return float(row_relative(R[np.ix_(rows, cols)], R_ref[np.ix_(rows, cols)]).max())


def random_pairs(n: int, seed: int, region: np.ndarray = PAPER_REGION,
                 min_separation_deg: float = 10.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` (start, target) joint pairs drawn uniformly in ``region`` [rad], at least
    ``min_separation_deg`` apart (Euclidean, joint space); seeded."""
    rng = np.random.default_rng(seed)
    pairs = []
    while len(pairs) < n:
        a, b = rng.uniform(region[:, 0], region[:, 1], (2, 3))
        if math.degrees(float(np.linalg.norm(a - b))) >= min_separation_deg:
            pairs.append((a, b))
    return pairs


@dataclass
class LearningRun:
    """One row per episode of :func:`learn_episodes` (the columns of :data:`CSV_COLUMNS`).

    Attributes
    ----------
    rows : list of dict
    method : str
    resumed_after : int
        Episodes a resumed run took from the folder (0 for a fresh run).
    """

    rows: list[dict] = field(default_factory=list)
    method: str = "rls"
    resumed_after: int = 0

    @property
    def R(self) -> np.ndarray:
        """R after each episode, shape (n_episodes, 3, 3) [rad/rad]."""
        return np.array([[[r[f"R_{i}{j}"] for j in range(3)] for i in range(3)] for r in self.rows])

    def episodes_to(self, R_ref: np.ndarray, tol: float) -> int | None:
        """First episode (1-based) after which R stays within ``tol`` of ``R_ref``
        (:func:`row_relative_error`) to the end; None if it never does."""
        err = [row_relative_error(R, R_ref) for R in self.R]
        for k in range(len(err)):
            if all(e <= tol for e in err[k:]):
                return k + 1
        return None

    @classmethod
    def read_csv(cls, path: str | Path, method: str = "rls") -> LearningRun:
        """Inverse of the CSV :func:`learn_episodes` writes."""
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        out = []
        for r in rows:
            d = {k: float(v) for k, v in r.items() if k not in ("stop_reason", "converged",
                                                                  "within_joint_limits")}
            d.update(episode=int(d["episode"]), updates=int(d["updates"]), refused=int(d["refused"]),
                     stop_reason=r["stop_reason"], converged=r["converged"] == "True",
                     within_joint_limits=r["within_joint_limits"] == "True")
            out.append(d)
        return cls(out, method)

    def plot(self, out_dir: str | Path, R_ref: np.ndarray | None = None) -> Path:
        """``learning.png``: R's entries and the joint-path deviation against the episode."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import MaxNLocator

        ep = [r["episode"] for r in self.rows]
        R = self.R
        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
        for i in range(3):
            for j in range(3):
                if np.any(R[:, i, j] != 0):
                    line, = a.plot(ep, R[:, i, j], "o-", ms=3, label=f"R[j{i}, {'gtd'[j]}]")
                    if R_ref is not None:
                        a.axhline(R_ref[i, j], color=line.get_color(), ls=":", lw=1)
        a.set_xlabel("episode")
        a.set_ylabel("R entry [rad/rad]" + (" (dotted: reference)" if R_ref is not None else ""))
        a.set_title(f"R learned online ({self.method})")
        a.legend(fontsize=7)
        b.plot(ep, [r["joint_path_deviation_deg"] for r in self.rows], "o-", ms=3)
        b.set_xlabel("episode")
        b.set_ylabel("joint-path deviation [deg]")
        b.set_title("bow of each episode's joint path")
        for ax in (a, b):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # episodes are whole
        fig.tight_layout()
        path = Path(out_dir) / "learning.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return path


def _episode(task, g: Geometry, camera, a: np.ndarray, b: np.ndarray, max_time_s: float):
    from lvs.servo.gaze import GazeControl
    from lvs.servo.simulate import simulate
    return simulate(task, g, a, forward(b, g.Lu, g.Lf), camera, gaze=GazeControl(camera),
                    max_time=max_time_s)


def fixed_map_episodes(m: CalibrationMap, episodes: int, *, seed: int = 0,
                       geometry: Geometry | None = None, max_time_s: float = 20.0,
                       lambda_: float = LAMBDA, vmax: float = 1.0) -> list:
    """The pairs of :func:`learn_episodes` (same ``seed``) servoed with the fixed map ``m``:
    a list of :class:`lvs.servo.simulate.KinematicRun`, for comparing joint paths. The episodes
    run as one batch of the loop (each one's run is the one it runs alone); the learning
    episodes cannot, as each starts from the R the one before it learned."""
    from lvs.servo.laws import LinearVS
    from lvs.servo.task import ServoTask

    g = geometry or Geometry()
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    task = ServoTask(LinearVS(R=m.R[1:, :2], camera=camera, form=m.form), lambda_=lambda_, vmax=vmax,
                     joint_lower=g.joint_lower, joint_upper=g.joint_upper)
    pairs = random_pairs(episodes, seed)
    if not len(pairs):
        return []
    from lvs.servo.gaze import GazeControl
    from lvs.servo.simulate import simulate
    starts, ends = np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
    return simulate(task, g, starts, forward(ends, g.Lu, g.Lf), camera, gaze=GazeControl(camera),
                    max_time=max_time_s)


#: The learner's state after an episode, in ``learner.npz`` beside learning.csv: what a resumed
#: run needs to go on exactly as an uninterrupted one (plain arrays, no pickle).
_STATE = ("information", "dj_information", "_residual_sq", "_R")


def save_state(learner: OnlineForwardMap, path: Path, episode: int, settings: dict) -> None:
    """Write the learner's state after ``episode`` to ``path`` atomically."""
    import dataclasses
    import json

    model = {f"model_{k}": np.asarray(v) for k, v in dataclasses.asdict(learner.model).items()}
    h = learner._history
    arrays = {k: np.asarray(getattr(learner, k)) for k in _STATE}
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps({"episode": episode, "settings": settings,
                                                   "model": type(learner.model).__name__})),
                     midpoints=np.array(learner.midpoints).reshape(-1, 3),
                     history_j=np.array([j for j, _ in h]).reshape(-1, 3),
                     history_e=np.array([e for _, e in h]).reshape(-1, len(learner.cols)),
                     counts=np.array([learner.updates, learner.refused, int(learner.determined)]),
                     **arrays, **model)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def load_state(learner: OnlineForwardMap, path: Path, settings: dict) -> int:
    """Put the state of ``path`` into ``learner`` (built from the same start map); returns the
    episode it was saved after. Raises ValueError naming the file and the option that differs."""
    import json

    from lvs.calibration.online import ESTIMATORS

    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        meta = json.loads(str(d["meta"]))
        episode = int(meta["episode"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a readable learner state ({' '.join(str(exc).split())}); "
                         "remove it and learning.csv, or use another --out") from None
    for key, option in (("method", "--method"), ("seed", "--seed"), ("start_R", "--map")):
        if meta["settings"].get(key) != settings[key]:
            raise ValueError(f"{option} differs from the run in {path.parent} (learner.npz); rerun "
                             "with the same options or use another --out")
    estimator = {c.__name__: c for c in ESTIMATORS.values()}[meta["model"]]
    learner.model = estimator(**{k[len("model_"):]: (v if v.ndim else v.item())
                                 for k, v in d.items() if k.startswith("model_")})
    for k in _STATE:
        setattr(learner, k, d[k])
    learner.midpoints = list(d["midpoints"])
    learner._history = list(zip(d["history_j"], d["history_e"], strict=True))
    learner.updates, learner.refused, determined = (int(x) for x in d["counts"])
    learner.determined = bool(determined)
    return episode


def _write_rows(path: Path, rows: list[dict]) -> None:
    """learning.csv with ``rows`` (the header first), atomically."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _plant_episode(plant, markers, learner, lambda_, vmax, g: Geometry, a, b, max_time_s: float):
    """One learning episode on the plant ``plant`` (a :class:`lvs.plant.factory.PlantSpec`) through
    :func:`lvs.servo.episode.run_episode`: its trajectory as :func:`_episode`'s result has it."""
    from types import SimpleNamespace

    from lvs.servo.episode import EpisodeSpec, run_episode
    from lvs.servo.loop import LoopConfig
    from lvs.servo.scenarios import Scenario

    sc = Scenario("learn", np.asarray(a, dtype=float), forward(b, g.Lu, g.Lf))
    ep = run_episode(EpisodeSpec(geometry=g, scenario=sc, learner=learner, lambda_=lambda_, vmax=vmax,
                                 plant=plant, markers=markers, loop=LoopConfig(max_time_s=max_time_s)))
    m = ep.metrics
    final = m["final_error_mm"]
    return SimpleNamespace(converged=m["converged"], stop_reason=m["stop_reason"],
                           final_error_mm=final if final is not None else math.nan,
                           joint_path_deviation_deg=m["joint_path_deviation_deg"], joints=ep.log.joints)


def learn_episodes(start: CalibrationMap, episodes: int, *, method: str = "rls", seed: int = 0,
                   geometry: Geometry | None = None, out_dir: str | Path | None = None,
                   max_time_s: float = 20.0, lambda_: float = LAMBDA, vmax: float = 1.0,
                   resume: bool = True, plant=None, markers=None) -> LearningRun:
    """Learn R over ``episodes`` successive L-VS episodes between :func:`random_pairs`.

    Parameters
    ----------
    start : CalibrationMap
        Start map (planar); its R is where the learner begins.
    episodes : int
    method : {"rls", "broyden"}
        The estimator of the forward model (:data:`lvs.calibration.online.ESTIMATORS`).
    seed : int
        Seed of the pairs.
    geometry : Geometry, optional
        The true system (default the paper's).
    out_dir : path, optional
        Receives ``learning.csv`` (a row appended and flushed per episode) and ``map.json``
        (rewritten atomically after each episode) and ``learner.npz`` (the learner's state after
        the episode, :func:`save_state`), so an interrupted run keeps what it did.
    resume : bool
        With ``out_dir`` holding a run of the same start map, method and seed: go on after its
        last saved episode, with its learner state, so that the map at the end is the one an
        uninterrupted run gives.
    max_time_s, lambda_, vmax :
        Per episode: time limit [s], lambda [1/s], joint speed limit [rad/s].
    plant : lvs.plant.factory.PlantSpec, optional
        The plant of the episodes (``--plant``); default the kinematic plant
        (:func:`lvs.servo.simulate.simulate`). ``markers``: what its trackers look for.
    """
    from lvs.servo.task import ServoTask

    if method not in ESTIMATORS:
        raise ValueError(f"method must be one of {', '.join(ESTIMATORS)}, got {method!r}")
    if start.dims != "planar":
        raise ValueError("learn: the start map must be planar (the paper's level-plane region); "
                         f"got a {start.dims} map")
    g = geometry or Geometry()
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    learner = OnlineForwardMap(start.R, PAPER_REGION, "planar", ESTIMATORS[method])
    task = ServoTask(OnlineLVS(learner, camera, start.form), lambda_=lambda_, vmax=vmax,
                     joint_lower=g.joint_lower, joint_upper=g.joint_upper)
    lo, hi = np.array(g.joint_lower), np.array(g.joint_upper)
    run = LearningRun(method=method)
    out = Path(out_dir) if out_dir is not None else None
    fh = writer = None
    done = 0
    settings = {"method": method, "seed": int(seed), "start_R": np.asarray(start.R).tolist()}
    if out is not None and resume and (out / "learner.npz").exists() and (out / "learning.csv").exists():
        done = load_state(learner, out / "learner.npz", settings)
        rows = LearningRun.read_csv(out / "learning.csv", method).rows
        if len(rows) < done:
            raise ValueError(f"{out / 'learning.csv'}: {len(rows)} rows, the learner state is after "
                             f"episode {done}; remove learner.npz to start again")
        run.rows, run.resumed_after = rows[:done], done  # a row after the last saved state: again
        task = ServoTask(OnlineLVS(learner, camera, start.form), lambda_=lambda_, vmax=vmax,
                         joint_lower=g.joint_lower, joint_upper=g.joint_upper)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    try:
        for k, (a, b) in enumerate(random_pairs(episodes, seed), start=1):
            if k <= done:
                continue
            updates, refused = learner.updates, learner.refused
            if plant is None or plant.name == "kinematic" and not plant.args:
                r = _episode(task, g, camera, a, b, max_time_s)
            else:
                r = _plant_episode(plant, markers, learner, lambda_, vmax, g, a, b, max_time_s)
            row = {"episode": k, "converged": bool(r.converged), "stop_reason": r.stop_reason,
                   "final_error_mm": round(r.final_error_mm, 6),
                   "joint_path_deviation_deg": round(r.joint_path_deviation_deg, 6),
                   "updates": learner.updates - updates, "refused": learner.refused - refused,
                   **{f"R_{i}{j}": float(learner.R[i, j]) for i in range(3) for j in range(3)},
                   "within_joint_limits": bool(np.all((r.joints >= lo - 1e-9) & (r.joints <= hi + 1e-9)))}
            run.rows.append(row)
            if out is not None:
                if writer is None:  # the header with the first row: never a header-only file
                    _write_rows(out / "learning.csv", run.rows[:-1])
                    fh = open(out / "learning.csv", "a", newline="")
                    writer = csv.DictWriter(fh, CSV_COLUMNS)
                writer.writerow(row)
                fh.flush()
                os.fsync(fh.fileno())
                learned_map(learner, start, method=method, episodes=k, seed=seed).save(
                    str(out / "map.json"))
                save_state(learner, out / "learner.npz", k, settings)
    finally:
        if fh is not None:
            fh.close()
    return run
