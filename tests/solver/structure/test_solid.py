"""Tetrahedral myocardium (TetSolid): forces = -grad E, invariance, analytic stress, active shortening,
momentum, stability limit, LV ejection. Tolerances are measured (numbers in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve
from scipy.sparse.linalg import LinearOperator, eigsh

from solver.electrophysiology.meshes import EllipsoidLV, slab_tets
from solver.electrophysiology.tension import active_nodal_forces
from solver.errors import InputError, SolverDiverged
from solver.structure import MyocardiumMaterial, TetSolid, boundary_faces, cavity_volume
from tests.solver.structure.fd import fd_gradient

MAT = MyocardiumMaterial()
L = (4.0, 2.0, 2.0)  # mm


def slab(fibre=(1.0, 0.0, 0.0), spacing=1.0, damping=0.0, clamped=None) -> TetSolid:
    mesh = slab_tets(L, spacing, fibre)
    mat = MyocardiumMaterial(damping_per_s=damping)
    return TetSolid.from_mesh(mesh, mat, clamped=clamped)


def random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def diag_pk1(lam, fibre_axis: int, Ta_kPa: float = 0.0) -> np.ndarray:
    """Diagonal of the first Piola-Kirchhoff stress (Pa) of F = diag(lam), fibre along a coordinate
    axis (closed form of the model's energy; active term J T_a / lam_f along the fibre)."""
    lam = np.asarray(lam, dtype=float)
    C, bf, bt, kappa = MAT.stiffness_kPa * 1e3, MAT.fung_fibre, MAT.fung_cross, MAT.bulk_modulus_kPa * 1e3
    E = 0.5 * (lam ** 2 - 1.0)
    b = np.full(3, bt)
    b[fibre_axis] = bf
    Q = float(np.sum(b * E ** 2))
    J = float(np.prod(lam))
    S = C * math.exp(Q) * b * E + kappa * (J - 1.0) * J / lam ** 2
    P = lam * S
    P[fibre_axis] += J * Ta_kPa * 1e3 / lam[fibre_axis]
    return P


@pytest.mark.parametrize("volumetric", ["nodal", "element"])
def test_forces_are_minus_energy_gradient(volumetric):
    rng = np.random.default_rng(3)
    mesh = slab_tets((2.0, 1.0, 1.0), 0.5)
    fib = rng.standard_normal((mesh.cells.shape[0], 3))  # one oblique fibre per tet
    s = TetSolid(mesh.points * 1e-3, mesh.cells, fib, volumetric=volumetric)
    h = 0.5e-3
    # stretch + shear + random node noise: Green strains of 10-30 %, far from the linear range
    A = np.array([[1.15, 0.1, 0.0], [0.0, 0.95, 0.05], [0.05, 0.0, 0.9]])
    x = s.x @ A.T + 0.1 * h * rng.standard_normal(s.x.shape)
    f = np.zeros_like(x)
    e = s.forces(x, f)
    assert e > 0.0
    g = fd_gradient(s.energy, x, 1e-6 * h)
    rel = np.linalg.norm(f + g) / np.linalg.norm(g)
    assert rel < 1e-6, f"forces differ from -dE/dx by {rel:.2e}"  # measured 3.4e-10 (nodal), 3.0e-10


def test_rest_state_and_rigid_rotation():
    rng = np.random.default_rng(4)
    s = slab(fibre=(1.0, 2.0, 0.5))
    f = np.zeros_like(s.x)
    assert s.forces(s.x, f) < 1e-25
    scale = 1e3 * 1e-6  # 1 kPa on a 1 mm^2 face: 1e-3 N
    assert np.abs(f).max() < 1e-12 * scale
    x = s.x @ np.diag([1.1, 0.97, 0.95]).T + 5e-5 * rng.standard_normal(s.x.shape)
    R = random_rotation(rng)
    xr = x @ R.T + np.array([1e-2, -3e-3, 2e-3])
    f1, f2 = np.zeros_like(x), np.zeros_like(x)
    e1, e2 = s.forces(x, f1), s.forces(xr, f2)
    assert abs(e1 - e2) <= 1e-10 * e1
    assert np.abs(f2 - f1 @ R.T).max() <= 1e-9 * np.abs(f1).max()
    a1 = s.active_forces(x, 10.0, np.zeros_like(x)).copy()
    a2 = s.active_forces(xr, 10.0, np.zeros_like(x))
    assert np.abs(a2 - a1 @ R.T).max() <= 1e-9 * np.abs(a1).max()
    # a rotated rest state is stress-free
    assert s.forces(s.x @ R.T, f1) < 1e-25 and np.abs(f1).max() < 1e-12 * scale


@pytest.mark.parametrize("stretch", [1.05, 1.1, 1.2])
@pytest.mark.parametrize("fibre_axis", [0, 1])
def test_uniaxial_stretch_matches_closed_form(stretch, fibre_axis):
    """Homogeneous F = diag(l, m2, m3) with the lateral stresses zero: linear tets are exact, so the
    interior nodes are free of force, the loaded face carries P_xx A0 and the lateral faces nothing."""
    fibre = np.eye(3)[fibre_axis]
    s = slab(fibre=tuple(fibre))

    def lateral(m):
        return diag_pk1([stretch, m[0], m[1]], fibre_axis)[1:]

    m = fsolve(lateral, [1 / math.sqrt(stretch)] * 2, xtol=1e-12)
    lam = np.array([stretch, *m])
    P = diag_pk1(lam, fibre_axis)
    assert np.abs(P[1:]).max() < 1e-9 * P[0]
    x = s.x * lam
    f = np.zeros_like(x)
    s.forces(x, f)
    X = s.nodes0_m / 1e-3
    A0 = L[1] * L[2] * 1e-6
    tol = 1e-9 * P[0] * A0
    interior = (X > 1e-9).all(axis=1) & (X < np.array(L) - 1e-9).all(axis=1)
    assert np.abs(f[interior]).max() < tol
    end = X[:, 0] > L[0] - 1e-9
    assert f[end, 0].sum() == pytest.approx(-P[0] * A0, rel=1e-10)
    assert abs(f[X[:, 1] > L[1] - 1e-9, 1].sum()) < tol
    assert abs(f[X[:, 2] > L[2] - 1e-9, 2].sum()) < tol
    J = float(np.prod(lam))
    assert s.volume(x) == pytest.approx(J * np.prod(L) * 1e-9, rel=1e-12)
    # near-incompressibility (kappa = 1 MPa): measured J - 1 = 7.5e-5 / 1.6e-4 / 5.6e-4 stretching
    # along the fibres by 5 / 10 / 20 %, 1.2e-4 / 2.1e-4 / 4.0e-4 across them
    assert 0.0 < J - 1.0 < {1.05: 2e-4, 1.1: 4e-4, 1.2: 1e-3}[stretch]
    if fibre_axis == 0:
        assert m[0] == pytest.approx(m[1], rel=1e-10)  # transversely isotropic
    else:
        assert m[0] != pytest.approx(m[1], rel=1e-3)  # fibre along y: y and z contract differently


def relax(s: TetSolid, f_ext=None, Ta=None, t_end=0.06, dt=1e-3) -> None:
    for _ in range(int(round(t_end / dt))):
        s.advance(dt, f_ext, Ta)


def affine_stretches(s: TetSolid) -> np.ndarray:
    """Singular values of the best affine map X -> x (rotation-free principal stretches)."""
    X1 = np.hstack([s.nodes0_m, np.ones((s.n_nodes, 1))])
    A, *_ = np.linalg.lstsq(X1, s.x, rcond=None)
    return np.linalg.svd(A[:3].T, compute_uv=False)


def test_dead_load_stretch_relaxes_to_closed_form():
    """Free slab pulled at both ends by a nominal traction t (consistent nodal loads of the face
    triangles): damped explicit dynamics settle on the homogeneous closed-form state."""
    s = slab(damping=1000.0)
    t_Pa = 1000.0  # 1 kPa nominal traction
    faces = boundary_faces(s.tets, s.nodes0_m)
    X = s.nodes0_m
    fext = np.zeros_like(X)
    for side, sign in ((0.0, -1.0), (L[0] * 1e-3, 1.0)):
        on = np.abs(X[faces, 0] - side).max(axis=1) < 1e-12
        tri = faces[on]
        a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        np.add.at(fext[:, 0], tri.ravel(), np.repeat(sign * t_Pa * area / 3.0, 3))
    relax(s, fext)
    lam_x = brentq(lambda l: _uniaxial_P(l) - t_Pa, 1.0, 1.5, xtol=1e-15)
    st = np.sort(affine_stretches(s))[::-1]
    assert st[0] == pytest.approx(lam_x, rel=1e-9)  # lam = 1.0505, measured 2e-14
    J_fit = float(np.prod(st))
    assert s.volume() / (np.prod(L) * 1e-9) == pytest.approx(J_fit, rel=1e-6)
    assert 0.0 < J_fit - 1.0 < 2e-4  # measured 7.6e-5
    assert s.kinetic_energy() < 1e-12 * s.energy_J


def _uniaxial_P(l: float, Ta_kPa: float = 0.0) -> float:
    """P_xx (Pa) of the lateral-stress-free state at fibre stretch l (fibre along x)."""
    m = brentq(lambda m: diag_pk1([l, m, m], 0, Ta_kPa)[1], 0.5, 2.0, xtol=1e-15)
    return float(diag_pk1([l, m, m], 0, Ta_kPa)[0])


def test_active_tension_shortens_along_fibres():
    """Fibres along x, uniform T_a: the free slab settles where the passive stress balances the active
    one, P_xx(l) + J T_a / l = 0 with the lateral stresses zero (closed form), l < 1."""
    Ta = 5.0
    s = slab(damping=1000.0)
    relax(s, Ta=Ta)
    l = brentq(lambda l: _uniaxial_P(l, Ta), 0.6, 1.0, xtol=1e-15)
    st = affine_stretches(s)
    assert l < 0.85  # 5 kPa shortens the fibres by 20 % (l = 0.7955)
    assert np.min(st) == pytest.approx(l, rel=1e-9)  # measured 1e-14
    assert np.max(st) > 1.0  # near-incompressible: the cross-fibre directions thicken
    # (the free body may turn a little: zero angular momentum does not forbid reorienting, so the
    # stretches are read rotation-free from the affine fit)


def test_active_forces_match_tension_module():
    """Same forces as electrophysiology.tension.active_nodal_forces (mm, mN) with the current fibre
    F f, on the rest and on a deformed configuration of an LV shell."""
    rng = np.random.default_rng(5)
    mesh = EllipsoidLV().tet_mesh(8.0)
    s = TetSolid.from_mesh(mesh)
    Ta = 30.0 * rng.random(s.n_tets)
    for x in (s.x, s.x @ np.diag([0.95, 1.02, 0.9]).T + 2e-4 * rng.standard_normal(s.x.shape)):
        mine = s.active_forces(x, Ta, np.zeros_like(x))
        F = np.einsum("mai,maj->mij", x[s.tets], s._grads)
        fc = np.einsum("mij,mj->mi", F, s.fibres)
        ref = active_nodal_forces(x * 1e3, s.tets, fc, Ta) * 1e-3  # mN -> N
        assert np.abs(mine - ref).max() < 1e-12 * np.abs(ref).max()


def test_forces_sum_to_zero_and_momentum_is_conserved():
    rng = np.random.default_rng(6)
    s = slab(fibre=(1.0, 1.0, 0.3))
    x = s.x @ np.diag([1.05, 0.97, 1.0]).T + 5e-5 * rng.standard_normal(s.x.shape)
    f = np.zeros_like(x)
    s.forces(x, f)
    a = s.active_forces(x, 20.0, np.zeros_like(x))
    for g in (f, a):
        assert np.abs(g.sum(axis=0)).max() < 1e-13 * np.abs(g).sum()
        assert np.abs(np.cross(x, g).sum(axis=0)).max() < 1e-13 * np.abs(np.cross(x, g)).sum()
    v = 0.01 * rng.standard_normal(x.shape) + np.array([0.05, 0.0, -0.02])
    s.set_positions(x, v)
    p0 = (s.mass_kg[:, None] * s.v).sum(axis=0)
    L0 = (s.mass_kg[:, None] * np.cross(s.x, s.v)).sum(axis=0)
    pscale = (s.mass_kg[:, None] * np.abs(s.v)).sum()
    for _ in range(20):
        s.advance(2e-4, Ta_kPa=20.0)
    assert s.substeps_taken > 50
    p1 = (s.mass_kg[:, None] * s.v).sum(axis=0)
    L1 = (s.mass_kg[:, None] * np.cross(s.x, s.v)).sum(axis=0)
    assert np.abs(p1 - p0).max() < 1e-12 * pscale
    lscale = (s.mass_kg[:, None] * np.abs(np.cross(s.x, s.v))).sum()
    assert np.abs(L1 - L0).max() < 1e-10 * lscale


def true_lambda_max(s: TetSolid, Ta: float | None = None) -> float:
    """Largest eigenvalue of M^-1 K at rest, K by central differences of the forces."""
    n = s.n_nodes
    K = np.zeros((3 * n, 3 * n))
    fp, fm = np.zeros_like(s.x), np.zeros_like(s.x)
    h = 1e-9
    for i in range(n):
        for k in range(3):
            xp, xm = s.x.copy(), s.x.copy()
            xp[i, k] += h
            xm[i, k] -= h
            s.forces(xp, fp)
            s.forces(xm, fm)
            if Ta is not None:
                fp += s.active_forces(xp, Ta, np.zeros_like(fp))
                fm += s.active_forces(xm, Ta, np.zeros_like(fm))
            K[:, 3 * i + k] = -(fp - fm).ravel() / (2 * h)
    mi = 1.0 / np.sqrt(np.repeat(s.mass_kg, 3))
    Ks = mi[:, None] * K * mi[None, :]
    return float(np.max(np.linalg.eigvals(Ks).real))


def test_stability_bound_and_limit():
    s = slab()
    lam_true = true_lambda_max(s)
    for _ in range(3):  # the nodal volume bound tightens over the first calls (warm start): 1.374 -> 1.368
        dt_bound = s.stable_time_step(1.0)  # 2 / sqrt(lambda_bound)
    ratio = (2.0 / math.sqrt(lam_true)) / dt_bound
    # measured 1.37 (1.87 with the dilatational term bounded element by element)
    assert 1.0 <= ratio < 1.5
    lam_a = true_lambda_max(s, Ta=40.0)
    ratio_a = (2.0 / math.sqrt(lam_a)) / s.stable_time_step(1.0, Ta_kPa=40.0)
    assert 1.0 <= ratio_a < 1.65  # measured 1.49 at T_a = 40 kPa (was 1.96)

    rng = np.random.default_rng(7)
    x0 = s.x + 2e-6 * rng.standard_normal(s.x.shape)

    # at the stated limit (safety 1) and at 0.95x the true limit: 4000 undamped substeps, the total
    # energy stays bounded
    for safety in (1.0, 0.95 * ratio):
        s.set_positions(x0, np.zeros_like(x0))
        e0 = s.energy_J
        emax = 0.0
        for _ in range(40):
            n = s.advance(100 * s.stable_time_step(safety) * (1 - 1e-9), safety=safety)
            assert n >= 100  # the limit is recomputed at the current positions: a few more at times
            emax = max(emax, s.energy_J + s.kinetic_energy())
        assert emax < 1.5 * e0  # measured 0.96 e0 (safety 1), 0.92 e0 (0.95x the true limit)

    # 1.05x and 1.5x the true limit: the highest mode grows 1.9x and 6.9x per substep -> a clean
    # SolverDiverged (an inverted tet) within a few substeps
    for factor, most in ((1.05, 60), (1.5, 10)):
        s2 = slab()
        s2.set_positions(x0, np.zeros_like(x0))
        safety = factor * ratio
        with pytest.raises(SolverDiverged) as info:
            s2.advance(200 * s2.stable_time_step(safety), safety=safety)
        assert info.value.cause in ("inverted", "nan")
        assert s2.substeps_taken < most  # measured 15 (1.05x), 4 (1.5x)


def sym_lambda_max(s: TetSolid, x: np.ndarray) -> float:
    """Largest eigenvalue of M^-1 K (passive) at x by eigsh on the matrix-free M^-1/2 K M^-1/2, K v by
    central differences of the forces."""
    mi = np.repeat(1.0 / np.sqrt(s.mass_kg), 3)
    fp, fm = np.zeros_like(x), np.zeros_like(x)

    def mv(w):
        d = (np.asarray(w).ravel() * mi).reshape(-1, 3)
        h = 1e-9 / np.abs(d).max()
        s.forces(x + h * d, fp)
        s.forces(x - h * d, fm)
        return -(fp - fm).ravel() * mi / (2.0 * h)

    n3 = 3 * s.n_nodes
    op = LinearOperator((n3, n3), matvec=mv, dtype=np.float64)
    return float(eigsh(op, k=1, which="LA", tol=1e-8, v0=np.ones(n3))[0][0])


@pytest.mark.parametrize("case", ["slab", "deformed", "lv"])
def test_stability_bound_exceeds_largest_eigenvalue(case):
    """The bound (nodal volume term by Collatz-Wielandt, each step a bound) stays above lam_max(M^-1 K)
    at rest and deformed, from the first evaluation (no warm start) on, and is not far above it."""
    rng = np.random.default_rng(8)
    if case == "lv":
        s = TetSolid.from_mesh(EllipsoidLV().tet_mesh(8.0))
        x = s.x.copy()
    else:
        mesh = slab_tets((3.0, 2.0, 1.5), 0.5)
        s = TetSolid(mesh.points * 1e-3, mesh.cells, rng.standard_normal((mesh.cells.shape[0], 3)))
        x = s.x.copy()
        if case == "deformed":  # Green strains of 10-20 %, nodes perturbed by 5 % of the spacing
            A = np.array([[1.15, 0.1, 0.0], [0.0, 0.92, 0.05], [0.05, 0.0, 0.95]])
            x = s.x @ A.T + 2.5e-5 * rng.standard_normal(s.x.shape)
    lam = sym_lambda_max(s, x)
    s.set_positions(x)
    bounds = [4.0 / s.stable_time_step(1.0) ** 2 for _ in range(4)]
    # measured bound / lam_max, first -> fourth call: slab 1.95 -> 1.88, deformed 2.97 -> 2.90, LV shell
    # 2.39 -> 2.34 (the element-by-element bound of the dilatational term: 3.90, 6.56, 27.9)
    assert all(b > lam for b in bounds)
    assert bounds[-1] <= bounds[0] * (1 + 1e-12)
    assert bounds[-1] < {"slab": 2.2, "deformed": 3.4, "lv": 2.7}[case] * lam


def test_lv_shell_ejects_under_uniform_tension():
    """EllipsoidLV shell (3036 tets), base clamped, no blood: 20 ms of uniform T_a = 20 kPa."""
    mesh = EllipsoidLV().tet_mesh(8.0)
    u = mesh.node_fields["u"]
    base = u > u.max() - 1e-9
    t = mesh.node_fields["transmural"]
    ef = {}
    for volumetric in ("nodal", "element"):
        s = TetSolid.from_mesh(mesh, MyocardiumMaterial(damping_per_s=500.0), clamped=base,
                               volumetric=volumetric)
        faces = boundary_faces(s.tets, s.x)
        endo = faces[(t[faces] < 1e-9).all(axis=1)][:, ::-1]  # normals out of the cavity, into the wall
        v0 = s.cavity_volume(endo)
        # the truncated ellipsoid r = 24 mm, c = 60 mm, u in [6, 100] deg, closed flat at both ends
        uu = np.linspace(np.deg2rad(6.0), np.deg2rad(100.0), 20001)
        z, r = -60.0 * np.cos(uu), 24.0 * np.sin(uu)
        exact = float(np.sum(0.5 * (r[1:] ** 2 + r[:-1] ** 2) * np.diff(z)) * math.pi) * 1e-9
        assert v0 == pytest.approx(exact, rel=0.04)  # polygonal (23 sides), inscribed: measured -1.7 %
        wall0 = s.volume()
        for _ in range(20):
            s.advance(1e-3, Ta_kPa=20.0)
        ef[volumetric] = 1.0 - s.cavity_volume(endo) / v0
        # nearly incompressible wall: measured -0.71 % (nodal), -0.70 % (element)
        assert s.volume() == pytest.approx(wall0, rel=0.015)
        assert s.min_jacobian() > 0.3  # measured 0.56 (nodal)
        assert np.array_equal(s.x[base], s.nodes0_m[base]) and not s.v[base].any()  # clamped
    assert ef["nodal"] > 0.35  # measured 0.479 ejected: the sign and size of a contraction
    # per-element penalties lock: measured 0.313, two thirds of the nodal-pressure ejection
    assert 0.1 < ef["element"] < 0.8 * ef["nodal"]


def test_cavity_volume_closes_openings():
    s = slab()
    faces = boundary_faces(s.tets, s.x)
    full = s.volume()
    assert cavity_volume(s.x, faces) == pytest.approx(full, rel=1e-12)
    top = (s.x[faces, 2] > L[2] * 1e-3 - 1e-12).all(axis=1)
    assert cavity_volume(s.x, faces[~top]) == pytest.approx(full, rel=1e-12)  # planar opening


def test_input_errors():
    mesh = slab_tets((1.0, 1.0, 1.0), 1.0)
    with pytest.raises(InputError):
        TetSolid(mesh.points * 1e-3, mesh.cells, np.zeros(3))
    with pytest.raises(InputError):
        TetSolid(mesh.points * 1e-3, mesh.cells + 100, mesh.fibres)
    flat = mesh.points.copy()
    flat[:, 2] = 0.0
    with pytest.raises(InputError):
        TetSolid(flat * 1e-3, mesh.cells, mesh.fibres)
    with pytest.raises(InputError):
        MyocardiumMaterial(stiffness_kPa=-1.0)
    s = TetSolid.from_mesh(mesh)
    with pytest.raises(InputError):
        s.advance(-1.0)
    with pytest.raises(SolverDiverged):
        s.advance(1.0, max_substeps=10)
    with pytest.raises(InputError):
        s.advance(1e-6, Ta_kPa=np.ones(s.n_tets + 1))
    with pytest.raises(InputError):
        s.advance(1e-6, external_forces=np.zeros((s.n_nodes, 2)))
    with pytest.raises(InputError):
        TetSolid.from_mesh(mesh, volumetric="mixed")
