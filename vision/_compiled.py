"""The tracker's per-blob pass compiled with numba: the same arithmetic as the numpy/OpenCV
path of :mod:`vision.blob` (its reference in tests), in one call each instead of ~20.

- :func:`score_mask`: coverage ``s = (p - b) . w``, squared colour residual
  ``r2 = |p - b|^2 / |d|^2 - s^2`` and the mask ``s > s_min and r2 < r2_max``, one pass.
- :func:`blob_weights`: for one candidate (the labels of its pieces): the support (the
  component dilated 5 x 5, kept off other components), the median coverage of its interior
  (the component eroded 3 x 3, outside the array counting as inside, as ``cv2.erode`` does),
  the weights ``clip(s / level, 0, 1)`` on the support, the foreign pixels, the weights'
  moments (``cv2.moments``' definitions) and the bounding box of the weights above 0.02.

Compiled on first use and cached in ``vision/__pycache__`` (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["score_mask", "blob_weights"]


@njit(cache=True, nogil=True)
def score_mask(p, b, w, inv_dd, s_min, r2_max):  # pragma: no cover (compiled)
    """p (h, wd, 3) float32, b (3,) float32, w (3,) float32 -> s, r2 float32 (h, wd), mask uint8."""
    h, wd = p.shape[0], p.shape[1]
    s = np.empty((h, wd), np.float32)
    r2 = np.empty((h, wd), np.float32)
    mask = np.zeros((h, wd), np.uint8)
    b0, b1, b2 = b[0], b[1], b[2]
    w0, w1, w2 = w[0], w[1], w[2]
    k = np.float32(inv_dd)
    for i in range(h):
        for j in range(wd):
            q0 = p[i, j, 0] - b0
            q1 = p[i, j, 1] - b1
            q2 = p[i, j, 2] - b2
            sv = q0 * w0 + q1 * w1 + q2 * w2
            rv = (q0 * q0 + q1 * q1 + q2 * q2) * k - sv * sv
            s[i, j] = sv
            r2[i, j] = rv
            if sv > s_min and rv < r2_max:
                mask[i, j] = 1
    return s, r2, mask


@njit(cache=True, nogil=True)
def blob_weights(s, r2, lab, group, others, level, foreign_r2):  # pragma: no cover (compiled)
    """One candidate's weights and moments (see the module docstring).

    s, r2 (h, wd) float32 and lab (h, wd) int32: the crop around the candidate; group (n,)
    int64: its labels; others: other components exist (the support stays off them); level:
    the last interior level; foreign_r2: the residual above which a support pixel off the
    component is foreign.

    Returns comp (bool), wts (float32), foreign (bool), n_foreign, level, (m00, m10, m01, mu20,
    mu11, mu02) moments of wts in its own pixel coordinates, and the bounding box
    (u, v, width, height) of wts > 0.02 (all zero when empty).
    """
    h, wd = s.shape
    comp = np.zeros((h, wd), np.bool_)
    for i in range(h):
        for j in range(wd):
            v = lab[i, j]
            for g in group:
                if v == g:
                    comp[i, j] = True
                    break
    # interior (3 x 3 erosion, outside counting as inside) and its median coverage
    vals = np.empty(h * wd, np.float32)
    n = 0
    for i in range(h):
        for j in range(wd):
            if not comp[i, j]:
                continue
            inside = True
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    a, c = i + di, j + dj
                    if 0 <= a < h and 0 <= c < wd and not comp[a, c]:
                        inside = False
            if inside:
                vals[n] = s[i, j]
                n += 1
    if n >= 5:
        med = np.float64(np.sort(vals[:n])[n // 2])
        if med > 0.2:
            level = med
    scale = np.float32(1.0 / level)
    wts = np.zeros((h, wd), np.float32)
    foreign = np.zeros((h, wd), np.bool_)
    n_foreign = 0
    m00 = m10 = m01 = m20 = m11 = m02 = 0.0
    u_lo, v_lo, u_hi, v_hi = wd, h, -1, -1
    for i in range(h):
        for j in range(wd):
            sup = False  # 5 x 5 dilation of the component
            for a in range(max(i - 2, 0), min(i + 3, h)):
                for c in range(max(j - 2, 0), min(j + 3, wd)):
                    if comp[a, c]:
                        sup = True
            if not sup:
                continue
            if others and lab[i, j] != 0 and not comp[i, j]:
                continue
            x = s[i, j] * scale
            x = min(max(x, np.float32(0.0)), np.float32(1.0))
            wts[i, j] = x
            if not comp[i, j] and r2[i, j] > foreign_r2:
                foreign[i, j] = True
                n_foreign += 1
            xd = np.float64(x)
            m00 += xd
            m10 += xd * j
            m01 += xd * i
            m20 += xd * j * j
            m11 += xd * j * i
            m02 += xd * i * i
            if x > 0.02:
                u_lo, u_hi = min(u_lo, j), max(u_hi, j)
                v_lo, v_hi = min(v_lo, i), max(v_hi, i)
    mom = np.zeros(6)
    mom[0], mom[1], mom[2] = m00, m10, m01
    if m00 > 0:
        cx, cy = m10 / m00, m01 / m00
        mom[3] = m20 - m10 * cx
        mom[4] = m11 - m10 * cy
        mom[5] = m02 - m01 * cy
    bbox = np.zeros(4, np.int64)
    if u_hi >= 0:
        bbox[0], bbox[1], bbox[2], bbox[3] = u_lo, v_lo, u_hi - u_lo + 1, v_hi - v_lo + 1
    return comp, wts, foreign, n_foreign, level, mom, bbox
