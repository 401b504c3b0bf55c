"""Central finite differences of an energy: the reference the structure tests hold forces against."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def fd_gradient(energy: Callable[[np.ndarray], float], x: np.ndarray, step: float) -> np.ndarray:
    """dE/dx (N, 3) at ``x`` by central differences of ``energy`` with ``step`` per coordinate."""
    g = np.zeros_like(x)
    for i in range(x.shape[0]):
        for k in range(3):
            xp = x.copy()
            xp[i, k] += step
            xm = x.copy()
            xm[i, k] -= step
            g[i, k] = (energy(xp) - energy(xm)) / (2 * step)
    return g
