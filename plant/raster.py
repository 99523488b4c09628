"""A compiled rasteriser for the marker windows: TinyRenderer's rules, in this process (numba).

TinyRenderer (PyBullet's CPU renderer) spends most of a window's time outside the pixels it
draws: the Python side of ``getCameraImage``, the set-up of every mesh in the scene, its own
buffers. :class:`CompiledWindows` draws the same meshes at the same poses with the same
colours through the same off-axis sub-frustum, supersampled ``k x k`` and box-filtered like
:meth:`lvs.plant.sim.HandEyeSim.render_window`, in one compiled call.

The rules are TinyRenderer's (``our_gl.cpp``, ``triangle``), checked pixel by pixel against
it (``tests/test_raster.py``):

- a sample is taken at each sample's centre (TinyRenderer takes it at integer viewport
  coordinates; the frustum shift :data:`lvs.plant.render.RENDERER_OFFSET_PX` makes those the centres);
- a sample is inside a triangle when all three barycentric coordinates are >= 0 (edges and
  vertices are inside: no top-left rule, a sample on an edge shared by two triangles is drawn
  by both);
- a triangle whose doubled screen area is at most 0.01 sample**2 is dropped (TinyRenderer
  calls it degenerate);
- the depth test keeps the nearest surface, a tie going to the triangle drawn last
  (TinyRenderer's ``zbuffer > depth`` rejects only strictly farther fragments); depth is
  ``1/Z`` interpolated linearly in the image, which orders fragments as TinyRenderer's
  perspective-correct clip depth does;
- back faces are culled. TinyRenderer draws a triangle only when its normal ``(B - A) x (C - A)``
  has a negative dot product with the ray to ``A``. That product is ``det(A, B, C)``, which is
  ``-uz Z_A Z_B Z_C / (fx fy)``, where ``uz`` is the doubled screen area that the barycentric
  step computes anyway. So a triangle is drawn when ``uz > 0.01``, which is also the degenerate
  test. The two tests could disagree only where ``|uz|`` is within rounding of 0, and such a
  triangle is dropped as degenerate either way;
- nothing is lit: in flat lighting (ambient 1, diffuse and specular 0) TinyRenderer gives every
  pixel of a body exactly its ``rgbaColor`` times 255 (on all 256 levels), so a sample
  here is the body's colour or the background.

Drawn are the bodies that can appear in a window of the lean scene: the arm's links (upper
arm, forearm, hand marker), the head's boxes, the target ring and the objects added at run
time (:meth:`lvs.plant.sim.HandEyeSim.add_sphere`: occluders, distractors). Meshes, scales, local
frames and colours are read from PyBullet's own visual shape data, so what is drawn is what
TinyRenderer was given. Triangles with a vertex closer than the near plane are skipped
(TinyRenderer clips them); no body of the lean scene comes that close to a camera in view.

The first call compiles the kernel and caches it in the ``__pycache__`` beside this module;
later processes load it (``lvs bench`` reports both times).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from lvs.model.frames import NEAR, SIGMA_TO_WORLD, world_to_sigma
from lvs.plant.interface import clocked

__all__ = ["CompiledWindows", "load_obj", "box_mesh", "rasterise_window"]


def load_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) float64 and triangles (m, 3) int32 of a Wavefront OBJ file
    (``v`` and ``f`` lines; a polygon face is split into a fan, as tinyobjloader does)."""
    rows = [line.split() for line in Path(path).read_text().splitlines()]
    verts = np.array([r[1:4] for r in rows if r and r[0] == "v"], dtype=float).reshape(-1, 3)
    faces = [r[1:] for r in rows if r and r[0] == "f"]
    if all(len(f) == 3 and "/" not in "".join(f) for f in faces):  # plain triangles: at once
        idx = np.array(faces, dtype=np.int64).reshape(-1, 3)
        return verts, np.where(idx > 0, idx - 1, len(verts) + idx).astype(np.int32)
    tris = []
    for f in faces:
        idx = [int(p.split("/")[0]) for p in f]
        idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
        tris += [[idx[0], idx[j], idx[j + 1]] for j in range(1, len(idx) - 1)]
    return verts, np.array(tris, dtype=np.int32).reshape(-1, 3)


def box_mesh(size) -> tuple[np.ndarray, np.ndarray]:
    """A box of full extents ``size`` (3,) [m] centred at the origin: 8 vertices, 12 triangles."""
    s = np.asarray(size, dtype=float) / 2
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * s
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    t = [[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads]
    return v, np.array(t, dtype=np.int32)


@njit(cache=True, nogil=True)
def rasterise_window(verts, tris, item_v, item_t, centre, radius, colour, R, t,
                     fx, fy, cx, cy, W, H, k, background, near):  # pragma: no cover (compiled)
    """Draw the items into a ``W x H`` grid of samples and box-filter it ``k x k``.

    Item ``i`` owns vertices ``verts[item_v[i]:item_v[i+1]]`` (its local frame, scaled) and
    triangles ``tris[item_t[i]:item_t[i+1]]`` (indices into its own vertices); ``R[i]`` (3, 3),
    ``t[i]`` (3,) take its local frame to the camera frame (x right, y down, z forward);
    ``centre[i]``, ``radius[i]`` bound it (local frame). A camera point projects to sample
    coordinates ``x = fx X/Z + cx``, ``y = fy Y/Z + cy``, sample ``(col, row)`` centred at
    ``(col, row)``. Returns float32 (H // k, W // k, 3): each pixel the mean of its k x k samples.
    """
    img = np.empty((H, W, 3), np.uint8)
    for j in range(H):
        for i in range(W):
            for c in range(3):
                img[j, i, c] = background[c]
    zbuf = np.full((H, W), -np.inf)
    # the sample grid's frustum in normalised coordinates, for the bounding-sphere test
    xl, xr = (-0.5 - cx) / fx, (W - 0.5 - cx) / fx
    yt, yb = (-0.5 - cy) / fy, (H - 0.5 - cy) / fy
    nl, nr = math.sqrt(1 + xl * xl), math.sqrt(1 + xr * xr)
    nt, nb = math.sqrt(1 + yt * yt), math.sqrt(1 + yb * yb)
    for it in range(item_v.shape[0] - 1):
        Rm = R[it]
        tv = t[it]
        Cx = Rm[0, 0] * centre[it, 0] + Rm[0, 1] * centre[it, 1] + Rm[0, 2] * centre[it, 2] + tv[0]
        Cy = Rm[1, 0] * centre[it, 0] + Rm[1, 1] * centre[it, 1] + Rm[1, 2] * centre[it, 2] + tv[1]
        Cz = Rm[2, 0] * centre[it, 0] + Rm[2, 1] * centre[it, 1] + Rm[2, 2] * centre[it, 2] + tv[2]
        r = radius[it]
        if (Cz < near - r or (Cx - xl * Cz) / nl < -r or (xr * Cz - Cx) / nr < -r
                or (Cy - yt * Cz) / nt < -r or (yb * Cz - Cy) / nb < -r):
            continue
        v0, v1 = item_v[it], item_v[it + 1]
        n = v1 - v0
        scr = np.empty((n, 3))  # per vertex: sample x, y and 1/Z (-1: before the near plane)
        for a in range(n):
            p = verts[v0 + a]
            X = Rm[0, 0] * p[0] + Rm[0, 1] * p[1] + Rm[0, 2] * p[2] + tv[0]
            Y = Rm[1, 0] * p[0] + Rm[1, 1] * p[1] + Rm[1, 2] * p[2] + tv[1]
            Z = Rm[2, 0] * p[0] + Rm[2, 1] * p[1] + Rm[2, 2] * p[2] + tv[2]
            if Z < near:
                scr[a, 0] = scr[a, 1] = 0.0
                scr[a, 2] = -1.0
            else:
                q = 1.0 / Z
                scr[a, 0] = fx * X * q + cx
                scr[a, 1] = fy * Y * q + cy
                scr[a, 2] = q
        cr, cg, cb = colour[it, 0], colour[it, 1], colour[it, 2]
        for f in range(item_t[it], item_t[it + 1]):
            # unsigned indices: numba checks a signed index for wraparound at every gather
            a, b, c = np.uintp(tris[f, 0]), np.uintp(tris[f, 1]), np.uintp(tris[f, 2])
            Ax, Ay, za = scr[a, 0], scr[a, 1], scr[a, 2]
            Bx, By, zb = scr[b, 0], scr[b, 1], scr[b, 2]
            Qx, Qy, zc = scr[c, 0], scr[c, 1], scr[c, 2]
            if za < 0 or zb < 0 or zc < 0:
                continue
            # TinyRenderer's barycentric(): u = (C-A, B-A, A-P)_x cross (C-A, B-A, A-P)_y; first,
            # as it rejects half of a closed mesh with two products
            uz = (Qx - Ax) * (By - Ay) - (Bx - Ax) * (Qy - Ay)
            if uz <= 1e-2:
                continue  # a back face, or degenerate
            xmin = max(0.0, min(Ax, min(Bx, Qx)))
            xmax = min(W - 1.0, max(Ax, max(Bx, Qx)))
            ymin = max(0.0, min(Ay, min(By, Qy)))
            ymax = min(H - 1.0, max(Ay, max(By, Qy)))
            # off the window, or no sample centre (integer x and y) in its box widened by 1e-3
            # sample: it covers none (most of the ring's triangles are smaller than a sample at
            # k = 1).
            if (xmax < xmin or ymax < ymin or math.floor(xmax + 1e-3) < xmin - 1e-3
                    or math.floor(ymax + 1e-3) < ymin - 1e-3):
                continue
            inv = 1.0 / uz
            i0, i1 = int(xmin), int(math.floor(xmax))
            # the barycentric coordinates along a row: w_i = p_i + q_i x; the row's span where
            # all are >= 0, widened by a sample (each sample is still tested exactly, so the
            # span's ends may be computed with the reciprocals of q_i, a few 1e-13 off)
            q1 = -(Qy - Ay) * inv
            q2 = (By - Ay) * inv
            q3 = -q1 - q2
            r1 = 1.0 / q1 if q1 != 0 else 0.0
            r2 = 1.0 / q2 if q2 != 0 else 0.0
            r3 = 1.0 / q3 if q3 != 0 else 0.0
            for py in range(int(ymin), int(math.floor(ymax)) + 1):
                dy = Ay - py
                p1 = (Ax * (Qy - Ay) - (Qx - Ax) * dy) * inv
                p2 = ((Bx - Ax) * dy - Ax * (By - Ay)) * inv
                lo, hi = float(i0), float(i1)
                for pq in ((p1, q1, r1), (p2, q2, r2), (1.0 - p1 - p2, q3, r3)):
                    pp, qq, rr = pq
                    if qq > 0:
                        lo = max(lo, -pp * rr - 1.0)
                    elif qq < 0:
                        hi = min(hi, -pp * rr + 1.0)
                    elif pp < -1e-12:
                        hi = lo - 1.0
                if hi < lo:
                    continue
                for px in range(int(math.ceil(lo)), int(math.floor(hi)) + 1):
                    dx = Ax - px
                    ux = (Bx - Ax) * dy - dx * (By - Ay)
                    uy = dx * (Qy - Ay) - (Qx - Ax) * dy
                    w1 = uy * inv
                    w2 = ux * inv
                    w0 = 1.0 - (ux + uy) * inv
                    if w0 < 0 or w1 < 0 or w2 < 0:
                        continue
                    z = w0 * za + w1 * zb + w2 * zc
                    if zbuf[py, px] > z:
                        continue
                    zbuf[py, px] = z
                    img[py, px, 0] = cr
                    img[py, px, 1] = cg
                    img[py, px, 2] = cb
    h, w = H // k, W // k
    out = np.empty((h, w, 3), np.float32)
    scale = np.float32(k * k)
    for j in range(h):
        for i in range(w):
            for c in range(3):
                s = 0
                for dj in range(k):
                    for di in range(k):
                        s += img[j * k + dj, i * k + di, c]
                out[j, i, c] = np.float32(s) / scale
    return out


_MESHES: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def _mesh(kind: int, dims, filename: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Local vertices (scaled) and triangles of one PyBullet visual shape."""
    if kind == 3:  # GEOM_BOX: dims are the full extents
        return box_mesh(dims)
    if kind != 5:  # GEOM_MESH
        raise NotImplementedError(f"compiled windows draw meshes and boxes, not geometry type {kind}")
    name = filename.decode()
    if name not in _MESHES:
        _MESHES[name] = load_obj(name)
    v, f = _MESHES[name]
    return v * np.asarray(dims, dtype=float), f


class CompiledWindows:
    """The window renderer of a :class:`lvs.plant.sim.HandEyeSim`: ``(side, u0, v0, w, h, k)`` ->
    float32 (h, w, 3), what ``render_window`` returns, drawn by :func:`rasterise_window`.

    Parameters
    ----------
    sim : HandEyeSim
        Its bodies (arm, head, target, added objects) and their poses are read at each call.
    """

    def __init__(self, sim) -> None:
        self.sim = sim
        self._key = None
        self._scene = None
        # read the meshes and load the compiled kernel now, not in the first period a paced
        # loop times (docs/decisions.md, Plant)
        self._render("left", 0, 0, 1, 1, 1)

    def _bodies(self) -> tuple:
        """The drawn bodies, with the visual data of the added ones: PyBullet reuses the id of a
        removed body, so an id alone does not tell an occluder from the distractor after it."""
        s = self.sim
        target = () if s._target_body is None else (s._target_body,)
        extra = tuple((b, s._p.getVisualShapeData(b)) for b in sorted(s._extra_bodies))
        return (s._arm, s._head, *target, *extra)

    def _build(self, bodies: tuple) -> None:
        """Read every visual shape of ``bodies`` once: meshes, local frames, colours."""
        p = self.sim._p
        verts, tris, item_v, item_t, centre, radius, colour, links = [], [], [0], [0], [], [], [], []
        for body in bodies:
            if isinstance(body, tuple):
                body = body[0]
            for d in p.getVisualShapeData(body):
                _, link, kind, dims, fname, lpos, lorn, rgba = d[:8]
                v, f = _mesh(kind, dims, fname)
                L = np.array(p.getMatrixFromQuaternion(lorn)).reshape(3, 3)
                v = v @ L.T + np.array(lpos)  # into the link (or base) frame
                verts.append(v)
                tris.append(f)
                item_v.append(item_v[-1] + len(v))
                item_t.append(item_t[-1] + len(f))
                lo, hi = v.min(axis=0), v.max(axis=0)
                centre.append((lo + hi) / 2)
                radius.append(float(np.linalg.norm(hi - lo)) / 2 * 1.001 + 1e-6)
                colour.append([int(round(255 * x)) for x in rgba[:3]])
                links.append((body, link))
        self._scene = dict(
            verts=np.ascontiguousarray(np.concatenate(verts)),
            tris=np.ascontiguousarray(np.concatenate(tris)),
            item_v=np.array(item_v, dtype=np.int64), item_t=np.array(item_t, dtype=np.int64),
            centre=np.array(centre), radius=np.array(radius), colour=np.array(colour, dtype=np.uint8))
        self._links = links
        self._key = bodies

    def _poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (n, 3, 3) and translation (n, 3) of each item's frame in Sigma_0."""
        s = self.sim
        Rs, ts = [], []
        for body, link in self._links:
            if link >= 0:
                M = s._link_pose(body, link)
            else:
                pos, orn = s._p.getBasePositionAndOrientation(body)
                M = np.eye(4)
                M[:3, :3] = SIGMA_TO_WORLD.T @ np.array(s._p.getMatrixFromQuaternion(orn)).reshape(3, 3)
                M[:3, 3] = world_to_sigma(pos)
            Rs.append(M[:3, :3])
            ts.append(M[:3, 3])
        return np.array(Rs), np.array(ts)

    def _render(self, side: str, u_first: int, v_first: int, w: int, h: int, k: int) -> np.ndarray:
        bodies = self._bodies()
        if bodies != self._key:
            self._build(bodies)
        s = self.sim
        Rs, ts = s._cached("raster poses", self._poses)
        Mc = s._link_pose(s._head, s._camera_link(side))
        Rc, tc = Mc[:3, :3], Mc[:3, 3]
        R = np.ascontiguousarray(Rc.T @ Rs)              # camera <- item
        t = np.ascontiguousarray((ts - tc) @ Rc)
        c = s.camera
        # sample (col, row) of the k w x k h grid is centred at image pixel
        # (u_first - 1/2 + (col + 1/2)/k, v_first - 1/2 + (row + 1/2)/k)
        fx, fy = k * c.px, k * c.py
        cx = (c.u0 - u_first + 0.5) * k - 0.5
        cy = (c.v0 - v_first + 0.5) * k - 0.5
        sc = self._scene
        return rasterise_window(sc["verts"], sc["tris"], sc["item_v"], sc["item_t"], sc["centre"],
                                sc["radius"], sc["colour"], R, t, fx, fy, cx, cy, k * w, k * h, k,
                                np.array(s.background_rgb, dtype=np.uint8), NEAR)

    #: ``(side, u0, v0, w, h, k)`` -> the window, counted in :data:`lvs.plant.interface.RENDER_CLOCK`
    __call__ = clocked(_render)
