"""Reference finite-element model of the palpation tip on layered tissue.

Axisymmetric, finite-strain indentation of a layered disk by a rigid sphere-capped cylinder
(the 5 mm spherical tip on its shaft), computed with scikit-fem:

* geometry: the (r, z) half-plane, r in [0, disk radius], z in [-h, 0] (z = 0 the undeformed
  skin), skin / fat / muscle layers top down, bonded at z = -h to a rigid surface (u = 0),
  u_r = 0 on the axis and on the far side (rollers), the top free except for the probe;
* elements: biquadratic 9-node quadrilaterals (ElementQuad2) on a tensor-product mesh graded
  towards the tip, 3x3 Gauss quadrature, both displacement components in the same space;
* material: compressible neo-Hookean, W = mu/2 (I1 - 3) - mu ln J + lam/2 (ln J)^2 with mu, lam
  from the layer's small-strain E and nu = 0.49 (nearly incompressible), the hoop stretch
  1 + u_r / r entering F, I1 and J;
* contact: frictionless, a penalty on the gap between the deformed top surface and the probe
  (the signed distance to a sphere of radius R below its centre, to a cylinder of radius R
  above it), integrated with 4-point Gauss quadrature on the top facets, stiffness
  PENALTY_FACTOR * E_max / h_min (the penetration this leaves is reported);
* solution: full Newton with the consistent tangent, backtracking when an iterate inverts an
  element or raises the residual, load stepping on the probe's depth with step halving on
  failure.

The indentation delta is the probe's displacement from first touch (its lowest point at
z = -delta), the force the probe's reaction (N, compressive positive): the integral of the
contact pressure's axial component over the contact area (2 pi r weights).

CLI: `--table PATH` writes the force-indentation table the simulator's "fem-table" tissue
model reads (see docs/fem-reference.md); `--cover H --depth D` prints one curve.
"""

import argparse
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import skfem

TIP_RADIUS = 2.5e-3  # m, the palpation tip's sphere radius
SKIN, FAT, MUSCLE = 4e-3, 15e-3, 10e-3  # m, layer thicknesses of the full column
E_SKIN, E_FAT, E_MUSCLE = 40e3, 15e3, 80e3  # Pa, small-strain Young's moduli
POISSON = 0.49
COVERS = (5e-3, 6e-3, 7e-3, 8e-3, 9e-3, 10e-3, 12e-3, 14e-3, 17e-3, 20e-3, 24e-3, 29e-3)
PENALTY_FACTOR = 1e2  # contact stiffness in units of E_max / h_min
DEPTH_LIMIT = 15e-3  # m, the deepest load step a curve aims at (80 % of a thinner cover)


def layers(cover):
    """The layer stack [(top depth, bottom depth, E), ...] of a column of thickness `cover`."""
    skin = min(SKIN, cover)
    fat = min(FAT, cover - skin)
    stack = [(0.0, skin, E_SKIN), (skin, skin + fat, E_FAT), (skin + fat, cover, E_MUSCLE)]
    return [(a, b, e) for a, b, e in stack if b - a > 1e-12]


def graded(length, h_min, fine, growth, h_max, breaks=()):
    """Node coordinates on [0, length]: spacing h_min up to `fine`, then growing by `growth`
    per element up to h_max; every coordinate of `breaks` is a node (nearby nodes removed)."""
    nodes, step = [0.0], h_min
    while nodes[-1] < length:
        if nodes[-1] >= fine:
            step = min(h_max, step * growth)
        nodes.append(nodes[-1] + step)
    nodes = np.array(nodes)
    nodes = nodes[nodes < length - 0.3 * (nodes[-1] - nodes[-2])]
    for b in breaks:
        spacing = np.interp(b, nodes[1:], np.diff(nodes)) if len(nodes) > 1 else length
        nodes = nodes[np.abs(nodes - b) > 0.3 * spacing]
    return np.unique(np.concatenate([nodes, [0.0, length], list(breaks)]))


class Model:
    """One indentation problem: mesh, material, boundary conditions and the Newton solver.

    `stack` is a list of (top depth, bottom depth, E) down to the rigid bottom, `h_min` the
    element size under the tip (m), `radius` the disk's radius (m)."""

    def __init__(self, stack, h_min, radius, tip=TIP_RADIUS, nu=POISSON, fine_r=None,
                 fine_z=None, growth=1.15):
        self.tip = tip
        self.depth = stack[-1][1]
        fine_r = 1.6 * tip if fine_r is None else fine_r
        fine_z = min(self.depth, 1.6 * tip) if fine_z is None else fine_z
        r = graded(radius, h_min, fine_r, growth, 20 * h_min)
        d = graded(self.depth, h_min, fine_z, growth, 20 * h_min,
                   breaks=[b for _, b, _ in stack[:-1]])
        self.mesh = skfem.MeshQuad.init_tensor(r, -d[::-1])
        self.h_min = h_min

        # Lamé parameters per element from the layer its centre lies in.
        centre = -self.mesh.p[1, self.mesh.t].mean(axis=0)
        e_mod = np.zeros(self.mesh.t.shape[1])
        for top, bottom, e in stack:
            e_mod[(centre >= top) & (centre <= bottom)] = e
        self.operators(skfem.ElementQuad2(), e_mod, nu)
        b = self.basis

        # Dirichlet dofs: everything on the bottom, u_r on the axis and the far side.
        loc = b.doflocs
        bottom = np.nonzero(np.isclose(loc[1], -self.depth))[0]
        axis = np.nonzero(np.isclose(loc[0], 0.0))[0]
        side = np.nonzero(np.isclose(loc[0], radius))[0]
        fixed = np.unique(np.concatenate([2 * bottom, 2 * bottom + 1, 2 * axis, 2 * side]))
        self.bottom_z = 2 * bottom + 1
        self.free = np.setdiff1d(np.arange(2 * self.n_nodes), fixed)
        self.u = np.zeros(2 * self.n_nodes)

        self.sparsity()

    def operators(self, element, e_mod, nu):
        """The volume and top-facet operators of `element` on `self.mesh` (shape functions at
        the Gauss points, axisymmetric weights, virtual deformation gradients, contact
        quadrature), with Lamé parameters from the per-element moduli `e_mod` (Pa)."""
        # Volume basis: values and gradients of the element's shape functions at the Gauss
        # points (9 for the quadratic quadrilateral, 6 for the quadratic triangle).
        self.basis = skfem.Basis(self.mesh, element, intorder=4)
        b = self.basis
        self.n_nodes = b.N
        self.edofs = b.element_dofs  # (9, elements)
        self.phi = np.array([f[0].value for f in b.basis])  # (9, E, Q)
        self.dphi = np.array([f[0].grad for f in b.basis])  # (9, 2, E, Q)
        x = b.global_coordinates().value
        self.r = x[0]  # (E, Q), > 0 at Gauss points
        self.w = 2.0 * np.pi * self.r * b.dx  # axisymmetric volume weights

        self.mu = (e_mod / (2 * (1 + nu)))[:, None]
        self.lam = (e_mod * nu / ((1 + nu) * (1 - 2 * nu)))[:, None]

        # Virtual deformation gradients per local dof (2 a + c), components (rr, rz, zr, zz, tt).
        n_loc = 2 * self.phi.shape[0]
        self.G = np.zeros((5, n_loc) + self.r.shape)
        self.G[0, 0::2] = self.dphi[:, 0]
        self.G[1, 0::2] = self.dphi[:, 1]
        self.G[4, 0::2] = self.phi / self.r
        self.G[2, 1::2] = self.dphi[:, 0]
        self.G[3, 1::2] = self.dphi[:, 1]
        self.gdofs = np.empty((n_loc, self.edofs.shape[1]), dtype=np.int64)
        self.gdofs[0::2] = 2 * self.edofs
        self.gdofs[1::2] = 2 * self.edofs + 1

        # Contact: facet quadrature on the top surface.
        top = self.mesh.facets_satisfying(lambda p: p[1] > -1e-12)
        fb = skfem.FacetBasis(self.mesh, element, facets=top, intorder=6)
        self.fphi = np.array([f[0].value for f in fb.basis])  # (9, facets, Q)
        self.fdofs = fb.element_dofs
        self.fx = fb.global_coordinates().value  # (2, facets, Q)
        self.fw = 2.0 * np.pi * self.fx[0] * fb.dx
        self.penalty = PENALTY_FACTOR * e_mod.max() / self.h_min

    def sparsity(self):
        """The global rows and columns of the element and contact matrices."""
        n_loc = self.gdofs.shape[0]
        rows = np.broadcast_to(self.gdofs[:, None, :], (n_loc, n_loc, self.gdofs.shape[1]))
        self.rows = rows.ravel()
        self.cols = np.swapaxes(rows, 0, 1).ravel()
        nf = 2 * self.fphi.shape[0]
        fg = np.empty((nf, self.fdofs.shape[1]), dtype=np.int64)
        fg[0::2] = 2 * self.fdofs
        fg[1::2] = 2 * self.fdofs + 1
        self.fgdofs = fg
        frows = np.broadcast_to(fg[:, None, :], (nf, nf, fg.shape[1]))
        self.frows = frows.ravel()
        self.fcols = np.swapaxes(frows, 0, 1).ravel()

    def kinematics(self, u):
        """Deformation gradient components (rr, rz, zr, zz, tt) at the Gauss points."""
        ue = u.reshape(-1, 2)[self.edofs]  # (9, E, 2)
        grad = np.einsum("aec,akeq->ckeq", ue, self.dphi)
        ur = np.einsum("ae,aeq->eq", ue[:, :, 0], self.phi)
        return np.array([1 + grad[0, 0], grad[0, 1], grad[1, 0], 1 + grad[1, 1],
                         1 + ur / self.r])

    def material(self, f, tangent):
        """Strain energy density W, first Piola-Kirchhoff stress P (5 components) and, if
        `tangent`, dP/dF (5 x 5); (None, None, None) when an element is inverted."""
        det2 = f[0] * f[3] - f[1] * f[2]
        jac = det2 * f[4]
        if np.any(det2 <= 0) or np.any(f[4] <= 0):
            return None, None, None
        lnj = np.log(jac)
        energy = self.mu / 2 * (np.sum(f**2, axis=0) - 3) - self.mu * lnj \
            + self.lam / 2 * lnj**2
        # F^-T in the same components; the 3x3 M = F^-T for the index gymnastics below.
        m = np.array([f[3] / det2, -f[2] / det2, -f[1] / det2, f[0] / det2, 1 / f[4]])
        p = self.mu * f + (self.lam * lnj - self.mu) * m
        if not tangent:
            return energy, p, None
        comps = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)]
        full = np.zeros((3, 3) + jac.shape)
        for k, (i, j) in enumerate(comps):
            full[i, j] = m[k]
        a = np.zeros((5, 5) + jac.shape)
        coeff = self.lam * lnj - self.mu
        for s, (i, jj) in enumerate(comps):
            for t, (k, ll) in enumerate(comps):
                # dP_iJ/dF_kL = mu d_ik d_JL + lam M_iJ M_kL - (lam ln J - mu) M_kJ M_iL
                val = self.lam * m[s] * m[t] - coeff * full[k, jj] * full[i, ll]
                if i == k and jj == ll:
                    val = val + self.mu
                a[s, t] = val
        return energy, p, a

    def gap(self, u, delta):
        """Signed gap g, outward probe normal n (2, facets, Q) and the gap's Hessian factor
        (1 / distance on the spherical cap, 0 on the cylinder) at the top quadrature points."""
        ue = u.reshape(-1, 2)[self.fdofs]  # (9, F, 2)
        x = self.fx + np.einsum("afc,afq->cfq", ue, self.fphi)
        zc = self.tip - delta  # sphere centre
        dz = x[1] - zc
        rho = np.hypot(x[0], dz)
        cap = dz < 0
        safe = np.where(cap, rho, 1.0)
        n = np.where(cap, np.array([x[0], dz]) / safe, np.array([1.0, 0.0])[:, None, None])
        g = np.where(cap, rho - self.tip, x[0] - self.tip)
        curv = np.where(cap, 1.0 / safe, 0.0)
        return g, n, curv

    def system(self, u, delta, tangent=True):
        """Total potential energy (strain energy plus penalty), its gradient (the residual:
        internal minus contact force), if `tangent` its Hessian, and the probe force (N).
        (inf, None, None, None) when an element is inverted."""
        f = self.kinematics(u)
        energy, p, a = self.material(f, tangent)
        if p is None:
            return np.inf, None, None, None
        ndof = 2 * self.n_nodes
        res = np.zeros(ndof)
        np.add.at(res, self.gdofs, np.einsum("kieq,keq,eq->ie", self.G, p, self.w))

        g, n, curv = self.gap(u, delta)
        pen = self.penalty * np.minimum(g, 0.0)  # negative pressure where penetrating
        # Virtual gap per facet dof: n_c phi_a.
        vg = np.empty((self.fgdofs.shape[0],) + g.shape)
        vg[0::2] = n[0][None] * self.fphi
        vg[1::2] = n[1][None] * self.fphi
        np.add.at(res, self.fgdofs, np.einsum("ifq,fq,fq->if", vg, pen, self.fw))
        force = float(np.sum(-pen * -n[1] * self.fw))
        total = float(np.sum(energy * self.w) + np.sum(pen**2 * self.fw) / (2 * self.penalty))
        if not tangent:
            return total, res, None, force

        ag = np.einsum("kleq,ljeq->kjeq", a, self.G)
        ke = np.einsum("kieq,kjeq,eq->ije", self.G, ag, self.w)
        k = sp.coo_matrix((ke.ravel(), (self.rows, self.cols)), shape=(ndof, ndof))
        # Contact tangent: penalty (n n^T + g (I - n n^T) / rho) on active points.
        active = (g < 0) * self.penalty * self.fw
        nf = self.fphi.shape[0]
        kc = np.zeros((2 * nf, 2 * nf) + g.shape)
        for c in range(2):
            for d in range(2):
                proj = (c == d) - n[c] * n[d]
                coef = active * (n[c] * n[d] + g * curv * proj)
                kc[c::2, d::2] = self.fphi[:, None] * self.fphi[None, :] * coef
        kf = sp.coo_matrix((kc.sum(axis=-1).ravel(), (self.frows, self.fcols)),
                           shape=(ndof, ndof))
        return total, res, (k + kf).tocsr(), force

    def solve(self, delta, guess, max_iter=25):
        """Newton iterations at probe depth `delta` from the displacement `guess`, with a
        backtracking line search on the total potential energy (which also rejects inverted
        elements). Returns the probe force, or None without touching the state if it does
        not converge."""
        u = guess.copy()
        free = self.free
        energy, res, jac, force = self.system(u, delta)
        if res is None:
            return None
        scale = max(np.linalg.norm(res[free]), 1e-9)
        for _ in range(max_iter):
            du = np.zeros_like(u)
            du[free] = -spla.spsolve(jac[free][:, free].tocsc(), res[free])
            slope = float(res[free] @ du[free])
            if slope >= 0:  # not a descent direction (an indefinite tangent): steepest descent
                du[free] = -res[free] * (np.abs(du[free]).max() / np.abs(res[free]).max())
                slope = float(res[free] @ du[free])
            step = 1.0
            while True:
                trial_energy, trial_res, _, _ = self.system(u + step * du, delta, tangent=False)
                armijo = trial_energy <= energy + 1e-4 * step * slope
                # Near convergence the energy's change drowns in round-off: accept a step
                # that leaves it unchanged to round-off and lowers the residual.
                flat = (trial_res is not None and abs(trial_energy - energy) <= 1e-13 * abs(energy)
                        and np.linalg.norm(trial_res[free]) < np.linalg.norm(res[free]))
                if armijo or flat:
                    break
                step *= 0.5
                if step < 1e-6:
                    return None
            u = u + step * du
            energy, res, jac, force = self.system(u, delta)
            small_step = np.abs(step * du).max() < 1e-10 * max(delta, self.h_min)
            if np.linalg.norm(res[free]) < 1e-8 * scale or small_step:
                self.u = u
                return force
        return None

    def reaction(self):
        """Axial reaction of the rigid bottom (N, the tissue pushing down on it)."""
        _, p, _ = self.material(self.kinematics(self.u), False)
        res = np.zeros(2 * self.n_nodes)
        np.add.at(res, self.gdofs, np.einsum("kieq,keq,eq->ie", self.G, p, self.w))
        return float(res[self.bottom_z].sum())

    def penetration(self, delta):
        """Largest penetration of the surface into the probe (m)."""
        g, _, _ = self.gap(self.u, delta)
        return float(max(0.0, -g.min()))

    def indent(self, targets, max_force=np.inf, min_step=None, log=None, start=0.0):
        """Load steps through the depths `targets` (ascending, m), halving a step that fails,
        from the converged state `self.u` at depth `start` (0: undeformed; a resumed run gives
        its last depth). Returns the converged [(delta, force)], stopping at the first depth
        that cannot be reached (a step below `min_step`, by default 2 % of h_min) or once the
        force exceeds `max_force`."""
        min_step = 0.02 * self.h_min if min_step is None else min_step
        done, current = [], start
        previous = None  # the converged (delta, u) before the current one, for the predictor
        for target in targets:
            step = target - current
            while current < target - 1e-15:
                trial = min(target, current + step)
                before = self.u
                guess = before
                if previous is not None:  # secant predictor along the load path
                    slope = (trial - current) / (current - previous[0])
                    guess = before + slope * (before - previous[1])
                force = self.solve(trial, guess)
                if force is None:
                    step *= 0.5
                    if step < min_step:
                        return done
                    continue
                previous = (current, before)
                current = trial
            done.append((target, force))
            if log:
                log(target, force, self)
            if force > max_force:
                break
        return done


def table_model(cover, h_min, radius):
    """The model of a layered column of thickness `cover` as the table uses it."""
    return Model(layers(cover), h_min=h_min, radius=radius)


def depth_targets(limit, steps):
    """`steps` depths from 0 to `limit`, denser near 0 where the force grows like delta^1.5."""
    return limit * (np.arange(1, steps + 1) / steps) ** 1.5


def curve(cover, h_min, radius, steps, max_force, verbose=True):
    """Force-indentation curve [(delta, force)] of one cover, as deep as it converges."""
    model = table_model(cover, h_min, radius)
    limit = min(0.8 * cover, DEPTH_LIMIT)

    def log(d, f, m):
        if verbose:
            print(f"  h={cover * 1e3:5.1f} mm  delta={d * 1e3:7.3f} mm  F={f:9.5f} N  "
                  f"bottom={m.reaction():9.5f} N  pen={m.penetration(d) * 1e6:6.2f} um",
                  flush=True)

    return model.indent(depth_targets(limit, steps), max_force=max_force, log=log)


def write_table(path, rows, notes):
    """Writes the table in the format the simulator's reader expects."""
    with open(path, "w") as out:
        out.write("# seebelow FEM indentation table\n")
        out.write("# generator = tests/python/fem/indent.py\n")
        out.write(f"# tip_radius_m = {TIP_RADIUS}\n")
        out.write(f"# skin_m = {SKIN}\n# fat_m = {FAT}\n# muscle_m = {MUSCLE:.3f}\n")
        out.write(f"# skin_modulus_pa = {E_SKIN:.0f}\n# fat_modulus_pa = {E_FAT:.0f}\n")
        out.write(f"# muscle_modulus_pa = {E_MUSCLE:.0f}\n# poisson = {POISSON}\n")
        for line in notes:
            out.write(f"# {line}\n")
        out.write("cover_m,indentation_m,force_n\n")
        for cover, delta, force in rows:
            out.write(f"{cover:.4g},{delta:.6g},{force:.6g}\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", help="write the force-indentation table (CSV) here")
    ap.add_argument("--cover", type=float, help="one curve: cover thickness (m)")
    ap.add_argument("--h-min", type=float, default=0.2e-3, help="element size at the tip (m)")
    ap.add_argument("--radius", type=float, default=40e-3, help="disk radius (m)")
    ap.add_argument("--steps", type=int, default=40, help="load steps per curve")
    ap.add_argument("--max-force", type=float, default=12.0, help="stop a curve past this (N)")
    ap.add_argument("--modulus-scale", type=float, default=1.0,
                    help="multiply every layer's modulus by this (the forces scale with it)")
    args = ap.parse_args(argv)
    if not args.modulus_scale > 0:
        ap.error("--modulus-scale must be positive")
    global E_SKIN, E_FAT, E_MUSCLE
    E_SKIN, E_FAT, E_MUSCLE = (e * args.modulus_scale for e in (E_SKIN, E_FAT, E_MUSCLE))

    if args.table is None and args.cover is None:
        ap.error("give --table PATH or --cover H")
    covers = COVERS if args.cover is None else (args.cover,)
    start = time.time()
    rows = []
    for cover in covers:
        pts = curve(cover, args.h_min, args.radius, args.steps, args.max_force)
        rows.append((cover, 0.0, 0.0))
        rows.extend((cover, d, f) for d, f in pts)
        deepest = pts[-1] if pts else (0.0, 0.0)
        print(f"h={cover * 1e3:.1f} mm: {len(pts)} steps, deepest {deepest[0] * 1e3:.3f} mm, "
              f"F={deepest[1]:.4f} N ({time.time() - start:.0f} s)", flush=True)
    if args.table:
        notes = [
            "material = neo-Hookean (compressible, W = mu/2 (I1-3) - mu lnJ + lam/2 (lnJ)^2), "
            "mu and lam from E and poisson",
            "probe = rigid frictionless sphere of tip_radius_m on a cylinder of the same radius",
            "bottom of the cover bonded to a rigid surface; side on rollers at "
            f"r = {args.radius} m",
            f"mesh = Q2 axisymmetric, h_min = {args.h_min} m; each curve stops where "
            "Newton stops converging or past max_force",
            f"max_force_n = {args.max_force}",
        ]
        write_table(args.table, rows, notes)
    print(f"wall time {time.time() - start:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
