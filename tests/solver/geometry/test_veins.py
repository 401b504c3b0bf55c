"""Pulmonary-vein tubes and plug cylinders (solver.geometry.veins) on the default left heart."""

from __future__ import annotations

import numpy as np
import pytest

from solver.errors import InputError
from solver.geometry import LeftHeartParameters, left_heart
from solver.geometry.veins import plug_specs, vein_tubes
from solver.structure.mesh import face_geometry


@pytest.fixture(scope="module")
def heart():
    return left_heart(LeftHeartParameters(), spacing_mm=4.0)


@pytest.fixture(scope="module")
def heart2():
    return left_heart(LeftHeartParameters(), spacing_mm=2.0)


def _dmin(a, b):
    return min(float(np.linalg.norm(a[k:k + 64, None] - b[None], axis=2).min()) for k in range(0, len(a), 64))


@pytest.mark.parametrize("which", ["heart", "heart2"])
def test_tubes_join_the_rings_and_stay_clear(which, request):
    heart = request.getfixturevalue(which)
    tubes = vein_tubes(heart)
    inl = heart.pulmonary_inlets
    la = heart.la_endocardium.nodes
    off = np.ones(len(la), bool)
    for r in inl.rings:
        off[r] = False
    lo = heart.box.origin_m + heart.box.margin_m
    hi = heart.box.origin_m + heart.box.lengths_m - heart.box.margin_m
    assert len(tubes) == 4
    for k, t in enumerate(tubes):
        n = len(inl.rings[k])
        grid = t.nodes.reshape(n, -1, 3)
        # the first ring is the hole's ring exactly, node for node
        assert np.abs(grid[:, 0] - la[inl.rings[k]]).max() == 0.0
        # straight along the outward normal, radius pv_radius (the ring is that circle projected)
        d = -inl.inward_normals[k]
        rel = grid[:, -1] - la[inl.rings[k]]
        assert np.linalg.norm(rel - (rel @ d)[:, None] * d, axis=1).max() < 1e-12
        c = inl.centres_m[k]
        x = t.nodes - c
        r = np.linalg.norm(x - (x @ d)[:, None] * d, axis=1)
        assert r == pytest.approx(inl.radius_m, rel=1e-9)
        assert float((x @ d).max()) == pytest.approx(0.012, abs=2e-3)
        # inside the box with its margin
        assert (t.nodes >= lo).all() and (t.nodes <= hi).all()
        # clearances (measured 4.9 / 22.2 / 21.6 mm at least at 4 mm spacing)
        far = t.nodes[(t.nodes - c) @ d > 3e-3]
        assert _dmin(far, la[off]) > 3.5e-3
        assert _dmin(t.nodes, 1e-3 * heart.myocardium.points) > 20e-3
        assert _dmin(t.nodes, heart.aorta.nodes) > 20e-3
        # no atrial node inside the tube
        rel = la[off] - c
        s = rel @ d
        rad = np.linalg.norm(rel - s[:, None] * d, axis=1)
        assert not ((rad < inl.radius_m) & (s > 1e-3) & (s < 0.012)).any()
        # normals out of the lumen
        _, nrm, _ = face_geometry(t.nodes, t.faces)
        cen = t.nodes[t.faces].mean(axis=1) - c
        radial = cen - (cen @ d)[:, None] * d
        assert (np.einsum("ij,ij->i", nrm, radial) > 0).all()


def test_plugs_lie_inside_their_tubes(heart):
    spec = plug_specs(heart)
    tubes = vein_tubes(heart)
    inl = heart.pulmonary_inlets
    la = heart.la_endocardium.nodes
    for k, v in enumerate(spec["veins"]):
        n_in = inl.inward_normals[k]
        assert v["axis"] == pytest.approx(n_in)  # into the atrium
        assert v["radius_m"] <= inl.radius_m
        c0 = la[inl.rings[k]].mean(axis=0)
        # both plug ends between the ring (s = 0) and the tube's end, along the outward axis
        s_end = float(((tubes[k].nodes - c0) @ -n_in).max())
        for e in (-0.5, 0.5):
            p = v["centre_m"] + e * v["length_m"] * v["axis"]
            s = float((p - c0) @ -n_in)
            assert 0.0 < s < s_end
            rel = p - c0
            assert np.linalg.norm(rel - (rel @ n_in) * n_in) < 1e-12
    a = spec["aorta"]
    cl = heart.aorta_centreline
    assert a["axis"] @ cl.tangents[-1] == pytest.approx(1.0)
    end = cl.points[-1]
    start = cl.points[cl.segment == 2][0]
    for e in (-0.5, 0.5):
        p = a["centre_m"] + e * a["length_m"] * a["axis"]
        along = float((end - p) @ a["axis"])
        assert 0.0 < along < 0.015  # in the last 15 mm
        assert float((p - start) @ a["axis"]) > 0.0
        rel = p - end
        assert np.linalg.norm(rel - (rel @ a["axis"]) * a["axis"]) < 1e-12
    assert a["radius_m"] == pytest.approx(0.5e-3 * heart.params.descending_diameter_mm)


def test_bad_inputs(heart):
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(InputError) as e:
            vein_tubes(heart, length_mm=bad)
        assert e.value.field == "length_mm"
    with pytest.raises(InputError) as e:  # long tubes leave the box at x-
        vein_tubes(heart, length_mm=30.0)
    assert e.value.field == "length_mm"
    with pytest.raises(InputError) as e:
        plug_specs(None)  # type: ignore[arg-type]
    assert e.value.field == "heart"


@pytest.mark.parametrize("cell_mm", [2.0, 1.0])
def test_plugs_on_the_heart_box(heart, cell_mm):
    """Every plug of ``plug_specs`` holds grid points on the heart's box; its discrete cross-section
    and the flux of a uniform velocity U through it are within 2 % of pi R^2 and U.a pi R^2 (measured
    0.25-1.6 % at 2 mm, 0.3-0.9 % at 1 mm; the oblique vein plugs, 3 and 6 cells per radius)."""
    import types

    from solver.coupling.ends import PressurePlug
    from solver.grid import Box as Grid
    from solver.grid import Open

    L = heart.box.lengths_m
    box = Grid(tuple(int(round(x / (cell_mm * 1e-3))) for x in L), tuple(L), {"z+": Open()})
    U = np.array([0.3, -0.2, 0.5])
    fake = types.SimpleNamespace(padded={c: np.full(box.padded_shape, U[i]) for i, c in enumerate("uvw")})
    spec = plug_specs(heart)
    for s in [*spec["veins"], spec["aorta"]]:
        plug = PressurePlug(box, s["centre_m"], s["axis"], s["radius_m"], s["length_m"], 1060.0)
        area = np.pi * s["radius_m"] ** 2
        assert plug.area_m2 == pytest.approx(area, rel=0.02)
        assert plug.flux(fake) == pytest.approx(float(U @ s["axis"]) * area, rel=0.02)  # type: ignore[arg-type]


def test_a_tube_into_the_atrium_is_refused(heart):
    """Tubes turned inwards (the inward normals flipped) would run through the atrium."""
    from dataclasses import replace

    inl = heart.pulmonary_inlets
    bad = replace(heart, pulmonary_inlets=replace(inl, inward_normals=-inl.inward_normals))
    with pytest.raises(InputError) as e:
        vein_tubes(bad)
    assert e.value.field == "pv_polar_deg"
