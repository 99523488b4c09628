"""The differential fit on the recorder's default exploration, from the analytic model.

The joints follow the recorder's own waypoints under its arm controller (clipped
proportional velocity, 30 Hz); V is exact (eq 2-4 of the true geometry). The truth the fit
must find is the mean over the region of the forward Jacobian dV/dj, computed here by
central differences on a 1-degree grid.
"""

import math

import numpy as np

from lvs.calibration.design import model_dataset, model_map
from lvs.calibration.fit import fit_mean_forward, fit_region_mean_forward
from lvs.calibration.maps import PAPER_REGION
from lvs.calibration.record import waypoints
from lvs.model.binocular import binocular_from_point
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward

G = Geometry()


def _V(j):
    return binocular_from_point(forward(j, G.Lu, G.Lf), G.head, G.E)[:, :2]


def _explore(wps, speed=0.8, gain=10.0):
    j, out = wps[0].copy(), [wps[0].copy()]
    for wp in wps:
        while np.max(np.abs(wp - j)) >= math.radians(0.3):
            j = j + np.clip(gain * (wp - j), -speed, speed) / 30.0
            out.append(j.copy())
    return np.array(out)


def _pairs(J, lag=5):
    return J[lag:, 1:] - J[:-lag, 1:], _V(J[lag:]) - _V(J[:-lag]), 0.5 * (J[lag:, 1:] + J[:-lag, 1:])


def _mean_jacobian():
    j, _, _ = model_dataset(G, PAPER_REGION, 1.0)
    cols = []
    for k in (1, 2):
        d = np.zeros(3)
        d[k] = 1e-6
        cols.append((_V(j + d) - _V(j - d)) / 2e-6)
    return np.stack(cols, axis=-1).mean(axis=0)


def _row_error(R, ref):
    return float(np.max(np.abs(R - ref) / np.max(np.abs(ref), axis=1, keepdims=True)))


def test_cell_mean_finds_the_region_mean_jacobian_on_the_default_raster():
    J = _explore(waypoints("grid", 44, PAPER_REGION, np.random.default_rng(0)))
    dj, dV, mid = _pairs(J)
    M = fit_region_mean_forward(dj, dV, mid).R
    truth = _mean_jacobian()
    assert np.max(np.abs(M - truth) / np.abs(truth).max(axis=1, keepdims=True)) < 0.01
    # and its inverse is within the 5 % of the model-based eq (5) fit
    assert _row_error(np.linalg.inv(M), model_map(G).R[1:, :2]) < 0.05


def test_cell_mean_beats_the_pooled_fit_on_the_default_raster():
    # pooled, the raster's row-to-row steps at the region's edges weigh the edge Jacobian
    J = _explore(waypoints("grid", 44, PAPER_REGION, np.random.default_rng(0)))
    dj, dV, mid = _pairs(J)
    truth = _mean_jacobian()
    err_cells = np.max(np.abs(fit_region_mean_forward(dj, dV, mid).R - truth))
    err_pooled = np.max(np.abs(fit_mean_forward(dj, dV).R - truth))
    assert err_cells < 0.5 * err_pooled
