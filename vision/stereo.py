"""Stereo tracker: hand and target in both eyes -> image features ``I = (X^L, X^R, Y^L, Y^R)`` (eq 8).

Four :class:`lvs.vision.blob.BlobTracker` s, one per (marker, eye). One call per control period:

* full frames: ``features = tracker.update(left=img_l, right=img_r)``;
* windows: ``rects = tracker.windows()`` gives, per (marker, eye), the rectangle
  ``(u0, v0, width, height)`` [px] to render next (around the predicted position, larger after a
  loss, the full image while there is no track); the plant renders them and the loop passes
  ``tracker.update(windows={("hand", "left"): (win, (u0, v0)), ...})``.

The target ring's centre is the pole of its plane's vanishing line (:func:`lvs.vision.centres.ring_center`);
its normal in each camera frame comes from ``head_state = (alpha, head, E)`` (measured camera angles,
baseline centre and half baseline): the ring's position is triangulated from the centroids by
eq (4) and eq (3), and the ring faces the head centre (:func:`lvs.vision.centres.ring_normal_in_camera`).
Without ``head_state`` the ring is assumed to face each camera along its line of sight (an
approximation whose error the tests measure).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from lvs.model.binocular import binocular_from_image, point_from_binocular
from lvs.model.camera import CameraParameters, normalise_features, stereo_poses
from lvs.vision.blob import Blob, BlobTracker, FeatureLostError
from lvs.vision.centres import ring_normal_in_camera

__all__ = ["StereoTracker", "StereoFeatures", "MARKERS", "EYES"]

MARKERS = ("hand", "target")
EYES = ("left", "right")

Key = tuple[str, str]  # (marker, eye)


@dataclass(frozen=True)
class StereoFeatures:
    """One period's measurements.

    Attributes
    ----------
    I_px : ndarray, shape (2, 4)
        Rows hand, target; columns (X^L, X^R, Y^L, Y^R) = (u_L, u_R, v_L, v_R) [px]; NaN where lost.
    I : ndarray, shape (2, 4)
        The same in normalised coordinates ``(u - u0)/px, (v - v0)/py`` (eq 8 with f = 1).
    valid : ndarray, shape (2, 4), bool
        False where the blob was lost (both u and v of that eye).
    partial : ndarray, shape (2, 2), bool
        [marker, eye]: occluded, cut or on the border.
    reliable : ndarray, shape (2, 2), bool
        [marker, eye]: found, and either whole or measured from its visible arcs (Blob.reliable).
    blobs : dict (marker, eye) -> Blob or None
    errors : dict (marker, eye) -> message of the FeatureLostError
    """

    I_px: np.ndarray
    I: np.ndarray
    valid: np.ndarray
    partial: np.ndarray
    reliable: np.ndarray
    blobs: dict = field(repr=False)
    errors: dict = field(default_factory=dict)

    @property
    def I_hand(self) -> np.ndarray:
        """Normalised hand features (x^L, x^R, y^L, y^R), shape (4,)."""
        return self.I[0]

    @property
    def I_target(self) -> np.ndarray:
        """Normalised target features (x^L, x^R, y^L, y^R), shape (4,)."""
        return self.I[1]

    @property
    def all_valid(self) -> bool:
        """Every feature measured."""
        return bool(self.valid.all())


class StereoTracker:
    """Hand and target in both images (see module docstring for the per-period call).

    Parameters
    ----------
    camera : CameraParameters (both eyes alike).
    hand, target : colour specs (default the plant's red hand, green target).
    hand_shape, target_shape : centre models, "sphere"/"ring" (default) or "disc" (plain centroid).
    background : RGB of the background, optional (default: estimated locally).
    window_factor : side of the requested windows in units of the blob's size (doubled per loss).
    achromatic : each marker's coverage ignores greys and the other marker's colour
        (:class:`lvs.vision.blob.BlobTracker`'s ``unmix`` and ``achromatic``): exact for the
        plant's flat-coloured markers on a white background with a grey arm.
    unmix : each marker's coverage ignores the other marker's colour (default); False for
        markers whose colours lie on one line through the background (grey levels).
    """

    def __init__(self, camera: CameraParameters, *, hand: str | Sequence[float] = "hand",
                 target: str | Sequence[float] = "target", hand_shape: str = "sphere",
                 target_shape: str = "ring", background: Sequence[float] | None = None,
                 window_factor: float = 3.0, achromatic: bool = True, unmix: bool = True) -> None:
        self.camera = camera
        size = (camera.width, camera.height)
        self.trackers: dict[Key, BlobTracker] = {}
        pairs = (("hand", hand, hand_shape, target), ("target", target, target_shape, hand))
        for marker, color, shape, other in pairs:
            for eye in EYES:
                self.trackers[(marker, eye)] = BlobTracker(
                    color, image_size=size, background=background, shape=shape, camera=camera,
                    window_factor=window_factor, unmix=(other,) if unmix else (), achromatic=achromatic)

    def reset(self) -> None:
        """Forget all four tracks."""
        for t in self.trackers.values():
            t.reset()

    def windows(self, predicted_I_px: Mapping[str, Sequence[float]] | None = None
                ) -> dict[Key, tuple[int, int, int, int]]:
        """Rectangles ``(u0, v0, width, height)`` [px] to render next, per (marker, eye).

        ``predicted_I_px``: {"hand": (X^L, X^R, Y^L, Y^R) [px], "target": ...}, e.g. from
        :meth:`lvs.vision.smoother.FeatureSmoother.predict_next`, overrides the trackers' own
        constant-velocity prediction. Where there is no track yet the whole image is asked for.
        """
        predicted_I_px = predicted_I_px or {}
        out = {}
        for (marker, eye), t in self.trackers.items():
            I4 = predicted_I_px.get(marker)
            e = EYES.index(eye)
            out[(marker, eye)] = t.window(None if I4 is None or np.isnan(I4).any() else (I4[e], I4[2 + e]))
        return out

    def update(self, left: np.ndarray | None = None, right: np.ndarray | None = None, *,
               windows: Mapping[Key, tuple[np.ndarray, Sequence[int]]] | None = None,
               head_state: tuple[Sequence[float], Sequence[float], float] | None = None) -> StereoFeatures:
        """Track all four blobs in this period's images.

        Parameters
        ----------
        left, right : ndarray (h, w, 3), optional
            Full frames (uint8 or float 0..255).
        windows : dict (marker, eye) -> (window (h, w, 3), (u0, v0)), optional
            Rendered windows; a key present here overrides the full frame for that blob.
        head_state : (alpha (3,) [rad], head (3,) [m], E [m]), optional
            Camera angles, baseline centre and half baseline, for the ring's normal.

        Returns
        -------
        StereoFeatures
        """
        windows = windows or {}
        frames = {"left": left, "right": right}
        blobs: dict[Key, Blob | None] = {}
        errors: dict[Key, str] = {}
        for (marker, eye), tr in self.trackers.items():
            if (marker, eye) in windows:
                img, origin = windows[(marker, eye)]
            elif frames[eye] is not None:
                img, origin = frames[eye], (0, 0)
            else:
                blobs[(marker, eye)] = None
                errors[(marker, eye)] = f"no image of the {eye} eye for the {marker}"
                continue
            try:
                blobs[(marker, eye)] = tr.track(img, origin)
            except FeatureLostError as exc:
                blobs[(marker, eye)] = None
                errors[(marker, eye)] = str(exc)
        self._ring_centres(blobs, errors, head_state)
        rows, partial, reliable = [], [], []  # as lists, then one array each
        for marker in MARKERS:
            bl, br = blobs[(marker, "left")], blobs[(marker, "right")]
            u_l, v_l = (math.nan, math.nan) if bl is None else (bl.u, bl.v)
            u_r, v_r = (math.nan, math.nan) if br is None else (br.u, br.v)
            rows.append((u_l, u_r, v_l, v_r))
            partial.append((bl is not None and bl.partial, br is not None and br.partial))
            reliable.append((bl is not None and bl.reliable, br is not None and br.reliable))
        I_px = np.array(rows)
        partial, reliable = np.array(partial, bool), np.array(reliable, bool)
        valid = ~np.isnan(I_px)
        I = normalise_features(I_px, self.camera)
        return StereoFeatures(I_px, I, valid, partial, reliable, blobs, errors)

    def _ring_centres(self, blobs: dict, errors: dict, head_state) -> None:
        trs = [self.trackers[("target", eye)] for eye in EYES]
        if trs[0].shape != "ring":
            return
        bl = [blobs[("target", eye)] for eye in EYES]
        normals: list[np.ndarray | None] = [None, None]
        if head_state is not None and all(b is not None for b in bl):
            alpha, head, E = head_state
            (ul, vl), (ur, vr) = bl[0].centroid, bl[1].centroid
            I = normalise_features(np.array([ul, ur, vl, vr]), self.camera)
            V = binocular_from_image(I, alpha, form="atan")
            P = point_from_binocular(V, head, E)
            poses = stereo_poses(alpha, head, E)
            normals = [ring_normal_in_camera(P, head, M) for M in poses]
        for i, (tr, b) in enumerate(zip(trs, bl, strict=True)):
            if b is None or b.ambiguous:  # an ambiguous blob is no measurement anyway
                continue
            n = normals[i]
            if n is None:  # facing the camera along the line of sight
                n = np.append(self.camera.pixel_to_meter(b.centroid), 1.0)
            try:
                blobs[("target", EYES[i])] = tr.recenter_ring(n)
            except FeatureLostError as exc:  # too little ring visible: keep the centroid, flagged
                errors[("target", EYES[i])] = str(exc)
                blobs[("target", EYES[i])] = dataclasses.replace(b, partial=True)
