"""Where the time of a servo period goes, side by side at several resolutions (``lvs bench``).

Per resolution, in one run on this machine (compare the numbers as ratios):

``render_pair_ms``
    Rendering time per frame (both full frames) inside the full-frame standard episode
    (its ``time_ms_per_frame["render"]``): the floor of a full-frame loop, measured in the
    same run and over the same periods as the loop so that a loaded machine slows both alike.
    ``render_pair_alone_ms``: median of ``render("left") + render("right")`` alone at the
    start of paper-1.
``loop_step_ms``, ``loop_over_render``
    Mean period of the full-frame servo loop (render, track, smooth, law, gaze, log,
    physics) over the standard episode, and its ratio to ``render_pair_ms``.
``loop_breakdown_ms``
    Where that period went, per stage (the episode's ``time_ms_per_frame``: render, readout,
    track, smooth, control, log, physics; the rest is the loop's bookkeeping).
``realtime_factor``, ``realtime_factor_windows``, ``realtime_factor_default``
    Simulated seconds per wall second of the standard episode -- paper-1's first
    ``episode_time_s`` seconds (default 3 s, the transit; the loop's own clock) -- with full
    frames, plain windows (k = 1) and the servo's default camera (supersampled windows), the
    windows drawn by ``window_renderer`` (:data:`lvs.plant.DEFAULT_RENDERER`).
    ``realtime_factor_windows_tiny``, ``realtime_factor_default_tiny``: the same two with
    TinyRenderer drawing the windows (``--renderer tiny``), in the same run.
``tracker_full_ms``, ``tracker_window_ms``, ``simpleblob_ms``
    Per stereo frame (hand and ring in both eyes) on the same rendered frames of a scripted
    motion: :class:`lvs.vision.stereo.StereoTracker` given full frames, given only the windows
    it asks for (crops of the same frames), and :class:`lvs.vision.simpleblob.SimpleBlobCentres`
    (cv2.SimpleBlobDetector) on the full frames, four detections. Five interleaved passes;
    each frame counts with its least time (all three are deterministic).
``tracker_rms_px`` (window mode), ``tracker_full_rms_px``, ``simpleblob_rms_px``
    RMS over both coordinates of all four blobs against the projection of the true marker
    centres (:meth:`lvs.plant.sim.HandEyeSim.project`); SimpleBlobDetector's keypoint nearest
    to the truth counts, ``simpleblob_found`` is the fraction of blobs it found at all.
``smoother_update_ms``, ``law_ms``, ``step_frame_ms``
    One :class:`lvs.vision.smoother.FeatureSmoother` update (4 features), one
    ``compute_control_law`` of L-VS, one ``step_frame`` (8 physics steps).

Each wall-clock time above has a ``*_cpu_ms`` / ``*_cpu`` twin measured with this process's
CPU time (PyBullet's DIRECT mode renders in-process): on a shared, loaded machine the wall
times include waiting for a core, the CPU times do not. The episode's CPU per frame is that
of the standard episode less a 4-frame one (the setting up), over the extra frames.

``raster`` (not per resolution; with the compiled window renderer)
    The compiled code's one-off costs, measured in a child process whose numba cache goes to a
    temporary directory: ``compile_s``, the extra time of a ``HandEyeSim`` with the compiled
    renderer over one with TinyRenderer in a process with an empty cache (compiling
    :func:`lvs.plant.raster.rasterise_window`), ``cached_load_s``, the same in a process that finds
    the cache; ``tracker_compile_s``, ``tracker_cached_load_s``, the same for the tracker: the
    first standard episode (paper-1's transit, default windows) less the second in that process
    (compiling every kernel of :mod:`lvs.vision._compiled`); and ``numba_installed_mb``, the size on
    disk of the installed ``numba`` and ``llvmlite``.

``fit_ms`` (not per resolution): :func:`lvs.calibration.fit.fit_R` (least squares, eq 5) on N
model samples of the paper's region with 0.1 px noise, N = 10^3 .. 10^6, best of 3.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lvs.calibration.fit import fit_R
from lvs.calibration.maps import PAPER_REGION
from lvs.model.binocular import binocular_from_point
from lvs.model.camera import CameraParameters
from lvs.model.geometry import Geometry
from lvs.model.kinematics import forward
from lvs.plant import DEFAULT_RENDERER
from lvs.plant.interface import RENDER_CLOCK
from lvs.plant.kinematic import gaze_angles
from lvs.plant.sim import HandEyeSim
from lvs.runtime.perception import servo_smoother
from lvs.servo.episode import EpisodeSpec, build_law, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS
from lvs.servo.task import Measurement, ServoTask
from lvs.vision.simpleblob import SimpleBlobCentres
from lvs.vision.stereo import StereoTracker

__all__ = ["bench", "bench_resolution", "bench_fit", "bench_raster", "RESOLUTIONS"]

RESOLUTIONS = ((160, 120), (320, 240), (640, 480))


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall and CPU (this process) milliseconds of ``fn()``."""
    fn()
    ts, cs = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.median(cs))


def _episode(g, sc, render: str, k: int, t_s: float, renderer: str = DEFAULT_RENDERER
             ) -> tuple[dict, float, float]:
    """Metrics of the standard episode (its wall time per stage in ``time_ms_per_frame``);
    its CPU ms per frame (the CPU time of the episode less that of a 4-frame one, the setting
    up, over the extra frames); and the CPU ms per frame spent rendering in it
    (:data:`lvs.plant.interface.RENDER_CLOCK`)."""
    out = []
    for t in (0.1, t_s):
        spec = EpisodeSpec(geometry=g, scenario=sc, render=render, supersample=k, renderer=renderer,
                           loop=LoopConfig(max_time_s=t))
        r0 = dict(RENDER_CLOCK)
        c0 = time.process_time()
        m = run_episode(spec).metrics
        out.append((m, time.process_time() - c0, RENDER_CLOCK["cpu_s"] - r0["cpu_s"]))
    (m0, c0, _), (m, c, rc) = out
    n = m["steps"]
    return m, 1e3 * (c - c0) / max(n - m0["steps"], 1), 1e3 * rc / n


def _tracker_frames(sim, n: int) -> list[tuple]:
    """n frames of a scripted motion: (left, right, truth (2, 4) px, head_state)."""
    g = sim.geometry
    frames = []
    sim.set_joint_velocities([0.0, 0.08, -0.12])
    for _ in range(n):
        sim.step_frame()
        truth = np.array([[*sim.project("left", P), *sim.project("right", P)]
                          for P in (sim.hand_position(), sim.target_position())])[:, [0, 2, 1, 3]]
        frames.append((sim.render("left"), sim.render("right"), truth,
                       (sim.camera_angles(), g.head, g.E)))
    sim.set_joint_velocities([0.0, 0.0, 0.0])
    return frames


def _bench_trackers(camera, frames: list[tuple], window_factor: float, repeats: int = 5) -> dict:
    """Per mode: (ms per stereo frame, RMS px, fraction found, CPU ms per stereo frame).

    Each mode runs over the frames ``repeats`` times, the modes interleaved; a frame's time is
    its least over the repeats (the same deterministic work each time: the least is the one
    a shared machine disturbed least), summed over the frames.
    """
    def tracker_run(mode):
        tr = StereoTracker(camera, window_factor=window_factor)
        left, right, _, hs = frames[0]
        tr.update(left, right, head_state=hs)  # acquisition, not timed
        ts, cs, err = [], [], []
        for left, right, truth, hs in frames[1:]:
            if mode == "full":
                c0, t0 = time.process_time(), time.perf_counter()
                f = tr.update(left, right, head_state=hs)
            else:
                imgs = {"left": left, "right": right}
                wins = {}
                for key, (u0, v0, w, h) in tr.windows().items():
                    wins[key] = (imgs[key[1]][v0:v0 + h, u0:u0 + w].astype(np.float32), (u0, v0))
                c0, t0 = time.process_time(), time.perf_counter()
                f = tr.update(windows=wins, head_state=hs)
            ts.append(time.perf_counter() - t0)
            cs.append(time.process_time() - c0)
            err.append(f.I_px - truth)
        return ts, cs, np.array(err)

    det = [SimpleBlobCentres("hand"), SimpleBlobCentres("target")]

    def simpleblob_run(_):
        ts, cs, err = [], [], []
        for left, right, truth, _ in frames[1:]:
            t = c = 0.0
            for e_i, img in enumerate((left, right)):
                c0, t0 = time.process_time(), time.perf_counter()
                found = [d(img) for d in det]
                t += time.perf_counter() - t0
                c += time.process_time() - c0
                for m, cen in enumerate(found):
                    true_uv = truth[m, [e_i, 2 + e_i]]
                    err.append(cen[np.argmin(np.linalg.norm(cen - true_uv, axis=1))] - true_uv if len(cen)
                               else np.array([np.nan, np.nan]))
            ts.append(t)
            cs.append(c)
        return ts, cs, np.array(err)

    modes = {"full": tracker_run, "window": tracker_run, "simpleblob": simpleblob_run}
    runs: dict = {m: [] for m in modes}
    for _ in range(repeats):
        for m, fn in modes.items():
            runs[m].append(fn(m))
    out = {}
    for m, rs in runs.items():
        e = rs[0][2]
        t = np.min([r[0] for r in rs], axis=0).sum()
        c = np.min([r[1] for r in rs], axis=0).sum()
        n = len(frames) - 1
        out[m] = (1e3 * t / n, float(np.sqrt(np.nanmean(e ** 2))), float(np.isfinite(e).mean()), 1e3 * c / n)
    return out


def _loop_numbers(full: tuple, windows: tuple, default: tuple, windows_tiny: tuple, default_tiny: tuple,
                  frame_dt_s: float) -> dict:
    """The loop's entries of a row (module docstring) from :func:`_episode` of the standard
    episode with full frames, plain windows, default windows and those two drawn by TinyRenderer:
    the period is the episode's wall time over its steps, the real-time factors in CPU time the
    control period ``frame_dt_s`` over the CPU time a frame."""
    (m_full, c_full, rc_full), (m_win, c_win, _), (m_def, c_def, _) = full, windows, default
    dt_ms = 1e3 * frame_dt_s
    render = m_full["time_ms_per_frame"]["render"]
    loop = 1e3 * m_full["wall_time_s"] / m_full["steps"]
    return {"render_pair_ms": render, "render_pair_cpu_ms": rc_full, "loop_step_ms": loop,
            "loop_over_render": loop / render, "loop_breakdown_ms": m_full["time_ms_per_frame"],
            "realtime_factor": m_full["realtime_factor"], "realtime_factor_windows": m_win["realtime_factor"],
            "realtime_factor_default": m_def["realtime_factor"], "window_renderer": DEFAULT_RENDERER,
            "realtime_factor_windows_tiny": windows_tiny[0]["realtime_factor"],
            "realtime_factor_default_tiny": default_tiny[0]["realtime_factor"],
            "loop_step_cpu_ms": c_full, "loop_over_render_cpu": c_full / rc_full,
            "realtime_factor_cpu": dt_ms / c_full, "realtime_factor_windows_cpu": dt_ms / c_win,
            "realtime_factor_default_cpu": dt_ms / c_def}


def bench_resolution(res: tuple[int, int], episode_time_s: float = 3.0, repeats: int = 20,
                     track_frames: int = 30) -> dict:
    """The per-resolution numbers of the module docstring, as a dict (ms, px)."""
    g = Geometry(resolution=res)
    sc = SCENARIOS["paper-1"](g)
    camera = CameraParameters.from_sensor(g.focal, g.sensor, g.resolution)
    spec = EpisodeSpec(geometry=g, scenario=sc)
    row: dict = {}
    with HandEyeSim(g) as sim:
        sim.render_window("left", 0, 0, 8, 8, 2)  # loads (or compiles) the compiled renderer
        alpha = gaze_angles(g, forward(sc.start_joints, g.Lu, g.Lf), sc.target)
        sim.reset(sc.start_joints, camera_angles=alpha, target=sc.target)
        row["render_pair_alone_ms"], _ = _median_ms(
            lambda: (sim.render("left"), sim.render("right")), repeats)
        row["step_frame_ms"], _ = _median_ms(sim.step_frame, repeats)
        sim.reset(sc.start_joints, camera_angles=alpha, target=sc.target)
        frames = _tracker_frames(sim, track_frames)
    _episode(g, sc, "windows", spec.supersample, episode_time_s)  # loads (or compiles) the tracker's kernels
    row.update(_loop_numbers(
        _episode(g, sc, "full", 1, episode_time_s), _episode(g, sc, "windows", 1, episode_time_s),
        _episode(g, sc, "windows", spec.supersample, episode_time_s),
        _episode(g, sc, "windows", 1, episode_time_s, "tiny"),
        _episode(g, sc, "windows", spec.supersample, episode_time_s, "tiny"), HandEyeSim.FRAME_DT))
    row["default_supersample"] = spec.supersample
    tr = _bench_trackers(camera, frames, spec.window_factor)
    row["tracker_full_ms"], row["tracker_full_rms_px"], _, row["tracker_full_cpu_ms"] = tr["full"]
    (row["tracker_window_ms"], row["tracker_rms_px"], row["tracker_found"],
     row["tracker_window_cpu_ms"]) = tr["window"]
    (row["simpleblob_ms"], row["simpleblob_rms_px"], row["simpleblob_found"],
     row["simpleblob_cpu_ms"]) = tr["simpleblob"]
    sm = servo_smoother()
    rng = np.random.default_rng(0)
    z = [np.array([100.0, 90.0, 120.0, 121.0]) + 0.5 * k + rng.normal(0, 0.05, 4) for k in range(repeats + 2)]
    it = iter(z)
    row["smoother_update_ms"], _ = _median_ms(lambda: sm.update(next(it)), repeats)
    task = ServoTask(build_law(spec, camera), lambda_=spec.lambda_, vmax=spec.vmax, joint_lower=g.joint_lower,
                     joint_upper=g.joint_upper, dt=HandEyeSim.FRAME_DT)
    truth = frames[-1][2]
    m = Measurement(truth[0], truth[1], frames[-1][3][0], sc.start_joints)
    task.reset()
    row["law_ms"], _ = _median_ms(lambda: task.compute_control_law(m), repeats)
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}


def bench_fit(sizes: Sequence[int] = (10**3, 10**4, 10**5, 10**6), seed: int = 0) -> dict[str, float]:
    """Milliseconds of :func:`lvs.calibration.fit.fit_R` per sample count (best of 3; 1 at 10^6)."""
    g = Geometry()
    rng = np.random.default_rng(seed)
    out = {}
    for n in sizes:
        j = rng.uniform(PAPER_REGION[:, 0], PAPER_REGION[:, 1], (n, 3))
        V = binocular_from_point(forward(j, g.Lu, g.Lf), g.head, g.E)[:, :2]
        V = V + rng.normal(0, 0.1 / g.px, V.shape)
        best = np.inf
        for _ in range(3 if n < 10**6 else 1):
            t0 = time.perf_counter()
            fit_R(V, j[:, 1:])
            best = min(best, time.perf_counter() - t0)
        out[str(n)] = round(1e3 * best, 3)
    return out


_FIRST_RUN = """
import time
from lvs.model.geometry import Geometry
from lvs.plant.sim import HandEyeSim
from lvs.servo.episode import EpisodeSpec, run_episode
from lvs.servo.loop import LoopConfig
from lvs.servo.scenarios import SCENARIOS
t = [time.perf_counter()]
for renderer in ("compiled", "tiny"):  # the compiled renderer loads (or compiles) its kernel at once
    HandEyeSim(renderer=renderer).close()
    t.append(time.perf_counter())
g = Geometry()
spec = EpisodeSpec(geometry=g, scenario=SCENARIOS["paper-1"](g), loop=LoopConfig(max_time_s=3.0))
for _ in range(2):  # the transit: every kernel of the tracker runs in it
    run_episode(spec)
    t.append(time.perf_counter())
print((t[1] - t[0]) - (t[2] - t[1]), (t[3] - t[2]) - (t[4] - t[3]))
"""


def bench_raster() -> dict[str, float]:
    """The compiled renderer's one-off costs (the ``raster`` entry of the module docstring)."""
    import importlib.util

    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for run in ("compile_s", "cached_load_s"):  # the first run fills the empty cache
            env = dict(os.environ, NUMBA_CACHE_DIR=cache,
                       PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                                   os.environ.get("PYTHONPATH", "")]))
            r = subprocess.run([sys.executable, "-c", _FIRST_RUN], env=env, capture_output=True,
                               text=True, check=True)
            raster_s, tracker_s = (float(x) for x in r.stdout.split()[-2:])
            out[run] = round(raster_s, 3)
            out["tracker_" + run] = round(tracker_s, 3)
    size = 0
    for name in ("numba", "llvmlite"):
        root = Path(importlib.util.find_spec(name).origin).parent
        size += sum(f.stat().st_size for f in root.rglob("*") if f.is_file())
    out["numba_installed_mb"] = round(size / 2**20, 1)
    return out


def bench(resolutions: Sequence[tuple[int, int]] = RESOLUTIONS, episode_time_s: float = 3.0,
          repeats: int = 20, fit_sizes: Sequence[int] = (10**3, 10**4, 10**5, 10**6)) -> dict:
    """Everything: ``{"WxH": bench_resolution(...), ..., "fit_ms": bench_fit(...)}``."""
    out: dict = {f"{w}x{h}": bench_resolution((w, h), episode_time_s, repeats) for w, h in resolutions}
    out["raster"] = bench_raster()
    out["fit_ms"] = bench_fit(fit_sizes)
    return out
