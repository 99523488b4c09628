"""The run plan of ``lvs experiment paper``: which grids, which PyBullet episodes, and what a
report keeps of each episode (:class:`Trace`); the episodes run on :mod:`lvs.studies.runner`."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import numpy as np

from lvs.model.geometry import Geometry
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.gaze import CameraTurn
from lvs.servo.laws import parse_miscalibration
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import PLANTS, SCENARIOS, OutOfViewError, check_in_view
from lvs.servo.stop import image_error_px
from lvs.studies.runner import local_pool, run_each

#: Law keys of the report -> (EpisodeSpec.law, EpisodeSpec.form).
LAWS = {"lvs-atan": ("lvs", "atan"), "lvs-linear": ("lvs", "linear"), "cvs": ("cvs", "atan")}

#: :data:`lvs.servo.scenarios.PLANTS` as :attr:`Run.plant` strings (comma-joined ``--set`` overrides).
PLANT_OVERRIDES = tuple(",".join(v) for v in PLANTS.values())

#: Thresholds shared by the episode experiments (stated in the report beside each claim).
FINAL_MM = 2.0                                # final_error_mm bound at 320x240
PATH_CHANGED_MM = 5.0                         # a C-VS hand path "differs" beyond this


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
    knob_scenarios, cvs_knobs : tuple of str
        Miscalibration runs: C-VS under each of ``cvs_knobs`` (what it believes wrongly), on
        each of ``knob_scenarios``.
    plants : tuple of str
        Calibration runs of L-VS (arctangent form) on each of ``knob_scenarios``: R fixed to
        the nominal model map, the true plant perturbed by each entry's comma-joined ``--set``
        overrides (:meth:`full` and :meth:`quick`: :data:`PLANT_OVERRIDES`, the six of
        :data:`lvs.servo.scenarios.PLANTS`).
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
    robustness : {"full", "quick"} or None
        The robustness curves (:class:`lvs.studies.robustness.RobustnessPlan` of that name),
        from which claims 6.2 and 6.3 are judged; None (the default of a plan made by hand):
        not run, the claims judged from the knob runs.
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
    plants: tuple[str, ...] = ()
    turn_scenarios: tuple[str, ...] = ("region", "region-back", "paper-1", "paper-2")
    turn_forms: tuple[str, ...] = ("lvs-atan", "lvs-linear")
    turn_phases: tuple[str, ...] = ("in-phase", "opposite")
    turn_cvs: tuple[str, ...] = ("frozen", "measured")
    gaze_off_scenarios: tuple[str, ...] = ()
    max_time_s: float = 20.0
    turn_max_time_s: float = 20.0
    turn_amp_deg: float = 5.0
    turn_freq_hz: float = 1.0
    robustness: str | None = None

    MODERATE_KNOBS = ("camera_position_mm=20", "baseline_pct=10", "focal_pct=10",
                      "camera_angle_deg=3", "link_pct=10", "camera_angles=frozen")
    LARGE_KNOBS = ("camera_position_mm=50", "baseline_pct=30", "focal_pct=30",
                   "camera_angle_deg=10", "link_pct=30")

    @classmethod
    def full(cls) -> PaperPlan:
        """Everything: 4 scenarios, 11 knobs, 6 true plants, all turning variants, gaze off too."""
        return cls(name="full", study_step_deg=1.0, robustness="full",
                   cvs_knobs=cls.MODERATE_KNOBS + cls.LARGE_KNOBS, plants=PLANT_OVERRIDES,
                   gaze_off_scenarios=("region", "region-back", "paper-1", "paper-2"))

    @classmethod
    def quick(cls) -> PaperPlan:
        """Coarser grids, fewer knobs (all 6 true plants) and turning runs, shorter turning
        episodes."""
        knobs = ("camera_position_mm=20", "baseline_pct=10", "camera_angle_deg=3",
                 "camera_angles=frozen")
        return cls(name="quick", fit_step_deg=1.0, study_step_deg=4.0, attraction_step_deg=1.0,
                   basin_step_deg=10.0, image_basin_step_deg=None, knob_scenarios=("region",),
                   cvs_knobs=knobs, plants=PLANT_OVERRIDES, turn_scenarios=("region",),
                   turn_forms=("lvs-atan",), turn_cvs=("frozen",), turn_max_time_s=12.0,
                   robustness="quick")


@dataclass(frozen=True)
class Run:
    """One PyBullet episode of the report.

    Attributes
    ----------
    scenario : str
        Key of :data:`lvs.servo.scenarios.SCENARIOS`.
    law : str
        Key of :data:`LAWS`.
    knob : str, optional
        One ``--miscalibrate KEY=VALUE``.
    plant : str, optional
        Comma-joined ``--set`` overrides of the true plant (e.g. ``"Lu_mm=275,Lf_mm=418"``);
        the controller stays designed for the nominal geometry (``EpisodeSpec.model``).
    turn : {"in-phase", "opposite"}, optional
        Camera turning of the plan's amplitude and frequency.
    gaze : bool
    """

    scenario: str
    law: str
    knob: str | None = None
    turn: str | None = None
    gaze: bool = True
    plant: str | None = None

    @property
    def name(self) -> str:
        parts = [self.scenario, self.law]
        if self.knob:
            parts.append(self.knob)
        if self.plant:
            parts.append(f"plant {self.plant}")
        if self.turn:
            parts.append(f"turn-{self.turn}")
        if not self.gaze:
            parts.append("gaze-off")
        return " ".join(parts)

    @property
    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.=-]+", "_", self.name)

    def spec(self, geometry: Geometry, plan: PaperPlan) -> EpisodeSpec:
        """The :class:`EpisodeSpec` of this run (defaults of ``lvs servo`` otherwise): the
        plant is ``geometry`` with :attr:`plant`'s overrides, the controller (map, intrinsics)
        designed for ``geometry``."""
        law, form = LAWS[self.law]
        turn = CameraTurn(plan.turn_amp_deg, plan.turn_freq_hz, self.turn) if self.turn else None
        true = geometry.with_overrides(self.plant.split(",")) if self.plant else geometry
        return EpisodeSpec(
            geometry=true, model=geometry if self.plant else None,
            scenario=SCENARIOS[self.scenario](true), law=law, form=form,
            miscalibration=parse_miscalibration([self.knob] if self.knob else []), gaze=self.gaze,
            camera_turn=turn,
            loop=LoopConfig(max_time_s=plan.turn_max_time_s if self.turn else plan.max_time_s))


def out_of_view(run: Run, geometry: Geometry) -> str | None:
    """Why ``run`` cannot start on its true plant, as ``lvs servo`` would refuse it
    (:func:`lvs.servo.scenarios.check_in_view`: hand and target inside both images when the
    cameras centre them), or None."""
    true = geometry.with_overrides(run.plant.split(",")) if run.plant else geometry
    try:
        check_in_view(true, SCENARIOS[run.scenario](true))
    except OutOfViewError as exc:
        return str(exc)
    return None


def plan_runs(plan: PaperPlan, geometry: Geometry | None = None) -> list[Run]:
    """Every episode the plan needs, each once (references are shared between experiments),
    less the plant runs that cannot start (:func:`out_of_view` on ``geometry``, default the
    nominal one): the report lists those."""
    geometry = geometry or Geometry()
    runs = [Run(s, law) for s in plan.scenarios for law in plan.laws]
    for s in plan.knob_scenarios:
        runs += [Run(s, "lvs-atan"), Run(s, "cvs")]
        runs += [Run(s, "cvs", knob=k) for k in plan.cvs_knobs]
        runs += [r for r in (Run(s, "lvs-atan", plant=p) for p in plan.plants)
                 if out_of_view(r, geometry) is None]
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


@dataclass
class Trace:
    """What the report keeps of one episode: its metrics and the signals its figures draw.

    Attributes
    ----------
    run : Run
    metrics : dict
        The episode's ``metrics.json`` (see :mod:`lvs.servo.episode`).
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
        """The loop's measured image error per frame (:func:`lvs.servo.loop.image_error_px`) [px]."""
        return image_error_px(np.stack([self.hand_px, self.target_px], axis=1), self.planar)

    def tail_image_error_px(self, seconds: float = 2.0) -> float:
        """Median measured image error over the last ``seconds`` of the run [px]."""
        return float(np.nanmedian(self.image_error_px[self.t >= self.t[-1] - seconds]))

    @property
    def converged_within(self) -> bool:
        """Converged (the loop's own criterion) with the true 3-D error <= :data:`FINAL_MM`."""
        e = self.metrics["final_error_mm"]
        return bool(self.metrics["converged"] and e is not None and e <= FINAL_MM)


def run_one(run: Run, geometry: Geometry, plan: PaperPlan) -> Trace:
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
        """One more step done: ``what``."""
        self.done += 1
        self.note(what)
        if self.stream is not None and self.done >= self.total:
            self.stream.write("\n")
            self.stream.flush()

    def note(self, what: str) -> None:
        """Show ``what`` on the bar without a step: a long step's own progress."""
        if self.stream is None:
            return
        n = int(self.width * self.done / self.total)
        elapsed = time.perf_counter() - self.t0
        self.stream.write(f"\r[{'#' * n}{'.' * (self.width - n)}] {self.done}/{self.total} "
                          f"{elapsed:5.0f} s  {what[:48]:<48}")
        self.stream.flush()


def run_episodes(runs: list[Run], geometry: Geometry, plan: PaperPlan, workers: int = 2,
                 progress: Progress | None = None) -> dict[Run, Trace]:
    """Run episodes, on ``workers`` processes (1: in this process); return run -> trace."""
    progress = progress or Progress(len(runs))
    out: dict[Run, Trace] = {}
    with local_pool(workers) as pool:
        for r, tr in run_each(run_one, longest_first(runs), geometry, plan, executor=pool):
            out[r] = tr
            progress.tick(r.name)
    return out


def longest_first(runs: list[Run]) -> list[Run]:
    """Turning runs first (they take longest), for a balanced pool."""
    return sorted(runs, key=lambda r: (r.turn is None, r.law != "cvs"))
