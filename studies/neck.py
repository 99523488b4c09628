"""The neck joint zeta folded into the viewing direction theta: the paper's Sec 2.4 claim, measured.

Sec 2.4: "when we use the neck joint zeta, it can be combined into an angle of viewing
direction theta, because both indicate a direction of a polar coordinate." The head's base
turns by zeta about the vertical axis (Sigma_0's y) through the baseline's centre (Fig 1;
the plant's neck joint): ``0_R_base = Ry(zeta)``, the same sign as a pan (positive turns
the optical axes to +x). Tilt and pans act inside the base, so the camera angles fixating a
point P are those of :func:`lvs.model.binocular.binocular_from_point` applied to
``Ry(zeta)^T (P - head)``. Folding zeta into theta, ``V_f = (gamma, theta + zeta, delta)``,
is exact only if a neck turn were a pure change of direction; it is not: the rotation about
the baseline's centre changes the angle the baseline subtends at P (gamma ~ 2E cos(theta)/r),
and about a vertical axis it changes the tilt delta of a point off the head's level.

:func:`neck_study` measures how far that carries: eq (5) fitted (:func:`lvs.calibration.fit.fit_R`,
the paper's level-plane region) on ``V_f`` at each neck angle, and on the data of all of them
pooled, against R at zeta = 0, each entry relative to its row's largest; and the change of
gamma under each neck turn over the region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lvs.calibration.design import model_dataset
from lvs.calibration.fit import LinearFit, fit_R
from lvs.calibration.maps import PAPER_REGION, row_relative
from lvs.model.geometry import Geometry
from lvs.model.neck import binocular_from_point_neck, fold_neck

__all__ = ["NeckStudy", "neck_study", "NECK_ANGLES_DEG"]

NECK_ANGLES_DEG = (-20.0, 0.0, 20.0)
"""The neck angles of the study  [deg]."""


@dataclass
class NeckStudy:
    """What :func:`neck_study` measured (angles in radians inside, the dict in degrees).

    Attributes
    ----------
    zetas : ndarray, shape (n,)
        Neck angles [rad].
    fits : list of LinearFit
        Eq (5), (j1, j2) from (gamma, theta + zeta), at each neck angle.
    pooled : LinearFit
        The same fit over the data of every neck angle together (one R for all of them).
    reference : LinearFit
        The fit at zeta = 0 (the paper's R).
    gamma_change : ndarray, shape (n, N)
        ``gamma(zeta) - gamma(0)`` at each grid point of the region [rad].
    gamma0 : ndarray, shape (N,)
        gamma at zeta = 0 [rad].
    """

    zetas: np.ndarray
    fits: list[LinearFit]
    pooled: LinearFit
    reference: LinearFit
    gamma_change: np.ndarray
    gamma0: np.ndarray
    figures: list[str] = field(default_factory=list)

    @property
    def worst_R_change(self) -> float:
        """Largest row-relative entry change of the per-angle R against R at zeta = 0."""
        return float(max(row_relative(f.R, self.reference.R).max() for f in self.fits))

    @property
    def pooled_R_change(self) -> float:
        """Largest row-relative entry change of the pooled R against R at zeta = 0."""
        return float(row_relative(self.pooled.R, self.reference.R).max())

    @property
    def worst_gamma_change_deg(self) -> float:
        """Largest ``|gamma(zeta) - gamma(0)|`` over angles and region [deg]."""
        return float(np.degrees(np.abs(self.gamma_change).max()))

    @property
    def worst_gamma_change_rel(self) -> float:
        """Largest ``|gamma(zeta) - gamma(0)| / gamma(0)`` over angles and region."""
        return float(np.max(np.abs(self.gamma_change) / self.gamma0))

    def to_dict(self) -> dict:
        """JSON-ready summary (deg, %; R in rad/rad)."""
        ref = self.reference.R
        per = []
        for z, f, dg in zip(self.zetas, self.fits, self.gamma_change, strict=True):
            per.append({"zeta_deg": round(math.degrees(z), 6), "R": np.round(f.R, 4).tolist(),
                        "R_change_pct": np.round(100 * row_relative(f.R, ref), 2).tolist(),
                        "rms_deg": np.round(np.degrees(f.rms), 3).tolist(),
                        "gamma_change_max_deg": round(float(np.degrees(np.abs(dg).max())), 4),
                        "gamma_change_max_pct": round(float(100 * np.max(np.abs(dg) / self.gamma0)), 2)})
        return {"R_zeta0": np.round(ref, 4).tolist(), "per_angle": per,
                "pooled": {"R": np.round(self.pooled.R, 4).tolist(),
                           "R_change_pct": np.round(100 * row_relative(self.pooled.R, ref), 2).tolist(),
                           "rms_deg": np.round(np.degrees(self.pooled.rms), 3).tolist()},
                "rms_zeta0_deg": np.round(np.degrees(self.reference.rms), 3).tolist(),
                "worst_R_change_pct": round(100 * self.worst_R_change, 2),
                "pooled_R_change_pct": round(100 * self.pooled_R_change, 2),
                "worst_gamma_change_deg": round(self.worst_gamma_change_deg, 4),
                "worst_gamma_change_pct": round(100 * self.worst_gamma_change_rel, 2),
                "figures": self.figures}

    def plot(self, out_dir: str | Path) -> list[Path]:
        """``neck_R_and_vergence.png``: R's entries against zeta, and the vergence change."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
        zd = np.degrees(self.zetas)
        names = (("j1", "gamma"), ("j1", "theta"), ("j2", "gamma"), ("j2", "theta"))
        for k, (r, c) in enumerate(names):
            a.plot(zd, [f.R[k // 2, k % 2] for f in self.fits], "o-", label=f"R[{r}, {c}]")
        a.set_xlabel("neck angle zeta [deg]")
        a.set_ylabel("R entry [rad/rad]")
        a.set_title("eq (5) with zeta folded into theta")
        a.legend(fontsize=8)
        for z, dg in zip(zd, self.gamma_change, strict=True):
            b.plot(np.degrees(self.gamma0), np.degrees(dg), ".", ms=2, label=f"zeta = {z:g} deg")
        b.set_xlabel("gamma at zeta = 0 [deg]")
        b.set_ylabel("gamma(zeta) - gamma(0) [deg]")
        b.set_title("vergence under a neck turn, paper's region")
        b.legend(fontsize=8, markerscale=4)
        fig.tight_layout()
        path = out / "neck_R_and_vergence.png"
        fig.savefig(path, dpi=150)
        fig.savefig(path.with_suffix(".pdf"))
        plt.close(fig)
        self.figures = [path.name]
        return [path]


def neck_study(geometry: Geometry, zetas_deg=NECK_ANGLES_DEG, step_deg: float = 1.0) -> NeckStudy:
    """Fit eq (5) with zeta folded into theta at each neck angle, over the paper's region.

    Parameters
    ----------
    geometry : Geometry
    zetas_deg : sequence of float
        Neck angles [deg]; 0 is added if missing (the reference).
    step_deg : float
        Joint grid step of the region [deg].
    """
    zetas = np.radians(sorted(set(float(z) for z in zetas_deg) | {0.0}))
    j, P, V0 = model_dataset(geometry, PAPER_REGION, step_deg)
    Vs = [fold_neck(binocular_from_point_neck(P, geometry.head, geometry.E, z), z) for z in zetas]
    fits = [fit_R(V[:, :2], j[:, 1:]) for V in Vs]
    pooled = fit_R(np.vstack(Vs)[:, :2], np.vstack([j] * len(Vs))[:, 1:])
    reference = fits[int(np.flatnonzero(zetas == 0)[0])]
    return NeckStudy(zetas=zetas, fits=fits, pooled=pooled, reference=reference,
                     gamma_change=np.array([V[:, 0] - V0[:, 0] for V in Vs]), gamma0=V0[:, 0])
