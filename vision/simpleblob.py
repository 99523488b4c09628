"""cv2.SimpleBlobDetector as a baseline for the colour blob tracker (benchmarks only).

``SimpleBlobCentres(color)(image)`` returns the centres (N, 2) [px] of the blobs that
OpenCV's SimpleBlobDetector finds in the marker's colour-difference image: for the red
hand ``R - B``, for the green ring ``G - B`` (the plant's :func:`lvs.plant.scene.coverage`
numerators): the marker is bright on a dark background, thresholded from 60 to 200 in
steps of 20. A blob's centre is the mean of its contour centres over the thresholds
(OpenCV's rule); no shape model is applied. For the ring the colour filter is off (it tests
the pixel at the centre, which is the ring's hole), so its outer and inner contours count.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from lvs.vision.blob import parse_color

__all__ = ["SimpleBlobCentres"]


class SimpleBlobCentres:
    """Blob centres of one marker colour by cv2.SimpleBlobDetector.

    Parameters
    ----------
    color : "hand", "target" or RGB; its strongest channel minus blue is the score.
    min_area, max_area : blob area limits [px^2].
    """

    def __init__(self, color: str | Sequence[float], min_area: float = 4.0, max_area: float = 20000.0):
        rgb = parse_color(color)
        self.channel = int(np.argmax(rgb[:2]))
        p = cv2.SimpleBlobDetector_Params()
        p.filterByColor, p.blobColor = self.channel == 0, 255  # the ring's centre is its hole
        p.filterByArea, p.minArea, p.maxArea = True, min_area, max_area
        p.filterByCircularity = p.filterByConvexity = p.filterByInertia = False
        p.minThreshold, p.maxThreshold, p.thresholdStep = 60, 200, 20
        p.minDistBetweenBlobs = 2.0
        self.detector = cv2.SimpleBlobDetector_create(p)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Centres (N, 2) [px] (u, v) of the blobs in an RGB image (h, w, 3)."""
        img = np.asarray(image)
        score = cv2.subtract(img[..., self.channel], img[..., 2]) if img.dtype == np.uint8 else \
            np.clip(img[..., self.channel] - img[..., 2], 0, 255).astype(np.uint8)
        kp = self.detector.detect(score)
        return np.array([k.pt for k in kp], dtype=float).reshape(-1, 2)
