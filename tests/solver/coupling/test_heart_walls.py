"""The held and damped shells behind the left heart's rigid walls (``solver.coupling.heart_walls``)."""

from __future__ import annotations

import numpy as np
import pytest

from solver.coupling.heart_walls import WallShell, staggered_masks
from solver.errors import InputError
from solver.fluid import Substep
from solver.grid import Box


def stage(box: Box, dt: float, seed: int = 0) -> Substep:
    rng = np.random.default_rng(seed)
    shape = box.padded_shape
    u, v, w = (rng.normal(size=shape) for _ in range(3))
    fx, fy, fz = (rng.normal(size=shape) for _ in range(3))  # what earlier forcings put there
    return Substep(step=0, substep=0, time_s=0.0, dt_substep_s=dt, time_end_s=dt, u=u, v=v, w=w, fx=fx,
                   fy=fy, fz=fz, box=box)


def test_held_points_reach_zero_damped_points_a_fraction_and_no_point_is_forced_twice():
    box = Box((10, 9, 8), (0.010, 0.009, 0.008))
    held_cells = np.zeros(box.cells, dtype=bool)
    held_cells[2:5, 2:6, 1:4] = True
    ring = np.zeros(box.cells, dtype=bool)
    ring[1:6, 1:7, 0:5] = True
    held = WallShell(box, held_cells)
    damped = WallShell(box, ring, fraction=0.25, exclude=held)
    dt = 1e-4
    st = stage(box, dt)
    f0 = [st.fx.copy(), st.fy.copy(), st.fz.copy()]
    held(st)
    damped(st)
    hm = staggered_masks(box, held_cells)
    rm = staggered_masks(box, ring)
    for a, (u, f) in enumerate(zip((st.u, st.v, st.w), (st.fx, st.fy, st.fz), strict=True)):
        u_star = u + dt * f
        assert np.abs(u_star[hm[a]]).max() < 1e-12  # held: u* = 0 whatever was there
        only = rm[a] & ~hm[a]
        assert only.sum() > 0
        assert np.allclose(u_star[only], 0.75 * u[only], rtol=1e-12, atol=1e-14)
        rest = ~rm[a]
        assert np.array_equal(f[rest], f0[a][rest])  # untouched elsewhere
    assert held.n_points + damped.n_points == sum(int(m.sum()) for m in rm)
    with pytest.raises(InputError):
        WallShell(box, ring, fraction=0.0)
    with pytest.raises(InputError):
        WallShell(box, ring, fraction=1.5)
