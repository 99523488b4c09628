"""A planar grid of dots in an image: order the found dots, fit the grid's homography.

:func:`order_grid` takes the centres :func:`lvs.vision.dot.find_dots` found (in any order) and
returns them row by row, as the grid's ``(col, row)`` points: the four corner dots are the
vertices of the largest quadrilateral on the points' convex hull; the homography those
corners give from grid to image maps every point to its grid position (rounded, then refined
with all points). Dot ``(0, 0)`` is the corner nearest the image's top-left, and the grid's
columns run clockwise from it in the image (u right, v down), so a board seen from the front
is never mirrored from one image to the next.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np

__all__ = ["GridError", "order_grid", "grid_points", "homography_rms"]


class GridError(ValueError):
    """The points are not a complete ``cols x rows`` grid."""


def grid_points(cols: int, rows: int, spacing: float = 1.0) -> np.ndarray:
    """Grid positions ``(col, row) * spacing`` row by row, shape (rows * cols, 2)."""
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    return np.column_stack([c.ravel(), r.ravel()]).astype(float) * spacing


def _assign(pts: np.ndarray, H: np.ndarray, cols: int, rows: int) -> np.ndarray | None:
    """Index of the point at each grid position under ``H`` (image -> grid), or None."""
    g = cv2.perspectiveTransform(pts[None].astype(np.float64), H)[0]
    ij = np.rint(g).astype(int)
    if np.any(np.abs(g - ij) > 0.35) or ij[:, 0].min() < 0 or ij[:, 1].min() < 0 \
            or ij[:, 0].max() >= cols or ij[:, 1].max() >= rows:
        return None
    flat = ij[:, 1] * cols + ij[:, 0]
    if len(np.unique(flat)) != len(pts):
        return None
    order = np.empty(len(pts), int)
    order[flat] = np.arange(len(pts))
    return order


def order_grid(points: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """The grid's points, row by row: ``out[r * cols + c]`` is the dot at column c, row r.

    Parameters
    ----------
    points : ndarray (cols * rows, 2), image (u, v) [px], any order.

    Raises
    ------
    GridError
        Not ``cols * rows`` points, or they do not form that grid.
    """
    pts = np.asarray(points, dtype=float)
    n = cols * rows
    if len(pts) != n:
        raise GridError(f"found {len(pts)} dots, the {cols}x{rows} grid has {n}")
    hull = cv2.convexHull(pts.astype(np.float32), returnPoints=False)[:, 0]
    if len(hull) < 4:
        raise GridError("the dots are collinear")
    best, best_area = None, -1.0
    for quad in itertools.combinations(sorted(hull.tolist()), 4):
        q = pts[list(quad)]
        area = cv2.contourArea(cv2.convexHull(q.astype(np.float32)))
        if area > best_area:
            best, best_area = quad, area
    corners = pts[list(best)]
    c = corners.mean(axis=0)
    # clockwise in the image (v down)
    corners = corners[np.argsort(np.arctan2(corners[:, 1] - c[1], corners[:, 0] - c[0]))]
    k = int(np.argmin(corners.sum(axis=1)))  # nearest the top-left
    corners = np.roll(corners, -k, axis=0)
    for shift in (0,) if cols == rows else (0, 1):  # which side of a non-square grid is the row
        corners_try = np.roll(corners, -shift, axis=0)
        dst = np.array([[0, 0], [cols - 1, 0], [cols - 1, rows - 1], [0, rows - 1]], float)
        H = cv2.getPerspectiveTransform(corners_try.astype(np.float32), dst.astype(np.float32))
        order = _assign(pts, H, cols, rows)
        if order is None:
            continue
        H, _ = cv2.findHomography(pts[order], grid_points(cols, rows), 0)
        order2 = _assign(pts, H, cols, rows)
        if order2 is not None:
            return pts[order2]
    raise GridError(f"the {n} dots do not form a {cols}x{rows} grid")


def homography_rms(ordered: np.ndarray, cols: int, rows: int) -> float:
    """RMS distance [px] between the ordered dots and the least-squares homography of the
    grid fitted to them (what a plane's perspective image leaves unexplained)."""
    g = grid_points(cols, rows)
    H, _ = cv2.findHomography(g, np.asarray(ordered, float), 0)
    proj = cv2.perspectiveTransform(g[None], H)[0]
    return float(np.sqrt(np.mean(np.sum((proj - ordered) ** 2, axis=1))))
