"""Thick walls behind the rigid immersed surfaces of the left heart (aorta, LA, base, vein tubes).

A direct-forcing MLS surface imposes its velocity on a diffuse layer about a cell thick; with a
pressure difference across it (80-120 mmHg between the aorta and the bath) the blood leaks through
the layer, and at the coarse levels the leak is a good part of the cardiac output (measured in the
scene: the aorta lost its Windkessel pressure to the bath through the wall within a few steps). So
the fluid in a shell just outside each rigid surface is held at rest, as the valve scenes hold the
fluid outside the root (:func:`solver.coupling.root_scene.exterior_forcing`): a cell belongs to the
shell when its centre lies between ``inner`` and ``outer`` cells from a rigid surface (distance to
the nearest of its face centroids and nodes, sampled finer than the grid), outside every lumen and
cavity (the masks given) and farther than ``clearance`` cells from the moving myocardium's nodes; a
staggered velocity point is forced (``u* = 0`` exactly, registered before the IB) when both cells
it separates are in the shell.

Measured in the left-heart scene at 2.5 mm (30 steps from rest, the Windkessel's 80 mmHg pushed into
the closed aorta; flux along the aorta from its outlet to its root): with the shell from ``inner = 1``
cell out, 32 mL/s entered the outlet and 26 of it left through the wall, along a free one-cell
channel between the wall and the shell (the aortic probe reached 51 mmHg); from the wall itself
(``inner = 0``, the default: the outer half of the direct forcing's diffuse layer is at rest anyway)
the flux is 5.4-7.1 mL/s all along (what the closed aortic cusps let through) and the aorta holds the
pressure (89 mmHg in the start-up transient). A second projection after each step with the shell
held at rest again changed nothing (32.5 vs 32.5 mL/s) and was dropped.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from solver.errors import InputError
from solver.fluid import Substep
from solver.grid.box import Box


def _surface_samples(nodes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Nodes, edge midpoints and face centroids: points a fraction of a cell apart on a mesh of about
    the grid's spacing."""
    x = np.asarray(nodes, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    mids = [0.5 * (x[f[:, a]] + x[f[:, b]]) for a, b in ((0, 1), (1, 2), (2, 0))]
    return np.concatenate([x, x[f].mean(axis=1), *mids])


def shell_mask(box: Box, surfaces: Sequence[tuple[np.ndarray, np.ndarray]], free: np.ndarray,
               moving_nodes: np.ndarray, inner: float = 0.0, outer: float = 3.0, clearance: float = 2.0
               ) -> np.ndarray:
    """Cells (bool, ``box.cells``) of the shell described in the module docstring; ``free`` marks the
    cells that must stay free (lumens, cavities)."""
    if not 0.0 <= inner < outer:
        raise InputError("Need 0 <= inner < outer (cells).", field="inner")
    if free.shape != box.cells:
        raise InputError("free must be a mask of the box's cells.", field="free")
    h = min(box.spacing)
    pts = np.concatenate([_surface_samples(n, f) for n, f in surfaces])
    XC = np.stack(np.meshgrid(*(box.centres(a) for a in range(3)), indexing="ij"), axis=-1).reshape(-1, 3)
    d, _ = cKDTree(pts).query(XC, distance_upper_bound=outer * h)
    shell = (d > inner * h) & (d <= outer * h)
    if len(moving_nodes):
        dm, _ = cKDTree(np.asarray(moving_nodes, dtype=float)).query(XC, distance_upper_bound=clearance * h)
        shell &= ~np.isfinite(dm)
    return shell.reshape(box.cells) & ~free


def staggered_masks(box: Box, cells: np.ndarray) -> list[np.ndarray]:
    """For u, v, w: padded bool arrays, True at the interior points whose two neighbouring cells are both
    in ``cells``."""
    out = []
    for a in range(3):
        m = np.zeros(box.padded_shape, dtype=bool)
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[a] = slice(0, -1)
        hi[a] = slice(1, None)
        both = cells[tuple(lo)] & cells[tuple(hi)]  # faces 1 .. n-1 along a (between cells i-1, i)
        dst = [slice(1, -1)] * 3
        dst[a] = slice(1, box.cells[a])
        m[tuple(dst)] = both
        out.append(m)
    return out


class WallShell:
    """Forcing ``u* = 0`` on the staggered points of a shell (see the module docstring)."""

    def __init__(self, box: Box, cells: np.ndarray):
        self.cells = cells
        self._idx = [np.flatnonzero(m) for m in staggered_masks(box, cells)]
        self._buf = [np.zeros(len(i)) for i in self._idx]

    @property
    def n_points(self) -> int:
        return int(sum(len(i) for i in self._idx))

    def __call__(self, stage: Substep) -> None:
        inv = -1.0 / stage.dt_substep_s
        for idx, buf, u, f in zip(self._idx, self._buf, (stage.u, stage.v, stage.w),
                                  (stage.fx, stage.fy, stage.fz), strict=True):
            np.take(u, idx, out=buf)
            buf *= inv
            np.put(f, idx, buf)


def open_end(box: Box, centre_m: np.ndarray, outward: np.ndarray, radius_m: float, depth_cells: float = 4.0,
             margin_cells: float = 3.0) -> np.ndarray:
    """Cells in front of an open tube end (a cylinder of radius ``radius + margin`` cells reaching
    ``depth_cells`` out of the end, from half a cell inside it): kept free of the shell, so that the
    flow leaves or enters the tube unhindered."""
    h = min(box.spacing)
    n = np.asarray(outward, dtype=float)
    n = n / np.linalg.norm(n)
    XC = np.stack(np.meshgrid(*(box.centres(a) for a in range(3)), indexing="ij"), axis=-1)
    d = XC - np.asarray(centre_m, dtype=float)
    along = d @ n
    radial = np.linalg.norm(d - along[..., None] * n, axis=-1)
    return (along >= -0.5 * h) & (along <= depth_cells * h) & (radial <= radius_m + margin_cells * h)


