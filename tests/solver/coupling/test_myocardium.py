"""Myocardium (TetSolid) <-> fluid through the MLS immersed boundary (``solver.coupling.myocardium``).

Scene: the LV wall of ``left_heart(spacing_mm=5)`` (5994 tets, base ring clamped), its endocardium
(999 faces, the markers at their centroids) in a 96 mm box of blood at 24^3 (4 mm cells), closed walls,
the pressure reference at a point in the box's top corner. The explicit (loosely coupled) scheme is
stable only while the blood's added mass on the wall is below the wall's own: at the physiological
tissue density (1050 kg/m^3) the lagged loads blow up in a few steps (``test_physiological_density_
diverges_cleanly``; at rest the round-off grows x4.5 a step), so the other tests use a wall ten times
as dense (a stand-in for a stabilised coupling; the mechanism, loads, flux and records are what they
check), its loads relaxed by 0.5 during the contraction. The strongly coupled step (``MyocardiumCoupling.
step``, IQN-ILS or Aitken iterations) runs at the physiological density.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.coupling.myocardium import MyocardiumCoupling, SolidSurfaceBody, disk_flux, probe_pressure
from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.geometry.left_heart import left_heart
from solver.grid import Box
from solver.ib import ImmersedBoundary
from solver.structure.solid import MyocardiumMaterial, TetSolid, boundary_faces

RHO, NU = 1060.0, 3.5e-6
L, ORIGIN = 0.096, (0.004, 0.004, 0.0)
REF = (0.09, 0.09, 0.092)  # pressure reference: top corner of the box, outside the heart


@pytest.fixture(scope="module")
def heart():
    return left_heart(spacing_mm=5.0)


def endocardial_faces(heart) -> np.ndarray:
    m = heart.myocardium
    nm = heart.lv_endocardium_myo
    endo = np.zeros(m.n_nodes, dtype=bool)
    endo[nm[nm >= 0]] = True
    bf = boundary_faces(m.cells, m.points)
    return bf[endo[bf].all(axis=1)]


def scene(heart, density=10500.0, n=24, ta=None, relaxation=1.0, refine=0, attach=True):
    m, p = heart.myocardium, heart.params
    base = np.abs(m.points[:, 2] - p.base_z_mm) < 1e-6
    solid = TetSolid.from_mesh(m, MyocardiumMaterial(density_kg_per_m3=density), clamped=base)
    body = SolidSurfaceBody(solid, endocardial_faces(heart), refine=refine)
    box = Box((n, n, n), (L, L, L), origin=ORIGIN)
    fluid = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=NU, density_kg_per_m3=RHO),
                        TimeStepping(viscous="explicit"), planner_effort="FFTW_ESTIMATE", threads=1)
    ib = ImmersedBoundary(box, [body], iterations=2, density_kg_per_m3=RHO)
    ib.attach(fluid)
    cp = MyocardiumCoupling(fluid, ib, body, active_tension=ta, reference_point_m=REF, relaxation=relaxation)
    if attach:
        cp.attach()
    return fluid, solid, body, cp


def test_surface_body_orientation_refinement_and_load_transfer(heart):
    m = heart.myocardium
    solid = TetSolid.from_mesh(m)
    faces = endocardial_faces(heart)  # boundary_faces: normals out of the tissue, into the blood
    b0 = SolidSurfaceBody(solid, faces)
    assert b0.flipped == len(faces)  # turned to point out of the blood, like left_heart's surfaces
    v0 = b0.cavity_volume()
    assert 110e-6 < v0 < 125e-6  # the LV cavity up to the base plane (left_heart: 125 mL with the base)
    b1 = SolidSurfaceBody(solid, faces[:, [0, 2, 1]], refine=1)  # either orientation given
    assert b1.flipped == 0 and len(b1.faces) == 4 * len(faces)
    assert abs(b1.cavity_volume() - v0) < 1e-12
    x1 = b1.nodes(0.0)
    a, b, c = x1[b1.faces[:, 0]], x1[b1.faces[:, 1]], x1[b1.faces[:, 2]]
    vol1 = np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0
    a, b, c = (solid.x[b0.solid_nodes][b0.faces[:, k]] for k in range(3))
    assert abs(vol1 - np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0) < 1e-12  # same surface
    # loads: the transpose of the interpolation keeps the total force and moment
    rng = np.random.default_rng(0)
    F = rng.normal(size=(len(b1.faces), 3))
    out = b1.to_solid(F, np.zeros_like(solid.x))
    assert np.allclose(out.sum(axis=0), F.sum(axis=0), rtol=0, atol=1e-10)
    Xf = x1[b1.faces].mean(axis=1)
    assert np.allclose(np.cross(solid.x, out).sum(axis=0), np.cross(Xf, F).sum(axis=0), atol=1e-10)
    # node_map path (lv_endocardium numbering), and what it refuses
    nm, fe = heart.lv_endocardium_myo, heart.lv_endocardium.faces
    mapped = fe[(nm[fe] >= 0).all(axis=1)]
    with pytest.raises(InputError):
        SolidSurfaceBody(solid, fe, nm)  # base-membrane faces have no myocardium nodes
    endo_set = {tuple(sorted(f)) for f in faces.tolist()}
    wall = np.array([f for f in mapped.tolist() if tuple(sorted(nm[f].tolist())) in endo_set])
    assert len(wall) == len(faces)  # lv_endocardium's wall faces are the myocardium's endocardium
    assert abs(SolidSurfaceBody(solid, wall, nm).cavity_volume() - v0) < 1e-12
    with pytest.raises(InputError):
        SolidSurfaceBody(solid, m.cells[:5, :3])  # interior or non-boundary faces


def test_at_rest_nothing_moves(heart):
    fluid, solid, body, cp = scene(heart, ta=lambda t: 0.0)
    fluid.advance(steps=20, dt=1e-3)
    # round-off only (stress-free solid, no tension, no load): measured max node speed 8e-14 m/s,
    # fluid 1.5e-13 m/s, volume change 4e-19 m^3, |mean pressure| 9e-11 Pa over 20 steps (bounded;
    # at the physiological density the same round-off grows x4.5 per step, the added-mass limit)
    assert float(np.abs(solid.v).max()) < 1e-11
    assert fluid.diagnostics().max_velocity < 1e-11
    V = cp.series("cavity_volume_m3")
    assert float(np.abs(V - V[0]).max()) < 1e-16
    assert float(np.abs(cp.series("mean_pressure_Pa")).max()) < 1e-8


@pytest.fixture(scope="module")
def ramp(heart):
    """T_a from 0 at 20 kPa / 40 ms, 30 fluid steps of 1 ms, loads relaxed by 0.5 (without: the
    pressure alternates step to step from ~15 ms, growing x1.3 a step by 30 ms, at this density and
    grid); the flux through base-plane disks and the cavity-centre pressure."""
    fluid, solid, body, cp = scene(heart, ta=lambda t: 20.0 * min(t / 0.04, 1.0), relaxation=0.5)
    p = heart.params
    zb = 1e-3 * p.base_z_mm
    axis = (1e-3 * p.lv_axis_x_mm, 1e-3 * p.lv_axis_y_mm, 0.0)
    h = L / fluid.box.cells[0]
    rec = []

    def hook(fl, step, t, dt):
        r = 1e-3 * p.lv_base_radius_mm
        rec.append((disk_flux(fl, 2, zb, axis, r), disk_flux(fl, 2, zb, axis, r - h),
                    disk_flux(fl, 2, zb, axis, r + h),
                    probe_pressure(fl, (axis[0], axis[1], 0.05)) - probe_pressure(fl, REF)))

    fluid.add_post_step(hook)
    fluid.advance(steps=30, dt=1e-3)
    return cp, np.array(rec)


def test_contraction_ejects_through_the_base(ramp):
    cp, rec = ramp
    t, V = cp.series("time_s"), cp.series("cavity_volume_m3")
    assert np.isfinite(V).all() and np.all(np.diff(V) < 0.0)  # the cavity shrinks every step
    assert V[0] - V[-1] > 10e-6  # measured 19.6 mL of 118.7 over 30 ms
    dVdt = np.gradient(V, t)
    # the records' wall flux is dV/dt of the moving wall (base clamped): measured within 0.4 %
    wf = cp.series("wall_flux_m3_per_s")
    late = slice(10, None)
    assert abs(wf[late].sum() / dVdt[late].sum() - 1.0) < 0.05
    # fluid flux out through the disk of the base ring vs -dV/dt (steps 10..30): the rest leaks through
    # the IB wall under the transmural pressure (measured 0.817 at 24^3, with or without refined
    # markers; 0.775 at 32^3); a disk a cell narrower misses flow, one a cell wider takes in the
    # return flow outside the rim (measured 0.61 and 0.65)
    q = [rec[late, k].sum() / -dVdt[late].sum() for k in range(3)]
    assert 0.72 < q[0] < 0.92
    assert q[0] > max(q[1], q[2])


def test_blood_resists_the_contraction(ramp):
    cp, rec = ramp
    pm = cp.series("mean_pressure_Pa")[2:]
    # the cavity is pressurised against the outside: measured 2.4 kPa mean on the endocardium and 2.8
    # kPa at the cavity centre at 30 ms (T_a 15 kPa); rising every step (by 48..80 Pa at the end)
    assert np.all(pm > 0.0) and pm[-1] > 1500.0
    assert np.all(np.diff(pm[5:]) > 0.0)
    assert np.all(rec[2:, 3] > 0.0)
    assert np.all(cp.series("fluid_power_W")[2:] < 0.0)  # the blood's loads do negative work on the wall
    assert np.isfinite(cp.series("kinetic_energy_J")).all()
    assert np.isfinite(cp.series("elastic_energy_J")).all() and cp.series("elastic_energy_J")[-1] > 0.0
    assert min(cp.series("substeps")) >= 1
    assert cp.timings_s["solid"] > 0.0 and cp.timings_s["loads"] > 0.0


def test_physiological_density_diverges_cleanly(heart):
    # the blood's added mass on the 10 mm wall exceeds its mass: the lagged loads alternate and grow
    # (measured x -4.5 per step at 32^3), caught as a node speed above 10 m/s
    fluid, solid, body, cp = scene(heart, density=1050.0, ta=lambda t: 20.0 * min(t / 0.04, 1.0))
    with pytest.raises(SolverDiverged) as err:
        fluid.advance(steps=30, dt=1e-3)
    assert err.value.cause in ("speed", "inverted", "nan", "cfl")
    assert all(np.isfinite(r.cavity_volume_m3) for r in cp.history)


def strong_scene(heart, method, predictor="extrapolate", **kw):
    fluid, solid, body, cp = scene(heart, density=1050.0, ta=lambda t: 20.0 * min(t / 0.04, 1.0),
                                   attach=False)
    cp.coupling_method, cp.predictor = method, predictor
    for k, v in kw.items():
        setattr(cp, k, v)
    return fluid, solid, body, cp


@pytest.fixture(scope="module")
def strong(heart):
    """The strongly coupled ramp at the physiological density, 8 fluid steps of 1 ms, by each
    coupling method (IQN-ILS with its default 8 past steps' columns) and predictor (keys ``method``
    for the default, extrapolated one, ``(method, "last")`` for the last step's loads): (fluid,
    solid, coupling, iterations, the other hook's steps)."""
    runs: dict = {}
    for method in ("aitken", "iqn-ils"):
        for predictor in ("extrapolate", "last"):
            fluid, solid, body, cp = strong_scene(heart, method, predictor)
            seen: list[int] = []
            fluid.add_post_step(lambda fl, step, t, dt, seen=seen: seen.append(step))
            its = [cp.step(1e-3, tolerance=1e-3) for _ in range(8)]
            key = method if predictor == "extrapolate" else (method, predictor)
            runs[key] = (fluid, solid, cp, its, seen)
    return runs


@pytest.mark.parametrize("method", ["aitken", "iqn-ils"])
def test_strong_coupling_runs_at_the_physiological_density(strong, method):
    # where the explicit coupling diverges (the test above), the iterations converge: measured (Aitken)
    # 8-10 iterations per step to 1e-3 at 24^3 over 30 steps, the pressure rising smoothly to 2.7 kPa,
    # 22.8 mL ejected in 30 ms, disk flux / -dV/dt 0.86 (here the first 8 steps)
    fluid, solid, cp, its, seen = strong[method]
    assert seen == list(range(8))  # other hooks once per step, after the converged iteration
    assert max(its) <= 15 and all(r.load_residual < 1e-3 for r in cp.history)
    assert [r.iterations for r in cp.history] == its
    V = cp.series("cavity_volume_m3")
    assert np.all(np.diff(V) < 0.0)
    pm = cp.series("mean_pressure_Pa")
    assert np.all(pm[1:] > 0.0) and np.all(np.diff(pm[2:]) > 0.0)  # measured 50 .. 900 Pa
    assert np.all(cp.series("fluid_power_W")[2:] < 0.0)
    assert fluid.step_count == 8 and abs(fluid.time_s - 8e-3) < 1e-12 and abs(solid.time_s - 8e-3) < 1e-12
    with pytest.raises(InputError):
        cp.attach() or cp.step(1e-3)  # step() drives the fluid: not with the hook as well


def test_iqn_ils_needs_fewer_iterations_than_aitken_for_the_same_result(strong):
    # same residual and test (relative load residual < 1e-3), extrapolated first guesses: measured over
    # these 8 steps Aitken [8, 10, 8, 7, 8, 7, 7, 7], IQN-ILS [9, 8, 5, 5, 4, 4, 4, 4] (its first step
    # has no past columns; over 30 steps 8.4 vs 5.2 a step, max 11 vs 9)
    _, _, ca, ia, _ = strong["aitken"]
    _, _, cq, iq, _ = strong["iqn-ils"]
    assert sum(iq) <= 0.85 * sum(ia)  # measured 43 vs 62
    assert max(iq[4:]) < min(ia[4:])  # once the past steps' columns are in: measured 4 vs 7
    assert len(cq._iqn_past) == 8 and not ca._iqn_past  # one (V, W) set per step, the last 8 kept
    # the converged results agree within the tolerance's effect: measured volume 1.7e-4 mL apart (2.1e-4
    # of the 0.81 mL ejected), mean pressure 0.20 Pa (2.2e-4 of the 897 Pa at 8 ms)
    Va, Vq = ca.series("cavity_volume_m3"), cq.series("cavity_volume_m3")
    assert float(np.abs(Va - Vq).max()) < 1e-3 * (Vq[0] - Vq[-1])
    pa, pq = ca.series("mean_pressure_Pa"), cq.series("mean_pressure_Pa")
    assert float(np.abs(pa - pq).max()) < 1e-3 * float(np.abs(pq).max())


@pytest.mark.parametrize("method", ["aitken", "iqn-ils"])
def test_extrapolated_first_guess_saves_iterations_for_the_same_result(strong, method):
    # F~_0 = 2 H_n - H_n-1 against H_n: measured over these 8 steps IQN-ILS 43 vs 51 iterations,
    # Aitken 62 vs 66 (over 30 steps 5.23 vs 5.73 a step, max 9 both; Aitken 8.37 vs 9.50, max 11 vs 10)
    _, _, ce, ie, _ = strong[method]
    _, _, cl, il, _ = strong[method, "last"]
    assert ce.predictor == "extrapolate" and cl.predictor == "last"
    assert sum(ie) < sum(il) and ie[:2] == il[:2]  # the same first two steps (nothing to extrapolate)
    # the converged results agree within the tolerance's effect: measured volumes 8.4e-5 (IQN-ILS),
    # 5.5e-5 (Aitken) of the ejected volume apart, mean pressures 4.1e-4 and 1.5e-4 of the peak (over
    # 30 steps 5.8e-5 / 1.2e-4 and 6.5e-4 / 6.2e-4)
    Ve, Vl = ce.series("cavity_volume_m3"), cl.series("cavity_volume_m3")
    assert float(np.abs(Ve - Vl).max()) < 2e-4 * (Vl[0] - Vl[-1])
    pe, pl = ce.series("mean_pressure_Pa"), cl.series("mean_pressure_Pa")
    assert float(np.abs(pe - pl).max()) < 1e-3 * float(np.abs(pl).max())


def test_restarted_iterations_repeat_the_first_bit_for_bit(heart):
    # two steps (the stability bound's warm start moved off its initial ones, the predictor active),
    # then a step whose guess never changes (IQN-ILS without past columns, omega0 = 0: the repeated
    # iterates' zero differences are dropped): every restarted iteration must reproduce the first
    fluid, solid, body, cp = strong_scene(heart, "iqn-ils", iqn_reuse=0)
    cp.step(1e-3)
    cp.step(1e-3)
    rec: list[tuple] = []
    advance, loads = cp._advance_solid, cp._fluid_loads

    def advance_rec(*a):
        subs = advance(*a)
        rec.append((subs, solid.x.copy(), solid.v.copy(), solid._pu.copy(), solid.time_s,
                    solid.substeps_taken))
        return subs

    def loads_rec(*a):
        mean_p = loads(*a)
        rec[-1] += (mean_p, cp.node_forces_N.copy(), fluid.u.copy(), fluid.time_s)
        return mean_p

    cp._advance_solid, cp._fluid_loads = advance_rec, loads_rec  # type: ignore[method-assign]
    with pytest.raises(SolverDiverged) as err:
        cp.step(1e-3, tolerance=1e-12, max_iterations=3, omega0=0.0)
    assert err.value.cause == "coupling" and len(rec) == 3
    assert np.abs(rec[0][3] - 1.0).max() > 1e-3  # the warm start is not its initial state
    for r in rec[1:]:
        assert len(r) == len(rec[0])
        for a, b in zip(r, rec[0], strict=True):
            assert np.array_equal(a, b)


def test_too_large_step_raises(heart):
    fluid, solid, body, cp = scene(heart, ta=lambda t: 20.0 * min(t / 0.04, 1.0))
    with pytest.raises(SolverDiverged):
        fluid.advance(steps=40, dt=1e-2)
    assert all(np.isfinite(r.cavity_volume_m3) for r in cp.history)


def test_input_checks(heart):
    fluid, solid, body, cp = scene(heart, n=8, refine=0)
    with pytest.raises(InputError):
        cp.attach()  # twice
    other = SolidSurfaceBody(solid, endocardial_faces(heart))
    with pytest.raises(InputError):
        MyocardiumCoupling(fluid, cp.ib, other)
    with pytest.raises(InputError):
        MyocardiumCoupling(fluid, cp.ib, body, relaxation=0.0)
    with pytest.raises(InputError):
        SolidSurfaceBody(solid, endocardial_faces(heart), refine=4)
    for bad in ({"coupling_method": "newton"}, {"iqn_reuse": -1}, {"iqn_filter": 0.0}, {"iqn_filter": 1.0},
                {"predictor": "quadratic"}):
        with pytest.raises(InputError):
            MyocardiumCoupling(fluid, cp.ib, body, **bad)
