"""The paper's experiments end to end, and the report of ``lvs experiment paper``.

One run, one report: every number in ``report.md`` is computed by the run that writes it,
apart from the paper's own printed values, which are quoted as "paper". The experiments:

==============  ==========================================================================
geometry        Sec 2.4: eq (5) fitted over the fitting region against eq (6); Figs 2, 4, 6
design          Sec 2.5: SSD against W (Fig 7) and against K, G (Fig 8)
attraction      Sec 4: the domain of attraction of eq (13) (Figs 9, 10)
trajectory      Sec 5.2: L-VS against C-VS in the PyBullet loop, inside the fitting region
                (``region``, ``region-back``) and in the paper's situations (``paper-1``,
                ``paper-2``); the kinematic model beside it (Fig 12)
calibration     Sec 5.2 / abstract: each miscalibration knob of C-VS, and L-VS under the same
                knobs (it uses none of them)
camera_turn     Sec 5.3: cameras turning (unmeasured) against fixed cameras, L-VS in both
                forms of eq (4), and C-VS with frozen or measured angle readings (Figs 13-15)
==============  ==========================================================================

Each experiment returns an :class:`ExperimentResult`: claims (the paper's claim, the
paper's values, ours, a verdict of :data:`VERDICTS` and the likely reason), ``numbers``
(every measured number its text quotes) and tables. :func:`run_paper` runs them all, the
PyBullet episodes on a process pool (each worker its own simulator), and returns a
:class:`PaperReport` whose :meth:`PaperReport.write` writes ``report.md``, ``results.json``,
the figures and one ``episodes/*.json`` (metrics) per episode.
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calibration.design import PAPER_REGION_DEG, GeometryStudy, geometry_study, model_fit
from plant.geometry import Geometry
from servo.episode import EpisodeSpec, build_law, run_episode
from servo.gaze import CameraTurn, GazeControl, GazeOff
from servo.kinematic import simulate
from servo.laws import parse_miscalibration
from servo.loop import LoopConfig, image_error_px
from servo.metrics import joint_path_deviation_deg
from servo.runner import local_pool, run_each
from servo.scenarios import SCENARIOS
from servo.stability import AttractionAnalysis, attraction_analysis, parse_movable
from servo.task import ServoTask
from vision.camera import CameraParameters

__all__ = ["VERDICTS", "LAWS", "PAPER", "fmt", "Claim", "Table", "ExperimentResult", "PaperPlan",
           "Run", "Trace", "PaperReport", "distance_to_path_mm", "hand_path_distance_mm", "plan_runs",
           "run_episodes",
           "geometry_result", "design_result", "attraction_result", "trajectory_result",
           "calibration_result", "camera_turn_result", "run_paper"]

#: The three verdicts, from best to worst.
VERDICTS = ("HELD", "PARTLY", "DID NOT HOLD")

#: Law keys of the report -> (EpisodeSpec.law, EpisodeSpec.form).
LAWS = {"lvs-atan": ("lvs", "atan"), "lvs-linear": ("lvs", "linear"), "cvs": ("cvs", "atan")}

#: The paper's own printed values (quoted as "paper" in the report; nothing else is copied).
PAPER = {"R": [[-12.1, -2.26], [22.9, 1.94]], "C": [2.93, -1.98], "W_opt_mm": -160.0,
         "KG_opt_mm": [-200.0, 0.0], "WKG_chosen_mm": [-200.0, -200.0, 0.0],
         "human_WKG_mm": [-200.0, -200.0, 50.0], "turn_freq_hz": 1.0}

#: Thresholds of the verdicts (stated in the report beside each claim).
EQ6_HELD_PCT, EQ6_PARTLY_PCT = 2.0, 10.0      # largest relative deviation of R from eq (6)
W_HELD_MM, W_PARTLY_MM = 10.0, 30.0           # |W_opt - (-160)|
KG_HELD_MM = 20.0                             # 1-D optima of K and G within this of (-200, 0)
SSD_FLAT = 1.25                               # SSD at the paper's point / grid minimum
STRAIGHT_RATIO = 1 / 3                        # L-VS jdev <= this x C-VS jdev (issue 5)
UNCHANGED_MM = 0.2                            # L-VS final error and path under a knob (issue 5)
FINAL_MM = 2.0                                # final_error_mm bound at 320x240 (issue 5)
PATH_CHANGED_MM = 5.0                         # a C-VS hand path "differs" beyond this
TURN_SMALL_PCT, TURN_PARTLY_PCT = 2.0, 10.0   # worst turning deviation / fixed path length


def fmt(x) -> str:
    """The one number format of the report: 4 significant digits; lists element-wise."""
    if x is None:
        return "n/a"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, list | tuple | np.ndarray):
        return "[" + ", ".join(fmt(v) for v in x) + "]"
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def _pct(x) -> str:
    return "n/a" if x is None else f"{fmt(100 * x)} %"


# ----- result objects ---------------------------------------------------------------------------
@dataclass
class Claim:
    """One claim of the paper checked against our run.

    Attributes
    ----------
    claim : str
        What the paper says, in words (section cited).
    paper : str
        The paper's own printed values or statement.
    ours : str
        Our measured result, formatted from the experiment's ``numbers`` with :func:`fmt`.
    verdict : one of :data:`VERDICTS`
    reason : str
        The likely reason, and the threshold the verdict used.
    """

    claim: str
    paper: str
    ours: str
    verdict: str
    reason: str

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")


@dataclass
class Table:
    """A markdown table: caption, header, rows of raw values (formatted by :func:`fmt`)."""

    caption: str
    header: list[str]
    rows: list[list]

    def to_markdown(self) -> str:
        cell = lambda v: v if isinstance(v, str) else fmt(v)  # noqa: E731
        lines = [f"*{self.caption}*", "", "| " + " | ".join(self.header) + " |",
                 "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        return "\n".join(lines)


@dataclass
class ExperimentResult:
    """One experiment of the report.

    Attributes
    ----------
    key : str
        ``geometry``, ``design``, ``attraction``, ``trajectory``, ``calibration`` or
        ``camera_turn``.
    title : str
        Section title (with the paper's section and figures).
    claims : list of Claim
    numbers : dict
        Every measured number the claims quote (JSON-ready; mm, deg, %, rad^2 in the names).
    tables : list of Table
    figures : list of str
        PNG file names in the report's folder.
    notes : str
        Method in one paragraph (markdown).
    """

    key: str
    title: str
    claims: list[Claim]
    numbers: dict
    tables: list[Table] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    notes: str = ""

    @property
    def verdict(self) -> str:
        """The worst verdict among the claims."""
        return max((c.verdict for c in self.claims), key=VERDICTS.index)

    def to_markdown(self, number: int) -> str:
        out = [f"## {number}. {self.title}", ""]
        if self.notes:
            out += [self.notes, ""]
        for i, c in enumerate(self.claims, 1):
            out += [f"**Claim {number}.{i}.** {c.claim}", "",
                    f"- Paper: {c.paper}", f"- Ours: {c.ours}",
                    f"- **Verdict: {c.verdict}** - {c.reason}", ""]
        for t in self.tables:
            out += [t.to_markdown(), ""]
        for f in self.figures:
            out += [f"![{f}]({f})", ""]
        return "\n".join(out)


# ----- the plan: which grids and which episodes -------------------------------------------------
@dataclass(frozen=True)
class PaperPlan:
    """Grids and episodes of one report (:meth:`full`, :meth:`quick`, or made by hand).

    Attributes
    ----------
    name : str
    fit_step_deg, study_step_deg : float
        Joint grid step of the eq (5) fit and of each SSD evaluation of the design study.
    attraction_step_deg, basin_step_deg : float
        Lyapunov grid step and start-grid step of the simulated basin (Sec 4).
    image_basin_step_deg : float or None
        Start grid of the basin in the image-feature kinematic loop (None: skip).
    scenarios, laws : tuple of str
        The trajectory comparison: every law key of :data:`LAWS` on every scenario.
    knob_scenarios, cvs_knobs, lvs_knobs : tuple of str
        Miscalibration runs: C-VS under each of ``cvs_knobs`` and L-VS (arctangent form)
        under each of ``lvs_knobs``, on each of ``knob_scenarios``.
    turn_scenarios, turn_forms, turn_phases : tuple of str
        Camera turning, gaze on: L-VS in each form on each scenario in each phase.
    turn_cvs : tuple of str
        C-VS under turning: ``"frozen"`` (angles not measured) and/or ``"measured"``.
    gaze_off_scenarios : tuple of str
        Cameras literally fixed (gaze off) against turned only by the disturbance, L-VS
        arctangent form, both phases (the paper's hand-turned cameras).
    max_time_s, turn_max_time_s : float
        Episode timeouts [s] of simulated time.
    turn_amp_deg, turn_freq_hz : float
        The turning disturbance.
    """

    name: str
    fit_step_deg: float = 1.0
    study_step_deg: float = 2.0
    attraction_step_deg: float = 0.5
    basin_step_deg: float = 5.0
    image_basin_step_deg: float | None = 15.0
    scenarios: tuple[str, ...] = ("region", "region-back", "paper-1", "paper-2")
    laws: tuple[str, ...] = ("lvs-atan", "lvs-linear", "cvs")
    knob_scenarios: tuple[str, ...] = ("region", "paper-1")
    cvs_knobs: tuple[str, ...] = ()
    lvs_knobs: tuple[str, ...] = ()
    turn_scenarios: tuple[str, ...] = ("region", "region-back", "paper-1", "paper-2")
    turn_forms: tuple[str, ...] = ("lvs-atan", "lvs-linear")
    turn_phases: tuple[str, ...] = ("in-phase", "opposite")
    turn_cvs: tuple[str, ...] = ("frozen", "measured")
    gaze_off_scenarios: tuple[str, ...] = ()
    max_time_s: float = 20.0
    turn_max_time_s: float = 20.0
    turn_amp_deg: float = 5.0
    turn_freq_hz: float = 1.0

    MODERATE_KNOBS = ("camera_position_mm=20", "baseline_pct=10", "focal_pct=10",
                      "camera_angle_deg=3", "link_pct=10", "camera_angles=frozen")
    LARGE_KNOBS = ("camera_position_mm=50", "baseline_pct=30", "focal_pct=30",
                   "camera_angle_deg=10", "link_pct=30")

    @classmethod
    def full(cls) -> PaperPlan:
        """Everything: 4 scenarios, 11 knobs, all turning variants, gaze off too."""
        return cls(name="full", study_step_deg=1.0,
                   cvs_knobs=cls.MODERATE_KNOBS + cls.LARGE_KNOBS, lvs_knobs=cls.MODERATE_KNOBS,
                   gaze_off_scenarios=("region", "region-back", "paper-1", "paper-2"))

    @classmethod
    def quick(cls) -> PaperPlan:
        """Coarser grids, fewer knobs and turning runs, shorter turning episodes."""
        knobs = ("camera_position_mm=20", "baseline_pct=10", "camera_angle_deg=3",
                 "camera_angles=frozen")
        return cls(name="quick", fit_step_deg=1.0, study_step_deg=4.0, attraction_step_deg=1.0,
                   basin_step_deg=10.0, image_basin_step_deg=None, knob_scenarios=("region",),
                   cvs_knobs=knobs, lvs_knobs=knobs, turn_scenarios=("region",),
                   turn_forms=("lvs-atan",), turn_cvs=("frozen",), turn_max_time_s=12.0)


@dataclass(frozen=True)
class Run:
    """One PyBullet episode of the report.

    Attributes
    ----------
    scenario : str
        Key of :data:`servo.scenarios.SCENARIOS`.
    law : str
        Key of :data:`LAWS`.
    knob : str, optional
        One ``--miscalibrate KEY=VALUE``.
    turn : {"in-phase", "opposite"}, optional
        Camera turning of the plan's amplitude and frequency.
    gaze : bool
    """

    scenario: str
    law: str
    knob: str | None = None
    turn: str | None = None
    gaze: bool = True

    @property
    def name(self) -> str:
        parts = [self.scenario, self.law]
        if self.knob:
            parts.append(self.knob)
        if self.turn:
            parts.append(f"turn-{self.turn}")
        if not self.gaze:
            parts.append("gaze-off")
        return " ".join(parts)

    @property
    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.=-]+", "_", self.name)

    def spec(self, geometry: Geometry, plan: PaperPlan) -> EpisodeSpec:
        """The :class:`EpisodeSpec` of this run (defaults of ``lvs servo`` otherwise)."""
        law, form = LAWS[self.law]
        turn = CameraTurn(plan.turn_amp_deg, plan.turn_freq_hz, self.turn) if self.turn else None
        return EpisodeSpec(
            geometry=geometry, scenario=SCENARIOS[self.scenario](geometry), law=law, form=form,
            miscalibration=parse_miscalibration([self.knob] if self.knob else []), gaze=self.gaze,
            camera_turn=turn,
            loop=LoopConfig(max_time_s=plan.turn_max_time_s if self.turn else plan.max_time_s))


def plan_runs(plan: PaperPlan) -> list[Run]:
    """Every episode the plan needs, each once (references are shared between experiments)."""
    runs = [Run(s, law) for s in plan.scenarios for law in plan.laws]
    for s in plan.knob_scenarios:
        runs += [Run(s, "lvs-atan"), Run(s, "cvs")]
        runs += [Run(s, "cvs", knob=k) for k in plan.cvs_knobs]
        runs += [Run(s, "lvs-atan", knob=k) for k in plan.lvs_knobs]
    for s in plan.turn_scenarios:
        for phase in plan.turn_phases:
            runs += [Run(s, f, turn=phase) for f in plan.turn_forms]
            if "frozen" in plan.turn_cvs:
                runs.append(Run(s, "cvs", knob="camera_angles=frozen", turn=phase))
            if "measured" in plan.turn_cvs:
                runs.append(Run(s, "cvs", turn=phase))
        runs += [Run(s, f) for f in plan.turn_forms]
        if plan.turn_cvs:
            runs.append(Run(s, "cvs"))
        if "frozen" in plan.turn_cvs:
            runs.append(Run(s, "cvs", knob="camera_angles=frozen"))
    for s in plan.gaze_off_scenarios:
        runs.append(Run(s, "lvs-atan", gaze=False))
        runs += [Run(s, "lvs-atan", turn=p, gaze=False) for p in plan.turn_phases]
    return list(dict.fromkeys(runs))


# ----- episodes on a process pool ---------------------------------------------------------------
@dataclass
class Trace:
    """What the report keeps of one episode: its metrics and the signals its figures draw.

    Attributes
    ----------
    run : Run
    metrics : dict
        The episode's ``metrics.json`` (see :mod:`servo.episode`).
    t : (N,) [s]; hand : (N, 3) [m], truth; joints : (N, 3) [rad], truth; target : (3,) [m]
    hand_px, target_px : (N, 4) smoothed features (u^L, u^R, v^L, v^R) [px]
    planar : bool, the scenario's
    target_true_px, hand_true_px : (N, 4) true projections [px]; valid : (N,) both features
    usable; image_width : int [px]
    """

    run: Run
    metrics: dict
    t: np.ndarray
    hand: np.ndarray
    joints: np.ndarray
    target: np.ndarray
    hand_px: np.ndarray
    target_px: np.ndarray
    planar: bool = True
    target_true_px: np.ndarray | None = None
    hand_true_px: np.ndarray | None = None
    valid: np.ndarray | None = None
    image_width: int = 0

    def dropouts(self) -> tuple[np.ndarray, np.ndarray]:
        """Frames after the first with a feature lost (the smoother coasting): their times [s]
        and the true hand-target distance in the image there, max over both images of |du| [px]."""
        k = np.flatnonzero(~self.valid)
        k = k[k > 0]
        sep = np.max(np.abs(self.hand_true_px[k, :2] - self.target_true_px[k, :2]), axis=1)
        return self.t[k], sep

    @property
    def image_error_px(self) -> np.ndarray:
        """The loop's measured image error per frame (:func:`servo.loop.image_error_px`) [px]."""
        return image_error_px(np.stack([self.hand_px, self.target_px], axis=1), self.planar)

    def tail_image_error_px(self, seconds: float = 2.0) -> float:
        """Median measured image error over the last ``seconds`` of the run [px]."""
        return float(np.nanmedian(self.image_error_px[self.t >= self.t[-1] - seconds]))

    @property
    def converged_within(self) -> bool:
        """Converged (the loop's own criterion) with the true 3-D error <= :data:`FINAL_MM`."""
        e = self.metrics["final_error_mm"]
        return bool(self.metrics["converged"] and e is not None and e <= FINAL_MM)


def _run_one(run: Run, geometry: Geometry, plan: PaperPlan) -> Trace:
    """Worker: one episode on its own simulator."""
    spec = run.spec(geometry, plan)
    ep = run_episode(spec)
    log = ep.log
    return Trace(run, ep.metrics, log.t.copy(), log.truth_hand.copy(), log.truth_joints.copy(),
                 log.truth_target[-1].copy(), log.hand_smooth.copy(), log.target_smooth.copy(),
                 spec.scenario.planar, log.truth_target_px.copy(), log.truth_hand_px.copy(),
                 log.hand_valid & log.target_valid, int(log.camera.width))


class Progress:
    """A one-line progress bar on a text stream (stderr): ``[####....] 12/40 30 s  name``."""

    def __init__(self, total: int, stream=None, width: int = 30) -> None:
        self.total, self.done, self.width = max(total, 1), 0, width
        self.stream = stream
        self.t0 = time.perf_counter()

    def tick(self, what: str) -> None:
        self.done += 1
        if self.stream is None:
            return
        n = int(self.width * self.done / self.total)
        elapsed = time.perf_counter() - self.t0
        self.stream.write(f"\r[{'#' * n}{'.' * (self.width - n)}] {self.done}/{self.total} "
                          f"{elapsed:5.0f} s  {what[:48]:<48}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_episodes(runs: list[Run], geometry: Geometry, plan: PaperPlan, workers: int = 2,
                 progress: Progress | None = None) -> dict[Run, Trace]:
    """Run episodes, on ``workers`` processes (1: in this process); return run -> trace."""
    progress = progress or Progress(len(runs))
    out: dict[Run, Trace] = {}
    with local_pool(workers) as pool:
        for r, tr in run_each(_run_one, _longest_first(runs), geometry, plan, executor=pool):
            out[r] = tr
            progress.tick(r.name)
    return out


def _longest_first(runs: list[Run]) -> list[Run]:
    """Turning runs first (they take longest), for a balanced pool."""
    return sorted(runs, key=lambda r: (r.turn is None, r.law != "cvs"))


def distance_to_path_mm(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Distance of each point of P, shape (N, 3) [m], to the polyline Q, shape (M, 3) [m]
    (nearest point on any of its segments) -> shape (N,) [mm]."""
    P, Q = np.asarray(P, dtype=float), np.asarray(Q, dtype=float)
    if len(Q) == 1:
        return np.linalg.norm(P - Q[0], axis=1) * 1e3
    A, D = Q[:-1], np.diff(Q, axis=0)
    dd = np.einsum("ij,ij->i", D, D)
    s = np.einsum("nmj,mj->nm", P[:, None, :] - A[None], D) / np.where(dd > 0, dd, 1.0)
    C = A[None] + np.clip(s, 0.0, 1.0)[..., None] * D[None]
    return np.min(np.linalg.norm(P[:, None, :] - C, axis=-1), axis=1) * 1e3


def hand_path_distance_mm(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two hand paths (polylines), shape (N, 3) and
    (M, 3) [m] -> [mm]: the largest distance from a point of either path to the other path,
    i.e. the worst deviation of one path from the other."""
    return float(max(np.max(distance_to_path_mm(a, b)), np.max(distance_to_path_mm(b, a))))


# ----- the model-based experiments --------------------------------------------------------------
def _verdict(held: bool, partly: bool) -> str:
    return VERDICTS[0] if held else VERDICTS[1] if partly else VERDICTS[2]


def geometry_result(study: GeometryStudy, figures: list[str]) -> ExperimentResult:
    """Sec 2.4: eq (5) over the fitting region against the paper's eq (6)."""
    f10, fd = study.fit_paper_grid, study.fit
    R_p = np.array(PAPER["R"])
    dev10 = float(np.max(np.abs(f10.R - R_p) / np.abs(R_p)) * 100)
    devd = float(np.max(np.abs(fd.R - R_p) / np.abs(R_p)) * 100)
    n = {"R_10deg": np.round(f10.R, 3).tolist(), "C_10deg": np.round(f10.C, 3).tolist(),
         "R_dense": np.round(fd.R, 3).tolist(), "C_dense": np.round(fd.C, 3).tolist(),
         "dense_step_deg": study.step_deg, "max_dev_R_10deg_pct": dev10,
         "max_dev_R_dense_pct": devd, "rms_dense_deg": np.degrees(fd.rms).round(3).tolist(),
         "samples_dense": fd.samples}
    claims = [Claim(
        "The least-squares fit of j = R V + C (eq 5) over j0 = 0, 20 <= j1 <= 60, 60 <= j2 <= 100 "
        "deg in the level plane gives eq (6) (Sec 2.4).",
        f"R = {PAPER['R']}, C = {PAPER['C']}",
        f"10-degree grid: R = {fmt(n['R_10deg'])}, C = {fmt(n['C_10deg'])} (largest relative "
        f"deviation of R {fmt(dev10)} %); {fmt(study.step_deg)}-degree grid ({fd.samples} samples): "
        f"R = {fmt(n['R_dense'])}, C = {fmt(n['C_dense'])} ({fmt(devd)} %), rms residual "
        f"(j1, j2) = {fmt(n['rms_dense_deg'])} deg",
        _verdict(dev10 <= EQ6_HELD_PCT, dev10 <= EQ6_PARTLY_PCT),
        f"held if R deviates by at most {fmt(EQ6_HELD_PCT)} % (partly: {fmt(EQ6_PARTLY_PCT)} %). "
        "The paper's digits come out on a 10-degree joint grid; a dense grid weighs the region "
        f"evenly and moves R by up to {fmt(devd)} %, so the paper most likely sampled every 10 "
        "degrees. Our geometry is the paper's Sec 2.1 numbers.")]
    notes = ("Model-based: eq (1) and eq (2) on joint grids over the fitting region, no images. "
             "Fig 2: lines of constant j1 and j2 in x-z, true (solid) and through eq (5) "
             "(dotted); Fig 4: binocular visual space (solid) and the linear retina space of eq (4) "
             "around (9, 0, 0) deg (dotted); Fig 6: the joint grid in (gamma, theta).")
    return ExperimentResult("geometry", "Geometry of Sec 2: eq (6), Figs 2, 4 and 6", claims, n,
                            figures=figures, notes=notes)


def design_result(study: GeometryStudy, figures: list[str], study_step_deg: float) -> ExperimentResult:
    """Sec 2.5: the design criterion SSD against W (Fig 7), K and G (Fig 8)."""
    K, G = study.KG_mm[..., 0], study.KG_mm[..., 1]
    i_paper = np.unravel_index(np.argmin(np.abs(K - PAPER["KG_opt_mm"][0])
                                         + np.abs(G - PAPER["KG_opt_mm"][1])), K.shape)
    i_human = np.unravel_index(np.argmin(np.abs(K - PAPER["human_WKG_mm"][1])
                                         + np.abs(G - PAPER["human_WKG_mm"][2])), K.shape)
    ssd_min = float(np.min(study.ssd_KG))
    n = {"W_opt_mm": study.W_opt_mm,
         "K_opt_at_G0_mm": float(study.K_mm[np.argmin(study.ssd_K)]),
         "G_opt_at_Km200_mm": float(study.G_mm[np.argmin(study.ssd_G)]),
         "KG_grid_opt_mm": study.KG_opt_mm,
         "KG_grid_K_range_mm": [float(K.min()), float(K.max())],
         "KG_grid_G_range_mm": [float(G.min()), float(G.max())],
         "ssd_KG_min_rad2": ssd_min,
         "ssd_at_paper_KG_rad2": float(study.ssd_KG[i_paper]),
         "ssd_paper_over_min": float(study.ssd_KG[i_paper] / ssd_min),
         "ssd_human_over_min": float(study.ssd_KG[i_human] / ssd_min),
         "ssd_W_at_paper_over_min": float(study.ssd_W[np.argmin(np.abs(study.W_mm - PAPER["W_opt_mm"]))]
                                          / np.min(study.ssd_W)),
         "study_step_deg": float(study_step_deg)}
    dW = abs(n["W_opt_mm"] - PAPER["W_opt_mm"])
    kg_ok = (abs(n["K_opt_at_G0_mm"] - PAPER["KG_opt_mm"][0]) <= KG_HELD_MM
             and abs(n["G_opt_at_Km200_mm"] - PAPER["KG_opt_mm"][1]) <= KG_HELD_MM)
    at_edge = (n["KG_grid_opt_mm"][0] in n["KG_grid_K_range_mm"]
               or n["KG_grid_opt_mm"][1] in n["KG_grid_G_range_mm"])
    claims = [
        Claim("SSD against W at K = -200, G = 0 has its minimum at W = -160 mm (Fig 7).",
              "W_opt = -160 mm",
              f"W_opt = {fmt(n['W_opt_mm'])} mm on a 5 mm grid (SSD at -160 mm is "
              f"{fmt(n['ssd_W_at_paper_over_min'])} x the minimum)",
              _verdict(dW <= W_HELD_MM, dW <= W_PARTLY_MM),
              f"held if within {fmt(W_HELD_MM)} mm (partly: {fmt(W_PARTLY_MM)} mm); the SSD curve "
              "is shallow around its minimum."),
        Claim("At W = -160 mm the optimal (K, G) is nearly (-200, 0) mm; (W, K, G) = "
              "(-200, -200, 0) is almost optimal and close to a human's (-200, -200, 50) (Fig 8).",
              "(K, G)_opt ~ (-200, 0) mm",
              f"along K (G = 0): K_opt = {fmt(n['K_opt_at_G0_mm'])} mm; along G (K = -200): "
              f"G_opt = {fmt(n['G_opt_at_Km200_mm'])} mm; (K, G) grid minimum "
              f"{fmt(n['KG_grid_opt_mm'])} mm on K {fmt(n['KG_grid_K_range_mm'])}, G "
              f"{fmt(n['KG_grid_G_range_mm'])} mm; SSD at (-200, 0) is "
              f"{fmt(n['ssd_paper_over_min'])} x the grid minimum, at the human (-200, 50) "
              f"{fmt(n['ssd_human_over_min'])} x",
              _verdict(kg_ok, n["ssd_paper_over_min"] <= SSD_FLAT),
              f"held if both 1-D optima lie within {fmt(KG_HELD_MM)} mm of (-200, 0); partly if SSD "
              f"there is within {fmt(SSD_FLAT)} x the minimum. "
              + ("The grid minimum lies on the grid's edge: SSD keeps falling as the head moves "
                 "further from the shoulder in K, so our criterion has no interior optimum in K. "
                 if at_edge else "")
              + "Likely reason: the paper's SSD may weigh the data differently (its units, grid "
                "or region in y); in our eq (1)-(2) model the optimum in K and G is shallow and "
                "lies elsewhere.")]
    notes = (f"Model-based: the SSD of the eq (5) fit [rad^2] with the head moved, each on a "
             f"{fmt(n['study_step_deg'])}-degree joint grid over the fitting region; W, K, G in "
             "Sigma_0 (y down, so K = -200 mm is 200 mm above the shoulder).")
    return ExperimentResult("design", "Design study of Sec 2.5: Figs 7 and 8", claims, n,
                            figures=figures, notes=notes)


def attraction_result(a: AttractionAnalysis, figures: list[str]) -> ExperimentResult:
    """Sec 4: the domain of attraction around the centre of the fitting region."""
    d = a.to_dict()
    img = d["simulated_basin_image_loop"]
    n = {k: d[k] for k in ("U0", "U0_movable", "region_fraction", "region_fraction_movable",
                           "dUdt_nonpositive_in_region", "max_dUdt_in_region",
                           "simulated_basin_fraction", "simulated_basin_fraction_in_region",
                           "basin_starts", "target_joints_deg", "movable", "grid_deg")}
    n["image_loop_fraction"] = img["fraction"] if img else None
    n["image_loop_fraction_in_region"] = img["fraction_in_region"] if img else None
    n["image_loop_starts"] = img["starts"] if img else None
    full = n["region_fraction_movable"] >= 0.999
    sim_all = n["simulated_basin_fraction_in_region"] >= 0.999
    claims = [
        Claim("The domain of attraction found with the manipulator's movable area and the flow on "
              "its boundary (the dark shade of Figs 9, 10) is large enough to include the region "
              "where the linearisation is carried out (Sec 4).",
              "the dark-shaded domain contains the fitting region",
              f"U0 = {fmt(n['U0_movable'])} rad^2 within the movable area "
              f"({', '.join(n['movable']) or 'joint limits'}), covering "
              f"{_pct(n['region_fraction_movable'])} of the region; strictly (no movable area) "
              f"U0 = {fmt(n['U0'])} rad^2, {_pct(n['region_fraction'])}",
              _verdict(full, sim_all or n["dUdt_nonpositive_in_region"]),
              "held if the certified level set covers the whole region; partly if it does not but "
              "dU/dt <= 0 in the whole region or every simulated start in it converges. A level "
              "set of U = |e_V|^2/2 is a disc in (gamma, theta); the region is long and thin "
              "there, so the largest disc that avoids dU/dt > 0 and the flow leaving the movable "
              "area cannot hold all of it."),
        Claim("The light-shaded set (dU/dt <= 0) is presumably in the domain of attraction too: "
              "trajectories from anywhere in the region converge to the target (Sec 4).",
              "dU/dt <= 0 on the light-shaded region; convergence from the region",
              f"dU/dt <= 0 at every grid point of the region: {fmt(n['dUdt_nonpositive_in_region'])} "
              f"(largest {fmt(n['max_dUdt_in_region'])}); kinematic closed loop of eq (7): "
              f"{_pct(n['simulated_basin_fraction'])} of {n['basin_starts']} starts over the joint "
              f"limits converge, {_pct(n['simulated_basin_fraction_in_region'])} of those in the "
              "region" + (f"; image-feature kinematic loop (gaze on): {_pct(n['image_loop_fraction'])} "
                          f"of {fmt(n['image_loop_starts'])} starts, "
                          f"{_pct(n['image_loop_fraction_in_region'])} in the region"
                          if n["image_loop_starts"] else ""),
              _verdict(n["dUdt_nonpositive_in_region"] and sim_all, sim_all),
              "held if dU/dt <= 0 throughout the region and every simulated start there converges.")]
    notes = (f"Planar eq (10)-(13) with the servo's model-based R (1-degree grid), target at the "
             f"centre of the fitting region j = {fmt(n['target_joints_deg'])} deg (the paper does "
             f"not give its target), grid {fmt(n['grid_deg'])} deg. Light grey: U < U0 strictly; "
             "dark grey: within the movable area; red: dU/dt > 0.")
    return ExperimentResult("attraction", "Domain of attraction of Sec 4: Figs 9 and 10", claims, n,
                            figures=figures, notes=notes)


# ----- the PyBullet experiments -----------------------------------------------------------------
def _kinematic_run(run: Run, geometry: Geometry, plan: PaperPlan):
    """The same episode in the kinematic model of :mod:`servo.kinematic` (no images)."""
    spec = run.spec(geometry, plan)
    cam = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
    task = ServoTask(build_law(spec, cam), gain=spec.gain, vmax=spec.vmax,
                     joint_lower=geometry.joint_lower, joint_upper=geometry.joint_upper)
    return simulate(task, geometry, spec.scenario.start_joints, spec.scenario.target, camera=cam,
                    gaze=GazeControl(cam) if spec.gaze else GazeOff(), turn=spec.camera_turn,
                    max_time=spec.loop.max_time_s, tol_px=spec.loop.tol_px)


def _in_region(j_deg: np.ndarray) -> bool:
    (a1, b1), (a2, b2) = PAPER_REGION_DEG["j1"], PAPER_REGION_DEG["j2"]
    return bool(a1 - 1e-6 <= j_deg[1] <= b1 + 1e-6 and a2 - 1e-6 <= j_deg[2] <= b2 + 1e-6)


def trajectory_result(traces: dict[Run, Trace], plan: PaperPlan, geometry: Geometry,
                      kinematic: dict[Run, object], figures: list[str]) -> ExperimentResult:
    """Sec 5.2: joint-path straightness of L-VS against C-VS, and simulation vs 'experiment'."""
    rows, n = [], {"episodes": {}}
    ratios: dict[str, dict[str, float]] = {}
    for s in plan.scenarios:
        sc = SCENARIOS[s](geometry)
        inside = (_in_region(np.degrees(sc.start_joints))
                  and _in_region(np.degrees(sc.target_joints(geometry))))
        for law in plan.laws:
            r = Run(s, law)
            m, k = traces[r].metrics, kinematic.get(r)
            kd = joint_path_deviation_deg(k.joints) if k is not None else None
            dk = hand_path_distance_mm(traces[r].hand, k.hand) if k is not None else None
            n["episodes"][r.name] = {"stop_reason": m["stop_reason"], "final_error_mm": m["final_error_mm"],
                                     "joint_path_deviation_deg": m["joint_path_deviation_deg"],
                                     "kinematic_joint_path_deviation_deg": kd,
                                     "loop_vs_kinematic_mm": dk,
                                     "time_to_converge_s": m["time_to_converge_s"],
                                     "hand_path_length_mm": m["hand_path_length_mm"]}
            rows.append([s, "yes" if inside else "no", law, m["stop_reason"], m["final_error_mm"],
                         m["time_to_converge_s"], m["joint_path_deviation_deg"], kd,
                         m["hand_path_length_mm"], dk])
        cvs = traces[Run(s, "cvs")].metrics["joint_path_deviation_deg"] if "cvs" in plan.laws else None
        for law in plan.laws:
            if law != "cvs" and cvs:
                ratios.setdefault(s, {})[law] = traces[Run(s, law)].metrics["joint_path_deviation_deg"] / cvs
    n["ratio_lvs_over_cvs"] = ratios
    region_s = [s for s in plan.scenarios if s in ("region", "region-back")]
    paper_s = [s for s in plan.scenarios if s.startswith("paper")]

    def ratio_text(ss):
        return "; ".join(f"{s} {law}: {fmt(ratios[s][law])}" for s in ss for law in ratios.get(s, {}))

    def straight(ss):
        v = [ratios[s][law] for s in ss for law in ratios.get(s, {})]
        return (all(x <= STRAIGHT_RATIO for x in v) and bool(v), any(x <= STRAIGHT_RATIO for x in v))

    claims = []
    if region_s:
        held, partly = straight(region_s)
        claims.append(Claim(
            "L-VS's joint trajectories are almost straight, C-VS's tortuous, because L-VS works in "
            "(a linear image of) joint space and C-VS in Cartesian space (Sec 5.2); checked inside "
            "the fitting region, both directions, both forms of eq (4).",
            "qualitative (figure of joint motions not printed)",
            f"joint_path_deviation_deg L-VS / C-VS: {ratio_text(region_s)}",
            _verdict(held, partly),
            f"held if L-VS's deviation is at most {fmt(STRAIGHT_RATIO)} of C-VS's on every pair "
            "(issue 5). Inside the region the map of eq (6) is accurate, so eq (7) moves the "
            "joints nearly along a line; C-VS moves the hand nearly along a line in space, "
            "which bows in joint space."))
    if paper_s:
        held, partly = straight(paper_s)
        claims.append(Claim(
            "The same in the paper's two situations, (x, z) = (-300, 200) <-> (100, 300) mm (Sec 5.2).",
            "L-VS almost straight, C-VS tortuous",
            f"joint_path_deviation_deg L-VS / C-VS: {ratio_text(paper_s)}",
            _verdict(held, partly),
            f"same threshold ({fmt(STRAIGHT_RATIO)}). These start and end points lie outside the "
            "fitting region (see the table), where eq (6) is a poor fit of the true map, so "
            "L-VS's path in joint space bows as well."))
    conv = [traces[Run(s, law)].converged_within for s in plan.scenarios for law in plan.laws]
    n["converged_within"] = int(sum(conv))
    n["episodes_total"] = len(conv)
    claims.append(Claim(
        "Both schemes bring the hand to the target in both situations (Fig 12).",
        "both converge (figure)",
        f"{n['converged_within']} of {n['episodes_total']} episodes converged with final_error_mm "
        f"<= {fmt(FINAL_MM)}",
        _verdict(all(conv), any(conv)),
        f"converged = the loop's criterion (image error below tolerance for 10 frames) and the true "
        f"3-D error <= {fmt(FINAL_MM)} mm (issue 5's bound at 320x240)."))
    if kinematic:
        lv = [n["episodes"][r.name]["loop_vs_kinematic_mm"] for r in kinematic if r.law != "cvs"]
        cv = [n["episodes"][r.name]["loop_vs_kinematic_mm"] for r in kinematic if r.law == "cvs"]
        n["loop_vs_kinematic_lvs_max_mm"] = max(lv) if lv else None
        n["loop_vs_kinematic_cvs_max_mm"] = max(cv) if cv else None
        lv_ok = bool(lv) and max(lv) <= PATH_CHANGED_MM
        cv_diff = bool(cv) and max(cv) > PATH_CHANGED_MM
        claims.append(Claim(
            "The trajectories of L-VS do not differ between simulation and experiment, whereas "
            "those of C-VS do: L-VS is robust to calibration error (Sec 5.2). Our analogue: the "
            "kinematic model (simulation) against the PyBullet image loop (experiment).",
            "L-VS: same; C-VS: different",
            f"largest hand-path distance, PyBullet loop vs kinematic model: L-VS "
            f"{fmt(n['loop_vs_kinematic_lvs_max_mm'])} mm, C-VS {fmt(n['loop_vs_kinematic_cvs_max_mm'])} mm",
            _verdict(lv_ok and cv_diff, lv_ok),
            f"held if L-VS's paths agree within {fmt(PATH_CHANGED_MM)} mm and C-VS's do not. Our "
            "C-VS is told the true parameters here, so it has no calibration error to expose "
            "(the calibration experiment below gives it one)"
            + ("; and C-VS's paths agree even more closely than L-VS's. Not investigated; a "
               "plausible cause: C-VS drives its error along a straight line, which lag (tracker "
               "smoothing, motor tracking) only slows, while L-VS's path curves and the same lag "
               "shifts it." if lv and cv and max(cv) < max(lv) else ".")))
    table = Table("Trajectory comparison in the PyBullet loop (gaze on, 320x240); kinematic model "
                  "beside it", ["scenario", "in region", "law", "stop", "final error [mm]",
                                "time [s]", "joint path dev [deg]", "kinematic model dev [deg]",
                                "hand path [mm]", "loop vs model [mm]"], rows)
    notes = ("PyBullet, image in the loop: `lvs servo` defaults (320x240, supersampled marker "
             "windows, gain 1.5/s, gaze on). joint_path_deviation_deg = largest distance of the "
             "(j0, j1, j2) path from the straight segment between its ends. `region` is (j1, j2) = "
             "(55, 95) -> (25, 65) deg, `region-back` the reverse; `paper-1` is the paper's first "
             "situation, `paper-2` the second. Distances between hand paths are symmetric "
             "Hausdorff distances.")
    return ExperimentResult("trajectory", "Trajectory comparison of Sec 5.2: L-VS against C-VS "
                            "(Fig 12)", claims, n, [table], figures, notes)


def calibration_result(traces: dict[Run, Trace], plan: PaperPlan,
                       figures: list[str]) -> ExperimentResult:
    """Abstract and Sec 5.2: each miscalibration knob for C-VS, and L-VS under the same knobs."""
    rows, n = [], {"episodes": {}}
    lvs_dm, lvs_dp, cvs_dp, cvs_ok, cvs_n = [], [], [], 0, 0
    cvs_by_knob: dict[str, list[float]] = {}
    for s in plan.knob_scenarios:
        base = {law: traces[Run(s, law)] for law in ("lvs-atan", "cvs")}
        for law, knobs in (("cvs", plan.cvs_knobs), ("lvs-atan", plan.lvs_knobs)):
            b = base[law]
            rows.append([s, law, "none (calibrated)", b.metrics["stop_reason"],
                         b.metrics["final_error_mm"], b.metrics["joint_path_deviation_deg"], 0.0, 0.0])
            for k in knobs:
                tr = traces[Run(s, law, knob=k)]
                m = tr.metrics
                dm = (abs(m["final_error_mm"] - b.metrics["final_error_mm"])
                      if m["final_error_mm"] is not None and b.metrics["final_error_mm"] is not None
                      else None)
                dp = hand_path_distance_mm(tr.hand, b.hand)
                n["episodes"][tr.run.name] = {"stop_reason": m["stop_reason"],
                                              "final_error_mm": m["final_error_mm"],
                                              "final_error_change_mm": dm, "path_change_mm": dp,
                                              "joint_path_deviation_deg": m["joint_path_deviation_deg"]}
                rows.append([s, law, k, m["stop_reason"], m["final_error_mm"],
                             m["joint_path_deviation_deg"], dm, dp])
                if law == "lvs-atan":
                    lvs_dm.append(dm if dm is not None else math.inf)
                    lvs_dp.append(dp)
                else:
                    cvs_dp.append(dp)
                    cvs_by_knob.setdefault(k, []).append(dp)
                    cvs_n += 1
                    cvs_ok += tr.converged_within
    n["lvs_max_final_error_change_mm"] = max(lvs_dm) if lvs_dm else None
    n["lvs_max_path_change_mm"] = max(lvs_dp) if lvs_dp else None
    n["cvs_max_path_change_mm"] = max(cvs_dp) if cvs_dp else None
    n["cvs_median_path_change_mm"] = float(np.median(cvs_dp)) if cvs_dp else None
    n["cvs_knob_runs_changed"] = int(sum(d > PATH_CHANGED_MM for d in cvs_dp))
    n["cvs_knob_runs"] = cvs_n
    n["cvs_knob_runs_converged_within"] = int(cvs_ok)
    n["cvs_knobs_without_effect"] = [k for k, v in cvs_by_knob.items() if max(v) < 1e-6]
    n["cvs_knob_largest_effect"] = (max(cvs_by_knob, key=lambda k: max(cvs_by_knob[k]))
                                    if cvs_by_knob else None)
    lv_ok = bool(lvs_dm) and max(lvs_dm) <= UNCHANGED_MM and max(lvs_dp) <= UNCHANGED_MM
    claims = [
        Claim("L-VS uses neither camera nor arm parameters nor angle readings, so its positioning "
              "precision is unchanged by calibration error (abstract, Sec 3).",
              "precision unchanged despite calibration error",
              f"over {len(lvs_dm)} knob runs: largest change of L-VS's final error "
              f"{fmt(n['lvs_max_final_error_change_mm'])} mm, of its hand path "
              f"{fmt(n['lvs_max_path_change_mm'])} mm",
              _verdict(lv_ok, bool(lvs_dm) and max(lvs_dm) <= UNCHANGED_MM),
              f"held if both stay within {fmt(UNCHANGED_MM)} mm (issue 5). The knobs change only "
              "what C-VS believes; L-VS's law never reads them, and the episodes are "
              "deterministic, so its runs repeat exactly." if lvs_dm else "no L-VS knob runs"),
        Claim("C-VS's trajectories change with calibration error (they differ between simulation "
              "and experiment, Sec 5.2).",
              "C-VS trajectories differ",
              f"C-VS's hand path moved by more than {fmt(PATH_CHANGED_MM)} mm in "
              f"{n['cvs_knob_runs_changed']} of {cvs_n} knob runs (median "
              f"{fmt(n['cvs_median_path_change_mm'])} mm, largest {fmt(n['cvs_max_path_change_mm'])} mm)",
              _verdict(cvs_n > 0 and 2 * n["cvs_knob_runs_changed"] >= cvs_n,
                       n["cvs_knob_runs_changed"] > 0),
              "held if at least half of the knob runs move C-VS's path beyond "
              f"{fmt(PATH_CHANGED_MM)} mm. A wrong Jacobian in eq (14) changes the direction C-VS "
              "moves in, not the image goal it moves to; small errors bend the path little"
              + (f"; the largest effect is {n['cvs_knob_largest_effect']}" if cvs_by_knob else "")
              + (f". {', '.join(n['cvs_knobs_without_effect'])} leave(s) C-VS exactly unchanged: "
                 "eq (14)'s image Jacobian depends on the point relative to the cameras, and a "
                 "wrongly believed head position shifts the triangulated point and the cameras "
                 "alike." if any(k.startswith("camera_position") for k in n["cvs_knobs_without_effect"])
                 else ".")),
        Claim("Conventional (image-Jacobian) servoing needs an accurate estimate of the parameters "
              "for stable convergence (Sec 1).",
              "convergence sensitive to parameter changes",
              f"C-VS converged within {fmt(FINAL_MM)} mm in {n['cvs_knob_runs_converged_within']} of "
              f"{cvs_n} knob runs",
              _verdict(cvs_n > 0 and 2 * n["cvs_knob_runs_converged_within"] < cvs_n,
                       n["cvs_knob_runs_converged_within"] < cvs_n),
              "held if most knob runs fail; partly if some do. Eq (14) drives the measured image "
              "difference to zero; a wrong Jacobian only has to keep -J_true J_believed^-1 "
              "positive definite along the path for the loop to converge to the same image goal, "
              "which these error sizes do.")]
    table = Table("Calibration error: each knob changes only what C-VS believes (PyBullet loop, "
                  "gaze on); changes against the calibrated run of the same law",
                  ["scenario", "law", "knob", "stop", "final error [mm]", "joint path dev [deg]",
                   "final error change [mm]", "hand path change [mm]"], rows)
    notes = ("Knobs as `lvs servo --miscalibrate`: camera_position_mm (offset of the believed "
             "head on x, y and z), baseline_pct, focal_pct, camera_angle_deg (offset of every "
             "angle reading), link_pct, camera_angles=frozen (first reading kept).")
    return ExperimentResult("calibration", "Calibration error (abstract, Secs 3 and 5.2)", claims, n,
                            [table], figures, notes)


def _ended_within(tr: Trace) -> bool:
    """The run ended with the true 3-D error <= :data:`FINAL_MM` (converged or timed out)."""
    e = tr.metrics["final_error_mm"]
    return e is not None and e <= FINAL_MM and tr.metrics["stop_reason"] in ("converged", "timeout")


def _edge_px(tr: Trace) -> float:
    """Smallest distance of the target's true projection from an image's left or right border
    over the run [px] (pixel centres 0..W-1)."""
    W = tr.image_width
    u = tr.target_true_px[:, :2]
    return float(np.nanmin(np.minimum(u, W - 1 - u)))


def camera_turn_result(traces: dict[Run, Trace], plan: PaperPlan,
                       figures: list[str]) -> ExperimentResult:
    """Sec 5.3: cameras turning (unmeasured) against fixed cameras."""
    rows, n = [], {"episodes": {}}
    lvs_dev_pct, lvs_dev_mm, lvs_ok, lvs_close = [], [], [], []
    cvs_rows = {"frozen": [], "measured": []}

    def add(tr: Trace, ref: Trace, group: str):
        m = tr.metrics
        d = hand_path_distance_mm(tr.hand, ref.hand)
        pct = 100 * d / ref.metrics["hand_path_length_mm"] if ref.metrics["hand_path_length_mm"] else None
        tail = tr.tail_image_error_px()
        dev = distance_to_path_mm(tr.hand, ref.hand)
        t_worst = float(tr.t[int(np.argmax(dev))])
        t_drop, sep = tr.dropouts()
        n["episodes"][tr.run.name] = {"stop_reason": m["stop_reason"], "final_error_mm": m["final_error_mm"],
                                      "final_image_error_px": m["final_image_error_px"],
                                      "tail_image_error_px": tail,
                                      "deviation_from_fixed_mm": d, "deviation_pct_of_path": pct,
                                      "t_worst_deviation_s": t_worst,
                                      "dropout_frames": len(t_drop),
                                      "dropout_t_s": t_drop.round(3).tolist(),
                                      "dropout_separation_px": sep.round(2).tolist()}
        rows.append([tr.run.scenario, tr.run.law + ("" if tr.run.knob is None else " frozen"),
                     group, tr.run.turn, m["stop_reason"], m["final_error_mm"],
                     m["final_image_error_px"], tail, m["time_to_converge_s"], d, pct, t_worst,
                     len(t_drop), f"{fmt(float(t_drop.min()))}-{fmt(float(t_drop.max()))}"
                     if len(t_drop) else "-"])
        return d, pct

    for s in plan.turn_scenarios:
        for phase in plan.turn_phases:
            for f in plan.turn_forms:
                tr = traces[Run(s, f, turn=phase)]
                d, pct = add(tr, traces[Run(s, f)], "gaze on")
                lvs_dev_mm.append(d)
                lvs_dev_pct.append(pct)
                lvs_ok.append(tr.converged_within)
                e = tr.metrics["final_error_mm"]
                lvs_close.append(e is not None and e <= FINAL_MM)
            for variant in plan.turn_cvs:
                knob = "camera_angles=frozen" if variant == "frozen" else None
                tr = traces[Run(s, "cvs", knob=knob, turn=phase)]
                d, pct = add(tr, traces[Run(s, "cvs", knob=knob)], "gaze on")
                cvs_rows[variant].append((tr, d))
    off_dev, off_ok = [], []
    for s in plan.gaze_off_scenarios:
        for phase in plan.turn_phases:
            tr = traces[Run(s, "lvs-atan", turn=phase, gaze=False)]
            d, _ = add(tr, traces[Run(s, "lvs-atan", gaze=False)], "gaze off")
            off_dev.append(d)
            off_ok.append(tr.converged_within)
    n["lvs_worst_deviation_mm"] = max(lvs_dev_mm) if lvs_dev_mm else None
    n["lvs_worst_deviation_pct"] = max(lvs_dev_pct) if lvs_dev_pct else None
    n["lvs_turn_runs"] = len(lvs_ok)
    n["lvs_turn_converged_within"] = int(sum(lvs_ok))
    n["lvs_turn_final_within"] = int(sum(lvs_close))
    n["lvs_turn_max_final_error_mm"] = max((traces[Run(s, f, turn=p)].metrics["final_error_mm"] or math.inf)
                                           for s in plan.turn_scenarios for p in plan.turn_phases
                                           for f in plan.turn_forms) if lvs_ok else None
    timeouts = [n["episodes"][Run(s, f, turn=p).name] for s in plan.turn_scenarios
                for p in plan.turn_phases for f in plan.turn_forms]
    timeouts = [e for e in timeouts if e["stop_reason"] == "timeout"]
    n["lvs_turn_timeouts"] = len(timeouts)
    n["lvs_turn_timeout_tail_px_max"] = max((e["tail_image_error_px"] for e in timeouts), default=None)
    n["lvs_turn_timeout_final_mm_max"] = max((e["final_error_mm"] for e in timeouts), default=None)
    n["cvs_measured_turn_timeouts"] = sum(tr.metrics["stop_reason"] == "timeout"
                                          for tr, _ in cvs_rows["measured"])
    for variant, items in cvs_rows.items():
        n[f"cvs_{variant}_turn_runs"] = len(items)
        n[f"cvs_{variant}_turn_converged_within"] = int(sum(t.converged_within for t, _ in items))
        n[f"cvs_{variant}_worst_deviation_mm"] = max((d for _, d in items), default=None)
    n["gaze_off_runs"] = len(off_ok)
    n["gaze_off_converged_within"] = int(sum(off_ok))
    n["gaze_off_worst_deviation_mm"] = max(off_dev) if off_dev else None
    by = lambda f: max((n["episodes"][Run(s, f, turn=p).name]["deviation_from_fixed_mm"]  # noqa: E731
                        for s in plan.turn_scenarios for p in plan.turn_phases), default=None)
    n["lvs_worst_deviation_by_form_mm"] = {f: by(f) for f in plan.turn_forms}
    worst_pct = n["lvs_worst_deviation_pct"]
    near, seps, n_drop = 0, [], 0
    for s in plan.turn_scenarios:
        for p in plan.turn_phases:
            for f in plan.turn_forms:
                e = n["episodes"][Run(s, f, turn=p).name]
                n_drop += e["dropout_frames"] > 0
                seps += e["dropout_separation_px"]
                near += any(0 <= e["t_worst_deviation_s"] - t <= 1.0 for t in e["dropout_t_s"])
    fixed_drop = sum(len(traces[Run(s, f)].dropouts()[0]) > 0 for s in plan.turn_scenarios
                     for f in plan.turn_forms)
    n["lvs_turn_runs_with_dropouts"] = n_drop
    n["lvs_turn_worst_within_1s_of_dropout"] = near
    n["lvs_fixed_runs_with_dropouts"] = fixed_drop
    n["dropout_separation_px_range"] = [min(seps), max(seps)] if seps else None
    amp = f"+-{fmt(plan.turn_amp_deg)} deg at {fmt(plan.turn_freq_hz)} Hz"
    claims = [
        Claim(f"Turning the cameras (about 1 Hz, by hand, angles not measured) has a very small "
              f"influence on the hand's trajectory (Sec 5.3, Fig 13). Ours: {amp}, gaze on.",
              "influence very small (figure)",
              f"worst deviation from the fixed-camera path over {len(lvs_dev_mm)} L-VS runs: "
              f"{fmt(n['lvs_worst_deviation_mm'])} mm ({fmt(worst_pct)} % of the path length); by "
              "form: " + ", ".join(f"{f} {fmt(v)} mm"
                                  for f, v in n["lvs_worst_deviation_by_form_mm"].items()),
              _verdict(worst_pct is not None and worst_pct <= TURN_SMALL_PCT,
                       worst_pct is not None and worst_pct <= TURN_PARTLY_PCT),
              f"held if the worst deviation is at most {fmt(TURN_SMALL_PCT)} % of the fixed-camera "
              f"path length (partly: {fmt(TURN_PARTLY_PCT)} %); the paper gives no number. L-VS "
              "reads no camera angle; turning enters only through eq (4)'s conversion of image "
              "offsets, exact in the atan form for the pans, approximate in the linear one. "
              + (f"Besides, in {n_drop} of {len(lvs_dev_mm)} turning runs (and {fixed_drop} of "
                 f"{len(plan.turn_scenarios) * len(plan.turn_forms)} fixed-camera runs) the tracker "
                 "lost a feature for a few frames (true hand-target separation in the image "
                 f"{fmt(n['dropout_separation_px_range'][0])} to "
                 f"{fmt(n['dropout_separation_px_range'][1])} px there); the smoother's coast then "
                 "kicks the law, more so with the cameras moving. In "
                 f"{near} of {len(lvs_dev_mm)} turning runs the worst deviation came within 1 s "
                 "after such a dropout (table; Fig 13, lower panels)." if n_drop else "")),
        Claim("The image error between hand and target converges to zero smoothly while the "
              "cameras turn (Sec 5.3, Fig 15).",
              "converges smoothly (figure)",
              f"{n['lvs_turn_converged_within']} of {n['lvs_turn_runs']} L-VS turning runs met the "
              f"loop's convergence criterion with final_error_mm <= {fmt(FINAL_MM)}; "
              f"{n['lvs_turn_final_within']} ended within {fmt(FINAL_MM)} mm in 3-D (largest "
              f"{fmt(n['lvs_turn_max_final_error_mm'])} mm)",
              _verdict(bool(lvs_ok) and all(lvs_ok), bool(lvs_close) and all(lvs_close)),
              "held if every run converges by the loop's criterion (image error below 0.02 px for "
              "10 frames) within 2 mm; partly if every run ends within 2 mm in 3-D but some never "
              "hold the image tolerance for 10 frames. "
              + (f"The {n['lvs_turn_timeouts']} timed-out run(s) ended with a median measured image "
                 f"error of at most {fmt(n['lvs_turn_timeout_tail_px_max'])} px over their last 2 s "
                 f"(tolerance 0.02 px) and at most {fmt(n['lvs_turn_timeout_final_mm_max'])} mm in "
                 "3-D: the hand sits on the target and the tracker's noise with moving cameras "
                 "keeps the error flickering across the tolerance (Fig 15)"
                 + (f"; C-VS with measured angles timed out the same way in "
                    f"{n['cvs_measured_turn_timeouts']} of {len(cvs_rows['measured'])} turning runs."
                    if cvs_rows["measured"] else ".")
                 if timeouts else ""))]
    cvs_f = [tr for tr, _ in cvs_rows["frozen"]]
    if cvs_f:
        fails = [tr for tr in cvs_f if not _ended_within(tr)]
        n["cvs_frozen_turn_failed"] = [tr.run.name for tr in fails]
        n["cvs_frozen_turn_failure_details"] = sorted({tr.metrics["stop_detail"] for tr in fails})
        n["cvs_frozen_worst_deviation_ok_mm"] = max((d for tr, d in cvs_rows["frozen"]
                                                     if _ended_within(tr)), default=None)
        n["cvs_measured_turn_ended_within"] = sum(_ended_within(tr) for tr, _ in cvs_rows["measured"])
        k, bad = len(cvs_f), len(fails)
        claims.append(Claim(
            "Conventional schemes require that the cameras are fixed or that their angles are "
            f"measured accurately (Sec 6). Ours: C-VS with frozen angle readings, cameras turning {amp}.",
            "C-VS needs fixed cameras or measured angles",
            f"C-VS with frozen readings failed (did not end within {fmt(FINAL_MM)} mm) in {bad} of {k} "
            f"runs ({', '.join(n['cvs_frozen_turn_failed']) or 'none'}); the others deviated from "
            f"their fixed-camera path by at most {fmt(n['cvs_frozen_worst_deviation_ok_mm'])} mm"
            + (f"; with measured angles {n['cvs_measured_turn_ended_within']} of "
               f"{n['cvs_measured_turn_runs']} ended within {fmt(FINAL_MM)} mm, worst deviation "
               f"{fmt(n['cvs_measured_worst_deviation_mm'])} mm" if cvs_rows["measured"] else ""),
            _verdict(2 * bad > k, bad > 0),
            "held if most frozen-angle runs fail, partly if some do. "
            + (f"The failures stopped with: {'; '.join(n['cvs_frozen_turn_failure_details'])}. "
               "When the pans turn in opposite directions the vergence changes, and depth "
               "triangulated from stale angles is wrong enough to send the hand off. "
               if fails else "")
            + "Otherwise C-VS's error is the image difference, right whatever the readings; stale "
              "angles only bend its Jacobian."))
    if off_ok:
        offs = [traces[Run(s, "lvs-atan", turn=p, gaze=False)] for s in plan.gaze_off_scenarios
                for p in plan.turn_phases]
        lost = [tr for tr in offs if not _ended_within(tr)]
        n["gaze_off_ended_within"] = len(offs) - len(lost)
        n["gaze_off_failed"] = [tr.run.name for tr in lost]
        n["gaze_off_worst_deviation_ok_mm"] = max((n["episodes"][tr.run.name]["deviation_from_fixed_mm"]
                                                   for tr in offs if _ended_within(tr)), default=None)
        n["gaze_off_lost_target_edge_px"] = min((_edge_px(tr) for tr in lost), default=None)
        claims.append(Claim(
            "The paper's own setting: cameras fixed against turned by hand only, no gaze control "
            f"(Sec 5.3). Ours: L-VS arctangent form, gaze off, {amp}.",
            "influence very small",
            f"{n['gaze_off_ended_within']} of {n['gaze_off_runs']} runs ended within {fmt(FINAL_MM)} mm "
            f"({n['gaze_off_converged_within']} by the loop's criterion), deviating from the fixed-camera "
            f"path by at most {fmt(n['gaze_off_worst_deviation_ok_mm'])} mm; failed: "
            f"{', '.join(n['gaze_off_failed']) or 'none'}",
            _verdict(not lost, len(lost) < len(offs)),
            "held if every run ends within 2 mm. "
            + (f"The failed runs lost the target when the turn brought it within "
               f"{fmt(n['gaze_off_lost_target_edge_px'])} px of the image border (true projection), "
               "where the marker is cut and the tracker gives it up: without gaze control the "
               "paper's situations start with the target some 40 px from the border (gaze on "
               "keeps both markers near the centre)." if lost else "")))
    table = Table(f"Camera turning {amp}, unmeasured, against the same run with fixed cameras "
                  "(deviation = Hausdorff distance between the hand paths)",
                  ["scenario", "law", "gaze", "turn", "stop", "final error [mm]",
                   "final image error [px]", "median image error, last 2 s [px]", "time [s]",
                   "deviation [mm]", "deviation [% of path]", "t of worst deviation [s]",
                   "feature dropouts [frames]", "dropouts at t [s]"],
                  rows)
    notes = ("PyBullet loop, `--camera-turn 5,1` (in-phase: both pans together; opposite: the "
             "right pan mirrored, vergence changes). With gaze on, the fixed-camera reference is "
             "the same run without the disturbance (the gaze still centres hand and target); with "
             "gaze off the cameras are literally fixed.")
    return ExperimentResult("camera_turn", "Camera turning of Sec 5.3: Figs 13-15", claims, n,
                            [table], figures, notes)


# ----- the whole report -------------------------------------------------------------------------
@dataclass
class PaperReport:
    """Every experiment of one run, and how long the run took."""

    plan: PaperPlan
    results: list[ExperimentResult]
    traces: dict[Run, Trace]
    wall_time_s: float
    timings_s: dict[str, float]
    workers: int

    def result(self, key: str) -> ExperimentResult:
        return next(r for r in self.results if r.key == key)

    def to_markdown(self) -> str:
        when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        out = ["# Paper reproduction: Mitsuda et al., *Binocular visual servoing based on linear "
               "time-invariant mapping*", "",
               f"Generated by `lvs experiment paper{' --quick' if self.plan.name == 'quick' else ''}` "
               f"({self.plan.name} plan) on {when}. **Total run time {fmt(self.wall_time_s)} s** "
               f"({len(self.traces)} PyBullet episodes on {self.workers} worker process(es)). "
               "Every number below "
               "comes from this run, except the values quoted as *Paper*.", "",
               "## Verdicts", "", "| # | experiment | claim (paper) | ours | verdict |",
               "|---|---|---|---|---|"]
        for i, r in enumerate(self.results, 1):
            for j, c in enumerate(r.claims, 1):
                out.append(f"| {i}.{j} | {r.key} | {c.claim} | {c.ours} | **{c.verdict}** |")
        out.append("")
        for i, r in enumerate(self.results, 1):
            out.append(r.to_markdown(i))
        out += ["## Run details", "",
                Table("Wall time per stage (the model-based analyses ran while the pool ran the "
                      "episodes)", ["stage", "wall time [s]"],
                      [[k, v] for k, v in self.timings_s.items()]).to_markdown(), "",
                f"Plan: `{json.dumps(_plan_dict(self.plan))}`", ""]
        return "\n".join(out)

    def to_dict(self) -> dict:
        return {"plan": _plan_dict(self.plan), "wall_time_s": self.wall_time_s,
                "timings_s": self.timings_s, "workers": self.workers,
                "episodes": len(self.traces),
                "results": [{"key": r.key, "title": r.title, "verdict": r.verdict,
                             "claims": [c.__dict__ for c in r.claims], "numbers": r.numbers,
                             "figures": r.figures}
                            for r in self.results]}

    def write(self, out_dir: str | Path) -> Path:
        """Write report.md, results.json and episodes/*.json (figures are already there)."""
        out = Path(out_dir)
        (out / "episodes").mkdir(parents=True, exist_ok=True)
        for run, tr in self.traces.items():
            (out / "episodes" / f"{run.slug}.json").write_text(json.dumps(tr.metrics, indent=1))
        (out / "results.json").write_text(json.dumps(_jsonable(self.to_dict()), indent=1))
        tmp = out / "report.md.tmp"
        tmp.write_text(self.to_markdown())
        tmp.replace(out / "report.md")
        return out / "report.md"


def _plan_dict(plan: PaperPlan) -> dict:
    return {k: v for k, v in plan.__dict__.items()}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def run_paper(out_dir: str | Path, plan: PaperPlan | None = None, workers: int = 2,
              progress_stream=sys.stderr, geometry: Geometry | None = None) -> PaperReport:
    """Run every experiment of the plan and write the report into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Receives report.md, results.json, the figures and episodes/*.json.
    plan : PaperPlan, optional
        Default :meth:`PaperPlan.full`.
    workers : int
        Processes for the PyBullet episodes (each its own simulator); 1 runs them here.
    progress_stream : text stream or None
        Where the progress bar goes (None: nowhere).
    geometry : Geometry, optional
        The hand-eye system (default: the paper's).

    Notes
    -----
    The pool starts its workers with ``spawn`` (a fresh interpreter each: PyBullet state is
    never forked), so a script that calls this with ``workers > 1`` needs the usual
    ``if __name__ == "__main__":`` guard.
    """
    from servo import experiments_plots as plots

    t0 = time.perf_counter()
    plan = plan or PaperPlan.full()
    g = geometry or Geometry()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = plan_runs(plan)
    traj_runs = [Run(s, law) for s in plan.scenarios for law in plan.laws]
    bar = Progress(len(runs) + 3 + len(traj_runs), progress_stream)
    timings: dict[str, float] = {}
    traces: dict[Run, Trace] = {}

    def analyses():
        t = time.perf_counter()
        study = geometry_study(g, step_deg=plan.fit_step_deg, study_step_deg=plan.study_step_deg)
        figs = [p.name for p in study.plot(out)]
        timings["geometry and design study"] = time.perf_counter() - t
        bar.tick("geometry and design study (Figs 2-8)")
        t = time.perf_counter()
        target = np.radians([0.0, np.mean(PAPER_REGION_DEG["j1"]), np.mean(PAPER_REGION_DEG["j2"])])
        a = attraction_analysis(g, model_fit(g, 1.0).R, target, parse_movable("j2>=30"),
                                step_deg=plan.attraction_step_deg, basin_step_deg=plan.basin_step_deg,
                                image_step_deg=plan.image_basin_step_deg)
        afigs = [p.name for p in a.plot(out)]
        timings["attraction"] = time.perf_counter() - t
        bar.tick("domain of attraction (Figs 9, 10)")
        t = time.perf_counter()
        kin = {}
        for r in traj_runs:
            kin[r] = _kinematic_run(r, g, plan)
            bar.tick(f"kinematic model {r.name}")
        timings["kinematic model runs"] = time.perf_counter() - t
        return study, figs, a, afigs, kin

    te = time.perf_counter()
    with local_pool(workers) as pool:
        episodes = run_each(_run_one, _longest_first(runs), g, plan, executor=pool)
        study, figs, a, afigs, kin = analyses()  # meanwhile a pool runs the episodes
        for r, tr in episodes:
            traces[r] = tr
            bar.tick(r.name)
    t_episodes = time.perf_counter() - te
    t = time.perf_counter()
    fig12 = plots.plot_trajectories(traces, plan, g, out)
    fig_cal = plots.plot_calibration(traces, plan, g, out)
    fig13 = plots.plot_turning(traces, plan, g, out)
    bar.tick("figures 12-15")
    timings["figures 12-15"] = time.perf_counter() - t
    timings["PyBullet episodes (pool, overlapping the above)"] = t_episodes
    geo_figs = [f for f in figs if f.startswith(("fig2", "fig4", "fig6"))]
    des_figs = [f for f in figs if f.startswith(("fig7", "fig8"))]
    results = [geometry_result(study, geo_figs), design_result(study, des_figs, plan.study_step_deg),
               attraction_result(a, afigs),
               trajectory_result(traces, plan, g, kin, fig12),
               calibration_result(traces, plan, fig_cal) if plan.cvs_knobs or plan.lvs_knobs else None,
               camera_turn_result(traces, plan, fig13) if plan.turn_scenarios else None]
    results = [r for r in results if r is not None]
    report = PaperReport(plan, results, traces, 0.0, {k: round(v, 3) for k, v in timings.items()},
                         workers)
    report.wall_time_s = round(time.perf_counter() - t0, 3)
    report.write(out)
    return report
