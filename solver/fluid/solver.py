"""The incompressible Navier-Stokes solver object: state, work arrays, hooks and the time loop.

See :mod:`solver.fluid` for the public API and an example, :mod:`solver.fluid.kernels` for the
discrete equations of a substep.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, cast

import numba
import numpy as np

from solver.errors import InputError, SolverDiverged
from solver.fluid import boundaries as bfill
from solver.fluid import kernels as K
from solver.fluid.parameters import ADVECTION_COEFFICIENTS, FluidParameters, TimeStepping
from solver.fluid.poisson import make_poisson
from solver.grid.boundary import OPEN, PERIODIC, VELOCITY, Profile
from solver.grid.box import AXES, COMPONENTS, FACES, Box
from solver.operators.stencils import upwind_tables
from solver.operators.tridiagonal import factor_line, solve_lines

if TYPE_CHECKING:
    from solver.fluid.compliance import CompliantRegion


@dataclass
class Substep:
    """What a forcing callback sees in each RK3 substep.

    ``u, v, w`` are the padded predicted velocity arrays, boundary-filled, before the projection;
    ``fx, fy, fz`` padded force arrays (acceleration, m/s^2, at the same staggered locations), zeroed
    before each group of callbacks runs. ``when`` says which group:

    - ``"predictor"`` (the default of :meth:`FluidSolver.add_forcing`): ``u`` is the explicit
      predictor (with Crank-Nicolson: before the implicit viscous solve). The solver then adds
      ``dt_substep_s * f`` on cells 1..n (explicit viscous) or puts it into the right-hand side of
      the implicit solve (Crank-Nicolson), and projects.
    - ``"after_viscous"``: ``u`` is the velocity after the substep's viscous update (with
      Crank-Nicolson: after the implicit solve; explicit: the same predictor the first group saw,
      with that group's force added), so ``u* = u + dt_substep_s * f`` exactly; the solver adds
      ``dt_substep_s * f`` on cells 1..n as a velocity increment, refills the ghosts and projects.
      Direct forcing ``f = (U - u) / dt_substep_s`` sets ``u* = U`` to round-off.

    Use ``box.padded_coordinates`` for positions. ``time_s`` is the time at the start of the substep,
    ``time_end_s`` the time the substep reaches (``time_s + dt_substep_s``).
    """

    step: int
    substep: int
    time_s: float
    dt_substep_s: float
    time_end_s: float
    u: np.ndarray
    v: np.ndarray
    w: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    fz: np.ndarray
    box: Box
    when: str = "predictor"
    #: True while ``fx, fy, fz`` are zero everywhere: set for the first forcing of each group (the
    #: arrays were zeroed, or kept zero by the sparse path), False once a forcing has run. A forcing
    #: may then skip reading them (the immersed boundary's first sweep does).
    forces_zero: bool = False


@dataclass(frozen=True)
class FluidDiagnostics:
    """Diagnostics of the current state.

    kinetic_energy is ``1/2 sum over faces of u^2 * cell volume`` (kinematic: m^5/s^2; times density
    for joules), faces 1..n of each direction; cfl uses the last step; max_divergence in 1/s.
    """

    step: int
    time_s: float
    dt_s: float
    max_divergence: float
    kinetic_energy: float
    cfl: float
    max_velocity: float


class FaceVelocity:
    """Prescribed velocity of one face: padded value planes per component, writable in place.

    ``values[c]`` for component c (0 = u, 1 = v, 2 = w) has the padded plane shape of the face;
    ``coordinates(c)`` gives the matching 2D coordinate arrays of the two tangential axes.
    """

    def __init__(self, box: Box, axis: int, side: int, values: tuple[np.ndarray, np.ndarray, np.ndarray]):
        self.box, self.axis, self.side, self.values = box, axis, side, values

    @property
    def u(self) -> np.ndarray:
        return self.values[0]

    @property
    def v(self) -> np.ndarray:
        return self.values[1]

    @property
    def w(self) -> np.ndarray:
        return self.values[2]

    def coordinates(self, component: int) -> tuple[np.ndarray, np.ndarray]:
        b1, b2 = (b for b in range(3) if b != self.axis)
        name = COMPONENTS[component]
        a = self.box.padded_coordinates(name, b1)
        b = self.box.padded_coordinates(name, b2)
        A, B = np.meshgrid(a, b, indexing="ij")
        return A, B

    def set(self, component: int, profile: Profile | np.ndarray) -> None:
        """Evaluate ``profile`` (number, callable f(a, b), or array of the plane shape) into the plane."""
        target = self.values[component]
        if callable(profile):
            target[...] = np.broadcast_to(profile(*self.coordinates(component)), target.shape)
        else:
            target[...] = profile


Forcing = Callable[[Substep], None]


class SparseForcing(Protocol):
    """A forcing that writes ``f`` only at points it knows (see :meth:`FluidSolver.add_forcing`)."""

    sparse: bool

    def __call__(self, stage: Substep) -> None: ...

    def apply_sparse(self, stage: Substep, tu: np.ndarray, tv: np.ndarray, tw: np.ndarray,
                     scale: float) -> None: ...
BoundaryUpdate = Callable[["FluidSolver", float], None]
PostStep = Callable[["FluidSolver", int, float, float], None]
FORCING_STAGES = ("predictor", "after_viscous")


class FluidSolver:
    """Incompressible Navier-Stokes on a staggered box: RK3 fractional step with direct Poisson solve.

    Parameters
    ----------
    box : the grid and its boundary conditions.
    fluid : viscosity (or Reynolds number) and density.
    stepping : time-stepping choices (scheme, viscous treatment, advection scheme, CFL, caps,
        divergence limits).
    poisson : name in :data:`solver.fluid.poisson.POISSON_SOLVERS`.
    threads : Numba and FFTW threads (None: leave Numba's setting, FFTW 1 thread).
    planner_effort : FFTW planner flag ("FFTW_ESTIMATE" for quick set-up, "FFTW_MEASURE" for speed).
    """

    def __init__(self, box: Box, fluid: FluidParameters, stepping: TimeStepping | None = None,
                 poisson: str = "fftw_tridiagonal", threads: int | None = None,
                 planner_effort: str = "FFTW_MEASURE"):
        self.box = box
        self.fluid = fluid
        self.stepping = stepping or TimeStepping()
        self.threads = min(threads, numba.config.NUMBA_NUM_THREADS) if threads else None  # type: ignore[attr-defined]
        self.nu = fluid.viscosity
        self._implicit = self.stepping.viscous == "crank_nicolson" and self.nu > 0.0
        self._rk = self.stepping.coefficients
        a, c = ADVECTION_COEFFICIENTS[self.stepping.advection]
        self._upwind = (upwind_tables(box.cells, tuple(box.is_periodic(ax) for ax in range(3)), a, c)
                        if (a, c) != (0.0, 0.0) else None)
        shape = box.padded_shape
        self._n = box.cells
        h = box.spacing
        self._rd = (1.0 / h[0], 1.0 / h[1], 1.0 / h[2])
        z = lambda: np.zeros(shape)  # noqa: E731
        self._u, self._v, self._w, self._p, self._phi = z(), z(), z(), z(), z()
        self._h = [z(), z(), z()]
        self._hold = [z(), z(), z()]
        self._d = [z(), z(), z()] if self._implicit else [self._h[0], self._h[1], self._h[2]]
        self._f: list[np.ndarray] | None = None
        self._vel = (self._u, self._v, self._w)
        nplanes = box.cells[0] + 2
        self._sq, self._rate, self._vmax, self._divmax = (np.zeros(nplanes) for _ in range(4))
        # face values of velocity faces
        self._faces: dict[tuple[int, int], FaceVelocity] = {}
        for axis in range(3):
            plane_shape = tuple(s for b, s in enumerate(shape) if b != axis)
            for side in (0, 1):
                bc = box.face(axis, side)
                if bc.kind != VELOCITY:
                    continue
                vals = (np.zeros(plane_shape), np.zeros(plane_shape), np.zeros(plane_shape))
                fv = FaceVelocity(box, axis, side, vals)
                for c, prof in enumerate(bc.components(axis)):  # type: ignore[union-attr]
                    fv.set(c, prof)
                self._faces[(axis, side)] = fv
        values = {key: fv.values for key, fv in self._faces.items()}
        self._fill_predicted = bfill.velocity_ops(box, self._vel, values, after_projection=False)
        self._fill_corrected = bfill.velocity_ops(box, self._vel, values, after_projection=True)
        self._fill_p = bfill.pressure_ops(box, self._p)
        self._fill_phi = bfill.pressure_ops(box, self._phi)
        kinds = tuple(box.pressure_kind(a) for a in range(3))
        self.poisson = make_poisson(poisson, box.cells, h, kinds, threads=self.threads or 1,
                                    planner_effort=planner_effort)
        self._lines = self._helmholtz_lines() if self._implicit else []
        self._bc_delta = self._boundary_delta_rows()
        self._lines_dt = -1.0
        self._forcings: list[Forcing] = []
        self._forcings_after: list[Forcing] = []
        self._bc_updates: list[BoundaryUpdate] = []
        self._post_steps: list[PostStep] = []
        self._sinks: list[CompliantRegion] = []
        self.time_s = 0.0
        self.step_count = 0
        self.dt_s = 0.0
        self._stats_valid = False

    # ---- public state -----------------------------------------------------------------------
    def _view(self, a: np.ndarray, name: str) -> np.ndarray:
        nx, ny, nz = self._n
        lo = [1, 1, 1]
        if name in COMPONENTS:
            lo[COMPONENTS.index(name)] = 0
        v = a[lo[0]:nx + 1, lo[1]:ny + 1, lo[2]:nz + 1]
        v.flags.writeable = False
        return v

    @property
    def u(self) -> np.ndarray:
        """x-velocity at the x-faces, shape (nx+1, ny, nz), read-only view; positions box.coordinates('u')."""
        return self._view(self._u, "u")

    @property
    def v(self) -> np.ndarray:
        """y-velocity at the y-faces, shape (nx, ny+1, nz)."""
        return self._view(self._v, "v")

    @property
    def w(self) -> np.ndarray:
        """z-velocity at the z-faces, shape (nx, ny, nz+1)."""
        return self._view(self._w, "w")

    @property
    def p(self) -> np.ndarray:
        """Kinematic pressure p/rho (m^2/s^2) at cell centres, shape (nx, ny, nz); times density for Pa."""
        return self._view(self._p, "p")

    @property
    def padded(self) -> dict[str, np.ndarray]:
        """The padded arrays themselves (u, v, w, p), for callbacks that need ghosts. Do not rebind."""
        return {"u": self._u, "v": self._v, "w": self._w, "p": self._p}

    # ---- set-up -----------------------------------------------------------------------------
    def set_velocity(self, u=None, v=None, w=None, project: bool = True) -> None:
        """Set the velocity from arrays (shapes of ``.u``, ``.v``, ``.w``) or callables ``f(X, Y, Z)``
        evaluated on the staggered positions; None leaves a component at zero. ``project`` makes the
        field discretely divergence-free (and resets the pressure to 0). Boundary faces that carry a
        prescribed velocity keep it."""
        nx, ny, nz = self._n
        for c, (name, val) in enumerate(zip(COMPONENTS, (u, v, w), strict=True)):
            a = self._vel[c]
            a[...] = 0.0
            if val is None:
                continue
            lo = [1, 1, 1]
            lo[c] = 0
            target = a[lo[0]:nx + 1, lo[1]:ny + 1, lo[2]:nz + 1]
            if callable(val):
                X, Y, Z = np.meshgrid(*self.box.coordinates(name), indexing="ij")
                target[...] = np.broadcast_to(val(X, Y, Z), target.shape)
            else:
                arr = np.asarray(val, dtype=float)
                if arr.shape != target.shape:
                    raise InputError(f"{name} must have shape {target.shape}, got {arr.shape}.", field=name)
                target[...] = arr
        bfill.apply(self._fill_corrected)
        if project:
            self._project(1.0, 0.0, sinks=False)  # an initial field: the volume sinks' state untouched
            self._p[...] = 0.0
        self._update_stats()

    def add_forcing(self, forcing: Forcing, when: str = "predictor") -> None:
        """Register ``forcing(stage: Substep) -> None``, called every substep (see :class:`Substep`).

        ``when="predictor"`` (default): called on the explicit predictor; with Crank-Nicolson the
        force enters the right-hand side of the implicit viscous solve. ``when="after_viscous"``:
        called on the velocity after the substep's viscous update (implicit or explicit), just before
        the projection; the force is added as the increment ``dt_substep_s * f``, so direct forcing
        can set the velocity at chosen points exactly (before the projection). Both groups may be
        registered; the predictor group runs first, callbacks of a group in registration order, and
        the two groups share the force arrays (zeroed before each group).

        Sparse forcings: a forcing with ``sparse = True`` and a method
        ``apply_sparse(stage, tu, tv, tw, scale)`` writes ``f`` only at points it knows and leaves
        ``f`` zero everywhere after ``apply_sparse``, which adds ``scale * f`` to ``tu, tv, tw`` on
        cells 1..n at those points (the velocity, or the implicit solve's right-hand side) and zeroes
        ``f`` there. When every forcing of a group is sparse, the solver neither zeroes nor adds the
        full force arrays for that group (``f`` is zero on entry all the same); otherwise it runs the
        dense path for all of them (``apply_sparse`` is not called).
        """
        if when not in FORCING_STAGES:
            raise InputError(f"when must be one of {FORCING_STAGES}, got {when!r}.", field="when")
        if self._f is None:
            shape = self.box.padded_shape
            self._f = [np.zeros(shape), np.zeros(shape), np.zeros(shape)]
            self._f_dirty = False  # f may be non-zero (after a dense group, or an interrupted one)
        (self._forcings if when == "predictor" else self._forcings_after).append(forcing)

    def add_post_step(self, hook: PostStep) -> None:
        """Register ``hook(fluid, step, time_s, dt_s) -> None``, called by :meth:`advance` after every
        full RK3 step (after the divergence checks): ``step`` is the index of the step just taken (the
        ``Substep.step`` its forcing calls saw; ``fluid.step_count == step + 1``), ``time_s`` the time
        it reached (``fluid.time_s``; with a fixed ``dt`` and a ``duration``, exactly the end time on
        the last step) and ``dt_s`` its length. The hook may read the state (``fluid.padded``, ``u``,
        ``p``) and change what the next step uses (forcing bodies, ``face_velocity`` planes); it must
        not rebind arrays."""
        self._post_steps.append(hook)

    def add_volume_sink(self, sink: CompliantRegion) -> None:
        """Register a volume sink coupled implicitly in every projection (a compliant wall:
        :class:`solver.fluid.compliance.CompliantRegion`); it solves its Poisson problem once here.
        The projected velocity then has ``div u = -Q w`` over the sink's cells (:meth:`set_velocity`'s
        projection leaves the sinks alone). Several sinks are coupled one after another, each exactly
        given those before it, not jointly."""
        from solver.fluid.compliance import CompliantRegion

        if not isinstance(sink, CompliantRegion):
            raise InputError("sink must be a CompliantRegion.", field="sink")
        sink.bind(self)
        self._sinks.append(sink)

    def add_boundary_update(self, update: BoundaryUpdate) -> None:
        """Register ``update(fluid, time_s) -> None``, called at the start of every substep's boundary
        fill with the time the substep reaches; it may rewrite ``fluid.face_velocity(face)`` planes."""
        self._bc_updates.append(update)

    def face_velocity(self, face: str) -> FaceVelocity:
        """The prescribed-velocity planes of a wall or inflow face (``"x-"``, ..., ``"z+"``)."""
        if face not in FACES:
            raise InputError(f"Unknown face {face!r}.", field="face")
        key = (AXES.index(face[0]), 0 if face[1] == "-" else 1)
        if key not in self._faces:
            raise InputError(f"Face {face} has no prescribed velocity.", field="face")
        return self._faces[key]

    # ---- numerics ---------------------------------------------------------------------------
    def _helmholtz_lines(self) -> list:
        """One entry per (component, axis): static description + factor storage per substep."""
        lines = []
        for c in range(3):
            for a in range(3):
                n = self._n[a]
                periodic = self.box.face(a, 0).kind == PERIODIC
                if periodic:
                    s, m, ends = 1, n, (0, 0)
                elif c == a:
                    s, m, ends = 1, n - 1, (0, 0)
                else:
                    s, m = 1, n
                    lo, hi = (-1 if self.box.face(a, side).kind == VELOCITY else 1 for side in (0, 1))
                    ends = (lo, hi)
                if m < 1 or (periodic and n == 1):
                    continue
                others = [b for b in range(3) if b != a]
                store = [(np.zeros(m), np.zeros(m), np.zeros(m), [0.0, 0.0]) for _ in range(3)]
                lines.append((c, a, s, m, periodic, ends, others, store))
        return lines

    def _factor_lines(self, dt: float) -> None:
        for (_c, a, _s, m, periodic, ends, _o, store) in self._lines:
            h = self.box.spacing[a]
            for k in range(3):
                beta = self._rk.alpha[k] * dt * self.nu / 2.0
                off = -beta / h ** 2
                b = 1.0 + 2.0 * beta / h ** 2
                cp, inv, z, fr = store[k]
                fac, ratio = factor_line(b + ends[0] * off, b, b + ends[1] * off, off, m, periodic,
                                         cp, inv, z)
                fr[0], fr[1] = fac, ratio
        self._lines_dt = dt

    def _solve_helmholtz(self, k: int, dt: float) -> None:
        if dt != self._lines_dt:
            self._factor_lines(dt)
        for (c, a, s, m, periodic, _e, others, store) in self._lines:
            h = self.box.spacing[a]
            off = -self._rk.alpha[k] * dt * self.nu / 2.0 / h ** 2
            cp, inv, z, fr = store[k]
            n1, n2 = self._n[others[0]], self._n[others[1]]
            solve_lines(self._d[c], a, s, m, cp, inv, off, z, fr[0], fr[1], periodic, 1, n1 + 1, 1, n2 + 1)

    def _boundary_delta_rows(self) -> list:
        """For Crank-Nicolson with time-dependent face values: the row of ``d`` next to each velocity
        face, the coefficient of ``(V_new - V_old) * beta / h^2`` it receives (2 through a ghost, 1 on
        the face), and the new/old value planes."""
        rows: list = []
        if not self._implicit:
            return rows
        for (axis, side), fv in self._faces.items():
            n = self._n[axis]
            for c in range(3):
                if c == axis:
                    row, coef = (1, 1.0) if side == 0 else (n - 1, 1.0)
                else:
                    row, coef = (1, 2.0) if side == 0 else (n, 2.0)
                coef /= self.box.spacing[axis] ** 2
                rows.append((c, bfill._plane(self._d[c], axis, row), coef, fv.values[c],
                             np.zeros_like(fv.values[c])))
        return rows

    def _add_boundary_change(self, adt: float) -> None:
        beta = adt * self.nu / 2.0
        for (_c, row, coef, new, old) in self._bc_delta:
            np.subtract(new, old, out=old)
            old *= beta * coef
            np.add(row, old, out=row)

    def _project(self, adt: float, beta: float, sinks: bool = True) -> None:
        nx, ny, nz = self._n
        rdx, rdy, rdz = self._rd
        K.divergence(self._u, self._v, self._w, self.poisson.rhs, nx, ny, nz, rdx, rdy, rdz, 1.0 / adt)
        sol = self.poisson.solve()
        for sink in self._sinks if sinks else ():
            sink.project(sol, self._p, adt)
        K.copy_to_interior(sol, self._phi)
        bfill.apply(self._fill_phi)
        K.correct(self._u, self._v, self._w, self._p, self._phi, nx, ny, nz, rdx, rdy, rdz, adt, beta)
        bfill.apply(self._fill_corrected)
        bfill.apply(self._fill_p)

    def _step(self, dt: float) -> None:
        nx, ny, nz = self._n
        rdx, rdy, rdz = self._rd
        u, v, w = self._vel
        rk = self._rk
        t0 = self.time_s
        nu_exp = 0.0 if self._implicit else self.nu
        for k in range(3):
            g, zt, al = rk.gamma[k], rk.zeta[k], rk.alpha[k]
            adt = al * dt
            h, ho, d = self._h, self._hold, self._d
            if self._upwind is None:
                K.tendency(u, v, w, h[0], h[1], h[2], nx, ny, nz, rdx, rdy, rdz, nu_exp)
            else:
                K.tendency_upwind(u, v, w, h[0], h[1], h[2], nx, ny, nz, rdx, rdy, rdz, nu_exp,
                                  self._upwind[0], self._upwind[1])
            K.predict(u, v, w, h[0], h[1], h[2], ho[0], ho[1], ho[2], d[0], d[1], d[2], self._p,
                      nx, ny, nz, rdx, rdy, rdz, dt, g, zt, al, self._implicit, self.nu)
            tk = t0 + rk.c[k] * dt
            if self._bc_updates:
                if self._implicit:
                    for (_c, _row, _coef, new, old) in self._bc_delta:
                        np.copyto(old, new)
                for update in self._bc_updates:
                    update(self, tk)
                if self._implicit:
                    self._add_boundary_change(adt)
            if self._forcings:
                # the force sees the explicit predictor; with Crank-Nicolson it enters the right-hand
                # side of the implicit solve (Fadlun et al. 2000), so a steady force has no splitting error
                if self._implicit:
                    K.add_interior(u, v, w, d[0], d[1], d[2], nx, ny, nz)
                    bfill.apply(self._fill_predicted)
                f = self._f
                assert f is not None
                # sparse forcings (all of the group): f is zero on entry, each adds and clears its points
                sparse = all(getattr(fc, "sparse", False) for fc in self._forcings)
                if not sparse or self._f_dirty:
                    for a in f:
                        a.fill(0.0)
                self._f_dirty = True
                stage = Substep(self.step_count, k, t0 + (rk.c[k - 1] if k else 0.0) * dt, adt, tk,
                                u, v, w, f[0], f[1], f[2], self.box)
                stage.forces_zero = True
                for forcing in self._forcings:
                    forcing(stage)
                    stage.forces_zero = False
                if self._implicit:
                    K.add_scaled(u, v, w, d[0], d[1], d[2], -1.0, nx, ny, nz)
                target = (d[0], d[1], d[2]) if self._implicit else (u, v, w)
                if sparse:
                    for forcing in self._forcings:
                        cast(SparseForcing, forcing).apply_sparse(stage, *target, adt)
                    self._f_dirty = False
                else:
                    K.add_scaled(*target, f[0], f[1], f[2], adt, nx, ny, nz)
            if self._implicit:
                self._solve_helmholtz(k, dt)
                K.add_interior(u, v, w, d[0], d[1], d[2], nx, ny, nz)
            bfill.apply(self._fill_predicted)
            if self._forcings_after:
                # the force sees u* after the viscous update and is added as a velocity increment
                f = self._f
                assert f is not None
                sparse = all(getattr(fc, "sparse", False) for fc in self._forcings_after)
                if not sparse or self._f_dirty:
                    for a in f:
                        a.fill(0.0)
                self._f_dirty = True
                stage = Substep(self.step_count, k, t0 + (rk.c[k - 1] if k else 0.0) * dt, adt, tk,
                                u, v, w, f[0], f[1], f[2], self.box, "after_viscous")
                stage.forces_zero = True
                for forcing in self._forcings_after:
                    forcing(stage)
                    stage.forces_zero = False
                if sparse:
                    for forcing in self._forcings_after:
                        cast(SparseForcing, forcing).apply_sparse(stage, u, v, w, adt)
                    self._f_dirty = False
                else:
                    K.add_scaled(u, v, w, f[0], f[1], f[2], adt, nx, ny, nz)
                bfill.apply(self._fill_predicted)
            self._project(adt, adt * self.nu / 2.0 if self._implicit else 0.0)
            self._h, self._hold = self._hold, self._h
            if not self._implicit:
                self._d = self._h
        self.time_s = t0 + dt
        self.step_count += 1
        self.dt_s = dt

    # ---- diagnostics ------------------------------------------------------------------------
    def _update_stats(self) -> None:
        nx, ny, nz = self._n
        K.velocity_stats(self._u, self._v, self._w, nx, ny, nz, *self._rd, self._sq, self._rate, self._vmax)
        self._ke = 0.5 * float(self._sq[1:nx + 1].sum()) * self.box.cell_volume
        self._cfl_rate = float(self._rate[1:nx + 1].max())
        self._max_vel = float(self._vmax[1:nx + 1].max())

    def diagnostics(self) -> FluidDiagnostics:
        """Max divergence, kinetic energy, CFL of the last step and max velocity of the current state."""
        nx, ny, nz = self._n
        self._update_stats()
        K.max_abs_divergence(self._u, self._v, self._w, nx, ny, nz, *self._rd, self._divmax)
        return FluidDiagnostics(self.step_count, self.time_s, self.dt_s, float(self._divmax[1:nx + 1].max()),
                                self._ke, self._cfl_rate * self.dt_s, self._max_vel)

    def _boundary_speed(self) -> float:
        return max((float(np.abs(a).max()) for fv in self._faces.values() for a in fv.values), default=0.0)

    def _adaptive_dt(self) -> float:
        st = self.stepping
        h = self.box.spacing
        dt = st.dt_max_s
        if self._cfl_rate > 0.0:
            dt = min(dt, st.cfl / self._cfl_rate)
        ub = self._boundary_speed()
        if ub > 0.0:
            dt = min(dt, st.cfl * min(h) / ub)
        if self.nu > 0.0:
            dv = st.viscous_number / (self.nu * sum(1.0 / x ** 2 for x in h))
            if not self._implicit or not math.isfinite(dt):
                dt = min(dt, dv)
        if not math.isfinite(dt):
            raise InputError("The flow is at rest and inviscid: give TimeStepping(dt_max_s=...) or dt.",
                             field="dt_max_s")
        return dt

    def _check_flux_balance(self) -> None:
        if self.box.has_open_face:
            return
        net, total = 0.0, 0.0
        for (axis, side), fv in self._faces.items():
            b1, b2 = (b for b in range(3) if b != axis)
            area = self.box.spacing[b1] * self.box.spacing[b2]
            flux = float(fv.values[axis][1:-1, 1:-1].sum()) * area
            net += flux if side == 0 else -flux
            total += abs(flux)
        if abs(net) > 1e-9 * max(total, 1e-300):
            raise InputError(f"Prescribed boundary fluxes do not balance (net inflow {net:.3e}); add an "
                             "Open face or balance inflow and outflow.", field="boundaries")

    def advance(self, duration: float | None = None, steps: int | None = None, dt: float | None = None,
                energy_reference: float = 0.0) -> FluidDiagnostics:
        """Advance by ``duration`` (time units) or by ``steps`` steps.

        ``dt`` fixes the step (with ``duration``, it must divide it to within 1e-9 relative); else the
        step adapts to the CFL and viscous limits and the cap ``TimeStepping.dt_max_s``, shortened to
        land on the end time. ``energy_reference`` adds a kinetic-energy scale for the runaway check
        (useful for forced flows started from rest). Returns the final diagnostics. Raises
        :class:`solver.errors.SolverDiverged` on NaN/Inf, CFL above ``cfl_abort`` or runaway energy.
        """
        if (duration is None) == (steps is None):
            raise InputError("Give exactly one of duration and steps.", field="duration")
        if dt is not None and not dt > 0.0:
            raise InputError("dt must be > 0.", field="dt")
        self._check_flux_balance()
        previous = numba.get_num_threads()
        if self.threads:
            numba.set_num_threads(self.threads)
        try:
            self._update_stats()
            vol = self.box.cell_volume * np.prod(self.box.cells)
            reference = max(self._ke, 0.5 * self._boundary_speed() ** 2 * vol, energy_reference)
            t_end = self.time_s + duration if duration is not None else math.inf
            n_fixed = None
            if dt is not None and duration is not None:
                n_fixed = round(duration / dt)
                if abs(n_fixed * dt - duration) > 1e-9 * duration or n_fixed < 1:
                    raise InputError("dt must divide duration.", field="dt")
            done = 0
            while True:
                if steps is not None and done >= steps:
                    break
                if n_fixed is not None and done >= n_fixed:
                    break
                if n_fixed is None and duration is not None and self.time_s >= t_end * (1 - 1e-14):
                    break
                if dt is not None:
                    step_dt = dt
                else:
                    step_dt = self._adaptive_dt()
                    if duration is not None:
                        remaining = t_end - self.time_s
                        if step_dt >= remaining * (1.0 - 1e-12):
                            step_dt = remaining
                        elif step_dt > 0.5 * remaining:
                            step_dt = 0.5 * remaining
                self._step(step_dt)
                done += 1
                if n_fixed is not None and done == n_fixed:
                    self.time_s = t_end  # land on the end time exactly (no accumulated round-off)
                self._update_stats()
                self._check(step_dt, reference)
                for hook in self._post_steps:
                    hook(self, self.step_count - 1, self.time_s, step_dt)
        finally:
            if self.threads:
                numba.set_num_threads(previous)
        return self.diagnostics()

    def _check(self, dt: float, reference: float) -> None:
        st = self.stepping
        where = f"at step {self.step_count}, t = {self.time_s:.6g}"
        if not (math.isfinite(self._ke) and math.isfinite(self._cfl_rate)):
            raise SolverDiverged(f"Fluid solution is not finite (NaN/Inf) {where}.", step=self.step_count,
                                 time_s=self.time_s, cause="nan")
        if self._max_vel > st.speed_abort_m_per_s:
            raise SolverDiverged(f"Velocity {self._max_vel:.3g} m/s above the bound "
                                 f"{st.speed_abort_m_per_s:g} m/s no flow of the scene reaches {where}: the "
                                 "run diverged.",
                                 step=self.step_count, time_s=self.time_s, cause="speed")
        cfl = self._cfl_rate * dt
        if cfl > st.cfl_abort:
            raise SolverDiverged(f"CFL {cfl:.3g} above the bound {st.cfl_abort} {where}.",
                                 step=self.step_count, time_s=self.time_s, cause="cfl")
        if reference > 0.0 and self._ke > st.energy_growth_abort * reference:
            raise SolverDiverged(f"Kinetic energy {self._ke:.3g} ran away (more than "
                                 f"{st.energy_growth_abort}x the reference {reference:.3g}) {where}.",
                                 step=self.step_count,
                                 time_s=self.time_s, cause="energy")


__all__ = ["FORCING_STAGES", "FluidSolver", "Substep", "FluidDiagnostics", "FaceVelocity", "OPEN"]
