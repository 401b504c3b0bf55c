"""A compliant wall as a volume sink in the projection, coupled implicitly (one scalar per substep).

Model. A rigid immersed tube whose wall would, in the body, stretch with its pressure (the ascending
aorta and arch) stores volume ``V`` at the rate ``Q``: ``P_wall = p_ref + V / C`` (``C`` the
compliance, m^3/Pa) and the blood's pressure over the region ``P = P_wall + R Q`` (``R`` a wall
viscosity, Pa s/m^3, may be 0). The wall does not move here; its volume change is taken out of the
blood as a sink spread evenly over the region's cells (``w``, with ``sum w dV = 1``)::

    div u = -Q w

so the blood the tube does not need to carry on is absorbed where it is, instead of accelerating the
whole column behind it (the rigid aorta's inertance, ``docs/left-heart.md``). The fluid must have an
open face (the bath's volume follows, as a moving wall would push it).

Implicit coupling (capacitance form). The projection of each RK3 substep (length ``a dt``) solves
``L phi = div u* / (a dt)`` and sets ``u = u* - a dt grad phi``, ``p += phi`` (the solver's kinematic
pressure). With the sink, ``L phi = (div u* + Q w) / (a dt)``: by linearity ``phi = phi_0 + (Q / (a dt))
psi`` with ``L psi = w`` solved once (the box's Poisson solver; the operator does not change). The
region's mean pressure after the substep is then affine in ``Q``: ``P = A + B Q`` with ``A = rho <p +
phi_0>`` and ``B = rho <psi> / (a dt)`` (``<psi> < 0``: a sink lowers the pressure; ``-rho <psi>`` is the
region's own inertance against the open face). With ``V`` advanced by backward Euler, ``V' = V + a dt Q``,
the wall law gives one scalar equation::

    A + B Q = p_ref + (V + a dt Q) / C + R Q   =>   Q = (A - p_ref - V / C) / (a dt / C + R - B)

whose denominator is positive for every step (``B < 0``): no step bound of its own, unlike a lagged
(explicit) coupling, which for a region of inertance ``L_r`` needs ``R > L_r / dt``. After each
projection the blood's pressure over the region equals the wall's ``p_ref + V / C + R Q`` to round-off
(``tests/solver/fluid/test_compliance.py``). Explicit viscosity only (with Crank-Nicolson the pressure
update carries ``-beta L phi``, which this form does not follow; refused).

Cost per substep: the region's mean of ``p`` and ``phi_0`` (its cells, a few thousand) and one axpy of
``psi`` over the grid.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from solver.errors import InputError

if TYPE_CHECKING:
    from solver.fluid.solver import FluidSolver


class CompliantRegion:
    """The sink of a compliant wall over the cells ``mask`` (interior shape of the box).

    ``compliance_m3_per_Pa`` C, ``resistance_Pa_s_per_m3`` R (>= 0), ``p_ref_Pa`` the wall's unloaded
    pressure, ``p0_Pa`` the wall's pressure at the start (``V = C (p0 - p_ref)``), ``density`` the
    blood's (kg/m^3: the solver's pressure is kinematic). Register with
    :meth:`FluidSolver.add_volume_sink`. Attributes after each projection: ``flow_m3_per_s`` (Q, into
    the wall positive), ``volume_m3`` (V); ``wall_pressure_Pa`` the wall's ``p_ref + V / C`` and
    ``pressure_Pa`` the blood's mean over the region, ``p_ref + V / C + R Q`` (the coupling makes them
    equal).
    """

    def __init__(self, mask: np.ndarray, compliance_m3_per_Pa: float, density: float,
                 resistance_Pa_s_per_m3: float = 0.0, p_ref_Pa: float = 0.0, p0_Pa: float = 0.0):
        m = np.asarray(mask)
        if m.dtype != bool or m.ndim != 3:
            raise InputError("mask must be a 3D boolean array of the box's cells.", field="mask")
        if not m.any():
            raise InputError("The compliant region holds no cell.", field="mask")
        for name, v, lo in (("compliance_m3_per_Pa", compliance_m3_per_Pa, 0.0), ("density", density, 0.0)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > lo):
                raise InputError(f"{name} must be a positive number.", field=name)
        r = resistance_Pa_s_per_m3
        if not (isinstance(r, int | float) and math.isfinite(r) and r >= 0.0):
            raise InputError("resistance_Pa_s_per_m3 must be a number >= 0.", field="resistance_Pa_s_per_m3")
        for name, v in (("p_ref_Pa", p_ref_Pa), ("p0_Pa", p0_Pa)):
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise InputError(f"{name} must be a finite number.", field=name)
        self.mask = m
        self.C, self.R = float(compliance_m3_per_Pa), float(r)
        self.rho, self.p_ref = float(density), float(p_ref_Pa)
        self.volume_m3 = self.C * (float(p0_Pa) - self.p_ref)
        self.flow_m3_per_s = 0.0
        self._psi: np.ndarray | None = None
        self._cells = np.flatnonzero(m.ravel())
        self._n = len(self._cells)
        self._buf = np.empty(self._n)

    @property
    def wall_pressure_Pa(self) -> float:
        return self.p_ref + self.volume_m3 / self.C

    @property
    def pressure_Pa(self) -> float:
        return self.wall_pressure_Pa + self.R * self.flow_m3_per_s

    # ---- set-up (FluidSolver.add_volume_sink) --------------------------------------------------
    def bind(self, fluid: FluidSolver) -> None:
        """Solve ``L psi = w`` once with the fluid's Poisson solver; index the region in the padded ``p``."""
        if self.mask.shape != tuple(fluid.box.cells):
            raise InputError(f"mask has shape {self.mask.shape}, the box {tuple(fluid.box.cells)} cells.",
                             field="mask")
        if not fluid.box.has_open_face:
            raise InputError("A volume sink needs an open face (the box's volume must be free to change).",
                             field="boundaries")
        if fluid.stepping.viscous != "explicit" and fluid.nu > 0.0:
            raise InputError("A volume sink needs explicit viscosity (TimeStepping(viscous='explicit')).",
                             field="viscous")
        rhs = fluid.poisson.rhs
        rhs[...] = 0.0
        rhs.reshape(-1)[self._cells] = 1.0 / (self._n * fluid.box.cell_volume)
        self._psi = np.array(fluid.poisson.solve(), copy=True)
        self._work = np.empty_like(self._psi)
        fluid.poisson.rhs[...] = 0.0
        self._psi_mean = float(self._psi.reshape(-1)[self._cells].mean())
        i, j, k = np.unravel_index(self._cells, self.mask.shape)
        self._p_cells = np.ravel_multi_index((i + 1, j + 1, k + 1), fluid.box.padded_shape)

    @property
    def inertance_Pa_s2_per_m3(self) -> float:
        """``-rho <psi>``: the region's own inertance against the open face (after :meth:`bind`)."""
        if self._psi is None:
            raise InputError("bind() the region to a fluid first.", field="fluid")
        return -self.rho * self._psi_mean

    # ---- the projection's hook -----------------------------------------------------------------
    def project(self, phi: np.ndarray, p_padded: np.ndarray, adt: float) -> None:
        """Given the substep's ``phi_0`` (interior, solved without the sink; changed in place) and the
        pressure before its update, set ``Q`` from the wall law and add ``(Q / adt) psi`` to ``phi``."""
        psi = self._psi
        assert psi is not None
        buf = self._buf
        np.take(phi.reshape(-1), self._cells, out=buf)
        a = float(buf.sum())
        np.take(p_padded.reshape(-1), self._p_cells, out=buf)
        a = self.rho * (a + float(buf.sum())) / self._n
        b = self.rho * self._psi_mean / adt
        q = (a - self.p_ref - self.volume_m3 / self.C) / (adt / self.C + self.R - b)
        np.multiply(psi, q / adt, out=self._work)  # no allocation in the step
        phi += self._work
        self.volume_m3 += adt * q
        self.flow_m3_per_s = q

    # ---- checkpoints ---------------------------------------------------------------------------
    def state(self) -> dict[str, float]:
        return {"volume_m3": self.volume_m3, "flow_m3_per_s": self.flow_m3_per_s}

    def restore(self, st: dict[str, float]) -> None:
        try:
            v, q = (float(st[k]) for k in ("volume_m3", "flow_m3_per_s"))
        except (KeyError, TypeError, ValueError):
            raise InputError("The compliant region's state needs volume_m3 and flow_m3_per_s.",
                             field="state") from None
        if not (math.isfinite(v) and math.isfinite(q)):
            raise InputError("The compliant region's state is not finite.", field="state")
        self.volume_m3, self.flow_m3_per_s = v, q


__all__ = ["CompliantRegion"]
