"""Physical and numerical parameters of the fluid solver, and the registries of schemes by name."""

from __future__ import annotations

import math
from dataclasses import dataclass

from solver.errors import InputError


@dataclass(frozen=True)
class RK3Coefficients:
    """Low-storage three-substep Runge-Kutta scheme.

    Substep k: ``u^k = u^{k-1} + dt (gamma_k H^{k-1} + zeta_k H^{k-2}) + alpha_k dt (implicit terms
    - G p)``, with ``alpha_k = gamma_k + zeta_k``; ``c_k`` is the time fraction reached after
    substep k. Wray (1986) coefficients, as used by Rai & Moin (1991, J. Comput. Phys. 96, 15-53)
    and AFiD: third-order for the explicit terms, second order with Crank-Nicolson viscous terms.
    """

    name: str
    gamma: tuple[float, float, float]
    zeta: tuple[float, float, float]

    @property
    def alpha(self) -> tuple[float, float, float]:
        g, z = self.gamma, self.zeta
        return (g[0] + z[0], g[1] + z[1], g[2] + z[2])

    @property
    def c(self) -> tuple[float, float, float]:
        a = self.alpha
        return (a[0], a[0] + a[1], a[0] + a[1] + a[2])


TIME_STEPPERS: dict[str, RK3Coefficients] = {
    "rk3_wray": RK3Coefficients("rk3_wray", (8.0 / 15.0, 5.0 / 12.0, 3.0 / 4.0),
                                (0.0, -17.0 / 60.0, -5.0 / 12.0)),
}

#: Viscous-term treatments, by name: expected temporal order of the velocity with the RK3 above.
VISCOUS_SCHEMES: dict[str, int] = {"explicit": 3, "crank_nicolson": 2}

#: Advection schemes, by name: expected spatial order of the advection operator (truncation error
#: on a smooth field). All are the divergence form (Div.)_2 of Morinishi et al. (1998) plus, for the
#: upwind-biased ones, a flux correction whose dissipative part is O(h^3) (docs/fluid-advection.md).
ADVECTION_SCHEMES: dict[str, int] = {"central": 2, "upwind3": 2, "upwind3_ke": 2}

#: Coefficients ``(a, c)`` of the correction ``-a U (phi_{m-1} - phi_m - phi_{m+1} + phi_{m+2})
#: + c |U| (phi_{m+2} - 3 phi_{m+1} + 3 phi_m - phi_{m-1})`` added to each central face flux
#: ``U (phi_m + phi_{m+1}) / 2``. ``upwind3``: the third-order upwind-biased interpolation
#: ``(-phi_{m-1} + 5 phi_m + 2 phi_{m+1}) / 6`` (U > 0). ``upwind3_ke``: only its dissipative part,
#: so the rest is the exactly energy-conserving central form and every change of kinetic energy
#: comes from the fourth-order hyperviscosity ``c |U| h^3 d^4/dx^4``.
ADVECTION_COEFFICIENTS: dict[str, tuple[float, float]] = {
    "central": (0.0, 0.0),
    "upwind3": (1.0 / 12.0, 1.0 / 12.0),
    "upwind3_ke": (0.0, 1.0 / 12.0),
}


@dataclass(frozen=True)
class FluidParameters:
    """Fluid properties. Give exactly one of the kinematic viscosity and the Reynolds number.

    ``reynolds_number`` means a non-dimensional set-up with unit velocity and length scales
    (viscosity = 1 / Re). ``density_kg_per_m3`` only converts the kinematic pressure to Pa.
    """

    kinematic_viscosity_m2_per_s: float | None = None
    reynolds_number: float | None = None
    density_kg_per_m3: float = 1.0

    def __post_init__(self) -> None:
        nu, re = self.kinematic_viscosity_m2_per_s, self.reynolds_number
        if (nu is None) == (re is None):
            raise InputError("Give exactly one of kinematic_viscosity_m2_per_s and reynolds_number.",
                             field="kinematic_viscosity_m2_per_s")
        if nu is not None and not (nu >= 0.0 and math.isfinite(nu)):
            raise InputError("The viscosity must be finite and >= 0.", field="kinematic_viscosity_m2_per_s")
        if re is not None and not re > 0.0:
            raise InputError("The Reynolds number must be > 0 (inf for inviscid).", field="reynolds_number")
        if not self.density_kg_per_m3 > 0.0:
            raise InputError("The density must be > 0.", field="density_kg_per_m3")

    @property
    def viscosity(self) -> float:
        """Kinematic viscosity used by the solver."""
        if self.kinematic_viscosity_m2_per_s is not None:
            return float(self.kinematic_viscosity_m2_per_s)
        assert self.reynolds_number is not None
        return 1.0 / float(self.reynolds_number)


@dataclass(frozen=True)
class TimeStepping:
    """Time-stepping choices and limits.

    cfl : target advective CFL number ``dt * max(|u|/hx + |v|/hy + |w|/hz)`` for the adaptive step.
    viscous_number : explicit viscous limit ``dt <= viscous_number / (nu * sum(1/h^2))``.
    dt_max_s : user cap on the step.
    cfl_abort : a step whose CFL exceeds this raises SolverDiverged (RK3 is unstable above sqrt 3).
    energy_growth_abort : kinetic energy above this factor times the reference (the larger of the
        energy at the start of ``advance`` and that of the boundary velocities) raises SolverDiverged.
    speed_abort_m_per_s : a velocity component (|u|, |v| or |w|) faster than this anywhere raises
        SolverDiverged (a ceiling the scene knows no flow of its own reaches; inf: none). The energy
        check's reference restarts with every ``advance``, and the adaptive step follows a growing
        velocity down, so a local blow-up driven in chunks passes the other two checks.
    advection : name in :data:`ADVECTION_SCHEMES`: ``"central"`` (default, energy-conserving) or an
        upwind-biased, dissipative scheme for coarse grids at high cell Reynolds numbers
        (``"upwind3"``, ``"upwind3_ke"``; docs/fluid-advection.md).
    """

    scheme: str = "rk3_wray"
    viscous: str = "crank_nicolson"
    cfl: float = 0.5
    viscous_number: float = 0.5
    dt_max_s: float = math.inf
    cfl_abort: float = 1.7
    energy_growth_abort: float = 100.0
    advection: str = "central"
    speed_abort_m_per_s: float = math.inf

    def __post_init__(self) -> None:
        if self.scheme not in TIME_STEPPERS:
            raise InputError(f"Unknown time stepper {self.scheme!r}; choose from {sorted(TIME_STEPPERS)}.",
                             field="scheme")
        if self.viscous not in VISCOUS_SCHEMES:
            raise InputError(f"Unknown viscous scheme {self.viscous!r}; "
                             f"choose from {sorted(VISCOUS_SCHEMES)}.", field="viscous")
        if self.advection not in ADVECTION_SCHEMES:
            raise InputError(f"Unknown advection scheme {self.advection!r}; "
                             f"choose from {sorted(ADVECTION_SCHEMES)}.", field="advection")
        if not 0.0 < self.cfl < self.cfl_abort:
            raise InputError("Need 0 < cfl < cfl_abort.", field="cfl")
        if not self.viscous_number > 0.0 or not self.dt_max_s > 0.0:
            raise InputError("viscous_number and dt_max_s must be > 0.", field="dt_max_s")
        if not self.energy_growth_abort > 1.0:
            raise InputError("energy_growth_abort must be > 1.", field="energy_growth_abort")
        if not self.speed_abort_m_per_s > 0.0:
            raise InputError("speed_abort_m_per_s must be > 0.", field="speed_abort_m_per_s")

    @property
    def coefficients(self) -> RK3Coefficients:
        return TIME_STEPPERS[self.scheme]
