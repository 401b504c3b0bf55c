"""Reduced-order mitral and aortic valves of the left heart under prescribed uniform pressure loads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.case import Case
from solver.coupling.heart_valves import MITRAL_OPENING_PRESSURE_MMHG, NAMES, VALVES, HeartValves
from solver.coupling.valve_in_root import OPENING_PRESSURE_MMHG
from solver.errors import InputError
from solver.geometry.left_heart import left_heart
from solver.grid import Box
from solver.structure.mesh import face_geometry

MMHG = 133.322
DT = 1e-4
#: Without a fluid the leaflets are the structure alone: the added inertia and damping estimates are
#: implicit with lagged consistent terms that cancel the fluid's own reaction (solver.coupling.cusps), and
#: with no fluid in the loads those lags are an undamped forcing (q oscillated between 0.1 and 0.7 for 2 s
#: at 0.4 p_open with the defaults, measured), so these tests switch both estimates off.
STRUCTURE = {"added_mass_factor": 0.0, "added_damping_velocity": 0.0}


@pytest.fixture(scope="module")
def heart():
    return left_heart(spacing_mm=2.5)


@pytest.fixture(scope="module")
def box():
    return Box((48, 48, 64), (0.12, 0.12, 0.16))


def upstream_sign(valves: HeartValves) -> list[float]:
    """+1 / -1 per leaflet: the sign that turns the face normal into the normal pointing into the upstream
    chamber (the LA for the mitral leaflets, the LV for the aortic cusps) in the closed shape."""
    axes = {"mitral": valves.heart.params.mitral_axis, "aortic": np.array([0.0, 0.0, -1.0])}
    out = []
    for k, c in enumerate(valves.cusps):
        _, n, a = face_geometry(c.closed, c.faces)
        out.append(float(np.sign(np.sum(a * (n @ axes["mitral" if k in VALVES["mitral"] else "aortic"])))))
    return out


def pressure_loads(valves: HeartValves, sign: list[float], dp_mitral: float, dp_aortic: float,
                   frozen: bool = False) -> list[np.ndarray]:
    """Face forces of a uniform pressure difference (upstream minus downstream, Pa), -dp m A with m the
    upstream normal, on the current shape (or the closed one with ``frozen``)."""
    out = []
    for k, c in enumerate(valves.cusps):
        x = c.closed if frozen else c.motion(c.t)[0]
        _, n, a = face_geometry(x, c.faces)
        dp = dp_mitral if k in VALVES["mitral"] else dp_aortic
        out.append(-dp * sign[k] * n * a[:, None])
    return out


def run(valves, sign, dp_m, dp_a, duration, dt=DT, frozen=False):
    t0 = valves.cusps[0].t
    n = int(round(duration / dt))
    qs = np.empty((n, len(NAMES)))
    for i in range(n):
        valves.update(t0 + (i + 1) * dt, pressure_loads(valves, sign, dp_m, dp_a, frozen))
        op = valves.opening
        qs[i] = np.concatenate([op["mitral"], op["aortic"]])
    return qs


def first_time(qs, cond, dt=DT):
    """First time (s) at which cond(q) holds, per leaflet (inf if never)."""
    hit = cond(qs)
    return np.where(hit.any(axis=0), (hit.argmax(axis=0) + 1) * dt, np.inf)


def test_forward_pressure_opens_and_reverse_closes(heart, box):
    v = HeartValves(heart, Case(), box, **STRUCTURE)
    s = upstream_sign(v)
    a0 = v.geometric_orifice_areas()
    # a forward difference of about twice each valve's opening pressure (E wave / ejection scale)
    qs = run(v, s, 4.0 * MMHG, 15.0 * MMHG, 0.03)
    t_open = first_time(qs, lambda q: q >= 1.0)
    # measured 11.8 / 8.3 ms (anterior / posterior), 4.5 ms (cusps)
    assert np.all(t_open < 0.02), f"opening times {np.round(t_open * 1e3, 1)} ms"
    a1 = v.geometric_orifice_areas()
    R_m, R_a = 0.5e-3 * heart.params.mitral_diameter_mm, 0.5e-3 * heart.params.aortic_diameter_mm
    # closed: the mitral slivers (1.6 %) and the cusps' coaptation gap of the valve level (4.2 %)
    assert a0["mitral"] < 0.03 * math.pi * R_m ** 2 and a0["aortic"] < 0.05 * math.pi * R_a ** 2
    assert 0.6 < a1["mitral"] / (math.pi * R_m ** 2) < 0.75, "open mitral GOA (0.676 of the annulus)"
    assert a1["aortic"] / (math.pi * R_a ** 2) > 0.95, "normal aortic valve opens to the annulus"
    assert v.geometric_orifice_areas(valves=("aortic",)) == {"aortic": a1["aortic"]}  # the run asks this
    # reverse: both valves close
    qs = run(v, s, -4.0 * MMHG, -15.0 * MMHG, 0.03)
    t_close = first_time(qs, lambda q: q <= 0.0)
    # measured 11.1 / 6.6 ms, 3.5 ms
    assert np.all(t_close < 0.02), f"closing times {np.round(t_close * 1e3, 1)} ms"
    assert np.all(qs[-1] == 0.0)


def test_reverse_pressure_keeps_closed(heart, box):
    v = HeartValves(heart, Case(), box, **STRUCTURE)
    qs = run(v, upstream_sign(v), -10.0 * MMHG, -80.0 * MMHG, 0.01)
    assert np.all(qs == 0.0)


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_static_opening_matches_calibration(heart, box, scale):
    """A uniform difference dp (loads on the closed shape, so the virtual work is the calibration's) holds
    q = dp / (p_open stiffness_scale)."""
    case = Case(stiffness_scale=scale)
    v = HeartValves(heart, case, box, **STRUCTURE)
    s = upstream_sign(v)
    frac = 0.4
    qs = run(v, s, frac * MITRAL_OPENING_PRESSURE_MMHG * MMHG, frac * OPENING_PRESSURE_MMHG * MMHG, 0.6,
             dt=1e-3, frozen=True)
    np.testing.assert_allclose(qs[-1], frac / scale, rtol=1e-4)
    # at the full opening pressure the leaflets reach the stop
    v1 = HeartValves(heart, case, box, **STRUCTURE)
    qs = run(v1, s, 1.01 * scale * MITRAL_OPENING_PRESSURE_MMHG * MMHG,
             1.01 * scale * OPENING_PRESSURE_MMHG * MMHG, 0.6, dt=1e-3, frozen=True)
    assert np.all(qs[-1] == 1.0)
    # the hinge is stress free closed: any forward difference moves q off the stop
    v2 = HeartValves(heart, case, box, **STRUCTURE)
    qs = run(v2, s, 0.01 * MMHG, 0.01 * MMHG, 0.002, frozen=True)
    assert np.all(qs[-1] > 0.0)


def test_state_restore_bit_identical(heart, box):
    v = HeartValves(heart, Case(), box)  # the defaults: the lagged terms (dv) are part of the state
    s = upstream_sign(v)
    run(v, s, 3.0 * MMHG, 10.0 * MMHG, 0.005)
    st = v.state()
    a = run(v, s, 3.0 * MMHG, 10.0 * MMHG, 0.005)
    x_a = [x.copy() for x in v.nodes()]
    h_len = len(v.cusps[0].history["q"])
    v.restore(st)
    assert len(v.cusps[0].history["q"]) == st["history_len"][0]
    b = run(v, s, 3.0 * MMHG, 10.0 * MMHG, 0.005)
    assert np.array_equal(a, b)
    assert all(np.array_equal(x, y) for x, y in zip(x_a, v.nodes(), strict=True))
    assert len(v.cusps[0].history["q"]) == h_len


def test_bodies_and_band(heart, box):
    v = HeartValves(heart, Case(severity="moderate"), box)
    assert len(v.bodies) == len(NAMES) == 5
    for body, c in zip(v.bodies, v.cusps, strict=True):
        x, u = body.motion(0.0)
        np.testing.assert_array_equal(x, c.closed)
        assert body.mesh.n_faces == len(c.faces)
    for k in VALVES["aortic"]:
        frozen = v.aortic_leaflets[k - 2].frozen
        assert frozen.any(), "the moderate Case's band"
        assert np.all(v.cusps[k].delta[frozen] == 0.0)
    for k in VALVES["mitral"]:
        np.testing.assert_array_equal(v.cusps[k].delta[heart.mitral_leaflets[k].annulus], 0.0)
    with pytest.raises(InputError):
        v.update(1e-3, [np.zeros((1, 3))] * 5)
    with pytest.raises(InputError):
        HeartValves(heart, Case(), box, q0=[0.0, 0.0])
    # an explicit blocked fraction (the scene's for its wider built annulus) replaces the Case's
    less = HeartValves(heart, Case(severity="moderate"), box, blocked_fraction=0.45)
    for a, b in zip(less.aortic_leaflets, v.aortic_leaflets, strict=True):
        assert a.band_t < b.band_t


def test_smoke_3d_forward_push_opens_mitral(heart):
    """The real fluid and IB at 5 mm: a body force pushing the blood of the atrium towards the ventricle
    (LA and LV walls rigid, the veins open to the bath) opens the mitral valve through the direct-forcing
    reaction. Measured (2.5 mm leaflet meshes, 5 mm cells, 32 ms): q posterior 0.21, anterior 0.027 (its
    load is a fifth of the posterior's: it lies along the curtain), aortic cusps <= 0.006."""
    from solver.fluid import FluidParameters, FluidSolver, TimeStepping
    from solver.geometry.mitral_motion import mitral_frame
    from solver.ib import ImmersedBoundary, RigidBody

    h = 5e-3
    cells = tuple(int(round(length / h)) for length in heart.box.lengths_m)
    box = Box(cells, tuple(c * h for c in cells))
    valves = HeartValves(heart, Case(), box, 1060.0)
    fluid = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=2e-4, density_kg_per_m3=1060.0),
                        TimeStepping(viscous="explicit", cfl=0.5, dt_max_s=2.5e-4, advection="upwind3"),
                        threads=1, planner_effort="FFTW_ESTIMATE")
    c, n, _, _, _ = mitral_frame(heart)
    masks = []
    for name in "uvw":
        grid = np.meshgrid(*(box.padded_coordinates(name, a) for a in range(3)), indexing="ij")
        X = np.stack(grid, axis=-1) - c
        hgt = X @ n
        rad = np.linalg.norm(X - hgt[..., None] * n, axis=-1)
        masks.append((rad < 22e-3) & (hgt > 2 * h) & (hgt < 45e-3))  # the atrium above the annulus
    push = -50.0 * n  # m/s^2: rho g L ~ 2 kPa over the atrium's height

    def forcing(stage):
        for m, f, g in zip(masks, (stage.fx, stage.fy, stage.fz), push, strict=True):
            f[m] += g

    fluid.add_forcing(forcing)
    walls = [RigidBody(heart.lv_endocardium), RigidBody(heart.la_endocardium)]
    ib = ImmersedBoundary(box, [*walls, *valves.bodies], iterations=2, density_kg_per_m3=1060.0)
    ib.attach(fluid, scheme="predictor")
    fluid.add_post_step(lambda fl, step, t, dt: valves.update_from_ib(ib, t))
    a0 = valves.geometric_orifice_areas()["mitral"]
    q_mitral = []
    for _ in range(4):
        fluid.advance(duration=8e-3)
        q_mitral.append(valves.opening["mitral"].copy())
    q = np.array(q_mitral)
    assert np.all(np.diff(q, axis=0) > 0.0), f"the mitral leaflets open steadily: {np.round(q, 3)}"
    assert q[-1, 1] > 0.15 and q[-1, 0] > 0.01, f"mitral opening after 32 ms {np.round(q[-1], 3)}"
    assert valves.opening["aortic"].max() < 0.05
    assert valves.geometric_orifice_areas()["mitral"] > 2.0 * a0


def test_aortic_open_scale_pulls_the_open_cusps_in_and_keeps_the_calibration(heart, box):
    """The open end of the cusps' path pulled in by 0.6: the same opening pressure holds q = dp / p_open
    (the hinge is calibrated on the path), the fully open orifice is smaller and the cusps' open nodes
    lie on 0.6 of the way to the valve level's open shape."""
    s06 = HeartValves(heart, Case(), box, aortic_open_scale=0.6, **STRUCTURE)
    s10 = HeartValves(heart, Case(), box, **STRUCTURE)
    for a, b in zip(s06.cusps[2:], s10.cusps[2:], strict=True):
        np.testing.assert_allclose(a.delta, 0.6 * b.delta, rtol=0, atol=1e-15)
    s = upstream_sign(s06)
    frac = 0.4
    qs = run(s06, s, frac * MITRAL_OPENING_PRESSURE_MMHG * MMHG, frac * OPENING_PRESSURE_MMHG * MMHG, 0.6,
             dt=1e-3, frozen=True)
    np.testing.assert_allclose(qs[-1], frac, rtol=1e-4)
    for v in (s06, s10):
        run(v, s, 4.0 * MMHG, 15.0 * MMHG, 0.03)
    assert s06.geometric_orifice_areas()["aortic"] < 0.9 * s10.geometric_orifice_areas()["aortic"]
    with pytest.raises(InputError):
        HeartValves(heart, Case(), box, aortic_open_scale=0.0)


def test_open_clearance_pulls_in_only_the_cusps_that_reach_the_wall(heart, box):
    """The clearance rule: the normal cusps, fully open, lie within a third of a cell of the sinus wall
    (median of their mobile nodes), so they are pulled in to the largest scale that keeps them 0.6 cells
    off it; the severe cusps' short mobile part stays far from the wall and keeps the full path."""
    from scipy.spatial import cKDTree

    h = float(min(box.spacing))
    ao = heart.aorta
    tree = cKDTree(np.vstack([ao.nodes[ao.faces].mean(axis=1), ao.nodes]))
    full = HeartValves(heart, Case(), box, **STRUCTURE)

    def median_cells(scale: float) -> float:
        pts = [(c.closed + scale * c.delta)[np.linalg.norm(c.delta, axis=1) > 0.25 * h]
               for c in full.cusps[2:]]
        return float(np.median(tree.query(np.vstack(pts))[0])) / h

    normal = HeartValves(heart, Case(), box, aortic_open_clearance_cells=0.6, **STRUCTURE)
    s = normal.aortic_open_scale
    assert median_cells(1.0) < 0.6 and s < 1.0
    assert median_cells(s) >= 0.6 > median_cells(s + 0.05)
    for a, b in zip(normal.cusps[2:], full.cusps[2:], strict=True):
        np.testing.assert_allclose(a.delta, s * b.delta, rtol=0, atol=1e-15)
    severe = HeartValves(heart, Case(severity="severe"), box, aortic_open_clearance_cells=0.6, **STRUCTURE)
    assert severe.aortic_open_scale == 1.0
    with pytest.raises(InputError) as e:
        HeartValves(heart, Case(), box, aortic_open_clearance_cells=-1.0)
    assert e.value.field == "aortic_open_clearance_cells"
