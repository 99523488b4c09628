"""R learned while servoing (lvs.studies.learning) on the kinematic model, from a wrong start."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_online import eq5_R, wrong_start

from lvs.calibration.design import model_map
from lvs.calibration.maps import load_map
from lvs.model.geometry import Geometry
from lvs.studies.learning import LearningRun, fixed_map_episodes, learn_episodes, row_relative_error

G = Geometry()


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    out = tmp_path_factory.mktemp("learn")
    start = model_map(G, step_deg=2.0).replace(R=wrong_start())
    return start, learn_episodes(start, 20, method="rls", seed=1, out_dir=out), out


def test_learning_from_a_wrong_start_moves_R_to_the_eq5_fit(learned):
    start, run, _ = learned
    truth = eq5_R()  # eq (5) fitted to the analytic model over the region
    assert row_relative_error(start.R, truth) > 0.2
    assert row_relative_error(run.R[-1], truth) < 0.02  # measured 0.09 %
    assert all(r["converged"] and r["within_joint_limits"] for r in run.rows)
    assert all(r["final_error_mm"] < 0.5 for r in run.rows)
    assert sum(r["updates"] for r in run.rows) > 100


@pytest.mark.slow
def test_learned_R_lands_within_8_percent_of_the_recorded_absolute_map(learned, tmp_path):
    """The issue's line: ``lvs record`` + ``lvs calibrate`` (rendered, absolute eq 5) against
    20 RLS episodes from the wrong start; the joint paths of the last 5 against that map's."""
    import lvs.cli as cli
    start, run, _ = learned
    log, ref = str(tmp_path / "explore.npz"), str(tmp_path / "map.json")
    assert cli.main(["record", "--out", log, "--quiet"]) == 0
    assert cli.main(["calibrate", log, "--out", ref]) == 0
    batch = load_map(ref)
    assert batch.mode == "absolute" and row_relative_error(start.R, batch.R) > 0.3
    assert row_relative_error(run.R[-1], batch.R) < 0.08  # measured 3.4 %
    fixed = fixed_map_episodes(batch, 20, seed=1)
    mine = np.mean([r["joint_path_deviation_deg"] for r in run.rows[-5:]])
    theirs = np.mean([f.joint_path_deviation_deg for f in fixed[-5:]])
    assert mine <= 1.5 * theirs  # measured 0.88


def test_files_round_trip(learned):
    _, run, out = learned
    back = LearningRun.read_csv(out / "learning.csv")
    assert len(back.rows) == 20 and back.rows[-1]["stop_reason"] == run.rows[-1]["stop_reason"]
    np.testing.assert_allclose(back.R, run.R)
    m = load_map(str(out / "map.json"))
    assert m.mode == "online" and m.C is None and m.provenance["episodes"] == 20
    np.testing.assert_allclose(m.R, run.R[-1])
    assert run.plot(out).exists()


def test_fixed_map_episodes_are_the_same_pairs():
    from lvs.model.kinematics import forward
    from lvs.studies.learning import random_pairs
    fixed = fixed_map_episodes(model_map(G, step_deg=2.0), 2, seed=5)
    for f, (a, b) in zip(fixed, random_pairs(2, 5), strict=True):
        assert f.converged and np.array_equal(f.joints[0], a)
        assert np.linalg.norm(f.hand[-1] - forward(b, G.Lu, G.Lf)) < 1e-3


def test_cli_learn_bad_input(tmp_path, capsys):
    import lvs.cli as cli
    for argv, message in [
        (["learn", "--map", str(tmp_path / "nope.json"), "--out", str(tmp_path / "o")], "no such file"),
        (["learn", "--map", "x.json", "--out", str(tmp_path), "--episodes", "0"], "from 1 to 10000"),
        (["learn", "--map", "x.json", "--out", str(tmp_path), "--method", "newton"], "invalid choice"),
    ]:
        try:
            status = cli.main(argv)
        except SystemExit as exc:
            status = exc.code
        err = capsys.readouterr().err
        assert status == 2 and message in err and err.count("\n") == 1, err


def test_lvs_servo_learn_online_builds_the_learning_law(capsys):
    """`lvs servo --learn online` puts the spec's learner into the law; C-VS cannot learn."""
    import lvs.cli as cli
    from lvs.calibration.maps import PAPER_REGION
    from lvs.calibration.online import OnlineForwardMap
    from lvs.model.camera import CameraParameters
    from lvs.servo.episode import EpisodeSpec, build_law
    from lvs.servo.laws import OnlineLVS
    from lvs.servo.scenarios import SCENARIOS

    learner = OnlineForwardMap(wrong_start(), PAPER_REGION)
    spec = EpisodeSpec(geometry=G, scenario=SCENARIOS["region"](G), learner=learner)
    law = build_law(spec, CameraParameters.from_sensor(G.focal, G.sensor, G.resolution))
    assert isinstance(law, OnlineLVS) and law.learner is learner
    assert spec.describe()["learn"] == "online"
    assert cli.main(["servo", "--learn", "online", "--law", "cvs"]) == 2
    err = capsys.readouterr().err
    assert "--law lvs" in err and err.count("\n") == 1


@pytest.mark.slow
def test_learn_killed_at_episode_k_resumes_at_k_plus_1_and_ends_with_the_uninterrupted_map(tmp_path):
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    from lvs.calibration.design import model_map
    from lvs.model.geometry import Geometry
    from lvs.studies.learning import learn_episodes

    root = Path(__file__).resolve().parents[1]
    start = model_map(Geometry().with_overrides(["Lu_mm=325", "Lf_mm=494", "W_mm=-260", "K_mm=-260"]),
                      step_deg=5.0)
    start.save(str(tmp_path / "start.json"))
    whole = learn_episodes(start, 8, seed=3)  # uninterrupted, no files
    out = tmp_path / "learn"
    argv = [sys.executable, "-m", "lvs.cli", "learn", "--map", str(tmp_path / "start.json"),
            "--episodes", "8", "--seed", "3", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(root)}
    p = subprocess.Popen(argv, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if (out / "learning.csv").exists() and len((out / "learning.csv").read_text().splitlines()) >= 3:
            break  # two episodes written
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    p.wait()
    with np.load(out / "learner.npz") as z:
        k = json.loads(str(z["meta"]))["episode"]
    assert 1 <= k < 8  # a row written after the last saved state is run again
    first = (out / "learning.csv").read_text().splitlines()[: k + 1]
    rerun = subprocess.run(argv, cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode in (0, 1), rerun.stderr
    assert f"resumed after episode {k} " in rerun.stdout
    lines = (out / "learning.csv").read_text().splitlines()
    assert len(lines) == 9 and lines[: k + 1] == first
    R = np.array(json.loads((out / "map.json").read_text())["R"])
    assert np.array_equal(R, whole.R[-1])  # the same map, to the last bit
    assert [r["updates"] for r in LearningRun.read_csv(out / "learning.csv").rows] == \
        [r["updates"] for r in whole.rows]
