"""FE check of the "continuum" model's effective thickness over a rigid spherical inclusion.

The tip of indent.py (rigid frictionless sphere, R = 2.5 mm) indents, on the axis, the layered
column (skin 0-4 mm 40 kPa, fat 4-19 mm 15 kPa, muscle 19-29 mm 80 kPa, rigid base at 29 mm)
that contains a rigid bonded sphere of radius 10 mm centred on the axis 19 mm below the skin
(apex 9 mm below the skin; it touches the base at its bottom). In the axisymmetric (r, z)
half-plane the sphere is a half-disk hole whose boundary nodes are fixed (u = 0).

The same curves are computed for the tissue over flat rigid plates at depths 9, 12, 15, 18 and
29 mm (indent.py's `layers(h)` stacks), on meshes from the same generator, so that the
curves differ only by the geometry below. The "felt depth" of the dome apex is the plate depth
whose curve goes through the sphere's point, interpolated in the plate depth (see `felt`).

Formulation: exactly indent.py's (finite-strain compressible neo-Hookean, nu = 0.49, penalty
frictionless contact, Newton with line search, load stepping); its `Model` methods are reused.
Only the mesh differs: the tensor-product Q2 quads of indent.py cannot carry a curved hole, so
this file triangulates (scipy Delaunay) a graded tensor point cloud with the points inside the
sphere (or too close to it) removed and a ring of points on the sphere added, and uses
quadratic triangles (ElementTriP2, 6-point quadrature). Every layer interface is a row of
points; the material of a triangle is the layer of its centroid.

"sphere" is the full rigid sphere; "dome" only its upper half (the simulator's hemisphere on
the muscle top, muscle below its flat face, which is fixed too).

CLI:
  inclusion.py case --geom sphere|dome|plate [--depth H] --mesh coarse|fine --out FILE.json
                    [--targets MM,MM,...] [--resume]
      one curve; the curve so far and the state are saved after every step (FILE.json and
      FILE.json.npy), and --resume continues from them (runs of a few minutes each)
  inclusion.py q2 --depth H --out FILE.json          (indent.py's own Q2 mesh, plates only)
  inclusion.py report FILE.json ...                   (felt depth from saved curves)
A coarse `case` takes 40-90 s on one core, a fine one about 3 min to delta = 3 mm.
Results: docs/fem-inclusion.md.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import skfem
from scipy.spatial import Delaunay

sys.path.insert(0, str(Path(__file__).resolve().parent))
import indent  # noqa: E402  (the reference formulation)

SPHERE_RADIUS = 10e-3  # m
SPHERE_CENTRE = 19e-3  # m below the skin (apex at 9 mm)
COLUMN = indent.SKIN + indent.FAT + indent.MUSCLE  # 29 mm, the base plate
PLATES = (9e-3, 12e-3, 15e-3, 18e-3, 29e-3)
TARGETS = np.array([0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]) * 1e-3  # m
MESHES = {  # h_min at the tip, h_max elsewhere (m); growth 1.15 per element as in indent.py
    "coarse": dict(h_min=0.25e-3, h_max=1.5e-3),
    "fine": dict(h_min=0.17e-3, h_max=1.0e-3),
}
RADIUS = 40e-3  # m, the disk radius (rollers), as indent.py's default


def set_sphere(radius, centre):
    """Set the rigid sphere (radius and centre depth below the skin, m) for the next mesh."""
    global SPHERE_RADIUS, SPHERE_CENTRE
    if not (0 < radius and radius < centre and centre + radius <= COLUMN + 1e-12):
        raise SystemExit(f"sphere radius {radius} m centred {centre} m deep does not fit "
                         f"between the skin and the base plate ({COLUMN} m)")
    SPHERE_RADIUS, SPHERE_CENTRE = radius, centre


def points_1d(length, h_min, fine, growth, h_max, breaks):
    return indent.graded(length, h_min, fine, growth, h_max, breaks=breaks)


def in_body(x, y, body, tol=0.0):
    """Whether (r, z) points lie inside the rigid body grown by `tol`: "sphere" the full
    sphere, "dome" its upper half (the hemisphere on the muscle top, muscle below it)."""
    dist = np.hypot(x, y + SPHERE_CENTRE) - SPHERE_RADIUS
    if body == "dome":
        return (dist < tol) & (y > -SPHERE_CENTRE - tol)
    return dist < tol


def build_mesh(depth, sphere, h_min, h_max, radius=RADIUS, growth=1.15):
    """A MeshTri of the column [0, radius] x [-depth, 0] (minus the body's section if
    `sphere` is "sphere" or "dome", see `in_body`) and the per-triangle Young's modulus."""
    tip = indent.TIP_RADIUS
    stack = indent.layers(depth)
    r = points_1d(radius, h_min, 1.6 * tip, growth, h_max, ())
    z = points_1d(depth, h_min, min(depth, 1.6 * tip), growth, h_max,
                  [b for _, b, _ in stack[:-1]])
    rr, zz = np.meshgrid(r, z, indexing="ij")
    pts = np.array([rr.ravel(), -zz.ravel()])
    if sphere:
        # Local grid spacing at each point (the larger of the two directions).
        dr = np.interp(pts[0], r[1:], np.diff(r))
        dz = np.interp(-pts[1], z[1:], np.diff(z))
        spacing = np.maximum(dr, dz)
        dist = np.hypot(pts[0], pts[1] + SPHERE_CENTRE) - SPHERE_RADIUS
        keep = dist > 0.5 * spacing
        if sphere == "dome":  # keep the muscle below the flat face (z = -19 mm is a grid row)
            keep |= pts[1] < -SPHERE_CENTRE + 1e-12
        # Keep the base row (it touches the sphere only at the axis).
        pts = pts[:, keep]
        # Points on the sphere: angle from the downward axis, spacing matching the grid there.
        ang, out = [0.0], []
        while ang[-1] < np.pi:
            a = ang[-1]
            x, y = SPHERE_RADIUS * np.sin(a), -SPHERE_CENTRE - SPHERE_RADIUS * np.cos(a)
            h = max(np.interp(x, r[1:], np.diff(r)), np.interp(-y, z[1:], np.diff(z)))
            ang.append(a + min(h, h_max) / SPHERE_RADIUS)
        ang = np.linspace(0.0, np.pi, max(8, len(ang) - 1) + 1)
        if sphere == "dome":
            ang = ang[ang >= np.pi / 2 - 1e-12]
            ang = np.concatenate([[np.pi / 2], ang]) if ang[0] > np.pi / 2 + 1e-12 else ang
        ring = np.array([SPHERE_RADIUS * np.sin(ang), -SPHERE_CENTRE - SPHERE_RADIUS * np.cos(ang)])
        ring[0, [0, -1]] = 0.0
        # Drop base points too close to the ring near the contact point (0, -29 mm).
        d = np.min(np.hypot(pts[0][:, None] - ring[0][None], pts[1][:, None] - ring[1][None]),
                   axis=1)
        pts = pts[:, d > 0.3 * h_min]
        pts = np.concatenate([pts, ring], axis=1)
    tri = Delaunay(pts.T).simplices.T
    cent = pts[:, tri].mean(axis=1)
    if sphere:
        inside = in_body(cent[0], cent[1], sphere)
        # Also triangles with all three vertices on the ring (chords of the hole).
        on = np.abs(np.hypot(pts[0], pts[1] + SPHERE_CENTRE) - SPHERE_RADIUS) < 1e-9
        if sphere == "dome":
            on |= (np.abs(pts[1] + SPHERE_CENTRE) < 1e-12) & (pts[0] < SPHERE_RADIUS + 1e-12)
        inside |= on[tri].all(axis=0) & in_body(cent[0], cent[1], sphere, 1e-9)
        tri = tri[:, ~inside]
        used = np.unique(tri)
        remap = -np.ones(pts.shape[1], dtype=np.int64)
        remap[used] = np.arange(len(used))
        pts, tri = pts[:, used], remap[tri]
    # Drop degenerate (zero-area) triangles Delaunay may leave on collinear boundary points.
    a = pts[:, tri]
    area = 0.5 * ((a[0, 1] - a[0, 0]) * (a[1, 2] - a[1, 0])
                  - (a[0, 2] - a[0, 0]) * (a[1, 1] - a[1, 0]))
    tri = tri[:, np.abs(area) > 1e-14]
    mesh = skfem.MeshTri(pts, tri)
    cent = -mesh.p[1, mesh.t].mean(axis=0)
    e_mod = np.zeros(mesh.t.shape[1])
    for top, bottom, e in stack:
        e_mod[(cent >= top) & (cent <= bottom)] = e
    return mesh, e_mod


class TriModel(indent.Model):
    """indent.Model on an arbitrary MeshTri with P2 triangles: only the set-up differs; the
    kinematics, material, contact, Newton solver and load stepping are indent.Model's."""

    def __init__(self, depth, sphere, h_min, h_max, radius=RADIUS, nu=indent.POISSON):
        self.tip = indent.TIP_RADIUS
        self.depth = depth
        self.h_min = h_min
        self.mesh, e_mod = build_mesh(depth, sphere, h_min, h_max, radius)
        self.operators(skfem.ElementTriP2(), e_mod, nu)
        b = self.basis

        loc = b.doflocs
        bottom = np.nonzero(np.isclose(loc[1], -depth, atol=1e-12, rtol=0))[0]
        held = bottom
        if sphere:
            # Boundary facets with both end points on the sphere: all their dofs fixed.
            bf = self.mesh.boundary_facets()
            ends = self.mesh.p[:, self.mesh.facets[:, bf]]  # (2, 2, F)
            on = np.abs(np.hypot(ends[0], ends[1] + SPHERE_CENTRE) - SPHERE_RADIUS) < 1e-9
            if sphere == "dome":
                on &= ends[1] > -SPHERE_CENTRE - 1e-12
                on |= (np.abs(ends[1] + SPHERE_CENTRE) < 1e-12) & (ends[0] < SPHERE_RADIUS + 1e-12)
            sf = bf[on.all(axis=0)]
            held = np.unique(np.concatenate([bottom, b.get_dofs(sf).all()]))
            self.sphere_facets = sf
        axis = np.nonzero(np.isclose(loc[0], 0.0, atol=1e-12, rtol=0))[0]
        side = np.nonzero(np.isclose(loc[0], radius, atol=1e-12, rtol=0))[0]
        fixed = np.unique(np.concatenate([2 * held, 2 * held + 1, 2 * axis, 2 * side]))
        self.bottom_z = 2 * held + 1  # reaction() then sums base + sphere
        self.free = np.setdiff1d(np.arange(2 * self.n_nodes), fixed)
        self.u = np.zeros(2 * self.n_nodes)

        self.sparsity()

    def quality(self):
        """Smallest triangle angle (degrees) of the mesh."""
        p = self.mesh.p[:, self.mesh.t]
        ang = []
        for i in range(3):
            a, b, c = p[:, i], p[:, (i + 1) % 3], p[:, (i + 2) % 3]
            u, v = b - a, c - a
            cos = np.sum(u * v, axis=0) / (np.linalg.norm(u, axis=0) * np.linalg.norm(v, axis=0))
            ang.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
        return float(np.min(ang))


def run(model, label, max_force, targets=TARGETS, save=None, resume=None):
    """The curve at `targets`; `save(points, seconds)` is called after every converged step
    (so a run stopped by a time limit keeps what it reached). `resume` = (points so far,
    seconds so far): continue from `model.u`, the state at the last of those points."""
    start = time.time()
    pts = [] if resume is None else [tuple(x) for x in resume[0]]
    spent = 0.0 if resume is None else resume[1]

    def log(d, f, m):
        pts.append((d, f))
        print(f"  {label}  delta={d * 1e3:5.2f} mm  F={f:8.5f} N  "
              f"held={m.reaction():8.5f} N  pen={m.penetration(d) * 1e6:5.2f} um  "
              f"({time.time() - start:.0f} s)", flush=True)
        if save:
            save(pts, spent + time.time() - start)

    if resume is None:
        model.indent(targets, max_force=max_force, log=log)
    else:
        last = pts[-1][0]
        model.indent([t for t in targets if t > last + 1e-12], max_force=max_force, log=log,
                     start=last)
    return pts, spent + time.time() - start


def felt(sphere, plates):
    """Felt depth at each indentation: the plate depth h with F_h(delta) = F_sphere(delta),
    interpolated linearly in log F against 1/h between the two bracketing plates.
    `sphere` {delta: F}, `plates` {h: {delta: F}}. Returns {delta: (h or None, bracket)}."""
    out = {}
    hs = sorted(plates)
    for d, fs in sorted(sphere.items()):
        row = [(h, plates[h][d]) for h in hs if d in plates[h]]
        res = None
        for (h1, f1), (h2, f2) in zip(row, row[1:]):
            if (f1 - fs) * (f2 - fs) <= 0 and f1 != f2:
                t = (np.log(fs) - np.log(f1)) / (np.log(f2) - np.log(f1))
                inv = 1 / h1 + t * (1 / h2 - 1 / h1)
                res = (1 / inv, (h1, h2))
                break
        out[d] = res
    return out


def felt_quadratic(sphere, plates):
    """As `felt`, with log F a quadratic in 1/h through the three plates nearest the sphere's
    value (an estimate of the interpolation error). {delta: h or None}."""
    out = {}
    hs = sorted(plates)
    for d, fs in sorted(sphere.items()):
        row = [(h, plates[h][d]) for h in hs if d in plates[h]]
        if len(row) < 3:
            out[d] = None
            continue
        x = np.array([1 / h for h, _ in row])
        y = np.log([f for _, f in row])
        k = int(np.argmin(np.abs(y - np.log(fs))))
        k = min(max(k - 1, 0), len(row) - 3)
        c = np.polyfit(x[k:k + 3], y[k:k + 3], 2)
        roots = np.roots(c - np.array([0, 0, np.log(fs)]))
        lo, hi = min(x[k:k + 3]), max(x[k:k + 3])
        ok = [rt.real for rt in roots if abs(rt.imag) < 1e-12
              and lo - 0.2 * (hi - lo) <= rt.real <= hi + 0.2 * (hi - lo)]
        out[d] = 1 / ok[0] if ok else None
    return out


def depth_at_force(curve, force):
    """Indentation at `force` on a curve {delta: F} (log-log linear between the points)."""
    d = np.array(sorted(curve))
    f = np.array([curve[k] for k in d])
    if not f[0] <= force <= f[-1]:
        return None
    return float(np.exp(np.interp(np.log(force), np.log(f), np.log(d))))


def felt_at_force(sphere, plates, forces):
    """Felt depth at fixed force: the plate depth whose indentation at F equals the sphere's,
    linear in 1/h between the bracketing plates. {F: (delta_sphere, h) or None}."""
    out = {}
    hs = sorted(plates)
    for force in forces:
        ds = depth_at_force(sphere, force)
        row = [(h, depth_at_force(plates[h], force)) for h in hs]
        row = [(h, d) for h, d in row if d is not None]
        res = None
        if ds is not None:
            for (h1, d1), (h2, d2) in zip(row, row[1:]):
                if (d1 - ds) * (d2 - ds) <= 0 and d1 != d2:
                    t = (ds - d1) / (d2 - d1)
                    res = (ds, 1 / (1 / h1 + t * (1 / h2 - 1 / h1)))
                    break
        out[force] = res
    return out


def load(paths):
    data = [json.loads(Path(p).read_text()) for p in paths]
    return data


def report(paths):
    data = load(paths)
    by = {}
    for c in data:
        key = (c["geom"], round(c["depth"] * 1e3, 3), round(c.get("sphere_radius", 0) * 1e3, 3),
               round(c.get("sphere_centre", 0) * 1e3, 3))
        by.setdefault((c["kind"], c["mesh"]), {})[key] = c
    for (kind, mesh), cases in sorted(by.items()):
        print(f"[{kind} / {mesh}]")
        for (_, h, _, _), c in sorted(cases.items()):
            s = "  ".join(f"{d * 1e3:.2f}:{f:.4f}" for d, f in c["curve"])
            print(f"  {c['geom']:6s} h={h:5.1f} mm  ({c['seconds']:.0f} s, "
                  f"{c['dofs']} dofs)  {s}")
    for mesh in ("coarse", "fine"):
        for geom in ("sphere", "dome"):
            sph = [c for c in data if c["geom"] == geom and c["mesh"] == mesh]
            plates = {c["depth"]: {round(d, 6): f for d, f in c["curve"]} for c in data
                      if c["geom"] == "plate" and c["mesh"] == mesh and c["kind"] == "tri"}
            if not plates:
                continue
            for case in sph:
                report_felt(geom, mesh, case, plates)


def report_felt(geom, mesh, case, plates):
    """Print the felt depth of one sphere or dome case against the plates of its mesh."""
    radius = case.get("sphere_radius", 10e-3)
    centre = case.get("sphere_centre", 19e-3)
    sphere = {round(d, 6): f for d, f in case["curve"]}
    hs = sorted(round(h * 1e3) for h in plates)
    print(f"felt depth of the {geom} apex (R {radius * 1e3:g} mm, centre "
          f"{centre * 1e3:g} mm, apex {(centre - radius) * 1e3:g} mm), mesh {mesh} "
          f"(plates {hs} mm):")
    for d, res in felt(sphere, plates).items():
        txt = "outside the plate range" if res is None else \
            f"{res[0] * 1e3:6.2f} mm (between {res[1][0] * 1e3:.0f} and " \
            f"{res[1][1] * 1e3:.0f})"
        q = felt_quadratic(sphere, plates)[d]
        qt = "" if q is None else f"; quadratic in 1/h: {q * 1e3:6.2f} mm"
        print(f"  delta={d * 1e3:5.2f} mm  F_{geom}={sphere[d]:.4f} N  felt {txt}{qt}")
    print(f"felt depth at fixed force, mesh {mesh}:")
    forces = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
    for force, res in felt_at_force(sphere, plates, forces).items():
        txt = "outside the range" if res is None else \
            f"delta_{geom}={res[0] * 1e3:5.3f} mm  felt {res[1] * 1e3:6.2f} mm"
        print(f"  F={force:4.2f} N  {txt}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("case")
    c.add_argument("--geom", choices=("sphere", "dome", "plate"), required=True)
    c.add_argument("--depth", type=float, default=COLUMN, help="plate depth (m)")
    c.add_argument("--mesh", choices=tuple(MESHES), default="coarse")
    c.add_argument("--sphere-radius", type=float, default=SPHERE_RADIUS,
                   help="radius of the rigid sphere (m), default 10 mm")
    c.add_argument("--sphere-centre", type=float, default=SPHERE_CENTRE,
                   help="depth of its centre below the skin (m), default 19 mm; the sphere "
                        "must lie above the base plate or touch it")
    c.add_argument("--max-force", type=float, default=1.0)
    c.add_argument("--out", required=True)
    c.add_argument("--targets", help="comma-separated indentations (mm), default " +
                   ",".join(f"{t * 1e3:g}" for t in TARGETS))
    c.add_argument("--resume", action="store_true",
                   help="continue the curve in --out from its saved state (--out + .npy)")
    q = sub.add_parser("q2")
    q.add_argument("--depth", type=float, required=True)
    q.add_argument("--h-min", type=float, default=0.25e-3)
    q.add_argument("--max-force", type=float, default=1.0)
    q.add_argument("--out", required=True)
    r = sub.add_parser("report")
    r.add_argument("files", nargs="+")
    args = ap.parse_args(argv)

    if args.cmd == "report":
        report(args.files)
        return 0
    if args.cmd == "case":
        set_sphere(args.sphere_radius, args.sphere_centre)
        depth = args.depth if args.geom == "plate" else COLUMN
        m = MESHES[args.mesh]
        t0 = time.time()
        model = TriModel(depth, None if args.geom == "plate" else args.geom, m["h_min"],
                         m["h_max"])
        print(f"{args.geom} h={depth * 1e3:.0f} mm mesh={args.mesh}: "
              f"{model.mesh.t.shape[1]} P2 triangles, {2 * model.n_nodes} dofs, "
              f"min angle {model.quality():.1f} deg ({time.time() - t0:.1f} s)", flush=True)
        targets = TARGETS if args.targets is None else \
            np.array([float(t) for t in args.targets.split(",")]) * 1e-3
        meta = dict(kind="tri", geom=args.geom, depth=depth, mesh=args.mesh, **m,
                    dofs=int(2 * model.n_nodes))
        if args.geom != "plate":
            meta.update(sphere_radius=SPHERE_RADIUS, sphere_centre=SPHERE_CENTRE)

        def save(pts, secs):
            Path(args.out).write_text(json.dumps(dict(meta, curve=pts, seconds=secs)))
            np.save(args.out + ".npy", model.u)

        resume = None
        if args.resume:
            old = json.loads(Path(args.out).read_text())
            model.u = np.load(args.out + ".npy")
            resume = (old["curve"], old["seconds"])
        pts, secs = run(model, f"{args.geom[:2]} {depth * 1e3:.0f}", args.max_force,
                        targets, save, resume)
        out = dict(meta, curve=pts, seconds=secs)
    else:
        model = indent.table_model(args.depth, args.h_min, RADIUS)
        pts, secs = run(model, f"q2 {args.depth * 1e3:.0f}", args.max_force)
        out = dict(kind="q2", geom="plate", depth=args.depth, mesh=f"q2 {args.h_min}",
                   dofs=int(2 * model.n_nodes), curve=pts, seconds=secs)
    Path(args.out).write_text(json.dumps(out))
    print(f"done in {secs:.0f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
