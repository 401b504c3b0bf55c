"""Implicit spring-network integrators (backward Euler, trapezoidal): tangent stiffness, convergence
order in dt against a fine Verlet reference, stability far beyond the explicit limit, static
equilibrium against an independent energy minimisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from solver.errors import InputError
from solver.structure import MembraneMaterial, SpringNetwork, grid_surface, icosphere
from solver.structure import kernels as K

R = 5e-3
TIGHT = dict(newton_iterations=30, newton_tolerance=1e-9, linear_tolerance=1e-12, max_linear_iterations=5000)


def sphere(integrator: str = "verlet", damping: float = 0.0, sub: int = 1, **kw) -> SpringNetwork:
    return SpringNetwork(icosphere(sub, R), MembraneMaterial(damping_per_s=damping), 1e-3,
                         fibre_direction=np.array([1.0, 0.0, 0.0]), volume_modulus_Pa=1e4,
                         integrator=integrator, **kw)


def flat_sheet(integrator: str = "implicit", **kw) -> SpringNetwork:
    u, v = np.meshgrid(np.linspace(0, 1e-2, 9), np.linspace(0, 1e-2, 9), indexing="ij")
    mesh = grid_surface(np.stack([u, v, 0.0 * u], axis=-1))
    x = mesh.nodes
    clamped = (x[:, 0] < 1e-9) | (x[:, 0] > 1e-2 - 1e-9) | (x[:, 1] < 1e-9) | (x[:, 1] > 1e-2 - 1e-9)
    return SpringNetwork(mesh, MembraneMaterial(damping_per_s=2000.0), 2e-4, clamped=clamped,
                         integrator=integrator, **kw)


def test_tangent_stiffness_is_the_hessian_where_the_projection_is_inactive():
    """Uniformly stretched flat sheet: every edge in tension, every hinge at its rest angle, so the
    projected tangent of the implicit solver equals the Hessian (central differences of the forces)."""
    net = flat_sheet()
    x = net.x * np.array([1.1, 1.05, 1.0])
    m = net.mesh
    ne, nh, n = len(m.edges), len(m.hinges), m.n_nodes
    ek, ed, hg, hk, gv, blk = (np.zeros((ne, 2)), np.zeros((ne, 3)), np.zeros((nh, 4, 3)), np.zeros(nh),
                               np.zeros((n, 3)), np.zeros((n, 6)))
    kvc = K.tangent_stiffness(x, m.edges, net._l0, net._c, net._a, m.hinges, net._theta0, net._kb, m.faces,
                              0.0, 1.0, ek, ed, hg, hk, gv, blk)
    rng = np.random.default_rng(2)
    p = rng.standard_normal(x.shape)
    kp = np.zeros_like(x)
    K.stiffness_product(p, kp, m.edges, ek, ed, m.hinges, hg, hk, gv, kvc)
    eps = 1e-7 * float(np.mean(net._l0))
    fp, fm = np.zeros_like(x), np.zeros_like(x)
    net.forces(x + eps * p, fp)
    net.forces(x - eps * p, fm)
    hp = -(fp - fm) / (2 * eps)
    assert np.linalg.norm(kp - hp) / np.linalg.norm(hp) < 1e-5
    # out of plane too (bending): the hinge Gauss-Newton term is exact at theta = theta0
    p[:] = 0.0
    p[:, 2] = rng.standard_normal(n)
    K.stiffness_product(p, kp, m.edges, ek, ed, m.hinges, hg, hk, gv, kvc)
    net.forces(x + eps * p, fp)
    net.forces(x - eps * p, fm)
    hp = -(fp - fm) / (2 * eps)
    assert np.linalg.norm(kp - hp) / np.linalg.norm(hp) < 1e-5


def test_one_pass_state_equals_forces_and_tangent():
    """``elastic_state`` with the tangent (one pass, as each Newton iterate of ``implicit_step`` calls it)
    gives the forces and energy of its forces-only mode bit for bit, and the coefficients of
    ``tangent_stiffness`` (volume term on, strained and bent sphere)."""
    net = sphere(sub=2)
    m = net.mesh
    x = net.x + 0.1 * float(np.mean(net._l0)) * np.random.default_rng(4).standard_normal(net.x.shape)
    ne, nh, n = len(m.edges), len(m.hinges), m.n_nodes
    arrays = [(np.zeros((ne, 2)), np.zeros((ne, 3)), np.zeros((nh, 4, 3)), np.zeros(nh), np.zeros((n, 3)),
               np.zeros((n, 6))) for _ in range(2)]
    geometry = (m.edges, net._l0, net._c, net._a, m.hinges)
    rest = (net._kb, m.faces, net._kv, net._v0)
    f1, f0 = np.zeros_like(x), np.zeros_like(x)
    e1, kvc1 = K.elastic_state(x, *geometry, net._cos0, net._sin0, *rest, f1, *arrays[0])
    e2, e3 = np.empty((0, 2)), np.empty((0, 4, 3))
    e0, kvc0 = K.elastic_state(x, *geometry, net._cos0, net._sin0, *rest, f0, e2, e2, e3, np.empty(0),
                               e2, e2)
    assert e1 == e0 and np.array_equal(f1, f0) and kvc0 == 0.0
    kvc = K.tangent_stiffness(x, *geometry, net._theta0, *rest, *arrays[1])
    assert kvc == kvc1 == net._kv / net._v0
    for fused, separate in zip(arrays[0], arrays[1], strict=True):
        np.testing.assert_allclose(fused, separate, rtol=1e-14, atol=1e-14 * np.abs(separate).max())
    assert (arrays[0][3] > 0).any() and (arrays[0][0][:, 0] > 0).any()  # hinges and tension: not trivial


def _run(net: SpringNetwork, v0: np.ndarray, load: np.ndarray, dt: float, steps: int) -> np.ndarray:
    net.set_positions(net.x, v0)
    for _ in range(steps):
        net.advance(dt, load)
    return net.x.copy()


@pytest.mark.parametrize("integrator, order, steps", [("implicit", 1.0, (80, 160, 320)),
                                                     ("trapezoidal", 2.0, (20, 40, 80))])
def test_convergence_order_in_dt_against_fine_verlet(integrator, order, steps):
    """Damped sphere (42 nodes) from a smooth initial velocity under a constant load, T = 10 Gershgorin
    steps: the error against Verlet at 1/16 of its stable step falls as dt^order (measured: backward
    Euler 0.94, 0.97; trapezoidal 1.97, 2.15)."""
    probe = sphere()
    x0 = probe.x.copy()
    v0 = 0.3 * np.cross(np.array([0.2, 0.5, 1.0]), x0) / R + 0.2 * x0 / R * (x0[:, :1] / R)
    load = 2e-3 * np.tanh(x0 / R)
    T = 10 * probe.stable_time_step()
    ref_x = _run(sphere(damping=200.0), v0, load, T / 160, 160)  # Verlet, 1/16 of its own step
    errs = []
    for n in steps:
        net = sphere(integrator, damping=200.0, **TIGHT)
        errs.append(float(np.abs(_run(net, v0, load, T / n, n) - ref_x).max()))
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(abs(o - order) < 0.2 for o in orders), (errs, orders)


@pytest.mark.parametrize("integrator", ["implicit", "trapezoidal"])
def test_stable_far_beyond_the_explicit_limit(integrator):
    """Undamped sphere (162 nodes), random node velocities, dt = 50 Gershgorin steps (about 30 times
    the true explicit limit): energy is bounded (trapezoidal: conserved to 1 %; backward Euler:
    dissipated, never gained), while Verlet at this step blows up."""
    net = sphere(integrator, sub=2, newton_iterations=5, linear_tolerance=1e-6)
    rng = np.random.default_rng(7)
    dt = 50 * net.stable_time_step()
    net.set_positions(net.x, 0.05 * rng.standard_normal(net.x.shape))
    e0 = net.kinetic_energy() + net.energy_J
    energies = []
    for _ in range(200):
        net.advance(dt)
        energies.append(net.kinetic_energy() + net.energy_J)
    energies = np.array(energies)
    assert np.isfinite(energies).all()
    if integrator == "implicit":
        assert energies.max() <= e0 * (1 + 1e-6) and np.all(np.diff(energies) <= 1e-9 * e0)
        assert energies[-1] < 0.5 * e0
    else:
        assert np.abs(energies / e0 - 1).max() < 0.01
    verlet = sphere(sub=2)  # the explicit scheme at this step (one substep per step): blows up
    verlet.set_positions(verlet.x, 0.05 * np.random.default_rng(7).standard_normal(verlet.x.shape))
    m = verlet.mesh
    with np.errstate(all="ignore"):
        for _ in range(50):
            K.verlet_substeps(verlet.x, verlet.v, verlet.f, verlet.f_ext, verlet._inv_mass, 0.0, dt, 1,
                              m.edges, verlet._l0, verlet._c, verlet._a, m.hinges, verlet._theta0, verlet._kb,
                              m.faces, verlet._kv, verlet._v0)
        e_verlet = verlet.kinetic_energy()
    assert not e_verlet < 1e3 * e0


def test_static_equilibrium_under_load_equals_the_energy_minimum():
    """Clamped square sheet, Fung springs and bending, a dead normal load: backward Euler with a step of
    30 explicit steps reaches the minimiser of E(x) - F.x found by L-BFGS (independently). (From rest,
    steps of 100 explicit steps diverge here: Newton without a line search on a slack membrane.)"""
    net = flat_sheet(newton_iterations=4, linear_tolerance=1e-8)
    free = ~net.clamped
    load = np.zeros_like(net.x)
    load[free, 2] = 2e-3  # N per node
    load[free, 0] = 3e-4
    dt = 30 * net.stable_time_step()
    for _ in range(50):
        net.advance(dt, load)
    deflection = float(net.x[:, 2].max())
    assert deflection > 2e-4  # a large deflection (the sheet is 10 mm wide, 0.2 mm thick)
    residual = net.f + load
    assert np.abs(residual[free]).max() < 1e-6 * np.abs(load).max()

    x0 = net.mesh.nodes
    scale, e_scale = 1e-3, 1e-6  # mm and microjoules: a well-scaled problem for L-BFGS

    def objective(z):
        x = x0.copy()
        x[free] = z.reshape(-1, 3) * scale
        f = np.zeros_like(x)
        e = net.forces(x, f)
        return (e - float((load * x).sum())) / e_scale, -(f + load)[free].ravel() * scale / e_scale

    z0 = x0[free].ravel() / scale + 0.1 * np.tile([0.0, 0.0, 1.0], int(free.sum()))
    sol = minimize(objective, z0, jac=True, method="L-BFGS-B",
                   options=dict(maxiter=20000, gtol=1e-12, ftol=1e-15, maxcor=30))
    x_min = sol.x.reshape(-1, 3) * scale
    assert np.abs(x_min - net.x[free]).max() < 1e-6 * deflection  # measured 5e-8


def test_integrator_option_is_checked_and_verlet_stays_the_default():
    assert sphere().integrator == "verlet"
    with pytest.raises(InputError):
        sphere("euler")
    net = sphere("implicit")
    assert net.advance(10 * net.stable_time_step()) == 1
