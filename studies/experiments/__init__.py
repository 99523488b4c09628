"""The paper's experiments end to end, and the report of ``lvs experiment paper``.

One run, one report: every number in ``report.md`` is computed by the run that writes it,
apart from the paper's own printed values, which are quoted as "paper". One module per
experiment, each holding its thresholds, the function that turns its measurements into an
:class:`ExperimentResult` (numbers, claims formatted from those numbers, tables) and its
figures:

==============  ==========================================================================
geometry        Sec 2.4: eq (5) fitted over the fitting region against eq (6); Figs 2, 4, 6
neck            Sec 2.4: the neck joint zeta folded into theta, R and the vergence at
                zeta = -20, 0, +20 deg
design          Sec 2.5: SSD against W (Fig 7) and against K, G (Fig 8)
attraction      Sec 4: the domain of attraction of eq (13) (Figs 9, 10)
trajectory      Sec 5.2: L-VS against C-VS in the PyBullet loop, inside the fitting region
                (``region``, ``region-back``) and in the paper's situations (``paper-1``,
                ``paper-2``); the kinematic model beside it (Fig 12)
calibration     Sec 5.2 / abstract: L-VS with R fixed to the nominal map on perturbed true
                plants (links, head, baseline, focal length), each miscalibration knob of C-VS
camera_turn     Sec 5.3: cameras turning (unmeasured) against fixed cameras, L-VS in both
                forms of eq (4), and C-VS with frozen or measured angle readings (Figs 13-15)
==============  ==========================================================================

Beside them: :mod:`~lvs.studies.experiments.report` (the report model: :class:`Claim`,
:class:`Table`, :class:`ExperimentResult`, :func:`fmt`, :data:`VERDICTS`),
:mod:`~lvs.studies.experiments.plan` (:class:`PaperPlan`, the episodes :class:`Run` and what is
kept of each, :class:`Trace`), :mod:`~lvs.studies.experiments.plotting` (shared drawing helpers) and
:mod:`~lvs.studies.experiments.paper`: :func:`run_paper` runs them all, the PyBullet episodes on
:mod:`lvs.studies.runner`'s pool (each worker its own simulator), and returns a
:class:`PaperReport` whose :meth:`PaperReport.write` writes ``report.md``, ``results.json``,
the figures and one ``episodes/*.json`` (metrics) per episode.
"""

from lvs.studies.experiments.attraction import attraction_result
from lvs.studies.experiments.calibration import calibration_result
from lvs.studies.experiments.camera_turn import camera_turn_result
from lvs.studies.experiments.design import design_result
from lvs.studies.experiments.geometry import geometry_result
from lvs.studies.experiments.neck import neck_result
from lvs.studies.experiments.paper import PaperReport, run_paper
from lvs.studies.experiments.plan import LAWS, PaperPlan, Run, Trace, plan_runs, run_episodes
from lvs.studies.experiments.report import PAPER, VERDICTS, Claim, ExperimentResult, Table, fmt
from lvs.studies.experiments.trajectory import trajectory_result

__all__ = ["VERDICTS", "LAWS", "PAPER", "fmt", "Claim", "Table", "ExperimentResult", "PaperPlan",
           "Run", "Trace", "PaperReport", "plan_runs", "run_episodes",
           "geometry_result", "design_result", "attraction_result", "trajectory_result",
           "calibration_result", "camera_turn_result", "neck_result", "run_paper"]
