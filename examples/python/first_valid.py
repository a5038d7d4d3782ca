"""The smallest sampler for seebelow's `python` plugin: the first valid cell not palpated yet.

It does almost no work of its own, so timing it times the bridge (the per-call cost of
handing the grid and history to Python and checking what comes back): the `python` plugin's
benchmark, plugins/python/benches/bridge.rs. Its estimate is zero everywhere.
"""

import numpy as np


class FirstValid:
    """Walks the valid cells in index order."""

    def propose(self, grid, history):
        free = grid.valid.copy()
        free[history["cell"]] = False
        i = np.flatnonzero(free)
        return int(i[0]) if i.size else None

    def observe(self, observation):
        pass

    def estimate(self, grid):
        return np.zeros((len(grid.cells), 3))
