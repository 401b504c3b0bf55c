"""Left heart geometry: volumes, orifices, aorta, box, fibres, mesh validity, coupling, bad inputs.

Tolerances are measured (coarse spacings, see each test); the LV cavity at 4 / 3 / 2 / 1 mm is
124.9 / 125.1 / 125.4 / 125.6 mL and the LA 39.0 / 39.3 / 39.5 / 39.6 mL at the defaults.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from solver.errors import InputError
from solver.geometry import LeftHeartParameters, cap_holes, left_heart
from solver.geometry.winding import winding_number
from solver.structure.mesh import enclosed_volume, face_geometry

P0 = LeftHeartParameters()


@pytest.fixture(scope="module")
def heart():
    return left_heart(P0, spacing_mm=4.0)


@pytest.fixture(scope="module")
def heart3():
    return left_heart(P0, spacing_mm=3.0)


def _winding(points: np.ndarray, mesh) -> np.ndarray:
    return winding_number(points, mesh.nodes, mesh.faces)


def _closed(h):
    c = h.coupling
    n_rings = h.aorta.n_nodes // len(c.aortic_ring_aorta)
    lv = cap_holes(h.lv_endocardium, [c.mitral_ring_lv, c.aortic_ring_lv])
    la = cap_holes(h.la_endocardium, [c.mitral_ring_la, *h.pulmonary_inlets.rings])
    ao = cap_holes(h.aorta, [c.aortic_ring_aorta, c.aortic_ring_aorta + n_rings - 1])
    return lv, la, ao


def test_default_box_is_the_papers_grid(heart):
    b = heart.box
    assert b.nodes == (257, 257, 343)
    assert b.lengths_m[:2] == pytest.approx([0.120, 0.120])
    assert b.spacing_m == pytest.approx(0.120 / 256)
    assert b.lengths_m[2] == pytest.approx(342 * 0.120 / 256)  # 160.3 mm, evenly spaced
    assert b.margin_m == pytest.approx(1e-3 * P0.box_margin_mm)


def test_cavity_volumes_at_defaults(heart3):
    assert heart3.lv_cavity_volume_ml() == pytest.approx(125.0, rel=0.05)
    assert heart3.la_cavity_volume_ml() == pytest.approx(40.0, rel=0.05)
    # the LA mesh against its analytic truncated spheroid (the flat vein caps cost ~1 %; measured 0.987)
    assert heart3.la_cavity_volume_ml() / P0.la_spheroid_volume_ml() == pytest.approx(0.987, abs=0.006)
    # the capped surfaces are closed and outward (positive volume)
    for m in _closed(heart3):
        assert not m.boundary_nodes.any()
        assert enclosed_volume(m.nodes, m.faces) > 0


@pytest.mark.parametrize("change", [{"lv_long_semi_axis_mm": 55.0}, {"lv_equatorial_radius_mm": 28.0},
                                    {"lv_base_height_mm": 8.0}])
def test_lv_volume_follows_the_ellipsoid(heart3, change):
    p = replace(P0, **change)
    dv_mesh = left_heart(p, 3.0).lv_cavity_volume_ml() - heart3.lv_cavity_volume_ml()
    dv_exact = p.lv_ellipsoid_volume_ml() - P0.lv_ellipsoid_volume_ml()
    # measured: 0.2 %, 2.8 %, 1.1 % (the base membrane moves with the base radius)
    assert dv_mesh == pytest.approx(dv_exact, rel=0.05)


@pytest.mark.parametrize("change", [{"la_equatorial_semi_axis_mm": 24.0}, {"la_polar_semi_axis_mm": 24.0}])
def test_la_volume_scales(heart3, change):
    p = replace(P0, **change)
    ratio = left_heart(p, 3.0).la_cavity_volume_ml() / heart3.la_cavity_volume_ml()
    assert ratio == pytest.approx(p.la_spheroid_volume_ml() / P0.la_spheroid_volume_ml(), rel=0.005)


def test_orifice_diameters_and_the_mitral_aortic_angle(heart):
    c = heart.coupling
    m = heart.lv_endocardium.nodes[c.mitral_ring_lv] * 1e3
    centre = m.mean(axis=0)
    assert np.linalg.norm(m - centre, axis=1) == pytest.approx(12.0, abs=1e-9)
    n = heart.params.mitral_axis
    assert np.abs((m - centre) @ n).max() < 1e-9  # planar, perpendicular to the mitral axis
    assert math.degrees(math.acos(n[2])) == pytest.approx(P0.mitral_aortic_angle_deg)
    a = heart.aorta.nodes[c.aortic_ring_aorta] * 1e3
    assert np.linalg.norm(a - a.mean(axis=0), axis=1) == pytest.approx(10.0, abs=1e-9)
    assert np.ptp(a[:, 2]) < 1e-9  # the aortic axis is +z
    # the cusps attach at the 20 mm annulus
    for cusp in heart.aortic_leaflets:
        att = cusp.mesh.nodes[cusp.t <= 1e-12] * 1e3
        ring = att[np.isclose(att[:, 2], att[:, 2].min())]
        assert np.hypot(*(ring[:, :2] - a.mean(axis=0)[:2]).T) == pytest.approx(10.0, abs=1e-6)
        assert cusp.thickness_m == pytest.approx(1.5e-3)
    for leaf in heart.mitral_leaflets:
        assert leaf.thickness_m == pytest.approx(2e-3)


def test_mitral_leaflets(heart):
    ant, post = heart.mitral_leaflets
    n_ring = len(heart.coupling.mitral_ring_lv)
    # together the two annuli cover the ring, sharing the two commissure nodes
    assert len(set(ant.ring_index) | set(post.ring_index)) == n_ring
    assert len(set(ant.ring_index) & set(post.ring_index)) == 2
    assert len(ant.ring_index) - 1 == pytest.approx(n_ring * P0.mitral_anterior_arc_deg / 360.0, abs=1.0)
    # the commissural edges coincide node for node
    na, npo = len(ant.annulus), len(post.annulus)
    ga, gp = ant.mesh.nodes.reshape(na, -1, 3), post.mesh.nodes.reshape(npo, -1, 3)
    assert np.abs(ga[0] - gp[-1]).max() < 1e-15 and np.abs(ga[-1] - gp[0]).max() < 1e-15
    for leaf, length in ((ant, P0.mitral_anterior_length_mm), (post, P0.mitral_posterior_length_mm)):
        ring = heart.lv_endocardium.nodes[heart.coupling.mitral_ring_lv[leaf.ring_index]]
        assert np.abs(leaf.mesh.nodes[leaf.annulus] - ring).max() == 0.0
        assert leaf.clamped.sum() == len(leaf.annulus)
        # longest line from the annulus: the leaflet's length (mm)
        d = np.linalg.norm(leaf.mesh.nodes - leaf.mesh.nodes[leaf.annulus].repeat(
            leaf.mesh.n_nodes // len(leaf.annulus), axis=0), axis=1)
        assert d.max() * 1e3 == pytest.approx(length, rel=0.02)


def test_aorta_turns_180_degrees_with_the_given_diameters(heart):
    cl = heart.aorta_centreline
    assert cl.tangents[0] @ cl.tangents[-1] == pytest.approx(-1.0, abs=1e-12)
    arch = cl.segment == 1
    turn = math.degrees(math.acos(np.clip(cl.tangents[arch][-1] @ cl.tangents[0], -1, 1)))
    assert turn == pytest.approx(180.0, abs=1e-9)
    n_phi = len(heart.coupling.aortic_ring_aorta)
    grid = heart.aorta.nodes.reshape(n_phi, -1, 3)
    assert grid.shape[1] == len(cl.points)
    radius = np.linalg.norm(grid - cl.points[None], axis=2)  # ring j about centreline sample j
    desc = cl.segment == 2
    assert 2e3 * radius[:, desc] == pytest.approx(P0.descending_diameter_mm, abs=1e-9)
    top_of_root = np.nonzero(cl.segment == 0)[0][-1]
    assert 2e3 * radius[:, top_of_root] == pytest.approx(P0.stj_diameter_mm, abs=1e-9)
    # rings stay perpendicular to the centreline through the arch
    along = np.einsum("pkc,kc->pk", grid[:, arch] - cl.points[arch][None], cl.tangents[arch])
    assert np.abs(along).max() < 1e-12
    # the arch angle is a parameter
    h = left_heart(replace(P0, arch_angle_deg=120.0, descending_length_mm=15.0), 4.0)
    assert h.aorta_centreline.tangents[0] @ h.aorta_centreline.tangents[-1] == pytest.approx(-0.5)


def test_everything_inside_the_box_with_the_margin(heart):
    parts = [1e-3 * heart.myocardium.points, heart.lv_endocardium.nodes, heart.la_endocardium.nodes,
             heart.aorta.nodes, *(leaf.mesh.nodes for leaf in heart.mitral_leaflets),
             *(c.mesh.nodes for c in heart.aortic_leaflets), heart.pulmonary_inlets.centres_m]
    x = np.concatenate(parts)
    b = heart.box
    assert (x >= b.origin_m + b.margin_m - 1e-12).all()
    assert (x <= b.origin_m + b.lengths_m - b.margin_m + 1e-12).all()
    # the apex is the lowest point, on the LV axis
    lowest = 1e-3 * heart.myocardium.points[np.argmin(heart.myocardium.points[:, 2])]
    assert lowest * 1e3 == pytest.approx([P0.lv_axis_x_mm, P0.lv_axis_y_mm, P0.lv_apex_z_mm])


def test_parts_do_not_overlap(heart):
    lv, la, ao = _closed(heart)
    c = heart.coupling
    for leaf in heart.mitral_leaflets:
        assert _winding(leaf.mesh.nodes[~leaf.clamped], lv) == pytest.approx(1.0, abs=1e-9)
    for cusp in heart.aortic_leaflets:
        assert _winding(cusp.mesh.nodes[~cusp.clamped], ao) == pytest.approx(1.0, abs=1e-9)
    not_inlet = np.setdiff1d(np.arange(heart.aorta.n_nodes), c.aortic_ring_aorta)
    la_free = np.setdiff1d(np.arange(heart.la_endocardium.n_nodes), c.mitral_ring_la)
    lv_free = np.setdiff1d(np.arange(heart.lv_endocardium.n_nodes),
                           np.concatenate([c.mitral_ring_lv, c.aortic_ring_lv]))
    for pts, other in ((heart.aorta.nodes[not_inlet], lv), (heart.aorta.nodes[not_inlet], la),
                       (heart.la_endocardium.nodes[la_free], lv), (heart.la_endocardium.nodes[la_free], ao),
                       (heart.lv_endocardium.nodes[lv_free], la), (heart.lv_endocardium.nodes[lv_free], ao)):
        assert np.abs(_winding(pts, other)).max() < 1e-9
    # the descending aorta passes outside the epicardium (ellipsoid level > 1; measured 1.25)
    p = heart.params
    x = heart.aorta.nodes * 1e3 - np.array([p.lv_axis_x_mm, p.lv_axis_y_mm, p.lv_equator_z_mm])
    below = x[:, 2] < p.lv_base_height_mm
    level = ((x[below, 0] ** 2 + x[below, 1] ** 2) / p.lv_epi_radius_mm ** 2
             + (x[below, 2] / p.lv_epi_long_mm) ** 2)
    assert below.any() and level.min() > 1.1


def test_fibres_unit_tangent_and_helix_rule(heart):
    m = heart.myocardium
    assert np.abs(np.linalg.norm(m.fibres, axis=1) - 1.0).max() < 1e-12
    x = m.points[m.cells]
    t = m.node_fields["transmural"]
    J = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=1)
    dt = t[m.cells[:, 1:]] - t[m.cells[:, :1]]
    g = np.linalg.solve(J, dt[..., None])[..., 0]  # P1 gradient of the transmural coordinate
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    # tangent to the wall: measured max |f . grad t| 0.059 at 4 mm, 0.042 at 3 mm (P1 gradient error)
    assert np.abs(np.einsum("ij,ij->i", g, m.fibres)).max() < 0.08
    # helix angle measured against the local circumferential direction about the LV axis
    p = heart.params
    rel = x.mean(axis=1) - np.array([p.lv_axis_x_mm, p.lv_axis_y_mm, 0.0])
    ec = np.stack([-rel[:, 1], rel[:, 0], np.zeros(len(rel))], axis=1)
    ec -= np.einsum("ij,ij->i", ec, g)[:, None] * g
    ec /= np.linalg.norm(ec, axis=1, keepdims=True)
    el = np.cross(g, ec)
    helix = np.degrees(np.arctan2(np.einsum("ij,ij->i", m.fibres, el), np.einsum("ij,ij->i", m.fibres, ec)))
    rule = p.lv_helix_endo_deg + (p.lv_helix_epi_deg - p.lv_helix_endo_deg) * t[m.cells].mean(axis=1)
    assert np.abs(helix - rule).max() < 0.2  # measured 0.066 deg at 4 mm
    # LA and leaflet fibres lie in their membranes
    for mesh, fib in ((heart.la_endocardium, heart.la_wall.fibres),
                      *((leaf.mesh, leaf.fibre) for leaf in heart.mitral_leaflets)):
        _, n, _ = face_geometry(mesh.nodes, mesh.faces)
        assert np.abs(np.linalg.norm(fib, axis=1) - 1).max() < 1e-12
        assert np.abs(np.einsum("ij,ij->i", n, fib)).max() < 1e-9


def test_meshes_are_valid(heart):
    m = heart.myocardium
    x = m.points[m.cells]
    vol = np.einsum("ij,ij->i", x[:, 1] - x[:, 0], np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 0])) / 6
    edges = np.stack([np.linalg.norm(x[:, i] - x[:, j], axis=1)
                      for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))], axis=1)
    quality = 6 * math.sqrt(2) * vol / edges.max(axis=1) ** 3  # 1 for a regular tet
    assert quality.min() > 0.2  # all positively oriented; measured 0.24 (0.27 for a Kuhn cube tet)
    assert len(np.unique(np.sort(m.cells, axis=1), axis=0)) == len(m.cells)
    # conforming: each tet face is shared by at most two tets and the faces of one tet only lie on
    # the endocardium, epicardium or base plane
    f = np.sort(np.concatenate([m.cells[:, [1, 2, 3]], m.cells[:, [0, 2, 3]], m.cells[:, [0, 1, 3]],
                                m.cells[:, [0, 1, 2]]]), axis=1)
    faces, counts = np.unique(f, axis=0, return_counts=True)
    assert counts.max() == 2
    t, s = m.node_fields["transmural"][faces[counts == 1]], m.node_fields["s"][faces[counts == 1]]
    assert ((t == 0).all(axis=1) | (t == 1).all(axis=1) | (s == 1).all(axis=1)).all()
    # no overlaps or gaps: the tets fill the analytic shell (measured -0.43 % at 4 mm, -0.11 % at 2 mm)
    p = heart.params

    def trunc(a, c, h):
        return math.pi * a * a * ((h + c) - (h ** 3 + c ** 3) / (3 * c * c))

    shell = (trunc(p.lv_epi_radius_mm, p.lv_epi_long_mm, p.lv_base_height_mm)
             - trunc(p.lv_equatorial_radius_mm, p.lv_long_semi_axis_mm, p.lv_base_height_mm))
    assert vol.sum() == pytest.approx(shell, rel=0.008)
    # triangle meshes: TriangleMesh already checked manifold + consistent orientation
    meshes = [heart.lv_endocardium, heart.la_endocardium, heart.aorta,
              *(leaf.mesh for leaf in heart.mitral_leaflets), *(c.mesh for c in heart.aortic_leaflets)]
    for mesh in meshes:
        y = mesh.nodes[mesh.faces]
        _, _, area = face_geometry(mesh.nodes, mesh.faces)
        e2 = sum(np.linalg.norm(y[:, i] - y[:, j], axis=1) ** 2 for i, j in ((0, 1), (1, 2), (2, 0)))
        assert (4 * math.sqrt(3) * area / e2).min() > 0.04  # measured min 0.055 (mitral commissures)
    # LV endocardium normals point out of the blood pool: into the wall (transmural direction)
    c, n, _ = face_geometry(heart.lv_endocardium.nodes, heart.lv_endocardium.faces)
    wall = heart.lv_endocardium_myo[heart.lv_endocardium.faces].min(axis=1) >= 0
    rel = 1e3 * c[wall] - np.array([p.lv_axis_x_mm, p.lv_axis_y_mm, p.lv_equator_z_mm])
    grad = rel / np.array([p.lv_equatorial_radius_mm, p.lv_equatorial_radius_mm, p.lv_long_semi_axis_mm]) ** 2
    assert (np.einsum("ij,ij->i", n[wall], grad) > 0).all()


def test_coupling_rings_coincide(heart):
    c = heart.coupling
    endo, la, ao = heart.lv_endocardium.nodes, heart.la_endocardium.nodes, heart.aorta.nodes
    assert np.array_equal(endo[c.mitral_ring_lv], la[c.mitral_ring_la])
    assert np.abs(endo[c.aortic_ring_lv] - ao[c.aortic_ring_aorta]).max() < 1e-15
    assert np.array_equal(heart.lv_endocardium_myo[c.lv_base_ring_endo], c.lv_base_ring_myo)
    base_m = 1e-3 * heart.myocardium.points[c.lv_base_ring_myo]
    assert np.abs(endo[c.lv_base_ring_endo] - base_m).max() < 1e-15
    base = heart.myocardium.points[c.lv_base_ring_myo]
    assert base[:, 2] == pytest.approx(heart.params.base_z_mm)
    assert heart.myocardium.node_fields["transmural"][c.lv_base_ring_myo].max() == 0.0
    # open boundaries are exactly the coupling rings and vein rings
    lv_open = set(c.mitral_ring_lv) | set(c.aortic_ring_lv)
    assert set(np.nonzero(heart.lv_endocardium.boundary_nodes)[0]) == lv_open
    veins = np.concatenate(heart.pulmonary_inlets.rings)
    assert set(np.nonzero(heart.la_endocardium.boundary_nodes)[0]) == set(c.mitral_ring_la) | set(veins)
    # endocardial wall nodes are myocardium nodes at t = 0
    mapped = heart.lv_endocardium_myo >= 0
    assert np.array_equal(endo[mapped], 1e-3 * heart.myocardium.points[heart.lv_endocardium_myo[mapped]])


def test_pulmonary_inlets(heart):
    pv = heart.pulmonary_inlets
    assert len(pv.rings) == 4 and pv.centres_m.shape == (4, 3)
    la_c = 1e-3 * heart.params.la_centre_mm
    for k, ring in enumerate(pv.rings):
        x = heart.la_endocardium.nodes[ring]
        n = pv.inward_normals[k]
        assert np.linalg.norm(n) == pytest.approx(1.0)
        assert n @ (la_c - pv.centres_m[k]) > 0  # points into the atrium
        radial = (x - pv.centres_m[k]) - np.outer((x - pv.centres_m[k]) @ n, n)
        assert np.linalg.norm(radial, axis=1) == pytest.approx(pv.radius_m, rel=1e-9)


@pytest.mark.parametrize(("change", "field"), [
    ({"lv_wall_thickness_mm": -1.0}, "lv_wall_thickness_mm"),
    ({"lv_long_semi_axis_mm": float("nan")}, "lv_long_semi_axis_mm"),
    ({"mitral_offset_mm": 25.0}, "mitral_offset_mm"),
    ({"aortic_offset_mm": 20.0}, "aortic_offset_mm"),
    ({"mitral_anterior_length_mm": 40.0}, "mitral_anterior_length_mm"),
    ({"mitral_aortic_angle_deg": 75.0}, "mitral_aortic_angle_deg"),
    ({"arch_angle_deg": 200.0}, "arch_angle_deg"),
    ({"commissure_height_mm": 20.0}, "commissure_height_mm"),
    ({"aortic_diameter_mm": 0.0}, "aortic_diameter_mm"),
    ({"pv_polar_deg": (55.0, 55.0, 55.0)}, "pv_polar_deg"),
    ({"pv_azimuth_deg": (60.0, 65.0, 240.0, 300.0)}, "pv_azimuth_deg"),
    ({"box_nodes_z": 300}, "ascending_length_mm"),
    ({"box_nodes_xy": 257.5}, "box_nodes_xy"),
    ({"lv_helix_endo_deg": 120.0}, "lv_helix_endo_deg"),
    ({"la_equatorial_semi_axis_mm": 12.5}, "la_equatorial_semi_axis_mm"),
])
def test_bad_parameters_name_the_field(change, field):
    with pytest.raises(InputError) as e:
        replace(P0, **change)
    assert e.value.field == field


@pytest.mark.parametrize(("change", "field"), [
    ({"mitral_aortic_angle_deg": 20.0}, "mitral_aortic_angle_deg"),  # atrium into the aortic root
    ({"arch_azimuth_deg": 90.0}, "arch_azimuth_deg"),  # descending aorta into the ventricle
    ({"arch_azimuth_deg": 180.0}, "arch_azimuth_deg"),  # arch into the atrium
])
def test_colliding_parts_name_the_field(change, field):
    with pytest.raises(InputError) as e:
        left_heart(replace(P0, **change), 4.0)
    assert e.value.field == field


def test_bad_spacing_names_the_field():
    with pytest.raises(InputError) as e:
        left_heart(P0, spacing_mm=0.0)
    assert e.value.field == "spacing_mm"


def test_a_flared_lvot_is_a_funnel_from_the_base_to_the_annulus():
    """``lvot_flare_mm``: the base's hole is the circle of radius R + f centred f towards the LV axis,
    the collar runs from it to the annulus' circle, tangent to the annulus' cylinder on the outer
    side (+x) all the way, and its rings are no further apart along the profile than the spacing."""
    f, h_mm = 2.5, 3.0
    heart = left_heart(replace(P0, lvot_flare_mm=f), spacing_mm=h_mm)
    p = heart.params
    R, L = 0.5 * p.aortic_diameter_mm, p.lvot_length_mm
    A = p.aortic_centre_mm
    inlet = 1e3 * heart.aorta.nodes[heart.coupling.aortic_ring_aorta]
    assert np.hypot(inlet[:, 0] - (A[0] - f), inlet[:, 1] - A[1]) == pytest.approx(R + f, abs=1e-9)
    assert inlet[:, 2] == pytest.approx(A[2], abs=1e-9)
    # the base's hole is that ring: the LV endocardium's open boundary there
    assert np.abs(1e3 * heart.lv_endocardium.nodes[heart.coupling.aortic_ring_lv] - inlet).max() < 1e-9
    n_rings = heart.aorta.n_nodes // len(inlet)
    grid = 1e3 * heart.aorta.nodes.reshape(len(inlet), n_rings, 3)
    lvot = grid[:, :int(np.argmax(grid[0, :, 2] > A[2] + L + 1e-9))]  # the root's first rings
    rel = lvot - np.array([A[0], A[1], 0.0])
    phi = np.arctan2(rel[..., 1], rel[..., 0])
    r = np.hypot(rel[..., 0], rel[..., 1])
    outer = np.abs(phi[:, 0]) < 1e-9
    assert r[outer] == pytest.approx(R, abs=1e-9)  # the outer side is the annulus' cylinder
    assert r[:, -1] == pytest.approx(R, abs=1e-9)  # the annulus
    inner = np.argmin(np.abs(np.abs(phi[:, 0]) - math.pi))
    assert r[inner, 0] == pytest.approx(R + 2 * f, abs=0.05)  # twice the flare on the aorto-mitral side
    step = np.linalg.norm(np.diff(lvot[inner], axis=0), axis=1)
    assert step.max() <= 1.01 * h_mm and (np.diff(r[inner]) <= 1e-9).all()
    # tangent to the annulus' tube: the flare grows as the square of the depth below the annulus
    dr = [float(p.root_parameters().wall_radius_m(math.pi, -d)) - 1e-3 * R for d in (1e-5, 2e-5)]
    assert dr[1] / dr[0] == pytest.approx(4.0, rel=1e-3)
    ring = heart.coupling.aortic_ring_aorta
    ao = cap_holes(heart.aorta, [ring, ring + n_rings - 1])
    assert enclosed_volume(ao.nodes, ao.faces) > 0.0


@pytest.mark.parametrize(("flare", "field"), [(-1.0, "lvot_flare_mm"), (float("inf"), "lvot_flare_mm"),
                                              (4.0, "lvot_flare_mm")])
def test_a_bad_flare_names_the_field(flare, field):
    with pytest.raises(InputError) as e:
        replace(P0, lvot_flare_mm=flare)
    assert e.value.field == field
