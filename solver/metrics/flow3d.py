"""Clinical metrics from 3D fields (valve-in-root and full-heart levels).

Pure functions of arrays, shared by every 3D level so that its numbers are defined once:

- :func:`geometric_orifice_area` — projected open area of the leaflets inside the annulus
  (the geometric AVA): annulus disc minus the union of the leaflets' projections.
- :func:`continuity_eoa` — effective orifice area by continuity, A_LVOT · VTI_LVOT / VTI_AV.
- :func:`kinetic_energy` — K = ½ ρ ∫ u·u dV over a mask of cells (the paper's K(t)).
- :func:`wss_summary` — maximum, 99th percentile and area-weighted mean of a face field.
- :func:`phase_average` — average a signal over beats on a common phase axis, discarding the first.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit


@njit(cache=True)
def _rasterise_cover(p2, tris, xs, ys, covered):
    """Mark grid points (xs[i], ys[j]) that lie inside any triangle of the 2-D points ``p2``."""
    nx, ny = xs.size, ys.size
    x0, dx = xs[0], xs[1] - xs[0]
    y0, dy = ys[0], ys[1] - ys[0]
    for t in range(tris.shape[0]):
        a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
        ax, ay = p2[a, 0], p2[a, 1]
        bx, by = p2[b, 0], p2[b, 1]
        cx, cy = p2[c, 0], p2[c, 1]
        det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
        if abs(det) < 1e-300:
            continue
        i0 = max(0, int(math.floor((min(ax, bx, cx) - x0) / dx)))
        i1 = min(nx - 1, int(math.ceil((max(ax, bx, cx) - x0) / dx)))
        j0 = max(0, int(math.floor((min(ay, by, cy) - y0) / dy)))
        j1 = min(ny - 1, int(math.ceil((max(ay, by, cy) - y0) / dy)))
        for i in range(i0, i1 + 1):
            px = xs[i]
            for j in range(j0, j1 + 1):
                if covered[i, j]:
                    continue
                py = ys[j]
                l1 = ((by - cy) * (px - cx) + (cx - bx) * (py - cy)) / det
                l2 = ((cy - ay) * (px - cx) + (ax - cx) * (py - cy)) / det
                if l1 >= 0.0 and l2 >= 0.0 and l1 + l2 <= 1.0:
                    covered[i, j] = True


def geometric_orifice_area(vertices: np.ndarray, triangles: np.ndarray, centre: np.ndarray,
                           axis: np.ndarray, annulus_radius: float, resolution: int = 400) -> float:
    """Projected open area inside the annulus (same length unit squared as ``vertices``).

    Leaflet triangles are projected along ``axis`` onto the annulus plane; the open area is the
    part of the disc of ``annulus_radius`` around ``centre`` not covered by any projection,
    counted on a ``resolution``² grid (error O(radius / resolution) relative).
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    rel = np.asarray(vertices, float) - np.asarray(centre, float)
    p2 = np.ascontiguousarray(np.stack([rel @ e1, rel @ e2], axis=1))
    xs = np.linspace(-annulus_radius, annulus_radius, resolution)
    covered = np.zeros((resolution, resolution), dtype=np.bool_)
    _rasterise_cover(p2, np.ascontiguousarray(triangles, dtype=np.int64), xs, xs, covered)
    covered |= _outside_unit_disc(resolution)
    cell = (xs[1] - xs[0]) ** 2
    return float((covered.size - np.count_nonzero(covered)) * cell)


@functools.lru_cache(maxsize=4)
def _outside_unit_disc(resolution: int) -> np.ndarray:
    """The points of the ``resolution``² grid over [-1, 1]² outside the unit disc (the annulus, scaled):
    made once per resolution, since the coupled run asks for the area every step."""
    xs = np.linspace(-1.0, 1.0, resolution)
    outside = xs[:, None] ** 2 + xs[None, :] ** 2 > 1.0
    outside.flags.writeable = False
    return outside


def continuity_eoa(lvot_area: float, lvot_velocity: np.ndarray, jet_velocity: np.ndarray,
                   t: np.ndarray) -> float:
    """EOA = A_LVOT · VTI_LVOT / VTI_AV over the forward-flow part of the records."""
    fwd = lvot_velocity > 0
    vti_lvot = np.trapezoid(np.where(fwd, lvot_velocity, 0.0), t)
    vti_av = np.trapezoid(np.where(fwd, jet_velocity, 0.0), t)
    if vti_av <= 0:
        raise ValueError("no forward jet: the continuity EOA is undefined")
    return float(lvot_area * vti_lvot / vti_av)


def kinetic_energy(u_c: np.ndarray, v_c: np.ndarray, w_c: np.ndarray, cell_volume: float,
                   density: float = 1.0, mask: np.ndarray | None = None) -> float:
    """K = ½ ρ Σ |u|² ΔV over the cells in ``mask`` (all cells when None); velocities at centres."""
    e = u_c * u_c + v_c * v_c + w_c * w_c
    if mask is not None:
        e = np.where(mask, e, 0.0)
    return float(0.5 * density * cell_volume * np.sum(e))


def wss_summary(wss: np.ndarray, areas: np.ndarray) -> dict[str, float]:
    """Maximum, 99th percentile and area-weighted mean of a per-face WSS field (Pa)."""
    if wss.shape != areas.shape or wss.size == 0:
        raise ValueError("wss and areas must be non-empty and of the same shape")
    if not np.all(np.isfinite(wss)):
        raise ValueError("non-finite wall shear stress")
    return {"max": float(wss.max()), "p99": float(np.percentile(wss, 99)),
            "mean": float(np.sum(wss * areas) / np.sum(areas))}


def phase_average(t: np.ndarray, x: np.ndarray, period: float, n_phase: int = 200,
                  discard_beats: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Average ``x(t)`` over beats on a phase grid in [0, 1), after discarding the first beats.

    Returns ``(phase, mean, std)``; ``std`` is the beat-to-beat standard deviation, the spread a
    phase-averaged result carries.
    """
    # a beat short of the record by at most its first sample spacing counts as whole (a run from rest
    # records the ends of its steps, t = dt .. N T); np.interp holds the last sample there
    span = t[-1] - t[0] + (t[1] - t[0] if len(t) > 1 else 0.0)
    beats = int(math.floor(span / period + 1e-9))
    if beats - discard_beats < 1:
        raise ValueError(f"need more than {discard_beats} whole beat(s), got {beats}")
    phase = np.arange(n_phase) / n_phase
    rows = []
    for b in range(discard_beats, beats):
        tb = t[0] + (b + phase) * period
        rows.append(np.interp(tb, t, x))
    arr = np.array(rows)
    return phase, arr.mean(axis=0), arr.std(axis=0)
