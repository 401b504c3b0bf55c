"""Direct-forcing MLS immersed boundary, as a per-substep forcing of :class:`solver.fluid.FluidSolver`.

In RK3 substep k (``adt = alpha_k dt``), for each velocity component with predicted field ``u*``
and the force ``f`` already set by earlier callbacks (e.g. a driving pressure gradient)::

    F_l   = (U_l - I[u* + adt f](X_l)) / adt               (marker forcing, Uhlmann-type direct forcing)
    f    += S[F] = sum_l (A_l h / h^3) phi_il F_l         (spread with the interpolation weights)

repeated ``iterations`` times (multi-direct forcing, Luo et al. 2007, reduces the slip that
overlapping supports leave). ``A_l h`` is the marker volume (face area times one cell). The solver
then adds ``adt f`` and projects. The force on the fluid, ``rho sum_l F_l A_l h``, is minus the
hydrodynamic force on the bodies (plus the rate of change of the momentum they enclose).

Sparse forcing: the forcing writes ``f`` only at its markers' stencil points, so when every forcing
of a group says so (``sparse = True`` and ``apply_sparse``, as :class:`ImmersedBoundary` does), the
fluid neither zeroes nor adds the full force arrays: ``f`` is zero outside the stencils on entry (an
invariant), and ``apply_sparse`` adds ``adt f`` at the stencil points and clears them (the same
velocity bit for bit as the dense pass). With other forcings in the group the fluid's dense path runs
as before.

Two schemes (:meth:`ImmersedBoundary.attach`):

- ``"predictor"`` (``fluid.add_forcing(ib)``, the default): the direct forcing above on the explicit
  predictor. With Crank-Nicolson the force enters the right-hand side of the implicit solve, which
  then moves the velocity at the markers again (slip of a few per cent of u_max).
- ``"two_stage"``: (1) a predictor forcing spreads each marker's accumulated total force ``G_l`` of
  the previous substep, ``f += S[G]``, so the implicit operator sees it; (2) the direct forcing
  above registered ``when="after_viscous"`` computes the correction ``F_l`` on the velocity after
  the viscous solve, which is added as a velocity increment before the projection, and
  ``G_l += F_l``. At a steady state ``F_l -> 0`` and ``G_l`` is the wall force, so the steady
  state is the one of the discrete equations with the force inside the implicit operator, and in
  every substep the markers are at ``U_l`` before the projection.
"""

from __future__ import annotations

import numba
import numpy as np

from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidSolver, Substep
from solver.grid.box import Box
from solver.ib import kernels as K
from solver.ib.bodies import Body

FORCING_SCHEMES = ("predictor", "two_stage")


def field_offset(name: str) -> np.ndarray:
    """Index offset of field ``name`` (u, v, w, p) per axis: 0 on its faces, 1/2 at centres."""
    off = np.full(3, 0.5)
    if name in "uvw":
        off["uvw".index(name)] = 0.0
    return off


class MarkerSet:
    """Markers of several bodies concatenated, with preallocated MLS stencils per field.

    The stencils' rows are in the order ``order`` (row r is marker ``order[r]``): slabs of x
    (:func:`solver.ib.kernels.slab_order`) for the parallel spreading with ``parallel_spread``
    (the default), else the markers' order."""

    def __init__(self, box: Box, bodies: list[Body], fields: tuple[str, ...] = ("u", "v", "w"),
                 retraction_m: float = 0.0):
        if not bodies:
            raise InputError("Give at least one body.", field="bodies")
        self.box = box
        self.bodies = bodies
        self.ranges = []
        start = 0
        for b in bodies:
            self.ranges.append((start, start + b.n_markers))
            start += b.n_markers
        m = start
        self.n = m
        self.X = np.zeros((m, 3))
        self.U = np.zeros((m, 3))
        self.normal = np.zeros((m, 3))
        self.area = np.zeros(m)
        self._X_last = np.full((m, 3), np.nan)
        self.fields = fields
        self._idx = {f: np.zeros((m, 27, 3), dtype=np.int64) for f in fields}
        # the same stencils' 9 indices (x0..2, y0..2, z0..2) per marker: what the forcing reads
        self._stencil = {f: np.zeros((m, 9), dtype=np.int32) for f in fields}
        #: True: new stencils fill ``phi`` and the compact ``stencil`` (``idx`` filled when asked for);
        #: False: ``phi`` and ``idx`` (``stencil`` when asked for). The same ``phi`` either way.
        self.compact = True
        self._idx_stale = False
        self._stencil_stale = False
        self.phi = {f: np.zeros((m, 27)) for f in fields}
        self.dphi = {f: np.zeros((m, 27, 3)) for f in fields}
        self._origin = np.asarray(box.origin, dtype=float)
        self._h = np.asarray(box.spacing, dtype=float)
        self._n = np.asarray(box.cells, dtype=np.int64)
        self._per = np.array([1 if box.is_periodic(a) else 0 for a in range(3)], dtype=np.int64)
        self._off = {f: field_offset(f) for f in fields}
        self._have_stencils = False
        self.retraction_m = float(retraction_m)
        # the distinct stencil points per field (flat padded indices; built when asked for)
        self._points: dict[str, np.ndarray] = {}
        self._n_points = {f: 0 for f in fields}
        self._n_inner = {f: 0 for f in fields}
        self._points_stale = True
        self._mask: np.ndarray | None = None
        #: True: the stencils' rows are in slab order (:func:`solver.ib.kernels.slab_order`) and the
        #: forcing spreads in parallel, deterministically; False: rows in marker order, one slab (the
        #: serial order of ``spread``). Takes effect at the next stencil update.
        self.parallel_spread = True
        #: row r of the stencils (``phi``, ``stencil``, ``idx``, ``dphi``) is marker ``order[r]``
        self.order = np.arange(m, dtype=np.int64)
        #: slab s of the rows: ``slab_start[s]..slab_start[s + 1]``, ``nslab`` slabs
        self.slab_start = np.zeros(max(box.cells[0] // 3, 1) + 1, dtype=np.int64)
        self.slab_start[1] = m
        self.nslab = 1
        self._X_rows = np.full((m, 3), np.nan)  # the positions of the rows' stencils

    @property
    def idx(self) -> dict[str, np.ndarray]:
        """Stencil indices (M, 27, 3) per field (point q = 9 a + 3 b + c, as ``mls_weights`` fills);
        row r is marker ``order[r]``, as for ``phi`` and ``stencil``."""
        if self._idx_stale:
            for f in self.fields:  # the same weights again, from the positions they were made for
                K.mls_weights(self._X_rows, self._origin, self._h, self._n, self._off[f], self._per,
                              self._idx[f], self.phi[f], self.dphi[f], False)
            self._idx_stale = False
        return self._idx

    @property
    def stencil(self) -> dict[str, np.ndarray]:
        """Compact stencil indices (M, 9) int32 per field: x0 x1 x2 y0 y1 y2 z0 z1 z2 (row r is
        marker ``order[r]``)."""
        if self._stencil_stale:
            for f in self.fields:
                K.compact_stencil(self._idx[f], self._stencil[f])
            self._stencil_stale = False
        return self._stencil

    def points(self, field: str) -> tuple[np.ndarray, int]:
        """The distinct grid points of the current stencils of ``field``, flat indices into the
        padded array (each once; those on cells 1..n first), and how many are on cells 1..n (built
        after every stencil update when first asked for: :func:`solver.ib.kernels.touched_points`)."""
        if self._points_stale:
            if self._mask is None:
                size = int(np.prod(self.box.padded_shape))
                if size >= 2 ** 31:
                    raise InputError("The box is too large for 32-bit point indices.", field="cells")
                self._mask = np.zeros(self.box.padded_shape, dtype=np.uint8)
                cap = min(27 * self.n, size)
                self._points = {f: np.zeros(cap, dtype=np.int32) for f in self.fields}
            nx, ny, nz = self.box.cells
            for f in self.fields:
                self._n_points[f], self._n_inner[f] = K.touched_points(self.stencil[f], self._mask,
                                                                       self._points[f], nx, ny, nz)
            self._points_stale = False
        return self._points[field][:self._n_points[field]], self._n_inner[field]

    @property
    def moving(self) -> bool:
        return any(b.moving for b in self.bodies)

    def update(self, time_s: float) -> None:
        """Marker positions, velocities, normals, areas at ``time_s`` and (if anything moved or on
        the first call) the MLS stencils."""
        for b, (s, _e) in zip(self.bodies, self.ranges, strict=True):
            K.face_markers(b.nodes(time_s), b.node_velocities(time_s), b.faces, s, self.X, self.U,
                           self.normal, self.area)
        if self.retraction_m:
            self.X -= self.retraction_m * self.normal
        if not np.isfinite(self.X).all():
            raise SolverDiverged("Immersed-boundary markers are not finite.", time_s=time_s, cause="nan")
        if self.moving and self._have_stencils:
            # deformable bodies move only between fluid steps: skip substeps whose markers did not move
            if np.array_equal(self.X, self._X_last):
                return
        if self.moving or not self._have_stencils:
            np.copyto(self._X_last, self.X)
            if self.parallel_spread:  # the rows in slab order (the markers' order inside a slab)
                self.nslab = K.slab_order(self.X, self._origin[0], self._h[0], int(self._n[0]),
                                          int(self._per[0]), self.order, self.slab_start)
            else:
                self.order[:] = np.arange(self.n)
                self.slab_start[1] = self.n
                self.nslab = 1
            np.take(self.X, self.order, axis=0, out=self._X_rows)
            X, st, phi = self._X_rows, self._stencil, self.phi
            if self.compact and self.fields == ("u", "v", "w"):  # the three components in one pass
                K.mls_stencil9_uvw(X, self._origin, self._h, self._n, self._per, st["u"], phi["u"],
                                   st["v"], phi["v"], st["w"], phi["w"])
            else:
                for f in self.fields:
                    if self.compact:
                        K.mls_stencil9(X, self._origin, self._h, self._n, self._off[f], self._per,
                                       st[f], phi[f])
                    else:
                        K.mls_weights(X, self._origin, self._h, self._n, self._off[f], self._per,
                                      self._idx[f], phi[f], self.dphi[f], False)
            self._idx_stale, self._stencil_stale = self.compact, not self.compact
            self._points_stale = True
            self._have_stencils = True


class ImmersedBoundary:
    """No-slip on the bodies by MLS direct forcing; register with ``ib.attach(fluid, scheme)`` (or,
    the ``"predictor"`` scheme, ``fluid.add_forcing(ib)``).

    Parameters
    ----------
    box : the fluid's box.
    bodies : list of :class:`~solver.ib.bodies.Body` (rigid, prescribed or deformable), all at once.
    iterations : direct-forcing sweeps per substep (1 = Vanella & Balaras; 2-3 tighten no-slip).
    density_kg_per_m3 : to report forces in newtons.
    retraction_cells : move the markers of closed bodies this many cells inwards (against the face
        normal, which must point into the fluid), compensating the outward shift of the effective
        wall that a smoothed forcing gives (Breugem 2012 used 0.3 cells for the same reason).
    """

    def __init__(self, box: Box, bodies: list[Body], iterations: int = 2, density_kg_per_m3: float = 1.0,
                 retraction_cells: float = 0.0):
        if not 1 <= iterations <= 10:
            raise InputError("iterations must be in 1..10.", field="iterations")
        self.box = box
        if not 0.0 <= retraction_cells <= 1.0:
            raise InputError("retraction_cells must be in [0, 1].", field="retraction_cells")
        self.markers = MarkerSet(box, bodies, retraction_m=retraction_cells * float(np.cbrt(box.cell_volume)))
        self.iterations = iterations
        self.density = float(density_kg_per_m3)
        m = self.markers.n
        h = box.spacing
        self._hcell = float(np.cbrt(h[0] * h[1] * h[2]))
        self._coef = np.zeros(m)
        self._target = np.zeros(m)
        self._iu = np.zeros(m)
        self._if = np.zeros(m)
        self._F = np.zeros(m)
        self.marker_force = np.zeros((m, 3))  # force on the fluid of the last substep, acceleration (m/s^2)
        self.correction = np.zeros((m, 3))  # two-stage: the after-viscous correction of the last substep
        self._total = np.zeros((m, 3))  # two-stage: accumulated total marker force G_l
        # per stencil row (marker ``markers.order[r]``): the coefficients, the scalars of the sweeps
        # above (``_coef``, ``_target``, ``_iu``, ``_if``, ``_F``), the target velocity, the force
        self._U_rows = np.zeros((m, 3))
        self._force_rows = np.zeros((m, 3))
        self.scheme = "predictor"
        #: offer the fluid the sparse path (``apply_sparse``) when the IB forcings are alone in a group
        self.sparse = True
        self.last_time_s = 0.0
        self.force_history: list[tuple[float, np.ndarray]] = []

    @property
    def _fused(self) -> bool:
        """Fused kernels on the compact stencils (False: the former interpolate / direct_forcing /
        spread sequence on ``idx``, the same sums as the fused ones with ``markers.parallel_spread =
        False``; kept for the benchmark and the equality test)."""
        return self.markers.compact

    @_fused.setter
    def _fused(self, value: bool) -> None:
        self.markers.compact = bool(value)

    def attach(self, fluid: FluidSolver, scheme: str = "predictor", record_force: bool = False) -> None:
        """Register the forcing on ``fluid`` (once, after any driving force).

        ``scheme="predictor"``: ``fluid.add_forcing(self)`` (direct forcing on the explicit predictor).
        ``scheme="two_stage"``: a predictor forcing spreading the markers' total force of the previous
        substep, and this object ``when="after_viscous"`` as the correction added to that total (see
        the module docstring); use it with ``viscous="crank_nicolson"``. ``record_force=True``
        appends ``(time_s, force_on_fluid())`` to ``force_history`` after every fluid step (a
        post-step hook).
        """
        if scheme not in FORCING_SCHEMES:
            raise InputError(f"scheme must be one of {FORCING_SCHEMES}, got {scheme!r}.", field="scheme")
        self.scheme = scheme
        self._total.fill(0.0)
        if scheme == "predictor":
            fluid.add_forcing(self)
        else:
            fluid.add_forcing(_SpreadTotal(self))
            fluid.add_forcing(self, when="after_viscous")
        if record_force:
            fluid.add_post_step(self._record)

    def _record(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        self.force_history.append((time_s, self.force_on_fluid()))

    def _marker_coef(self, stage: Substep) -> None:
        # marker volume / cell volume = A h / h^3, per stencil row
        np.take(self.markers.area, self.markers.order, out=self._coef)
        self._coef *= self._hcell / stage.box.cell_volume

    def spread_total(self, stage: Substep) -> None:
        """Two-stage, predictor group: ``f += S[G]`` with the markers at the end of the substep."""
        mk = self.markers
        mk.update(stage.time_s + stage.dt_substep_s)
        self._marker_coef(stage)
        for c, (name, f) in enumerate(zip("uvw", (stage.fx, stage.fy, stage.fz), strict=True)):
            np.take(self._total[:, c], mk.order, out=self._F)
            if self._fused:
                K.spread9(self._F, self._coef, mk.stencil[name], mk.phi[name], f, self._total, -1,
                          mk.slab_start, mk.nslab, numba.get_num_threads())
            else:
                K.spread(self._F, self._coef, mk.idx[name], mk.phi[name], f)

    def apply_sparse(self, stage: Substep, tu: np.ndarray, tv: np.ndarray, tw: np.ndarray,
                     scale: float) -> None:
        """The fluid's sparse end of a group (see the module docstring): ``t += scale f`` on cells
        1..n at this substep's stencil points, then ``f = 0`` there (``stage.fx`` into ``tu``, ...)."""
        mk = self.markers
        for name, f, t in zip("uvw", (stage.fx, stage.fy, stage.fz), (tu, tv, tw), strict=True):
            if not (f.flags.c_contiguous and t.flags.c_contiguous and f.shape == t.shape):
                raise ValueError("apply_sparse needs C-contiguous force and target arrays of one shape.")
            pts, inner = mk.points(name)
            K.apply_points(f, pts, inner, pts.shape[0], t, scale)

    def __call__(self, stage: Substep) -> None:
        t_end = stage.time_s + stage.dt_substep_s  # the target velocity at the end of the substep
        mk = self.markers
        mk.update(t_end)
        self._marker_coef(stage)
        mf = self._force_rows
        mf.fill(0.0)
        target = self._U_rows
        np.take(mk.U, mk.order, axis=0, out=target)
        adt = stage.dt_substep_s
        vel, frc = (stage.u, stage.v, stage.w), (stage.fx, stage.fy, stage.fz)
        for c, (name, u, f) in enumerate(zip("uvw", vel, frc, strict=True)):
            if self._fused:
                # sweep 1: I[u*] and I[f] in one gather; each sweep spreads and accumulates F
                st, phi = mk.stencil[name], mk.phi[name]
                # the spreading's slabs (parallel, the same result for any thread count)
                start, nslab, threads = mk.slab_start, mk.nslab, numba.get_num_threads()
                # f not read where it is known to be zero (the first forcing of a group)
                K.first_sweep9(u, f, st, phi, target, c, adt, self._iu, self._F, not stage.forces_zero)
                K.spread9(self._F, self._coef, st, phi, f, mf, c, start, nslab, threads)
                for _ in range(self.iterations - 1):
                    K.next_sweep9(f, st, phi, target, c, self._iu, adt, self._F)
                    K.spread9(self._F, self._coef, st, phi, f, mf, c, start, nslab, threads)
                continue
            idx, phi = mk.idx[name], mk.phi[name]
            np.copyto(self._target, target[:, c])
            K.interpolate(u, idx, phi, self._iu)
            for _ in range(self.iterations):
                K.interpolate(f, idx, phi, self._if)
                K.direct_forcing(self._target, self._iu, self._if, adt, self._F)
                K.spread(self._F, self._coef, idx, phi, f)
                mf[:, c] += self._F
        self.marker_force[mk.order] = mf  # the rows back to the markers
        if self.scheme == "two_stage" and stage.when == "after_viscous":
            np.copyto(self.correction, self.marker_force)
            self._total += self.correction
            np.copyto(self.marker_force, self._total)
        self.last_time_s = t_end

    def force_on_fluid(self, body: int | None = None) -> np.ndarray:
        """``rho sum_l F_l A_l h`` (N) of the last substep, over one body or all."""
        mk = self.markers
        s, e = (0, mk.n) if body is None else mk.ranges[body]
        vol = mk.area[s:e] * self._hcell
        return self.density * (self.marker_force[s:e] * vol[:, None]).sum(axis=0)

    def slip(self, u: np.ndarray, v: np.ndarray, w: np.ndarray) -> float:
        """Max |I[u](X_l) - U_l| over markers and components for padded fields (diagnostic)."""
        mk = self.markers
        worst = 0.0
        for c, (name, fld) in enumerate(zip("uvw", (u, v, w), strict=True)):
            K.interpolate9(fld, mk.stencil[name], mk.phi[name], self._iu)  # (per row: marker order[r])
            worst = max(worst, float(np.abs(self._iu - mk.U[mk.order, c]).max()))
        return worst


class _SpreadTotal:
    """The two-stage scheme's predictor forcing (:meth:`ImmersedBoundary.spread_total`) with the
    IB's sparse protocol (it writes ``f`` at the same stencil points)."""

    def __init__(self, ib: ImmersedBoundary):
        self.ib = ib

    @property
    def sparse(self) -> bool:
        return self.ib.sparse

    def __call__(self, stage: Substep) -> None:
        self.ib.spread_total(stage)

    def apply_sparse(self, stage: Substep, tu: np.ndarray, tv: np.ndarray, tw: np.ndarray,
                     scale: float) -> None:
        self.ib.apply_sparse(stage, tu, tv, tw, scale)
