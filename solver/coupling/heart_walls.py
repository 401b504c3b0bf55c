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

Measured in the left-heart scene at 2.5 mm, normal valve, from rest (the Windkessel's 80 mmHg pushed
into the closed aorta; the leak is the flux the outlet plug draws in from the bath, less what the
closed cusps let into the LV; 4 forcing sweeps unless said):

- ``inner = 1`` cell (the scene's value): 32 mL/s entered the outlet at 3.4 ms, 26 of it leaving
  through the wall into the free one-cell channel between wall and shell and along it to the bath;
  at 40 ms 83 mL/s, spread along the whole aorta (the aortic probe at 70 mmHg). Stable through
  diastole and into systole (0.385 s run).
- ``inner = 0.75``: 52 mL/s at 40 ms (16 through the cusps); ``inner = 0.5``: 18 at 3.4 ms, but the
  near-wall flow blew up at 25-36 ms (with 2 sweeps it had not by 40 ms, leaking 49 mL/s);
  ``inner = 0``: 5-7 mL/s at 3.4 ms and 89 mmHg held, blowing up within 18 ms in the ascending aorta
  (the shell and the MLS forcing both act on the points next to the wall, in either order of the
  two).
- Walls meshed at 1.25 mm instead of 2.5 (four times the markers; ``wall_mesh_mm``), ``inner = 1``:
  45 instead of 83 mL/s at 40 ms. A second direct-forcing layer a cell behind the wall: 27 instead
  of 32 at 3.4 ms. A second projection after each step with the shell held again: no change.

- No direct forcing on the aorta, the fluid held in every cell outside its lumen within 3 cells of its
  surface (a staircase wall, a trial scene not kept; mild case from rest, the first 20 ms): 37 mL/s lost
  to the bath at 75 mmHg against 14 mL/s at 78 with the direct forcing, and 44 mL/s back through the
  closed cusps against 14. With the shell's usual gaps (clear of the myocardium and of the other walls'
  forcing) the aortic pressure fell to 45 mmHg within 10 ms, about 900 mL/s leaking through the gaps at
  the root. The projection does not know the held faces: its increment (made by the compliance's sink,
  the plugs and the moving myocardium every step) drives blood through them, and holding them again
  before the next step does not take that volume back. Sealing them needs them in the projection's
  operator (a masked Poisson solve, not one FFT).
- Where the scene's leak goes (``benchmarks/heart_leak_paths.py``: mild case from rest, at 20 ms, 78
  mmHg; fluxes through the faces between the lumen masks, the held shell, the channel (outside the
  lumens within a cell of the aorta's wall) and the rest of the bath): the aorta's lumen lost 12.9 mL/s
  into the channel, and the channel 15.5 mL/s into the bath where the shell leaves it open: 3.4 along
  the first 50 mm from the annulus, 12.1 along the last 75 mm of the descending aorta, which passes
  beside the ventricle (the shell is kept off the myocardium) and ends open; 2.8 mL/s entered it from
  the bath through the shell. Shutting the shell's faces in the projection itself (a trial, not kept:
  conjugate gradients on their impulses, about 30 Poisson solves per substep) left the leak at 13.9
  mL/s, and closing the channel at the tube's open end (the end's free margin 0) at 14.1: the openings
  beside the ventricle are what a seal has to close. There the descending aorta's wall is 2.4-2.7 mm
  from the myocardium's nodes (125-175 mm along the centreline from the annulus, default anatomy); the
  shell needs its 3 cells and the 2 cells' clearance, 12.5 mm at 2.5 mm. With the arch wider and turned
  less (``arch_radius_mm`` 22, ``arch_azimuth_deg`` 30: the gap 8.0 mm, as far as the box allows) the
  same run lost 10.0 mL/s instead of 14.6: 8.7 into the channel, 0.4 out of it beside the ventricle
  (12.1 before), 3.4 at the root and 2.5 at the open end as before, 2.2 through the shell.

So the diffuse direct-forcing wall leaks under the aortic pressure at these grids whatever is held
behind it, and what would seal it (holding the fluid at the wall itself) is unstable here.

What the scene does now (measured at 2.5 mm, normal case, in systole: windows from the run's state at
0.30 s, 73 mmHg in the LV, the aortic valve open; the leak is the aortic annulus' flux less the outlet
plug's):

- the aorta and the base meshed at half the cell (``pressure_wall_mesh_ratio``): in 10 ms the aorta
  lost 82 of the 84 mL/s it took in at the cell's mesh, 49 of 65 at half; the base 57 -> 5.6 mL/s;
- the channel between the aorta's wall and the shell damped (this class with ``fraction`` 0.5,
  ``exclude`` the held shell; ``channel_damping``): over 20 ms 15 mL/s lost against 36 undamped,
  stable; held (``fraction`` 1) the leak fell to 2 mL/s but the flow blew up within 18 ms, as with
  ``inner = 0``. Damped, the aorta meshed at the cell leaks as little (14.5 mL/s over 20 ms) as at half
  the cell (15), so only the base is meshed finer.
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
    XC = box.cell_centre_points().reshape(-1, 3)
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
    """Forcing ``u* = (1 - fraction) u`` on the staggered points of a shell (see the module docstring):
    ``fraction`` 1 holds them (``u* = 0``), less damps them. The force is set, not added, at those
    points (what forcings before it put there is replaced); ``exclude``: leave out the points of
    another shell (a damped channel around a held shell)."""

    def __init__(self, box: Box, cells: np.ndarray, fraction: float = 1.0, exclude: WallShell | None = None):
        if not 0.0 < fraction <= 1.0:
            raise InputError("fraction must be in (0, 1].", field="fraction")
        self.cells = cells
        self.fraction = float(fraction)
        self._idx = [np.flatnonzero(m) for m in staggered_masks(box, cells)]
        if exclude is not None:  # the points another shell forces (it sets its force; so does this)
            self._idx = [np.setdiff1d(i, j, assume_unique=True) for i, j in zip(self._idx, exclude._idx,
                                                                                 strict=True)]
        self._buf = [np.zeros(len(i)) for i in self._idx]

    @property
    def n_points(self) -> int:
        return int(sum(len(i) for i in self._idx))

    def __call__(self, stage: Substep) -> None:
        inv = -self.fraction / stage.dt_substep_s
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
    XC = box.cell_centre_points()
    d = XC - np.asarray(centre_m, dtype=float)
    along = d @ n
    radial = np.linalg.norm(d - along[..., None] * n, axis=-1)
    return (along >= -0.5 * h) & (along <= depth_cells * h) & (radial <= radius_m + margin_cells * h)


