"""Pulmonary-vein tubes and the cylinders of the pressure plugs at the heart's 0D ends.

``vein_tubes(heart)``: one rigid straight tube per pulmonary-vein hole of ``heart.la_endocardium``,
the hole's ring nodes translated outwards along the inlet's outward normal (``-inward_normals``): the
ring is a circle of ``pv_radius`` projected along that normal onto the atrial spheroid, so the tube is
a cylinder of that radius whose first ring IS the hole's ring (distance 0; the tube and the atrium
share those positions). ``length_mm`` is measured from the ring's centroid. Node rings ``j = 0..m``
(``m`` so that the axial edge is about the ring's edge), ``grid_surface`` triangles; face normals
point out of the lumen (into the wall), like the other wetted surfaces. Metres.

``plug_specs(heart)``: where :class:`solver.coupling.ends.PressurePlug` cylinders go:
``"veins"``: per vein the centre (half the tube length out from the ring's centroid), axis INTO the
atrium (the inward normal), radius the vein radius, length ``min(6 mm, tube length / 2)``: the plug
sits inside its tube with a quarter of the tube clear at each end. ``"aorta"``: the outlet plug on
the descending aorta's centreline, axis along the flow (out of the aorta, the centreline's last
tangent), radius the descending radius, length 12 mm centred 7.5 mm upstream of the outlet ring
(inside its last 15 mm).

Checks (InputError): the tubes stay inside the box (with its margin); no atrial node (off the vein
holes) lies inside a tube or within the LA wall thickness of its side above the ring, and no tube
node lies inside the atrium (winding number of the capped LA surface); the LV wall
(myocardium nodes) and the aorta (nodes) keep at least half the vein radius from every tube node
(k-d tree distances; the winding number makes ``vein_tubes`` take 5.7 s at 1 mm spacing, load 1,
0.04 s at 4 mm). Measured at the defaults (12 mm tubes, spacing 4 / 2 / 1 mm): the tube nodes
more than 3 mm out keep 4.9 / 4.1 / 4.0 mm from the atrium's nodes, every tube node 22.2 mm from
the LV wall and 21.6 mm from the aorta; the two veins at azimuth 120 and 240 deg end 4.1 mm from the
x- face of the box (the margin is 3 mm), so tubes longer than about 13 mm leave the box there.
Not the paper's: the
paper's veins are not described; straight tubes along the inlet normals are our choice.
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import InputError
from solver.geometry.left_heart import LeftHeart, cap_holes
from solver.geometry.winding import winding_number
from solver.structure.mesh import TriangleMesh, face_geometry, grid_surface

#: Outlet plug: length and distance of its centre upstream of the aortic outlet ring (mm).
AORTIC_PLUG_LENGTH_MM = 12.0
AORTIC_PLUG_OFFSET_MM = 7.5
VEIN_PLUG_LENGTH_MM = 6.0


def _min_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two point sets (k-d tree of ``b``)."""
    from scipy.spatial import cKDTree

    return float(cKDTree(b).query(a, k=1)[0].min())


def _check_length(length_mm: float) -> float:
    if isinstance(length_mm, bool) or not isinstance(length_mm, int | float) or not math.isfinite(length_mm) \
            or not length_mm > 0.0:
        raise InputError("length_mm must be a finite number > 0.", field="length_mm")
    return float(length_mm)


def vein_tubes(heart: LeftHeart, length_mm: float = 12.0) -> list[TriangleMesh]:
    """The four rigid vein tubes (m), each starting at its hole's ring and running outwards."""
    if not isinstance(heart, LeftHeart):
        raise InputError("heart must be a LeftHeart.", field="heart")
    L = 1e-3 * _check_length(length_mm)
    inl = heart.pulmonary_inlets
    la = heart.la_endocardium.nodes
    box = heart.box
    lo = np.asarray(box.origin_m) + box.margin_m
    hi = np.asarray(box.origin_m) + np.asarray(box.lengths_m) - box.margin_m
    others = {"LV wall": 1e-3 * heart.myocardium.points, "aorta": heart.aorta.nodes}
    clearance = 0.5 * inl.radius_m
    r_pv, gap = float(inl.radius_m), float(heart.la_wall_thickness_m)
    tubes = []
    in_ring = np.zeros(len(la), dtype=bool)
    for ring in inl.rings:
        in_ring[ring] = True
    la_off = la[~in_ring]
    la_closed = cap_holes(heart.la_endocardium, [heart.coupling.mitral_ring_la, *inl.rings])
    for k, ring in enumerate(inl.rings):
        pts = la[ring]
        d = -np.asarray(inl.inward_normals[k], dtype=float)
        d /= np.linalg.norm(d)
        edge = float(np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1).mean())
        m = max(2, int(math.ceil(L / edge)))
        s = np.linspace(0.0, L, m + 1)
        grid = pts[:, None, :] + s[None, :, None] * d
        mesh = grid_surface(grid, periodic_u=True)
        _, n, _ = face_geometry(mesh.nodes, mesh.faces)
        cen = mesh.nodes[mesh.faces].mean(axis=1)
        rel = cen - inl.centres_m[k]
        radial = rel - (rel @ d)[:, None] * d
        if float(np.einsum("ij,ij->i", n, radial).sum()) < 0.0:
            mesh = TriangleMesh(mesh.nodes, mesh.faces[:, [0, 2, 1]])
        x = mesh.nodes
        if (x < lo - 1e-12).any() or (x > hi + 1e-12).any():
            raise InputError(f"Pulmonary vein {k} leaves the box (with the margin); shorten it.",
                             field="length_mm")
        outer = grid[:, 1:].reshape(-1, 3)
        # the atrium: no node of it (off the vein holes) inside the tube, nor within the LA wall
        # thickness of the tube's side above the ring (the ring's highest point along d)
        c0 = pts.mean(axis=0)
        s_ring = (pts - c0) @ d
        rel = la_off - c0
        s_la = rel @ d
        rad = np.linalg.norm(rel - s_la[:, None] * d, axis=1)
        inside = (rad < r_pv) & (s_la > s_ring.min()) & (s_la < L)
        beside = (rad < r_pv + gap) & (s_la > s_ring.max()) & (s_la < L + gap)
        enters = (np.abs(winding_number(outer, la_closed.nodes, la_closed.faces)) > 0.5).any()
        if inside.any() or beside.any() or enters:
            raise InputError(f"Pulmonary vein {k} runs into the atrium.", field="pv_polar_deg")
        for name, nodes in others.items():
            if _min_distance(outer, nodes) < clearance:
                raise InputError(f"Pulmonary vein {k} runs into the {name}.", field="length_mm")
        tubes.append(mesh)
    return tubes


def plug_specs(heart: LeftHeart, length_mm: float = 12.0) -> dict:
    """Plug cylinders (m): ``{"veins": [{centre_m, axis, radius_m, length_m}] * 4, "aorta": {...}}``,
    for tubes of ``length_mm`` (see the module docstring)."""
    if not isinstance(heart, LeftHeart):
        raise InputError("heart must be a LeftHeart.", field="heart")
    L = 1e-3 * _check_length(length_mm)
    inl = heart.pulmonary_inlets
    la = heart.la_endocardium.nodes
    veins = []
    for k, ring in enumerate(inl.rings):
        n_in = np.asarray(inl.inward_normals[k], dtype=float)
        n_in = n_in / np.linalg.norm(n_in)
        c0 = la[ring].mean(axis=0)
        veins.append({"centre_m": c0 - 0.5 * L * n_in, "axis": n_in, "radius_m": float(inl.radius_m),
                      "length_m": min(1e-3 * VEIN_PLUG_LENGTH_MM, 0.5 * L)})
    cl = heart.aorta_centreline
    t = np.asarray(cl.tangents[-1], dtype=float)
    t = t / np.linalg.norm(t)
    desc = cl.arc_length[-1] - cl.arc_length[cl.segment == 2].min()
    need = 1e-3 * (AORTIC_PLUG_OFFSET_MM + 0.5 * AORTIC_PLUG_LENGTH_MM)
    if desc < need:
        raise InputError(f"The descending aorta ({1e3 * desc:.1f} mm) is shorter than the outlet plug "
                         f"needs ({1e3 * need:.1f} mm).", field="descending_length_mm")
    aorta = {"centre_m": cl.points[-1] - 1e-3 * AORTIC_PLUG_OFFSET_MM * t, "axis": t,
             "radius_m": float(cl.radii[-1]), "length_m": 1e-3 * AORTIC_PLUG_LENGTH_MM}
    return {"veins": veins, "aorta": aorta}


__all__ = ["plug_specs", "vein_tubes"]
