"""Closed and open leaflet shapes of the left heart (solver.geometry.mitral_motion)."""

from __future__ import annotations

import numpy as np
import pytest

from solver.geometry import geometric_orifice_area
from solver.geometry.leaflets import band_fraction
from solver.geometry.left_heart import left_heart
from solver.geometry.mitral_motion import (
    aortic_annulus_centre_m,
    aortic_configurations,
    aortic_cusps,
    crossings,
    leaflet_columns,
    mitral_area_m2,
    mitral_configurations,
    projected_open_area,
    surface_distance,
)

CELL = 2.5e-3


@pytest.fixture(scope="module")
def heart():
    return left_heart(spacing_mm=2.5)


@pytest.fixture(scope="module")
def cfg(heart):
    return mitral_configurations(heart)


def test_annulus_fixed_and_columns_straight(heart, cfg):
    for lf, (closed, opened) in zip(heart.mitral_leaflets, cfg, strict=True):
        assert closed.shape == opened.shape == lf.mesh.nodes.shape
        np.testing.assert_array_equal(closed[lf.annulus], lf.mesh.nodes[lf.annulus])
        np.testing.assert_array_equal(opened[lf.annulus], lf.mesh.nodes[lf.annulus])
        idx, _ = leaflet_columns(lf)
        # the open columns keep their length (swung about the annulus)
        L0 = np.linalg.norm(lf.mesh.nodes[idx[:, -1]] - lf.mesh.nodes[idx[:, 0]], axis=1)
        Lo = np.linalg.norm(opened[idx[:, -1]] - opened[idx[:, 0]], axis=1)
        np.testing.assert_allclose(Lo, L0, rtol=1e-12)
        Lc = np.linalg.norm(closed[idx[:, -1]] - closed[idx[:, 0]], axis=1)
        ratio = Lc / L0
        assert 0.65 < ratio.min() and ratio.max() < 1.0 + 1e-9, "closed columns compressed at most 35 %"


def test_commissure_columns_shared(heart, cfg):
    (ca, oa), (cp, op) = cfg
    ia, _ = leaflet_columns(heart.mitral_leaflets[0])
    ip, _ = leaflet_columns(heart.mitral_leaflets[1])
    for x_a, x_p in ((ca, cp), (oa, op)):
        np.testing.assert_allclose(x_a[ia[0]], x_p[ip[-1]], atol=1e-12)
        np.testing.assert_allclose(x_a[ia[-1]], x_p[ip[0]], atol=1e-12)


def test_closed_covers_orifice_and_free_edges_meet(heart, cfg):
    A = mitral_area_m2(heart)
    covered = 1.0 - projected_open_area(heart, [c for c, _ in cfg]) / A
    assert covered >= 0.98, f"closed leaflets cover {covered:.3f} of the annulus (0.984 measured at 2.5 mm)"
    # the free edges lie on one coaptation curve: every anterior free-edge node is on the posterior's
    # free edge polyline to well within a cell
    (ca, _), (cp, _) = cfg
    ia, _ = leaflet_columns(heart.mitral_leaflets[0])
    ip, _ = leaflet_columns(heart.mitral_leaflets[1])
    fa, fp = ca[ia[:, -1]], cp[ip[:, -1]]
    seg_a, seg_b = fp[:-1], fp[1:]
    d = []
    for x in fa:
        e = seg_b - seg_a
        t = np.clip(np.einsum("ij,ij->i", x - seg_a, e) / np.sum(e ** 2, axis=1), 0, 1)
        d.append(np.linalg.norm(seg_a + t[:, None] * (seg_b - seg_a) - x, axis=1).min())
    assert max(d) < 0.1 * CELL, f"coaptation gap {max(d) * 1e3:.2f} mm"
    # and the original (half-open) geometry does not cover it
    orig = projected_open_area(heart, [lf.mesh.nodes for lf in heart.mitral_leaflets]) / A
    assert orig > 0.2


def test_open_area(heart, cfg):
    A = mitral_area_m2(heart)
    op = projected_open_area(heart, [o for _, o in cfg]) / A
    # the anterior leaflet lies along the aorto-mitral curtain and cannot swing to the wall (module doc)
    assert 0.65 <= op <= 1.0, f"open area {op:.3f} of the annulus (0.676 measured at 2.5 mm)"


@pytest.mark.parametrize("q", [0.0, 0.25, 0.5, 0.75, 1.0])
def test_clearances_along_path(heart, cfg, q):
    cusps = aortic_configurations(heart, 0.55)
    for lf, (c, o) in zip(heart.mitral_leaflets, cfg, strict=True):
        _, v = leaflet_columns(lf)
        x = c + q * (o - c)
        distal = (v >= 0.5).reshape(-1)
        d_lv = surface_distance(x[distal], heart.lv_endocardium.nodes, heart.lv_endocardium.faces).min()
        floor = CELL if q == 1.0 else 0.97 * CELL
        assert d_lv >= floor, f"{lf.name} q={q}: {d_lv * 1e3:.2f} mm from the LV endocardium"
        d_ao = surface_distance(x, heart.aorta.nodes, heart.aorta.faces).min()
        assert d_ao >= 2 * CELL, f"{lf.name} q={q}: {d_ao * 1e3:.2f} mm from the aorta"
        for cp, (cc, oo) in zip(heart.aortic_leaflets, cusps, strict=True):
            for qa in (0.0, 1.0):
                d_c = surface_distance(x, cc + qa * (oo - cc), cp.mesh.faces).min()
                assert d_c >= 2 * CELL, f"{lf.name} q={q}: {d_c * 1e3:.2f} mm from an aortic cusp"


@pytest.mark.parametrize("q", [0.1, 0.25, 0.5, 0.75, 1.0])
def test_no_intersection_along_path(heart, cfg, q):
    (ca, oa), (cp, op) = cfg
    fa, fp = heart.mitral_leaflets[0].mesh.faces, heart.mitral_leaflets[1].mesh.faces
    assert crossings(ca + q * (oa - ca), fa, cp + q * (op - cp), fp) == 0
    # no leaflet folds on the way to q: no face flips between neighbouring openings nor degenerates
    from solver.structure.mesh import face_geometry
    for lf, (c, o) in zip(heart.mitral_leaflets, cfg, strict=True):
        _, n_prev, a0 = face_geometry(c, lf.mesh.faces)
        a0 = np.minimum(a0, face_geometry(o, lf.mesh.faces)[2])  # the smaller end: 0.58 at worst measured
        for s in np.linspace(0.0, q, int(round(q / 0.05)) + 1)[1:]:
            _, n_s, a_s = face_geometry(c + s * (o - c), lf.mesh.faces)
            assert np.einsum("ij,ij->i", n_prev, n_s).min() > 0.5, f"{lf.name}: a face flips near q={s:.2f}"
            assert (a_s / a0).min() > 0.3, f"{lf.name}: a face degenerates near q={s:.2f}"
            n_prev = n_s


def test_crossings_detects_a_collision(heart, cfg):
    (ca, _), (cp, _) = cfg
    fa, fp = heart.mitral_leaflets[0].mesh.faces, heart.mitral_leaflets[1].mesh.faces
    shifted = cp + 0.5 * (ca.mean(axis=0) - cp.mean(axis=0))
    assert crossings(ca, fa, shifted, fp) > 0


def test_mean_mobile_displacement(heart, cfg):
    for lf, (c, o) in zip(heart.mitral_leaflets, cfg, strict=True):
        d = np.linalg.norm(o - c, axis=1)[~lf.clamped].mean()
        assert 1.5e-3 < d < 10e-3, f"{lf.name}: mean displacement {d * 1e3:.2f} mm (3.9 / 2.6 measured)"


def test_surface_distance_against_plane():
    nodes = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    pts = np.array([[0.3, 0.3, 0.7], [2.0, 0.5, 0.0], [-1.0, -1.0, 1.0]])
    np.testing.assert_allclose(surface_distance(pts, nodes, faces), [0.7, 1.0, np.sqrt(3.0)], rtol=1e-12)


@pytest.mark.parametrize("bf", [0.0, 0.55])
def test_aortic_band_follows_blocked_fraction(heart, bf):
    cusps = aortic_cusps(heart, bf)
    conf = aortic_configurations(heart, bf, cusps)
    root = heart.params.root_parameters()
    ann = aortic_annulus_centre_m(heart)
    R = root.annulus_radius_m
    for cp, (c, o) in zip(cusps, conf, strict=True):
        np.testing.assert_array_equal(c, cp.mesh.nodes)
        np.testing.assert_array_equal(o[cp.frozen], c[cp.frozen])  # the band never moves
        assert cp.mesh.n_nodes == heart.aortic_leaflets[0].mesh.n_nodes
    # the open cusps leave the annulus open but for the band
    tris = [o[cp.mesh.faces] - ann for cp, (_, o) in zip(cusps, conf, strict=True)]
    open_frac = geometric_orifice_area(tris, R, 400) / root.annulus_area_m2
    from solver.geometry.leaflets import LeafletParameters
    blocked = band_fraction(root, LeafletParameters(), cusps[0].band_t) if bf > 0 else 0.0
    assert abs(blocked - bf) < 0.02
    assert abs(open_frac - (1.0 - bf)) < 0.05, f"open fraction {open_frac:.3f} for blocked {bf}"
