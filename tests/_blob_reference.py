"""The tracker's per-blob pass and its centre estimators in numpy and OpenCV: the test oracle.

:class:`ReferenceBlobTracker` is :class:`lvs.vision.blob.BlobTracker` with each blob's pass
(background, score, mask, components, candidates, choice, weights, moments, edge tests) and
the sphere's and ring's estimators written with numpy and OpenCV calls instead of the compiled
kernels of :mod:`lvs.vision._compiled`; the rest of the tracker (search windows, flags, the
reference size) is the package's. tests/test_tracker_compiled.py holds the compiled tracker to it.
Where the package itself keeps a numpy or OpenCV function (the score vectors, the weights'
moments, the conic algebra, OpenCV's ellipse fit), this oracle calls it.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from unittest import mock

import cv2
import numpy as np

from lvs.model.camera import CameraParameters
from lvs.vision import blob
from lvs.vision.blob import BlobTracker, FeatureLostError
from lvs.vision.centres import (
    _RAY_STEP,
    _median,
    _ray_table,
    _robust_conic_cv,
    conic_from_moments,
    pole_center,
    sphere_center_from_conic,
)
from lvs.vision.segment import _rgb32, _score, _score_vector, moments_of

_K3, _K5 = np.ones((3, 3), np.uint8), np.ones((5, 5), np.uint8)


def reference(tracker):
    """A copy of a :class:`BlobTracker`, or of a :class:`lvs.vision.stereo.StereoTracker` (its
    four trackers), in the same state, that tracks with :class:`ReferenceBlobTracker`."""
    ref = copy.deepcopy(tracker)
    for tr in getattr(ref, "trackers", {None: ref}).values():
        tr.__class__ = ReferenceBlobTracker
    return ref


def edge_median(p: np.ndarray) -> np.ndarray:
    """Per-channel median (the upper one) of every other pixel of the outermost rows and columns."""
    edge = np.concatenate([p[0, ::2], p[-1, ::2], p[::2, 0], p[::2, -1]])
    k = len(edge) // 2
    return np.partition(edge, k, axis=0)[k]


def reject_achromatic(p, b, s, color, unmix=()) -> None:
    """Zero the score ``s`` (in place) where ``s_a < 0.4 s`` (grey rejection, lvs.vision.segment)."""
    _, wa = _score_vector(tuple(color), tuple(np.asarray(b, dtype=np.float32).tolist()),
                          tuple(tuple(c) for c in unmix), True)
    sa = cv2.transform(p - b, wa[None, :])
    s[sa < 0.4 * s] = 0.0


def ray_integrals(w: np.ndarray, origin: Sequence[float], c0: Sequence[float],
                  foreign: np.ndarray | None, n_rays: int, return_profiles: bool = False):
    """:func:`lvs.vision.centres._ray_integrals` by ``cv2.remap``."""
    c = np.array([float(c0[0]) - float(origin[0]), float(c0[1]) - float(origin[1])])
    rho, dirs, ray_u, ray_v = _ray_table(w.shape, c0, origin, n_rays)
    map_u, map_v = ray_u + np.float32(c[0]), ray_v + np.float32(c[1])
    ws = cv2.remap(w.astype(np.float32), map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    A0 = ws.sum(axis=1) * _RAY_STEP
    A1 = (ws @ rho) * _RAY_STEP
    ok = A0 > 0.4 * _median(A0[A0 > 0]) if np.any(A0 > 0) else np.zeros(n_rays, bool)
    if foreign is not None and foreign.any():
        # only an occluder sharing pixels with the marker's own band spoils a ray; foreign
        # pixels elsewhere on it (the hand inside the ring's hole) do not
        fs = cv2.remap(foreign.astype(np.float32), map_u, map_v, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT)
        ok &= (fs * (ws > 0.01)).max(axis=1) <= 0.0
    if return_profiles:
        drop = np.maximum.accumulate(ws[:, ::-1], axis=1)[:, ::-1]  # max of w from rho on
        once = (ws[:, 0] > 0.95) & np.all(drop - ws <= 0.05, axis=1)
        return ok, A0, A1, dirs, c, ws, once
    return ok, A0, A1, dirs, c


def ring_center(w, origin, c0, camera: CameraParameters, normal, foreign=None, n_rays: int = 72):
    """:func:`lvs.vision.centres.ring_center`: edge points along the rays, OpenCV's robust conics."""
    ok, A0, A1, dirs, c = ray_integrals(w, origin, c0, foreign, n_rays)
    if ok.sum() < 12:
        raise FeatureLostError(f"ring: only {int(ok.sum())} of {n_rays} rays see an unoccluded ring")
    o = np.asarray(origin, dtype=float)
    mid, half = A1[ok] / A0[ok], 0.5 * A0[ok]
    centres = [pole_center(_robust_conic_cv(o + c + r_edge[:, None] * dirs[ok]), normal, camera)
               for r_edge in (mid - half, mid + half)]
    return np.mean(centres, axis=0), int(ok.sum())


def ring_conics(w: np.ndarray, ring: np.ndarray, origin=(0.0, 0.0)):
    """:func:`lvs.vision.centres.ring_conics` by ``cv2.floodFill`` and ``cv2.moments``."""
    if ring[0, 0]:
        return None
    region = (~ring).view(np.uint8) * np.uint8(2)  # 2: not ring
    cv2.floodFill(region, None, (0, 0), 1, flags=4)  # 1: outside, reached from the corner
    hole = (region == 2).view(np.uint8)
    if not hole.any():
        return None  # the ring is open: no hole
    hole = cv2.dilate(hole, _K3)
    if np.any(hole & (region == 1).view(np.uint8)):
        return None  # a band a pixel wide: the grown hole reaches the outside
    h = (1.0 - w) * hole
    conics = []
    for m in (w + h, h):
        _, c, mu = moments_of(m, origin)
        conics.append(conic_from_moments(c, mu))
    return conics[0], conics[1]


def sphere_center_arcs(w, origin, pieces, camera: CameraParameters, foreign=None, n_rays: int = 90):
    """:func:`lvs.vision.centres.sphere_center_arcs`: the cone fit by numpy's ``eigh``."""
    o = np.asarray(origin, dtype=float)
    pts = []
    for piece in pieces:
        framed = np.zeros((piece.shape[0] + 2, piece.shape[1] + 2), np.uint8)  # a zero border
        framed[1:-1, 1:-1] = piece
        dist = cv2.distanceTransform(framed, cv2.DIST_L2, 5)[1:-1, 1:-1]
        vi, ui = divmod(int(np.argmax(dist)), dist.shape[1])  # its row and column
        ok, A0, _, dirs, c, _, once = ray_integrals(w, o, o + (ui, vi), foreign, n_rays, return_profiles=True)
        ok &= once  # starts inside, leaves once
        pts.append(o + c + A0[ok, None] * dirs[ok])
    P = np.concatenate(pts) if pts else np.zeros((0, 2))
    if len(P) < 8:
        raise FeatureLostError(f"sphere: only {len(P)} outline points visible, need 8")
    X = np.column_stack([P, np.ones(len(P))]) @ np.linalg.inv(camera.K).T
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    keep = np.ones(len(X), bool)
    for _ in range(3):
        m = X[keep].mean(axis=0)
        a = np.linalg.eigh(np.cov((X[keep] - m).T))[1][:, 0]
        r = np.abs((X - m) @ a)
        tol = max(3 * 1.4826 * _median(r[keep]), 1e-5)
        new = r < tol
        if new.sum() < 8 or np.array_equal(new, keep):
            break
        keep = new
    p = camera.K @ (a if a[2] > 0 else -a)
    return p[:2] / p[2], int(keep.sum())


class ReferenceBlobTracker(BlobTracker):
    """:class:`BlobTracker` with each blob's pass and its estimators in numpy and OpenCV."""

    def _search(self, region, origin, pred, validate, window_edge, normal):
        p = _rgb32(region)
        b = edge_median(p) if self.background is None else np.asarray(self.background, dtype=np.float32)
        dd, w = _score_vector(self.color, tuple(b.tolist()), self.unmix, self.achromatic)
        s, r2 = _score(p, b, w, dd)
        mask = ((s > 0.5 * self.level) & (r2 < 0.36)).view(np.uint8)  # residual r < 0.6
        if not self.achromatic:  # a mostly grey pixel is never the marker
            reject_achromatic(p, b, s, self.color, self.unmix)
            mask &= (s > 0.5 * self.level).view(np.uint8)
        n, lab, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        stats, cents = stats.tolist(), cents.tolist()
        cand = [i for i in range(1, n) if stats[i][cv2.CC_STAT_AREA] >= self.min_pixels]
        if validate and self._ref is not None:
            a0, w0, h0 = self._ref
            ps = self.p_s
            ok = []
            for i in cand:  # vpDot2's size test against growth; shrinking is allowed
                a, bw, bh, _, _ = self._group_stats(self._group(i, stats, cand), stats)
                if a < a0 / (ps * ps) and bw + 1 <= (w0 + 1) / ps and bh + 1 <= (h0 + 1) / ps:
                    ok.append(i)
            cand = ok
        if not cand:
            what = "matching the previous blob" if validate else "of colour"
            raise FeatureLostError(f"no blob {what} {tuple(int(c) for c in self.color)} in the "
                                   f"{region.shape[1]}x{region.shape[0]} region at {origin}")
        ambiguous = False
        if pred is not None:
            pu, pv = float(pred[0]) - origin[0], float(pred[1]) - origin[1]
            dist = {i: math.hypot(cents[i][0] - pu, cents[i][1] - pv) for i in cand}
            best = min(cand, key=dist.__getitem__)
        else:
            best = max(cand, key=lambda i: stats[i][cv2.CC_STAT_AREA])
        group = self._group(best, stats, cand)
        if validate and pred is not None and self._ref is not None:
            reach = 2.0 * max(self._ref[1], self._ref[2])
            ambiguous = any(dist[i] < reach for i in cand if i not in group)
        found = self._measure(r2, origin, s, lab, stats, group, window_edge, normal)
        return dataclasses.replace(found, ambiguous=True) if ambiguous else found

    def _group(self, i, stats, cand):
        """A ring hidden across a sector, or a sphere behind it, falls apart: gather the pieces."""
        if self.shape == "disc":
            return [i]
        if self._ref is not None and self.last is not None:
            side = max(self._ref[1], self._ref[2])
        else:
            side = max(stats[i][2], stats[i][3])
        x, y, bw, bh = stats[i][:4]
        cx, cy = x + bw / 2, y + bh / 2
        return [j for j in cand if abs(stats[j][0] + stats[j][2] / 2 - cx) <= side * 0.6 + stats[j][2] / 2
                and abs(stats[j][1] + stats[j][3] / 2 - cy) <= side * 0.6 + stats[j][3] / 2]

    @staticmethod
    def _group_stats(group, stats):
        """Mask pixels, bbox width and height, and bbox left and top of a group of components."""
        if len(group) == 1:
            x0, y0, bw, bh, area = stats[group[0]][:5]
            return area, bw, bh, x0, y0
        x0 = min(stats[j][0] for j in group)
        y0 = min(stats[j][1] for j in group)
        x1 = max(stats[j][0] + stats[j][2] for j in group)
        y1 = max(stats[j][1] + stats[j][3] for j in group)
        return int(sum(stats[j][4] for j in group)), int(x1 - x0), int(y1 - y0), x0, y0

    def _measure(self, r2, origin, s, lab, stats, group, window_edge, normal):
        """The group's weights, moments and edge tests, then the package's ``_conclude``."""
        h, w = s.shape
        area_px, bw, bh, x0, y0 = self._group_stats(group, stats)
        xa, ya = max(x0 - 2, 0), max(y0 - 2, 0)
        xb, yb = min(x0 + bw + 2, w), min(y0 + bh + 2, h)
        lab_s = lab[ya:yb, xa:xb]
        o = (origin[0] + xa, origin[1] + ya)
        comp = np.isin(lab_s, group) if len(group) > 1 else lab_s == group[0]
        comp8 = comp.view(np.uint8)
        support = cv2.dilate(comp8, _K5).view(bool)
        if len(stats) > 2:  # other components nearby: the weights stay off them
            support &= (lab_s == 0) | comp
        s_s = s[ya:yb, xa:xb]
        si = s_s[cv2.erode(comp8, _K3).view(bool)]
        if len(si) >= 5:
            level = float(np.partition(si, len(si) // 2)[len(si) // 2])  # median of the interior
            if level > 0.2:
                self.level = level
        wts = s_s * np.float32(1.0 / self.level)
        np.clip(wts, 0.0, 1.0, out=wts)
        wts *= support
        foreign = support & ~comp & (r2[ya:yb, xa:xb] > self.foreign_tol ** 2)
        n_foreign = int(np.count_nonzero(foreign))
        m00, c, mu = moments_of(wts, o)
        bu, bv, bw_t, bh_t = cv2.boundingRect((wts > 0.02).view(np.uint8))  # the weights' extent
        if bw_t == 0:
            bu, bv, bw_t, bh_t = 0, 0, xb - xa, yb - ya
        W, H = self.image_size
        tu0, tv0 = o[0] + bu, o[1] + bv
        tu1, tv1 = tu0 + bw_t - 1, tv0 + bh_t - 1
        border = tu0 <= 0 or tv0 <= 0 or tu1 >= W - 1 or tv1 >= H - 1
        cut = window_edge and (tu0 <= origin[0] or tv0 <= origin[1] or tu1 >= origin[0] + w - 1
                               or tv1 >= origin[1] + h - 1) and not border
        sphere_uv = (math.nan, math.nan)
        if self.shape == "sphere" and not border and not cut and n_foreign < 2:
            sphere_uv = sphere_center_from_conic(conic_from_moments(c, mu), self.camera)
        return self._conclude(origin, o, lab_s, group, (area_px, bw, bh, x0, y0), comp, wts, foreign,
                              n_foreign, m00, c, mu, border, cut, normal, sphere_uv)

    def _conclude(self, *args):
        with mock.patch.object(blob, "sphere_center_arcs", sphere_center_arcs):
            return super()._conclude(*args)

    def _ring_pole(self, normal):
        wts, o, foreign, c, _, comp = self._last_weights
        conics = ring_conics(wts, comp, o)
        if conics is not None:
            p_out, p_in = (pole_center(C, normal, self.camera) for C in conics)
            coverage = np.count_nonzero((wts > 0.02) & (wts < 0.98)) > 0
            tol = self.pole_tol_px if coverage else self.pole_tol_binary_px
            if np.hypot(*(p_out - p_in)) < tol:
                return 0.5 * (p_out + p_in)
        return ring_center(wts, o, c, self.camera, normal, foreign)[0]
