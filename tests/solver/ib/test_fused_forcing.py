"""The fused direct-forcing kernels (compact 9-index stencils, I[u*] and I[f] in one gather, the
marker force accumulated inside the spreading) against the former interpolate / direct_forcing /
spread sequence on the full (M, 27, 3) indices: the same sums in the same order, so the same forces
bit for bit, on a periodic and on a walled box, moving markers, predictor and two-stage, 1-3 sweeps
(both with the markers' serial spreading order, ``markers.parallel_spread = False``). The parallel
spreading over slabs of x (the forcing's default) against it: the same to round-off, and the same
bit for bit for 1 and 2 threads.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from solver.fluid import Substep
from solver.grid import Box, Periodic
from solver.ib import ImmersedBoundary, RigidBody
from solver.ib import kernels as K
from solver.ib.forcing import MarkerSet
from solver.structure import icosphere


def _box(kind: str) -> Box:
    if kind == "periodic":
        return Box((16, 20, 18), (1.0, 1.2, 1.1), default=Periodic())
    return Box((16, 20, 18), (1.0, 1.2, 1.1))  # resting walls


def _run(box: Box, fused: bool, scheme: str, iterations: int, parallel: bool = False):
    """Three substeps of forcing on random fields with a driving force already in f; returns the
    force fields and marker forces of every substep. ``parallel``: the stencils' rows in slab order
    and the parallel spreading (the default of the forcing); False: marker order, serial spreading
    (the order of the former kernels)."""
    # the second body crosses the periodic boundary, or comes within a cell of the wall (clamped stencils)
    near = (0.95, 0.1, 0.5) if box.is_periodic(0) else (0.8, 0.25, 0.5)
    bodies = [RigidBody(icosphere(3, 0.28, (0.5, 0.6, 0.55)), velocity=(0.3, -0.1, 0.2),
                        angular_velocity=(0.0, 1.0, 0.5)),
              RigidBody(icosphere(2, 0.15, near), velocity=(0.0, 0.2, 0.0))]
    ib = ImmersedBoundary(box, bodies, iterations=iterations, density_kg_per_m3=1000.0)
    ib._fused = fused
    ib.markers.parallel_spread = parallel
    ib.scheme = scheme
    rng = np.random.default_rng(7)
    shape = box.padded_shape
    u, v, w = (rng.standard_normal(shape) for _ in range(3))
    out = []
    for k in range(3):
        f = [0.2 * rng.standard_normal(shape) for _ in range(3)]
        for when in ("predictor", "after_viscous") if scheme == "two_stage" else ("predictor",):
            stage = Substep(step=0, substep=k, time_s=0.01 * k, dt_substep_s=0.004,
                            time_end_s=0.01 * k + 0.004, u=u, v=v, w=w, fx=f[0], fy=f[1], fz=f[2],
                            box=box, when=when)
            if scheme == "two_stage" and when == "predictor":
                ib.spread_total(stage)
            else:
                ib(stage)
            out.append(([a.copy() for a in f], ib.marker_force.copy()))
    return out, ib


@pytest.mark.parametrize("kind", ["periodic", "walls"])
@pytest.mark.parametrize("scheme,iterations", [("predictor", 1), ("predictor", 2), ("two_stage", 3)])
def test_fused_forcing_equals_the_former_kernels_bit_for_bit(kind, scheme, iterations):
    box = _box(kind)
    new, ib = _run(box, True, scheme, iterations)
    old, _ = _run(box, False, scheme, iterations)
    assert ib.markers.moving and np.isfinite(ib.markers.phi["u"]).all()
    for (fn, mn), (fo, mo) in zip(new, old, strict=True):
        assert np.array_equal(mn, mo), f"marker force differs by {np.abs(mn - mo).max():.3g}"
        for a, b in zip(fn, fo, strict=True):
            assert np.array_equal(a, b), f"force field differs by {np.abs(a - b).max():.3g}"
    # the marker forces are not trivial, and the spreading carries their total to the grid: the grid
    # force (m/s^2 x cell volume) added by the last substep = the markers' sum of F_l A_l h
    mf = new[-1][1]
    assert np.abs(mf).max() > 1.0
    if kind == "periodic" and scheme == "predictor":
        rng = np.random.default_rng(7)
        for _ in range(3):
            rng.standard_normal(box.padded_shape)
        f0 = [0.2 * rng.standard_normal(box.padded_shape) for _ in range(3)]  # the first substep's f
        interior = (slice(1, -1),) * 3
        grid = np.array([(a - b)[interior].sum() * box.cell_volume
                         for a, b in zip(new[0][0], f0, strict=True)])
        vol = ib.markers.area * ib._hcell
        # the first substep's marker force (the markers moved since, but the areas are the same: rigid)
        assert np.allclose(grid, (new[0][1] * vol[:, None]).sum(axis=0), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("kind", ["periodic", "walls", "tiny"])
@pytest.mark.parametrize("scheme,iterations", [("predictor", 2), ("two_stage", 3)])
def test_parallel_spreading_equals_the_serial_one_to_round_off_for_any_thread_count(kind, scheme,
                                                                                     iterations):
    """The slabs' order of the sums differs from the markers' order: forces equal to round-off
    (measured on these boxes: up to 4.0e-16 of the largest value, fields and marker forces; 1e-14
    asserted), and the same bit for bit with 1 and 2 threads (the slabs of one colour write
    disjoint points)."""
    box = _box(kind) if kind != "tiny" else Box((5, 20, 18), (1.0, 1.2, 1.1), default=Periodic())
    serial, _ = _run(box, True, scheme, iterations)
    previous = numba.get_num_threads()
    runs = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):  # type: ignore[attr-defined]
            numba.set_num_threads(threads)
            runs.append(_run(box, True, scheme, iterations, parallel=True))
    finally:
        numba.set_num_threads(previous)
    (one, ib), (two, _) = runs
    assert ib.markers.nslab == (1 if kind == "tiny" else 4 if kind == "periodic" else 5)
    # a box of < 6 cells along x: one slab, the markers' order (the serial spreading bit for bit)
    assert np.array_equal(ib.markers.order, np.arange(ib.markers.n)) == (kind == "tiny")
    for (f1, m1), (f2, m2), (fs, ms) in zip(one, two, serial, strict=True):
        assert np.array_equal(m1, m2)
        assert all(np.array_equal(a, b) for a, b in zip(f1, f2, strict=True))
        scale = max(np.abs(a).max() for a in fs)
        assert np.abs(m1 - ms).max() <= 1e-14 * np.abs(ms).max()
        assert max(np.abs(a - b).max() for a, b in zip(f1, fs, strict=True)) <= 1e-14 * scale
        if kind == "tiny":
            assert np.array_equal(m1, ms) and all(np.array_equal(a, b) for a, b in zip(f1, fs, strict=True))


@pytest.mark.parametrize("kind", ["periodic", "walls"])
def test_compact_stencils_equal_the_full_ones(kind):
    """``mls_stencil9`` (what the forcing computes) = ``mls_weights`` + ``compact_stencil``: the same
    weights bit for bit and the same indices, for u, v, w; ``idx`` is filled when asked for."""
    box = _box(kind)
    _, ib = _run(box, True, "predictor", 1)
    mk = ib.markers
    _check_compact(mk)
    # another field set (with the pressure): one field at a time
    other = MarkerSet(box, mk.bodies, fields=("p", "u", "w"))
    other.update(0.013)
    _check_compact(other)


def _check_compact(mk: MarkerSet) -> None:
    phi = {f: mk.phi[f].copy() for f in mk.fields}
    st = {f: mk.stencil[f].copy() for f in mk.fields}
    idx = mk.idx  # refills phi with mls_weights at the same positions
    for f in mk.fields:
        assert np.array_equal(mk.phi[f], phi[f])
        full = np.empty_like(st[f])
        K.compact_stencil(idx[f], full)
        assert np.array_equal(full, st[f])
        # the tensor structure the 9 indices stand for: point 9 a + 3 b + c at (x_a, y_b, z_c)
        q = np.arange(27)
        assert np.array_equal(idx[f][:, q, 0], st[f][:, q // 9])
        assert np.array_equal(idx[f][:, q, 1], st[f][:, 3 + (q // 3) % 3])
        assert np.array_equal(idx[f][:, q, 2], st[f][:, 6 + q % 3])
        # partition of unity of the MLS weights (the constant is reproduced)
        assert np.allclose(phi[f].sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("iterations", [1, 2])
def test_first_sweep_skips_a_zero_force_without_changing_a_bit(iterations):
    """``stage.forces_zero`` (the first forcing of a group, as the fluid sets it): the first sweep does
    not read f; on zero force arrays the forces are the same bit for bit as reading them."""
    box = _box("walls")
    rng = np.random.default_rng(11)
    u, v, w = (rng.standard_normal(box.padded_shape) for _ in range(3))
    out = []
    for zero in (False, True):
        body = RigidBody(icosphere(3, 0.28, (0.5, 0.6, 0.55)), velocity=(0.3, -0.1, 0.2))
        ib = ImmersedBoundary(box, [body], iterations=iterations)
        f = [np.zeros(box.padded_shape) for _ in range(3)]
        stage = Substep(step=0, substep=0, time_s=0.0, dt_substep_s=0.004, time_end_s=0.004, u=u, v=v, w=w,
                        fx=f[0], fy=f[1], fz=f[2], box=box, forces_zero=zero)
        ib(stage)
        out.append((f, ib.marker_force.copy()))
    (f0, m0), (f1, m1) = out
    assert np.abs(m0).max() > 1.0 and np.array_equal(m0, m1)
    assert all(np.array_equal(a, b) for a, b in zip(f0, f1, strict=True))
