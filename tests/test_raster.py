"""The compiled window renderer (plant/raster.py) draws what TinyRenderer draws.

Reference: TinyRenderer's own window of the same state (``HandEyeSim.bullet.window``), taken
inside real episodes, on the windows the servo asked for. Pixels may differ only on a
silhouette edge, i.e. within one pixel of a pixel whose TinyRenderer samples change colour
(every body has one flat colour, so a colour change between samples is a change of the
segmentation mask wherever it can be seen).
"""

from __future__ import annotations

import numpy as np
import pytest

from lvs.model.geometry import Geometry
from lvs.plant.scene import HAND_RGB, PlantError
from lvs.plant.sim import HandEyeSim
from lvs.runtime.faults import OCCLUDER_RGB, parse_faults
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS

EVERY = 7  # compare every 7th window of an episode (lean)


def _edge_pixels(sim: HandEyeSim, side: str, u0: int, v0: int, w: int, h: int, k: int) -> np.ndarray:
    """(h, w) bool: pixels within one pixel of a pixel whose TinyRenderer samples change colour."""
    # (k(h+4), k(w+4), 3)
    pad = sim.bullet.draw(side, u0 - 2, v0 - 2, w + 4, h + 4, k)[..., :3].astype(np.int16)
    change = np.zeros(pad.shape[:2], dtype=bool)
    dv = (pad[1:] != pad[:-1]).any(axis=2)
    du = (pad[:, 1:] != pad[:, :-1]).any(axis=2)
    change[1:] |= dv
    change[:-1] |= dv
    change[:, 1:] |= du
    change[:, :-1] |= du
    px = change.reshape(h + 4, k, w + 4, k).any(axis=(1, 3))  # a change inside the pixel
    near = px.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            near[1:-1, 1:-1] |= px[1 + di:h + 3 + di, 1 + dj:w + 3 + dj]
    return near[2:-2, 2:-2]


def _compare_in_episode(monkeypatch, scenario: str, k: int, max_time_s: float, faults=()) -> dict:
    """Run an episode with the compiled renderer; every EVERY-th window also by TinyRenderer."""
    stats = {"windows": 0, "pixels": 0, "differ": 0, "off_edge": 0, "drawn_px": 0, "occluder_px": 0}
    original = HandEyeSim.render_window
    calls = [0]

    def spy(self, side, u0, v0, w, h, k_=8):
        out = original(self, side, u0, v0, w, h, k_)
        calls[0] += 1
        if calls[0] % EVERY == 0:
            ref = self.bullet.window(side, u0, v0, w, h, k_)
            differ = (out != ref).any(axis=2)
            stats["windows"] += 1
            stats["pixels"] += differ.size
            stats["differ"] += int(differ.sum())
            stats["drawn_px"] += int((ref[..., 2] < 250).sum())
            stats["occluder_px"] += int((ref == np.float32(OCCLUDER_RGB[0])).all(axis=2).sum())
            if differ.any():
                stats["off_edge"] += int((differ & ~_edge_pixels(self, side, u0, v0, w, h, k_)).sum())
        return out

    monkeypatch.setattr(HandEyeSim, "render_window", spy)
    g = Geometry()
    spec = EpisodeSpec(geometry=g, scenario=SCENARIOS[scenario](g), supersample=k, renderer="compiled",
                       loop=LoopConfig(max_time_s=max_time_s), faults=list(faults))
    stats["metrics"] = run_episode(spec).metrics
    return stats


@pytest.mark.parametrize("k", [1, 4])
def test_compiled_windows_equal_tinyrenderer_over_paper1_and_the_region_pairs(monkeypatch, k):
    total = {"windows": 0, "pixels": 0, "differ": 0, "off_edge": 0, "drawn_px": 0, "occluder_px": 0}
    for name, t in (("paper-1", 6.0), ("region", 3.0), ("region-back", 3.0)):
        s = _compare_in_episode(monkeypatch, name, k, t)
        assert s["metrics"]["stop_reason"] in ("converged", "timeout"), name
        for key in total:
            total[key] += s[key]
    assert total["windows"] >= 30 and total["drawn_px"] > 1000  # the windows showed something
    assert total["differ"] <= 0.005 * total["pixels"], total
    assert total["off_edge"] == 0, total


def test_compiled_windows_draw_the_fault_bodies(monkeypatch):
    """An achromatic occluder and a red distractor, added at run time, are drawn alike."""
    faults = parse_faults(["occluder:start=2", "distractor:start=1"])
    s = _compare_in_episode(monkeypatch, "paper-1", 4, 2.5, faults)
    assert s["windows"] >= 5 and s["occluder_px"] > 20  # the occluder was in the windows
    assert s["differ"] <= 0.005 * s["pixels"], s
    assert s["off_edge"] == 0, s


def test_compiled_window_of_a_known_sphere():
    """A distractor sphere alone on the background: drawn where the projection says, in its colour."""
    g = Geometry(resolution=(160, 120))
    with HandEyeSim(g, renderer="compiled", draw_arm=False) as sim:
        P = sim.hand_position() + np.array([0.0, 0.0, -0.15])  # in front of everything else
        sim.add_sphere(P, 0.01, (40, 40, 40))
        uv = sim.project("left", P)
        u0, v0 = int(uv[0]) - 12, int(uv[1]) - 12
        win = sim.render_window("left", u0, v0, 24, 24, 4)
        grey = win[..., 0] < 250
        vv, uu = np.nonzero(grey)
        cov = (255.0 - win[..., 0])[grey] / (255.0 - 40.0)
        centre = np.array([np.sum(uu * cov), np.sum(vv * cov)]) / cov.sum() + [u0, v0]
        assert np.linalg.norm(centre - uv) < 0.15  # perspective bias of a sphere is below this here
        assert win[int(uv[1]) - v0, int(uv[0]) - u0].tolist() == [40.0, 40.0, 40.0]
        np.testing.assert_array_equal(win, sim.bullet.window("left", u0, v0, 24, 24, 4))
        assert HAND_RGB == (255, 0, 0)


def test_compiled_window_follows_a_body_that_reuses_a_removed_ones_id():
    g = Geometry(resolution=(160, 120))
    with HandEyeSim(g, renderer="compiled") as sim:
        P = sim.hand_position() + np.array([0.0, 0.0, -0.1])
        uv = sim.project("left", P)
        u0, v0 = int(uv[0]) - 10, int(uv[1]) - 10
        a = sim.add_sphere(P, 0.012, OCCLUDER_RGB)
        np.testing.assert_array_equal(sim.render_window("left", u0, v0, 20, 20, 2),
                                      sim.bullet.window("left", u0, v0, 20, 20, 2))
        sim.remove_body(a)
        b = sim.add_sphere(P, 0.006, HAND_RGB)
        assert b == a  # PyBullet gave the new body the old one's id
        win = sim.render_window("left", u0, v0, 20, 20, 2)
        np.testing.assert_array_equal(win, sim.bullet.window("left", u0, v0, 20, 20, 2))
        assert win[10, 10].tolist() == [255.0, 0.0, 0.0]


def test_compiled_renderer_refuses_scenes_it_cannot_draw():
    with pytest.raises(PlantError, match="compiled"):
        HandEyeSim(Geometry(resolution=(160, 120)), renderer="compiled", scene="cluttered")
    with HandEyeSim(Geometry(resolution=(160, 120)), scene="cluttered") as sim:
        assert sim.renderer == "tiny"  # the default falls back where the compiled one cannot draw
