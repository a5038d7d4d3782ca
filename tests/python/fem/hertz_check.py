"""Validates indent.py against Hertz: a thick homogeneous block under the same rigid sphere.

Hertz's force on an incompressible half-space is F = 16/9 E sqrt(R) delta^1.5 (for Poisson's
ratio nu, 4/3 E / (1 - nu^2) sqrt(R) delta^1.5, printed alongside). The check loads the block
in steps up to delta = R/4, i.e. up to Tabor's representative strain 0.2 a/R = 10 % with
a = sqrt(R delta), prints every step's error against the incompressible formula and exits
non-zero when one exceeds TOLERANCE.

`--h-min` sets the element size under the tip (the default is the coarse mesh the integration
test runs in under a minute on one core).
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import indent  # noqa: E402

E = 20e3  # Pa, the block's Young's modulus
R = indent.TIP_RADIUS
TOLERANCE = 0.05
STEPS = 8


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h-min", type=float, default=0.15e-3, help="element size at the tip (m)")
    ap.add_argument("--depth", type=float, default=30e-3, help="block thickness (m)")
    args = ap.parse_args(argv)

    a_max = np.sqrt(R * R / 4)
    assert args.depth >= 20 * a_max, "the block must be at least 20 contact radii thick"
    start = time.time()
    model = indent.Model([(0.0, args.depth, E)], h_min=args.h_min, radius=args.depth,
                         fine_r=0.6 * R, fine_z=0.6 * R)
    print(f"mesh: {model.mesh.t.shape[1]} Q2 elements, {2 * model.n_nodes} dofs, "
          f"h_min = {args.h_min * 1e3:.3f} mm, block {args.depth * 1e3:.0f} mm")
    targets = R / 4 * (np.arange(1, STEPS + 1) / STEPS) ** 2
    result = model.indent(targets)
    print(" delta/mm   a/R  strain    F/N      Hertz/N   err    Hertz(nu)/N err(nu)")
    worst = 0.0
    for delta, force in result:
        a = np.sqrt(R * delta)
        hertz = 16.0 / 9.0 * E * np.sqrt(R) * delta ** 1.5
        hertz_nu = 4.0 / 3.0 * E / (1 - indent.POISSON ** 2) * np.sqrt(R) * delta ** 1.5
        err = force / hertz - 1.0
        worst = max(worst, abs(err))
        print(f"{delta * 1e3:8.4f}  {a / R:5.3f}  {0.2 * a / R:5.3f}  {force:9.6f}  "
              f"{hertz:9.6f}  {err * 100:+5.2f}%  {hertz_nu:9.6f}  "
              f"{(force / hertz_nu - 1) * 100:+5.2f}%")
    print(f"wall time {time.time() - start:.1f} s, worst error {worst * 100:.2f} %")
    if len(result) < len(targets):
        print(f"FAIL: the solver stopped after {len(result)} of {len(targets)} steps")
        return 1
    if worst > TOLERANCE:
        print(f"FAIL: an error exceeds {TOLERANCE * 100:.0f} %")
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
