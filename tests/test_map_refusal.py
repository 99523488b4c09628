"""A zero, rank-1, NaN or badly scaled R (and a planar map with a j0 row) is refused by every
command that reads a map, with one line naming the file, exit status 2 and nothing written;
the model's and the recorded maps pass. Truth: R's singular values, computed here."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lvs import cli
from lvs.calibration.design import model_map
from lvs.calibration.maps import MAX_R_CONDITION, MapError, check_R, load_map
from lvs.model.geometry import Geometry


def _bad_maps(d):
    m = model_map(Geometry(), step_deg=5.0)
    m.save(str(d / "good.json"))
    obj = json.loads((d / "good.json").read_text())
    R = np.array(obj["R"])
    u, s, vt = np.linalg.svd(R[1:, :2])
    rank1 = R.copy()
    rank1[1:, :2] = s[0] * np.outer(u[:, 0], vt[0])
    j0 = R.copy()
    j0[0, 0] = 0.5
    bad = {"zero": np.zeros((3, 3)), "rank1": rank1, "scaled": R * 1e-3, "huge": R * 1e3,
           "planar_j0": j0}
    for name, a in bad.items():
        (d / f"{name}.json").write_text(json.dumps({**obj, "R": a.tolist()}))
    (d / "nan.json").write_text(json.dumps({**obj, "R": [[float("nan")] * 3] * 3}))
    return ["zero", "rank1", "scaled", "huge", "planar_j0", "nan"]


def test_check_R_against_singular_values():
    g = Geometry()
    for dims in ("planar", "3d"):
        check_R(model_map(g, dims=dims).R, dims)  # the model's map passes
    R = model_map(g).R
    s = np.linalg.svd(R[1:, :2], compute_uv=False)
    assert s[0] / s[1] < MAX_R_CONDITION  # the model's own condition number, about 25
    ill = R.copy()
    ill[1:, :2] = np.diag([s[0], s[0] / (2 * MAX_R_CONDITION)])
    with pytest.raises(MapError, match="ill-conditioned"):
        check_R(ill, "planar")
    with pytest.raises(MapError, match="rank-deficient"):
        check_R(np.diag([0.0, 20.0, 0.0]), "planar")
    with pytest.raises(MapError, match="badly scaled"):
        check_R(R * 0.01, "planar")


def test_every_command_that_reads_a_map_refuses_a_bad_R(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("LVS_DEBUG", raising=False)
    names = _bad_maps(tmp_path)
    for name in names:
        f = str(tmp_path / f"{name}.json")
        with pytest.raises(MapError):
            load_map(f)
        for argv in (["servo", "--map", f], ["sweep", "--out", str(tmp_path / f"sw-{name}"), "--map", f],
                     ["learn", "--map", f, "--out", str(tmp_path / f"l-{name}")],
                     ["learn", "--map", str(tmp_path / "good.json"), "--reference", f,
                      "--out", str(tmp_path / f"r-{name}")]):
            assert cli.main(argv) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and f in err[0] and "internal" not in err[0], (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == []  # nothing written


def test_a_map_is_checked_when_written_too(tmp_path):
    m = model_map(Geometry())
    with pytest.raises(MapError, match="zero"):
        m.replace(R=np.zeros((3, 3))).save(str(tmp_path / "z.json"))
    assert not (tmp_path / "z.json").exists()
