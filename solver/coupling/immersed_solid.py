"""Peskin-type immersed boundary for the tetrahedral myocardium (IBFE-like), and active membranes.

Model (Griffith & Luo 2017, Int J Numer Meth Biomed Eng 33:e2888, DOI 10.1002/cnm.2888, with the
nodal forces of a finite-element solid; the time scheme of :class:`solver.coupling.fsi.
ImmersedMembranes`, Lai & Peskin 2000 midpoint). The nodes of a :class:`~solver.structure.solid.
TetSolid` are Lagrangian points that move with the MLS-interpolated fluid velocity; their passive
(Guccione) plus active (fibre tension T_a) nodal forces are spread into the fluid as a body force. The
solid carries no inertia of its own (its mass is that of the fluid it occupies: density ratio 1; the
tissue's 1050 kg/m^3 in blood of 1060 is neglected), so there is no added-mass instability and no
sub-iteration. With ``I`` the MLS interpolation at the nodes, ``S`` its transpose, ``F(X, T_a)`` the
solid's nodal force (N), one fluid step of size dt::

    X*      = X^n + dt/2 I[u^n](X^n)
    T_a     = tension(t^n + dt/2)                          (a callable; or the array last set)
    f       = S[F(X*, T_a)](X*) / (rho h^3)                (held in all 3 RK3 substeps)
    u^{n+1} = fluid step with the body force f
    X^{n+1} = X^n + dt I[(u^n + u^{n+1}) / 2](X*),   V = I[(u^n + u^{n+1}) / 2](X*)

Clamped nodes do not move and their force is not spread. What is not the paper's: IBFE spreads the
first Piola stress by quadrature over the elements (and projects the force onto the element space);
here the nodal forces are spread at the nodes, so the mesh should not be coarser than ~the grid
(a node per cell or more) or the fluid leaks between the nodes (not measured here: the
tests' 5 mm mesh in 4 mm cells does not leak, see the flux ratio below).

Sealed surface (``sealed_faces``: the endocardium in the heart scene). Nodal forces a cell apart
are point forces to the blood: each drags a dimple of fluid with it, and the node's interpolated
velocity is that of its dimple, not of the blood between the nodes. Under the LV's systolic pressure
the endocardial nodes then run ahead of the blood: measured at 2.5 mm (normal case, a 10 ms window
from the run's state at 0.30 s, 73 mmHg in the LV), the wall swept the cavity at 366 mL/s while the
blood crossed the same surface at 161 mL/s (trilinear at 6 x 6 points per face; MLS at those points
agrees within 4 %). So, as IBFE spreads by quadrature, the forces of the nodes on the sealed
triangles are spread at k x k points per triangle (:func:`sub_triangle_points`; the lumped L2
projection ``f_q = sum_i N_i(q) w_q F_i / m_i``, ``m_i = sum_q N_i(q) w_q``, conserving the force),
and those nodes move with the adjoint average ``U_i = sum_q N_i(q) w_q I[u](X_q) / m_i`` (the pair
keeps ``sum F.U`` equal on both sides, so the coupling does not make energy). The same window with
k = 2 (15 764 points): the wall sweeps at 249 mL/s against 163 (k = 4: 252 against 163; sealing the
epicardium and base too: no further change); the blood's own flow (LV pressure, valve flux) is the
same to 0.1 %. With the base sealed as well (the scene as it is now), over 10 ms from the same
state: 206 against 74 mL/s unsealed, 117 against 76 at k = 1 (the centroids, 3 941 points), 130
against 79 at k = 2. So points denser than the nodes do not close the rest of the gap: what is left
is not the spacing of the points.

Tissue drag (:meth:`ImmersedSolid.set_drag`; the heart scene's ``tissue_drag`` 0.5). The sealed surface
left the wall sweeping 1.5 times the blood it moved. With ``n = S[1]`` the nodes' spread density and
``S[U] / n`` their spread velocity (the step's stencils at X*), every RK3 substep relaxes the blood by
``fraction * min(1, n / full)`` of the way towards it: a porous solid's (Brinkman) drag on the blood
that moves relative to the tissue inside the wall and within a kernel width of it; uniform (rigid)
motion and blood far from the tissue are untouched. Severe case at 2.5 mm from rest to 0.5 s: the LV's
volume balance went from -24 to -7.6 mL and its pressure from 117 to 227 mmHg (the leak had relieved it).

Length-dependent tension (:meth:`ImmersedSolid.set_length_dependence`): each tet's tension times
``max(0, 1 + beta (lambda - 1))``, ``lambda = |F f0|`` at X* (a stretch, no rate: no stiff dashpot in the
explicit step).

Force-velocity (:meth:`ImmersedSolid.set_velocity_dependence`): each tet's tension also times Hill's
``max(0, (1 - s) / (1 + s / a))`` of its fibre's shortening rate over ``v_max``, the rate of the
stretch between successive midpoints low-pass filtered (10 ms): lagged, from positions the step has.
The test scene's ejection (20 kPa in 40 ms, 30 ms at the step estimate): 18.5 mL isometric, 5.9 mL at
``v_max`` = 1 /s (9.6 at 3 /s), stable; unfiltered, the same run went through but its per-tet rates
reached -78 /s (node-by-node noise; filtered the fastest was -2.0 /s, the median -0.68).

Stability. The force is explicit in X, so the step is limited by the solid's stiffness acting on the
mass of the fluid it is spread onto. The solid's element bounds (:mod:`solver.structure.solid_kernels`)
give ``K_e <= lam_e M_e`` with ``lam_e m_e = V0_e A_e gamma_e``, so ``K <= D`` with the diagonal node
stiffness ``k_i = sum_{e ni i} V0_e A_e gamma_e`` (N/m), and the grid operator ``(rho h^3)^-1 S K I
<= (rho h^3)^-1 S D I``, whose largest eigenvalue is at most (Gershgorin, per velocity component)
``lam = max_g sum_i k_i |phi_i(g)| sum_q |phi_i(q)| / (rho h^3)``: the node stiffnesses spread onto
the grid. The bulk term (kappa) is left out of ``A_e``: the incompressible fluid carries the
dilatation (with it, the 1 MPa default would bring the bound down to about the solid's own explicit
limit, 79 us on the 4 mm test scene, against a measured limit between 231 and 346 us).
The midpoint scheme is position Verlet on ``X'' = -lam X`` (stable for ``dt sqrt(lam) < 2``), so
``time_step_estimate(safety) = safety * 2 / sqrt(lam)``. Evaluate it at rest: under contraction the
Fung exponential of the most strained elements drives it far below the measured limit (2.5 mm,
40 kPa: 10 us against a measured stable 140 us).

Measured (this machine, 2 shared cores, load ~1):

- 4 mm cells, LV wall of ``left_heart(spacing_mm=5)`` (1563 nodes, 5994 tets), base clamped, T_a
  ramped to 20 kPa in 10 ms: the estimate at rest is 231 us at every bulk modulus (1000, 50 kPa; the
  solid's own explicit limit, with its bulk term, 79 us at 1 MPa); 1x runs 300 steps (69 ms), 1.5x
  diverges at step 245 (85 ms, T_a held at 20 kPa), 2x at 60, 4x at 5 (CFL). Ejection (20 kPa in
  40 ms, 30 ms at the estimate): flux out of the base-ring disk / -dV/dt = 1.04 (the partitioned
  coupling: 0.82), cavity 118.7 -> 100.2 mL, tissue volume -0.13 % (1 MPa).
- h = 2.5 mm, 38^3 cells (95 mm) around the LV wall of ``left_heart(spacing_mm=2.5)`` (10060 nodes,
  47292 tets, base clamped), T_a ramped over 20 ms and held, 30 ms: the estimate at rest is 112 us.
  T_a = 20 kPa: bulk 1000 and 100 kPa stable at 170, 200 and 250 us; 50 kPa stable at 200 us,
  diverges at 250 us (step 115). T_a = 40 kPa, bulk 1 MPa: stable at 100 and 140 us, diverges at
  160 us (26.7 ms), 180 us and 200 us (~18 ms). So dt = 2e-4 s at 2.5 mm holds up to T_a ~ 20-30
  kPa for bulk >= 50 kPa, not at 40 kPa (the limit is the fibre/tension stiffness, not the bulk
  term). Tissue volume change at 30 ms: 20 kPa: -0.04 % (1 MPa), -0.13 % (100 kPa), -0.25 %
  (50 kPa); 40 kPa: -0.24 % (1 MPa), while at 100 and 50 kPa a tet at the free apical ring (z ~ 10
  mm) inverts at 12.5 ms (T_a ~ 25 kPa) at every dt (100, 140, 200 us): physical, not the step.
  Clamping the apical ring too (z = 5 mm, 406 nodes clamped in all) moves it: 50 kPa inverts at
  10.5 ms in the tets at the clamped ring, and 1 MPa under 40 kPa diverges already at 140 us.
- Cost per fluid step at 38^3 (T_a ramped, min of 6 x 4 steps, fluid threads=1, the three side by
  side in one run, load ~0.4): the fluid alone 12.0 ms, with the solid 33.1 ms (the IB part 21 ms:
  MLS stencils twice a step, 6 interpolations, one passive + active force pass ~10 ms, one spread);
  with the 27 x 3 index stencils of ``IK.mls_weights`` instead of the compact ones 43.5 ms (the same
  results bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

from solver.coupling.fsi import ImmersedMembranes, PeskinHooks
from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidSolver, Substep
from solver.grid.box import Box
from solver.ib import kernels as IK
from solver.ib.forcing import field_offset
from solver.structure import SpringNetwork
from solver.structure import solid_kernels as SK
from solver.structure.solid import TetSolid

TensionLike = np.ndarray | Callable[[float], "np.ndarray | None"] | None
ExtraForces = Callable[[np.ndarray, np.ndarray], None]


@njit(cache=True)
def _combine(src, idx, c, out):  # pragma: no cover - numba
    """``out[q] = sum_j c[q, j] src[idx[q, j]]`` (points from their triangle's three nodes)."""
    for q in range(idx.shape[0]):
        for d in range(3):
            out[q, d] = (c[q, 0] * src[idx[q, 0], d] + c[q, 1] * src[idx[q, 1], d]
                         + c[q, 2] * src[idx[q, 2], d])


@njit(cache=True)
def _scatter(src, idx, c, out):  # pragma: no cover - numba
    """``out[idx[q, j]] += c[q, j] src[q]`` (the transpose of :func:`_combine`)."""
    for q in range(idx.shape[0]):
        for j in range(3):
            i = idx[q, j]
            for d in range(3):
                out[i, d] += c[q, j] * src[q, d]


@njit(cache=True)
def _tether(x, x0, idx, k, n, F):  # pragma: no cover - numba
    """``F[i] -= k ((x_i - x0_i) . n) n`` for every spring (node ``idx``, stiffness ``k``, unit ``n``);
    returns the springs' energy (J)."""
    energy = 0.0
    for e in range(idx.shape[0]):
        i = idx[e]
        d = (x[i, 0] - x0[i, 0]) * n[e, 0] + (x[i, 1] - x0[i, 1]) * n[e, 1] + (x[i, 2] - x0[i, 2]) * n[e, 2]
        f = k[e] * d
        for c in range(3):
            F[i, c] -= f * n[e, c]
        energy += 0.5 * f * d
    return energy


@njit(cache=True)
def _drag(dens, mom, fraction, full, coef, target, u, f, inv_dt, make):  # pragma: no cover - numba
    """The tissue drag on one velocity component's (flat) grid. ``make``: set ``coef`` (the fraction
    relaxed per substep, ``fraction * min(1, dens / full)``) and ``target`` (the spread node velocity
    ``mom / dens``) from the spread node density and momentum; then ``f += coef (target - u) inv_dt``
    wherever ``coef > 0``."""
    for g in range(u.shape[0]):
        if make:
            d = dens[g]
            if d > 1e-3 * full:
                coef[g] = fraction * min(1.0, d / full)
                target[g] = mom[g] / d
            else:
                coef[g] = 0.0
        if coef[g] > 0.0:
            f[g] += coef[g] * (target[g] - u[g]) * inv_dt


@njit(cache=True)
def _active_factor(x, tets, grads, fibres, beta, ta, out, lam_prev, rate, dt, inv_vmax, curvature,
                   alpha):  # pragma: no cover - numba
    """``out[e] = ta[e] max(0, 1 + beta (lambda_e - 1)) h(s_e)`` with ``lambda_e = |F_e f0_e|`` the fibre
    stretch of tet ``e`` at the positions ``x``; returns the smallest stretch. With ``inv_vmax > 0``
    the force-velocity factor ``h(s) = max(0, (1 - s) / (1 + s / curvature))`` (Hill 1938; 1 when
    lengthening) of the normalised shortening rate ``s = -r_e inv_vmax``, where ``r_e`` is the stretch
    rate low-pass filtered in place, ``r_e += alpha ((lambda_e - lam_prev_e) / dt - r_e)`` (``dt <= 0``:
    no rate yet), and ``lam_prev`` becomes ``lambda``."""
    lmin = 1e300
    for e in range(tets.shape[0]):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for a in range(4):
            d = grads[e, a, 0] * fibres[e, 0] + grads[e, a, 1] * fibres[e, 1] + grads[e, a, 2] * fibres[e, 2]
            i = tets[e, a]
            a0 += x[i, 0] * d
            a1 += x[i, 1] * d
            a2 += x[i, 2] * d
        lam = (a0 * a0 + a1 * a1 + a2 * a2) ** 0.5
        lmin = min(lmin, lam)
        g = ta[e] * max(0.0, 1.0 + beta * (lam - 1.0))
        if inv_vmax > 0.0:
            if dt > 0.0:
                rate[e] += alpha * ((lam - lam_prev[e]) / dt - rate[e])
            lam_prev[e] = lam
            s = -rate[e] * inv_vmax
            if s > 0.0:
                g *= max(0.0, (1.0 - s) / (1.0 + s / curvature))
        out[e] = g
    return lmin


def sub_triangle_points(k: int) -> np.ndarray:
    """Barycentric coordinates (k^2, 3) of the centroids of the k^2 sub-triangles of a triangle split
    k times along each edge: equal weights 1/k^2 integrate linear functions exactly."""
    pts = []
    for i in range(k):
        for j in range(k - i):
            pts.append(((i + 1.0 / 3.0) / k, (j + 1.0 / 3.0) / k))
            if i + j < k - 1:
                pts.append(((i + 2.0 / 3.0) / k, (j + 2.0 / 3.0) / k))
    b = np.asarray(pts, dtype=float)
    return np.column_stack([b, 1.0 - b.sum(axis=1)])


class ImmersedSolid(PeskinHooks):
    """Peskin-type immersed boundary of a :class:`TetSolid` (module docstring); register with
    :meth:`attach` (before any direct-forcing IB of rigid bodies, so that its force is honoured).

    ``tension``: None (passive), an array per tet (kPa) or a callable ``tension(time_s) -> array per
    tet (kPa) | None`` evaluated at the step's midpoint time; :meth:`set_tension` replaces it by an
    array. After every fluid step ``solid.x`` holds ``X^{n+1}``, ``solid.v`` the nodes' velocity of
    the step, ``solid.time_s`` the fluid's time and ``solid.energy_J`` = :attr:`elastic_energy_J`
    (the passive energy at the midpoint ``X*``); ``solid.f`` is not updated. Raises
    :class:`SolverDiverged` (cause ``"nan"``) on non-finite nodes and (``"inverted"``) when a tet's
    ``det F <= 0`` at a midpoint.
    """

    _what = "solid"

    def __init__(self, box: Box, solid: TetSolid, density_kg_per_m3: float, tension: TensionLike = None,
                 sealed_faces: np.ndarray | None = None, seal_points_per_edge: int = 2):
        if not (math.isfinite(density_kg_per_m3) and density_kg_per_m3 > 0.0):
            raise InputError("density_kg_per_m3 must be positive.", field="density_kg_per_m3")
        self.box = box
        self.solid = solid
        self.density = float(density_kg_per_m3)
        self._origin = np.asarray(box.origin, dtype=float)
        self._h = np.asarray(box.spacing, dtype=float)
        self._cells = np.asarray(box.cells, dtype=np.int64)
        self._per = np.array([1 if box.is_periodic(a) else 0 for a in range(3)], dtype=np.int64)
        self._off = {f: field_offset(f) for f in "uvw"}
        n, m = solid.n_nodes, solid.n_tets
        self._st = {f: np.zeros((n, 9), dtype=np.int32) for f in "uvw"}  # compact MLS stencils
        self._phi = {f: np.zeros((n, 27)) for f in "uvw"}
        self._rows = np.array([0, n], dtype=np.int64)  # one slab: the serial order of IK.spread
        self._no_total = np.zeros((1, 3))
        self._dphi = np.zeros((1, 27, 3))
        self._x0 = solid.x.copy()
        self._xs = solid.x.copy()
        self._xn = np.zeros((n, 3))
        self._F = np.zeros((n, 3))
        self._U = np.zeros((n, 3))
        self._val = np.zeros(n)
        self._coef = np.full(n, 1.0 / (self.density * box.cell_volume))
        self._fixed = np.flatnonzero(solid.clamped)
        self._ta_Pa = np.zeros(m)
        self._no_ta = np.zeros(0)
        self._tension_fn: Callable[[float], np.ndarray | None] | None = None
        self._active = False
        self.elastic_energy_J = 0.0
        self._u_old = []
        self._grid: list[np.ndarray] = []
        if callable(tension):
            self._tension_fn = tension
        elif tension is not None:
            self.set_tension(tension)
        self._seal(sealed_faces, seal_points_per_edge)
        self._clear_tether()
        self.set_drag(0.0)
        self._ta_eff = np.zeros(m)
        self.set_length_dependence(0.0)
        self.set_velocity_dependence(0.0)

    # ---- length-dependent tension -------------------------------------------------------------
    def set_length_dependence(self, beta: float) -> None:
        """The active tension of each tet scaled by ``max(0, 1 + beta (lambda - 1))``, ``lambda`` its
        fibre stretch ``|F f0|`` at the step's midpoint ``X*`` against the stress-free mesh (0: the
        isometric tension as given; Land et al. 2012's length dependence ``1 + beta_0 (lambda - 1)``,
        whose beta_0 they fit at 1.45-4.9): a fibre that has shortened in the ejection pulls less
        than one held long by a stenosis (Frank-Starling). :attr:`tension_kPa` stays the tension as
        given (the EP's), before the factor."""
        if not (math.isfinite(beta) and 0.0 <= beta <= 20.0):
            raise InputError("beta must be between 0 and 20.", field="beta")
        self._beta = float(beta)

    def set_velocity_dependence(self, v_max_per_s: float, curvature: float = 0.25,
                                filter_s: float = 0.01) -> None:
        """The active tension of each tet also scaled by Hill's force-velocity relation
        ``max(0, (1 - s) / (1 + s / curvature))`` of its fibre's shortening rate ``s = -d lambda/dt /
        v_max`` (0: off; a lengthening fibre keeps the isometric tension): a ventricle that ejects fast
        pulls less (Hill 1938, whose curvature a / T0 is 0.25; the fading-memory tension of Hunter,
        McCulloch & ter Keurs 1998 is of this kind). The rate is that of the stretch at successive
        midpoints ``X*``, low-pass filtered over ``filter_s`` (an exponential moving average): taken
        from positions the step already has, lagged, so that it is no stiff dashpot in the explicit
        step. Its state (:meth:`rate_state`) goes with a checkpoint."""
        if not (math.isfinite(v_max_per_s) and (v_max_per_s == 0.0 or 0.1 <= v_max_per_s <= 100.0)):
            raise InputError("v_max must be 0 (off) or between 0.1 and 100 per second.", field="v_max")
        if not (math.isfinite(curvature) and 0.05 <= curvature <= 10.0):
            raise InputError("The Hill curvature must be between 0.05 and 10.", field="curvature")
        if not (math.isfinite(filter_s) and 0.0 <= filter_s <= 0.1):
            raise InputError("The rate filter must be between 0 and 0.1 s.", field="filter_s")
        self._inv_vmax = 1.0 / v_max_per_s if v_max_per_s > 0.0 else 0.0
        self._curvature = float(curvature)
        self._filter_s = float(filter_s)
        n = self.solid.n_tets if v_max_per_s > 0.0 else 0
        self._lam_prev = np.zeros(n)
        self._rate = np.zeros(n)
        self._rate_t = math.nan  # the midpoint time of the stretch in _lam_prev (nan: none yet)

    def rate_state(self) -> dict[str, np.ndarray]:
        """The force-velocity relation's state (empty when it is off): the last stretch per tet, the
        filtered stretch rate (1/s) and the midpoint time they were taken at."""
        if self._inv_vmax == 0.0:
            return {}
        return {"lam": self._lam_prev.copy(), "rate": self._rate.copy(), "t": np.array([self._rate_t])}

    def restore_rate_state(self, st: dict[str, np.ndarray]) -> None:
        """Restore :meth:`rate_state` (empty, or a checkpoint made with the relation off: no rate yet)."""
        if self._inv_vmax == 0.0:
            return
        if not st:
            self._rate.fill(0.0)
            self._rate_t = math.nan
            return
        np.copyto(self._lam_prev, st["lam"])
        np.copyto(self._rate, st["rate"])
        self._rate_t = float(np.asarray(st["t"]).ravel()[0])

    # ---- tissue drag --------------------------------------------------------------------------
    def set_drag(self, fraction: float, full_density: float = 0.5) -> None:
        """Tissue drag (0: none): in every RK3 substep the blood at each staggered point is relaxed by
        ``fraction * min(1, n / full_density)`` of the way towards the nodes' velocity there, where
        ``n = S[1]`` is the nodes' spread density (nodes per cell) and the target ``S[U] / S[1]`` the
        spread of the nodes' MLS velocity ``U = I[u^n](X*)`` (clamped nodes 0), both with the step's
        stencils at ``X*``. It acts only on the blood moving relative to the tissue inside the wall
        and within a kernel width of it (a fluid at rest, or in a rigid motion, is left as it is) and
        holds the blood in the wall to the tissue's motion, as the drag of a porous solid (Brinkman)."""
        if not (math.isfinite(fraction) and 0.0 <= fraction < 1.0):
            raise InputError("The drag fraction must be in [0, 1).", field="drag")
        if not (math.isfinite(full_density) and full_density > 0.0):
            raise InputError("full_density must be positive.", field="full_density")
        self._drag_fraction = float(fraction)
        self._drag_full = float(full_density)
        self._drag_grids: list[list[np.ndarray]] = []
        self._Ud = np.zeros((self.solid.n_nodes, 3)) if fraction > 0.0 else np.zeros((0, 3))
        self._ones = np.ones(self.solid.n_nodes) if fraction > 0.0 else np.zeros(0)

    def _drag_setup(self) -> None:
        """Spread the node density and momentum (stencils at X*) for this step's drag."""
        if not self._drag_grids:  # dens, mom, coef, target per component (flat views)
            shape = self._grid[0].shape
            self._drag_grids = [[np.zeros(shape) for _ in range(4)] for _ in range(3)]
        U = self._Ud
        U.fill(0.0)
        self._interpolate(self._u_old, U, 1.0)
        U[self._fixed] = 0.0
        for c, name in enumerate("uvw"):
            dens, mom = self._drag_grids[c][0], self._drag_grids[c][1]
            dens.fill(0.0)
            mom.fill(0.0)
            IK.spread9(self._ones, self._ones, self._st[name], self._phi[name], dens, self._no_total, -1,
                       self._rows, 1, 1)
            np.copyto(self._val, U[:, c])
            IK.spread9(self._val, self._ones, self._st[name], self._phi[name], mom, self._no_total, -1,
                       self._rows, 1, 1)

    # ---- tether -------------------------------------------------------------------------------
    def set_tether(self, stiffness_N_per_m: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Springs to the rest positions, replacing any set before: with ``normals`` (N, 3) (unit rest
        normals) normal springs ``F_i = -k_i ((X_i - X0_i) . n_i) n_i`` (a pericardium, as spatially
        varying Robin conditions on the epicardium); without, isotropic ``F_i = -k_i (X_i - X0_i)``.
        ``k`` (N,) in N/m, 0 where free. Their stiffness is part of the step limit
        (:meth:`stiffness_bound`)."""
        self._clear_tether()
        self.add_tether(stiffness_N_per_m, normals)

    def _clear_tether(self) -> None:
        self._tidx = np.zeros(0, dtype=np.int64)
        self._tk = np.zeros(0)
        self._tn = np.zeros((0, 3))
        self._tk_all = np.zeros(self.solid.n_nodes)

    def add_tether(self, stiffness_N_per_m: np.ndarray, normals: np.ndarray | None = None) -> None:
        """:meth:`set_tether`'s springs added to those already set (a node may have several)."""
        n_nodes = self.solid.n_nodes
        k = np.asarray(stiffness_N_per_m, dtype=float)
        if k.shape != (n_nodes,) or not (np.isfinite(k).all() and (k >= 0.0).all()):
            raise InputError("The tether stiffness must be one finite value >= 0 per node.", field="tether")
        on = np.flatnonzero(k > 0.0)
        if normals is None:  # isotropic: three normal springs along the axes
            idx = np.repeat(on, 3)
            dirs = np.tile(np.eye(3), (len(on), 1))
        else:
            n = np.asarray(normals, dtype=float)
            if n.shape != (n_nodes, 3) or not np.isfinite(n).all():
                raise InputError("The tether normals must be (N, 3) and finite.", field="tether")
            idx = on
            dirs = n[on] / np.linalg.norm(n[on], axis=1)[:, None]
        self._tidx = np.concatenate([self._tidx, idx])
        self._tk = np.concatenate([self._tk, k[idx]])
        self._tn = np.concatenate([self._tn, dirs])
        self._tk_all = self._tk_all + k  # per component at most k_i from each set

    def _tether_forces(self, x: np.ndarray, F: np.ndarray) -> float:
        """Adds the tether's forces at ``x`` to ``F``; returns its energy (J)."""
        if not len(self._tk):
            return 0.0
        return float(_tether(x, self.solid.nodes0_m, self._tidx, self._tk, self._tn, F))

    # ---- sealed surface -----------------------------------------------------------------------
    def _seal(self, faces: np.ndarray | None, k: int) -> None:
        """Quadrature points on the triangles ``faces`` (solid node indices) of a wetted surface that
        carries a pressure jump (the endocardium): the surface nodes' forces are spread there, and
        those nodes move with the lumped L2 projection of the velocity interpolated there (module
        docstring, "Sealed surface")."""
        self._sealed = np.zeros(0, dtype=np.int64)
        self._qidx = np.zeros((0, 3), dtype=np.int64)
        if faces is None or len(faces) == 0:
            return
        f = np.asarray(faces, dtype=np.int64)
        if f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= self.solid.n_nodes:
            raise InputError("sealed_faces must be (F, 3) node indices of the solid.", field="sealed_faces")
        if not (isinstance(k, int) and 1 <= k <= 8):
            raise InputError("seal_points_per_edge must be an integer in [1, 8].",
                             field="seal_points_per_edge")
        bary = sub_triangle_points(k)
        x0 = self.solid.nodes0_m
        area = 0.5 * np.linalg.norm(np.cross(x0[f[:, 1]] - x0[f[:, 0]], x0[f[:, 2]] - x0[f[:, 0]]), axis=1)
        nq = len(bary)
        idx = np.repeat(f, nq, axis=0)
        b = np.tile(bary, (len(f), 1))
        w = np.repeat(area / nq, nq)
        mass = np.zeros(self.solid.n_nodes)
        np.add.at(mass, idx.reshape(-1), (b * w[:, None]).reshape(-1))
        self._qidx = idx
        self._qbary = b
        self._qc = b * w[:, None] / mass[idx]  # each node's columns sum to 1: the force is conserved
        self._sealed = np.unique(f)
        m = len(idx)
        self._qst = {c: np.zeros((m, 9), dtype=np.int32) for c in "uvw"}
        self._qphi = {c: np.zeros((m, 27)) for c in "uvw"}
        self._qrows = np.array([0, m], dtype=np.int64)
        self._qX = np.zeros((m, 3))
        self._qF = np.zeros((m, 3))
        self._qU = np.zeros((m, 3))
        self._qval = np.zeros(m)
        self._qcoef = np.full(m, 1.0 / (self.density * self.box.cell_volume))

    @property
    def n_seal_points(self) -> int:
        """Quadrature points on the sealed surface (0: none)."""
        return int(len(self._qidx))

    def _seal_stencils(self, X: np.ndarray) -> None:
        _combine(X, self._qidx, self._qbary, self._qX)
        st, ph = self._qst, self._qphi
        IK.mls_stencil9_uvw(self._qX, self._origin, self._h, self._cells, self._per, st["u"], ph["u"],
                            st["v"], ph["v"], st["w"], ph["w"])

    def _seal_velocity(self, fields: list[list[np.ndarray]], weights: tuple[float, ...],
                       out: np.ndarray) -> None:
        """``out`` at the sealed nodes := the lumped projection of sum_k weights[k] I[fields[k]] at the
        points (stencils as left by :meth:`_seal_stencils`)."""
        qU = self._qU
        qU.fill(0.0)
        for flds, wt in zip(fields, weights, strict=True):
            for c, name in enumerate("uvw"):
                IK.interpolate9(flds[c], self._qst[name], self._qphi[name], self._qval)
                if wt != 1.0:
                    self._qval *= wt
                qU[:, c] += self._qval
        out[self._sealed] = 0.0
        _scatter(qU, self._qidx, self._qc, out)

    # ---- tension ------------------------------------------------------------------------------
    def set_tension(self, Ta_kPa_per_tet: np.ndarray | float | None) -> None:
        """Hold the active tension ``Ta_kPa_per_tet`` (one value per tet, or one value; kPa; None:
        none) from the next step on (replaces a callable given to the constructor)."""
        self._tension_fn = None
        self._store_tension(Ta_kPa_per_tet)

    def _store_tension(self, ta: np.ndarray | float | None) -> None:
        if ta is None:
            self._active = False
            return
        arr = np.asarray(ta, dtype=np.float64)
        if arr.shape not in ((), (1,), self._ta_Pa.shape):
            raise InputError(f"The tension must be one value or one per tet ({self._ta_Pa.size}).",
                             field="tension")
        np.multiply(arr, 1e3, out=self._ta_Pa)
        if not math.isfinite(float(self._ta_Pa.sum())):
            raise InputError("The tension must be finite.", field="tension")
        self._active = True

    @property
    def tension_kPa(self) -> np.ndarray | None:
        """The active tension per tet (kPa) of the last step (or set), None when passive."""
        return self._ta_Pa / 1e3 if self._active else None

    # ---- coupling -----------------------------------------------------------------------------
    def _allocate(self, fluid: FluidSolver) -> None:
        self._grid = [np.zeros(fluid.box.padded_shape) for _ in range(3)]

    def _stencils(self, X: np.ndarray) -> None:
        st, ph = self._st, self._phi
        IK.mls_stencil9_uvw(X, self._origin, self._h, self._cells, self._per, st["u"], ph["u"], st["v"],
                            ph["v"], st["w"], ph["w"])

    def _interpolate(self, fields: list[np.ndarray], out: np.ndarray, weight: float) -> None:
        for c, f in enumerate("uvw"):
            IK.interpolate9(fields[c], self._st[f], self._phi[f], self._val)
            if weight != 1.0:
                self._val *= weight
            out[:, c] += self._val

    def _check(self, x: np.ndarray, step: int, time_s: float) -> None:
        if not math.isfinite(float(x.sum())):
            raise SolverDiverged(f"Myocardium nodes are not finite at step {step}.", step=step,
                                 time_s=time_s, cause="nan")

    def _midpoint(self, dt: float, step: int, time_s: float) -> None:
        """X* = X^n + dt/2 I[u^n](X^n), the tension at t^n + dt/2 and F(X*) (stencils left at X*)."""
        sol = self.solid
        np.copyto(self._x0, sol.x)
        np.copyto(self._xs, sol.x)
        if self._ready_step == step:
            self._U.fill(0.0)
            self._stencils(sol.x)
            self._interpolate(self._u_old, self._U, 1.0)
            if self._qidx.shape[0]:
                self._seal_stencils(sol.x)
                self._seal_velocity([self._u_old], (1.0,), self._U)
            self._U[self._fixed] = 0.0
            self._U *= 0.5 * dt
            self._xs += self._U
        self._check(self._xs, step, time_s)
        if self._tension_fn is not None:
            self._store_tension(self._tension_fn(time_s + 0.5 * dt))
        self._stencils(self._xs)
        if self._qidx.shape[0]:
            self._seal_stencils(self._xs)
        ta = self._ta_Pa if self._active else self._no_ta
        scaled = self._active and (self._beta > 0.0 or self._inv_vmax > 0.0)
        if scaled or self._inv_vmax > 0.0:  # the rate is followed while passive too
            t_mid = time_s + 0.5 * dt
            dt_r = t_mid - self._rate_t if math.isfinite(self._rate_t) else 0.0
            alpha = 1.0 if self._filter_s == 0.0 else min(1.0, max(dt_r, 0.0) / self._filter_s)
            if self._inv_vmax > 0.0:
                self._rate_t = t_mid
            _active_factor(self._xs, sol.tets, sol._grads, sol.fibres, self._beta, self._ta_Pa,
                           self._ta_eff, self._lam_prev, self._rate, dt_r, self._inv_vmax, self._curvature,
                           alpha)
            if scaled:
                ta = self._ta_eff
        self.elastic_energy_J = sol._eval(self._xs, self._F, 1, ta, 0)  # passive + active, one pass
        self.elastic_energy_J += self._tether_forces(self._xs, self._F)
        jmin = float(sol._stats[0])
        if not (jmin > 0.0 and math.isfinite(self.elastic_energy_J)):
            cause = "inverted" if jmin <= 0.0 else "nan"
            raise SolverDiverged(f"Myocardium at step {step}: min det F = {jmin:.3g}, energy "
                                 f"{self.elastic_energy_J:.3g} J ({cause}).", step=step, time_s=time_s,
                                 cause=cause)
        self._F[self._fixed] = 0.0
        if self._qidx.shape[0]:
            _combine(self._F, self._qidx, self._qc, self._qF)
            self._F[self._sealed] = 0.0

    def __call__(self, stage: Substep) -> None:
        # the force is held over the RK3 substeps: spread once a step into the cached grids, added in
        # every substep (the IB's cost is dominated by the node loops, not by these grid additions)
        if stage.substep == 0:
            self._midpoint(stage.dt_substep_s / self._alpha0, stage.step, stage.time_s)
            for c, name in enumerate("uvw"):
                g = self._grid[c]
                g.fill(0.0)
                np.copyto(self._val, self._F[:, c])
                IK.spread9(self._val, self._coef, self._st[name], self._phi[name], g, self._no_total, -1,
                           self._rows, 1, 1)
                if self._qidx.shape[0]:
                    np.copyto(self._qval, self._qF[:, c])
                    IK.spread9(self._qval, self._qcoef, self._qst[name], self._qphi[name], g,
                               self._no_total, -1, self._qrows, 1, 1)
            if self._drag_fraction > 0.0:
                self._drag_setup()
        for g, f in zip(self._grid, (stage.fx, stage.fy, stage.fz), strict=True):
            f += g
        if self._drag_fraction > 0.0:
            inv = 1.0 / stage.dt_substep_s
            for c, (u, f) in enumerate(zip((stage.u, stage.v, stage.w), (stage.fx, stage.fy, stage.fz),
                                           strict=True)):
                if not (u.flags.c_contiguous and f.flags.c_contiguous):  # flat views, not copies
                    raise RuntimeError("The tissue drag needs C-contiguous velocity and force arrays.")
                d = self._drag_grids[c]
                _drag(d[0].ravel(), d[1].ravel(), self._drag_fraction, self._drag_full, d[2].ravel(),
                      d[3].ravel(), u.ravel(), f.reshape(-1), inv, stage.substep == 0)

    def _after_step(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        new = [fluid.padded[n] for n in "uvw"]
        U = self._U
        U.fill(0.0)
        self._interpolate(self._u_old, U, 0.5)
        self._interpolate(new, U, 0.5)
        if self._qidx.shape[0]:
            self._seal_velocity([self._u_old, new], (0.5, 0.5), U)
        U[self._fixed] = 0.0
        x = self._xn
        np.multiply(U, dt_s, out=x)
        x += self._x0
        self._check(x, step, time_s)
        sol = self.solid
        np.copyto(sol.x, x)
        np.copyto(sol.v, U)
        sol.time_s = time_s
        sol.energy_J = self.elastic_energy_J
        for c in range(3):
            np.copyto(self._u_old[c], new[c])
        self._ready_step = step + 1

    # ---- diagnostics --------------------------------------------------------------------------
    def node_velocity(self, fields: list[np.ndarray]) -> np.ndarray:
        """The velocity (N, 3) the nodes take from the padded ``fields`` (u, v, w) at their current
        positions: MLS-interpolated at each node, the lumped projection of the values at the points
        on the sealed surface, zero at clamped nodes (leaves the stencils at ``solid.x``; call it
        between steps, not inside one)."""
        out = np.zeros((self.solid.n_nodes, 3))
        self._stencils(self.solid.x)
        self._interpolate(fields, out, 1.0)
        if self._qidx.shape[0]:
            self._seal_stencils(self.solid.x)
            self._seal_velocity([fields], (1.0,), out)
        out[self._fixed] = 0.0
        return out

    def stiffness_bound(self) -> float:
        """``lam`` (1/s^2): a bound of the largest eigenvalue of the IB's explicit force operator
        ``(rho h^3)^-1 S K I`` at the current positions and tension (module docstring): the node
        stiffnesses ``k_i = sum_{e ni i} V0_e A_e gamma_e`` of the solid's element bounds (without
        the bulk term, which the incompressible fluid carries) spread onto the grid, the largest."""
        sol = self.solid
        p = sol._p.copy()
        p[4] = 0.0
        ta = self._ta_Pa if self._active else self._no_ta
        stats = np.zeros(3)
        bw = np.zeros((sol.n_tets, 3))
        SK.solid_forces(sol.x, sol.tets, sol._grads, sol.volume0_m3, sol._gamma, sol.fibres, p,
                        sol.material.density_kg_per_m3, 1, ta, 0, sol._vn0, np.zeros(sol.n_nodes),
                        np.zeros((sol.n_tets, 3, 3)), bw, 1, np.zeros_like(sol.x), stats)
        k = np.zeros(sol.n_nodes)
        np.add.at(k, sol.tets.reshape(-1), np.repeat(sol.volume0_m3 * bw[:, 0] * sol._gamma, 4))
        if len(self._tk):
            k += self._tk_all
        k[sol.clamped] = 0.0
        lam = 0.0
        grid = np.zeros(self.box.padded_shape)
        idx, phi = np.zeros((sol.n_nodes, 27, 3), dtype=np.int64), np.zeros((sol.n_nodes, 27))
        for f in "uvw":
            IK.mls_weights(sol.x, self._origin, self._h, self._cells, self._off[f], self._per, idx, phi,
                           self._dphi, False)
            aphi = np.abs(phi)
            grid.fill(0.0)
            IK.spread(k * aphi.sum(axis=1), self._coef, idx, aphi, grid)
            lam = max(lam, float(grid.max()))
        return lam

    def time_step_estimate(self, safety: float = 0.5) -> float:
        """``safety * 2 / sqrt(lam)``, ``lam`` :meth:`stiffness_bound` at the current positions and
        tension (a callable tension evaluated at ``solid.time_s``)."""
        if not (math.isfinite(safety) and safety > 0.0):
            raise InputError("safety must be positive.", field="safety")
        if self._tension_fn is not None:
            self._store_tension(self._tension_fn(self.solid.time_s))
        lam = self.stiffness_bound()
        if not math.isfinite(lam):
            raise SolverDiverged("The myocardium's stiffness bound is not finite.", time_s=self.solid.time_s,
                                 cause="nan")
        return math.inf if lam <= 0.0 else safety * 2.0 / math.sqrt(lam)

    def force_on_fluid(self) -> np.ndarray:
        """Total force (N) the solid put on the fluid in the last step (its free nodes' forces at X*)."""
        return self._F.sum(axis=0) + self._qF.sum(axis=0) if self._qidx.shape[0] else self._F.sum(axis=0)


class ActiveMembranes(ImmersedMembranes):
    """:class:`ImmersedMembranes` with, per network, an optional ``extra_forces(x, out)`` hook that adds
    forces (N) at the midpoint positions ``x`` (N, 3) into ``out`` (N, 3) (e.g. the active tension of
    the left atrium, :func:`solver.electrophysiology.tension.active_nodal_forces` times 1e-3 on the m
    positions x 1e3); the hooks' forces on clamped nodes are not spread either. ``extra_forces`` is a
    list with one callable or None per network."""

    def __init__(self, box: Box, networks: list[SpringNetwork], density_kg_per_m3: float,
                 volume_modulus_Pa: float = 0.0, extra_forces: list[ExtraForces | None] | None = None):
        super().__init__(box, networks, density_kg_per_m3, volume_modulus_Pa)
        extra = list(extra_forces) if extra_forces is not None else [None] * len(networks)
        if len(extra) != len(networks):
            raise InputError("Give one extra_forces entry (callable or None) per network.",
                             field="extra_forces")
        self.extra_forces = extra

    def _midpoint(self, dt: float, step: int) -> None:
        super()._midpoint(dt, step)
        for hook, st in zip(self.extra_forces, self._state, strict=True):
            if hook is not None:
                hook(st.xs, st.F)
                st.F[st.fixed] = 0.0
