"""The tracker's per-blob pass and its centre estimators' inner loops, compiled with numba.

- :func:`edge_median`: the window's background (median of its outermost pixels).
- :func:`search`: coverage ``s = (p - b) . w``, squared colour residual
  ``r2 = |p - b|^2 / |d|^2 - s^2`` (:mod:`lvs.vision.segment`), the mask ``s > s_min and
  r2 < r2_max``, its components (:func:`components`, numbered as OpenCV numbers them), the
  candidates, vpDot2's size test, the one nearest the prediction and its pieces, then
  :func:`blob_weights`: the support (the component dilated 5 x 5, kept off other components),
  the median coverage of its interior (the component eroded 3 x 3, outside the array counting
  as inside, as ``cv2.erode`` does), the weights ``clip(s / level, 0, 1)`` on the support, the
  foreign pixels, the weights' moments (``cv2.moments``' definitions) and the bounding box of
  the weights above 0.02.
- :func:`track_blob`: one call a blob for :meth:`lvs.vision.blob.BlobTracker._search`: the
  background (:func:`edge_median`, or the given one), :func:`search`, then the weights'
  centroid and moments, the edge tests and the sphere's centre (:func:`sphere_center`).
- :func:`ring_pole`: one call a ring for :meth:`lvs.vision.blob.BlobTracker._ring_pole`
  (:func:`ring_conics`, the two poles and their agreement test, else :func:`ray_profiles` and
  :func:`ring_edges`).
- The centre estimators' inner loops (:mod:`lvs.vision.centres`): :func:`sphere_center` (the
  cone axis of the moments' conic), :func:`ring_conics` (hole, grown hole, both edges'
  moments), :func:`ray_profiles` (the rays of ``ring_center`` and ``sphere_center_arcs``,
  sampled as ``cv2.remap`` samples), :func:`fit_conic` / :func:`robust_conic` (the direct
  least-squares ellipse and its outlier rounds), :func:`ring_edges` (both edges' conics and
  poles) and :func:`cone_axis` (the sphere's outline cone).

Each returns the value its numpy and OpenCV reference (tests/_blob_reference.py) computes, or a
status where the reference would raise or where a fit is refused (the caller in
:mod:`lvs.vision.centres` then takes OpenCV's fit). Compiled once and cached in
the ``__pycache__`` beside this module (``cache=True``). :func:`warm_up` compiles (first run)
or loads from that cache every kernel for the argument types the tracker passes (:data:`SIGNATURES`), when a
:class:`lvs.vision.blob.BlobTracker` is built: so no kernel is first loaded inside a servo
loop, where a paced run would miss a deadline (the ring-edge fit is first called at the first
occlusion, seconds into a run). The rays' bilinear sampling is written out where it is used,
not called as a helper (docs/decisions.md, Vision).

A first run compiles them all; what numba would compile beyond the kernels' own loops is kept
out (docs/decisions.md, Issue 30, second engineer): medians by selection (:func:`_sorted_at`)
instead of ``np.sort``, the components ordered by an insertion sort instead of
``np.argsort``, loops instead of ``np.where`` and of array expressions whose shape checks
compile error messages, and :func:`_solve`, numba's own dgesv call without its messages; the
numbers stay the same. :func:`compile_ahead` (called before the simulator loads) compiles the
ring's kernels and the cone fit (:data:`AHEAD`) in a child process meanwhile.
"""
# lvs: long module -- numba kernels that call each other compiled, kept in one module: numba's
# cache (cache=True) is invalidated only by a change to the kernel's own file, so a kernel calling
# one of another module would go on running a stale compiled copy of it.

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
from numba import njit
from numba import types as nt
from numba.np.linalg import _LAPACK, F_INT_nptype

__all__ = ["SIGNATURES", "AHEAD", "warm_up", "compile_ahead", "edge_median", "search", "components",
           "blob_weights", "ray_profiles", "fit_conic", "robust_conic", "cone_axis", "sphere_center",
           "pole_center", "ring_edges", "ring_conics", "ring_pole", "track_blob"]


@njit(cache=True, nogil=True)
def _moments_add(m, x, j, i):  # pragma: no cover (compiled)
    """The raw moments ``m = (m00, m10, m01, m20, m11, m02)`` with weight ``x`` at column ``j``,
    row ``i`` added (a tuple of scalars: kept in registers)."""
    return (m[0] + x, m[1] + x * j, m[2] + x * i, m[3] + x * j * j, m[4] + x * j * i, m[5] + x * i * i)


@njit(cache=True, nogil=True)
def _within_2(src, dst):  # pragma: no cover (compiled)
    """``dst[k]``: some ``src`` is True within 2 places of k (a 1-D dilation by 5), from the last
    True seen on either side."""
    n = src.shape[0]
    last = -10
    for k in range(n):
        if src[k]:
            last = k
        dst[k] = k - last <= 2
    nxt = n + 10
    for k in range(n - 1, -1, -1):
        if src[k]:
            nxt = k
        if nxt - k <= 2:
            dst[k] = True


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
    if len(group) == 1:
        g0 = group[0]
        for i in range(h):
            for j in range(wd):
                comp[i, j] = lab[i, j] == g0
    else:
        for i in range(h):
            for j in range(wd):
                v = lab[i, j]
                if v != 0:
                    for g in group:
                        if v == g:
                            comp[i, j] = True
                            break
    # erosion 3 x 3 (outside counting as inside) and dilation 5 x 5, the dilation as a row then a
    # column pass of "a component pixel within 2" (_within_2)
    row_in = np.empty((h, wd), np.bool_)
    row_sup = np.empty((h, wd), np.bool_)
    for i in range(h):
        for j in range(wd):
            e = comp[i, j]
            if e and j > 0:
                e = comp[i, j - 1]
            if e and j + 1 < wd:
                e = comp[i, j + 1]
            row_in[i, j] = e
        _within_2(comp[i], row_sup[i])
    sup = np.empty((h, wd), np.bool_)
    for j in range(wd):
        _within_2(row_sup[:, j], sup[:, j])
    vals = np.empty(h * wd, np.float32)
    n = 0
    for i in range(h):
        for j in range(wd):
            if row_in[i, j] and (i == 0 or row_in[i - 1, j]) and (i + 1 == h or row_in[i + 1, j]):
                vals[n] = s[i, j]
                n += 1
    if n >= 5:
        med = np.float64(_sorted_at(vals[:n], n // 2))
        if med > 0.2:
            level = med
    scale = np.float32(1.0 / level)
    wts = np.zeros((h, wd), np.float32)
    foreign = np.zeros((h, wd), np.bool_)
    n_foreign = 0
    m = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    u_lo, v_lo, u_hi, v_hi = wd, h, -1, -1
    for i in range(h):
        for j in range(wd):
            if not sup[i, j]:
                continue
            c = comp[i, j]
            if others and lab[i, j] != 0 and not c:
                continue
            x = s[i, j] * scale
            x = min(max(x, np.float32(0.0)), np.float32(1.0))
            wts[i, j] = x
            if not c and r2[i, j] > foreign_r2:
                foreign[i, j] = True
                n_foreign += 1
            if x != 0:  # a zero weight adds nothing to the moments
                m = _moments_add(m, np.float64(x), j, i)
                if x > 0.02:
                    u_lo, u_hi = min(u_lo, j), max(u_hi, j)
                    v_lo, v_hi = min(v_lo, i), max(v_hi, i)
    m00, m10, m01, m20, m11, m02 = m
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


# ----- the ring and sphere estimators' inner loops -------------------------------------------

@njit(cache=True, nogil=True)
def ray_profiles(w, foreign, cu, cv, ray_u, ray_v, step, grid32):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres._ray_integrals` in one pass.

    w (h, wd) float32 weights, foreign (h, wd) float32 (0/1; shape (0, 0): none), (cu, cv)
    float32 ray origin in w's pixels, ray_u/ray_v (n_rays, n_s) float32 offsets, step [px].
    The samples are ``cv2.remap(w, ray_u + cu, ray_v + cv, INTER_LINEAR, BORDER_CONSTANT)``:
    bilinear in float32, pixels outside the image 0, at the exact position (OpenCV 5.1) or,
    with ``grid32``, at the position rounded to 1/32 px as OpenCV 4's fixed-point maps do
    (``INTER_TAB_SIZE``); taken only inside the box of w's nonzero pixels grown by one (the
    samples elsewhere are 0).
    Returns the samples ws (n_rays, n_s) float32, A0 = sum(ws) step, A1 = sum(ws rho) step,
    ok (A0 above 0.4 of the median positive A0, and no foreign pixel under a sample where
    ws > 0.01) and once (ws starts above 0.95 and never rises by more than 0.05 after
    falling: the rays of :func:`lvs.vision.centres.sphere_center_arcs`).
    """
    n_rays, n_s = ray_u.shape
    h, wd = w.shape
    ws = np.zeros((n_rays, n_s), np.float32)
    A0 = np.zeros(n_rays)
    A1 = np.zeros(n_rays)
    clear = np.ones(n_rays, np.bool_)
    once = np.zeros(n_rays, np.bool_)
    has_f = foreign.shape[0] > 0
    z = np.float32(0.0)
    # w padded by a pixel of zeros (no bounds tests per neighbour), and the box of its nonzero
    # pixels grown by one: samples outside it are 0 (a ray crosses the box once)
    wp = np.zeros((h + 2, wd + 2), np.float32)
    fp = np.zeros((h + 2, wd + 2), np.bool_)
    x_lo, y_lo, x_hi, y_hi = wd, h, -1, -1
    for i in range(h):
        for j in range(wd):
            v = w[i, j]
            wp[i + 1, j + 1] = v
            if v != 0:
                x_lo, x_hi = min(x_lo, j), max(x_hi, j)
                y_lo, y_hi = min(y_lo, i), max(y_hi, i)
            if has_f:
                fp[i + 1, j + 1] = foreign[i, j] > 0
    bx0, by0, bx1, by1 = x_lo - 1.0, y_lo - 1.0, x_hi + 1.0, y_hi + 1.0
    for r in range(n_rays):
        entered = False
        for k in range(n_s):
            x, y = ray_u[r, k] + cu, ray_v[r, k] + cv
            if grid32:  # round half to even, as cvRound
                x = np.float32(np.rint(x * np.float32(32.0)) * np.float32(1.0 / 32.0))
                y = np.float32(np.rint(y * np.float32(32.0)) * np.float32(1.0 / 32.0))
            if not (x > bx0 and y > by0 and x < bx1 and y < by1):
                if entered:
                    break  # left the box: zero from here on
                continue
            entered = True
            sx = int(x) + 1 if x >= 0 else 0  # floor + 1 (the padding) on (-1, wd)
            sy = int(y) + 1 if y >= 0 else 0
            ax, ay = x - np.float32(sx - 1), y - np.float32(sy - 1)
            v00, v01, v10, v11 = wp[sy, sx], wp[sy, sx + 1], wp[sy + 1, sx], wp[sy + 1, sx + 1]
            t = v00 + ax * (v01 - v00)
            v = t + ay * ((v10 + ax * (v11 - v10)) - t)
            ws[r, k] = v
            if has_f and v > 0.01 and clear[r]:  # a foreign pixel under a positive weight
                if ((fp[sy, sx] and ax < 1 and ay < 1) or (fp[sy, sx + 1] and ax > 0 and ay < 1)
                        or (fp[sy + 1, sx] and ax < 1 and ay > 0)
                        or (fp[sy + 1, sx + 1] and ax > 0 and ay > 0)):
                    clear[r] = False
    for r in range(n_rays):
        a0 = a1 = 0.0
        top = z
        ok_once = ws[r, 0] > 0.95
        for k in range(n_s - 1, -1, -1):  # from the far end: max of ws from rho on
            v = ws[r, k]
            a0 += v
            a1 += v * k
            top = max(top, v)
            if top - v > 0.05:
                ok_once = False
        A0[r], A1[r] = a0 * step, a1 * step * step
        once[r] = ok_once
    pos = A0[A0 > 0]
    ok = np.zeros(n_rays, np.bool_)
    if len(pos) > 0:
        med = _median_of(pos)
        for r in range(n_rays):
            ok[r] = A0[r] > 0.4 * med and clear[r]
    return ws, A0, A1, ok, once


@njit(cache=True, nogil=True)
def _median_of(a):  # pragma: no cover (compiled)
    """``np.median`` of ``a`` as ``0.5 * (s[(n - 1) // 2] + s[n // 2])`` of ``s = np.sort(a)``, by
    selection (:func:`_sorted_at`, which reorders ``a``)."""
    n = len(a)
    return 0.5 * (_sorted_at(a, (n - 1) // 2) + _sorted_at(a, n // 2))


@njit(cache=True, nogil=True)
def _same(a, b):  # pragma: no cover (compiled)
    """``np.all(a == b)`` of two masks of one length, as a loop (no broadcasting to compile)."""
    for i in range(len(a)):
        if a[i] != b[i]:
            return False
    return True


_xgesv = _LAPACK().numba_xgesv(nt.float64)  # the LAPACK dgesv numba's np.linalg.solve calls
_KIND_D = ord("d")


@njit(cache=True, nogil=True)
def _solve(A, B):  # pragma: no cover (compiled)
    """``np.linalg.solve(A, B)`` of float64 A (n, n) and B (n, k): the same dgesv call on the same
    Fortran-ordered copies as numba's, so the same numbers, without compiling numba's shape
    messages. Raises LinAlgError where numba's would (non-finite or singular A)."""
    n, nrhs = A.shape[0], B.shape[1]
    for i in range(n):
        for j in range(n):
            if not np.isfinite(A[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
        for j in range(nrhs):
            if not np.isfinite(B[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
    acpy = np.asfortranarray(A)
    bcpy = np.empty((nrhs, n)).T
    for i in range(n):
        for j in range(nrhs):
            bcpy[i, j] = B[i, j]
    ipiv = np.empty(n, F_INT_nptype)
    r = _xgesv(_KIND_D, n, nrhs, acpy.ctypes, n, ipiv.ctypes, bcpy.ctypes, n)
    if r != 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
    return bcpy


@njit(cache=True, nogil=True)
def fit_conic(P, keep):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres.fit_conic` of ``P[keep]`` (the direct least-squares ellipse, Fitzgibbon;
    Halir and Flusser's reduced 3x3 problem, solved as a symmetric one through a Cholesky
    factor). Returns (ok, C 3x3); ok False when the reduced scatter is not positive definite or
    the fit is no ellipse (the caller then takes OpenCV's fit)."""
    n = 0
    mu = mv = 0.0
    for i in range(len(P)):
        if keep[i]:
            mu += P[i, 0]
            mv += P[i, 1]
            n += 1
    C = np.zeros((3, 3))
    if n < 6:
        return False, C
    mu, mv = mu / n, mv / n
    q = np.empty((n, 2))
    j = 0
    for i in range(len(P)):
        if keep[i]:  # lvs.vision.centres.fit_conic hands OpenCV float32 points, centred on their mean
            q[j, 0] = np.float64(np.float32(P[i, 0] - mu))
            q[j, 1] = np.float64(np.float32(P[i, 1] - mv))
            j += 1
    cu, cv, s = q[:, 0].mean(), q[:, 1].mean(), 0.0
    for i in range(n):
        s += abs(q[i, 0] - cu) + abs(q[i, 1] - cv)
    sc = 100.0 / max(s, 1e-7)
    S = np.zeros((6, 6))
    d = np.empty(6)
    for i in range(n):
        x, y = (q[i, 0] - cu) * sc, (q[i, 1] - cv) * sc
        d[0], d[1], d[2], d[3], d[4], d[5] = x * x, x * y, y * y, x, y, 1.0
        for a in range(6):
            for b in range(6):
                S[a, b] += d[a] * d[b]
    S1, S2, S3 = S[:3, :3].copy(), S[:3, 3:].copy(), S[3:, 3:].copy()
    T = -_solve(S3, S2.T)  # linear terms = T @ quadratic terms
    M = S1 + np.ascontiguousarray(S2) @ np.ascontiguousarray(T)  # reduced scatter: positive definite
    # for points off any one conic
    L = np.zeros((3, 3))
    for a in range(3):  # Cholesky M = L L^T
        for b in range(a + 1):
            t = M[a, b]
            for k in range(b):
                t -= L[a, k] * L[b, k]
            if a == b:
                if not t > 1e-12 * M[0, 0]:
                    return False, C
                L[a, a] = np.sqrt(t)
            else:
                L[a, b] = t / L[b, b]
    C1 = np.array([[0.0, 0.0, 2.0], [0.0, -1.0, 0.0], [2.0, 0.0, 0.0]])  # a^T C1 a = 4ac - b^2
    Li = np.linalg.inv(L)
    lam, vec = np.linalg.eigh(Li @ C1 @ Li.T)  # M a = mu C1 a: the one positive eigenvalue
    a1 = Li.T @ vec[:, 2]
    a2 = T @ a1
    A, B, Cq, D, E, F = a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]
    det = A * Cq - 0.25 * B * B
    if not det > 0:
        return False, C
    # centre and value there, in the scaled centred coordinates, then back to pixels
    xc = (0.5 * B * 0.5 * E - Cq * 0.5 * D) / det
    yc = (0.5 * B * 0.5 * D - A * 0.5 * E) / det
    fc = F + 0.5 * D * xc + 0.5 * E * yc
    if not fc != 0:
        return False, C
    k = -sc * sc / fc  # (p - c)^T [[a, b], [b, c]] (p - c) = 1 in pixels
    a, b, c = A * k, 0.5 * B * k, Cq * k
    if not (a > 0 and a * c - b * b > 0 and np.isfinite(a + b + c)):
        return False, C
    pu, pv = xc / sc + cu + mu, yc / sc + cv + mv
    gu, gv = -(a * pu + b * pv), -(b * pu + c * pv)
    C[0, 0], C[0, 1], C[1, 0], C[1, 1] = a, b, b, c
    C[0, 2], C[2, 0], C[1, 2], C[2, 1] = gu, gu, gv, gv
    C[2, 2] = -(gu * pu + gv * pv) - 1.0
    return True, C


@njit(cache=True, nogil=True)
def robust_conic(P):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres._robust_conic`: the conic fit with two rounds of rejecting points
    beyond 3 robust sigmas of the algebraic-gradient distance (min 0.05 px). Returns (ok, C)."""
    n = len(P)
    keep = np.ones(n, np.bool_)
    ok, C = fit_conic(P, keep)
    if not ok:
        return False, C
    r = np.empty(n)
    for _ in range(2):
        for i in range(n):
            x, y = P[i, 0], P[i, 1]
            g0 = x * C[0, 0] + y * C[1, 0] + C[2, 0]
            g1 = x * C[0, 1] + y * C[1, 1] + C[2, 1]
            g2 = x * C[0, 2] + y * C[1, 2] + C[2, 2]
            r[i] = abs((g0 * x + g1 * y + g2) / max(2 * np.hypot(g0, g1), 1e-12))
        tol = max(3 * 1.4826 * _median_of(r[keep]), 0.05)
        new = r < tol
        if new.sum() < 6 or _same(new, keep):
            break
        keep = new
        ok, C = fit_conic(P, keep)
        if not ok:
            return False, C
    return True, C


@njit(cache=True, nogil=True)
def cone_axis(P, K, Kinv):  # pragma: no cover (compiled)
    """The robust cone fit of :func:`lvs.vision.centres.sphere_center_arcs`: unit rays X_i of the
    outline points P (n, 2) [px], the plane a . X = cos(phi) fitted with three rounds of
    rejecting beyond 3 robust sigmas (min 1e-5); returns the image of the axis (u, v) and the
    points kept."""
    n = len(P)
    X = np.empty((n, 3))
    for i in range(n):
        for a in range(3):
            X[i, a] = P[i, 0] * Kinv[a, 0] + P[i, 1] * Kinv[a, 1] + Kinv[a, 2]
        norm = np.sqrt(X[i, 0] ** 2 + X[i, 1] ** 2 + X[i, 2] ** 2)
        for a in range(3):  # X[i] /= norm, without an in-place array expression's shape check
            X[i, a] /= norm
    keep = np.ones(n, np.bool_)
    ax = np.zeros(3)
    r = np.empty(n)
    for _ in range(3):
        Xk = X[keep]
        m = np.empty(3)
        for a in range(3):
            m[a] = Xk[:, a].mean()
        Y = Xk - m
        cov = (Y.T @ Y) / (len(Xk) - 1)
        ax = np.linalg.eigh(cov)[1][:, 0].copy()
        for i in range(n):
            r[i] = abs((X[i, 0] - m[0]) * ax[0] + (X[i, 1] - m[1]) * ax[1] + (X[i, 2] - m[2]) * ax[2])
        tol = max(3 * 1.4826 * _median_of(r[keep]), 1e-5)
        new = r < tol
        if new.sum() < 8 or _same(new, keep):
            break
        keep = new
    if not ax[2] > 0:
        ax = -ax
    p = K @ ax
    return p[0] / p[2], p[1] / p[2], keep.sum()


@njit(cache=True, nogil=True)
def _conic_from_moments(cu, cv, muu, muv, mvv, box_var):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres.conic_from_moments`."""
    suu, suv, svv = muu - box_var, muv, mvv - box_var
    k = 0.25 / (suu * svv - suv * suv)
    a, b, c = k * svv, -k * suv, k * suu
    gu, gv = -(a * cu + b * cv), -(b * cu + c * cv)
    C = np.empty((3, 3))
    C[0, 0], C[0, 1], C[0, 2] = a, b, gu
    C[1, 0], C[1, 1], C[1, 2] = b, c, gv
    C[2, 0], C[2, 1], C[2, 2] = gu, gv, -(gu * cu + gv * cv) - 1.0
    return C


@njit(cache=True, nogil=True)
def sphere_center(cu, cv, muu, muv, mvv, box_var, K):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres.sphere_center`: the axis of the cone ``K^T C K`` of the outline conic
    of these moments (its eigenvector of unique-signed eigenvalue), imaged: (u, v), or NaNs
    when the moments give no finite conic (the caller then takes numpy's eigenvectors)."""
    C = _conic_from_moments(cu, cv, muu, muv, mvv, box_var)
    if not np.all(np.isfinite(C)):
        return np.nan, np.nan
    lam, vec = np.linalg.eigh(K.T @ C @ K)
    i = np.argmax(lam) if (lam > 0).sum() == 1 else np.argmin(lam)
    p = K @ vec[:, i]
    return p[0] / p[2], p[1] / p[2]


@njit(cache=True, nogil=True)
def pole_center(C, l0, l1, l2):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres.pole_center`: ``adj(C) l`` of the vanishing line l, imaged."""
    a, b, d, c, e, f = C[0, 0], C[0, 1], C[0, 2], C[1, 1], C[1, 2], C[2, 2]
    p0 = (c * f - e * e) * l0 + (d * e - b * f) * l1 + (b * e - c * d) * l2
    p1 = (d * e - b * f) * l0 + (a * f - d * d) * l1 + (b * d - a * e) * l2
    p2 = (b * e - c * d) * l0 + (b * d - a * e) * l1 + (a * c - b * b) * l2
    return p0 / p2, p1 / p2


@njit(cache=True, nogil=True)
def ring_edges(ok, A0, A1, dirs, ou, ov, l0, l1, l2):  # pragma: no cover (compiled)
    """The end of :func:`lvs.vision.centres.ring_center`: from the rays' integrals, the inner and outer
    edge points ``rho = A1/A0 -+ A0/2``, a robust conic through each, and the mean of their
    poles. Returns (status, u, v): status 0 done, 1 a conic fit refused (the caller takes
    OpenCV's fit)."""
    n = 0
    for r in range(len(ok)):
        if ok[r]:
            n += 1
    us = np.zeros(2)
    vs = np.zeros(2)
    for e in range(2):
        P = np.empty((n, 2))
        j = 0
        for r in range(len(ok)):
            if ok[r]:
                mid, half = A1[r] / A0[r], 0.5 * A0[r]
                rho = mid - half if e == 0 else mid + half
                P[j, 0] = ou + rho * dirs[r, 0]
                P[j, 1] = ov + rho * dirs[r, 1]
                j += 1
        good, C = robust_conic(P)
        if not good:
            return 1, 0.0, 0.0
        us[e], vs[e] = pole_center(C, l0, l1, l2)
    return 0, 0.5 * (us[0] + us[1]), 0.5 * (vs[0] + vs[1])


@njit(cache=True, nogil=True)
def ring_conics(w, ring, ou, ov, box_var):  # pragma: no cover (compiled)
    """:func:`lvs.vision.centres.ring_conics`: the hole (non-ring pixels not 4-connected to the corner),
    grown 3 x 3, its coverage ``h = 1 - w`` and the moments of ``w + h`` (outer edge) and ``h``
    (inner edge). Returns (status, outer, inner): status 0 two conics, 1 none (no hole, or the
    grown hole reaches the outside), 2 no weight."""
    hh, wd = w.shape
    outer = np.zeros((3, 3))
    inner = np.zeros((3, 3))
    if ring[0, 0]:
        return 1, outer, inner
    region = np.empty((hh, wd), np.uint8)  # np.where(ring, 0, 2), as a loop (no broadcasting)
    for i in range(hh):
        for j in range(wd):
            region[i, j] = 0 if ring[i, j] else 2
    stack = np.empty((hh * wd, 2), np.int64)  # flood fill from the corner, 4-connected
    region[0, 0] = 1
    stack[0, 0], stack[0, 1] = 0, 0
    top = 1
    while top > 0:
        top -= 1
        i, j = stack[top, 0], stack[top, 1]
        for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            a, c = i + di, j + dj
            if 0 <= a < hh and 0 <= c < wd and region[a, c] == 2:
                region[a, c] = 1
                stack[top, 0], stack[top, 1] = a, c
                top += 1
    any_hole = False
    for i in range(hh):
        for j in range(wd):
            if region[i, j] == 2:
                any_hole = True
    if not any_hole:
        return 1, outer, inner
    # the raw moments of w + h (mw) and of h (mh)
    mw = mh = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for i in range(hh):
        for j in range(wd):
            grown = False  # 3 x 3 dilation of the hole
            for a in range(max(i - 1, 0), min(i + 2, hh)):
                for c in range(max(j - 1, 0), min(j + 2, wd)):
                    if region[a, c] == 2:
                        grown = True
                        break
                if grown:
                    break
            hv = np.float32(0.0)
            if grown:
                if region[i, j] == 1:
                    return 1, outer, inner  # a band a pixel wide
                hv = np.float32(1.0) - w[i, j]
            mw = _moments_add(mw, np.float64(w[i, j] + hv), j, i)
            mh = _moments_add(mh, np.float64(hv), j, i)
    a0, a1, a2, a3, a4, a5 = mw
    b0, b1, b2, b3, b4, b5 = mh
    if not (a0 > 0 and b0 > 0):
        return 2, outer, inner
    cx, cy = a1 / a0, a2 / a0
    outer = _conic_from_moments(cx + ou, cy + ov, (a3 - a1 * cx) / a0, (a4 - a1 * cy) / a0,
                                (a5 - a2 * cy) / a0, box_var)
    cx, cy = b1 / b0, b2 / b0
    inner = _conic_from_moments(cx + ou, cy + ov, (b3 - b1 * cx) / b0, (b4 - b1 * cy) / b0,
                                (b5 - b2 * cy) / b0, box_var)
    return 0, outer, inner


@njit(cache=True, nogil=True)
def ring_pole(wts, comp, foreign, ou, ov, cu, cv, l0, l1, l2, tol_px, tol_binary_px, ray_u, ray_v, dirs,
              step, grid32, box_var):  # pragma: no cover (compiled)
    """:meth:`lvs.vision.blob.BlobTracker._ring_pole` in one call: :func:`ring_conics`' two edges and
    their poles, kept when they agree within ``tol_px`` (``tol_binary_px`` when no weight lies
    strictly between 0.02 and 0.98), else ``ring_center``: :func:`ray_profiles` from the centroid
    ``(cu, cv)`` (full-image pixels; ``wts`` starts at ``(ou, ov)``) along the rays
    ``ray_u``/``ray_v``/``dirs`` of :func:`lvs.vision.centres._rays`, then :func:`ring_edges`.

    Returns (status, u, v, n_rays_used): status 0 the edges' poles, 1 the rays' (the centre
    (u, v) [px] either way), 2 no weight, 3 fewer than 12 clear rays, 4 a conic fit refused
    (the caller takes :func:`lvs.vision.centres.ring_center`).
    """
    status, outer, inner = ring_conics(wts, comp, ou, ov, box_var)
    if status == 2:
        return 2, 0.0, 0.0, 0
    if status == 0:
        uo, vo = pole_center(outer, l0, l1, l2)
        ui, vi = pole_center(inner, l0, l1, l2)
        coverage = False
        h, wd = wts.shape
        for i in range(h):
            for j in range(wd):
                if wts[i, j] > 0.02 and wts[i, j] < 0.98:
                    coverage = True
                    break
            if coverage:
                break
        tol = tol_px if coverage else tol_binary_px
        if np.hypot(uo - ui, vo - vi) < tol:
            return 0, 0.5 * (uo + ui), 0.5 * (vo + vi), 0
    f32 = np.empty(foreign.shape, np.float32)
    for i in range(foreign.shape[0]):
        for j in range(foreign.shape[1]):
            f32[i, j] = np.float32(1.0) if foreign[i, j] else np.float32(0.0)
    du, dv = cu - ou, cv - ov  # the centroid in wts' pixels
    _, A0, A1, ok, _ = ray_profiles(wts, f32, np.float32(du), np.float32(dv), ray_u, ray_v, step, grid32)
    n_ok = 0
    for r in range(len(ok)):
        if ok[r]:
            n_ok += 1
    if n_ok < 12:
        return 3, 0.0, 0.0, n_ok
    status, u, v = ring_edges(ok, A0, A1, dirs, ou + du, ov + dv, l0, l1, l2)
    if status != 0:
        return 4, 0.0, 0.0, n_ok
    return 1, u, v, n_ok


# ----- the window's segmentation: background, score, mask, components and the chosen blob ----

@njit(cache=True, nogil=True)
def edge_median(p):  # pragma: no cover (compiled)
    """Per-channel median (``np.partition``'s upper median) of every other pixel of the window's
    outermost rows and columns: the background estimate of :mod:`lvs.vision.segment`. The k-th
    smallest value by selection (:func:`_sorted_at`): the same value as sorting."""
    h, wd = p.shape[0], p.shape[1]
    n = 2 * ((wd + 1) // 2) + 2 * ((h + 1) // 2)
    b = np.empty(3, np.float32)
    e = np.empty(n, np.float32)
    for ch in range(3):
        k = 0
        for j in range(0, wd, 2):
            e[k] = p[0, j, ch]
            e[k + 1] = p[h - 1, j, ch]
            k += 2
        for i in range(0, h, 2):
            e[k] = p[i, 0, ch]
            e[k + 1] = p[i, wd - 1, ch]
            k += 2
        b[ch] = _sorted_at(e, n // 2)
    return b


@njit(cache=True, nogil=True)
def _sorted_at(e, k):  # pragma: no cover (compiled)
    """``np.sort(e)[k]`` (NaNs ordered last, as numpy orders them) by selection: the non-NaN
    values moved to the front of ``e``, which it reorders, then :func:`_kth_smallest` of them.
    The same value as sorting, without compiling a sort."""
    m = 0
    for q in range(len(e)):
        if not np.isnan(e[q]):
            e[m] = e[q]
            m += 1
    for q in range(m, len(e)):  # the NaNs after them: e stays a reordering of its values
        e[q] = np.nan
    if k >= m:
        return np.nan
    return _kth_smallest(e[:m], k)


@njit(cache=True, nogil=True)
def _kth_smallest(e, k):  # pragma: no cover (compiled)
    """The k-th smallest of ``e`` (no NaN), which it reorders: Hoare's selection."""
    lo, hi = 0, len(e) - 1
    while lo < hi:
        x = e[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:  # partition: e[lo..j] <= x <= e[i..hi]
            while e[i] < x:
                i += 1
            while x < e[j]:
                j -= 1
            if i <= j:
                e[i], e[j] = e[j], e[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:  # between the two parts: equal to x
            break
    return e[k]


@njit(cache=True, nogil=True)
def _find(parent, x):  # pragma: no cover (compiled)
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True, nogil=True)
def components(mask):  # pragma: no cover (compiled)
    """``cv2.connectedComponentsWithStats(mask, connectivity=8)``: n, labels (h, wd) int32 (0 the
    background), stats (n, 5) int32 (left, top, width, height, area; row 0 unused) and
    centroids (n, 2). Components are numbered as OpenCV's block-based labelling numbers them
    (identical labels on 3000 random masks): by the first 2 x 2 block (block row, then block
    column) that holds one of their pixels."""
    h, wd = mask.shape
    lab = np.zeros((h, wd), np.int32)
    parent = np.empty(h * wd + 1, np.int64)
    n = 0
    for i in range(h):  # provisional labels, 8-connected union-find
        for j in range(wd):
            if mask[i, j] == 0:
                continue
            best = 0
            for di, dj in ((-1, -1), (-1, 0), (-1, 1), (0, -1)):
                a, c = i + di, j + dj
                if 0 <= a and 0 <= c < wd and lab[a, c] > 0:
                    r = _find(parent, lab[a, c])
                    if best == 0:
                        best = r
                    elif r != best:
                        lo, hi = min(r, best), max(r, best)
                        parent[hi] = lo
                        best = lo
            if best == 0:
                n += 1
                parent[n] = n
                best = n
            lab[i, j] = best
    root = np.empty(n + 1, np.int64)  # each provisional label's root, found once
    roots = np.empty(n, np.int64)
    m = 0
    for x in range(1, n + 1):
        root[x] = _find(parent, x)
        if root[x] == x:
            roots[m] = x
            m += 1
    key = np.full(n + 1, np.int64(1) << 62)  # the first block of each root, in OpenCV's order
    for i in range(h):
        for j in range(wd):
            if lab[i, j] > 0:
                r = root[lab[i, j]]
                key[r] = min(key[r], (i // 2) * (wd + 1) + j // 2)
    order = roots[:m].copy()  # roots by key, stably (np.argsort's mergesort order): insertion
    for a in range(1, m):  # sort, nearly sorted already (labels are given in raster order)
        x = order[a]
        c = a - 1
        while c >= 0 and key[order[c]] > key[x]:
            order[c + 1] = order[c]
            c -= 1
        order[c + 1] = x
    final = np.zeros(n + 1, np.int32)
    for k in range(m):
        final[order[k]] = k + 1
    stats = np.zeros((m + 1, 5), np.int32)
    sums = np.zeros((m + 1, 2))
    x0 = np.full(m + 1, wd)
    y0 = np.full(m + 1, h)
    x1 = np.full(m + 1, -1)
    y1 = np.full(m + 1, -1)
    for i in range(h):
        for j in range(wd):
            L = final[root[lab[i, j]]] if lab[i, j] > 0 else 0
            lab[i, j] = L
            if L > 0:
                stats[L, 4] += 1
                sums[L, 0] += j
                sums[L, 1] += i
                x0[L], x1[L] = min(x0[L], j), max(x1[L], j)
                y0[L], y1[L] = min(y0[L], i), max(y1[L], i)
    cents = np.zeros((m + 1, 2))
    for L in range(1, m + 1):
        stats[L, 0], stats[L, 1] = x0[L], y0[L]
        stats[L, 2], stats[L, 3] = x1[L] - x0[L] + 1, y1[L] - y0[L] + 1
        cents[L, 0], cents[L, 1] = sums[L, 0] / stats[L, 4], sums[L, 1] / stats[L, 4]
    return m + 1, lab, stats, cents


@njit(cache=True, nogil=True)
def _group_of(i, stats, cand, side_ref, disc):  # pragma: no cover (compiled)
    """A ring hidden across a sector, or a sphere behind it, falls apart: the candidates whose
    bbox centres lie within 0.6 of the blob's side (the last whole blob's, ``side_ref`` >= 0,
    else this one's) of i's, the pieces of one blob."""
    if disc:
        out = np.empty(1, np.int64)
        out[0] = i
        return out
    side = side_ref if side_ref >= 0 else max(stats[i, 2], stats[i, 3])
    cx, cy = stats[i, 0] + stats[i, 2] / 2, stats[i, 1] + stats[i, 3] / 2
    keep = np.zeros(len(cand), np.bool_)
    for k in range(len(cand)):
        j = cand[k]
        jw, jh = stats[j, 2], stats[j, 3]
        keep[k] = (abs(stats[j, 0] + jw / 2 - cx) <= side * 0.6 + jw / 2
                   and abs(stats[j, 1] + jh / 2 - cy) <= side * 0.6 + jh / 2)
    return cand[keep]


@njit(cache=True, nogil=True)
def _group_box(group, stats):  # pragma: no cover (compiled)
    """Mask pixels, bbox width, height, left and top of a group of components."""
    x0, y0, x1, y1, a = 1 << 30, 1 << 30, -(1 << 30), -(1 << 30), 0
    for j in group:
        x0, y0 = min(x0, stats[j, 0]), min(y0, stats[j, 1])
        x1, y1 = max(x1, stats[j, 0] + stats[j, 2]), max(y1, stats[j, 1] + stats[j, 3])
        a += stats[j, 4]
    return a, x1 - x0, y1 - y0, x0, y0


@njit(cache=True, nogil=True)
def search(p, b, w, wa, reject_grey, inv_dd, s_min, r2_max, min_pixels, ref, ps, side_ref, disc,
           pu, pv, has_pred, level, foreign_r2):  # pragma: no cover (compiled)
    """The search for a blob in a window up to the blob's weights, in one call.

    Score, squared residual and mask (as :func:`lvs.vision.segment._score`; with ``reject_grey``
    the score of a mostly grey pixel, ``(p - b) . wa < 0.4 s``, zeroed: the grey rejection of
    :mod:`lvs.vision.segment`), the mask's 8-connected components (:func:`components`, OpenCV's
    numbering), the candidates (at least ``min_pixels``; with ``ref = (area, width, height)`` of
    the last whole blob (area < 0: none) only those whose group does not outgrow it by vpDot2's
    ``ps``), the one nearest the prediction ``(pu, pv)`` (window pixels; without one the largest),
    its group and whether another candidate lies within twice the reference side of the prediction
    (ambiguous), then :func:`blob_weights` of the group's box grown by 2 px.

    Returns (status, n_labels, lab crop, group, (area, width, height, left, top), (xa, ya, xb,
    yb) crop, ambiguous, and blob_weights' comp, wts, foreign, n_foreign, level, moments, box);
    status 1: no candidate.
    """
    h, wd = p.shape[0], p.shape[1]
    s = np.empty((h, wd), np.float32)
    r2 = np.empty((h, wd), np.float32)
    mask = np.zeros((h, wd), np.uint8)
    k = np.float32(inv_dd)
    for i in range(h):
        for j in range(wd):
            q0, q1, q2 = p[i, j, 0] - b[0], p[i, j, 1] - b[1], p[i, j, 2] - b[2]
            sv = q0 * w[0] + q1 * w[1] + q2 * w[2]
            rv = (q0 * q0 + q1 * q1 + q2 * q2) * k - sv * sv
            if reject_grey and q0 * wa[0] + q1 * wa[1] + q2 * wa[2] < np.float32(0.4) * sv:
                sv = np.float32(0.0)
            s[i, j] = sv
            r2[i, j] = rv
            if sv > s_min and rv < r2_max:
                mask[i, j] = 1
    n, lab, stats, cents = components(mask)
    nc = 0
    cand = np.empty(n, np.int64)
    for i in range(1, n):
        if stats[i, 4] >= min_pixels:
            cand[nc] = i
            nc += 1
    cand = cand[:nc].copy()
    validate = ref[0] >= 0
    if validate:
        ok = np.zeros(nc, np.bool_)
        for k2 in range(nc):
            a, bw, bh, _, _ = _group_box(_group_of(cand[k2], stats, cand, side_ref, disc), stats)
            ok[k2] = a < ref[0] / (ps * ps) and bw + 1 <= (ref[1] + 1) / ps and bh + 1 <= (ref[2] + 1) / ps
        cand = cand[ok]
        nc = len(cand)
    empty_b = np.zeros((0, 0), np.bool_)
    empty_f = np.zeros((0, 0), np.float32)
    if nc == 0:
        return (1, n, lab[:0, :0], cand, (0, 0, 0, 0, 0), (0, 0, 0, 0), False, empty_b, empty_f, empty_b, 0,
                level, np.zeros(6), np.zeros(4, np.int64))
    best = cand[0]
    dist = np.zeros(nc)
    if has_pred:
        d_best = np.inf
        for k2 in range(nc):
            dist[k2] = np.hypot(cents[cand[k2], 0] - pu, cents[cand[k2], 1] - pv)
            if dist[k2] < d_best:  # the first of the nearest, as min()
                d_best, best = dist[k2], cand[k2]
    else:
        for k2 in range(nc):
            if stats[cand[k2], 4] > stats[best, 4]:
                best = cand[k2]
    group = _group_of(best, stats, cand, side_ref, disc)
    ambiguous = False
    if validate and has_pred:
        reach = 2.0 * max(ref[1], ref[2])
        for k2 in range(nc):
            if dist[k2] < reach and not np.any(group == cand[k2]):
                ambiguous = True
    area, bw, bh, x0, y0 = _group_box(group, stats)
    xa, ya = max(x0 - 2, 0), max(y0 - 2, 0)
    xb, yb = min(x0 + bw + 2, wd), min(y0 + bh + 2, h)
    lab_s = lab[ya:yb, xa:xb]
    comp, wts, foreign, n_foreign, level, mom, box = blob_weights(
        s[ya:yb, xa:xb], r2[ya:yb, xa:xb], lab_s, group, n > 2, level, foreign_r2)
    return (0, n, lab_s, group, (area, bw, bh, x0, y0), (xa, ya, xb, yb), ambiguous, comp, wts, foreign,
            n_foreign, level, mom, box)


@njit(cache=True, nogil=True)
def track_blob(p, bg, has_bg, b_last, known, w, wa, reject_grey, inv_dd, s_min, r2_max, min_pixels, r_area,
               r_width, r_height, ps, side_ref, disc, pu, pv, has_pred, level, foreign_r2, ou, ov, W, H,
               window_edge, sphere, K, box_var):  # pragma: no cover (compiled)
    """The window's background ``b`` (``bg`` if ``has_bg``, else :func:`edge_median`), then, if the
    score vectors ``w``, ``wa`` and ``inv_dd`` given are those of ``b`` (``known`` and ``b`` equals
    ``b_last``; else status 3: the caller computes them for ``b`` and calls again),
    :func:`search` (``ref = (r_area, r_width, r_height)``) and what the tracker needs from its
    result, in one call: the weights' centroid and central second moments (full-image pixels),
    the edge tests of the box of the weights above 0.02 (``border``: on the
    ``W x H`` image's edge; ``cut``: with ``window_edge``, on the edge of the region, whose top-left
    pixel is at ``(ou, ov)``) and, with ``sphere``, for a whole blob with fewer than two foreign
    pixels, :func:`sphere_center` (NaN where its conic is not finite).

    Returns (status, lab crop, group, (area, width, height, left, top), ambiguous, comp, wts, foreign,
    n_foreign, level, (cu, cv, muu, muv, mvv, m00), (crop left, crop top) in the full image, border,
    cut, (u, v) of the sphere's centre, b); status 1: no candidate, 2: no weight, 3: new background.
    """
    b = bg if has_bg else edge_median(p)
    same = known
    for ch in range(3):  # NaN equal to NaN: the score vectors are a function of b's values
        same = same and (b[ch] == b_last[ch] or (np.isnan(b[ch]) and np.isnan(b_last[ch])))
    if not same:
        e_b = np.zeros((0, 0), np.bool_)
        return (3, np.zeros((0, 0), np.int32), np.zeros(0, np.int64), (0, 0, 0, 0, 0), False, e_b,
                np.zeros((0, 0), np.float32), e_b, 0, level, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0, 0), False,
                False, (np.nan, np.nan), b)
    ref = np.empty(3)
    ref[0], ref[1], ref[2] = r_area, r_width, r_height
    (status, _, lab_s, group, gbox, crop, ambiguous, comp, wts, foreign, n_foreign, level, mom,
     box) = search(p, b, w, wa, reject_grey, inv_dd, s_min, r2_max, min_pixels, ref, ps, side_ref, disc,
                   pu, pv, has_pred, level, foreign_r2)
    xa, ya, xb, yb = crop
    o0, o1 = ou + xa, ov + ya
    m00 = mom[0]
    if status == 0 and m00 <= 0:
        status = 2
    if status != 0:
        return (status, lab_s, group, gbox, ambiguous, comp, wts, foreign, n_foreign, level,
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (o0, o1), False, False, (np.nan, np.nan), b)
    cu, cv = mom[1] / m00 + o0, mom[2] / m00 + o1
    muu, muv, mvv = mom[3] / m00, mom[4] / m00, mom[5] / m00
    bu, bv, bw_t, bh_t = box[0], box[1], box[2], box[3]
    if bw_t == 0:
        bu, bv, bw_t, bh_t = 0, 0, xb - xa, yb - ya
    tu0, tv0 = o0 + bu, o1 + bv
    tu1, tv1 = tu0 + bw_t - 1, tv0 + bh_t - 1
    h, wd = p.shape[0], p.shape[1]
    border = tu0 <= 0 or tv0 <= 0 or tu1 >= W - 1 or tv1 >= H - 1
    cut = (window_edge and (tu0 <= ou or tv0 <= ov or tu1 >= ou + wd - 1 or tv1 >= ov + h - 1)
           and not border)
    su, sv = np.nan, np.nan
    if sphere and not border and not cut and n_foreign < 2:
        su, sv = sphere_center(cu, cv, muu, muv, mvv, box_var, K)
    return (status, lab_s, group, gbox, ambiguous, comp, wts, foreign, n_foreign, level,
            (cu, cv, muu, muv, mvv, m00), (o0, o1), border, cut, (su, sv), b)


def _A(dtype, ndim: int, layout: str = "C", readonly: bool = False):
    return nt.Array(dtype, ndim, layout, readonly=readonly)


_f4, _f8, _i8, _b = nt.float32, nt.float64, nt.int64, nt.boolean
#: The argument types the tracker calls each kernel with (tests/test_tracker_compiled.py
#: checks that a paper-1 episode compiles no other).
SIGNATURES = {
    "edge_median": [(_A(_f4, 3),)],
    "sphere_center": [(_f8, _f8, _f8, _f8, _f8, _f8, _A(_f8, 2, readonly=True))],
    "robust_conic": [(_A(_f8, 2),)],
    "ray_profiles": [(_A(_f4, 2), _A(_f4, 2), _f4, _f4, _A(_f4, 2, readonly=True),
                      _A(_f4, 2, readonly=True), _f8, _b)],
    "ring_edges": [(_A(_b, 1), _A(_f8, 1), _A(_f8, 1), _A(_f8, 2, readonly=True), _f8, _f8, _f8, _f8,
                    _f8)],
    "ring_conics": [(_A(_f4, 2), _A(_b, 2), _f8, _f8, _f8)],
    "cone_axis": [(_A(_f8, 2), _A(_f8, 2, readonly=True), _A(_f8, 2, readonly=True))],
    "track_blob": [(_A(_f4, 3), _A(_f4, 1, readonly=True), _b, _A(_f4, 1, readonly=True), _b,
                    _A(_f4, 1, readonly=True),
                    _A(_f4, 1, readonly=True), _b, _f8,
                    _f4, _f4, _i8, _f8, _f8, _f8, _f8, _i8, _b, _f8, _f8, _b, _f8, _f4, _i8, _i8, _i8, _i8,
                    _b, _b, _A(_f8, 2, readonly=True), _f8)],
    "ring_pole": [(_A(_f4, 2), _A(_b, 2), _A(_b, 2), _f8, _f8, _f8, _f8, _f8, _f8, _f8, _f8, _f8,
                   _A(_f4, 2, readonly=True), _A(_f4, 2, readonly=True), _A(_f8, 2, readonly=True), _f8, _b,
                   _f8)],
}

_KERNELS = {name: globals()[name] for name in SIGNATURES}
#: The ring's kernels and the sphere's outline-cone fit, none called by :func:`track_blob`: what
#: :func:`compile_ahead` hands to a second process (about half of the compile).
AHEAD = ("robust_conic", "ray_profiles", "ring_edges", "ring_conics", "ring_pole", "cone_axis")
_warm = False
_ahead: subprocess.Popen | None = None


def _compile(names) -> None:
    """Compile or load the kernels ``names`` for their :data:`SIGNATURES`."""
    for name in names:
        for sig in SIGNATURES[name]:
            _KERNELS[name].compile(sig)


def _cached(name: str) -> bool:
    """Whether numba's cache holds an index for kernel ``name`` (a stale one counts: it is then
    compiled here, as without :func:`compile_ahead`)."""
    try:
        return os.path.exists(_KERNELS[name]._cache._cache_file._index_path)
    except AttributeError:  # another numba's cache layout: say cached, compile here
        return True


def compile_ahead() -> None:
    """On a first run (no cached :data:`AHEAD` kernel), start a child process that compiles the
    :data:`AHEAD` kernels into numba's cache while this one goes on (loading the simulator,
    compiling the others); :func:`warm_up` waits for it and then loads them. Nothing when they
    are cached. The child compiles the same module (this package's folder first on its path,
    numba's cache settings inherited)."""
    global _ahead
    if _ahead is not None or _warm or all(_cached(n) for n in AHEAD):
        return
    root = os.path.dirname(os.path.abspath(sys.modules["lvs"].__path__[0]))  # the folder holding lvs/
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    code = f"from lvs.vision import _compiled; _compiled._compile({AHEAD!r})"
    try:
        _ahead = subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:  # no child: warm_up compiles everything here
        _ahead = None


def warm_up() -> None:
    """Compile or load every kernel of :data:`SIGNATURES` now (once a process): the others
    first, then (after :func:`compile_ahead`'s child, if one runs, has filled the cache) the
    :data:`AHEAD` ones."""
    global _warm, _ahead
    if not _warm:
        _compile([n for n in SIGNATURES if n not in AHEAD])
        if _ahead is not None:
            try:
                _ahead.wait(timeout=600)
            except subprocess.TimeoutExpired:
                _ahead.kill()
            _ahead = None
        _compile(AHEAD)
        _warm = True
