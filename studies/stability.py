"""Effects of the map approximation on stability: the paper's Sec 4, in the level plane.

With ideal joint-velocity tracking and a still target, L-VS's error system is eq (9)
``de_V/dt = M(j) dj/dt``, closed by eq (7) into eq (10) ``de_V/dt = -lambda M(j) R e_V``,
where ``M(j)`` is the Jacobian from joint space to binocular space. With
``U = e_V^T e_V / 2`` (eq 11), ``dU/dt = -lambda e_V^T M R e_V`` (eq 12); a sublevel set
``U < U0`` (eq 13) on which ``dU/dt <= 0`` (the target apart) is a domain of attraction.

:func:`attraction_analysis` evaluates eq (12) on a joint grid, finds the largest such U0
(*strict*: the connected sublevel set around the target must stay clear of points with
``dU/dt > 0`` and of the grid's edge) and the largest one within the arm's movable area
(joint limits plus constraints like ``j2 >= 30 deg``: the set may then end at the area's
edge, provided the flow there points inward, the paper's "slope of the tangent to the state
trajectory on its boundaries"), the share of the fitting region inside each, and a
simulated basin: the share of a grid of starts that converge in the servo loop
(:class:`lvs.servo.loop.ServoLoop` on :class:`lvs.plant.kinematic.KinematicPlant` with
:class:`lvs.plant.kinematic.AngularCameras`, whose features give exact binocular coordinates, so
that the loop's L-VS is eq (7) in joint space: 30 Hz Euler steps, joints clipped at their
limits, the loop's stop rules and convergence test), and, beside it,
the same share with the model's pinhole cameras (:func:`lvs.servo.simulate.simulate`: gaze on,
features that leave a view end a run).
Planar throughout (the paper's Figs 9 and 10): ``V = (gamma, theta)``,
``j = (j1, j2)``, j0 = 0, R the 2x2 map of eq (6).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from lvs.calibration import maps
from lvs.calibration.maps import PAPER_REGION_DEG
from lvs.model.binocular import binocular_from_point
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import AngularCameras, KinematicPlant, head_start
from lvs.runtime.log import MemoryLog
from lvs.runtime.perception import PointPerception
from lvs.servo.gaze import GazeControl
from lvs.servo.laws import LinearVS
from lvs.servo.loop import LoopConfig, ServoLoop
from lvs.servo.simulate import simulate
from lvs.servo.stop import MeanBelow
from lvs.servo.task import LAMBDA, ServoTask

#: Convergence threshold of the simulated basin's loop [px]: 0.005 px at the default camera
#: (px = 200) is 2.5e-5 rad of gamma, a hand within 0.1 deg of the target joints.
BASIN_TOL_PX = 0.005

__all__ = ["binocular_of_joints", "binocular_jacobian", "error_dynamics", "lyapunov",
           "lyapunov_rate", "Constraint", "parse_movable", "AttractionAnalysis",
           "attraction_analysis"]


def binocular_of_joints(j: np.ndarray, geometry: Geometry) -> np.ndarray:
    """Binocular coordinates of the hand, ``V(j) = binocular_from_point(forward(j))``.

    ``j`` (..., 3) [rad] -> V (..., 3) = (gamma, theta, delta) [rad].
    """
    return binocular_from_point(forward(j, geometry.Lu, geometry.Lf), geometry.head, geometry.E)


def binocular_jacobian(j: np.ndarray, geometry: Geometry, h: float = 1e-6) -> np.ndarray:
    """``M(j) = dV/dj`` of eq (9) by central differences, shape (..., 3, 3) [rad/rad].

    Rows (gamma, theta, delta), columns (j0, j1, j2).
    """
    j = np.asarray(j, dtype=float)
    cols = []
    for k in range(3):
        dj = np.zeros(3)
        dj[k] = h
        cols.append((binocular_of_joints(j + dj, geometry) - binocular_of_joints(j - dj, geometry))
                    / (2 * h))
    return np.stack(cols, axis=-1)


def _planar_M(j: np.ndarray, geometry: Geometry) -> np.ndarray:
    """The (gamma, theta) x (j1, j2) block of M, shape (..., 2, 2)."""
    return binocular_jacobian(j, geometry)[..., :2, 1:]


def error_dynamics(M: np.ndarray, R: np.ndarray, e_V: np.ndarray, lambda_: float) -> np.ndarray:
    """Eq (10), the closed-loop error system: ``de_V/dt = -lambda M R e_V``.

    Shapes: M (..., n, n), R (n, n), e_V (..., n) -> (..., n).
    """
    return -lambda_ * np.einsum("...ij,jk,...k->...i", M, R, e_V)


def lyapunov(e_V: np.ndarray) -> np.ndarray:
    """Eq (11): ``U = e_V^T e_V / 2`` [rad^2], shape (..., n) -> (...)."""
    return 0.5 * np.sum(np.asarray(e_V) ** 2, axis=-1)


def lyapunov_rate(M: np.ndarray, R: np.ndarray, e_V: np.ndarray, lambda_: float) -> np.ndarray:
    """Eq (12): ``dU/dt = -lambda e_V^T M R e_V`` [rad^2/s], shape (...)."""
    return np.sum(e_V * error_dynamics(M, R, e_V, lambda_), axis=-1)


# ----- movable area ----------------------------------------------------------------------
class MovableError(ValueError):
    """A ``--movable`` constraint that cannot be parsed."""


@dataclass(frozen=True)
class Constraint:
    """A joint-space half plane ``j_index >= value`` or ``j_index <= value`` [rad]."""

    index: int
    op: str
    value: float

    def holds(self, j: np.ndarray) -> np.ndarray:
        x = np.asarray(j)[..., self.index]
        return x >= self.value if self.op == ">=" else x <= self.value

    def __str__(self) -> str:
        return f"j{self.index}{self.op}{math.degrees(self.value):g}"


def parse_movable(text: str) -> list[Constraint]:
    """``"j2>=30"`` or ``"j2>=30,j1<=120"`` (degrees) -> constraints; "" -> none."""
    out = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        mt = re.fullmatch(r"j([0-2])\s*(>=|<=)\s*([-+0-9.eE]+)", part)
        try:
            value = float(mt.group(3)) if mt else math.nan
        except ValueError:
            value = math.nan
        if not mt or not math.isfinite(value):
            raise MovableError(f"--movable {part}: expected jN>=DEG or jN<=DEG with N in 0..2, "
                               "for example j2>=30")
        out.append(Constraint(int(mt.group(1)), mt.group(2), math.radians(value)))
    return out


# ----- the analysis ----------------------------------------------------------------------
@dataclass
class AttractionAnalysis:
    """What ``lvs analyze attraction`` computes; angles in radians inside.

    Grids are indexed ``[i1, i2]`` over ``j1_grid`` x ``j2_grid`` (j0 = 0).

    Attributes
    ----------
    geometry : Geometry; R : (2, 2) map [rad/rad]; target_joints : (3,) [rad]
    movable : list of Constraint (besides the joint limits)
    j1_grid, j2_grid : (n1,), (n2,) [rad]
    U, dUdt : (n1, n2) eq (11) [rad^2] and eq (12) at lambda = 1 [rad^2/s]
    U0, U0_movable : float, the largest admissible levels (strict, movable)
    omega, omega_movable : (n1, n2) bool, the domains of attraction
    in_region : (n1, n2) bool, the fitting region's cells
    limits : dict, for "strict" and "movable": the cell that bounds U0 (joints [deg] and
        why: "dUdt>0", "grid edge" or "flow leaves the movable area"), or None
    basin_starts : (N, 3) [rad]; basin_converged, basin_converged_movable : (N,) bool
    image_loop : dict, the basin in :func:`lvs.servo.simulate.simulate` (the servo loop on the
        kinematic plant: model cameras, pixel features, atan-form L-VS, gaze on, the loop's
        stop rules; features leaving a view end a run): its start
        step [deg], number of starts and converged share, overall and within the region
    lambda_, dt : gain [1/s] and period [s] of the simulated basin
    """

    geometry: Geometry
    R: np.ndarray
    target_joints: np.ndarray
    movable: list[Constraint]
    j1_grid: np.ndarray
    j2_grid: np.ndarray
    U: np.ndarray
    dUdt: np.ndarray
    U0: float
    U0_movable: float
    omega: np.ndarray
    omega_movable: np.ndarray
    in_region: np.ndarray
    movable_mask: np.ndarray
    limits: dict
    basin_starts: np.ndarray
    basin_converged: np.ndarray
    basin_converged_movable: np.ndarray
    image_loop: dict
    lambda_: float
    dt: float
    figures: list[str] = field(default_factory=list)

    def _frac(self, mask: np.ndarray) -> float:
        return float(np.mean(mask[self.in_region]))

    def to_dict(self) -> dict:
        """JSON-ready summary (deg, rad^2 for U)."""
        region = self.in_region
        inside = self._cells_of(self.basin_starts)
        cert = self.omega[inside[:, 0], inside[:, 1]]
        cert_m = self.omega_movable[inside[:, 0], inside[:, 1]]
        start_in_region = region[inside[:, 0], inside[:, 1]]
        return {
            "U0": self.U0,
            "U0_movable": self.U0_movable,
            "U0_limited_by": self.limits,
            "region_fraction": self._frac(self.omega),
            "region_fraction_movable": self._frac(self.omega_movable),
            "dUdt_nonpositive_in_region": bool(np.all(self.dUdt[region] <= 0.0)),
            "max_dUdt_in_region": float(np.max(self.dUdt[region])),
            "simulated_basin_fraction": float(np.mean(self.basin_converged)),
            "simulated_basin_fraction_movable": float(np.mean(self.basin_converged_movable[
                np.all([c.holds(self.basin_starts) for c in self.movable], axis=0)]))
            if self.movable else float(np.mean(self.basin_converged_movable)),
            "simulated_basin_fraction_in_region": float(np.mean(self.basin_converged[start_in_region])),
            "certified_starts_converged": float(np.mean(self.basin_converged[cert])) if cert.any()
            else None,
            "certified_movable_starts_converged": float(np.mean(self.basin_converged_movable[cert_m]))
            if cert_m.any() else None,
            "basin_starts": int(len(self.basin_starts)),
            "simulated_basin_image_loop": self.image_loop,
            "target_joints_deg": np.round(np.degrees(self.target_joints), 6).tolist(),
            "target_mm": np.round(forward(self.target_joints, self.geometry.Lu,
                                          self.geometry.Lf) * 1e3, 3).tolist(),
            "movable": [str(c) for c in self.movable],
            "grid_deg": float(np.degrees(self.j1_grid[1] - self.j1_grid[0])),
            "window_deg": {"j1": np.round(np.degrees(self.j1_grid[[0, -1]]), 6).tolist(),
                           "j2": np.round(np.degrees(self.j2_grid[[0, -1]]), 6).tolist()},
            "region_deg": {k: PAPER_REGION_DEG[k] for k in ("j1", "j2")},
            "R": np.round(self.R, 4).tolist(),
            "basin_gain_per_s": self.lambda_, "basin_period_s": self.dt,
            "geometry": self.geometry.to_cli_dict(),
            "figures": self.figures,
        }

    def _cells_of(self, j: np.ndarray) -> np.ndarray:
        """Nearest grid cell (i1, i2) of joint vectors (N, 3)."""
        step = self.j1_grid[1] - self.j1_grid[0]
        i1 = np.clip(np.rint((j[:, 1] - self.j1_grid[0]) / step), 0, len(self.j1_grid) - 1)
        i2 = np.clip(np.rint((j[:, 2] - self.j2_grid[0]) / step), 0, len(self.j2_grid) - 1)
        return np.stack([i1, i2], axis=-1).astype(int)

    def plot(self, out_dir: str | Path) -> list[Path]:
        """Write analogues of the paper's Fig 9 (x-z) and Fig 10 (joint space)."""
        from lvs.studies import stability_plots  # matplotlib.pyplot only to draw: see lvs.commands
        paths = stability_plots.plot_all(self, Path(out_dir))
        self.figures = [p.name for p in paths]
        return paths


def _largest_level(U: np.ndarray, allowed: np.ndarray, bad: np.ndarray, seed: tuple[int, int]) -> float:
    """Largest U0 such that the connected component of ``{U < U0} & allowed`` holding
    ``seed`` contains no ``bad`` cell (4-connectivity). Bisection over the sorted grid values
    of U (the component only grows with U0)."""
    levels = np.unique(U[allowed])

    def ok(U0: float) -> bool:
        labels, _ = ndimage.label((U < U0) & allowed)
        lab = labels[seed]
        return lab == 0 or not np.any(bad & (labels == lab))

    if ok(levels[-1] * (1 + 1e-12) + 1e-300):
        return float(levels[-1])
    lo, hi = 0, len(levels) - 1  # ok(levels[lo]) holds (nothing below the seed's level)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if ok(levels[mid]) else (lo, mid)
    return float(levels[lo])


def _limiting_cell(U: np.ndarray, allowed: np.ndarray, reasons: dict[str, np.ndarray],
                   seed: tuple[int, int], U0: float, j1: np.ndarray, j2: np.ndarray) -> dict | None:
    """The lowest bad cell that joins the target's component at level U0 (what bounds U0)."""
    labels, _ = ndimage.label((U <= U0) & allowed)
    comp = labels == labels[seed]
    best = None
    for why, bad in reasons.items():
        idx = np.argwhere(comp & bad)
        if len(idx):
            k = idx[np.argmin(U[comp & bad])]
            if best is None or U[tuple(k)] < best[0]:
                best = (U[tuple(k)], why, k)
    if best is None:
        return None
    return {"j_deg": [round(math.degrees(j1[best[2][0]]), 6), round(math.degrees(j2[best[2][1]]), 6)],
            "reason": best[1]}


def _basin_episodes(starts: np.ndarray, geometry: Geometry, R: np.ndarray, target: np.ndarray,
                    lambda_: float, dt: float, max_time: float, tol_px: float
                    ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Starts (B, 3) of the simulated basin, as one batch: :class:`lvs.servo.loop.ServoLoop`
    closing planar L-VS (eq 7, atan form) on a batched :class:`lvs.plant.kinematic.KinematicPlant`
    with :class:`lvs.plant.kinematic.AngularCameras`, gaze on (which moves the cameras, not e_V).

    The loop's stop rules with :class:`lvs.servo.stop.MeanBelow` ``(tol_px, 10)`` as convergence
    and no divergence test (eq 7 may first move away from the target; only the clock ends such
    a run), the joints clipped at their limits by the plant, not stopped by a guard. Each start's
    episode is the one it runs alone, to the last digit (a batch of one is the single run).
    Returns (converged (B,) bool, the joint paths, (N_i, 3) each [rad])."""
    cam = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
    alpha = np.array([head_start(geometry, forward(s, geometry.Lu, geometry.Lf), target)[0] for s in starts])
    plant = KinematicPlant(geometry, cam, joints=starts, camera_angles=alpha, target=target,
                           dt=dt, cameras=AngularCameras())
    task = ServoTask(LinearVS(R, camera=cam), lambda_=lambda_, dt=dt)
    config = LoopConfig(max_time_s=max_time, tol_px=tol_px, hold_frames=10, planar=True,
                        diverge_px=math.inf, convergence=MeanBelow(tol_px, 10))
    log = MemoryLog(fields=("truth_joints",))
    out = ServoLoop(plant, PointPerception(), task, GazeControl(cam), config, log).run()
    return np.array([o.stop_reason == "converged" for o in out]), log.episodes("truth_joints", len(starts))


def _basin_episode(start: np.ndarray, geometry: Geometry, R: np.ndarray, target: np.ndarray,
                   lambda_: float, dt: float, max_time: float, tol_px: float) -> tuple[bool, np.ndarray]:
    """One start (3,) of the simulated basin, a batch of one of :func:`_basin_episodes`:
    (converged, the joint path (N, 3) [rad])."""
    conv, paths = _basin_episodes(np.asarray(start, dtype=float)[None], geometry, R, target, lambda_,
                                  dt, max_time, tol_px)
    return bool(conv[0]), paths[0]


def _simulate_basin(starts: np.ndarray, geometry: Geometry, R: np.ndarray, j_d: np.ndarray,
                    movable: list[Constraint], lambda_: float, dt: float, max_time: float,
                    tol_px: float = BASIN_TOL_PX, batch: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_basin_episodes` from every start, all at once (``batch``) or one by one (a batch
    of one each: the same numbers). Returns (converged, converged without leaving the movable
    area), each (N,) bool."""
    target = forward(j_d, geometry.Lu, geometry.Lf)
    groups = [starts] if batch else [s[None] for s in starts]
    conv, paths = [], []
    for group in groups:
        c, p = _basin_episodes(group, geometry, R, target, lambda_, dt, max_time, tol_px)
        conv.append(c)
        paths.extend(p)
    conv = np.concatenate(conv)
    stayed = np.array([all(bool(np.all(c.holds(path))) for c in movable) for path in paths], dtype=bool)
    return conv, conv & stayed


def _image_loop_basin(geometry: Geometry, R: np.ndarray, j_d: np.ndarray, step_deg: float,
                      lambda_: float, max_time: float, batch: bool = True) -> dict:
    """Share of a start grid that converges in the image-feature kinematic loop (the starts
    as one batch, or one by one)."""
    cam = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
    lower, upper = np.array(geometry.joint_lower), np.array(geometry.joint_upper)
    target = forward(j_d, geometry.Lu, geometry.Lf)
    step = math.radians(step_deg)
    starts = np.array([[0.0, a, b] for a in np.arange(lower[1], upper[1] + 1e-9, step)
                       for b in np.arange(lower[2], upper[2] + 1e-9, step)])
    task = ServoTask(LinearVS(R, camera=cam), lambda_=lambda_, joint_lower=lower, joint_upper=upper)
    runs = []
    for group in ([starts] if batch else [s[None] for s in starts]):
        runs.extend(simulate(task, geometry, group, target, camera=cam, gaze=GazeControl(cam),
                             max_time=max_time, tol_px=0.05))
    ok = np.array([run.converged and run.final_error_mm < 1.0 for run in runs])
    in_region = np.array([maps.in_region(s, tol=0.0, joints=(1, 2)) for s in starts])
    return {"start_step_deg": step_deg, "starts": int(len(ok)), "fraction": float(np.mean(ok)),
            "fraction_in_region": float(np.mean(ok[in_region])) if in_region.any() else None}


def attraction_analysis(geometry: Geometry, R: np.ndarray, target_joints: np.ndarray,
                        movable: list[Constraint] | None = None, step_deg: float = 0.5,
                        basin_step_deg: float = 5.0, lambda_: float = LAMBDA, dt: float = 1 / 30,
                        basin_time: float = 20.0, image_step_deg: float | None = 15.0,
                        batch: bool = True) -> AttractionAnalysis:
    """Sec 4 domain of attraction of planar L-VS around ``target_joints``.

    Parameters
    ----------
    geometry : Geometry
        The true system (M(j) is computed from it).
    R : array_like, shape (2, 2)
        The planar map (``lvs.calibration.design.model_fit(geometry).R``).
    target_joints : array_like, shape (3,) [rad], j0 = 0
    movable : list of Constraint
        The movable area besides the joint limits.
    step_deg : float
        Grid step of the Lyapunov analysis over the joint-limit window.
    basin_step_deg : float
        Grid step of the starts of the simulated basin.
    lambda_, dt, basin_time :
        Gain [1/s], period [s] and duration [s] of the simulated closed loop.
    image_step_deg : float or None
        Start grid step of the basin in the image-feature kinematic loop (None: skip it).
    batch : bool
        The basins' starts run as one batch of the loop (default), or one by one (the same
        numbers, the time of one loop per start).
    """
    R = np.asarray(R, dtype=float)
    j_d = np.asarray(target_joints, dtype=float)
    movable = list(movable or [])
    if R.shape != (2, 2):
        raise ValueError(f"attraction analysis is planar: R must be 2x2, got {R.shape}")
    lower, upper = np.array(geometry.joint_lower), np.array(geometry.joint_upper)
    if j_d.shape != (3,) or abs(j_d[0]) > 1e-12:
        raise ValueError("attraction analysis is planar (the paper's level plane): "
                         "--target-joints must have J0 = 0")
    if np.any(j_d < lower) or np.any(j_d > upper):
        raise ValueError(f"--target-joints {np.degrees(j_d).round(3).tolist()} deg: outside the "
                         f"joint limits {np.degrees(lower).round(1).tolist()} .. "
                         f"{np.degrees(upper).round(1).tolist()} deg")
    if not all(c.holds(j_d) for c in movable):
        raise ValueError("--target-joints: the target is outside the movable area "
                         f"({', '.join(str(c) for c in movable)})")
    step = math.radians(step_deg)
    j1 = lower[1] + step * np.arange(int(math.floor((upper[1] - lower[1]) / step + 1e-9)) + 1)
    j2 = lower[2] + step * np.arange(int(math.floor((upper[2] - lower[2]) / step + 1e-9)) + 1)
    J = np.stack(np.meshgrid(np.zeros(1), j1, j2, indexing="ij"), axis=-1)[0]  # (n1, n2, 3)
    V_d = binocular_of_joints(j_d, geometry)
    e = binocular_of_joints(J, geometry)[..., :2] - V_d[:2]
    M = _planar_M(J, geometry)
    U = lyapunov(e)
    dUdt = lyapunov_rate(M, R, e, 1.0)
    seed = (int(np.argmin(np.abs(j1 - j_d[1]))), int(np.argmin(np.abs(j2 - j_d[2]))))

    edge = np.zeros(U.shape, dtype=bool)
    edge[[0, -1], :] = edge[:, [0, -1]] = True
    rising = dUdt > 0
    rising[seed] = False  # the target itself (dU/dt = 0 there up to rounding)
    everywhere = np.ones(U.shape, dtype=bool)
    U0 = _largest_level(U, everywhere, rising | edge, seed)

    # Movable area: joint limits (the window) and the constraints. On the area's edge the
    # flow dj/dt = -R e_V must not point out of it.
    inside = np.ones(U.shape, dtype=bool)
    for c in movable:
        inside &= c.holds(J)
    jdot = -np.einsum("ij,...j->...i", R, e)  # (j1', j2') at unit gain
    # A cell of the area is on its edge towards a neighbour outside it (or beyond the
    # window, i.e. past a joint limit); the flow must not point that way.
    P = np.pad(inside, 1, constant_values=False)
    out = inside & ((~P[2:, 1:-1] & (jdot[..., 0] > 0)) | (~P[:-2, 1:-1] & (jdot[..., 0] < 0))
                    | (~P[1:-1, 2:] & (jdot[..., 1] > 0)) | (~P[1:-1, :-2] & (jdot[..., 1] < 0)))
    U0_m = _largest_level(U, inside, (rising | out) & inside, seed)

    def component(U0_: float, allowed: np.ndarray) -> np.ndarray:
        labels, _ = ndimage.label((U < U0_) & allowed)
        return labels == labels[seed] if labels[seed] else np.zeros(U.shape, dtype=bool)

    in_region = maps.in_region(J, tol=1e-9, joints=(1, 2))

    bstep = math.radians(basin_step_deg)
    b1 = np.arange(lower[1], upper[1] + 1e-9, bstep)
    b2 = np.arange(lower[2], upper[2] + 1e-9, bstep)
    starts = np.stack(np.meshgrid(np.zeros(1), b1, b2, indexing="ij"), axis=-1).reshape(-1, 3)
    conv, conv_m = _simulate_basin(starts, geometry, R, j_d, movable, lambda_, dt, basin_time,
                                   batch=batch)
    image_loop = (_image_loop_basin(geometry, R, j_d, image_step_deg, lambda_, basin_time, batch)
                  if image_step_deg else None)
    return AttractionAnalysis(
        geometry=geometry, R=R, target_joints=j_d, movable=movable, j1_grid=j1, j2_grid=j2,
        U=U, dUdt=dUdt, U0=U0, U0_movable=U0_m, omega=component(U0, everywhere),
        omega_movable=component(U0_m, inside), in_region=in_region, movable_mask=inside,
        limits={"strict": _limiting_cell(U, everywhere, {"dUdt>0": rising, "grid edge": edge},
                                         seed, U0, j1, j2),
                "movable": _limiting_cell(U, inside, {"dUdt>0": rising & inside,
                                                      "flow leaves the movable area": out},
                                          seed, U0_m, j1, j2)},
        basin_starts=starts, basin_converged=conv, basin_converged_movable=conv_m,
        image_loop=image_loop, lambda_=lambda_, dt=dt)
