"""A compliant wall as an implicit volume sink in the projection (solver.fluid.compliance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.errors import InputError
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.fluid.compliance import CompliantRegion
from solver.grid import Box
from solver.grid.boundary import Open

RHO = 1000.0
H = 2.5e-3
N = (16, 16, 24)


def _fluid(viscous: str = "explicit") -> FluidSolver:
    box = Box(N, tuple(n * H for n in N), {"z-": Open()})
    return FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=3.5e-6, density_kg_per_m3=RHO),
                       TimeStepping(viscous=viscous, dt_max_s=1e-3), threads=1,
                       planner_effort="FFTW_ESTIMATE")


def _ball(fluid: FluidSolver, radius_cells: float = 4.0) -> np.ndarray:
    box = fluid.box
    c = [box.centres(a) for a in range(3)]
    X = np.stack(np.meshgrid(*c, indexing="ij"), axis=-1)
    centre = np.array([0.5 * N[0] * H, 0.5 * N[1] * H, 0.6 * N[2] * H])
    return np.linalg.norm(X - centre, axis=-1) < radius_cells * H


def _divergence(fluid: FluidSolver) -> np.ndarray:
    u, v, w = fluid.padded["u"], fluid.padded["v"], fluid.padded["w"]
    nx, ny, nz = N
    return ((u[1:nx + 1, 1:ny + 1, 1:nz + 1] - u[0:nx, 1:ny + 1, 1:nz + 1])
            + (v[1:nx + 1, 1:ny + 1, 1:nz + 1] - v[1:nx + 1, 0:ny, 1:nz + 1])
            + (w[1:nx + 1, 1:ny + 1, 1:nz + 1] - w[1:nx + 1, 1:ny + 1, 0:nz])) / H


def test_sink_sets_the_divergence_the_volume_balance_and_the_wall_law():
    fluid = _fluid()
    mask = _ball(fluid)
    sink = CompliantRegion(mask, 1e-9, RHO, resistance_Pa_s_per_m3=2e6, p0_Pa=1000.0)
    fluid.add_volume_sink(sink)
    v0 = sink.volume_m3
    outflow = 0.0
    for step in range(20):
        fluid.advance(steps=1, dt=1e-3, energy_reference=0.5 * sink.C * 1e6)
        # flux out through the open face z- (w at the face, positive along +z is inflow)
        outflow -= 1e-3 * float(fluid.padded["w"][1:-1, 1:-1, 0].sum()) * H * H
        div = _divergence(fluid)
        q = sink.flow_m3_per_s
        if step == 0:
            assert q < 0.0  # the charged wall pushes blood out (then it rings: R < 2 sqrt(L / C))
        np.testing.assert_allclose(div[mask], -q / (mask.sum() * H ** 3), rtol=1e-9)
        assert np.abs(div[~mask]).max() < 1e-9 * abs(q) / (mask.sum() * H ** 3)
        p = RHO * float(fluid.p[mask].mean())
        assert p == pytest.approx(sink.wall_pressure_Pa + sink.R * q, rel=1e-9, abs=1e-9)
        assert sink.pressure_Pa == pytest.approx(p, rel=1e-9, abs=1e-9)
    # the blood that left the box is the wall's volume change (the last substep's flux: the face
    # velocity is piecewise constant over the RK3 substeps, so compare the totals loosely)
    assert outflow == pytest.approx(v0 - sink.volume_m3, rel=0.05)


def test_wall_drains_through_its_resistance_with_time_constant_rc():
    """Overdamped (R^2 C >> L): V decays like exp(-t / (R C)) within the inertial correction L / (R^2 C)."""
    fluid = _fluid()
    C, R = 1e-9, 5e7  # R C = 0.05 s
    sink = CompliantRegion(_ball(fluid), C, RHO, resistance_Pa_s_per_m3=R, p0_Pa=1000.0)
    fluid.add_volume_sink(sink)
    L = sink.inertance_Pa_s2_per_m3
    assert 0.0 < L / (R * R * C) < 0.01
    dt = 5e-4
    t, vols = [], []
    for _ in range(240):
        fluid.advance(steps=1, dt=dt, energy_reference=0.5 * sink.C * 1e6)
        t.append(fluid.time_s)
        vols.append(sink.volume_m3)
    t, vols = np.array(t), np.array(vols)
    sel = t > 0.02
    rate = -np.polyfit(t[sel], np.log(vols[sel]), 1)[0]
    assert rate == pytest.approx(1.0 / (R * C), rel=0.02)


def test_stiff_wall_without_resistance_stays_bounded_at_long_steps():
    """R = 0: an LC mode of period 2 pi sqrt(L C); with steps near the period the implicit coupling damps
    it (a lagged one needs R > L / dt)."""
    fluid = _fluid()
    sink = CompliantRegion(_ball(fluid), 1e-10, RHO, p0_Pa=1000.0)
    fluid.add_volume_sink(sink)
    period = 2.0 * math.pi * math.sqrt(sink.inertance_Pa_s2_per_m3 * sink.C)
    dt = 0.5 * period
    peak = 0.0
    for _ in range(60):
        fluid.advance(steps=1, dt=dt, energy_reference=0.5 * sink.C * 1e6)
        peak = max(peak, abs(sink.wall_pressure_Pa))
        assert np.isfinite(fluid.u).all()
    assert peak <= 1000.0 * (1 + 1e-9)
    assert abs(sink.wall_pressure_Pa) < 1000.0


def test_state_round_trip_and_bad_input():
    fluid = _fluid()
    mask = _ball(fluid)
    sink = CompliantRegion(mask, 1e-9, RHO, p0_Pa=500.0)
    st = sink.state()
    other = CompliantRegion(mask, 1e-9, RHO)
    other.restore(st)
    assert other.wall_pressure_Pa == pytest.approx(500.0)
    with pytest.raises(InputError, match="state"):
        other.restore({"volume_m3": 1.0})
    for kw in ({"compliance_m3_per_Pa": 0.0}, {"density": -1.0}, {"resistance_Pa_s_per_m3": -1.0},
               {"p0_Pa": math.nan}):
        args = {"mask": mask, "compliance_m3_per_Pa": 1e-9, "density": RHO, **kw}
        with pytest.raises(InputError) as e:
            CompliantRegion(**args)
        assert e.value.field == next(iter(kw))
    with pytest.raises(InputError, match="no cell"):
        CompliantRegion(np.zeros(N, dtype=bool), 1e-9, RHO)
    with pytest.raises(InputError, match="shape"):
        fluid.add_volume_sink(CompliantRegion(np.ones((4, 4, 4), dtype=bool), 1e-9, RHO))
    closed = FluidSolver(Box(N, tuple(n * H for n in N)), FluidParameters(kinematic_viscosity_m2_per_s=1e-6),
                         TimeStepping(viscous="explicit"), threads=1, planner_effort="FFTW_ESTIMATE")
    with pytest.raises(InputError, match="open face"):
        closed.add_volume_sink(CompliantRegion(mask, 1e-9, RHO))
    with pytest.raises(InputError, match="explicit"):
        _fluid("crank_nicolson").add_volume_sink(CompliantRegion(mask, 1e-9, RHO))


def test_setting_an_initial_field_leaves_the_wall_alone():
    """set_velocity's projection makes the field divergence-free without charging or draining the wall."""
    fluid = _fluid()
    sink = CompliantRegion(_ball(fluid), 1e-9, RHO, p0_Pa=1000.0)
    fluid.add_volume_sink(sink)
    v0 = sink.volume_m3
    fluid.set_velocity(u=lambda x, y, z: np.sin(2 * np.pi * z / (N[2] * H)))
    assert sink.volume_m3 == v0 and sink.flow_m3_per_s == 0.0
    assert np.abs(_divergence(fluid)).max() < 1e-9
