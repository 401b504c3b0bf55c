"""Assembled implicit system and its factorisation as the CG preconditioner
(``SpringNetwork(linear_solver="factorised")``, :mod:`solver.structure.linear`)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu, spsolve_triangular

from solver.errors import InputError
from solver.structure import MembraneMaterial, SpringNetwork, grid_surface, icosphere
from solver.structure import kernels as K
from solver.structure.linear import NO_FACTORS, FactorisedPreconditioner, apply_lu

R = 5e-3
DT = 2e-4  # about the fluid step of the benchmarks: far beyond the explicit limit of these meshes


def sphere(sub: int = 2, kv: float = 0.0, **kw) -> SpringNetwork:
    net = SpringNetwork(icosphere(sub, R), MembraneMaterial(damping_per_s=50.0), 1e-3,
                        fibre_direction=np.array([1.0, 0.0, 0.0]), volume_modulus_Pa=kv,
                        integrator="implicit", **kw)
    net.set_positions(net.x, 1e-2 * np.random.default_rng(3).standard_normal(net.x.shape))
    return net


def sheet(**kw) -> SpringNetwork:
    u, v = np.meshgrid(np.linspace(0, 1e-2, 9), np.linspace(0, 1e-2, 9), indexing="ij")
    mesh = grid_surface(np.stack([u, v, 0.0 * u], axis=-1))
    x = mesh.nodes
    clamped = (x[:, 0] < 1e-9) | (x[:, 0] > 1e-2 - 1e-9) | (x[:, 1] < 1e-9) | (x[:, 1] > 1e-2 - 1e-9)
    return SpringNetwork(mesh, MembraneMaterial(damping_per_s=2000.0), 2e-4, clamped=clamped,
                         integrator="implicit", **kw)


def tangent(net: SpringNetwork, x: np.ndarray):
    m = net.mesh
    ne, nh, n = len(m.edges), len(m.hinges), m.n_nodes
    ek, ed, hg, hk, gv, blk = (np.zeros((ne, 2)), np.zeros((ne, 3)), np.zeros((nh, 4, 3)), np.zeros(nh),
                               np.zeros((n, 3)), np.zeros((n, 6)))
    kvc = K.tangent_stiffness(x, m.edges, net._l0, net._c, net._a, m.hinges, net._theta0, net._kb, m.faces,
                              net._kv, net._v0, ek, ed, hg, hk, gv, blk)
    return ek, ed, hg, hk, gv, kvc


@pytest.mark.parametrize("make", [sheet, lambda: sphere(kv=1e4)])
def test_assembled_system_is_the_matrix_free_one(make):
    """J p (assembled) = (mcoef M + kcoef K) p (matrix-free) on the free nodes, the volume term left out;
    clamped rows and columns are m_i I; the factors invert J."""
    net = make()
    rng = np.random.default_rng(5)
    x = net.x + 0.05 * np.mean(net._l0) * rng.standard_normal(net.x.shape)
    x[:, :2] *= 1.05  # stretched: the edges' geometric terms are on
    ek, ed, hg, hk, gv, _kvc = tangent(net, x)
    m = net.mesh
    mcoef, kcoef = 1.01, DT * DT
    pre = FactorisedPreconditioner(m.n_nodes, m.edges, m.hinges)
    pre.factorise(mcoef, kcoef, m.edges, ek, ed, m.hinges, hk, hg, net.mass_kg, net._inv_mass)
    J = pre.pattern.matrix()
    free = ~net.clamped
    p = rng.standard_normal(x.shape)
    p[~free] = 0.0
    kp = np.zeros_like(p)
    K.stiffness_product(p, kp, m.edges, ek, ed, m.hinges, hg, hk, gv, 0.0)  # without the volume term
    want = mcoef * net.mass_kg[:, None] * p + kcoef * kp
    got = (J @ p.ravel()).reshape(-1, 3)
    assert np.abs(got[free] - want[free]).max() < 1e-12 * np.abs(want).max()
    if (~free).any():
        e = np.zeros_like(p)
        c = int(np.flatnonzero(~free)[0])
        e[c, 1] = 1.0
        col = (J @ e.ravel()).reshape(-1, 3)
        assert col[c, 1] == net.mass_kg[c] and np.count_nonzero(col) == 1
    r = rng.standard_normal(x.shape)
    z = np.zeros_like(r)
    apply_lu(r, z, pre.arrays)
    assert np.linalg.norm(J @ z.ravel() - r.ravel()) < 1e-5 * np.linalg.norm(r)  # float32 factors


@pytest.mark.parametrize("make", [sheet, lambda: sphere(kv=1e4), lambda: sphere(4)])
def test_supernodal_apply_is_the_triangular_solves_with_the_factors(make):
    """apply_lu (supernodal panels) = P^T L^-T D^-1 L^-1 P r by scipy's sparse triangular solves with
    SuperLU's own factors of the reordered J (L rounded to float32 as stored), to float64 rounding
    (measured <= 4e-15): on a clamped sheet (81 nodes, 32 clamped: z = r / m there), a 162-node and a
    2562-node sphere. The supernodes cover the nodes in order, some span many nodes, and the panels
    pad at most 10 % zeros to L's 3 x 3 blocks (relaxed supernodes)."""
    net = make()
    m = net.mesh
    n = m.n_nodes
    ek, ed, hg, hk, _gv, _kvc = tangent(net, net.x)
    pre = FactorisedPreconditioner(n, m.edges, m.hinges)
    pre.factorise(1.01, DT * DT, m.edges, ek, ed, m.hinges, hk, hg, net.mass_kg, net._inv_mass)
    assert pre.order is not None and np.array_equal(np.sort(pre.order), np.arange(n))
    q = (3 * pre.order[:, None] + np.arange(3)).ravel()
    lu = splu(pre.pattern.matrix()[q][:, q].tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0,
              options=dict(SymmetricMode=True))
    low = sp.tril(lu.L, format="csr").astype(np.float32).astype(np.float64)
    r = np.random.default_rng(2).standard_normal((n, 3))
    y = spsolve_triangular(low, r.ravel()[q], lower=True, unit_diagonal=True)
    w = spsolve_triangular(low.T.tocsr(), y / lu.U.diagonal(), lower=False, unit_diagonal=True)
    want = np.empty(3 * n)
    want[q] = w
    z = np.zeros_like(r)
    apply_lu(r, z, pre.arrays)
    assert np.abs(z.ravel() - want).max() < 1e-13 * np.abs(want).max()
    c = net.clamped
    if c.any():
        assert np.allclose(z[c], r[c] / net.mass_kg[c, None], rtol=1e-14, atol=0.0)
    sn, rp, rows, vp, vals = pre.arrays[:5]
    assert sn[0] == 0 and sn[-1] == n and np.all(np.diff(sn) > 0) and len(rp) == len(sn) == len(vp)
    assert np.diff(sn).max() >= (5 if n < 100 else 40)
    assert len(vals) == vp[-1] <= 1.1 * pre.nnz_factors  # relaxed supernodes: a few zeros padded
    for s in range(len(sn) - 1):  # the rows below each supernode: sorted, below it
        below = rows[rp[s]:rp[s + 1]]
        assert np.all(np.diff(below) > 0) and (len(below) == 0 or below[0] >= sn[s + 1])
    assert all(type(a) is type(b) and a.dtype == b.dtype and a.ndim == b.ndim
               for a, b in zip(NO_FACTORS, pre.arrays, strict=True))
    assert NO_FACTORS[0].shape[0] == 0


def _trajectory(net: SpringNetwork, steps: int, load: np.ndarray) -> tuple[np.ndarray, list[int]]:
    its = []
    for _ in range(steps):
        net.advance(DT, load)
        its.append(net.last_linear_iterations)
    return net.x.copy(), its


@pytest.mark.parametrize("kv", [0.0, 1e4])
def test_factorised_step_is_the_converged_cg_step(kv):
    """Sphere of 162 nodes from random velocities under a load, 12 steps: with a tight tolerance both
    preconditioners give the same trajectory; at the default tolerance the factorised one needs at
    most a few iterations per step (block Jacobi: tens) and is at least as close to the converged
    trajectory (the same stopping test, in the block-Jacobi norm)."""
    load = 2e-4 * np.tanh(icosphere(2, R).nodes / R)
    tight = dict(linear_tolerance=1e-10, max_linear_iterations=5000)
    x_ref, it_ref = _trajectory(sphere(kv=kv, linear_solver="cg", **tight), 12, load)
    x_fac, it_fac = _trajectory(sphere(kv=kv, linear_solver="factorised", **tight), 12, load)
    disp = np.abs(x_ref - icosphere(2, R).nodes).max()
    assert np.abs(x_fac - x_ref).max() < 1e-7 * disp
    assert max(it_fac) < min(it_ref) / 3
    net_cg, net_fac = sphere(kv=kv, linear_solver="cg"), sphere(kv=kv, linear_solver="factorised")
    x_cg, it_cg = _trajectory(net_cg, 12, load)
    x_f, it_f = _trajectory(net_fac, 12, load)
    assert min(it_cg[2:]) > 10 and max(it_f) <= (2 if kv == 0.0 else 6)
    assert np.abs(x_f - x_ref).max() <= np.abs(x_cg - x_ref).max()
    assert net_fac.factorisations <= 2 and net_cg.factorisations == 0


def test_factorised_clamped_sheet_reaches_the_same_equilibrium():
    """Clamped sheet under a dead load, steps of 30 explicit steps, 4 Newton iterations: clamped nodes
    stay where they are, and both preconditioners reach the same static deflection."""
    out = []
    for solver in ("cg", "factorised"):
        net = sheet(newton_iterations=4, linear_tolerance=1e-8, linear_solver=solver)
        x0 = net.x.copy()
        load = np.zeros_like(net.x)
        load[:, 2] = 2e-3
        load[:, 0] = 3e-4
        dt = 30 * net.stable_time_step()
        for _ in range(40):
            net.advance(dt, load)
        assert np.array_equal(net.x[net.clamped], x0[net.clamped])
        assert not np.any(net.v[net.clamped])
        out.append(net.x.copy())
    assert np.abs(out[1] - out[0]).max() < 1e-9 * np.abs(out[0][:, 2]).max()


def test_refactorised_when_the_factors_no_longer_fit():
    """The factors are redone when dt changes, and when a step needs more CG iterations than
    ``refactor_iterations``; stale factors (of the rest state, under a large deformation) still give
    the right step (they only precondition)."""
    net = sphere(linear_solver="factorised", refactor_iterations=1000)
    net.advance(DT)
    assert net.factorisations == 1
    net.advance(DT)
    assert net.factorisations == 1
    net.advance(2 * DT)
    assert net.factorisations == 2
    # a large deformation with the factors of the former state: more iterations, same answer
    ref = sphere(linear_tolerance=1e-10, max_linear_iterations=5000, linear_solver="cg")
    for a in (net, ref):
        a.linear_tolerance = 1e-10
        a.max_linear_iterations = 5000
        a.set_positions(icosphere(2, R).nodes * np.array([1.3, 1.0, 0.8]), np.zeros_like(a.x))
    net.refactor_iterations = 3
    net.advance(2 * DT)
    ref.advance(2 * DT)
    assert net.factorisations == 2 and net.last_linear_iterations > 3  # stale: many iterations
    assert np.abs(net.x - ref.x).max() < 1e-8 * np.abs(ref.x).max()
    net.advance(2 * DT)
    assert net.factorisations == 3  # redone after the expensive step
    ref.advance(2 * DT)
    assert np.abs(net.x - ref.x).max() < 1e-8 * np.abs(ref.x).max()


def test_failed_factorisation_falls_back_to_block_jacobi(monkeypatch):
    """If SuperLU fails (J not positive definite), the step is the block-Jacobi CG's, bit for bit."""
    import solver.structure.linear as lin

    def fail(*args, **kwargs):
        raise RuntimeError("Factor is exactly singular")

    monkeypatch.setattr(lin, "splu", fail)
    load = 2e-4 * np.tanh(icosphere(2, R).nodes / R)
    x_f, it_f = _trajectory(sphere(linear_solver="factorised"), 4, load)
    x_c, it_c = _trajectory(sphere(linear_solver="cg"), 4, load)
    assert np.array_equal(x_f, x_c) and it_f == it_c and min(it_c[2:]) > 10


def test_linear_solver_option_is_checked():
    with pytest.raises(InputError):
        sphere(linear_solver="lu")
    with pytest.raises(InputError):
        sphere(refactor_iterations=0)
    assert sphere().linear_solver == "factorised"
