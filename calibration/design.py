"""The model-based linearisation of Sec 2.4 and the design study of Sec 2.5.

:func:`model_fit` fits eq (5) over the paper's fitting region (j0 = 0, 20 <= j1 <= 60
deg, 60 <= j2 <= 100 deg, arm in the level plane y = 0), sampled through eq (1) and the
binocular coordinates of eq (2) by :func:`model_dataset`, with
:func:`lvs.calibration.fit.fit_R`. :func:`ssd` is the design criterion of Figs 7 and 8: the
sum of squared joint residuals of that fit [rad^2], as a function of where the head is.
:class:`GeometryStudy` gathers everything ``lvs analyze geometry`` reports, with
``.to_dict()`` for JSON and ``.plot(out_dir)`` for the figures.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lvs.calibration.fit import FIT_JOINTS, FIT_VISUAL, LinearFit, R_pixels, choose_dims, coverage, fit_R
from lvs.calibration.maps import FORMS, PAPER_REGION, PAPER_REGION_DEG, REGION_3D, CalibrationMap, now_utc
from lvs.model.binocular import binocular_from_point
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.runtime.log import package_version

__all__ = ["model_dataset", "model_map", "model_fit", "ssd", "GeometryStudy", "geometry_study",
           "region_outline"]

def region_outline(n: int = 50) -> np.ndarray:
    """Boundary of the paper's fitting region in joint space (j0 = 0), shape (4n, 3) [rad]."""
    (a1, b1), (a2, b2) = PAPER_REGION_DEG["j1"], PAPER_REGION_DEG["j2"]
    t = np.linspace(0, 1, n)
    j1 = np.concatenate([a1 + (b1 - a1) * t, np.full(n, b1), b1 - (b1 - a1) * t, np.full(n, a1)])
    j2 = np.concatenate([np.full(n, a2), a2 + (b2 - a2) * t, np.full(n, b2), b2 - (b2 - a2) * t])
    return np.radians(np.c_[np.zeros_like(j1), j1, j2])


def model_dataset(geometry, region: np.ndarray = PAPER_REGION,
                  step_deg: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid of joint angles over a region, with hand points and binocular coordinates.

    The model-based data of the paper's Sec 2.4: joints on a ``step_deg`` grid (both
    bounds included), hand positions by eq (1) (:func:`lvs.model.kinematics.forward`), and the
    binocular coordinates of the hand (:func:`lvs.model.binocular.binocular_from_point`).

    Parameters
    ----------
    geometry : lvs.model.geometry.Geometry
    region : array_like, shape (3, 2)
        (low, high) of j0, j1, j2 [rad]; a joint with low == high is held there.
    step_deg : float
        Grid step [deg].

    Returns
    -------
    j : ndarray, shape (N, 3) [rad]
    P : ndarray, shape (N, 3), hand in Sigma_0 [m]
    V : ndarray, shape (N, 3), (gamma, theta, delta) [rad]
    """
    region = np.asarray(region, dtype=float)
    if region.shape != (3, 2) or not np.isfinite(region).all() or np.any(region[:, 1] < region[:, 0]):
        raise ValueError("region must be (3, 2) finite (low, high) pairs with low <= high")
    if not (math.isfinite(step_deg) and step_deg > 0):
        raise ValueError(f"step_deg must be positive, got {step_deg}")
    step = math.radians(step_deg)
    axes = [np.linspace(lo, hi, int(round((hi - lo) / step)) + 1) if hi > lo else np.array([lo])
            for lo, hi in region]
    j = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=-1)
    P = forward(j, geometry.Lu, geometry.Lf)
    return j, P, binocular_from_point(P, geometry.head, geometry.E)


def model_map(geometry, form: str = "atan", step_deg: float = 1.0, region: np.ndarray | None = None,
              dims: str = "auto") -> CalibrationMap:
    """The model-based map of the paper's Sec 2.4, as a :class:`CalibrationMap`.

    :func:`model_dataset` over ``region``, then :func:`lvs.calibration.fit.fit_R` of the exact
    binocular coordinates (what eq (4) gives in the atan form for points in the epipolar
    plane). ``form`` only records which image-to-V conversion a servo using this map should
    apply; R does not depend on it.

    Parameters
    ----------
    geometry : lvs.model.geometry.Geometry
    form : {"atan", "linear"}
    step_deg : float
        Grid step [deg] (1 deg: 41 x 41 points on the paper's region).
    region : array_like, shape (3, 2), optional
        (low, high) of j0, j1, j2 [rad]; default :data:`PAPER_REGION` (j0 = 0, j1 20..60,
        j2 60..100 deg), or :data:`REGION_3D` when ``dims="3d"``.
    dims : {"auto", "planar", "3d"}
        ``auto``: 3-D when j0 spans more than a degree in the region.
    """
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    if region is None:
        region = REGION_3D if dims == "3d" else PAPER_REGION
    region = np.asarray(region, dtype=float)
    j, _, V = model_dataset(geometry, region, step_deg)
    d = choose_dims(j, dims)
    rows, cols = FIT_JOINTS[d], FIT_VISUAL[d]
    f = fit_R(V[:, cols], j[:, rows])
    R = np.zeros((3, 3))
    R[np.ix_(rows, cols)] = f.R
    C = j.mean(axis=0)  # a joint the planar fit does not move is held where it is
    C[rows] = f.C
    rms = np.zeros(3)
    rms[rows] = f.rms
    camera = CameraParameters.from_sensor(geometry.focal, geometry.sensor, geometry.resolution)
    return CalibrationMap(
        R=R, C=C, R_px=R_pixels(R, camera), mode="model", form=form, dims=d, robust=False,
        residual_rms_deg=np.degrees(rms), residual_space="joint",
        condition_number=f.condition_number, samples=f.samples, coverage=coverage(j, region),
        region=region, camera=camera.to_dict(),
        provenance={"source": "model", "geometry": geometry.to_cli_dict(), "step_deg": step_deg,
                    "created_utc": now_utc(), "package_version": package_version()})


def model_fit(geometry: Geometry, step_deg: float = 1.0) -> LinearFit:
    """Eq (5) fitted over the paper's level-plane region: (j1, j2) from (gamma, theta).

    This is the planar map of eq (6): R of shape (2, 2), C of shape (2,).
    """
    j, _, V = model_dataset(geometry, PAPER_REGION, step_deg)
    return fit_R(V[:, :2], j[:, 1:])


def ssd(geometry: Geometry, step_deg: float = 1.0) -> float:
    """Design criterion of Sec 2.5: sum of squared residuals of the eq (5) fit [rad^2]."""
    fit = model_fit(geometry, step_deg)
    return float(np.sum(fit.rms**2) * fit.samples)


@dataclass
class GeometryStudy:
    """What ``lvs analyze geometry`` computes (all angles in radians inside).

    Attributes
    ----------
    geometry : Geometry
    step_deg : float
        Grid step of the main fit.
    fit : LinearFit
        Eq (5) at ``step_deg``.
    fit_paper_grid : LinearFit
        Eq (5) on the 10-degree grid, whose R and C match the digits of eq (6).
    W_mm, ssd_W : ndarray
        Fig 7: SSD over W at K = -200 mm, G = 0.
    K_mm, ssd_K, G_mm, ssd_G : ndarray
        Fig 8: SSD over K (G = 0) and over G (K = -200 mm), at W = W_fig8.
    KG_mm, ssd_KG : ndarray
        SSD over the (K, G) grid at W = W_fig8, shapes (nK, nG, 2) and (nK, nG).
    """

    geometry: Geometry
    step_deg: float
    fit: LinearFit
    fit_paper_grid: LinearFit
    W_mm: np.ndarray
    ssd_W: np.ndarray
    K_mm: np.ndarray
    ssd_K: np.ndarray
    G_mm: np.ndarray
    ssd_G: np.ndarray
    KG_mm: np.ndarray
    ssd_KG: np.ndarray
    W_fig8_mm: float = -160.0
    figures: list[str] = field(default_factory=list)

    @property
    def W_opt_mm(self) -> float:
        return float(self.W_mm[np.argmin(self.ssd_W)])

    @property
    def KG_opt_mm(self) -> list[float]:
        i = np.unravel_index(np.argmin(self.ssd_KG), self.ssd_KG.shape)
        return [float(v) for v in self.KG_mm[i]]

    def to_dict(self) -> dict:
        """JSON-ready summary (mm, deg; R in rad/rad, C in rad)."""
        def fit_dict(f: LinearFit) -> dict:
            return {"R": np.round(f.R, 4).tolist(), "C": np.round(f.C, 4).tolist(),
                    "rms_deg": np.round(np.degrees(f.rms), 4).tolist(),
                    "samples": f.samples, "condition_number": round(f.condition_number, 3)}
        K_curve = float(self.K_mm[np.argmin(self.ssd_K)])
        G_curve = float(self.G_mm[np.argmin(self.ssd_G)])
        return {
            **fit_dict(self.fit),
            "grid_deg": self.step_deg,
            "features": ["gamma", "theta"], "joints": ["j1", "j2"],
            "region_deg": PAPER_REGION_DEG,
            "paper_grid_10deg": fit_dict(self.fit_paper_grid),
            "paper_eq6": {"R": [[-12.1, -2.26], [22.9, 1.94]], "C": [2.93, -1.98]},
            "W_opt_mm": self.W_opt_mm,
            "KG_opt_mm": self.KG_opt_mm,
            "K_opt_at_G0_mm": K_curve,
            "G_opt_at_K_minus200_mm": G_curve,
            "KG_grid_mm": {"K": [float(self.KG_mm[0, 0, 0]), float(self.KG_mm[-1, 0, 0])],
                           "G": [float(self.KG_mm[0, 0, 1]), float(self.KG_mm[0, -1, 1])]},
            "geometry": self.geometry.to_cli_dict(),
            "figures": self.figures,
        }

    def plot(self, out_dir: str | Path) -> list[Path]:
        """Write PNG analogues of the paper's Figs 2, 4, 6, 7 and 8; return their paths."""
        from lvs.calibration import design_plots  # matplotlib.pyplot only to draw: see lvs.commands

        paths = design_plots.plot_all(self, Path(out_dir))
        self.figures = [p.name for p in paths]
        return paths


def geometry_study(geometry: Geometry, step_deg: float = 1.0, study_step_deg: float = 2.0,
                   W_fig8_mm: float = -160.0) -> GeometryStudy:
    """Run the model-based fit and the Sec 2.5 design study.

    Parameters
    ----------
    geometry : Geometry
        The base geometry; the study varies W, K and G around it.
    step_deg : float
        Joint grid step of the reported fit.
    study_step_deg : float
        Joint grid step inside the design study (coarser: it is evaluated many times).
    W_fig8_mm : float
        W at which Fig 8's (K, G) study is done (the paper: -160 mm, its Fig 7 optimum).
    """
    def at(**mm) -> float:
        return ssd(dataclasses.replace(geometry, **{k: v * 1e-3 for k, v in mm.items()}),
                   study_step_deg)

    W_mm = np.arange(-300.0, -59.0, 5.0)
    K_mm = np.arange(-400.0, 1.0, 10.0)
    G_mm = np.arange(-300.0, 201.0, 10.0)
    KG = np.stack(np.meshgrid(K_mm, G_mm, indexing="ij"), axis=-1)
    return GeometryStudy(
        geometry=geometry, step_deg=step_deg,
        fit=model_fit(geometry, step_deg),
        fit_paper_grid=model_fit(geometry, 10.0),
        W_mm=W_mm, ssd_W=np.array([at(W=w, K=-200.0, G=0.0) for w in W_mm]),
        K_mm=K_mm, ssd_K=np.array([at(W=W_fig8_mm, K=k, G=0.0) for k in K_mm]),
        G_mm=G_mm, ssd_G=np.array([at(W=W_fig8_mm, K=-200.0, G=g) for g in G_mm]),
        KG_mm=KG, ssd_KG=np.array([[at(W=W_fig8_mm, K=k, G=g) for g in G_mm] for k in K_mm]),
        W_fig8_mm=W_fig8_mm,
    )
