"""Pressure plugs: the 0D ends of the 3D left heart (pulmonary-vein inlets, descending-aorta outlet).

Model (DESIGN.md "3D boundary conditions"). The box has one open face at ``p = 0``; the heart's
inlets and outlet are short rigid tube segments ("plugs") in which a body force along the tube
axis ``a`` holds a prescribed pressure jump between the two ends of the segment, plus an optional
linear (Darcy) resistance. In a plug of length ``L`` centred at ``c``, with the axial coordinate
``s = (x - c) . a`` in ``[-L/2, L/2]`` and radial distance below ``radius``, the acceleration added
to the momentum equation is::

    f(x) = w(s) [ -(J / (rho L)) a  -  sigma u(x) ],       sigma = R A / (rho L)

``J`` the jump (Pa), ``R`` the plug resistance (Pa s/m^3), ``A`` the plug's discrete cross-section
(m^2), ``w(s)`` the overlap of ``[s - h/2, s + h/2]`` with ``[-L/2, L/2]`` divided by ``h`` (``h =
sum_c |a_c| h_c``, one cell along the axis), a trapezoid whose samples on any lattice of spacing
``h`` sum to exactly ``L / h``: for an axis-aligned plug the discrete line integral of ``w`` is ``L``
whatever the grid offset, so the jump is exact.

Sign (derivation). Steady, ``rho (u.grad) u`` and viscosity negligible in the plug:
``grad p = rho f``, so ``dp/ds = -J/L w(s) - rho sigma w u_s`` and, integrated over the plug
(mean pressure over the section, ``Q`` the flux along ``+a``)::

    p(upstream end, -a side) - p(downstream end, +a side) = J + R Q

A positive ``J`` means the pressure at the ``-a`` end is higher than at the ``+a`` end by ``J``
(the force points along ``-a``: it holds back the fluid that the upstream pressure pushes along
``+a``). ``R Q`` is the resistive drop along the flow. The tube's own wall friction adds to it.

Ends (explicit, lagged coupling). :class:`OutletEnd` (axis along the flow, out of the aorta) holds
``p_upstream - p_outside = p_WK(Q)`` with ``J = p_WK``; :class:`InletEnd` (axis into the atrium)
holds ``p_outside + rise = p_LA side`` with ``rise = p_reservoir - R_v Q`` (flow into the atrium
positive), i.e. ``J = -rise``. After each fluid step (post-step hook) the end measures ``Q`` of
the step just taken (:meth:`PressurePlug.flux`: the plug-weighted volume mean of ``u . a`` times
``A``; for a discretely divergence-free field in an impermeable tube the flux through every
section, exactly for an axis-aligned plug; a staircase of faces through the mid section was tried
and dropped: for oblique vein plugs its jagged rim gave a uniform field's flux 20-33 % wrong at 3-6
cells per radius, against 0.3-1.7 % for the volume mean), advances its 0D model over that step with
``Q`` held constant and sets ``J`` for the NEXT step (held constant over its three RK3 substeps).

:class:`Windkessel`: ``C dp_C/dt = Q - (p_C - p_distal) / R_d``, ``p = p_C + R_p Q``; for ``Q`` constant
over ``dt``, exactly ``p_C <- p_inf + (p_C - p_inf) exp(-dt / (R_d C))``, ``p_inf = p_distal + R_d Q``
(unconditionally stable). Defaults: the 0D model's systemic values (solver.circulation.parameters:
``Zc = 0.07`` mmHg s/mL, ``C = 1.55`` mL/mmHg, ``R = 1.22`` mmHg s/mL; ``R_d C = 1.89`` s) and a start
at 80 mmHg (diastolic).

Stability of the lagged coupling (a column of fluid of inertance ``L_f = rho l / A`` between the
ends, e.g. the whole tube). The jump set after step ``n`` is ``R_0 Q_n`` plus terms that do not
depend on ``Q_n`` within the step (``R_0 = R_p`` of the Windkessel plus ``R_v`` of a reservoir,
summed over the ends the column sees), so ``L_f (Q_{n+1} - Q_n) / dt = ... - R_0 Q_n``: the
amplification factor is ``1 - dt R_0 / L_f`` (the compliance pressure, exact exponential, is a
slower second mode): stable for ``dt R_0 / L_f < 2``, oscillating (sign flip each step) above 1.
Heart scale: the aorta alone (``L_f >= rho 0.1 m / 3.1e-4 m^2 = 3.4e5 Pa s^2/m^3``) with ``R_p =
9.3e6`` gives ``dt < 0.07 s``, a 12 mm vein tube (``1.1e5``) with a quarter of the 0D venous
resistance each (``4 x 1.6e6``) ``dt < 0.035 s``: not binding for the fluid's steps (a stiff
structure in the loop, e.g. a closed atrium's wall, is not covered by this estimate). Measured in
``tests/solver/coupling/test_ends.py`` (uniform flow in a periodic-in-x/y box, both z faces open, a
reservoir inlet plug and a Windkessel outlet plug): the fluid's ``Q_n`` follow the two-variable
linear map ``(Q, p_C)`` to 1e-9 with explicit viscosity, bounded and decaying at ``dt R_0 / L_f =
1.9``, growing at 2.1. With a velocity inlet (``Q`` prescribed) the outlet is stable for any ``dt``:
the upstream pressure equals the analytic Windkessel response one step late to 1e-9, ``(R_p + R_d)
Q0`` after 20 ``R_d C``. With Crank-Nicolson the solver's pressure update ``p += phi - beta L phi``
puts a uniform offset of 1.25e-5 J (``nu = 3e-6``, ``dt = 1e-3``, 2 mm cells) on the pressure next
to the open face, and the map agreement is 3.4e-6 relative: the fluid solver's, not the plug's.

The plug resistance uses the velocity at the plug's points recorded after the last completed step
(:meth:`PressurePlug.attach` registers the recording hook), so the steady state does not depend on
``dt`` (with the RK3 stage's predictor velocity it did: 13 % apart between dt = 1e-3 and 5e-3 s in
the walled duct); in uniform flow ``u_{n+1} = (1 - sigma dt) u_n``: the hook raises
:class:`SolverDiverged` if ``sigma dt > 2``. Measured: the static jump in a closed duct (walls) is
held to round-off with explicit viscosity, 1.3e-7 relative with Crank-Nicolson (a decaying 2e-6 m/s
transient of the factorised solve); the flow of an open frictionless column is ``-J / R`` to 4e-9;
in a walled 8 x 8 square duct with open ends ``-J / R_duct`` within +6 % of the analytic duct
(its O(h^2) wall error), and with ``R = R_duct`` 8.5 % below ``-J / (R + R_duct)``: the plug's
drag flattens the profile inside it (Brinkman layer ``sqrt(nu / sigma)`` below the duct size),
adding wall friction. Choose ``sigma`` small against ``nu / a^2`` (long plugs) where that matters.

Not the paper's: the paper (AFiD) drives its inflow by prescribed velocity; the plugs are ours.
A plug must not straddle a periodic seam of the box (its points are not wrapped).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from solver.circulation.parameters import MMHG_PA, ModelParams
from solver.errors import InputError, SolverDiverged
from solver.grid.box import COMPONENTS, Box

if TYPE_CHECKING:
    from solver.fluid.solver import FluidSolver, Substep

#: mmHg s/mL -> Pa s/m^3 and mL/mmHg -> m^3/Pa.
MMHG_S_PER_ML = MMHG_PA * 1e6
ML_PER_MMHG = 1e-6 / MMHG_PA
_P = ModelParams()
#: The 0D model's systemic Windkessel (solver.circulation.parameters), SI.
R_PROXIMAL_PA_S_PER_M3 = _P.characteristic_impedance_mmHg_s_per_mL * MMHG_S_PER_ML
COMPLIANCE_M3_PER_PA = _P.arterial_compliance_mL_per_mmHg * ML_PER_MMHG
R_DISTAL_PA_S_PER_M3 = _P.systemic_resistance_mmHg_s_per_mL * MMHG_S_PER_ML
#: The 0D model's pulmonary venous resistance (all four veins together), SI.
R_PULMONARY_VENOUS_PA_S_PER_M3 = _P.pulmonary_venous_resistance_mmHg_s_per_mL * MMHG_S_PER_ML
DIASTOLIC_PA = 80.0 * MMHG_PA
#: Largest ``alpha_k dt sigma`` of the explicit plug resistance in a substep (forward Euler bound).
SIGMA_DT_LIMIT = 2.0


def _finite(name: str, v: Any) -> float:
    number = isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)
    if not number or not math.isfinite(v):
        raise InputError(f"{name} must be a finite number.", field=name)
    return float(v)


def _positive(name: str, v: Any) -> float:
    x = _finite(name, v)
    if not x > 0.0:
        raise InputError(f"{name} must be > 0.", field=name)
    return x


def _nonnegative(name: str, v: Any) -> float:
    x = _finite(name, v)
    if x < 0.0:
        raise InputError(f"{name} must be >= 0.", field=name)
    return x


def _vector(name: str, v: Any) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be three finite numbers.", field=name) from None
    if a.shape != (3,) or not np.isfinite(a).all():
        raise InputError(f"{name} must be three finite numbers.", field=name)
    return a


# ---------------------------------------------------------------------------------------------------
# 0D models


class Windkessel:
    """Three-element Windkessel: proximal resistance, compliance, distal resistance to ``p_distal``.

    ``advance(dt_s, Q)`` integrates the compliance pressure exactly for ``Q`` constant over ``dt`` and
    returns the inlet pressure ``p_C + R_p Q`` (Pa); ``pressure(Q)`` gives it without advancing.
    """

    def __init__(self, R_proximal_Pa_s_per_m3: float = R_PROXIMAL_PA_S_PER_M3,
                 compliance_m3_per_Pa: float = COMPLIANCE_M3_PER_PA,
                 R_distal_Pa_s_per_m3: float = R_DISTAL_PA_S_PER_M3, p_distal_Pa: float = 0.0,
                 p0_Pa: float = DIASTOLIC_PA):
        self.R_p = _nonnegative("R_proximal_Pa_s_per_m3", R_proximal_Pa_s_per_m3)
        self.C = _positive("compliance_m3_per_Pa", compliance_m3_per_Pa)
        self.R_d = _positive("R_distal_Pa_s_per_m3", R_distal_Pa_s_per_m3)
        self.p_distal = _finite("p_distal_Pa", p_distal_Pa)
        self.p_C = _finite("p0_Pa", p0_Pa)

    @property
    def time_constant_s(self) -> float:
        return self.R_d * self.C

    def pressure(self, Q_m3_per_s: float) -> float:
        """Inlet pressure ``p_C + R_p Q`` now (Pa)."""
        return self.p_C + self.R_p * Q_m3_per_s

    def advance(self, dt_s: float, Q_m3_per_s: float) -> float:
        """Advance ``p_C`` over ``dt_s`` with the inflow ``Q`` held constant; return ``p_C + R_p Q``."""
        dt = _nonnegative("dt_s", dt_s)
        Q = _finite("Q_m3_per_s", Q_m3_per_s)
        p_inf = self.p_distal + self.R_d * Q
        self.p_C = p_inf + (self.p_C - p_inf) * math.exp(-dt / (self.R_d * self.C))
        return self.p_C + self.R_p * Q

    def state(self) -> dict[str, float]:
        return {"p_C_Pa": self.p_C}

    def restore(self, state: dict[str, float]) -> None:
        self.p_C = _finite("p_C_Pa", state.get("p_C_Pa") if isinstance(state, dict) else None)


class VenousReservoir:
    """A pressure source behind a resistance: the pressure at the inlet is ``p - R Q`` (``Q`` into
    the atrium positive). ``R`` per vein: the 0D value :data:`R_PULMONARY_VENOUS_PA_S_PER_M3` lumps
    the four veins in parallel (each vein ``4 R`` for an equal share)."""

    def __init__(self, p_Pa: float, R_Pa_s_per_m3: float):
        self.p = _finite("p_Pa", p_Pa)
        self.R = _nonnegative("R_Pa_s_per_m3", R_Pa_s_per_m3)

    def pressure(self, Q_m3_per_s: float) -> float:
        return self.p - self.R * _finite("Q_m3_per_s", Q_m3_per_s)

    def state(self) -> dict[str, float]:
        return {"p_Pa": self.p}

    def restore(self, state: dict[str, float]) -> None:
        self.p = _finite("p_Pa", state.get("p_Pa") if isinstance(state, dict) else None)


# ---------------------------------------------------------------------------------------------------
# the plug


def _overlap_weight(s: np.ndarray, half_length: float, h: float) -> np.ndarray:
    """Length of ``[s - h/2, s + h/2]`` inside ``[-L/2, L/2]``, divided by ``h``."""
    inside = np.minimum(s + 0.5 * h, half_length) - np.maximum(s - 0.5 * h, -half_length)
    return np.clip(inside, 0.0, None) / h


class PressurePlug:
    """Body-force segment of a tube holding a pressure jump (see the module docstring for the sign).

    Parameters
    ----------
    box : the fluid's :class:`~solver.grid.box.Box`.
    centre_m : centre of the plug (m); axis : direction of the tube (normalised here).
    radius_m, length_m : the cylinder (the tube's lumen radius; the length at least one cell along
        the axis). fluid_density : kg/m^3 (the solver's pressure is kinematic, ``p / rho``).

    ``set_jump(J, R)``; as a forcing ``fluid.add_forcing(plug)``; ``flux(fluid)`` the flux along ``+a``
    (m^3/s) through the mid section. Attributes: ``area_m2`` (the discrete cross-section ``A``),
    ``jump_Pa``, ``resistance_Pa_s_per_m3``, ``sigma_per_s``.
    """

    def __init__(self, box: Box, centre_m: Sequence[float], axis: Sequence[float], radius_m: float,
                 length_m: float, fluid_density: float):
        if not isinstance(box, Box):
            raise InputError("box must be a solver.grid.Box.", field="box")
        c = _vector("centre_m", centre_m)
        a = _vector("axis", axis)
        na = float(np.linalg.norm(a))
        if not na > 0.0:
            raise InputError("axis must be a non-zero vector.", field="axis")
        a = a / na
        R = _positive("radius_m", radius_m)
        L = _positive("length_m", length_m)
        self.rho = _positive("fluid_density", fluid_density)
        hs = np.asarray(box.spacing)
        h = float(np.abs(a) @ hs)
        if L < h * (1.0 - 1e-12):
            raise InputError(f"length_m ({L:.3g} m) must be at least one cell along the axis ({h:.3g} m).",
                             field="length_m")
        self.box, self.centre, self.axis, self.radius, self.length = box, c, a, R, L
        self._h_ramp = h
        reach = 0.5 * L + h + R
        lo_x, hi_x = c - reach, c + reach
        n = box.cells
        # per component: flat indices into the padded arrays, weights w(s), interior indices 1..n
        self._idx: list[np.ndarray] = []
        self._wgt: list[np.ndarray] = []
        volume = np.zeros(3)
        for comp, name in enumerate(COMPONENTS):
            axes = []
            for ax in range(3):
                x = box.padded_coordinates(name, ax)
                sel = np.arange(1, n[ax] + 1)
                sel = sel[(x[sel] >= lo_x[ax]) & (x[sel] <= hi_x[ax])]
                axes.append((sel, x[sel]))
            I, J, K = np.meshgrid(axes[0][0], axes[1][0], axes[2][0], indexing="ij")
            X = np.stack(np.meshgrid(axes[0][1], axes[1][1], axes[2][1], indexing="ij"), axis=-1)
            d = X - c
            s = d @ a
            rperp = np.linalg.norm(d - s[..., None] * a, axis=-1)
            w = _overlap_weight(s, 0.5 * L, h) * (rperp <= R)
            keep = w > 0.0
            flat = np.ravel_multi_index((I[keep], J[keep], K[keep]), box.padded_shape)
            self._idx.append(flat.astype(np.int64))
            self._wgt.append(w[keep])
            volume[comp] = float(w[keep].sum()) * box.cell_volume
        if sum(len(i) for i in self._idx) == 0:
            raise InputError("The plug holds no grid point (outside the box or thinner than a cell).",
                             field="radius_m")
        #: discrete cross-section: the plug's sampled volume along the axis, per unit length
        self.area_m2 = float((a * a) @ volume) / L
        if not self.area_m2 > 0.0:
            raise InputError("The plug holds no grid point along its axis.", field="radius_m")
        self._buf = [np.empty(len(i)) for i in self._idx]
        self._ubuf = [np.empty(len(i)) for i in self._idx]
        self._uprev = [np.zeros(len(i)) for i in self._idx]
        self._recorded = False
        self._fbuf = [np.empty(len(i)) for i in self._idx]
        # flux: the w-weighted mean of each component over its points, times a_c and one area A
        self._fwts = [self._wgt[c] * (self.axis[c] * self.area_m2 / self._wgt[c].sum()) if len(self._idx[c])
                      else self._wgt[c] for c in range(3)]
        self.jump_Pa = 0.0
        self.resistance_Pa_s_per_m3 = 0.0
        self.sigma_per_s = 0.0
        self._g = 0.0

    # ---- parameters ---------------------------------------------------------------------------
    def set_jump(self, jump_Pa: float, resistance_Pa_s_per_m3: float = 0.0) -> None:
        """``jump_Pa``: ``p(-axis end) - p(+axis end)`` held at zero flux; ``resistance``: the extra
        drop ``R Q`` along the flow (``sigma = R A / (rho L)``)."""
        self.jump_Pa = _finite("jump_Pa", jump_Pa)
        self.resistance_Pa_s_per_m3 = _nonnegative("resistance_Pa_s_per_m3", resistance_Pa_s_per_m3)
        self._g = -self.jump_Pa / (self.rho * self.length)
        self.sigma_per_s = self.resistance_Pa_s_per_m3 * self.area_m2 / (self.rho * self.length)

    # ---- forcing ------------------------------------------------------------------------------
    def attach(self, fluid: FluidSolver) -> None:
        """Register the plug as a forcing and the post-step hook that records the velocity at its
        points (the resistance uses the velocity of the last completed step)."""
        if fluid.box != self.box:
            raise InputError("The plug was built on another box than the fluid's.", field="box")
        fluid.add_forcing(self)
        fluid.add_post_step(self.record)
        self.record(fluid, fluid.step_count - 1, fluid.time_s, 0.0)

    def record(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        """Post-step hook: keep the velocity at the plug's points for the next step's resistance;
        raise :class:`SolverDiverged` if ``sigma dt`` exceeded the lagged drag's bound 2."""
        if self.sigma_per_s * dt_s > SIGMA_DT_LIMIT:
            raise SolverDiverged(f"The plug resistance is lagged one step: sigma dt = "
                                 f"{self.sigma_per_s * dt_s:.3g} > {SIGMA_DT_LIMIT}; shorten the step or "
                                 "lower the resistance.", step=step, time_s=time_s, cause="plug_resistance")
        pad = fluid.padded
        for comp, name in enumerate(COMPONENTS):
            if len(self._idx[comp]):
                np.take(pad[name].reshape(-1), self._idx[comp], out=self._uprev[comp])
        self._recorded = True

    def __call__(self, stage: Substep) -> None:
        """Add ``w (g a - sigma u_n)`` at the plug's points of ``stage.fx/fy/fz`` (``u_n`` the velocity
        recorded after the last step; without :meth:`attach` the resistance is not applied)."""
        sigma = self.sigma_per_s if self._recorded else 0.0
        forces = (stage.fx, stage.fy, stage.fz)
        for comp in range(3):
            idx = self._idx[comp]
            ga = self._g * self.axis[comp]
            if len(idx) == 0 or (ga == 0.0 and sigma == 0.0):
                continue
            f = forces[comp].reshape(-1)
            buf, w, ub = self._buf[comp], self._wgt[comp], self._ubuf[comp]
            np.take(f, idx, out=buf)
            np.multiply(self._uprev[comp], -sigma, out=ub)
            ub += ga
            ub *= w
            buf += ub
            np.put(f, idx, buf)

    # ---- measurement --------------------------------------------------------------------------
    def flux(self, fluid: FluidSolver) -> float:
        """Volume flux (m^3/s) along ``+axis``: ``A sum_c a_c <u_c>``, ``<u_c>`` the ``w``-weighted mean
        of component c over its points in the plug, ``A`` = :attr:`area_m2`. For a divergence-free
        field in an impermeable tube (no flow out through the cylinder's side) this is the flux through
        every cross-section (each section's flux weighted by ``w``, whose samples sum to ``L / h``):
        exact on the grid for an axis-aligned plug; for an oblique plug a uniform field's flux errs
        like ``area_m2`` (measured 0.3-1.7 % for the vein plugs at 3-12 cells per radius)."""
        pad = fluid.padded
        q = 0.0
        for comp, name in enumerate(COMPONENTS):
            idx = self._idx[comp]
            if len(idx):
                buf = self._fbuf[comp]
                np.take(pad[name].reshape(-1), idx, out=buf)
                q += float(buf @ self._fwts[comp])
        return q


# ---------------------------------------------------------------------------------------------------
# ends


class _End:
    plug: PressurePlug

    def __init__(self) -> None:
        self.history: dict[str, list[float]] = {"t_s": [], "Q_m3_per_s": [], "p_Pa": [], "jump_Pa": []}

    def _pressure(self, dt_s: float, Q: float) -> float:
        raise NotImplementedError

    def _jump(self, p: float) -> float:
        raise NotImplementedError

    def _initial(self, Q: float) -> float:
        raise NotImplementedError

    def attach(self, fluid: FluidSolver, add_forcing: bool = True) -> None:
        """Register the plug (:meth:`PressurePlug.attach`, unless ``add_forcing`` is False: then attach
        it yourself) and this end's post-step hook; the first jump comes from the 0D state and the flux
        now."""
        from solver.fluid.solver import FluidSolver

        if not isinstance(fluid, FluidSolver):
            raise InputError("fluid must be a FluidSolver.", field="fluid")
        if fluid.box != self.plug.box:
            raise InputError("The plug was built on another box than the fluid's.", field="plug")
        if add_forcing:
            self.plug.attach(fluid)
        Q = self.plug.flux(fluid)
        p = self._initial(Q)
        self.plug.set_jump(self._jump(p), self.plug.resistance_Pa_s_per_m3)
        fluid.add_post_step(self.post_step)

    def post_step(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        """Measure ``Q`` of the step just taken, advance the 0D model over it, set the next jump."""
        Q = self.plug.flux(fluid)
        p = self._pressure(dt_s, Q)
        J = self._jump(p)
        self.plug.set_jump(J, self.plug.resistance_Pa_s_per_m3)
        h = self.history
        h["t_s"].append(time_s)
        h["Q_m3_per_s"].append(Q)
        h["p_Pa"].append(p)
        h["jump_Pa"].append(J)


class OutletEnd(_End):
    """The aortic outlet: ``plug`` (axis along the flow, out of the aorta) holds ``p_upstream -
    p_outside = p_WK(Q)``: ``J = windkessel.advance(dt, Q)`` after each step (lagged one step)."""

    def __init__(self, plug: PressurePlug, windkessel: Windkessel):
        if not isinstance(plug, PressurePlug):
            raise InputError("plug must be a PressurePlug.", field="plug")
        if not isinstance(windkessel, Windkessel):
            raise InputError("windkessel must be a Windkessel.", field="windkessel")
        super().__init__()
        self.plug, self.windkessel = plug, windkessel

    def _initial(self, Q: float) -> float:
        return self.windkessel.pressure(Q)

    def _pressure(self, dt_s: float, Q: float) -> float:
        return self.windkessel.advance(dt_s, Q)

    def _jump(self, p: float) -> float:
        return p

    def state(self) -> dict[str, float]:
        return {**self.windkessel.state(), "jump_Pa": self.plug.jump_Pa}

    def restore(self, state: dict[str, float]) -> None:
        self.windkessel.restore(state)
        self.plug.set_jump(_finite("jump_Pa", state.get("jump_Pa")), self.plug.resistance_Pa_s_per_m3)


class InletEnd(_End):
    """A pulmonary-vein inlet: ``plug`` (axis into the atrium) raises the pressure from the outside to
    the atrial side by ``p_reservoir - R Q`` (``Q`` into the atrium positive): ``J = -(p - R Q)``."""

    def __init__(self, plug: PressurePlug, reservoir: VenousReservoir):
        if not isinstance(plug, PressurePlug):
            raise InputError("plug must be a PressurePlug.", field="plug")
        if not isinstance(reservoir, VenousReservoir):
            raise InputError("reservoir must be a VenousReservoir.", field="reservoir")
        super().__init__()
        self.plug, self.reservoir = plug, reservoir

    def _initial(self, Q: float) -> float:
        return self.reservoir.pressure(Q)

    def _pressure(self, dt_s: float, Q: float) -> float:
        return self.reservoir.pressure(Q)

    def _jump(self, p: float) -> float:
        return -p

    def state(self) -> dict[str, float]:
        return {**self.reservoir.state(), "jump_Pa": self.plug.jump_Pa}

    def restore(self, state: dict[str, float]) -> None:
        self.reservoir.restore(state)
        self.plug.set_jump(_finite("jump_Pa", state.get("jump_Pa")), self.plug.resistance_Pa_s_per_m3)


__all__ = ["COMPLIANCE_M3_PER_PA", "InletEnd", "OutletEnd", "PressurePlug", "R_DISTAL_PA_S_PER_M3",
           "R_PROXIMAL_PA_S_PER_M3", "R_PULMONARY_VENOUS_PA_S_PER_M3", "VenousReservoir", "Windkessel"]
