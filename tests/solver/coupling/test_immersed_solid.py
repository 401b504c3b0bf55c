"""Peskin-type immersed boundary of the tetrahedral myocardium (``solver.coupling.immersed_solid``).

Scene: the LV wall of ``left_heart(spacing_mm=5)`` (1563 nodes, 5994 tets, base ring clamped) in a 96 mm
box of blood at 24^3 (4 mm cells), closed walls; the cavity opens at the base plane into the rest of
the box. The same set-up as ``test_myocardium.py`` (built here), at the physiological tissue density
(the IB solid has no inertia of its own: no added mass, no sub-iterations)."""

from __future__ import annotations

import numpy as np
import pytest

from solver.coupling.immersed_solid import ActiveMembranes, ImmersedSolid, sub_triangle_points
from solver.coupling.myocardium import disk_flux
from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.geometry.left_heart import left_heart
from solver.grid import Box
from solver.structure import MembraneMaterial, SpringNetwork, icosphere
from solver.structure.solid import MyocardiumMaterial, TetSolid, boundary_faces, cavity_volume

RHO, NU = 1060.0, 3.5e-6
L, ORIGIN = 0.096, (0.004, 0.004, 0.0)


@pytest.fixture(scope="module")
def heart():
    return left_heart(spacing_mm=5.0)


def cavity_faces(heart) -> np.ndarray:
    """The endocardium of the myocardium mesh, oriented out of the cavity (into the tissue)."""
    m = heart.myocardium
    nm = heart.lv_endocardium_myo
    endo = np.zeros(m.n_nodes, dtype=bool)
    endo[nm[nm >= 0]] = True
    bf = boundary_faces(m.cells, m.points)  # normals out of the tissue
    return bf[endo[bf].all(axis=1)][:, [0, 2, 1]]


def scene(heart, tension=None, n=24, bulk_kPa=1000.0, sealed=False, drag=0.0, clamp=True):
    m, p = heart.myocardium, heart.params
    base = (np.abs(m.points[:, 2] - p.base_z_mm) < 1e-6) & clamp
    solid = TetSolid.from_mesh(m, MyocardiumMaterial(bulk_modulus_kPa=bulk_kPa), clamped=base)
    box = Box((n, n, n), (L, L, L), origin=ORIGIN)
    fluid = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=NU, density_kg_per_m3=RHO),
                        TimeStepping(viscous="explicit"), planner_effort="FFTW_ESTIMATE", threads=1)
    ib = ImmersedSolid(box, solid, RHO, tension, sealed_faces=cavity_faces(heart) if sealed else None)
    ib.set_drag(drag)
    ib.attach(fluid)
    return fluid, solid, ib


def test_at_rest_nothing_moves(heart):
    fluid, solid, ib = scene(heart)
    x0 = solid.x.copy()
    dt = ib.time_step_estimate()
    fluid.advance(steps=10, dt=dt)
    # stress-free solid, no tension: round-off only (measured 1e-15 m/s after one step)
    assert fluid.diagnostics().max_velocity < 1e-12
    assert float(np.abs(solid.v).max()) < 1e-12
    assert float(np.abs(solid.x - x0).max()) < 1e-15
    assert abs(solid.time_s - 10 * dt) < 1e-15


@pytest.mark.parametrize("sealed, drag", [(False, 0.0), (True, 0.0), (True, 0.5)])
def test_contraction_ejects_through_the_base(heart, sealed, drag):
    fluid, solid, ib = scene(heart, tension=lambda t: 20.0 * min(t / 0.04, 1.0), sealed=sealed, drag=drag)
    p = heart.params
    faces = cavity_faces(heart)
    dt = ib.time_step_estimate()
    zb = 1e-3 * p.base_z_mm
    axis = (1e-3 * p.lv_axis_x_mm, 1e-3 * p.lv_axis_y_mm, 0.0)
    r, h = 1e-3 * p.lv_base_radius_mm, fluid.box.spacing[0]
    V, q = [cavity_volume(solid.x, faces)], []
    w0 = solid.volume()

    def hook(fl, step, t, dts):
        V.append(cavity_volume(solid.x, faces))
        q.append([disk_flux(fl, 2, zb, axis, r + d) for d in (-h, 0.0, h)])

    fluid.add_post_step(hook)
    steps = int(round(0.03 / dt))
    fluid.advance(steps=steps, dt=dt)
    Va, qa = np.array(V), np.array(q)
    assert 110e-6 < Va[0] < 125e-6  # the LV cavity up to the base plane
    assert np.all(np.diff(Va) < 0.0)  # shrinks every step
    assert Va[0] - Va[-1] > 10e-6  # measured 18.5 mL in 30 ms (partitioned, 10x dense wall: 19.6)
    # flux out through the base ring's disk against -dV/dt (steps after the first third): the IB wall
    # moves with the blood, so it does not leak as the partitioned coupling's (0.82 at this grid):
    # measured 1.04; a disk a cell narrower 0.74, a cell wider 0.95 (return flow outside the rim)
    ej = -np.diff(Va) / dt
    late = slice(steps // 3, None)
    ratio = [qa[late, k].sum() / ej[late].sum() for k in range(3)]
    assert 0.9 < ratio[1] < 1.15
    assert ratio[1] > max(ratio[0], ratio[2])
    # the tissue keeps its volume (bulk modulus 1 MPa and the incompressible fluid): measured -0.13 %
    assert abs(solid.volume() / w0 - 1.0) < 5e-3
    assert ib.elastic_energy_J > 0.0 and solid.energy_J == ib.elastic_energy_J
    assert np.isfinite(solid.v).all() and float(np.abs(solid.v[solid.clamped]).max()) == 0.0


@pytest.mark.parametrize("factor, stable", [(1.0, True), (4.0, False)])
def test_time_step_estimate_is_stable_and_four_times_it_diverges(heart, factor, stable):
    # T_a ramped to 20 kPa over 10 ms, the estimate at rest (231 us; the solid's own explicit limit
    # with its bulk term: 79 us): measured 1x runs 300 steps (69 ms), 1.5x diverges at step 245 (the
    # stiffening under tension), 2x at 60, 4x at 5 (cause "cfl"); the same at a bulk modulus of 50 kPa
    fluid, solid, ib = scene(heart, tension=lambda t: 20.0 * min(t / 0.01, 1.0))
    dt = factor * ib.time_step_estimate()
    assert 2e-4 < dt / factor < 2.6e-4
    if stable:
        fluid.advance(steps=150, dt=dt)
        assert np.isfinite(solid.x).all() and fluid.diagnostics().max_velocity < 5.0  # measured 3.0
    else:
        with pytest.raises(SolverDiverged):
            fluid.advance(steps=40, dt=dt)


@pytest.mark.parametrize("sealed", [False, True])
def test_spread_force_is_the_sum_of_the_nodal_forces(heart, sealed):
    ta = np.random.default_rng(1).uniform(0.0, 30.0, heart.myocardium.cells.shape[0])
    fluid, solid, ib = scene(heart, tension=ta, sealed=sealed)
    assert (ib.n_seal_points > 0) == sealed
    seen = []
    cv = RHO * fluid.box.cell_volume

    def capture(stage):  # runs after the solid's forcing in the same group: sees its force
        if stage.substep == 0:
            seen.append([cv * float(f.sum()) for f in (stage.fx, stage.fy, stage.fz)])

    fluid.add_forcing(capture)
    fluid.advance(steps=2, dt=ib.time_step_estimate())
    total = ib.force_on_fluid()
    # the clamped base carries the rest: the free nodes' forces do not sum to zero
    assert float(np.abs(total).max()) > 1e-3
    assert np.allclose(seen[-1], total, rtol=1e-10, atol=1e-14)  # MLS weights sum to one
    F = np.zeros_like(solid.x)
    solid._eval(ib._xs, F, 1, ta * 1e3, 0)
    assert np.allclose(F[~solid.clamped].sum(axis=0), total, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_sub_triangle_points_integrate_linear_functions(k):
    b = sub_triangle_points(k)
    assert b.shape == (k * k, 3) and np.all(b > 0.0) and np.allclose(b.sum(axis=1), 1.0)
    assert np.allclose(b.mean(axis=0), 1.0 / 3.0)  # the exact integral of each barycentric coordinate
    # the points are the sub-triangles' centroids: no two closer than a third of a sub-edge's height
    d = np.linalg.norm(b[:, None, :2] - b[None, :, :2], axis=-1) + np.eye(k * k)
    assert d.min() > 0.3 / k


def test_sealed_nodes_move_with_the_projected_velocity(heart):
    """A uniform flow moves every node with it (MLS reproduces constants, the lumped projection keeps
    them); a shear flow moves the sealed nodes with their surface average, the others as before."""
    fluid, solid, ib = scene(heart, sealed=True)
    _, plain_solid, plain = scene(heart, sealed=False)
    free = ~solid.clamped
    shape = fluid.box.padded_shape
    uniform = [np.full(shape, 0.01 * (c + 1)) for c in range(3)]
    v = ib.node_velocity(uniform)
    assert np.allclose(v[free], [0.01, 0.02, 0.03], rtol=0.0, atol=1e-12)
    assert float(np.abs(v[solid.clamped]).max()) == 0.0
    z = fluid.box.padded_coordinates("u", 2)
    wave = [np.broadcast_to(np.sin(z / 0.005)[None, None, :], shape).copy(), np.zeros(shape), np.zeros(shape)]
    vs, vp = ib.node_velocity(wave), plain.node_velocity(wave)
    sealed_nodes = np.unique(cavity_faces(heart))
    sealed_nodes = sealed_nodes[free[sealed_nodes]]
    others = np.setdiff1d(np.flatnonzero(free), sealed_nodes)
    assert np.array_equal(vs[others], vp[others])
    # a 1 m/s wave of 31 mm wavelength: the averages over the faces around the sealed nodes (~10 mm
    # across) differ from the values at the nodes and have less variance
    a, b = vs[sealed_nodes, 0], vp[sealed_nodes, 0]
    assert float(np.abs(a - b).max()) > 0.02
    assert float(np.sqrt(np.mean(a * a))) < float(np.sqrt(np.mean(b * b)))


def test_drag_relaxes_only_the_blood_moving_against_the_tissue(heart):
    """A uniform flow is a rigid motion of blood and tissue together: no drag anywhere. On top of it a
    random perturbation is relaxed by the fraction where the nodes' density is full, by less at the
    wall's edge, and left alone a kernel width away from the tissue."""
    from solver.fluid.solver import Substep

    fraction = 0.5
    fluid, solid, ib = scene(heart, drag=fraction, clamp=False)
    fluid.advance(steps=1, dt=ib.time_step_estimate())  # allocate; the solid at rest stays at rest
    shape, dts = fluid.box.padded_shape, 1e-4
    u0 = [np.full(shape, 0.01 * (c + 1)) for c in range(3)]
    for c, name in enumerate("uvw"):
        fluid.padded[name][...] = u0[c]
    ib.sync()

    def force(u):
        f = [np.zeros(shape) for _ in range(3)]
        ib(Substep(fluid.step_count, 0, fluid.time_s, dts, fluid.time_s + dts, *[a.copy() for a in u], *f,
                   fluid.box))
        return f

    f = force(u0)
    assert max(float(np.abs(a).max()) for a in f) * dts < 1e-12  # round-off (measured 3e-14 m/s)
    noise = [np.random.default_rng(c).normal(0.0, 0.1, shape) for c in range(3)]
    f = force([a + b for a, b in zip(u0, noise, strict=True)])
    du = [a * dts for a in f]
    coef = [ib._drag_grids[c][2] for c in range(3)]
    full = [c == fraction for c in coef]
    assert all(m.sum() > 1000 for m in full)  # the wall's cells (1563 nodes, 4 mm cells)
    for c in range(3):
        assert np.allclose(du[c][full[c]], -fraction * noise[c][full[c]] + fraction * (
            ib._drag_grids[c][3][full[c]] - u0[c][full[c]]), atol=1e-14)
        assert float(np.abs(du[c][coef[c] == 0.0]).max()) < 1e-15  # the at-rest solid's round-off
        edge = (coef[c] > 0.0) & (coef[c] < fraction)
        assert edge.sum() > 100
    # a kernel width off the tissue nothing is touched: the box's corners are far from the wall
    assert all(float(np.abs(a[:4, :4, :4]).max()) < 1e-15 for a in du)
    with pytest.raises(InputError):
        ib.set_drag(1.0)


def test_tether_pulls_back_along_the_normal_and_enters_the_step_limit(heart):
    fluid, solid, ib = scene(heart)
    dt_free = ib.time_step_estimate()
    rng = np.random.default_rng(3)
    n = rng.normal(size=solid.x.shape)
    n /= np.linalg.norm(n, axis=1)[:, None]
    k = np.zeros(solid.n_nodes)
    k[::7] = 50.0
    ib.set_tether(k, n)
    d = rng.normal(size=solid.x.shape) * 1e-4
    F = np.zeros_like(solid.x)
    energy = ib._tether_forces(solid.nodes0_m + d, F)
    dn = np.einsum("ij,ij->i", d, n)
    E = -(k * dn)[:, None] * n
    assert float(np.abs(F - E).max()) < 1e-12 * float(np.abs(E).max()), (np.abs(F - E).max(), np.abs(E).max())
    assert energy == pytest.approx(0.5 * float(np.dot(k, dn * dn)), rel=1e-12)
    # springs far stiffer than the tissue set the step: ~ 1/sqrt(k) (the bound is additive in k)
    assert ib.time_step_estimate() <= dt_free
    ib.set_tether(np.full(solid.n_nodes, 1e6), n)
    dt6 = ib.time_step_estimate()
    ib.set_tether(np.full(solid.n_nodes, 4e6), n)
    assert ib.time_step_estimate() / dt6 == pytest.approx(0.5, rel=0.05)
    with pytest.raises(InputError):
        ib.set_tether(np.full(solid.n_nodes, -1.0), n)
    with pytest.raises(InputError):
        ib.set_tether(k, n[:5])


def test_inputs_and_inversion(heart):
    fluid, solid, ib = scene(heart)
    with pytest.raises(InputError):
        ib.set_tension(np.zeros(3))
    with pytest.raises(InputError):
        ib.set_tension(np.full(solid.n_tets, np.nan))
    with pytest.raises(InputError):
        ImmersedSolid(fluid.box, solid, -1.0)
    with pytest.raises(InputError):
        ImmersedSolid(fluid.box, solid, RHO, sealed_faces=np.array([[0, 1, solid.n_nodes]]))
    with pytest.raises(InputError):
        ImmersedSolid(fluid.box, solid, RHO, sealed_faces=cavity_faces(heart), seal_points_per_edge=0)
    ib.set_tension(10.0)
    assert np.allclose(ib.tension_kPa, 10.0)
    x = solid.x.copy()
    t = solid.tets[0]
    x[t[0]] = x[t[1:]].mean(axis=0) * 2.0 - x[t[0]]  # mirror one node through the opposite face
    solid.x[:] = x
    with pytest.raises(SolverDiverged) as err:
        fluid.advance(steps=1, dt=1e-5)
    assert err.value.cause == "inverted"


@pytest.mark.parametrize("stretch", [0.9, 1.05])
def test_length_dependent_tension_scales_with_the_fibre_stretch(heart, stretch):
    """A uniform dilation by s stretches every fibre by s, so with beta the active force is that of
    the tension scaled by 1 + beta (s - 1); a rotation leaves every fibre's length, and the factor 1."""
    from solver.coupling.immersed_solid import _active_factor

    beta = 4.0
    fluid, solid, ib = scene(heart, clamp=False)
    ta = np.random.default_rng(2).uniform(10.0, 40.0, solid.n_tets)
    c = solid.x.mean(axis=0)
    dilated = c + stretch * (solid.x - c)
    out = np.zeros(solid.n_tets)
    none = np.zeros(0)
    lmin = _active_factor(dilated, solid.tets, solid._grads, solid.fibres, beta, ta, out, none, none, 0.0,
                          0.0, 0.25, 1.0)
    assert lmin == pytest.approx(stretch, rel=1e-12)
    assert np.allclose(out, ta * (1.0 + beta * (stretch - 1.0)), rtol=1e-12)
    th = 0.7
    rot = np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0], [0.0, 0.0, 1.0]])
    _active_factor((solid.x - c) @ rot.T, solid.tets, solid._grads, solid.fibres, beta, ta, out, none, none,
                   0.0, 0.0, 0.25, 1.0)
    assert np.allclose(out, ta, rtol=1e-12)
    # in the coupled step: the nodal forces with beta exceed those without by beta (s - 1) times
    # the active forces of the given tension (the passive forces of the dilated tissue are the same)
    F, xs = [], None
    for b in (0.0, beta):
        fl, so, im = scene(heart, tension=ta, clamp=False)
        im.set_length_dependence(b)
        so.x[:] = c + stretch * (so.x - c)
        fl.advance(steps=1, dt=1e-6)
        F.append(im._F.copy())
        xs = im._xs
    active = so.active_forces(xs, ta, np.zeros_like(so.x))
    assert np.allclose(F[1] - F[0], beta * (stretch - 1.0) * active, rtol=1e-8, atol=1e-12)
    assert float(np.abs(active).max()) > 1e-4
    with pytest.raises(InputError):
        ib.set_length_dependence(-1.0)


def test_force_velocity_factor_follows_hill_on_the_filtered_shortening_rate(heart):
    """Uniform dilations c + s_k (x - c) at 1 ms intervals: every fibre's stretch is s_k, its rate
    (s_k - s_{k-1}) / dt; the factor is Hill's (1 - r/v) / (1 + r / (a v)) of the shortening rate
    filtered as asked, 1 while lengthening, 0 past v_max (with the length factor on top)."""
    from solver.coupling.immersed_solid import _active_factor

    _, solid, _ = scene(heart, clamp=False)
    m = solid.n_tets
    ta = np.full(m, 30e3)
    c = solid.x.mean(axis=0)
    out, lam, rate = np.zeros(m), np.zeros(m), np.zeros(m)
    v, a, dt, beta = 2.0, 0.25, 1e-3, 1.0

    def at(s, alpha):
        _active_factor(c + s * (solid.x - c), solid.tets, solid._grads, solid.fibres, beta, ta, out, lam,
                       rate, dt if lam[0] else 0.0, 1.0 / v, a, alpha)
        return out / (ta * (1.0 + beta * (s - 1.0)))

    assert np.allclose(at(1.0, 1.0), 1.0)  # the first call: no rate yet
    assert np.allclose(lam, 1.0, rtol=1e-12) and not rate.any()
    f = at(0.999, 1.0)  # shortening at 1 /s (v / 2)
    assert np.allclose(rate, -1.0, rtol=1e-6)
    assert np.allclose(f, 0.5 / (1.0 + 0.5 / a), rtol=1e-6)
    f = at(0.998, 0.5)  # filtered: half-way from -1 to -1 stays -1
    assert np.allclose(rate, -1.0, rtol=1e-6)
    f = at(0.998, 0.5)  # held: the filtered rate halves towards 0
    assert np.allclose(rate, -0.5, rtol=1e-6) and np.allclose(f, 0.75 / (1.0 + 0.25 / a), rtol=1e-6)
    assert np.allclose(at(1.0, 1.0), 1.0)  # lengthening at 2 /s: isometric
    assert np.allclose(at(0.997, 1.0), 0.0)  # shortening at 3 /s > v_max: no tension


def test_force_velocity_slows_the_ejection_stably_and_resumes_from_its_state(heart):
    """The ejection of ``test_contraction_ejects_through_the_base`` (20 kPa in 40 ms) with Hill's
    relation at v_max = 1 /s: stable at the step estimate, the cavity shrinks more slowly than with the
    isometric tension, and a scene restored from a mid-run state (positions, the fluid, the rate's
    state) goes on exactly as the uninterrupted run."""
    def make(vmax):
        fl, so, ib = scene(heart, tension=lambda t: 20.0 * min(t / 0.04, 1.0))
        ib.set_velocity_dependence(vmax)
        return fl, so, ib

    faces = cavity_faces(heart)
    runs = {}
    for vmax in (0.0, 1.0):
        fl, so, ib = make(vmax)
        dt = ib.time_step_estimate()
        fl.advance(steps=70, dt=dt)
        mid = ({n: fl.padded[n].copy() for n in "uvwp"}, fl.time_s, fl.step_count, so.x.copy(), so.v.copy(),
               ib.rate_state())
        fl.advance(steps=60, dt=dt)
        runs[vmax] = (cavity_volume(so.x, faces), so.x.copy(), mid, dt, ib)
    V0 = cavity_volume(scene(heart)[1].x, faces)
    shrink = {k: V0 - r[0] for k, r in runs.items()}
    # measured (30 ms): isometric 18.5 mL
    assert shrink[0.0] > 10e-6
    assert 0.2 * shrink[0.0] < shrink[1.0] < 0.9 * shrink[0.0]
    _, x_end, (pad, t, n, x, v, st), dt, ib = runs[1.0]
    assert st["rate"].min() < -0.05  # the fibres were shortening
    assert ib.rate_state()["t"][0] > st["t"][0]
    fl, so, ib2 = make(1.0)
    for k in "uvwp":
        np.copyto(fl.padded[k], pad[k])
    fl.time_s, fl.step_count = t, n
    so.set_positions(x, v)
    ib2.sync()
    ib2.restore_rate_state(st)
    fl.advance(steps=60, dt=dt)
    assert np.allclose(so.x, x_end, rtol=0.0, atol=1e-12)
    with pytest.raises(InputError):
        ib2.set_velocity_dependence(0.01)
    with pytest.raises(InputError):
        ib2.set_velocity_dependence(2.0, curvature=0.0)


def test_active_membrane_hook_adds_its_force():
    n, h = 12, 0.01 / 12
    box = Box((n, n, n), (0.01, 0.01, 0.01))
    fluid = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=NU, density_kg_per_m3=RHO),
                        TimeStepping(viscous="explicit"), planner_effort="FFTW_ESTIMATE", threads=1)
    net = SpringNetwork(icosphere(2, 0.0025, (0.005, 0.005, 0.005)), MembraneMaterial(), 1e-3)
    g = np.array([0.0, 0.0, 1e-6])
    seen = []

    def push(x, out):
        seen.append(x.copy())
        out += g

    mem = ActiveMembranes(box, [net], RHO, extra_forces=[push])
    mem.attach(fluid)
    fluid.advance(steps=1, dt=1e-5)
    assert len(seen) == 1 and np.allclose(seen[0], net.x, atol=1e-9)  # at X* (~X at rest)
    # internal forces of a free network sum to zero: the total is the hook's
    assert np.allclose(mem.force_on_fluid(0), net.mesh.n_nodes * g, rtol=1e-9, atol=1e-15)
    assert fluid.diagnostics().max_velocity > 0.0 and h > 0.0
    with pytest.raises(InputError):
        ActiveMembranes(box, [net], RHO, extra_forces=[None, None])
