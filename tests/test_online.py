"""The online learner of R against the analytic model (noise-free increments from eq 1-4)."""

from __future__ import annotations

import numpy as np
import pytest

from lvs.calibration.design import model_map
from lvs.calibration.maps import PAPER_REGION
from lvs.calibration.online import (
    BroydenModel,
    OnlineForwardMap,
    RLSModel,
    broyden_update,
    descends,
    rls_update,
)
from lvs.model.binocular import binocular_from_point
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward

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


def eq5_R():
    """Eq (5) fitted to the analytic model over the region's 1-degree grid (model_map)."""
    return model_map(G, step_deg=1.0).R


@pytest.mark.parametrize("estimator", [RLSModel, BroydenModel])
def test_learned_R_tends_to_the_eq5_fit_from_a_wrong_start(estimator):
    R0 = wrong_start()
    truth = eq5_R()[BLOCK]
    assert row_error(R0[BLOCK], truth) > 0.2
    learner = OnlineForwardMap(R0, PAPER_REGION, "planar", estimator)
    for dj, dV, j in increments(3000, np.random.default_rng(1)):
        learner.update(j - dj / 2, j + dj / 2, dV)
    assert learner.refused == 0 and learner.updates > 2900  # the rest: steps under 0.05 deg
    assert learner.determined and row_error(learner.R[BLOCK], truth) < 0.005  # measured 0.1 %
    assert np.all(learner.R[0] == 0) and np.all(learner.R[:, 2] == 0)
    # the model's local Jacobian is the analytic one (the guards judge descent with it)
    for j in ([0, 0.5, 1.2], [0, 0.9, 1.6]):
        np.testing.assert_allclose(learner.jacobian(np.array(j)), jacobian(np.array(j)), rtol=0.02,
                                   atol=0.002)


def test_where_the_samples_fall_does_not_weight_the_cubic_model():
    """Two thirds of the increments crowded in one corner: one forward map (degree 1) learns
    that corner's map (86 % off), the cubic model of V still gives eq (5)'s R (0.14 %)."""
    rng = np.random.default_rng(2)
    inc = list(increments(6000, rng))
    crowd = [x for x in inc if x[2][1] < 0.5 and x[2][2] < 1.2] + inc[:150]
    R = {}
    for degree in (1, 3):
        learner = OnlineForwardMap(wrong_start(), PAPER_REGION, "planar", RLSModel, degree=degree)
        for dj, dV, j in crowd:
            learner.update(j - dj / 2, j + dj / 2, dV)
        R[degree] = learner.R[BLOCK]
    assert row_error(R[3], eq5_R()[BLOCK]) < 0.01
    assert row_error(R[1], eq5_R()[BLOCK]) > 0.3
    local = np.linalg.inv(jacobian(np.radians([0, 24, 64])))
    assert row_error(R[1], local) < row_error(R[1], eq5_R()[BLOCK]) / 2


def test_guards_refuse_and_count():
    learner = OnlineForwardMap(eq5_R(), PAPER_REGION, "planar", BroydenModel)
    j = PAPER_REGION.mean(axis=1)
    dj = np.radians([0, 1.0, 0.0])
    M = jacobian(j)
    assert learner.update(j, j + dj, -5 * M @ dj[1:]) is False  # the secant would flip descent
    assert learner.update(j, j + dj * 1e-3, M @ dj[1:]) is None  # too small a step: skipped
    assert learner.update(j, j + dj, M @ dj[1:]) is True
    assert (learner.updates, learner.refused) == (1, 1)
    assert not learner.determined and np.array_equal(learner.R, eq5_R())  # one direction only
    with pytest.raises(ValueError, match="condition number"):
        OnlineForwardMap(np.diag([0, 1.0, 1e-6]), PAPER_REGION)
    with pytest.raises(ValueError, match="must move"):
        OnlineForwardMap(np.eye(3), PAPER_REGION, "3d")
