"""ROS 2 bags: R from a recorded bag and from a third-party bag against the run log's R.

Records the default exploration (``lvs record --bag``), rewrites it as another robot's bag
(tests/test_bag.py's ``_third_party``: bgr8 and JPEG-90 images, 100 Hz jittered joint states
with shuffled names, 3 ms between the eyes) and prints the largest entry difference of R,
relative to its row's largest, for: the recorded bag (absolute and differential), the
third-party bag, and the third-party bag with the JPEG rule of ``lvs.calibration.bag`` off
(a blob flagged partial dropped). Run from the repository root::

    python benchmarks/bags.py OUT_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]


def main(out: str) -> None:
    from test_bag import _third_party

    import lvs.calibration.bag as cb
    from lvs.calibration.fit import calibrate
    from lvs.calibration.maps import row_relative
    from lvs.cli import main as lvs
    from lvs.runtime.log import load_log

    d = Path(out)
    d.mkdir(parents=True, exist_ok=False)
    assert lvs(["record", "--out", str(d / "rec.npz"), "--bag", str(d / "rec.mcap"), "--quiet"]) == 0
    log = load_log(str(d / "rec.npz"))
    _third_party(d, d / "rec.npz", d / "rec.mcap", d / "other")
    ours = ("/lvs/left/image/compressed", "/lvs/right/image/compressed", "/lvs/joint_states")
    theirs = ("/stereo/left/image_raw", "/stereo/right/image_raw/compressed", "/robot/joint_states")
    named = dict(arm_joints=["shoulder_yaw", "shoulder_pitch", "elbow"],
                 camera_joints=["pan_left", "pan_right", "tilt"])

    def err(R, ref):
        return float(np.max(row_relative(R[1:, :2], ref[1:, :2])))

    for mode in ("absolute", "differential"):
        ref = calibrate(log, mode).R
        cams = ["alpha_L", "alpha_R", "alpha_D"] if mode == "absolute" else None
        bag_log, stats = cb.log_from_bag(str(d / "rec.mcap"), *ours, camera_joints=cams)
        R = calibrate(bag_log, mode).R
        print(f"recorded bag, {mode}: {stats.used} pairs, R {100 * err(R, ref):.4f} %")
    ref = calibrate(log).R
    bag_log, stats = cb.log_from_bag(str(d / "other"), *theirs, **named)
    print(f"third-party bag: {stats.used} pairs, {stats.dropped_marker} dropped for a missing marker, "
          f"R {100 * err(calibrate(bag_log).R, ref):.3f} %")
    cb._lossy = lambda msg: False  # the JPEG rule off
    bag_log, stats = cb.log_from_bag(str(d / "other"), *theirs, **named)
    print(f"third-party bag, JPEG rule off: {stats.used} pairs, {stats.dropped_marker} dropped for a "
          f"missing marker, R {100 * err(calibrate(bag_log).R, ref):.3f} %")
    _, stats = cb.log_from_bag(str(d / "other"), *theirs, max_skew_s=0.001, **named)
    print(f"third-party bag, --max-skew-ms 1: {stats.used} pairs, {stats.dropped_skew} dropped for skew")


if __name__ == "__main__":
    main(sys.argv[1])
