"""The eyes: camera model, blob tracker, stereo features, binocular coordinates, smoother, test frames.

- :mod:`lvs.model.camera`     CameraParameters (px, py, u0, v0), stereo_poses, project
- :mod:`lvs.vision.blob`       BlobTracker (vpDot2-like, colour coverage), Blob, FeatureLostError,
                           sphere and ring centres under perspective, read_image
- :mod:`lvs.vision.stereo`     StereoTracker: hand and target in both eyes -> I = (X^L, X^R, Y^L, Y^R)
- :mod:`lvs.model.binocular`  eqs (2)-(4), T of eq (8)
- :mod:`lvs.vision.smoother`   FeatureSmoother (filterpy constant-velocity Kalman), rts_smooth
- :mod:`lvs.vision.synthetic`  anti-aliased test frames with exactly known centres
- :mod:`lvs.vision.dot`        vpDot2-style grey-level and colour dots for real frames, find_dots,
                           search_dots_in_area, DotTracker
- :mod:`lvs.vision.grid`       a dot grid's order and homography
- :mod:`lvs.vision.sequence`   sequences and videos, several dots, CSV and overlay (``lvs track``)
- :mod:`lvs.vision.intrinsics` camera intrinsics from dot-grid images (``lvs calibrate-camera``)
"""

import cv2 as _cv2

# OpenCV on one thread, for the whole process: the tracker's calls work on windows of ~10^3
# pixels, where OpenCV's thread pool costs more than it saves. Measured on the rendered
# 320x240 frames of ``lvs bench`` (2 cores): the stereo tracker ~10 % less wall time and half
# the CPU time, cv2.SimpleBlobDetector ~25 % less wall time; a sweep's second worker gets the
# second core instead. Switching it per call instead cost more than it saved (the pool is torn
# down and rebuilt). Call ``cv2.setNumThreads(n)`` after importing ``vision`` to undo it.
_cv2.setNumThreads(1)
