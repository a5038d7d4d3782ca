#!/usr/bin/env python3
"""Compare seebelow-gp with scikit-learn's GaussianProcessRegressor on identical data.

Runs the Rust example `dump_compare` (release), which writes the problem (100 observations
on a 100 x 100 lattice, 1 mm spacing) and its own timing, then fits scikit-learn with the
same model (Matern nu=2.5 * constant + white noise, normalised targets, 3 optimiser starts,
same bounds), predicts mean and std at all 10^4 cells, computes EI, and prints the ratio.
Exits 0 with a message when Python packages or cargo are missing.
"""
import os
import subprocess
import sys
import tempfile
import time

try:
    import numpy as np
    from scipy.stats import norm
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
except ImportError as e:  # pragma: no cover
    print(f"skipping: scikit-learn comparison needs numpy/scipy/scikit-learn ({e})")
    sys.exit(0)

here = os.path.dirname(os.path.abspath(__file__))
with tempfile.TemporaryDirectory() as out:
    try:
        subprocess.run(
            ["cargo", "run", "--release", "-q", "-p", "seebelow-gp", "--example",
             "dump_compare", "--", out],
            cwd=here, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"skipping: could not run the Rust side ({e})")
        sys.exit(0)
    data = np.loadtxt(os.path.join(out, "gp_problem.csv"), delimiter=",", skiprows=1)
    rust = dict(l.split() for l in open(os.path.join(out, "gp_rust.txt")))
X, y = data[:, :2], data[:, 2]
g = np.arange(100) * 0.001
cand = np.array([(u, v) for v in g for u in g])
kernel = (ConstantKernel(1.0, (0.1, 10.0)) * Matern(0.004, (0.001, 0.03), nu=2.5)
          + WhiteKernel(0.01, (1e-4, 0.5)))
reps = 5
t0 = time.perf_counter()
for _ in range(reps):
    gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=2,
                                  random_state=0)
    gp.fit(X, y)
    mu, sd = gp.predict(cand, return_std=True)
    yn = (y - y.mean()) / y.std()
    mun, sdn = (mu - y.mean()) / y.std(), sd / y.std()
    imp = mun - yn.max() - 0.01
    z = imp / np.maximum(sdn, 1e-12)
    ei = np.maximum(imp * norm.cdf(z) + sdn * norm.pdf(z), 0.0)
sk = (time.perf_counter() - t0) / reps
rs = float(rust["seconds"])
print(f"scikit-learn: fit + predict(std) + EI: {sk * 1e3:.1f} ms; kernel {gp.kernel_}; "
      f"lml {gp.log_marginal_likelihood_value_:.2f}")
print(f"seebelow-gp:  {rs * 1e3:.2f} ms; length {float(rust['length_scale']):.4f} m, "
      f"lml {float(rust['lml']):.2f}")
print(f"ratio scikit-learn / seebelow-gp: {sk / rs:.1f}x")
