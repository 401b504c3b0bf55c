"""Sparse forcing: when the IB forcings are alone in a group, the fluid neither zeroes nor adds the
full force arrays; the IB adds ``adt f`` at its stencil points and clears them (``apply_sparse``).
The fluid's state must equal the dense path's (``ib.sparse = False``) bit for bit, and the force
arrays must be zero everywhere after every step (the invariant the sparse path relies on)."""

from __future__ import annotations

import numpy as np
import pytest

from solver.fluid import FluidParameters, FluidSolver, Substep, TimeStepping
from solver.grid import Box, Periodic, Wall
from solver.ib import DeformableBody, ImmersedBoundary, RigidBody
from solver.ib import kernels as K
from solver.structure import MembraneMaterial, SpringNetwork, icosphere


def _fluid(kind: str, viscous: str) -> FluidSolver:
    if kind == "periodic":
        box = Box((16, 14, 12), (1.0, 0.9, 0.8), default=Periodic())
    else:  # walls on y (moving), periodic x and z: stencils clamped next to the walls reach the ghosts
        box = Box((16, 14, 12), (1.0, 0.9, 0.8), {"x": Periodic(), "z": Periodic(),
                                                   "y-": Wall(velocity=(-0.5, 0.0, 0.0)),
                                                   "y+": Wall(velocity=(0.5, 0.0, 0.0))})
    fluid = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=0.01),
                        TimeStepping(viscous=viscous), planner_effort="FFTW_ESTIMATE", threads=1)
    fluid.set_velocity(u=lambda x, y, z: 0.5 + 0.2 * np.sin(2 * np.pi * y / 0.9),
                       v=lambda x, y, z: 0.1 * np.cos(2 * np.pi * z / 0.8))
    return fluid


def _bodies(kind: str):
    # a moving rigid sphere, and a deformable one (moved between steps by the post-step hook); in the
    # walled box the second comes within a cell of the wall y = 0
    near = (0.5, 0.1, 0.4) if kind == "walls" else (0.95, 0.45, 0.4)
    rigid = RigidBody(icosphere(2, 0.18, (0.3, 0.45, 0.4)), velocity=(0.2, 0.0, -0.1),
                      angular_velocity=(0.0, 0.0, 2.0))
    net = SpringNetwork(icosphere(2, 0.08, near), MembraneMaterial(), 1e-3)
    return [rigid, DeformableBody(net)], net


def _run(kind: str, viscous: str, scheme: str, sparse: bool, drive: str | None, steps: int = 4):
    fluid = _fluid(kind, viscous)
    bodies, net = _bodies(kind)
    ib = ImmersedBoundary(fluid.box, bodies, iterations=2)
    ib.sparse = sparse

    def push(stage: Substep) -> None:
        stage.fx[1:-1, 1:-1, 1:-1] += 3.0

    if drive == "same_group":  # a dense forcing with the IB: the dense path for both
        fluid.add_forcing(push)
    if scheme == "after_viscous":  # the IB alone after the viscous update, a dense drive before it
        fluid.add_forcing(push)
        fluid.add_forcing(ib, when="after_viscous")
    else:
        ib.attach(fluid, scheme)
    zero_after = []

    def move(fl, step, t, dt) -> None:
        net.x[:, 1] += 0.003 * np.sin(7.0 * net.x[:, 0])  # new stencils next step
        zero_after.append(all(not a.any() for a in fl._f))

    fluid.add_post_step(move)
    fluid.advance(steps=steps, dt=0.01)
    return fluid, ib, zero_after


CASES = [("periodic", "explicit", "predictor", None), ("walls", "explicit", "predictor", None),
         ("walls", "crank_nicolson", "predictor", None), ("walls", "crank_nicolson", "two_stage", None),
         ("periodic", "explicit", "predictor", "same_group"),
         ("walls", "crank_nicolson", "after_viscous", None)]


@pytest.mark.parametrize("kind,viscous,scheme,drive", CASES)
def test_sparse_forcing_equals_the_dense_path_bit_for_bit(kind, viscous, scheme, drive):
    a, ib_a, zero_a = _run(kind, viscous, scheme, True, drive)
    b, ib_b, _ = _run(kind, viscous, scheme, False, drive)
    for name in ("u", "v", "w", "p"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), \
            f"{name} differs by {np.abs(getattr(a, name) - getattr(b, name)).max():.3g}"
    assert np.array_equal(ib_a.marker_force, ib_b.marker_force)
    assert np.abs(ib_a.marker_force).max() > 0.1  # the forcing did something
    if drive is None and scheme != "after_viscous":
        assert all(zero_a), "the sparse path must leave the force arrays zero"


def test_apply_points_adds_each_point_once_and_clears_ghosts():
    rng = np.random.default_rng(3)
    n = (5, 6, 4)
    shape = tuple(m + 2 for m in n)
    f = np.zeros(shape)
    # two overlapping stencils, one reaching the ghost layers 0 and n + 1
    st = np.array([[0, 1, 2, 2, 3, 4, 1, 2, 3], [1, 2, 3, 4, 5, 6, 3, 4, 5]], dtype=np.int32)
    mask = np.zeros(shape, dtype=bool)
    for m in range(2):
        mask[np.ix_(st[m, :3], st[m, 3:6], st[m, 6:])] = True
    seen = np.zeros(shape, dtype=np.uint8)
    pts = np.zeros(54, dtype=np.int32)
    count, n_inner = K.touched_points(st, seen, pts, *n)
    assert count == mask.sum() < 54 and not seen.any()  # distinct points only; the mask is left zero
    assert np.array_equal(np.sort(pts[:count]), np.flatnonzero(mask))
    interior = np.zeros(shape, dtype=bool)
    interior[1:n[0] + 1, 1:n[1] + 1, 1:n[2] + 1] = True
    assert n_inner == (mask & interior).sum() < count  # the points on cells 1..n first, then the ghosts
    assert interior.reshape(-1)[pts[:n_inner]].all() and not interior.reshape(-1)[pts[n_inner:count]].any()
    f[mask] = rng.standard_normal(mask.sum())
    u = rng.standard_normal(shape)
    dense = u.copy()
    inner = (slice(1, n[0] + 1), slice(1, n[1] + 1), slice(1, n[2] + 1))
    dense[inner] += 0.3 * f[inner]
    K.apply_points(f, pts, n_inner, count, u, 0.3)
    assert np.array_equal(u, dense) and not f.any()
    assert mask[0].any() and mask[:, :, 5].any()  # ghost points were touched (and cleared, not added)
