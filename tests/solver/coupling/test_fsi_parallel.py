"""The structure bodies of a coupled step advance concurrently (``advance_networks``: a thread pool
when numba has more than one thread; the implicit step's kernel releases the GIL): the same
positions and velocities bit for bit as one body after another, for both preconditioners."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from solver.coupling import fsi
from solver.structure import MembraneMaterial, SpringNetwork, icosphere
from solver.structure import kernels as SK


def _bodies(linear_solver: str) -> tuple[list[SpringNetwork], list[np.ndarray]]:
    nets, loads = [], []
    for k, (sub, r) in enumerate([(2, 0.004), (3, 0.005), (1, 0.003)]):
        net = SpringNetwork(icosphere(sub, r, (0.01 * k, 0.0, 0.0)), MembraneMaterial(damping_per_s=50.0),
                            1.5e-3, integrator="implicit", linear_solver=linear_solver)
        rng = np.random.default_rng(k)
        net.set_positions(net.x, 1e-3 * rng.standard_normal(net.x.shape))
        nets.append(net)
        loads.append(1e-6 * rng.standard_normal(net.x.shape))
    return nets, loads


@pytest.mark.parametrize("linear_solver", ["cg", "factorised"])
def test_parallel_bodies_equal_the_serial_ones_bit_for_bit(linear_solver):
    if numba.config.NUMBA_NUM_THREADS < 2:  # type: ignore[attr-defined]
        pytest.skip("needs two numba threads")
    assert SK.implicit_step.targetoptions.get("nogil")
    previous = numba.get_num_threads()
    runs = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            nets, loads = _bodies(linear_solver)
            subs = [fsi.advance_networks(nets, 2e-4, loads) for _ in range(4)]
            runs.append((nets, subs))
    finally:
        numba.set_num_threads(previous)
    (serial, s1), (parallel, s2) = runs
    assert s1 == s2 == [[1, 1, 1]] * 4
    for a, b in zip(serial, parallel, strict=True):
        assert np.abs(a.x - a.mesh.nodes).max() > 1e-8  # the bodies moved (~1e-7 m)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
        assert a.last_linear_iterations == b.last_linear_iterations > 0


def test_an_error_of_one_body_is_raised_after_all_advanced():
    if numba.config.NUMBA_NUM_THREADS < 2:  # type: ignore[attr-defined]
        pytest.skip("needs two numba threads")
    nets, loads = _bodies("cg")
    previous = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        with pytest.raises(Exception, match="dt must be positive"):
            fsi.advance_networks(nets, -1.0, loads)
        assert fsi.advance_networks(nets, 2e-4, loads) == [1, 1, 1]
    finally:
        numba.set_num_threads(previous)
