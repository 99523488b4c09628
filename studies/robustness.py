"""Where each law breaks: success against the size of one calibration error, L-VS and C-VS.

One framing for both laws (:class:`lvs.servo.episode.EpisodeSpec`): the controller is designed
for a ``model`` and runs on the true plant ``geometry``. Here the plant is the paper's
(:class:`lvs.model.geometry.Geometry`) and the model differs from it by one known error of
:data:`ERRORS`, or a stated combination of them: C-VS's Jacobians come from the model, L-VS's
R is the model's map, both laws and the gaze normalise pixels with the model's intrinsics.
The camera angle readings are C-VS's alone (an offset, or readings frozen while the cameras
turn); L-VS runs them too, and reads no angle.

Every point (error, magnitude, law) is one :func:`lvs.studies.sweep.run_sweep` of ``episodes``
start/target pairs drawn from the paper's region (``vary=("pair",)``, one sweep seed: the same
pairs at every point), in its own folder, resumable, on one executor of
:mod:`lvs.studies.runner` (a process pool or Dask). The calibrated runs of the same pairs
(magnitude 0) are the reference each hand path is compared with
(:func:`lvs.servo.metrics.hand_path_distance_mm`). The same points run on the kinematic plant
(:func:`lvs.servo.simulate.simulate`, no images) beside them.

Per point: the episodes, the successes (converged and within :data:`FINAL_MM` of the target),
the median final error and the median hand-path distance from the same pair's calibrated path.
A break point is where the success rate crosses 50 %, interpolated linearly between the
magnitudes either side, on each side of 0, or "beyond" the largest magnitude tried.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.servo.episode import build_law
from lvs.servo.gaze import GazeControl, GazeOff
from lvs.servo.metrics import hand_path_distance_mm
from lvs.servo.simulate import simulate
from lvs.servo.task import ServoTask
from lvs.studies.runner import open_executor, run_each
from lvs.studies.sweep import episode_spec, load_table, run_sweep

__all__ = ["Error", "ERRORS", "SHARED", "FINAL_MM", "PATH_CHANGED_MM", "RobustnessPlan",
           "Point", "RobustnessResult", "run_robustness", "break_points", "POINT_COLUMNS"]

#: A success: converged by the loop's own rule, and the true final error within this [mm].
FINAL_MM = 2.0
#: A hand path "changed" when its distance from the calibrated path exceeds this [mm].
PATH_CHANGED_MM = 5.0
LAWS = ("lvs", "cvs")


@dataclass(frozen=True)
class Error:
    """One kind of calibration error and how a magnitude of it becomes the episodes' options.

    Attributes
    ----------
    key, label, unit : str
        Name, axis label and the magnitude's unit.
    magnitudes : tuple of float
        The full plan's magnitudes (0, the calibrated reference, is always added).
    quick : tuple of float
        The quick plan's.
    kind : {"pct", "head", "principal", "angle", "turn", "all"}
        How a magnitude becomes ``--model-set`` / ``--miscalibrate`` / ``--camera-turn``.
    fields : tuple of str
        For ``pct``: the geometry keys scaled by ``1 + m/100``.
    shared : bool
        Both laws depend on it (a model parameter); False for the angle readings, which only
        C-VS reads.
    """

    key: str
    label: str
    unit: str
    magnitudes: tuple[float, ...]
    quick: tuple[float, ...]
    kind: str
    fields: tuple[str, ...] = ()
    shared: bool = True

    def options(self, m: float, g: Geometry) -> dict:
        """``model_set``, ``miscalibrate`` and ``camera_turn`` of magnitude ``m`` on plant ``g``
        (the strings ``lvs servo --model-set / --miscalibrate / --camera-turn`` take)."""
        cli = g.to_cli_dict()
        model, knobs, turn = [], [], None
        if self.kind in ("pct", "all"):
            model += [f"{f}={float(cli[f]) * (1 + m / 100):.12g}" for f in self.fields]
        if self.kind in ("head", "all"):
            d = m if self.kind == "head" else 2 * m
            model += [f"{f}={float(cli[f]) + d:.12g}" for f in ("W_mm", "K_mm", "G_mm")]
        if self.kind == "principal":
            model.append(f"principal_px={m:g},{m:g}")
        if self.kind == "angle":
            knobs.append(f"camera_angle_deg={m:g}")
        if self.kind == "turn":
            knobs.append("camera_angles=frozen")
            turn = f"{m:g},1" if m else None
        if not m and self.kind != "turn":
            model, knobs = [], []
        return {"model_set": model, "miscalibrate": knobs, "camera_turn": turn}

    def is_reference(self, m: float) -> bool:
        """Magnitude ``m`` is the calibrated run (shared by every error but the turn)."""
        return m == 0 and self.kind != "turn"


#: The errors, one at a time, and one stated combination (``all``); magnitudes out to where a
#: law's success falls below 50 % (the quick plan: the largest of them, near the breaks).
ERRORS: dict[str, Error] = {e.key: e for e in (
    Error("focal", "focal length [%]", "%", (-90.0, -80.0, -60.0, -30.0, 30.0, 60.0, 100.0, 150.0),
          (-80.0, 150.0), "pct", ("focal_mm",)),
    Error("links", "both link lengths [%]", "%", (-90.0, -80.0, -60.0, -40.0, -20.0, 20.0, 60.0, 100.0),
          (-80.0, 100.0), "pct", ("Lu_mm", "Lf_mm")),
    Error("baseline", "baseline [%]", "%",
          (-90.0, -80.0, -60.0, -40.0, -20.0, 20.0, 60.0, 100.0, 150.0), (-80.0, 150.0), "pct",
          ("baseline_mm",)),
    Error("head", "head (W, K, G), each [mm]", "mm", (-200.0, -120.0, -60.0, 60.0, 120.0, 160.0, 200.0),
          (-200.0, 200.0), "head"),
    Error("principal", "principal point (u0, v0), each [px]", "px",
          (-120.0, -80.0, -40.0, 20.0, 40.0, 60.0, 80.0, 120.0), (-80.0, 80.0), "principal"),
    Error("all", "focal, links, baseline [%], head 2x [mm]", "%",
          (-80.0, -60.0, -30.0, 20.0, 40.0, 60.0), (-60.0, 60.0), "all",
          ("focal_mm", "Lu_mm", "Lf_mm", "baseline_mm")),
    Error("angle", "angle readings offset [deg]", "deg",
          (-30.0, -20.0, -10.0, -5.0, 5.0, 10.0, 20.0, 30.0), (-30.0, 30.0), "angle", shared=False),
    Error("frozen", "readings frozen, turn amplitude [deg]", "deg",
          (0.0, 2.0, 5.0, 10.0, 20.0, 30.0, 40.0), (0.0, 30.0), "turn", shared=False),
)}
#: The errors both laws depend on (the model's parameters); claims 6.2 and 6.3 compare these.
SHARED = tuple(k for k, e in ERRORS.items() if e.shared)


@dataclass(frozen=True)
class RobustnessPlan:
    """Which errors, magnitudes and how many episodes (``full`` or ``quick``)."""

    name: str = "full"
    errors: tuple[str, ...] = tuple(ERRORS)
    episodes: int = 20
    seed: int = 0
    kinematic: bool = True

    @classmethod
    def full(cls) -> RobustnessPlan:
        return cls()

    @classmethod
    def quick(cls) -> RobustnessPlan:
        """Every error at two magnitudes, 6 episodes a point."""
        return cls(name="quick", episodes=6)

    def magnitudes(self, key: str) -> tuple[float, ...]:
        e = ERRORS[key]
        return tuple(sorted({0.0, *(e.quick if self.name == "quick" else e.magnitudes)}))


@dataclass
class Point:
    """One point of the curves: an error's magnitude, one law, one plant."""

    plant: str          # "image" (PyBullet, image in the loop) or "kinematic"
    error: str
    magnitude: float
    law: str
    episodes: int
    successes: int
    final_error_mm_median: float | None
    path_distance_mm_median: float | None
    failed_to_run: int = 0

    @property
    def success_rate(self) -> float | None:
        return self.successes / self.episodes if self.episodes else None


#: Columns of robustness.csv (one row per point; counts per point).
POINT_COLUMNS = ("plant", "error", "magnitude", "unit", "law", "episodes", "successes",
                 "success_rate", "final_error_mm_median", "path_distance_mm_median", "failed_to_run")


@dataclass
class RobustnessResult:
    """Every point, the break points, and how long the run took."""

    plan: RobustnessPlan
    points: list[Point]
    wall_time_s: float = 0.0
    timings_s: dict[str, float] = field(default_factory=dict)
    #: the sweeps (image points, references, kinematic points) run, and of them those found whole
    #: in the folder from an earlier invocation and read back instead
    sweeps: int = 0
    read_back: int = 0

    def curve(self, plant: str, error: str, law: str) -> list[Point]:
        return sorted((p for p in self.points if (p.plant, p.error, p.law) == (plant, error, law)),
                      key=lambda p: p.magnitude)

    def breaks(self, plant: str = "image", what: str = "success") -> dict[tuple[str, str], tuple]:
        """(error, law) -> (negative side, positive side) break points (:func:`break_points`)."""
        return {(e, law): break_points(self.curve(plant, e, law), what)
                for e in self.plan.errors for law in LAWS}

    def write(self, out: str | Path) -> Path:
        """robustness.csv (the points) and robustness.json (plan, break points, times)."""
        out = Path(out)
        with open(out / "robustness.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(POINT_COLUMNS)
            for p in self.points:
                w.writerow([p.plant, p.error, f"{p.magnitude:g}", ERRORS[p.error].unit, p.law,
                            p.episodes, p.successes, _f(p.success_rate), _f(p.final_error_mm_median),
                            _f(p.path_distance_mm_median), p.failed_to_run])
        doc = {"plan": self.plan.__dict__, "wall_time_s": self.wall_time_s, "timings_s": self.timings_s,
               "sweeps": self.sweeps, "read_back": self.read_back,
               "final_mm": FINAL_MM, "path_changed_mm": PATH_CHANGED_MM,
               "breaks": {plant: {what: {f"{e}/{law}": list(v) for (e, law), v in
                                         self.breaks(plant, what).items()}
                                  for what in ("success", "path")}
                          for plant in sorted({p.plant for p in self.points})}}
        (out / "robustness.json").write_text(json.dumps(doc, indent=1, default=str))
        return out / "robustness.csv"


def _f(x) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.6g}"


def _crossing(ms: list[float], ys: list[float | None], level: float, above_is_good: bool):
    """The first magnitude along ``ms`` (outward from 0) where ``ys`` leaves the good side of
    ``level``, linearly interpolated; None if it never does."""
    good = (lambda y: y is not None and y >= level) if above_is_good else \
        (lambda y: y is not None and y <= level)
    for k, (m, y) in enumerate(zip(ms, ys, strict=True)):
        if good(y):
            continue
        if k == 0 or y is None or ys[k - 1] is None:
            return m
        m0, y0 = ms[k - 1], ys[k - 1]
        return m0 + (m - m0) * (y0 - level) / (y0 - y) if y0 != y else m
    return None


def break_points(curve: list[Point], what: str = "success") -> tuple:
    """Where a curve breaks on each side of 0: (negative side, positive side), each a
    magnitude (interpolated), ``"beyond -X"`` / ``"beyond X"`` past the largest tried, or None
    where nothing was tried on that side.

    ``what``: ``success`` (the success rate falls below 50 %) or ``path`` (the median hand-path
    distance from the calibrated path exceeds :data:`PATH_CHANGED_MM`).
    """
    out = []
    for side in (-1, 1):
        pts = [p for p in curve if p.magnitude * side > 0 or p.magnitude == 0]
        pts.sort(key=lambda p: abs(p.magnitude))
        if len(pts) < 2 and not (pts and pts[0].magnitude != 0):
            out.append(None)
            continue
        ms = [p.magnitude for p in pts]
        if what == "success":
            ys = [p.success_rate for p in pts]
            m = _crossing(ms, ys, 0.5, True)
        else:
            ys = [p.path_distance_mm_median for p in pts]
            m = _crossing(ms, ys, PATH_CHANGED_MM, False)
        out.append(round(m, 3) if m is not None else f"beyond {ms[-1]:g}")
    return tuple(out)


def _point_folder(out: Path, error: Error, m: float, law: str) -> Path:
    if error.is_reference(m):
        return out / "image" / "reference" / law
    return out / "image" / error.key / f"{m:+g}" / law


def _summarise(rows: list[dict], paths: Path | None, ref_paths: Path | None) -> tuple:
    """(episodes, successes, median final error, median path distance, rows with an error)."""
    ok = sum(r["converged"] == "1" and r["final_error_mm"] != "" and float(r["final_error_mm"]) <= FINAL_MM
             for r in rows)
    fe = [float(r["final_error_mm"]) for r in rows if r["final_error_mm"] != ""]
    dist = []
    if paths is not None and ref_paths is not None:
        for r in rows:
            a, b = paths / f"{r['episode']}.npy", ref_paths / f"{r['episode']}.npy"
            if a.exists() and b.exists():
                dist.append(hand_path_distance_mm(np.load(a), np.load(b)))
    med = (lambda v: float(np.median(v)) if v else None)  # noqa: E731
    return len(rows), int(ok), med(fe), med(dist), sum(r["stop_reason"] == "error" for r in rows)


def _kinematic_point(settings: dict, episodes: int) -> list[tuple]:
    """Worker: one point's episodes on the kinematic plant, built from the point's sweep
    settings (:func:`lvs.studies.sweep.episode_spec`: the same specs as the image loop's)
    -> rows (episode, converged, final_error_mm, hand path (N, 3) [m])."""
    g = Geometry().with_overrides(settings["set"])
    cam = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    rows = []
    for i in range(episodes):
        spec, _ = episode_spec(i, settings)
        design = spec.model or g
        believed = spec.model_camera or CameraParameters.from_sensor(design.focal, design.sensor,
                                                                      design.resolution)
        try:
            task = ServoTask(build_law(spec, believed), lambda_=spec.lambda_, vmax=spec.vmax,
                             joint_lower=g.joint_lower, joint_upper=g.joint_upper)
            k = simulate(task, g, spec.scenario.start_joints, spec.scenario.target, camera=cam,
                         gaze=GazeControl(believed) if spec.gaze else GazeOff(), turn=spec.camera_turn,
                         max_time=spec.loop.max_time_s, tol_px=spec.loop.tol_px)
            rows.append((i, k.converged, k.final_error_mm, k.hand))
        except Exception:  # noqa: BLE001 -- one bad episode is a failure, not the end
            rows.append((i, False, None, None))
    return rows


def run_robustness(out: str | Path, plan: RobustnessPlan | None = None, workers: int = 2,
                   engine: str = "pool", scheduler: str | None = None, executor=None,
                   progress: Callable[[str], None] | None = None) -> RobustnessResult:
    """Run (or resume) every point of ``plan`` into ``out``; write robustness.csv, .json and
    the figure; return the result.

    Parameters
    ----------
    out : folder; ``image/<error>/<magnitude>/<law>/`` is each point's sweep (sweep.json,
        episodes.csv, paths/), ``image/reference/<law>/`` the calibrated runs,
        ``kinematic.csv`` the kinematic plant's rows.
    plan : default :meth:`RobustnessPlan.full`.
    workers, engine, scheduler : the executor (:func:`lvs.studies.runner.open_executor`),
        unless ``executor`` is given (e.g. the pool of ``lvs experiment paper``; None opens one).
    progress : called with one line per finished point.
    """
    t0 = time.perf_counter()
    plan = plan or RobustnessPlan.full()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    g = Geometry()
    say = progress or (lambda s: None)
    todo = [(e, m, law) for e in plan.errors for m in plan.magnitudes(e) for law in LAWS]
    timings: dict[str, float] = {}
    points: list[Point] = []
    folders = {law: out / "image" / "reference" / law for law in LAWS}  # calibrated, first
    folders |= {(e, m, law): _point_folder(out, ERRORS[e], m, law) for e, m, law in todo}
    with (open_executor(engine, workers, scheduler) if executor is None else nullcontext(executor)) as ex:
        t = time.perf_counter()
        done: set[Path] = set()
        read_back = 0
        for key, folder in folders.items():
            if folder in done:
                continue
            o = ERRORS[key[0]].options(key[1], g) if isinstance(key, tuple) else \
                {"camera_turn": None, "model_set": [], "miscalibrate": []}
            law = key[-1] if isinstance(key, tuple) else key
            whole = sum(r["stop_reason"] != "error" for r in load_table(folder / "episodes.csv"))
            read_back += whole >= plan.episodes
            run_sweep(folder, episodes=plan.episodes, workers=workers, seed=plan.seed,
                      vary=("pair",), law=law, camera_turn=o["camera_turn"],
                      model_set=o["model_set"], miscalibrate=o["miscalibrate"], keep_paths=True,
                      executor=ex, engine=engine, plots=False)
            done.add(folder)
            say(f"image {' '.join(f'{v:+g}' if isinstance(v, float) else v for v in key)}"
                if isinstance(key, tuple) else f"image reference {key}")
        timings["image-in-the-loop points"] = round(time.perf_counter() - t, 3)
        for e, m, law in todo:
            folder, ref = folders[(e, m, law)], folders[law]
            n, ok, fe, dp, bad = _summarise(load_table(folder / "episodes.csv"), folder / "paths",
                                            ref / "paths")
            points.append(Point("image", e, m, law, n, ok, fe, dp, bad))
        if plan.kinematic:
            t = time.perf_counter()
            kin, kin_read = _kinematic_points(out, plan, folders, todo, ex, say)
            points += kin
            read_back += kin_read
            timings["kinematic points"] = round(time.perf_counter() - t, 3)
    t = time.perf_counter()
    result = RobustnessResult(plan, points, 0.0, timings, sweeps=len(done) * (2 if plan.kinematic else 1),
                              read_back=read_back)
    from lvs.studies.robustness_plots import plot_robustness
    plot_robustness(result, out, {k: e.label for k, e in ERRORS.items()})
    timings["figures"] = round(time.perf_counter() - t, 3)
    result.wall_time_s = round(time.perf_counter() - t0, 3)
    result.write(out)
    return result


def _kinematic_points(out: Path, plan: RobustnessPlan, folders: dict, todo: list, ex,
                      say) -> tuple[list[Point], int]:
    """Every point on the kinematic plant (one task a point, the image point's sweep settings),
    resumable through ``kinematic/<point>.npz`` (written when the point is done); and how many
    of those files were there already."""
    store = out / "kinematic"
    store.mkdir(exist_ok=True)

    def file(folder: Path) -> Path:
        return store / ("_".join(folder.relative_to(out / "image").parts) + ".npz")

    tasks = {}
    for folder in dict.fromkeys(folders.values()):
        if not file(folder).exists():
            tasks[folder] = json.loads((folder / "sweep.json").read_text())["settings"]
    order = list(tasks)
    read_back = len(dict.fromkeys(folders.values())) - len(order)
    for k, rows in run_each(_kinematic_point, [tasks[f] for f in order], plan.episodes, executor=ex):
        folder = next(f for f in order if tasks[f] is k)
        tmp = file(folder).with_suffix(".tmp.npz")
        np.savez(tmp, converged=np.array([r[1] for r in rows], dtype=bool),
                 final_error_mm=np.array([np.nan if r[2] is None else r[2] for r in rows]),
                 **{f"hand_{r[0]}": r[3] for r in rows if r[3] is not None})
        os.replace(tmp, file(folder))
        say(f"kinematic {'/'.join(folder.relative_to(out / 'image').parts)}")
    points = []
    for e, m, law in todo:
        with np.load(file(folders[(e, m, law)])) as z, np.load(file(folders[law])) as r:
            conv, fe = z["converged"], z["final_error_mm"]
            ok = int(np.sum(conv & (fe <= FINAL_MM)))
            dist = [hand_path_distance_mm(z[k], r[k]) for k in z.files
                    if k.startswith("hand_") and k in r.files]
            finite = fe[np.isfinite(fe)]
            points.append(Point("kinematic", e, m, law, len(conv), ok,
                                float(np.median(finite)) if finite.size else None,
                                float(np.median(dist)) if dist else None,
                                int(np.sum(~np.isfinite(fe)))))
    return points, read_back


def main(argv: list[str] | None = None) -> int:
    """``python -m lvs.studies.robustness OUT [quick]``: the run, with one line per point."""
    argv = sys.argv[1:] if argv is None else argv
    plan = RobustnessPlan.quick() if "quick" in argv[1:] else RobustnessPlan.full()
    t0 = time.perf_counter()
    res = run_robustness(argv[0], plan, progress=lambda s: print(f"{time.perf_counter() - t0:7.0f} s {s}",
                                                                  flush=True))
    print(f"wall time {res.wall_time_s:.0f} s; {res.timings_s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
