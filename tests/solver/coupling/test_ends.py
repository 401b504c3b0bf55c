"""Pressure plugs and their 0D ends (solver.coupling.ends) with the real fluid solver.

The "tube" is the box itself: walls (or periodic faces) on x and y, the plug axis along z, walls,
open faces or a velocity inlet at the z ends. Tolerances are measured (see each test).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.coupling.ends import (
    COMPLIANCE_M3_PER_PA,
    R_DISTAL_PA_S_PER_M3,
    R_PROXIMAL_PA_S_PER_M3,
    InletEnd,
    OutletEnd,
    PressurePlug,
    VenousReservoir,
    Windkessel,
)
from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.grid import Box, Inflow, Open, Periodic

RHO = 1060.0
A = 0.008  # duct side, m


def _fluid(box, nu=3e-6, viscous="crank_nicolson", **kw):
    return FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=nu, density_kg_per_m3=RHO),
                       TimeStepping(viscous=viscous, **kw), threads=1, planner_effort="FFTW_ESTIMATE")


def _column(cells=(4, 4, 16), length=0.032, z=None):
    """Periodic in x and y: uniform flow along z has no wall friction (an ideal tube)."""
    ends = {"z": Open()} if z is None else z
    faces = {"x": Periodic(), "y": Periodic(), **ends}
    return Box(cells, (A, A, length), faces)


# ---- 0D models ------------------------------------------------------------------------------------


def test_windkessel_defaults_are_the_0d_models_and_the_update_is_exact():
    wk = Windkessel()
    mmhg = 133.322387415
    assert wk.R_p == pytest.approx(0.07 * mmhg * 1e6)
    assert wk.C == pytest.approx(1.55e-6 / mmhg)
    assert wk.R_d == pytest.approx(1.22 * mmhg * 1e6)
    assert wk.p_C / mmhg == pytest.approx(80.0)
    assert wk.time_constant_s == pytest.approx(1.22 * 1.55)
    # exact for constant Q: one big step equals many small ones, and the analytic response
    Q = 80e-6
    a, b = Windkessel(), Windkessel()
    pa = a.advance(0.9, Q)
    for _ in range(900):
        pb = b.advance(1e-3, Q)
    tau = wk.time_constant_s
    exact = R_DISTAL_PA_S_PER_M3 * Q + (wk.p_C - R_DISTAL_PA_S_PER_M3 * Q) * math.exp(-0.9 / tau)
    assert pa == pytest.approx(pb, rel=1e-12)
    assert pa == pytest.approx(exact + R_PROXIMAL_PA_S_PER_M3 * Q, rel=1e-12)
    # unconditionally stable: a step of 1000 time constants lands on the steady state
    big = Windkessel().advance(1000 * tau, Q)
    assert big == pytest.approx((R_PROXIMAL_PA_S_PER_M3 + R_DISTAL_PA_S_PER_M3) * Q, rel=1e-12)
    s = a.state()
    a.advance(0.1, 0.0)
    a.restore(s)
    assert a.p_C == s["p_C_Pa"]
    assert COMPLIANCE_M3_PER_PA == pytest.approx(wk.C)


def test_reservoir():
    r = VenousReservoir(1000.0, 2e6)
    assert r.pressure(1e-4) == pytest.approx(800.0)


@pytest.mark.parametrize("kw, field", [
    ({"compliance_m3_per_Pa": 0.0}, "compliance_m3_per_Pa"),
    ({"R_distal_Pa_s_per_m3": -1.0}, "R_distal_Pa_s_per_m3"),
    ({"R_proximal_Pa_s_per_m3": math.nan}, "R_proximal_Pa_s_per_m3"),
    ({"p0_Pa": math.inf}, "p0_Pa"),
])
def test_windkessel_rejects_bad_inputs(kw, field):
    with pytest.raises(InputError) as e:
        Windkessel(**kw)
    assert e.value.field == field


def test_plug_rejects_bad_inputs():
    box = _column()
    good = dict(box=box, centre_m=(A / 2, A / 2, 0.016), axis=(0, 0, 1), radius_m=0.01, length_m=0.008,
                fluid_density=RHO)
    for key, bad in (("axis", (0, 0, 0)), ("radius_m", -1.0), ("length_m", 1e-4), ("fluid_density", 0.0),
                     ("centre_m", (1.0, 2.0)), ("box", None)):
        with pytest.raises(InputError) as e:
            PressurePlug(**{**good, key: bad})
        assert e.value.field == key
    with pytest.raises(InputError) as e:  # outside the box: no grid point
        PressurePlug(**{**good, "centre_m": (1.0, 1.0, 1.0)})
    assert e.value.field == "radius_m"
    plug = PressurePlug(**good)
    with pytest.raises(InputError) as e:
        plug.set_jump(1.0, -2.0)
    assert e.value.field == "resistance_Pa_s_per_m3"
    with pytest.raises(InputError):
        OutletEnd(plug, VenousReservoir(0.0, 0.0))  # type: ignore[arg-type]


# ---- (a) closed duct: the static jump -------------------------------------------------------------


@pytest.mark.parametrize("viscous, tol", [("explicit", 1e-12), ("crank_nicolson", 1e-6)])
@pytest.mark.parametrize("axis", [(0, 0, 1), (0, 0, -1), (1, 0, 0)])
def test_closed_duct_holds_the_jump(axis, viscous, tol):
    """Walls everywhere, no flow possible: ``p(-axis end) - p(+axis end) = J``. The force is a
    discrete gradient (a function of z only over the whole section, ramp samples summing to L):
    explicit viscous keeps u = 0 and the jump to round-off; Crank-Nicolson's factorised solve leaves a
    decaying 2e-6 m/s transient and 1.3e-7 relative after 100 steps (measured)."""
    ax = int(np.argmax(np.abs(axis)))
    cells = [6, 6, 6]
    cells[ax] = 24
    lengths = [0.012, 0.012, 0.012]
    lengths[ax] = 0.048
    box = Box(tuple(cells), tuple(lengths))
    fluid = _fluid(box, viscous=viscous)
    centre = np.array(lengths) / 2
    centre[ax] += 0.0003  # off the grid lines: the ramp keeps the jump exact
    plug = PressurePlug(box, centre, axis, 0.02, 0.0123, RHO)
    J = 100.0
    plug.set_jump(J)
    plug.attach(fluid)
    fluid.advance(steps=100, dt=1e-3)
    p = np.moveaxis(fluid.p * RHO, ax, 0)
    low, high = p[0].mean(), p[-1].mean()
    sign = float(np.sum(axis))  # +1: the -axis end is the low end
    assert sign * (low - high) == pytest.approx(J, rel=tol)
    assert np.ptp(p[0]) < 1e-6 * J
    assert max(np.abs(fluid.u).max(), np.abs(fluid.v).max(), np.abs(fluid.w).max()) < 3e-6


# ---- (b) open ends: the flow through a resistance ------------------------------------------------


@pytest.mark.parametrize("J", [10.0, -4.0])
def test_open_column_flow_is_jump_over_resistance(J):
    """Both z faces open (p = 0), no walls: steady ``Q = -J / R`` (the drop ``J + R Q`` is 0). The
    resistance is lagged a step (steady state independent of dt); measured 4e-9 relative."""
    box = _column()
    fluid = _fluid(box)
    plug = PressurePlug(box, (A / 2, A / 2, 0.016), (0, 0, 1), 0.02, 0.008, RHO)
    R = 1e8
    plug.set_jump(J, R)
    plug.attach(fluid)
    assert plug.area_m2 == pytest.approx(A * A)
    fluid.advance(steps=150, dt=1e-3)  # relaxation time L_f / R = 5.3 steps
    assert plug.flux(fluid) == pytest.approx(-J / R, rel=1e-7)
    # the flux is the same through every section (discretely divergence-free)
    assert float(fluid.w[:, :, 3].sum()) * (A / 4) ** 2 == pytest.approx(-J / R, rel=1e-7)


def test_walled_duct_flow_adds_the_duct_resistance():
    """Square duct (no-slip walls on x and y, open z ends), Stokes flow (Re 0.05): with no plug
    resistance the flow is ``-J / R_duct`` (analytic square-duct Poiseuille 12 mu l / (0.4217 a^4));
    measured +6.0 % on 8 x 8 cells, the O(h^2) wall error 1.5 (h/a)^2 per wall pair. With ``R`` equal
    to the duct's, ``Q = -J / (R + R_duct)`` with the measured duct value, -8.5 %: the plug's drag
    flattens the profile inside it (Brinkman layer sqrt(nu / sigma) = 0.75 mm < a), adding wall
    friction; dt-independent (1e-3 and 5e-3 s give the same Q to 1e-15)."""
    n, nu = 8, 1e-4
    mu = nu * RHO
    r_duct = 12.0 * mu * 2 * A / (0.42173 * A ** 4)
    q = []
    for R in (0.0, r_duct):
        box = Box((n, n, 2 * n), (A, A, 2 * A), {"z": Open()})
        fluid = _fluid(box, nu=nu)
        plug = PressurePlug(box, (A / 2, A / 2, A), (0, 0, 1), 0.02, A / 2, RHO)
        plug.set_jump(1.0, R)
        plug.attach(fluid)
        fluid.advance(duration=2.5, dt=5e-3)  # 4 viscous times a^2 / nu
        q.append(plug.flux(fluid))
    assert q[0] == pytest.approx(-1.0 / r_duct, rel=0.08)
    r_measured = -1.0 / q[0]
    assert q[1] == pytest.approx(-1.0 / (r_duct + r_measured), rel=0.11)
    assert abs(q[1]) < abs(1.0 / (r_duct + r_measured))  # the extra friction only slows the flow


def test_lagged_resistance_bound_raises():
    box = _column()
    fluid = _fluid(box)
    plug = PressurePlug(box, (A / 2, A / 2, 0.016), (0, 0, 1), 0.02, 0.008, RHO)
    plug.set_jump(1.0, 1e11)  # sigma = 755 /s: sigma dt = 7.5
    plug.attach(fluid)
    with pytest.raises(SolverDiverged) as e:
        fluid.advance(steps=2, dt=1e-2)
    assert e.value.cause == "plug_resistance"


# ---- (c) outlet into a Windkessel -----------------------------------------------------------------


def test_outlet_follows_the_windkessel_response():
    """Constant inflow Q0 (velocity inlet z-) into a column with a Windkessel outlet plug and an open
    z+ face: the upstream pressure is the analytic Windkessel response one step late (measured
    1e-12 relative with explicit viscosity; Crank-Nicolson's pressure update ``p += phi - beta L phi``
    adds a uniform 1.25e-5 J offset next to the open face) and reaches (R_p + R_d) Q0 after 20 time constants;
    stable for any dt (Q is prescribed)."""
    W0 = 0.01
    box = _column(z={"z-": Inflow(W0), "z+": Open()})
    fluid = _fluid(box, viscous="explicit")
    fluid.set_velocity(w=lambda x, y, z: W0 + 0.0 * z)
    Q0 = W0 * A * A
    R_p, R_d, C, p0 = 2e6, 1e8, 2.5e-10, 300.0  # R_d C = 0.025 s
    wk = Windkessel(R_p, C, R_d, p_distal_Pa=0.0, p0_Pa=p0)
    plug = PressurePlug(box, (A / 2, A / 2, 0.024), (0, 0, 1), 0.02, 0.008, RHO)
    end = OutletEnd(plug, wk)
    end.attach(fluid)
    dt, tau = 1e-3, R_d * C
    p_up = []

    def probe(fl, step, t, h):
        p_up.append(float(fl.p[:, :, 2].mean()) * RHO)

    fluid.add_post_step(probe)
    fluid.advance(steps=500, dt=dt)
    t = dt * np.arange(500)  # the pressure of step n is the Windkessel's at t_{n-1}
    analytic = R_p * Q0 + R_d * Q0 + (p0 - R_d * Q0) * np.exp(-t / tau)
    assert np.array(end.history["Q_m3_per_s"]) == pytest.approx(Q0, rel=1e-9)
    np.testing.assert_allclose(p_up, analytic, rtol=1e-9)
    assert p_up[-1] == pytest.approx((R_p + R_d) * Q0, rel=1e-7)  # e^-20 left
    # without the lag the error is dt / tau = 4 % at the start
    assert abs(p_up[1] - analytic[2]) > 100 * abs(p_up[1] - analytic[1])


def _map(r_v, r_p, wk, p_v, L_f, dt, steps):
    """The lagged coupling as a two-variable map (Q, p_C) for uniform flow (see the module docstring)."""
    Q, pc = 0.0, wk.p_C
    E = math.exp(-dt / (wk.R_d * wk.C))
    out = []
    for _ in range(steps):
        Q = Q + dt / L_f * (p_v - r_v * Q - pc - r_p * Q)
        p_inf = wk.p_distal + wk.R_d * Q
        pc = p_inf + (pc - p_inf) * E
        out.append(Q)
    return np.array(out)


@pytest.mark.parametrize("ratio, stable", [(1.9, True), (2.1, False)])
def test_lagged_coupling_stability_edge(ratio, stable):
    """A reservoir inlet plug and a Windkessel outlet plug on a frictionless column, both z faces open:
    ``L_f dQ/dt = (p_v - R_v Q) - (p_C + R_p Q)`` with the ends lagged a step. The fluid follows the
    map to 1e-9 (explicit viscosity; with Crank-Nicolson 3.4e-6 relative in the first step, the
    pressure offset of the outlet test); stable iff ``dt (R_v + R_p) / L_f < 2``: bounded
    at 1.9, growing at 2.1."""
    box = _column()
    fluid = _fluid(box, viscous="explicit", energy_growth_abort=1e30)
    dt, L_f = 1e-3, RHO * 0.032 / (A * A)
    r0 = ratio * L_f / dt
    r_v, r_p = 0.5 * r0, 0.5 * r0
    p_v = 1000.0
    wk = Windkessel(r_p, 5e-11, 1e9, p_distal_Pa=0.0, p0_Pa=500.0)  # R_d C = 0.05 s
    inlet = InletEnd(PressurePlug(box, (A / 2, A / 2, 0.008), (0, 0, 1), 0.02, 0.008, RHO),
                     VenousReservoir(p_v, r_v))
    outlet = OutletEnd(PressurePlug(box, (A / 2, A / 2, 0.024), (0, 0, 1), 0.02, 0.008, RHO), wk)
    expected = _map(r_v, r_p, Windkessel(r_p, 5e-11, 1e9, 0.0, 500.0), p_v, L_f, dt, 40)
    inlet.attach(fluid)
    outlet.attach(fluid)
    fluid.advance(steps=40, dt=dt)
    q_in = np.array(inlet.history["Q_m3_per_s"])
    q_out = np.array(outlet.history["Q_m3_per_s"])
    np.testing.assert_allclose(q_in, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    np.testing.assert_allclose(q_out, q_in, rtol=1e-12)
    dev = np.abs(np.diff(q_in))
    if stable:
        assert dev[-10:].max() < 0.2 * dev[:10].max()
    else:
        assert dev[-10:].max() > 10.0 * dev[:10].max()


def test_end_state_restores_the_next_jump():
    """A restart from ``state()`` continues with the same jump and the same 0D trajectory."""
    box = _column()
    plug = PressurePlug(box, (A / 2, A / 2, 0.024), (0, 0, 1), 0.02, 0.008, RHO)
    end = OutletEnd(plug, Windkessel(2e6, 2.5e-10, 1e8, 0.0, 300.0))
    end.windkessel.advance(0.01, 1e-6)
    plug.set_jump(end.windkessel.pressure(1e-6))
    s = end.state()
    first = [end.windkessel.advance(1e-3, 1e-6) for _ in range(5)]
    end.restore(s)
    assert plug.jump_Pa == s["jump_Pa"]
    assert [end.windkessel.advance(1e-3, 1e-6) for _ in range(5)] == first
    inlet = InletEnd(PressurePlug(box, (A / 2, A / 2, 0.008), (0, 0, 1), 0.02, 0.008, RHO),
                     VenousReservoir(1000.0, 1e6))
    inlet.restore({"p_Pa": 900.0, "jump_Pa": -900.0})
    assert inlet.reservoir.p == 900.0 and inlet.plug.jump_Pa == -900.0
