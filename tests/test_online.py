"""The online learner of R against the analytic model (noise-free increments from eq 1-4)."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.design import model_map
from calibration.maps import PAPER_REGION
from calibration.online import (
    BroydenCell,
    OnlineForwardMap,
    RLSCell,
    broyden_update,
    descends,
    rls_update,
)
from plant.geometry import Geometry
from plant.kinematics import forward
from vision.binocular import binocular_from_point

G = Geometry()
BLOCK = np.ix_([1, 2], [0, 1])


def V_of(j):
    """Eq (1) then eq (2): binocular coordinates of the hand at joints j, (..., 3)."""
    return binocular_from_point(forward(j, G.Lu, G.Lf), G.head, G.E)


def jacobian(j, h=1e-6):
    """dV/dj of the (gamma, theta) x (j1, j2) block by central differences, (2, 2)."""
    J = np.empty((2, 2))
    for c, i in enumerate((1, 2)):
        d = np.zeros(3)
        d[i] = h
        J[:, c] = (V_of(j + d) - V_of(j - d))[:2] / (2 * h)
    return J


def region_mean_R(step_deg=1.0):
    """The inverse of the region-mean analytic Jacobian: what cell-averaged learning tends to."""
    a1 = np.radians(np.arange(20 + step_deg / 2, 60, step_deg))
    a2 = np.radians(np.arange(60 + step_deg / 2, 100, step_deg))
    M = np.mean([jacobian(np.array([0, x, y])) for x in a1 for y in a2], axis=0)
    return np.linalg.inv(M)


def row_error(R, R_ref):
    return float(np.max(np.abs(R - R_ref) / np.max(np.abs(R_ref), axis=1, keepdims=True)))


def wrong_start():
    """The model map of a geometry with links and head position 30 % off."""
    g = Geometry(Lu=G.Lu * 1.3, Lf=G.Lf * 1.3, W=G.W * 1.3, K=G.K * 1.3)
    return model_map(g, step_deg=2.0).R


def increments(n, rng, size_deg=1.0):
    """Noise-free increments at uniform points of the region, in random directions."""
    lo, hi = PAPER_REGION[:, 0], PAPER_REGION[:, 1]
    for _ in range(n):
        j = rng.uniform(lo, hi)
        d = np.zeros(3)
        d[1:] = np.radians(size_deg) * rng.standard_normal(2)
        yield d, (V_of(j + d / 2) - V_of(j - d / 2))[:2], j


def test_rls_is_least_squares_and_broyden_is_a_secant():
    rng = np.random.default_rng(0)
    M_true = rng.standard_normal((2, 2))
    M, P = np.zeros((2, 2)), np.eye(2) * 1e6
    dJ = rng.standard_normal((30, 2))
    for dj in dJ:
        M, P = rls_update(M, P, dj, M_true @ dj)
    np.testing.assert_allclose(M, M_true, atol=1e-5)
    np.testing.assert_allclose(np.linalg.inv(P), dJ.T @ dJ + np.eye(2) * 1e-6, rtol=1e-6)
    B = broyden_update(np.zeros((2, 2)), dJ[0], M_true @ dJ[0])
    np.testing.assert_allclose(B @ dJ[0], M_true @ dJ[0], atol=1e-12)  # the secant condition
    ortho = np.array([-dJ[0][1], dJ[0][0]])
    np.testing.assert_allclose(B @ ortho, 0, atol=1e-12)  # unchanged across the step


def test_descent_test_is_eq12():
    R = np.array([[-12.1, -2.26], [22.9, 1.94]])
    M = np.linalg.inv(R)
    assert descends(M, R) and descends(M * 0.5, R)
    assert not descends(-M, R)
    rot = np.array([[np.cos(2), -np.sin(2)], [np.sin(2), np.cos(2)]])  # MR = a 115-degree rotation
    assert not descends(rot @ M, R)


@pytest.mark.parametrize("estimator, tol", [(RLSCell, 0.01), (BroydenCell, 0.02)])
def test_learned_R_tends_to_the_region_mean_from_a_wrong_start(estimator, tol):
    R0 = wrong_start()
    truth = region_mean_R()
    assert row_error(R0[BLOCK], truth) > 0.2
    learner = OnlineForwardMap(R0, PAPER_REGION, "planar", estimator)
    for dj, dV, j in increments(3000, np.random.default_rng(1)):
        learner.update(dj, dV, j)
    assert learner.refused == 0 and learner.updates > 2900  # the rest: steps under 0.05 deg
    assert row_error(learner.R[BLOCK], truth) < tol
    assert np.all(learner.R[0] == 0) and np.all(learner.R[:, 2] == 0)


def test_one_global_estimate_is_biased_by_where_the_samples_fall():
    """Samples crowded in one corner: one cell (cells=1) learns that corner's map, the 3 x 3
    cells keep the start map elsewhere until they see data."""
    rng = np.random.default_rng(2)
    corner = [(dj, dV, j) for dj, dV, j in increments(4000, rng) if j[1] < 0.5 and j[2] < 1.2]
    one = OnlineForwardMap(region_mean_R_3x3(), PAPER_REGION, "planar", RLSCell, cells=1)
    for dj, dV, j in corner:
        one.update(dj, dV, j)
    local = np.linalg.inv(jacobian(np.radians([0, 24, 65])))
    assert row_error(one.R[BLOCK], local) < 0.15 and row_error(one.R[BLOCK], region_mean_R()) > 0.1


def region_mean_R_3x3():
    R = np.zeros((3, 3))
    R[BLOCK] = region_mean_R(2.0)
    return R


def test_guards_refuse_and_count():
    learner = OnlineForwardMap(region_mean_R_3x3(), PAPER_REGION, "planar", BroydenCell, cells=1)
    M = np.linalg.inv(region_mean_R(2.0))
    dj = np.radians([0, 1.0, 0.0])
    j = PAPER_REGION.mean(axis=1)
    assert learner.update(dj, -5 * M @ dj[1:], j) is False  # the secant would flip descent
    assert learner.update(dj * 1e-3, M @ dj[1:], j) is None  # too small a step: skipped
    assert learner.update(dj, M @ dj[1:], j) is True
    assert (learner.updates, learner.refused) == (1, 1)
    with pytest.raises(ValueError, match="condition number"):
        OnlineForwardMap(np.diag([0, 1.0, 1e-6]), PAPER_REGION)
