"""lvs sweep's campaign options: each reaches the episode's spec and its CSV row, and a resume
with another value is refused with a line naming the option."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lvs.calibration.design import model_map
from lvs.model.geometry import Geometry
from lvs.studies.sweep import SweepError, episode_spec, load_table, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def _map_file(tmp_path: Path) -> str:
    m = model_map(Geometry())  # scaled unlike the default map, so the spec shows which one it got
    m = dataclasses.replace(m, R=0.9 * np.asarray(m.R))
    path = tmp_path / "m.json"
    m.save(str(path))
    return str(path)


# option -> (run_sweep keyword, value, CSV column and its text, the spec's value)
CASES = {
    "--gain": ("gain", 2.5, ("gain", "2.5"), lambda s: s.lambda_ == 2.5),
    "--law": ("law", "cvs", ("law", "cvs"), lambda s: s.law == "cvs"),
    "--tol-px": ("tol_px", 0.05, ("tol_px", "0.05"), lambda s: s.loop.tol_px == 0.05),
    "--resolution": ("resolution", "160x120", ("resolution", "160x120"),
                     lambda s: tuple(s.geometry.resolution) == (160, 120)),
    "--camera-turn": ("camera_turn", "3,0.5,opposite", ("camera_turn", "3,0.5,opposite"),
                      lambda s: s.camera_turn is not None and s.camera_turn.describe()
                      == {"amp_deg": 3.0, "freq_hz": 0.5, "phase": "opposite"}),
    "--supersample": ("supersample", 2, ("supersample", "2"), lambda s: s.supersample == 2),
    "--render": ("render", "full", ("render", "full"), lambda s: s.render == "full"),
    "--max-time": ("max_time_s", 0.25, ("max_time_s", "0.25"), lambda s: s.loop.max_time_s == 0.25),
    "--map": ("map_path", None, ("map", None), None),  # filled in by the test (a file)
}


@pytest.mark.parametrize("option", list(CASES))
def test_option_reaches_spec_and_csv_and_a_different_resume_is_refused(option, tmp_path):
    key, value, (column, text), in_spec = CASES[option]
    if option == "--map":
        value = text = _map_file(tmp_path)
        R = 0.9 * np.asarray(model_map(Geometry()).R)
        in_spec = lambda s: s.map is not None and np.allclose(s.map.R, R)  # noqa: E731
    kw = {"max_time_s": 0.2, key: value}
    out = tmp_path / "sw"
    run_sweep(out, episodes=1, workers=1, seed=2, **kw)
    row = load_table(out / "episodes.csv")[0]
    assert row["error"] == "", row["error"]
    assert row[column] == text
    settings = json.loads((out / "sweep.json").read_text())["settings"]
    spec, _ = episode_spec(0, settings)
    assert in_spec(spec)
    default, _ = episode_spec(0, {**settings, **_defaults(key)})
    assert not in_spec(default), "the test's value must differ from the default"
    others = {k: v for k, v in kw.items() if k != key}
    with pytest.raises(SweepError, match=f"^{option} differs from the sweep in"):
        run_sweep(out, episodes=1, workers=1, seed=2, **others)


def _defaults(key: str) -> dict:
    """sweep.json's settings of ``key`` at the default of run_sweep."""
    return {"gain": {"gain": 1.5}, "law": {"law": "lvs"}, "tol_px": {"tol_px": 0.02},
            "resolution": {"resolution": None}, "camera_turn": {"camera_turn": None},
            "supersample": {"supersample": 4}, "render": {"render": "windows"},
            "max_time_s": {"max_time_s": 20.0}, "map_path": {"map": None}}[key]


def test_a_changed_map_file_is_refused_on_resume(tmp_path):
    path = _map_file(tmp_path)
    run_sweep(tmp_path / "sw", episodes=1, workers=1, max_time_s=0.1, map_path=path)
    d = json.loads(Path(path).read_text())
    d["R"][0][0] *= 1.01
    Path(path).write_text(json.dumps(d))
    with pytest.raises(SweepError, match=r"^--map differs .*the map file changed"):
        run_sweep(tmp_path / "sw", episodes=1, workers=1, max_time_s=0.1, map_path=path)


@pytest.mark.slow
def test_cli_refuses_a_resume_with_another_gain_in_one_line(tmp_path):
    out = tmp_path / "sw"
    base = [sys.executable, "-m", "lvs.cli", "sweep", "--out", str(out), "--episodes", "1",
            "--workers", "1", "--max-time", "0.1", "--json"]
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    assert subprocess.run(base, cwd=ROOT, env=env, capture_output=True, timeout=120).returncode == 0
    r = subprocess.run(base + ["--gain", "2"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"lvs sweep: error: --gain differs from the sweep in {out} (2.0 here, 1.5 in the sweep on "
        "disk); rerun with the same options or use another --out"]


@pytest.mark.parametrize("argv, word", [(["--law", "cvs", "--vary", "law"], "--law"),
                                        (["--camera-turn", "5,1", "--vary", "camera_turn"], "--camera-turn"),
                                        (["--camera-turn", "5"], "--camera-turn"),
                                        (["--resolution", "big"], "--resolution"),
                                        (["--gain", "0"], "--gain"), (["--tol-px", "-1"], "--tol-px"),
                                        (["--map", "nowhere.json"], "nowhere.json")])
@pytest.mark.slow
def test_bad_campaign_options_are_one_line_errors(argv, word, tmp_path):
    r = subprocess.run([sys.executable, "-m", "lvs.cli", "sweep", "--out", str(tmp_path / "x"),
                        "--episodes", "1", *argv], cwd=ROOT, env={"PYTHONPATH": str(ROOT)},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and word in r.stderr, r.stderr
