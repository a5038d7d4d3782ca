#!/usr/bin/env python3
"""Writes peanut.ply: a closed, outward-wound tumor mesh that is not convex (a peanut in plan).

Plan outline r(t) = R (1 + A cos 2t), R = 11 mm, A = 0.35: concave at t = ±90° (the waist,
6.5 mm from the centre, against 14.9 mm at the lobes), since r² + 2r'² - r r'' < 0 there for
A > 0.2. Over it a dome h = H sqrt(1 - (rho / r(t))²), H = 7 mm, down to z = 0 at the rim (the
muscle top); walls and a flat bottom 2 mm below close it (embedded in the muscle). Units: mm
(load it with scale = 0.001). Run from this directory: `python3 peanut.py`.
"""
import math

R, A, H, DEPTH = 11.0, 0.35, 7.0, 2.0
RINGS, SECTORS = 24, 96


def outline(t):
    return R * (1.0 + A * math.cos(2.0 * t))


def main():
    verts = [(0.0, 0.0, H)]  # apex
    ring = {}
    for k in range(1, RINGS + 1):
        s = k / RINGS
        h = H * math.sqrt(max(0.0, 1.0 - s * s))
        for j in range(SECTORS):
            t = 2.0 * math.pi * j / SECTORS
            r = s * outline(t)
            ring[k, j] = len(verts)
            verts.append((r * math.cos(t), r * math.sin(t), h))
    bottom = {}
    for j in range(SECTORS):
        t = 2.0 * math.pi * j / SECTORS
        r = outline(t)
        bottom[j] = len(verts)
        verts.append((r * math.cos(t), r * math.sin(t), -DEPTH))
    centre = len(verts)
    verts.append((0.0, 0.0, -DEPTH))

    faces = []
    nxt = lambda j: (j + 1) % SECTORS
    for j in range(SECTORS):  # top: counter-clockwise seen from above (normals up/out)
        faces.append((0, ring[1, j], ring[1, nxt(j)]))
    for k in range(1, RINGS):
        for j in range(SECTORS):
            a, b = ring[k, j], ring[k, nxt(j)]
            c, d = ring[k + 1, j], ring[k + 1, nxt(j)]
            faces += [(a, c, d), (a, d, b)]
    for j in range(SECTORS):  # walls, outward
        a, b = ring[RINGS, j], ring[RINGS, nxt(j)]
        c, d = bottom[j], bottom[nxt(j)]
        faces += [(a, c, d), (a, d, b)]
    for j in range(SECTORS):  # bottom: clockwise seen from above (normals down)
        faces.append((centre, bottom[nxt(j)], bottom[j]))

    with open("peanut.ply", "w") as f:
        f.write("ply\nformat ascii 1.0\n")
        f.write("comment peanut.py: closed non-convex tumor, mm\n")
        f.write(f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n")
        f.write(f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
        for v in verts:
            f.write("%.5f %.5f %.5f\n" % v)
        for a, b, c in faces:
            f.write(f"3 {a} {b} {c}\n")


if __name__ == "__main__":
    main()
