"""Face loads and WSS against Couette (exact) and Poiseuille (converging) shear."""

from __future__ import annotations

import math

import numpy as np

from solver.grid import Box, Periodic
from solver.ib import LoadEvaluator
from solver.ib import kernels as K
from solver.structure import TriangleMesh, grid_surface


def _markers(mesh: TriangleMesh):
    m = mesh.n_faces
    X, U, n, A = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 3)), np.zeros(m)
    K.face_markers(mesh.nodes, np.zeros_like(mesh.nodes), mesh.faces, 0, X, U, n, A)
    return X, n, A


def _fields(box: Box, fu, p0: float) -> dict[str, np.ndarray]:
    out = {}
    for name in "uvw":
        X, Y, Z = np.meshgrid(*[box.padded_coordinates(name, a) for a in range(3)], indexing="ij")
        out[name] = fu(X, Y, Z) if name == "u" else np.zeros_like(X)
    out["p"] = np.full(box.padded_shape, p0)
    return out


def test_couette_shear_and_pressure_on_a_flat_plate_are_exact():
    rho, nu, rate, p0 = 1000.0, 4e-6, 250.0, 3.0
    box = Box((16, 16, 16), (0.016, 0.016, 0.016), default=Periodic())
    u, v = np.meshgrid(np.linspace(0.004, 0.012, 9), np.linspace(0.004, 0.012, 9), indexing="ij")
    pts = np.stack([u, np.full_like(u, 0.0081), v], axis=-1)
    mesh = grid_surface(pts)
    X, n, A = _markers(mesh)
    if n[0, 1] < 0:
        mesh = TriangleMesh(mesh.nodes, mesh.faces[:, ::-1].copy())
        X, n, A = _markers(mesh)
    fields = _fields(box, lambda x, y, z: rate * (y - 0.002), p0)
    one = LoadEvaluator(box, mesh.n_faces, sides=(1,))
    one.evaluate(fields, X, n, A, rho, nu)
    np.testing.assert_allclose(one.wss_Pa[:, 0], rho * nu * rate, rtol=1e-9)
    total = one.force_N.sum(axis=0)
    area = A.sum()
    np.testing.assert_allclose(total, [rho * nu * rate * area, -rho * p0 * area, 0.0], rtol=1e-9, atol=1e-15)
    both = LoadEvaluator(box, mesh.n_faces, sides=(1, -1))
    both.evaluate(fields, X, n, A, rho, nu)
    np.testing.assert_allclose(both.wss_Pa, rho * nu * rate, rtol=1e-9)
    assert np.abs(both.force_N).max() < 1e-9 * rho * nu * rate * A.max(), "no jump across a membrane"


def _pipe_wss_error(n_cells: int, quartic: bool = False) -> float:
    R, G, nu, rho = 0.5, 1.0, 0.1, 1.0
    L = 1.2
    box = Box((4, n_cells, n_cells), (4 * L / n_cells, L, L), origin=(0.0, -L / 2, -L / 2),
              default=Periodic())
    phi = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    xs = np.linspace(0.2 * box.lengths[0], 0.8 * box.lengths[0], 4)
    P, Xx = np.meshgrid(phi, xs, indexing="ij")
    mesh = grid_surface(np.stack([Xx, R * np.cos(P), R * np.sin(P)], axis=-1), periodic_u=True)
    X, n, A = _markers(mesh)
    if np.einsum("ij,ij->i", n[:, 1:], X[:, 1:]).mean() > 0:  # the fluid is inside: normals inward
        mesh = TriangleMesh(mesh.nodes, mesh.faces[:, ::-1].copy())
        X, n, A = _markers(mesh)
    if quartic:  # u = U (1 - r^4 / R^4): wall stress 4 rho nu U r^3 / R^4 (not reproduced exactly)
        fields = _fields(box, lambda x, y, z: 1.0 - (y * y + z * z) ** 2 / R ** 4, 0.0)
    else:  # Poiseuille, u = G (R^2 - r^2) / (4 nu): wall stress rho G r / 2
        fields = _fields(box, lambda x, y, z: G / (4 * nu) * (R * R - y * y - z * z), 0.0)
    ev = LoadEvaluator(box, mesh.n_faces, probe_cells=1.5, sides=(1,))
    ev.evaluate(fields, X, n, A, rho, nu)
    rc = np.hypot(X[:, 1], X[:, 2])
    exact = 4 * rho * nu * rc ** 3 / R ** 4 if quartic else rho * G * rc / 2
    return float(np.abs(ev.wss_Pa[:, 0] / exact - 1).max())


def test_poiseuille_wall_shear_is_exact_and_a_quartic_profile_converges_at_second_order():
    # staggered differences of a quadratic profile are exact, its strain is linear (reproduced by MLS)
    # and the two-probe extrapolation is exact for a linear stress: only the polygonal wall remains
    for n in (12, 24):
        assert _pipe_wss_error(n) < 1e-5
    errs = [_pipe_wss_error(n, quartic=True) for n in (12, 24, 48)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert errs[-1] < 0.04, f"WSS errors {errs}"  # measured 0.34, 0.11, 0.030 (orders 1.7, 1.8)
    assert orders[-1] > 1.6, f"WSS convergence orders {orders} (errors {errs})"


def test_probe_stencils_equal_the_per_location_mls_weights_bit_for_bit():
    """The four strain locations' stencils in one pass (6 axis fits) are the ones ``mls_weights`` gives
    location by location: indices and weights equal, on a walled box with points near and beyond the
    walls (clamped stencils) and on a periodic one (wrapped indices)."""
    from solver.ib.loads import _S_OFFSETS, probe_stencils

    rng = np.random.default_rng(5)
    for box in (Box((12, 10, 14), (1.2, 1.0, 1.4)), Box((12, 10, 14), (1.2, 1.0, 1.4), default=Periodic())):
        P = rng.uniform(-0.08, 1.0, (300, 3)) * np.array([1.2, 1.0, 1.4])
        origin, h = np.asarray(box.origin, float), np.asarray(box.spacing, float)
        n = np.asarray(box.cells, np.int64)
        per = np.array([1 if box.is_periodic(a) else 0 for a in range(3)], np.int64)
        st = {k: np.zeros((len(P), 9), np.int32) for k in _S_OFFSETS}
        phi = {k: np.zeros((len(P), 27)) for k in _S_OFFSETS}
        probe_stencils(P, origin, h, n, per, st["c"], phi["c"], st["xy"], phi["xy"], st["yz"], phi["yz"],
                       st["zx"], phi["zx"])
        for key, off in _S_OFFSETS.items():
            idx, dphi = np.zeros((len(P), 27, 3), np.int64), np.zeros((len(P), 27, 3))
            ref = np.zeros((len(P), 27))
            K.mls_weights(P, origin, h, n, np.asarray(off), per, idx, ref, dphi, False)
            compact = np.zeros((len(P), 9), np.int32)
            K.compact_stencil(idx, compact)
            assert np.array_equal(st[key], compact), key
            assert np.array_equal(phi[key], ref, equal_nan=True), key
        assert np.isfinite(phi["c"]).any() and (phi["c"] != 0).any()
