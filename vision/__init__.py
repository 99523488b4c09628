"""The eyes: colour-blob tracking, centre estimators, stereo features, smoother, dots, test frames.

- :mod:`lvs.vision.blob`       BlobTracker (vpDot2-like, colour coverage), Blob, FeatureLostError,
                           read_image, track_image
- :mod:`lvs.vision.segment`    a marker colour's coverage and colour residual per pixel, score vectors
- :mod:`lvs.vision.centres`    sphere and ring centres under perspective, from coverage weights
- :mod:`lvs.vision._compiled`  the per-blob pass and the estimators' inner loops, compiled (numba)
- :mod:`lvs.vision.stereo`     StereoTracker: hand and target in both eyes -> I = (X^L, X^R, Y^L, Y^R)
- :mod:`lvs.vision.smoother`   FeatureSmoother (filterpy constant-velocity Kalman), rts_smooth
- :mod:`lvs.vision.synthetic`  anti-aliased test frames with exactly known centres
- :mod:`lvs.vision.dotmeasure` one vpDot2-style grey-level or colour dot: bounds, tests, centre
- :mod:`lvs.vision.dot`        dots in real frames: find_dots, search_dots_in_area, DotTracker
- :mod:`lvs.vision.grid`       a dot grid's order and homography
- :mod:`lvs.vision.sequence`   sequences and videos, several dots, CSV and overlay (``lvs track``)
- :mod:`lvs.vision.intrinsics` camera intrinsics from dot-grid images (``lvs calibrate-camera``)
- :mod:`lvs.vision.overlay`    what the tracker saw, drawn, as MP4 or PNG frames
- :mod:`lvs.vision.simpleblob` cv2.SimpleBlobDetector, the tracker's baseline in benchmarks

The camera model (CameraParameters, eq (2)-(4)) is :mod:`lvs.model.camera` and
:mod:`lvs.model.binocular`.
"""

import cv2 as _cv2

# OpenCV on one thread, for the whole process: the trackers' OpenCV calls work on windows of
# about a thousand pixels, where OpenCV's thread pool costs more than it saves, and a sweep's
# second worker gets the second core instead; switching it per call costs more than it saves
# (the pool is torn down and rebuilt). docs/decisions.md, Vision, has the measurement. Call
# ``cv2.setNumThreads(n)`` after importing ``lvs.vision`` to undo it.
_cv2.setNumThreads(1)
