"""Faults in the servo loop: the grammar, the corruptions, and the promised behaviour on
image-in-the-loop episodes (bridged faults keep the clean path; unbridged ones stop the
arm within one frame; no command is ever NaN or above the limit)."""

from __future__ import annotations

import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.runtime.faults import FRAME_DT, Drop, FaultError, Jerk, Occluder, Occlusion, Outlier, parse_faults
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.metrics import path_deviation_mm
from lvs.servo.scenarios import SCENARIOS

G = Geometry()
MAX_TIME = 3.0


def test_grammar_and_its_errors():
    f = parse_faults(["occlusion:marker=target,start=2.0,frames=10,eye=left", "outlier:start=1.5,px=30",
                      "drop:start=2,frames=3", "jerk:start=2,deg=-5", "occluder:start=3",
                      "distractor:start=1,offset_mm=20"])
    assert [x.kind for x in f] == ["occlusion", "outlier", "drop", "jerk", "occluder", "distractor"]
    assert (f[0].marker, f[0].frames, f[0].eye, f[0].k0) == ("target", 10, "left", 60)
    assert f[3].deg == -5.0 and f[1].px == 30.0
    assert f[0].describe() == {"kind": "occlusion", "start_s": 2.0, "marker": "target",
                               "frames": 10, "eye": "left"}
    for bad, word in [("nosuch:start=1", "unknown fault kind"), ("drop:frames=2", "start"),
                      ("outlier:start=1,px=nan", "out of range"), ("jerk:start=1,deg=x", "not a"),
                      ("occlusion:start=1,marker=arm", "choose"), ("drop:start=1,frames=0", "at least"),
                      ("noise:px=1", "--noise-px"), ("occlusion:start=1,frames=2.5", "whole")]:
        with pytest.raises(FaultError, match=word):
            parse_faults([bad])


def test_feature_corruptions_are_exact_and_seeded():
    raw = np.arange(8.0).reshape(2, 4)
    occ = Occlusion(start_s=3 * FRAME_DT, marker="hand", frames=2, eye="right")
    rng = np.random.default_rng(0)
    out = [occ.corrupt(k, raw, rng) for k in range(7)]
    hidden = [k for k, o in enumerate(out) if np.isnan(o).any()]
    assert hidden == [3, 4]
    assert np.isnan(out[3][0, [1, 3]]).all() and np.isfinite(out[3][0, [0, 2]]).all()
    assert np.isfinite(out[3][1]).all()
    drop = Drop(start_s=FRAME_DT, frames=1)
    assert np.isnan(drop.corrupt(1, raw, rng)).all() and np.array_equal(drop.corrupt(2, raw, rng), raw)

    def jump(seed):
        o = Outlier(start_s=0.0, px=25.0, marker="target")
        return o.corrupt(0, raw, np.random.default_rng(seed)) - raw, o.events
    d, events = jump(7)
    assert np.count_nonzero(d) == 1 and abs(d[1][d[1] != 0][0]) == 25.0 and not d[0].any()
    assert np.array_equal(jump(7)[0], d) and len(events) == 1


def _episode(faults=(), resume=False, max_time=MAX_TIME):
    spec = EpisodeSpec(geometry=G, scenario=SCENARIOS["region-back"](G),
                       faults=parse_faults(list(faults)),
                       loop=LoopConfig(max_time_s=max_time, resume_on_reappear=resume))
    return run_episode(spec)


def _safe(m):
    assert m["command_finite"] and m["command_within_limit"] and m["joints_within_limits"]
    assert m["max_abs_joint_velocity_rad_s"] <= 1.0 + 1e-9


@pytest.fixture(scope="module")
def clean():
    ep = _episode()
    assert ep.metrics["stop_reason"] == "timeout" and ep.metrics["fault_events"] == []
    return ep


@pytest.mark.parametrize("fault", ["occlusion:marker=hand,start=1,frames=5", "drop:start=1,frames=3",
                                   "outlier:start=1,px=40", "jerk:start=1,deg=-8"])
def test_bridgeable_faults_keep_the_clean_path(clean, fault):
    ep = _episode([fault])
    m = ep.metrics
    _safe(m)
    assert m["stop_reason"] == "timeout", m["stop_detail"]
    assert m["fault_events"] and m["fault_events"][0][0] == pytest.approx(1.0)
    # the hand keeps to the clean run's path (a jerk may pause the arm, never bend it) ...
    assert path_deviation_mm(ep.log.truth_hand, clean.log.truth_hand) < 3.0
    # ... and ends as close to the target (the clean run is at ~0.5 mm after 3 s)
    assert abs(m["final_error_mm"] - clean.metrics["final_error_mm"]) < 1.0


def test_occluder_stops_the_arm_within_a_frame_of_the_loss():
    ep = _episode(["occluder:start=1"])
    m, log = ep.metrics, ep.log
    _safe(m)
    assert m["stop_reason"] == "feature_lost" and "hand" in m["stop_detail"]
    # the marker is hidden from frame 30 on (the tracker sees nothing: raw NaN) ...
    assert np.isnan(log.hand_raw[30:]).all() and np.isfinite(log.hand_raw[:30]).all()
    # ... the smoother coasts 10 frames, the 11th declares the loss: the command is zero at once
    assert len(log.t) == 30 + 11
    assert np.all(log.joint_velocity_cmd[-1] == 0) and np.any(log.joint_velocity_cmd[-2] != 0)
    assert m["joint_speed_after_stop_rad_s"] < 1e-3  # measured one frame later


def test_resume_on_reappear_holds_then_resumes(clean):
    ep = _episode(["occlusion:marker=hand,start=1,frames=20"], resume=True)
    m, log = ep.metrics, ep.log
    _safe(m)
    assert m["stop_reason"] == "timeout"
    texts = [e[1] for e in m["fault_events"]]
    assert any("holding still" in t for t in texts) and any("resuming" in t for t in texts)
    held = np.flatnonzero(np.all(log.joint_velocity_cmd == 0, axis=1))
    assert set(range(41, 50)) <= set(held)            # lost at frame 40 (30 + 11 - 1), measured at 50
    assert np.any(log.joint_velocity_cmd[51] != 0)      # servoing again
    assert path_deviation_mm(log.truth_hand, clean.log.truth_hand) < 3.0
    assert m["final_error_mm"] < 5.0


def test_without_resume_the_same_fault_stops():
    ep = _episode(["occlusion:marker=hand,start=1,frames=20"], max_time=2.0)
    assert ep.metrics["stop_reason"] == "feature_lost"
    assert np.all(ep.log.joint_velocity_cmd[-1] == 0)


def test_plant_faults_act_on_the_rendered_scene():
    from lvs.plant.scene import HAND_RGB, coverage
    from lvs.plant.sim import HandEyeSim

    with HandEyeSim(G) as sim:
        sc = SCENARIOS["region-back"](G)
        sim.reset(sc.start_joints, camera_angles=np.radians([20.0, 15.0, 25.0]), target=sc.target)
        hand = sim.hand_position()
        u, v = np.round(sim.project("left", hand)).astype(int)
        assert coverage(sim.render("left"), "hand")[v, u] > 0.9
        Occluder(start_s=0.0).before_frame(0, sim)      # real geometry in front of the marker
        assert coverage(sim.render("left"), "hand").sum() == 0
        a0 = sim.camera_angles()
        Jerk(start_s=0.0, deg=4.0, eye="left").before_frame(0, sim)
        assert np.degrees(sim.camera_angles() - a0) == pytest.approx([4.0, 0.0, 0.0], abs=1e-6)
        sim.reset(sc.start_joints, camera_angles=a0, target=sc.target)
        ball = sim.add_sphere(hand + [-0.06, 0.0, 0.0], 0.008, HAND_RGB)   # a distractor
        cov = coverage(sim.render("left"), "hand")
        ub, vb = sim.project("left", hand + [-0.06, 0.0, 0.0])
        vv, uu = np.mgrid[: cov.shape[0], : cov.shape[1]]
        near = (uu - ub) ** 2 + (vv - vb) ** 2 < 8 ** 2
        assert cov[near].sum() > 10 and cov[near].sum() == pytest.approx(cov.sum() - cov[~near].sum())
        sim.move_body(ball, hand + [-0.06, 0.0, 0.5])                     # far behind: smaller
        assert coverage(sim.render("left"), "hand")[near].sum() < cov[near].sum() / 2
        sim.remove_body(ball)
        assert coverage(sim.render("left"), "hand")[near].sum() == 0


def test_distractor_beside_the_path_is_ignored_and_on_it_stops_safely(clean):
    beside = _episode(["distractor:start=0.5,offset_mm=40"])
    assert beside.metrics["stop_reason"] == "timeout"
    assert path_deviation_mm(beside.log.truth_hand, clean.log.truth_hand) < 0.01
    on = _episode(["distractor:start=0.5,offset_mm=0"])
    _safe(on.metrics)
    assert on.metrics["stop_reason"] == "feature_lost" and np.all(on.log.joint_velocity_cmd[-1] == 0)


def test_a_held_command_goes_through_the_joint_limit_guard():
    from lvs.model.camera import CameraParameters
    from lvs.servo.laws import LinearVS
    from lvs.servo.task import ServoTask

    cam = CameraParameters.from_sensor(G.focal, G.sensor, G.resolution)
    task = ServoTask(LinearVS(np.eye(2), camera=cam), joint_lower=G.joint_lower, joint_upper=G.joint_upper,
                     dt=FRAME_DT)
    hi = np.array(G.joint_upper)
    at_limit = hi - [0.0, 0.0, 0.001]
    u = task.guard(np.array([0.0, -0.5, 0.5]), at_limit)
    assert u[1] == -0.5 and at_limit[2] + u[2] * FRAME_DT == pytest.approx(hi[2], abs=1e-12)
    assert np.all(task.guard(np.ones(3), np.full(3, np.nan)) == 0)


def test_the_supervisor_sends_what_the_verdict_says():
    """Go on: the command as computed; coast: the last go-on command, guarded at the measured
    joints, and the last camera rates; hold: zero; stop or the last period: zero and halt."""
    from types import SimpleNamespace

    from lvs.servo.loop import Supervisor
    from lvs.servo.stop import Verdict
    from lvs.servo.task import Measurement, TaskResult

    verdicts = iter([Verdict(), Verdict(coast=True), Verdict(coast=True), Verdict(hold=True), Verdict(),
                     Verdict("converged")])
    rules = SimpleNamespace(reset=lambda: None, judge=lambda *a: next(verdicts))
    hi = np.array(G.joint_upper)
    guarded = []

    def guard(u, joints):
        guarded.append((u.copy(), joints.copy()))
        return np.minimum(u, (hi - joints) / FRAME_DT)

    sup = Supervisor(rules, guard)
    far = hi - 0.5
    near = far.copy()
    near[2] = hi[2] - 0.001
    m = Measurement(np.zeros(4), np.zeros(4), np.zeros(3), far)
    m_near = Measurement(np.zeros(4), np.zeros(4), np.zeros(3), near)
    u1, w1 = np.array([0.1, 0.2, 0.3]), np.array([0.01, 0.02, 0.03])
    ok = TaskResult(u1, np.zeros(2), 1.5, True)
    c = sup.decide(0, False, 0.0, None, ok, m, w1, 0.05)
    assert np.array_equal(c.u, u1) and np.array_equal(c.w, w1) and c.z == 0.05 and not c.halt
    other = TaskResult(np.array([9.0, 9.0, 9.0]), np.zeros(2), 1.5, True)
    c = sup.decide(1, False, 0.1, None, other, m_near, np.ones(3), 1.0)  # coast: the held command
    assert np.array_equal(c.w, w1) and c.z == 0.05 and not guarded == []
    assert np.array_equal(guarded[-1][0], u1) and np.array_equal(guarded[-1][1], near)
    assert c.u[2] == pytest.approx(0.001 / FRAME_DT, rel=1e-9) and c.u[:2].tolist() == u1[:2].tolist()
    c = sup.decide(2, False, 0.2, None, other, m, np.ones(3), 1.0)  # still coasting: still u1's
    assert np.array_equal(c.u, u1) and np.array_equal(c.w, w1)
    c = sup.decide(2, False, 0.2, None, ok, m, w1, 0.05)                   # hold
    assert not c.u.any() and not c.w.any() and c.z == 0.0 and not c.halt
    c = sup.decide(3, False, 0.3, None, ok, m, np.array([np.nan, 0.5, 0.5]), np.nan)
    assert np.array_equal(c.u, np.zeros(3)) and c.w.tolist() == [0.0, 0.5, 0.5] and c.z == 0.0
    c = sup.decide(4, False, 0.4, None, ok, m, w1, 0.05)                   # a stop
    assert c.halt and c.verdict.stop == "converged" and not c.u.any() and not c.w.any()
