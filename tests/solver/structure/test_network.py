"""Spring network: forces = -grad E (finite differences), Verlet order, stability limit, closed volume."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.errors import InputError, SolverDiverged
from solver.structure import MembraneMaterial, SpringNetwork, grid_surface, icosphere
from solver.structure import kernels as K
from tests.solver.structure.fd import fd_gradient

R = 5e-3


def sphere_network(kv: float = 0.0, damping: float = 0.0, sub: int = 2) -> SpringNetwork:
    mesh = icosphere(sub, R)
    fibre = np.cross(np.array([0.0, 0.0, 1.0]), mesh.nodes[mesh.faces].mean(axis=1))  # circumferential
    fibre[np.linalg.norm(fibre, axis=1) < 1e-12] = (1.0, 0.0, 0.0)
    thickness = 1e-3 * (1.0 + 0.5 * (mesh.nodes[:, 2] / R))  # graded
    mat = MembraneMaterial(damping_per_s=damping)
    return SpringNetwork(mesh, mat, thickness, fibre_direction=fibre, volume_modulus_Pa=kv)


def sheet_network() -> SpringNetwork:
    u, v = np.meshgrid(np.linspace(0, 1e-2, 9), np.linspace(0, 8e-3, 7), indexing="ij")
    pts = np.stack([u, v, 1e-3 * np.sin(100 * u) * np.cos(80 * v)], axis=-1)
    mesh = grid_surface(pts)
    clamped = mesh.nodes[:, 0] < 1e-9
    return SpringNetwork(mesh, MembraneMaterial(), 1.5e-3, fibre_direction=np.array([1.0, 0.3, 0.0]),
                         clamped=clamped)


@pytest.mark.parametrize("build", [lambda: sphere_network(kv=2e4), sheet_network], ids=["sphere", "sheet"])
def test_forces_are_minus_energy_gradient(build):
    net = build()
    rng = np.random.default_rng(1)
    length = float(np.mean(net._l0))
    # large deformation: strains of ~10-20 % so the Fung exponential and bending are far from linear
    x = net.x + 0.15 * length * rng.standard_normal(net.x.shape)
    f = np.zeros_like(x)
    e = net.forces(x, f)
    assert e > 0.0
    g = fd_gradient(net.energy, x, 1e-6 * length)
    rel = np.linalg.norm(f + g) / np.linalg.norm(g)
    assert rel < 1e-6, f"spring forces differ from -dE/dx by {rel:.2e} (relative)"


def _dihedral_angles(x: np.ndarray, hinges: np.ndarray) -> np.ndarray:
    """Signed dihedral angles, written out independently of the kernels (numpy, atan2)."""
    x1, x2, x3, x4 = (x[hinges[:, k]] for k in range(4))
    e = x4 - x3
    n1, n2 = np.cross(x1 - x3, x1 - x4), np.cross(x2 - x4, x2 - x3)
    return np.arctan2(np.einsum("ij,ij->i", np.cross(n1, n2), e) / np.linalg.norm(e, axis=1),
                      np.einsum("ij,ij->i", n1, n2))


@pytest.mark.parametrize("amplitude, tol", [(1e-3, 1e-13), (1e-7, 1e-9)])
def test_bending_energy_is_accurate_near_the_rest_angles(amplitude, tol):
    """sum kb (1 - cos(theta - theta0)) against 2 kb sin^2(d / 2) with d from independent atan2 angles, for
    hinges bent by ~7e-3 and ~7e-7 rad (measured relative errors 6e-16 and 3e-11; the kernel's former
    1 - cos d had 7e-13 and 1e-4: all digits below 1e-16 of cos d were lost)."""
    net = sphere_network()
    m = net.mesh
    x = net.x + amplitude * float(np.mean(net._l0)) * np.random.default_rng(3).standard_normal(net.x.shape)
    d = _dihedral_angles(x, m.hinges) - _dihedral_angles(m.nodes, m.hinges)
    reference = float(np.sum(net._kb * 2.0 * np.sin(0.5 * d) ** 2))
    f = np.zeros_like(x)
    e = K.network_forces(x, m.edges, net._l0, 0.0 * net._c, net._a, m.hinges, net._theta0, net._kb, m.faces,
                         0.0, 1.0, f)  # c = 0: the bending energy alone
    assert abs(e - reference) < tol * reference


def test_fung_edge_energy_is_accurate_at_small_and_large_strain():
    """W = c/2 (exp(a eps^2) - 1) and its derivatives against expm1, on both sides of the kernel's switch
    from the series to expm1 (a eps^2 = 1e-3): relative 1e-15 (a plain exp - 1 is off by ~1e-11 at
    eps = 1e-3)."""
    c, a = 2.0, 7.5
    for eps in (1e-6, -1e-3, 1.15e-2, 1.16e-2, 0.1, -0.3):
        w, dw, d2w = K.edge_energy(eps, c, a)
        u = a * eps * eps
        ex = math.exp(u)
        ref = (0.5 * c * math.expm1(u), c * a * eps * ex, c * a * ex * (1.0 + 2.0 * u))
        assert np.allclose((w, dw, d2w), ref, rtol=1e-15, atol=0.0), (eps, (w, dw, d2w), ref)
    assert K.edge_energy(0.01, 3.0, 0.0) == (0.5 * 3.0 * 0.01 * 0.01, 3.0 * 0.01, 3.0)  # linear limit


def test_rigid_motion_has_no_energy_or_force():
    net = sphere_network(kv=2e4)
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x = net.x @ rot.T + np.array([1e-3, -2e-3, 5e-4])
    f = np.zeros_like(x)
    e = net.forces(x, f)
    scale = float(np.mean(net.edge_stiffness_N_per_m) * np.mean(net._l0))
    assert abs(e) < 1e-12 * scale * float(np.mean(net._l0)) and np.abs(f).max() < 1e-9 * scale


def test_material_anisotropy_and_validation():
    net = sheet_network()
    edges, x = net.mesh.edges, net.mesh.nodes
    t = x[edges[:, 1]] - x[edges[:, 0]]
    along = np.abs(t[:, 0]) > 5 * np.abs(t[:, 1])
    across = np.abs(t[:, 1]) > 5 * np.abs(t[:, 0])
    k = net.edge_stiffness_N_per_m * net._l0 ** 2 / net._l0 ** 2
    assert np.median(k[along]) > 2.0 * np.median(k[across]), "fibre-direction springs must be stiffer"
    with pytest.raises(InputError) as err:
        MembraneMaterial(young_modulus_fibre_kPa=-1.0)
    assert err.value.field == "young_modulus_fibre_kPa"
    with pytest.raises(InputError):
        SpringNetwork(net.mesh, MembraneMaterial(), thickness_m=0.0)


def test_lumped_mass_is_density_thickness_area():
    net = sphere_network()
    from solver.structure import face_geometry
    _, _, areas = face_geometry(net.mesh.nodes, net.mesh.faces)
    h_face = net.thickness_m[net.mesh.faces].mean(axis=1)
    assert net.mass_kg.sum() == pytest.approx(1100.0 * float((h_face * areas).sum()), rel=1e-12)


def _trajectory(dt: float, t_end: float) -> np.ndarray:
    net = sphere_network(sub=1)
    rng = np.random.default_rng(3)
    v0 = 0.05 * rng.standard_normal(net.x.shape)
    net.set_positions(net.x, v0 - v0.mean(axis=0))
    n = round(t_end / dt)
    for _ in range(n):
        net.advance(dt, safety=1e9)  # exactly one substep of dt
    return net.x.copy()


def test_verlet_is_second_order():
    net = sphere_network(sub=1)
    t_end = 40 * net.stable_time_step(0.8)
    dts = [t_end / 40, t_end / 80, t_end / 160, t_end / 320]
    xs = [_trajectory(dt, t_end) for dt in dts]
    errs = [np.abs(xs[i] - xs[-1]).max() for i in range(3)]
    order = math.log2(errs[0] / errs[1])
    assert order == pytest.approx(2.0, abs=0.2), f"Verlet order {order:.2f}, errors {errs}"


def test_stability_bound_is_an_upper_bound_and_tight():
    net = sphere_network(sub=1)
    x = net.x.copy()
    n = x.size
    step = 1e-7 * float(np.mean(net._l0))
    hess = np.zeros((n, n))
    for m in range(n):
        xp = x.reshape(-1).copy()
        xp[m] += step
        xm = x.reshape(-1).copy()
        xm[m] -= step
        fp, fm = np.zeros_like(x), np.zeros_like(x)
        net.forces(xp.reshape(x.shape), fp)
        net.forces(xm.reshape(x.shape), fm)
        hess[:, m] = -(fp - fm).reshape(-1) / (2 * step)
    minv = np.repeat(1.0 / net.mass_kg, 3)
    s = np.sqrt(minv)
    lam_true = float(np.linalg.eigvalsh(0.5 * (hess + hess.T) * s[:, None] * s[None, :]).max())
    dt_true = 2.0 / math.sqrt(lam_true)
    dt_bound = net.stable_time_step(safety=1.0)
    assert dt_bound <= dt_true, "the Gershgorin step must not exceed the true stability limit"
    assert dt_bound > 0.2 * dt_true, f"the bound is too pessimistic: {dt_bound / dt_true:.2f} of the limit"
    # just above the true limit the undamped scheme blows up; just below it stays bounded
    rng = np.random.default_rng(5)
    pert = 1e-6 * R * rng.standard_normal(x.shape)
    for factor, grows in ((0.95, False), (1.08, True)):
        test = sphere_network(sub=1)
        test.set_positions(x + pert)
        try:
            for _ in range(400):
                test.advance(factor * dt_true, safety=1e9)
            amp = float(np.abs(test.x - x).max())
        except SolverDiverged:
            amp = math.inf
        assert (amp > 1e3 * np.abs(pert).max()) == grows, f"dt = {factor} x limit: amplitude {amp:.2e}"


def test_closed_membrane_keeps_volume_over_10000_steps():
    net = sphere_network(kv=5e4, damping=20.0, sub=3)
    rng = np.random.default_rng(7)
    v0 = 0.2 * rng.standard_normal(net.x.shape)  # m/s: displacements of a few % of the radius
    net.set_positions(net.x, v0 - v0.mean(axis=0))
    vol0 = net.enclosed_volume()
    dt = net.stable_time_step()
    f_ext = np.zeros_like(net.x)
    worst = 0.0
    max_disp = 0.0
    for _ in range(100):
        net.advance(100 * dt, f_ext)
        worst = max(worst, abs(net.enclosed_volume() / vol0 - 1.0))
        max_disp = max(max_disp, float(np.abs(net.x - net.mesh.nodes).max()))
    assert net.substeps_taken >= 10000
    assert max_disp > 0.01 * R, "the membrane must actually deform"
    assert worst < 0.01, f"enclosed volume drifted by {worst:.2%}"
    assert np.isfinite(net.x).all()


def test_too_stiff_raises_solver_diverged():
    net = SpringNetwork(icosphere(1, R), MembraneMaterial(), 1e-3, stiffness_factor=1e6)
    with pytest.raises(SolverDiverged) as err:
        net.advance(1e-3, max_substeps=1000)
    assert err.value.cause == "stiffness"
