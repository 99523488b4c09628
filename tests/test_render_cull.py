"""The render path's speed-ups change no pixel: culling, and the cut arm meshes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant.kinematic import gaze_angles
from lvs.plant.scene import ASSETS, UPPER_ARM_RADIUS
from lvs.plant.sim import HandEyeSim
from lvs.servo.scenarios import SCENARIOS


def test_culled_windows_equal_unculled_ones_pixel_for_pixel():
    g = Geometry(resolution=(160, 120))
    rng = np.random.default_rng(3)
    n_hidden = 0
    with HandEyeSim(g, renderer="tiny") as sim:  # the culling is TinyRenderer's
        for name in ("paper-1", "region"):
            sc = SCENARIOS[name](g)
            sim.reset(sc.start_joints, gaze_angles(g, forward(sc.start_joints, g.Lu, g.Lf), sc.target),
                      sc.target)
            for side in ("left", "right"):
                for P in (sim.hand_position(), sim.target_position()):
                    uv = sim.project(side, P)
                    for _ in range(4):
                        w, h, k = int(rng.integers(6, 40)), int(rng.integers(6, 40)), int(rng.choice([1, 3]))
                        u0 = int(uv[0] + rng.normal(0, 15) - w / 2)
                        v0 = int(uv[1] + rng.normal(0, 15) - h / 2)
                        sim.bullet.cull = True
                        a = sim.render_window(side, u0, v0, w, h, k)
                        n_hidden += len(sim.bullet.hidden)
                        sim.bullet.cull = False
                        b = sim.render_window(side, u0, v0, w, h, k)
                        assert not sim.bullet.hidden
                        np.testing.assert_array_equal(a, b)
            sim.bullet.cull = True
            full = sim.render("left")
            sim.bullet.cull = False
            np.testing.assert_array_equal(full, sim.render("left"))
    assert n_hidden > 0  # the culling did hide something


def _obj(path: Path):
    v, f = [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:]])
        elif line.startswith("f "):
            f.append([int(t.split("//")[0]) - 1 for t in line.split()[1:]])
    return np.array(v), np.array(f)


def test_arm_meshes_are_closed_outward_and_the_rod_has_the_arm_radius():
    for name in ("rod.obj", "taper.obj"):
        v, f = _obj(ASSETS / name)
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        n = np.cross(b - a, c - a)
        centre = (a + b + c) / 3
        out = centre - np.column_stack([np.clip(centre[:, 0], 0, 1), np.zeros((len(f), 2))])
        side = np.abs(centre[:, 0] - np.round(centre[:, 0])) > 1e-9  # faces not on a cap
        assert np.all(np.einsum("ij,ij->i", n[side], out[side]) > 0), name  # wound outwards
        caps = ~side
        assert np.all(np.sign(n[caps, 0]) == np.where(centre[caps, 0] > 0.5, 1, -1)), name
    v, _ = _obj(ASSETS / "rod.obj")
    np.testing.assert_allclose(np.hypot(v[:, 1], v[:, 2]).max(), UPPER_ARM_RADIUS, atol=1e-8)
