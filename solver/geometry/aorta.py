"""The aorta of the left heart: aortic root (from :mod:`solver.geometry.aortic_root`) continued by a
planar arch and the descending thoracic aorta, swept along a centreline as one open tube.

The root keeps its own frame (axis +z, ``phi`` from +x); the arch turns by ``arch_angle`` in the
vertical plane that holds +z and the horizontal direction ``d = (cos psi, sin psi, 0)``; the
descending aorta is straight and continues the arch's end tangent. Cross-sections are circles in the
rotation-minimising frame of the centreline (for a planar curve: the frame rotated about the plane's
normal), so the first swept ring is the root's last ring node for node. The radius tapers linearly
from the sinotubular radius to the descending radius along the arch. Lengths in mm here, meshes in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.geometry.aortic_root import AorticRootParameters, aortic_root_mesh
from solver.structure.mesh import TriangleMesh, grid_surface


@dataclass(frozen=True)
class AortaCentreline:
    """Centreline samples (m): points (K, 3), unit tangents (K, 3), lumen radii (K,), arc length (K,)
    from the root's inlet ring; ``segment`` (K,) 0 root + ascending, 1 arch, 2 descending."""

    points: np.ndarray
    tangents: np.ndarray
    radii: np.ndarray
    arc_length: np.ndarray
    segment: np.ndarray


def _rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of the vector ``v`` (3,) about the unit ``axis`` by each ``angle`` (K,)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


def aorta_mesh(root: AorticRootParameters, inlet_centre_m: np.ndarray, arch_radius_mm: float,
               arch_angle_deg: float, arch_azimuth_deg: float, descending_length_mm: float,
               descending_diameter_mm: float, spacing_mm: float
               ) -> tuple[TriangleMesh, int, AortaCentreline, np.ndarray]:
    """Root + arch + descending aorta as one tube open at both ends.

    ``inlet_centre_m`` is where the root's lowest ring (``z = -lvot_length``) is centred. Returns the
    mesh, its ring size ``n_phi`` (node ``i * n_rings + j`` is azimuth ``i``, ring ``j``; ring 0 is the
    inlet, the last ring the outlet), the centreline and the inlet-ring node indices (by azimuth)."""
    base = aortic_root_mesh(root, spacing_mm)
    z0, z1 = root.z_range_m()
    n_phi = int(np.count_nonzero(np.isclose(base.nodes[:, 2], z0, rtol=0.0, atol=1e-12)))
    n_root = base.n_nodes // n_phi
    grid = base.nodes.reshape(n_phi, n_root, 3).copy()
    shift = np.asarray(inlet_centre_m, dtype=float) - np.array([0.0, 0.0, z0])
    grid += shift
    h = 1e-3 * spacing_mm
    r0 = 0.5e-3 * root.stj_diameter_mm
    r1 = 0.5e-3 * descending_diameter_mm
    R = 1e-3 * arch_radius_mm
    ang = math.radians(arch_angle_deg)
    psi = math.radians(arch_azimuth_deg)
    d = np.array([math.cos(psi), math.sin(psi), 0.0])
    ez = np.array([0.0, 0.0, 1.0])
    axis = np.cross(ez, d)  # the arch plane's normal: rotating +z about it turns it towards d
    top = shift + np.array([0.0, 0.0, z1])
    centre = top + R * d
    n_arch = max(4, int(math.ceil(R * ang / h)))
    a = np.linspace(0.0, ang, n_arch + 1)[1:]
    p_arch = centre + _rotate(top - centre, axis, a)
    r_arch = r0 + (r1 - r0) * a / ang
    t_end = _rotate(ez, axis, np.array([ang]))[0]
    L = 1e-3 * descending_length_mm
    n_desc = max(2, int(math.ceil(L / h)))
    sd = np.linspace(0.0, L, n_desc + 1)[1:]
    p_desc = p_arch[-1] + sd[:, None] * t_end
    pts = np.concatenate([p_arch, p_desc])
    rad = np.concatenate([r_arch, np.full(n_desc, r1)])
    rot = np.concatenate([a, np.full(n_desc, ang)])
    ex = np.array([1.0, 0.0, 0.0])
    ey = np.array([0.0, 1.0, 0.0])
    N = _rotate(ex, axis, rot)
    B = _rotate(ey, axis, rot)
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    ring = (np.cos(phi)[:, None, None] * N[None] + np.sin(phi)[:, None, None] * B[None]) * rad[None, :, None]
    sweep = pts[None] + ring
    full = np.concatenate([grid, sweep], axis=1)
    mesh = grid_surface(full.reshape(-1, 3).reshape(full.shape), periodic_u=True)
    # centreline: root axis (one sample per root ring), then the arch and descending samples
    zr = grid[0, :, 2]
    p_root = np.stack([np.full_like(zr, shift[0]), np.full_like(zr, shift[1]), zr], axis=1)
    r_root = np.linalg.norm(grid[..., :2] - shift[:2], axis=2).mean(axis=0)
    cpts = np.concatenate([p_root, pts])
    tang = np.concatenate([np.tile(ez, (len(zr), 1)), _rotate(ez, axis, rot)])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cpts, axis=0), axis=1))])
    seg = np.concatenate([np.zeros(len(zr), int), np.ones(n_arch, int), np.full(n_desc, 2)])
    cl = AortaCentreline(cpts, tang, np.concatenate([r_root, rad]), arc, seg)
    inlet = np.arange(n_phi) * full.shape[1]
    return mesh, n_phi, cl, inlet.astype(np.int64)
