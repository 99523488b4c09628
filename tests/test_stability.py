"""Sec 4 stability analysis against independent computations.

Truths used: an analytic derivative of eq (1)-(2) written out here, finite differences of
simulated closed-loop trajectories (which never use M(j) or eq 12), a synthetic radial U,
and the closed loop's own convergence for starts the analysis certifies.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from lvs.calibration.design import model_fit
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward, jacobian
from lvs.studies.stability import (
    BASIN_TOL_PX,
    MovableError,
    _basin_episode,
    _largest_level,
    attraction_analysis,
    binocular_jacobian,
    binocular_of_joints,
    error_dynamics,
    lyapunov,
    lyapunov_rate,
    parse_movable,
)

G = Geometry()
R2 = model_fit(G, 2.0).R
TARGET = np.radians([0.0, 40.0, 80.0])


def _dV_dP(P):
    """Analytic derivative of the binocular coordinates of eq (2) w.r.t. the point."""
    X, Y, Z = P - G.head
    E = G.E
    zb = math.hypot(Y, Z)
    dzb = np.array([0.0, Y / zb, Z / zb])
    rows = []
    for s in (+1, -1):  # alpha_L = atan2(X + E, zb), alpha_R = atan2(X - E, zb)
        a = X + s * E
        rows.append((np.array([zb, 0, 0]) - a * dzb) / (a * a + zb * zb))
    dL, dR = rows
    dD = np.array([0.0, Z, -Y]) / (Y * Y + Z * Z)
    return np.stack([dL - dR, 0.5 * (dL + dR), dD])


def test_binocular_jacobian_matches_analytic_chain_rule():
    rng = np.random.default_rng(0)
    for _ in range(10):
        j = np.radians([rng.uniform(-20, 20), rng.uniform(10, 70), rng.uniform(50, 110)])
        truth = _dV_dP(forward(j, G.Lu, G.Lf)) @ jacobian(j, G.Lu, G.Lf)
        assert binocular_jacobian(j, G) == pytest.approx(truth, rel=1e-6, abs=1e-8)


def test_dUdt_against_finite_differences_of_simulated_trajectories():
    """Eq (12) and eq (10) against the closed loop dj/dt = -lambda R e_V, integrated by
    tiny RK4 steps with binocular coordinates only (no M, no eq 12), over a spread of
    starts; both the value and the sign must agree."""
    V_d = binocular_of_joints(TARGET, G)[:2]
    lam, h = 1.5, 1e-4
    rng = np.random.default_rng(1)

    def jdot(j):
        e = binocular_of_joints(j, G)[:2] - V_d
        return np.concatenate([[0.0], -lam * R2 @ e])

    def rk4(j, h):
        k1 = jdot(j)
        k2 = jdot(j + 0.5 * h * k1)
        k3 = jdot(j + 0.5 * h * k2)
        k4 = jdot(j + h * k3)
        return j + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    signs = []
    for _ in range(40):
        j = np.radians([0.0, rng.uniform(-30, 135), rng.uniform(5, 160)])
        e0 = binocular_of_joints(j, G)[:2] - V_d
        j1, jm = rk4(j, h), rk4(j, -h)  # one step forward and one backward in time
        e1 = binocular_of_joints(j1, G)[:2] - V_d
        em = binocular_of_joints(jm, G)[:2] - V_d
        fd_U = (lyapunov(e1) - lyapunov(em)) / (2 * h)
        fd_e = (e1 - em) / (2 * h)
        M = binocular_jacobian(j, G)[:2, 1:]
        dUdt = lyapunov_rate(M, R2, e0, lam)
        assert error_dynamics(M, R2, e0, lam) == pytest.approx(fd_e, rel=1e-4, abs=1e-9)
        assert dUdt == pytest.approx(fd_U, rel=1e-3, abs=1e-10)
        if abs(fd_U) > 1e-8:
            assert np.sign(dUdt) == np.sign(fd_U)
            signs.append(np.sign(fd_U))
    assert {-1.0, 1.0} <= set(signs)  # the sample holds both rising and falling points


def test_largest_level_on_a_synthetic_bowl():
    x = np.linspace(-1, 1, 201)
    X, Y = np.meshgrid(x, x, indexing="ij")
    U = X**2 + Y**2
    seed = (100, 100)
    bad = np.hypot(X - 0.3, Y) < 0.05  # a blob of bad cells whose nearest point is r = 0.25
    U0 = _largest_level(U, np.ones_like(U, dtype=bool), bad, seed)
    assert U0 == pytest.approx(0.25**2, abs=0.011)  # one grid step (0.01) of radius
    # the same blob outside an allowed area does not count
    allowed = X < 0.2
    edge_bad = bad & allowed
    assert _largest_level(U, allowed, edge_bad, seed) == pytest.approx(U[allowed].max())


def test_parse_movable():
    (c,) = parse_movable("j2>=30")
    assert c.index == 2 and c.op == ">=" and c.value == pytest.approx(math.radians(30))
    assert len(parse_movable("j2>=30, j1<=120")) == 2 and parse_movable("") == []
    for bad in ("j3>=1", "j2>30", "x>=1", "j2>=abc"):
        with pytest.raises(MovableError, match="jN>=DEG"):
            parse_movable(bad)


@pytest.fixture(scope="module")
def analysis():
    return attraction_analysis(G, R2, TARGET, parse_movable("j2>=30"), step_deg=1.0,
                               basin_step_deg=10.0, image_step_deg=40.0)


@pytest.mark.slow
def test_attraction_domains_are_consistent(analysis):
    a = analysis
    d = a.to_dict()
    # inside each domain dU/dt <= 0 and U < U0; the movable one respects j2 >= 30
    assert np.all(a.dUdt[a.omega] <= 0) and np.all(a.U[a.omega] < a.U0)
    assert np.all(a.dUdt[a.omega_movable] <= 0) and np.all(a.U[a.omega_movable] < a.U0_movable)
    J2 = np.broadcast_to(a.j2_grid, a.U.shape)
    assert np.all(J2[a.omega_movable] >= math.radians(30) - 1e-12)
    # the level set is the largest: just above U0 the connected set meets a point with dU/dt > 0
    # or the grid edge (checked by recomputing it at a slightly larger level)
    from scipy import ndimage
    lab, _ = ndimage.label(a.U < a.U0 * 1.05 + 1e-12)
    i = (int(np.argmin(abs(a.j1_grid - TARGET[1]))), int(np.argmin(abs(a.j2_grid - TARGET[2]))))
    comp = lab == lab[i]
    edge = np.zeros_like(comp)
    edge[[0, -1], :] = edge[:, [0, -1]] = True
    assert np.any(comp & ((a.dUdt > 0) | edge))
    # what bounds U0 is a cell with dU/dt > 0 or on the grid's edge, joined to the target
    # at the level U <= U0 but not within U < U0
    lim = d["U0_limited_by"]["strict"]
    k = (int(np.argmin(abs(np.degrees(a.j1_grid) - lim["j_deg"][0]))),
         int(np.argmin(abs(np.degrees(a.j2_grid) - lim["j_deg"][1]))))
    assert (a.dUdt[k] > 0) if lim["reason"] == "dUdt>0" else edge[k]
    lab, _ = ndimage.label(a.U <= a.U0)
    assert lab[k] == lab[i] and not a.omega[k]
    # every start that the analysis certifies converges in the simulated closed loop
    assert d["certified_starts_converged"] == 1.0
    assert d["certified_movable_starts_converged"] == 1.0
    for key in ("U0", "U0_movable", "region_fraction", "region_fraction_movable",
                "dUdt_nonpositive_in_region", "simulated_basin_fraction"):
        assert key in d
    assert 0 < d["region_fraction"] <= d["region_fraction_movable"] <= 1
    assert d["simulated_basin_image_loop"]["starts"] == 20
    # the paper's "light shade": dU/dt <= 0 over the whole fitting region (independent check
    # at points off the analysis grid)
    rng = np.random.default_rng(2)
    j = np.radians(np.c_[np.zeros(200), rng.uniform(20, 60, 200), rng.uniform(60, 100, 200)])
    e = binocular_of_joints(j, G)[:, :2] - binocular_of_joints(TARGET, G)[:2]
    assert d["dUdt_nonpositive_in_region"] == bool(
        np.all(lyapunov_rate(binocular_jacobian(j, G)[:, :2, 1:], R2, e, 1.0) <= 0))
    json.dumps(d)


def test_planar_target_required():
    with pytest.raises(ValueError, match="J0 = 0"):
        attraction_analysis(G, R2, np.radians([5.0, 40.0, 80.0]))
    with pytest.raises(ValueError, match="movable"):
        attraction_analysis(G, R2, np.radians([0.0, 40.0, 20.0]), parse_movable("j2>=30"))


@pytest.mark.slow
def test_cli_attraction_json(tmp_path):
    out = subprocess.run([sys.executable, "-m", "lvs.cli", "analyze", "attraction", "--json",
                          "--grid-deg", "2", "--basin-deg", "20", "--target-joints", "0,35,75",
                          "--out", str(tmp_path)],
                         capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert d["target_joints_deg"] == [0.0, 35.0, 75.0]
    assert {"U0", "U0_movable", "region_fraction", "region_fraction_movable",
            "dUdt_nonpositive_in_region", "simulated_basin_fraction"} <= set(d)
    assert (tmp_path / "fig9_attraction_xz.png").exists()
    assert (tmp_path / "fig10_attraction_joints.png").exists()
    assert json.loads((tmp_path / "result.json").read_text())["U0"] == d["U0"]
    bad = subprocess.run([sys.executable, "-m", "lvs.cli", "analyze", "attraction",
                          "--movable", "j2=>30"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--movable" in bad.stderr


@pytest.mark.parametrize("start_deg", [(0.0, 60.0, 35.0), (0.0, -20.0, 150.0), (0.0, 130.0, 155.0)])
def test_basin_loop_is_eq7_in_joint_space(start_deg):
    """The simulated basin runs ServoLoop on the kinematic plant with angular cameras; its
    joint path must be the 30 Hz Euler recursion of eq (7) with exact binocular coordinates,
    ``j <- clip(j - lambda dt R (V(j) - V_d))`` (V from eq 2 of the arm's true hand point),
    while the cameras turn (gaze on) and a joint runs into its limit (the last start)."""
    start = np.radians(start_deg)
    conv, path = _basin_episode(start, G, R2, forward(TARGET, G.Lu, G.Lf), 1.5, 1 / 30, 20.0,
                                BASIN_TOL_PX)
    lo, up = np.array(G.joint_lower), np.array(G.joint_upper)
    V_d = binocular_of_joints(TARGET, G)[:2]
    j = start.copy()
    ref = [j]
    for _ in range(len(path) - 1):
        j = j.copy()
        j[1:] -= 1.5 / 30 * R2 @ (binocular_of_joints(j, G)[:2] - V_d)
        j = np.clip(j, lo, up)
        ref.append(j)
    assert conv
    assert np.abs(path - np.array(ref)).max() < 1e-9
    if start_deg[1] == 130.0:  # this start's path is clipped at a joint limit on its way
        assert np.any((path <= lo + 1e-12) | (path >= up - 1e-12))
    assert np.degrees(np.abs(path[-1] - TARGET)).max() < 0.1  # BASIN_TOL_PX is that tight
