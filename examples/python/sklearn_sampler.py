"""Gaussian-process expected improvement with scikit-learn: a sampler for seebelow's `python`
plugin (docs/plugins.md, "Writing a sampler in Python").

The protocol. The plugin imports this file, builds `SklearnEI(**kwargs, seed=seed)` from the
`[sampler.kwargs]` table and the instance's seed, then calls

* `propose(grid, history)` -> the next cell's index (an int), or None when none is left;
* `observe(observation)` after every palpation (a dict: cell, stiffness in N/m, hit, ...);
* `estimate(grid)` -> an (N, 3) array: mean stiffness (N/m), its std (N/m), P(tumor).

`grid.cells` is an (N, 7) float64 array, one row per cell: surface point x, y, z (m), unit
outward normal x, y, z, validity (1 on the surface, 0 masked out); `grid.nu`, `grid.nv`,
`grid.dx`, `grid.dy` (m) describe the lattice (cell i is at u = i % nu, v = i // nu).
`history` is a dict of arrays, one entry per palpation so far: `cell`, `stiffness` (N/m),
`hit`, `contact` and `deepest` (n, 3) (m), `max_force` (N), `displacement` (m), `duration` (s).

The method. Stiffness is modelled over the plane coordinates (u dx, v dy) by a GP with a
constant x Matern(5/2) kernel plus white noise, its hyper-parameters fitted by maximum
likelihood on normalised targets. The first `n_initial` cells are drawn at random from the
valid cells with a NumPy Generator seeded by `seed` (so a run is reproducible); after that the
valid unvisited cell of largest expected improvement (with margin `xi`, in normalised units)
is palpated: the search for the stiffest tissue, as the paper's BO-EI.
"""

import warnings

import numpy as np
from scipy.stats import norm
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel


class SklearnEI:
    """GP-EI over the grid's valid, unvisited cells (scikit-learn's GaussianProcessRegressor)."""

    def __init__(
        self,
        seed,
        n_initial=5,
        xi=0.01,
        length_scale_m=0.004,
        length_scale_bounds_m=(0.001, 0.05),
        noise=0.01,
        stiffness_contrast=1.1,
        restarts=0,
    ):
        self.rng = np.random.default_rng(seed)
        self.n_initial = int(n_initial)
        self.xi = float(xi)
        # A reading is a tumor's above this ratio over healthy tissue's level, here the softest
        # reading (the built-in samplers take the lower class of the readings and its noise:
        # docs/samplers.md, "Stiffness threshold").
        self.contrast = float(stiffness_contrast)
        kernel = ConstantKernel(1.0, (1e-2, 1e2)) * Matern(
            length_scale=length_scale_m, length_scale_bounds=tuple(length_scale_bounds_m), nu=2.5
        ) + WhiteKernel(noise, (1e-6, 1.0))
        self.gp = GaussianProcessRegressor(
            kernel=kernel,
            normalize_y=True,
            n_restarts_optimizer=int(restarts),
            random_state=int(seed % 2**32),
        )
        self.cells, self.stiffness = [], []
        self.fitted_on = 0

    @staticmethod
    def plane_xy(grid):
        """(N, 2) plane coordinates of the cells (m)."""
        i = np.arange(len(grid.cells))
        return np.column_stack(((i % grid.nu) * grid.dx, (i // grid.nu) * grid.dy))

    def fit(self, grid):
        """Refits the GP when observations arrived since the last fit."""
        if self.fitted_on != len(self.cells):
            x = self.plane_xy(grid)[self.cells]
            with warnings.catch_warnings():
                # A hyper-parameter at its bound (the noise, on a noise-free simulator) is
                # expected here, not news at every palpation.
                warnings.simplefilter("ignore", ConvergenceWarning)
                self.gp.fit(x, np.asarray(self.stiffness))
            self.fitted_on = len(self.cells)

    def propose(self, grid, history):
        candidates = grid.valid.copy()
        candidates[history["cell"]] = False
        free = np.flatnonzero(candidates)
        if free.size == 0:
            return None
        if len(self.cells) < self.n_initial:
            return int(self.rng.choice(free))
        self.fit(grid)
        mean, std = self.gp.predict(self.plane_xy(grid)[free], return_std=True)
        y = np.asarray(self.stiffness)
        scale = y.std() or 1.0  # EI in normalised units, as the GP's targets
        m, s = mean / scale, np.maximum(std / scale, 1e-12)
        gain = m - y.max() / scale - self.xi
        z = gain / s
        ei = gain * norm.cdf(z) + s * norm.pdf(z)
        return int(free[np.argmax(ei)])

    def observe(self, observation):
        self.cells.append(int(observation["cell"]))
        self.stiffness.append(float(observation["stiffness"]))

    def estimate(self, grid):
        n = len(grid.cells)
        if len(self.cells) < 2:
            return np.zeros((n, 3))
        self.fit(grid)
        mean, std = self.gp.predict(self.plane_xy(grid), return_std=True)
        soft = [k for k in self.stiffness if k > 0]
        threshold = self.contrast * min(soft) if soft else np.inf
        p = norm.sf(threshold, loc=mean, scale=np.maximum(std, 1e-9))
        return np.column_stack((mean, std, p))
