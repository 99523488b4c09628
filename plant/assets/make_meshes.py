"""Write the marker and arm meshes of the hand-eye system as OBJ files (run once; output committed).

    python plant/assets/make_meshes.py

Deterministic: running it again rewrites byte-identical files.

- ``icosphere3.obj``: unit sphere, a level-3 subdivided icosahedron (642 vertices, 1280 faces),
  vertices on the sphere. Scaled to the hand marker radius at load time. PyBullet's GEOM_SPHERE is
  a coarse polyhedron, and a UV sphere has tiny triangles at its poles that TinyRenderer drops; an
  icosphere's faces are all about the same size.
- ``torus.obj``: the target ring, ring radius 20 mm, tube radius 3.5 mm [m], axis (normal) along +z,
  96 x 16 quads of roughly equal size (1.3 x 1.4 mm).
- ``taper.obj``: a truncated cone along +x from x = 0 (radius 14 mm) to x = 1 (radius 4 mm), 24
  sides, closed; the forearm, scaled along x to its drawn length at load time.
- ``rod.obj``: a cylinder along +x from x = 0 to x = 1, radius 18 mm, 32 sides, closed; the
  upper arm, scaled along x to its length.

The sides of ``taper.obj`` and ``rod.obj`` are cut into :data:`SEGMENTS` rings along x (the
surface is the same: the cut rings lie on the straight sides). TinyRenderer tests every pixel of
a triangle's bounding box, and a side triangle spanning the whole arm has the bounding box of the
arm on the image; a cut one has the box of one segment (docs/decisions.md, Plant). Faces are
wound counter-clockwise seen from outside: TinyRenderer culls back faces, and a side wound
inwards would show the far wall, so that a rod seen from behind its cap would vanish.

Each vertex carries its outward normal (``vn``) so the lit option shades smoothly.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TORUS_RING_RADIUS = 0.020
TORUS_TUBE_RADIUS = 0.0035
TAPER_RADII = (0.014, 0.004)
ROD_RADIUS = 0.018          # must match lvs.plant.scene.UPPER_ARM_RADIUS
SEGMENTS = 12               # rings along the taper and the rod


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: vertices (n, 3) on the unit sphere, faces (m, 3) counter-clockwise outside."""
    t = (1 + math.sqrt(5)) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
         (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(level):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int, cache: dict[tuple[int, int], int] = cache) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts), np.array(faces)


def torus(R: float, r: float, n_major: int, n_minor: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torus about +z: vertices, normals, triangle faces."""
    verts, norms, faces = [], [], []
    for i in range(n_major):
        phi = 2 * math.pi * i / n_major
        c = np.array([math.cos(phi), math.sin(phi), 0.0])
        for k in range(n_minor):
            psi = 2 * math.pi * k / n_minor
            n = math.cos(psi) * c + math.sin(psi) * np.array([0, 0, 1.0])
            verts.append(R * c + r * n)
            norms.append(n)
    for i in range(n_major):
        for k in range(n_minor):
            a = i * n_minor + k
            b = ((i + 1) % n_major) * n_minor + k
            c = ((i + 1) % n_major) * n_minor + (k + 1) % n_minor
            d = i * n_minor + (k + 1) % n_minor
            faces += [(a, b, c), (a, c, d)]
    return np.array(verts), np.array(norms), np.array(faces)


def taper(r0: float, r1: float, sides: int, segments: int = 1
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed truncated cone along +x, unit length, its side cut into ``segments`` rings:
    vertices, normals, faces (caps flat-shaded)."""
    verts, norms, faces = [], [], []
    slope = (r0 - r1)  # dr over unit length, for the side normal
    for s in range(segments + 1):
        x = s / segments
        r = r0 + (r1 - r0) * x
        for k in range(sides):
            a = 2 * math.pi * k / sides
            verts.append((x, r * math.cos(a), r * math.sin(a)))
            n = np.array([slope, math.cos(a), math.sin(a)])
            norms.append(n / np.linalg.norm(n))
    for s in range(segments):
        lo, hi = s * sides, (s + 1) * sides
        for k in range(sides):
            a, b = k, (k + 1) % sides
            faces += [(lo + a, lo + b, hi + b), (lo + a, hi + b, hi + a)]  # outward
    for x, sign in ((0.0, -1.0), (1.0, 1.0)):     # caps: a centre vertex each
        r = r0 if x == 0 else r1
        centre = len(verts)
        verts.append((x, 0.0, 0.0))
        norms.append((sign, 0.0, 0.0))
        ring = []
        for k in range(sides):
            a = 2 * math.pi * k / sides
            verts.append((x, r * math.cos(a), r * math.sin(a)))
            norms.append((sign, 0.0, 0.0))
            ring.append(len(verts) - 1)
        for k in range(sides):
            a, b = ring[k], ring[(k + 1) % sides]
            faces.append((centre, b, a) if sign < 0 else (centre, a, b))
    return np.array(verts, float), np.array(norms, float), np.array(faces)


def write_obj(path: Path, verts: np.ndarray, norms: np.ndarray, faces: np.ndarray, comment: str) -> None:
    lines = [f"# {comment}", "# written by plant/assets/make_meshes.py"]
    lines += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in verts]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in norms]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    v, f = icosphere(3)
    write_obj(HERE / "icosphere3.obj", v, v, f, "unit sphere, level-3 subdivided icosahedron")
    v, n, f = torus(TORUS_RING_RADIUS, TORUS_TUBE_RADIUS, 96, 16)
    write_obj(HERE / "torus.obj", v, n, f,
              f"torus about +z, ring radius {TORUS_RING_RADIUS} m, tube radius {TORUS_TUBE_RADIUS} m")
    v, n, f = taper(*TAPER_RADII, 24, SEGMENTS)
    write_obj(HERE / "taper.obj", v, n, f,
              f"truncated cone along +x, length 1, radii {TAPER_RADII[0]} m -> {TAPER_RADII[1]} m, "
              f"{SEGMENTS} segments")
    v, n, f = taper(ROD_RADIUS, ROD_RADIUS, 32, SEGMENTS)
    write_obj(HERE / "rod.obj", v, n, f,
              f"cylinder along +x, length 1, radius {ROD_RADIUS} m, {SEGMENTS} segments")


if __name__ == "__main__":
    main()
