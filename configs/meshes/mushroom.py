#!/usr/bin/env python3
"""Writes mushroom.ply: a closed, outward-wound tumor mesh with an undercut (a mushroom).

A solid of revolution about z of the profile (r, z) in mm: a stem of radius 3 from z = -1
(embedded 1 mm in the muscle) to z = 9, under a cap of radius 9 from z = 9 to z = 11. Under
the cap's overhang (3 < r < 9, 0 < z < 9) there is tissue, not tumor: the upper envelope
(what the ground truth keeps) is a 9 mm disk at 11 mm, the body itself is not. Units: mm (load
it with scale = 0.001). Run from this directory: `python3 mushroom.py`.
"""
import math

# From the bottom centre, outward, up, inward to the top centre (counter-clockwise in (r, z)).
PROFILE = [(0.0, -1.0), (3.0, -1.0), (3.0, 9.0), (9.0, 9.0), (9.0, 11.0), (0.0, 11.0)]
SECTORS = 96


def main():
    inner = PROFILE[1:-1]
    verts = [(0.0, 0.0, PROFILE[0][1])]
    ring = {}
    for k, (r, z) in enumerate(inner):
        for j in range(SECTORS):
            t = 2.0 * math.pi * j / SECTORS
            ring[k, j] = len(verts)
            verts.append((r * math.cos(t), r * math.sin(t), z))
    top = len(verts)
    verts.append((0.0, 0.0, PROFILE[-1][1]))
    nxt = lambda j: (j + 1) % SECTORS
    faces = []
    for j in range(SECTORS):  # bottom: normals down
        faces.append((0, ring[0, nxt(j)], ring[0, j]))
    for k in range(len(inner) - 1):  # bands: normals (dz, -dr), outward
        for j in range(SECTORS):
            a, b = ring[k, j], ring[k, nxt(j)]
            c, d = ring[k + 1, j], ring[k + 1, nxt(j)]
            faces += [(a, b, d), (a, d, c)]
    last = len(inner) - 1
    for j in range(SECTORS):  # top: normals up
        faces.append((top, ring[last, j], ring[last, nxt(j)]))

    with open("mushroom.ply", "w") as f:
        f.write("ply\nformat ascii 1.0\n")
        f.write("comment mushroom.py: closed tumor with an undercut, mm\n")
        f.write(f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n")
        f.write(f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
        for v in verts:
            f.write("%.5f %.5f %.5f\n" % v)
        for a, b, c in faces:
            f.write(f"3 {a} {b} {c}\n")


if __name__ == "__main__":
    main()
