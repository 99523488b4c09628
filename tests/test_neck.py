"""Sec 2.4's neck claim: zeta folded into theta, against independent constructions."""

from __future__ import annotations

import math

import numpy as np

from lvs.calibration.design import model_fit
from lvs.model.binocular import angles_from_binocular
from lvs.model.geometry import Geometry
from lvs.model.neck import binocular_from_point_neck, fold_neck
from lvs.studies.neck import neck_study

G = Geometry()


def _Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_the_turned_head_fixates_the_point():
    """Independent construction: base Ry(zeta), camera Ry(zeta) Rx(-alpha_D) Ry(alpha) at
    head + Ry(zeta)(-+E, 0, 0); each optical axis must pass through P."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        P = G.head + rng.uniform([-0.2, -0.1, 0.3], [0.6, 0.4, 0.8])
        zeta = rng.uniform(-0.6, 0.6)
        aL, aR, aD = angles_from_binocular(binocular_from_point_neck(P, G.head, G.E, zeta))
        cd, sd = math.cos(aD), math.sin(aD)
        Rx = np.array([[1, 0, 0], [0, cd, sd], [0, -sd, cd]])
        for a, sign in ((aL, -1), (aR, 1)):
            centre = G.head + _Ry(zeta) @ np.array([sign * G.E, 0, 0])
            axis = (_Ry(zeta) @ Rx @ _Ry(a))[:, 2]
            ray = (P - centre) / np.linalg.norm(P - centre)
            np.testing.assert_allclose(ray, axis, atol=1e-12)


def test_folding_is_exact_only_far_away_and_level():
    """A level point far away: a neck turn shifts theta by -zeta and nothing else (to the
    order E/r); at arm's length the vergence moves by a measurable amount."""
    zeta = math.radians(20)
    far = G.head + 1e4 * np.array([math.sin(0.5), 0, math.cos(0.5)])
    V0 = binocular_from_point_neck(far, G.head, G.E, 0.0)
    Vf = fold_neck(binocular_from_point_neck(far, G.head, G.E, zeta), zeta)
    np.testing.assert_allclose(Vf, V0, atol=1e-5)
    near = G.head + 0.5 * np.array([math.sin(0.5), 0, math.cos(0.5)])  # 29 deg to the side, 0.5 m
    g0 = binocular_from_point_neck(near, G.head, G.E, 0.0)[0]
    gz = binocular_from_point_neck(near, G.head, G.E, zeta)[0]
    # gamma = atan((r sin phi + E)/(r cos phi)) - atan((r sin phi - E)/(r cos phi)), phi = 0.5 - zeta
    def gamma(phi):
        return math.atan2(0.5 * math.sin(phi) + G.E, 0.5 * math.cos(phi)) - \
            math.atan2(0.5 * math.sin(phi) - G.E, 0.5 * math.cos(phi))
    assert abs(g0 - gamma(0.5)) < 1e-12
    assert abs(gz - gamma(0.5 - zeta)) < 1e-12 and gz > g0 * 1.05  # turned towards it: nearer the normal


def test_study_reference_is_eq5_and_the_claim_is_measured():
    s = neck_study(G, (-20, 0, 20), step_deg=5.0)
    np.testing.assert_allclose(s.reference.R, model_fit(G, 5.0).R, rtol=1e-12)
    d = s.to_dict()
    assert [r["zeta_deg"] for r in d["per_angle"]] == [-20, 0, 20]
    assert d["per_angle"][1]["R_change_pct"] == [[0.0, 0.0], [0.0, 0.0]]
    assert s.worst_R_change > 0.05 and s.worst_gamma_change_deg > 0.5  # not invariant
    small = neck_study(G, (-1, 0, 1), step_deg=5.0)
    assert small.worst_R_change < 0.1 * s.worst_R_change  # and the change grows with the turn


def test_neck_claim_verdict_follows_the_measurement():
    from lvs.studies.experiments.neck import NECK_HELD_PCT, neck_result
    wide = neck_result(neck_study(G, (-20, 0, 20), step_deg=5.0))
    tiny = neck_result(neck_study(G, (-0.2, 0, 0.2), step_deg=5.0))
    assert wide.claims[0].verdict == "DID NOT HOLD" and wide.numbers["worst_R_change_pct"] > NECK_HELD_PCT
    assert tiny.claims[0].verdict == "HELD"  # a fifth of a degree is a pure change of direction
    assert "zeta 20 deg" in wide.claims[0].ours
