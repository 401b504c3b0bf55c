"""Blow-ups raise SolverDiverged naming the step, the time and the cause."""

from __future__ import annotations

import numpy as np
import pytest

from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.grid import Box, Periodic


def _fluid(**stepping):
    box = Box((8, 8, 8), (1.0, 1.0, 1.0), default=Periodic())
    fluid = FluidSolver(box, FluidParameters(reynolds_number=100.0), TimeStepping(**stepping),
                        planner_effort="FFTW_ESTIMATE", threads=1)
    fluid.set_velocity(u=lambda x, y, z: np.sin(2 * np.pi * y), v=lambda x, y, z: np.sin(2 * np.pi * z))
    return fluid


def test_cfl_above_bound():
    fluid = _fluid()
    with pytest.raises(SolverDiverged) as e:
        fluid.advance(steps=5, dt=1.0)
    assert e.value.cause == "cfl" and e.value.step == 1 and e.value.time_s == pytest.approx(1.0)
    assert "step 1" in str(e.value) and "CFL" in str(e.value)


def test_nan():
    fluid = _fluid()
    fluid.add_forcing(lambda stage: stage.fx.fill(np.nan))
    with pytest.raises(SolverDiverged) as e:
        fluid.advance(steps=3)
    assert e.value.cause == "nan" and e.value.step == 1


def test_runaway_energy():
    fluid = _fluid(cfl_abort=1e9, cfl=0.5)
    fluid.add_forcing(lambda stage: stage.fz.fill(1e4))
    with pytest.raises(SolverDiverged) as e:
        fluid.advance(duration=1.0)
    assert e.value.cause == "energy" and e.value.time_s < 1.0


def test_a_velocity_above_the_scenes_ceiling_fails_though_the_energy_grows_slowly():
    # a steady push whose energy grows far less than 100 x per advance: chunked, the energy check
    # restarts each time and never fires; the speed ceiling does
    fluid = _fluid(speed_abort_m_per_s=3.0)
    fluid.add_forcing(lambda stage: stage.fz.fill(2.0))
    with pytest.raises(SolverDiverged) as e:
        for _ in range(40):
            fluid.advance(duration=0.05)
    assert e.value.cause == "speed" and "above the bound 3 m/s" in str(e.value)
    assert e.value.time_s == pytest.approx(1.5, abs=0.06)  # w = 2 t passes 3 m/s at t = 1.5
    with pytest.raises(InputError, match="speed_abort"):
        TimeStepping(speed_abort_m_per_s=0.0)


def test_bad_names_are_input_errors():
    with pytest.raises(InputError):
        TimeStepping(viscous="implicit_euler")
    with pytest.raises(InputError):
        FluidParameters(reynolds_number=10.0, kinematic_viscosity_m2_per_s=1e-6)
    box = Box((4, 4, 4), (1.0, 1.0, 1.0))
    with pytest.raises(InputError):
        FluidSolver(box, FluidParameters(reynolds_number=1.0), poisson="multigrid")

