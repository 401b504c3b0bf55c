"""Closed and open shapes of the left heart's valve leaflets: the ends of the reduced-order opening path.

The reduced-order leaflets of :mod:`solver.coupling.cusps` move along ``x(q) = x_closed + q (x_open -
x_closed)``. This module gives both ends for the left heart of :func:`solver.geometry.left_heart.left_heart`.

Mitral valve (:func:`mitral_configurations`). The geometry's leaflets are straight ruled columns from
the annulus, tilted ``mitral_leaflet_angle_deg`` (25 deg) from the axis towards the centre of the orifice:
a half-open shape (its projection leaves 32 % of the annulus area open, 2.5 and 2 mm meshes). Neither end
of the path is that shape; both keep the annulus nodes, the column structure (one straight column of
``n_v`` nodes per annulus node, node fractions ``v`` along it unchanged) and the faces:

- CLOSED (coapted, systole): the two leaflets meet on one coaptation curve ``X(u)``, ``u`` in [0, 1]
  from the commissure at -arc/2 to the one at +arc/2 (anterior column ``xi`` has ``u = xi``, posterior
  ``u = 1 - xi``; the commissure columns, shared by both leaflets, are ``u = 0, 1``). ``X(u)`` lies, in
  projection along the mitral axis, on the chord from the posterior annulus point ``P(u)`` to the
  anterior one ``A(u)`` at the fraction ``COAPTATION_FRACTION`` (0.22) from ``P``, at a depth into the
  ventricle that keeps the posterior column's length (the anterior column is then 0.7-1.0 of its
  length; the model has no membrane mechanics, so only the marker spacing feels it). Chords of
  different ``u`` are nested (their end points do not interleave on the annulus), so the projections
  of the columns do not fold and the two leaflets tile the orifice: covered fraction 0.984 (2.5 mm mesh)
  and 0.989 (2 mm), the rest slivers between the two free-edge polylines, which share the curve but not
  the nodes (gap well below 0.25 mm, sealed by the diffuse interface). Mean displacement of the mobile
  nodes closed -> open: anterior 3.9 mm, posterior 2.6 mm.
- OPEN (diastole): every column straight along ``-cos(theta) n + sin(theta) e_r`` (``n`` the mitral axis
  into the atrium, ``e_r`` radial outwards), its length kept: swung about the annulus into the
  ventricle, ``theta`` from ``OPEN_ANGLE_COMMISSURE_DEG`` (-18 deg) at the commissures to
  ``OPEN_ANGLE_DEG`` mid-leaflet: posterior +15 deg (towards the wall), anterior -40 deg (inwards).
  The anterior leaflet CANNOT swing to the wall in this geometry: it hangs along the aorto-mitral
  curtain (the base membrane from the raised anterior annulus down to the aortic ring, 13 mm lower and
  8 mm away), and the geometry's own half-open leaflet is only 1-2 mm off it; -40 deg is the widest
  opening that keeps one cell (2.5 mm) from the LV endocardium on the distal half of every column
  (v >= 0.5; nodes next to the annulus lie on the endocardium by construction). Projected open area
  0.676 of the annulus area (2.5 mm mesh; 0.683 at 2 mm), not the annulus area. Measured clearances
  (2.5 mm mesh), distal half to the LV endocardium: 2.44 mm closed (q = 0), 2.57 mm open, >= 2.44 mm
  along the path (the commissure columns); every node to the aorta >= 5.1 mm, to the aortic cusps
  (closed or open) >= 7.0 mm. No edge of one leaflet crosses the other for q >= 0.1 (at q = 0 the free
  edges touch, and the two polylines of the one coaptation curve cross within the sliver gap).

Aortic valve (:func:`aortic_cusps`, :func:`aortic_configurations`): the valve level's cusps rebuilt in
the heart's frame with the band from a blocked fraction (as :func:`solver.coupling.root_scene.
build_root_scene` applies the Case), the open shape from :func:`solver.geometry.leaflets.
open_configuration` applied in the root frame (the heart's cusps are the root frame's translated to
the annulus), so nothing of it is copied here.

Not the paper's: the paper's leaflets are full FSI membranes; these shapes are the two ends of a
one-coordinate path, chosen here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numba import njit

from solver.errors import InputError
from solver.geometry.leaflets import Leaflet, LeafletParameters, Stenosis, aortic_leaflets, open_configuration
from solver.geometry.left_heart import LeftHeart, MitralLeaflet

#: Projected position of the coaptation curve on the chord from the posterior to the anterior annulus
#: point (fraction from the posterior side): 0.22 keeps the anterior leaflet near its length mid-valve
#: (a fully length-preserving coaptation, two circles of the two lengths, is at 0.21 there).
COAPTATION_FRACTION = 0.22
#: Open angles (deg) of the columns from the inward axis towards the wall: mid-leaflet per leaflet,
#: and at the commissures (shared by both leaflets).
OPEN_ANGLE_DEG = {"anterior": -40.0, "posterior": 15.0}
OPEN_ANGLE_COMMISSURE_DEG = -18.0


def mitral_frame(heart: LeftHeart) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``(centre_m, axis, e1, e2, radius_m)`` of the mitral annulus (axis from the LV into the LA, e1
    towards the aorta)."""
    p = heart.params
    return (1e-3 * p.mitral_centre_mm, p.mitral_axis, p.mitral_e1, np.array([0.0, 1.0, 0.0]),
            0.5e-3 * p.mitral_diameter_mm)


def leaflet_columns(lf: MitralLeaflet) -> tuple[np.ndarray, np.ndarray]:
    """Node indices (n_cols, n_v) of the leaflet's straight columns (column 0 the annulus node) and the
    node fractions v along them."""
    n = lf.mesh.n_nodes
    n_cols = len(lf.annulus)
    n_v = n // n_cols
    idx = np.arange(n).reshape(n_cols, n_v)
    if not np.array_equal(idx[:, 0], lf.annulus):
        raise InputError("The mitral leaflet's mesh is not one column per annulus node.",
                         field="mitral_leaflets")
    x = lf.mesh.nodes[idx]
    d = np.linalg.norm(x - x[:, :1], axis=2)
    v = d / np.maximum(d[:, -1:], 1e-300)
    return idx, v


def _azimuth(heart: LeftHeart, pts: np.ndarray) -> np.ndarray:
    c, _, e1, e2, _ = mitral_frame(heart)
    r = pts - c
    return np.unwrap(np.arctan2(r @ e2, r @ e1))


def mitral_configurations(heart: LeftHeart, coaptation_fraction: float = COAPTATION_FRACTION,
                          open_angle_deg: dict[str, float] | None = None,
                          open_angle_commissure_deg: float = OPEN_ANGLE_COMMISSURE_DEG
                          ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(closed_nodes_m, open_nodes_m)]`` for (anterior, posterior), same node order and faces as the
    leaflets' meshes, annulus nodes unchanged (module docstring)."""
    if not 0.0 < coaptation_fraction < 1.0:
        raise InputError("coaptation_fraction must be in (0, 1).", field="coaptation_fraction")
    angles = dict(OPEN_ANGLE_DEG if open_angle_deg is None else open_angle_deg)
    c, n, e1, e2, R = mitral_frame(heart)
    ant, post = heart.mitral_leaflets
    cols = [leaflet_columns(lf) for lf in (ant, post)]
    ann = [lf.mesh.nodes[lf.annulus] for lf in (ant, post)]
    phis = [_azimuth(heart, a) for a in ann]
    lengths = [np.linalg.norm(lf.mesh.nodes[ix[:, -1]] - lf.mesh.nodes[ix[:, 0]], axis=1)
               for lf, (ix, _) in zip((ant, post), cols, strict=True)]
    pa0, pa1 = phis[0][0], phis[0][-1]
    span_p = 2.0 * math.pi - (pa1 - pa0)

    def circle(phi: np.ndarray) -> np.ndarray:
        return c + R * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)

    xi_p = (phis[1] - phis[1][0]) / (phis[1][-1] - phis[1][0])

    def coaptation(u: np.ndarray) -> np.ndarray:
        """X(u): on the chord P(u) -> A(u), depth from the posterior column's length at u."""
        A = circle(pa0 + u * (pa1 - pa0))
        P = circle(pa1 + (1.0 - u) * span_p)
        L_p = np.interp(1.0 - u, xi_p, lengths[1])
        a_p = coaptation_fraction * np.linalg.norm(A - P, axis=1)
        depth = np.sqrt(np.maximum(L_p ** 2 - a_p ** 2, 0.0))
        return P + coaptation_fraction * (A - P) - depth[:, None] * n

    out = []
    for k, lf in enumerate((ant, post)):
        idx, v = cols[k]
        xi = (phis[k] - phis[k][0]) / (phis[k][-1] - phis[k][0])
        u = xi if k == 0 else 1.0 - xi
        X = coaptation(u)
        A = ann[k]
        closed = lf.mesh.nodes.copy()
        closed[idx] = A[:, None, :] + v[:, :, None] * (X - A)[:, None, :]
        th_m = math.radians(angles[lf.name])
        th_c = math.radians(open_angle_commissure_deg)
        th = th_c + (th_m - th_c) * np.sin(np.pi * xi)
        er = A - c
        er -= (er @ n)[:, None] * n
        er /= np.linalg.norm(er, axis=1, keepdims=True)
        d = -np.cos(th)[:, None] * n + np.sin(th)[:, None] * er
        opened = lf.mesh.nodes.copy()
        opened[idx] = A[:, None, :] + (v * lengths[k][:, None])[:, :, None] * d[:, None, :]
        out.append((closed, opened))
    return out


def mitral_area_m2(heart: LeftHeart) -> float:
    return math.pi * mitral_frame(heart)[4] ** 2


def projected_open_area(heart: LeftHeart, nodes: list[np.ndarray], resolution: int = 400) -> float:
    """Open area (m^2) of the mitral annulus disc not covered by the leaflets' projections along the axis."""
    from solver.metrics.flow3d import geometric_orifice_area
    c, n, _, _, R = mitral_frame(heart)
    offs = np.cumsum([0] + [len(x) for x in nodes])[:-1]
    verts = np.concatenate(nodes)
    tris = np.concatenate([lf.mesh.faces + o for lf, o in zip(heart.mitral_leaflets, offs, strict=True)])
    return geometric_orifice_area(verts, tris, c, n, R, resolution)


# ---- aortic cusps ---------------------------------------------------------------------------------


def aortic_annulus_centre_m(heart: LeftHeart) -> np.ndarray:
    """Where the root frame's origin (annulus centre, axis +z) sits in the heart's frame."""
    p = heart.params
    return 1e-3 * (p.aortic_centre_mm + np.array([0.0, 0.0, p.lvot_length_mm]))


def aortic_cusps(heart: LeftHeart, blocked_fraction: float) -> list[Leaflet]:
    """The heart's three cusps rebuilt with the band blocking ``blocked_fraction`` of the annulus (as the
    valve level applies the Case: ``Stenosis(blocked_fraction=case.resolved_blocked_fraction)``), the
    same ``n_s x n_t`` grid and thickness (grading ratio read off the heart's cusps), in the heart frame."""
    if not (math.isfinite(blocked_fraction) and 0.0 <= blocked_fraction < 1.0):
        raise InputError("blocked_fraction must be in [0, 1).", field="blocked_fraction")
    ref = heart.aortic_leaflets[0]
    n_s = len(np.unique(np.round(ref.s, 12)))
    n_t = ref.mesh.n_nodes // n_s
    h = ref.thickness_m
    lp = LeafletParameters(thickness_mm=heart.params.aortic_leaflet_thickness_mm,
                           thickness_ratio=float(h.max() / h.min()))
    cusps = aortic_leaflets(heart.params.root_parameters(), lp, Stenosis(blocked_fraction=blocked_fraction),
                            n_s=n_s, n_t=n_t)
    ann = aortic_annulus_centre_m(heart)
    return [replace(cp, mesh=cp.mesh.with_nodes(cp.mesh.nodes + ann)) for cp in cusps]


def aortic_configurations(heart: LeftHeart, blocked_fraction: float,
                          cusps: list[Leaflet] | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """``[(closed_nodes_m, open_nodes_m)]`` per aortic cusp: closed the cusp of :func:`aortic_cusps`,
    open :func:`open_configuration` (mobile part swung parallel to the axis about the band's edge; the
    band frozen), evaluated in the root frame and moved back to the annulus."""
    cusps = aortic_cusps(heart, blocked_fraction) if cusps is None else cusps
    root = heart.params.root_parameters()
    lp = LeafletParameters(thickness_mm=heart.params.aortic_leaflet_thickness_mm)
    ann = aortic_annulus_centre_m(heart)
    out = []
    for k, cp in enumerate(cusps):
        local = replace(cp, mesh=cp.mesh.with_nodes(cp.mesh.nodes - ann))
        out.append((cp.mesh.nodes.copy(), open_configuration(local, root, lp, k=k) + ann))
    return out


# ---- geometric checks -----------------------------------------------------------------------------


@njit(cache=True)
def _point_triangle_distance(p, a, b, c):
    """Distance from p to triangle abc (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0.0 and d2 <= 0.0:
        q0, q1, q2 = a[0], a[1], a[2]
    else:
        bp0, bp1, bp2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
        d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
        d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
        cp0, cp1, cp2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
        d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
        d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            q0, q1, q2 = b[0], b[1], b[2]
        elif d6 >= 0.0 and d5 <= d6:
            q0, q1, q2 = c[0], c[1], c[2]
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            w = d1 / (d1 - d3)
            q0, q1, q2 = a[0] + w * ab0, a[1] + w * ab1, a[2] + w * ab2
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            w = d2 / (d2 - d6)
            q0, q1, q2 = a[0] + w * ac0, a[1] + w * ac1, a[2] + w * ac2
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            q0, q1, q2 = b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]), b[2] + w * (c[2] - b[2])
        else:
            den = 1.0 / (va + vb + vc)
            v = vb * den
            w = vc * den
            q0 = a[0] + ab0 * v + ac0 * w
            q1 = a[1] + ab1 * v + ac1 * w
            q2 = a[2] + ab2 * v + ac2 * w
    return math.sqrt((p[0] - q0) ** 2 + (p[1] - q1) ** 2 + (p[2] - q2) ** 2)


@njit(cache=True)
def _surface_distance(points, nodes, faces, out):
    for i in range(points.shape[0]):
        best = np.inf
        for f in range(faces.shape[0]):
            a, b, c = nodes[faces[f, 0]], nodes[faces[f, 1]], nodes[faces[f, 2]]
            d = _point_triangle_distance(points[i], a, b, c)
            if d < best:
                best = d
        out[i] = best


def surface_distance(points: np.ndarray, nodes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Distance (m) from each point to the nearest triangle of the surface (brute force)."""
    out = np.empty(len(points))
    _surface_distance(np.ascontiguousarray(points, float), np.ascontiguousarray(nodes, float),
                      np.ascontiguousarray(faces, np.int64), out)
    return out


@njit(cache=True)
def _count_crossings(x0, e, nodes, faces, skip_edge, skip_face, out):
    """Edges (x0[e[:, 0]] -> x0[e[:, 1]]) crossing triangles strictly inside (Moller-Trumbore with an
    interior margin); pairs where ``skip_edge[i]`` or ``skip_face[f]`` are left out."""
    eps = 1e-9
    for i in range(e.shape[0]):
        if skip_edge[i]:
            continue
        p = x0[e[i, 0]]
        d = x0[e[i, 1]] - p
        for f in range(faces.shape[0]):
            if skip_face[f]:
                continue
            a = nodes[faces[f, 0]]
            e1 = nodes[faces[f, 1]] - a
            e2 = nodes[faces[f, 2]] - a
            h = np.cross(d, e2)
            det = np.dot(e1, h)
            if abs(det) < 1e-30:
                continue
            s = p - a
            uu = np.dot(s, h) / det
            if uu <= eps or uu >= 1.0 - eps:
                continue
            qv = np.cross(s, e1)
            vv = np.dot(d, qv) / det
            if vv <= eps or uu + vv >= 1.0 - eps:
                continue
            tt = np.dot(e2, qv) / det
            if eps < tt < 1.0 - eps:
                out[0] += 1


def edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2) of a triangulation."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def crossings(nodes_a: np.ndarray, faces_a: np.ndarray, nodes_b: np.ndarray, faces_b: np.ndarray,
              tol: float = 1e-9) -> int:
    """Number of (edge of a, triangle of b) pairs that cross, both ways round, leaving out edges and
    triangles with a node that coincides (within ``tol``) with a node of the other surface (shared
    commissure columns, touching free edges)."""
    total = 0
    for xa, fa, xb, fb in ((nodes_a, faces_a, nodes_b, faces_b), (nodes_b, faces_b, nodes_a, faces_a)):
        touch_a = surface_distance(xa, xb, fb) < tol
        touch_b = surface_distance(xb, xa, fa) < tol
        e = edges(fa)
        out = np.zeros(1, dtype=np.int64)
        _count_crossings(np.ascontiguousarray(xa, float), e, np.ascontiguousarray(xb, float),
                         np.ascontiguousarray(fb, np.int64), touch_a[e].any(axis=1), touch_b[fb].any(axis=1),
                         out)
        total += int(out[0])
    return total
