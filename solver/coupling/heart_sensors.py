"""What the coupled left-heart run measures in the fluid: pressure probes, fluxes through discs, the
regions of the cavities (kinetic energy, jet speed).

Every sensor is linear in the padded fields and its points do not move, so each is built once as a
sparse matrix acting on the raveled padded arrays (trilinear weights of the staggered or centred
locations) and costs one sparse mat-vec per sample:

- :class:`PointProbes`: pressure (Pa) at fixed points, trilinear in the cell centres.
- :class:`DiscFlux`: the flux (m^3/s) through a flat disc of any orientation, the velocity
  interpolated trilinearly at area-weighted points of a polar grid (rings of equal width, points
  spaced about a quarter cell). On a disc of ``N`` cells' area the quadrature error is that of the
  interpolation, second order in h (``tests/solver/coupling/test_heart_sensors.py``).
- :func:`region_mask`: the cell centres inside a closed triangulated surface (open tubes and cavities
  are closed first by :func:`solver.geometry.winding.close_loops`), by the generalised winding number
  (:func:`solver.geometry.winding.winding_number`), limited to the surface's bounding box.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from solver.errors import InputError
from solver.fluid import FluidSolver
from solver.geometry.winding import close_loops, winding_number
from solver.grid.box import Box


def trilinear(box: Box, name: str, points: np.ndarray) -> sp.csr_matrix:
    """(P, padded size) matrix of trilinear weights of field ``name`` ("u", "v", "w", "p") at ``points``."""
    shape = box.padded_shape
    idx = []
    frac = []
    for ax in range(3):
        c = box.padded_coordinates(name, ax)
        s = (points[:, ax] - c[0]) / box.spacing[ax]
        i0 = np.clip(np.floor(s).astype(np.int64), 0, shape[ax] - 2)
        idx.append(i0)
        frac.append(np.clip(s - i0, 0.0, 1.0))
    rows, cols, vals = [], [], []
    r = np.arange(len(points))
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                w = ((frac[0] if di else 1.0 - frac[0]) * (frac[1] if dj else 1.0 - frac[1])
                     * (frac[2] if dk else 1.0 - frac[2]))
                flat = ((idx[0] + di) * shape[1] + (idx[1] + dj)) * shape[2] + (idx[2] + dk)
                rows.append(r)
                cols.append(flat)
                vals.append(w)
    n = shape[0] * shape[1] * shape[2]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(len(points), n))


def _inside_box(box: Box, points: np.ndarray, field: str) -> None:
    lo = np.asarray(box.origin)
    hi = lo + np.asarray(box.lengths)
    if not (np.isfinite(points).all() and (points >= lo).all() and (points <= hi).all()):
        raise InputError("Sensor points must lie inside the box.", field=field)


class PointProbes:
    """Pressure (Pa, the fluid's gauge) at fixed ``points_m`` (P, 3)."""

    def __init__(self, box: Box, points_m: np.ndarray, density_kg_per_m3: float):
        pts = np.atleast_2d(np.asarray(points_m, dtype=float))
        if pts.shape[1] != 3:
            raise InputError("points_m must be (P, 3).", field="points_m")
        _inside_box(box, pts, "points_m")
        self.points_m = pts
        self._S = trilinear(box, "p", pts) * float(density_kg_per_m3)

    def pressures(self, fluid: FluidSolver) -> np.ndarray:
        return np.asarray(self._S @ fluid.padded["p"].reshape(-1))


def disc_points(centre: np.ndarray, normal: np.ndarray, radius: float, spacing: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Points (P, 3) and area weights (P,) of a polar grid on the disc: rings of equal width about
    ``spacing / 4`` apart, each with points about as far apart along the ring; the weights sum to
    the disc's area exactly."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    n_r = max(2, int(math.ceil(4.0 * radius / spacing)))
    edges = np.linspace(0.0, radius, n_r + 1)
    pts, wts = [], []
    for k in range(n_r):
        r = 0.5 * (edges[k] + edges[k + 1])
        m = max(4, int(math.ceil(2.0 * math.pi * r * 4.0 / spacing)))
        phi = (np.arange(m) + 0.5) * (2.0 * math.pi / m)
        area = math.pi * (edges[k + 1] ** 2 - edges[k] ** 2) / m
        pts.append(centre + r * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b))
        wts.append(np.full(m, area))
    return np.concatenate(pts), np.concatenate(wts)


class DiscFlux:
    """Flux (m^3/s, along ``normal``) through the disc of ``radius_m`` at ``centre_m``, and the mean
    normal velocity over it (m/s)."""

    def __init__(self, box: Box, centre_m: np.ndarray, normal: np.ndarray, radius_m: float):
        c = np.asarray(centre_m, dtype=float)
        nrm = np.asarray(normal, dtype=float)
        if c.shape != (3,) or nrm.shape != (3,) or not np.linalg.norm(nrm) > 0.0:
            raise InputError("centre_m and normal must be 3-vectors, normal non-zero.", field="normal")
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise InputError("radius_m must be positive.", field="radius_m")
        self.normal = nrm / np.linalg.norm(nrm)
        self.radius_m = float(radius_m)
        self.area_m2 = math.pi * radius_m * radius_m
        pts, w = disc_points(c, self.normal, radius_m, min(box.spacing))
        _inside_box(box, pts, "centre_m")
        self.points_m = pts
        self._rows = [sp.csr_matrix((w * self.normal[k])[None, :]) @ trilinear(box, f, pts)
                      for k, f in enumerate("uvw")]

    def flux(self, fluid: FluidSolver) -> float:
        return float(sum(float((r @ fluid.padded[f].reshape(-1))[0])
                         for r, f in zip(self._rows, "uvw", strict=True)))

    def mean_velocity(self, fluid: FluidSolver) -> float:
        return self.flux(fluid) / self.area_m2


# ---------------------------------------------------------------------------------------------------
# Regions


def region_mask(box: Box, nodes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Cells (n_x, n_y, n_z bool) whose centres are inside the surface (closed by :func:`close_loops`;
    either orientation)."""
    x, f = close_loops(nodes, faces)
    mask = np.zeros(box.cells, dtype=bool)
    lo, hi = x.min(axis=0), x.max(axis=0)
    sl = []
    for ax in range(3):
        c = box.centres(ax)
        i = np.nonzero((c >= lo[ax]) & (c <= hi[ax]))[0]
        if i.size == 0:
            return mask
        sl.append(slice(int(i[0]), int(i[-1]) + 1))
    grids = np.meshgrid(*(box.centres(ax)[sl[ax]] for ax in range(3)), indexing="ij")
    pts = np.stack([g.reshape(-1) for g in grids], axis=1)
    w = np.abs(winding_number(pts, x, f))
    mask[sl[0], sl[1], sl[2]] = (w > 0.5).reshape(grids[0].shape)
    return mask


def centred_speed_squared(fluid: FluidSolver, out: np.ndarray, work: np.ndarray) -> np.ndarray:
    """|u|^2 at the cell centres (n_x, n_y, n_z) into ``out`` (each component the average of its two
    faces); ``work`` a scratch array of the same shape."""
    out.fill(0.0)
    P = fluid.padded
    for a, name in enumerate("uvw"):
        arr = P[name]
        lo = [slice(1, -1)] * 3
        lo[a] = slice(0, -2)
        np.add(arr[tuple(lo)], arr[1:-1, 1:-1, 1:-1], out=work)
        work *= 0.5
        np.multiply(work, work, out=work)
        out += work
    return out
