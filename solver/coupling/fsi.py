"""Fluid-structure coupling of deformable bodies (spring networks) through the MLS immersed boundary.

Two schemes (``FSICoupler(..., scheme=...)``):

``"explicit"`` (the default, the first draft): one coupled step of size dt, loosely coupled::

    1. fluid RK3 step: in every substep the IB imposes the current node velocities at the markers
    2. loads F_f = (-p n + tau . n) A per face from the new fluid fields (both wet sides)
    3. nodal loads: a third of each face's load to each of its nodes
    4. every spring network advances by dt with those loads held constant (sub-cycled at its own
       stability limit; clamped nodes stay put)

The structure lags the fluid by one step; for light membranes (mass per area small against rho_f
times a body length) this is subject to the added-mass instability, reported as
:class:`solver.errors.SolverDiverged`.

``"immersed_boundary"`` (Peskin's classical IB, :class:`ImmersedMembranes`): the membrane nodes are
Lagrangian points that move with the interpolated fluid velocity and whose elastic force is spread
into the fluid as a body force. The membrane carries no inertia of its own: its mass is that of the
fluid it occupies (density ratio 1; a physiological membrane of 1100 kg/m^3 in blood of 1060 kg/m^3
has an excess of 0.04 kg/m^2 per mm of thickness, neglected), so there is no added-mass
instability. With ``I`` the MLS interpolation at the nodes, ``S`` its transpose (spreading, total
force and torque exact), ``F(X) = -dE/dX`` the network's internal force (N), ``rho`` the fluid's
density and ``h^3`` the cell volume, one fluid step of size dt is (the formally second-order
midpoint scheme of Lai & Peskin 2000 / Peskin 2002, section 7)::

    X*      = X^n + dt/2 I[u^n](X^n)
    f       = S[F(X*) + F_V(X*)](X*) / (rho h^3)            (acceleration, held in all 3 RK3 substeps)
    u^{n+1} = fluid step with the body force f
    X^{n+1} = X^n + dt I[(u^n + u^{n+1}) / 2](X*)

``F_V = -kV (V - V_ref) / V_ref dV/dX`` is an optional volume penalty (``volume_modulus_Pa`` = kV;
V_ref = the enclosed volume when the coupler is built) against the leak of the IB: the interpolated
velocity of a discretely divergence-free field is not divergence-free, so a closed membrane with a
pressure jump across it loses volume; the penalty adds the interior pressure ``kV (V_ref - V) /
V_ref`` that cancels the jump, so the volume settles at ``(V_ref - V) / V_ref ~ dp / kV``.
Clamped nodes do not move and their force is not spread (the support, e.g. a rigid root given in
``extra_bodies``, carries it). The force on the fluid is explicit in X, so the step is limited by
the membrane's stiffness (not its mass): dt of the order of ``sqrt(rho h^3 / k)`` for a spring
stiffness k (measured in ``docs/validation-fsi.md``).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidSolver, Substep
from solver.grid.box import Box
from solver.ib import DeformableBody, ImmersedBoundary, LoadEvaluator
from solver.ib import kernels as IK
from solver.ib.forcing import field_offset
from solver.structure import SpringNetwork
from solver.structure.kernels import surface_volume
from solver.structure.mesh import enclosed_volume

FSI_SCHEMES = ("explicit", "immersed_boundary")


@dataclass(frozen=True)
class CouplingDiagnostics:
    step: int
    time_s: float
    structure_substeps: int
    max_node_speed_m_per_s: float
    max_wss_Pa: float


@njit(cache=True)
def add_volume_penalty(x, faces, kv, v_ref, out):
    """``out += -kV (V - V_ref) / V_ref dV/dx`` for the closed surface (x, faces); returns V."""
    vol = surface_volume(x, faces)
    s = -kv * (vol - v_ref) / v_ref / 6.0
    for f in range(faces.shape[0]):
        i = (faces[f, 0], faces[f, 1], faces[f, 2])
        for j in range(3):
            p, q, r = i[j], i[(j + 1) % 3], i[(j + 2) % 3]
            # dV/dx_p = (x_q x x_r) / 6
            out[p, 0] += s * (x[q, 1] * x[r, 2] - x[q, 2] * x[r, 1])
            out[p, 1] += s * (x[q, 2] * x[r, 0] - x[q, 0] * x[r, 2])
            out[p, 2] += s * (x[q, 0] * x[r, 1] - x[q, 1] * x[r, 0])
    return vol


@dataclass
class _NodeState:
    """Work arrays of one network's nodes (preallocated): MLS stencils per field, X^n, X*, the
    force at X*, the interpolated velocity, the new positions, clamped node indices."""

    idx: dict[str, np.ndarray]
    phi: dict[str, np.ndarray]
    dphi: np.ndarray
    x0: np.ndarray
    xs: np.ndarray
    xn: np.ndarray
    F: np.ndarray
    U: np.ndarray
    val: np.ndarray
    coef: np.ndarray
    fixed: np.ndarray
    v_ref: float
    closed: bool

    @classmethod
    def empty(cls, net: SpringNetwork, coef: float, v_ref: float, closed: bool) -> _NodeState:
        n = net.mesh.n_nodes
        z3 = lambda: np.zeros((n, 3))  # noqa: E731
        return cls({f: np.zeros((n, 27, 3), dtype=np.int64) for f in "uvw"},
                   {f: np.zeros((n, 27)) for f in "uvw"}, np.zeros((1, 27, 3)), net.x.copy(), net.x.copy(),
                   z3(), z3(), z3(), np.zeros(n), np.full(n, coef), np.flatnonzero(net.clamped), v_ref,
                   closed)


_POOL: tuple[int, ThreadPoolExecutor] | None = None  # (workers, pool) of advance_networks


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL[0] != workers:
        if _POOL is not None:
            _POOL[1].shutdown(wait=True)
        _POOL = (workers, ThreadPoolExecutor(max_workers=workers, thread_name_prefix="structure"))
    return _POOL[1]


def advance_networks(networks: list[SpringNetwork], dt: float, loads: list[np.ndarray]) -> list[int]:
    """``net.advance(dt, load)`` for every network; returns their substep counts.

    With more than one network and numba's thread count T > 1, the networks advance concurrently in
    a pool of min(T, count) Python threads, the largest first (the implicit step's Numba kernel
    releases the GIL; the bodies are independent, so the results are the same bit for bit as one
    after another). All of them advance before an error of one (the first network's, in the list's
    order) is raised; one after another, the networks after a failing one would not advance."""
    if len(loads) != len(networks):
        raise InputError("Give one load array per network.", field="loads")
    threads = numba.get_num_threads()
    if threads <= 1 or len(networks) <= 1:
        return [net.advance(dt, nl) for net, nl in zip(networks, loads, strict=True)]
    pool = _pool(min(threads, len(networks)))
    order = sorted(range(len(networks)), key=lambda k: -networks[k].mesh.n_nodes)
    futures = {k: pool.submit(networks[k].advance, dt, loads[k]) for k in order}
    wait(futures.values())
    return [futures[k].result() for k in range(len(networks))]


class PeskinHooks:
    """The part every Peskin-type immersed body shares: registration on a fluid (the spreading forcing
    and the position update after each step) and ``u^n``, the fluid velocity the next step's midpoint
    interpolates. Subclasses set ``box`` and ``_what`` (for messages) and define ``__call__`` and
    ``_after_step``; :meth:`_allocate` adds their own per-fluid arrays."""

    box: Box
    _what = "body"
    _were = "was"
    _fluid: FluidSolver | None = None
    _alpha0 = 1.0
    _ready_step = -1
    _u_old: list[np.ndarray]

    def _allocate(self, fluid: FluidSolver) -> None:
        """Per-fluid work arrays beyond ``u^n`` (none here)."""

    def attach(self, fluid: FluidSolver) -> None:
        """Register the spreading forcing and the position update (post-step hook) on ``fluid``; the
        fluid's velocity at this moment is ``u^0`` (set it before attaching, or call :meth:`sync`)."""
        if fluid.box is not self.box and fluid.box.cells != self.box.cells:
            raise InputError(f"The {self._what} {self._were} built for another box.", field="box")
        self._fluid = fluid
        self._alpha0 = fluid.stepping.coefficients.alpha[0]
        self._u_old = [np.zeros(fluid.box.padded_shape) for _ in range(3)]
        self._allocate(fluid)
        self.sync()
        fluid.add_forcing(self)  # type: ignore[arg-type]
        fluid.add_post_step(self._after_step)

    def sync(self) -> None:
        """Take the fluid's current velocity as ``u^n`` (after changing it outside ``advance``)."""
        fl = self._fluid
        if fl is None:
            raise InputError(f"attach the {self._what} to a fluid first.", field="fluid")
        for c, name in enumerate("uvw"):
            np.copyto(self._u_old[c], fl.padded[name])
        self._ready_step = fl.step_count

    def _after_step(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        raise NotImplementedError


class ImmersedMembranes(PeskinHooks):
    """Peskin-type immersed boundary for spring networks (see the module docstring); register with
    :meth:`attach` (before any direct-forcing IB of rigid bodies, so that its force is honoured).

    After every fluid step the networks' ``x`` hold ``X^{n+1}`` and ``v`` the nodes' velocity of the
    step; ``volumes_m3`` the enclosed volume of each closed network (NaN for open ones) at ``X*``.
    """

    _what = "membranes"
    _were = "were"

    def __init__(self, box: Box, networks: list[SpringNetwork], density_kg_per_m3: float,
                 volume_modulus_Pa: float = 0.0):
        if not networks:
            raise InputError("Give at least one spring network.", field="networks")
        if not (math.isfinite(volume_modulus_Pa) and volume_modulus_Pa >= 0.0):
            raise InputError("volume_modulus_Pa must be finite and >= 0.", field="volume_modulus_Pa")
        self.box = box
        self.networks = networks
        self.density = float(density_kg_per_m3)
        self.volume_modulus_Pa = float(volume_modulus_Pa)
        self._origin = np.asarray(box.origin, dtype=float)
        self._h = np.asarray(box.spacing, dtype=float)
        self._cells = np.asarray(box.cells, dtype=np.int64)
        self._per = np.array([1 if box.is_periodic(a) else 0 for a in range(3)], dtype=np.int64)
        self._off = {f: field_offset(f) for f in "uvw"}
        self._state: list[_NodeState] = []
        for net in networks:
            v_ref = enclosed_volume(net.x, net.mesh.faces)
            closed = not net.mesh.boundary_nodes.any() and v_ref > 0.0
            if self.volume_modulus_Pa > 0.0 and not closed:
                raise InputError("The volume penalty needs closed, outward-oriented networks.",
                                 field="volume_modulus_Pa")
            self._state.append(_NodeState.empty(net, 1.0 / (self.density * box.cell_volume), v_ref, closed))
        self.volumes_m3 = np.full(len(networks), np.nan)
        self.elastic_energy_J = 0.0
        self._u_old = []

    def _stencils(self, st: _NodeState, X: np.ndarray) -> None:
        for f in "uvw":
            IK.mls_weights(X, self._origin, self._h, self._cells, self._off[f], self._per, st.idx[f],
                           st.phi[f], st.dphi, False)

    def _interpolate(self, st: _NodeState, fields: list[np.ndarray], out: np.ndarray, weight: float) -> None:
        for c, f in enumerate("uvw"):
            IK.interpolate(fields[c], st.idx[f], st.phi[f], st.val)
            if weight != 1.0:
                st.val *= weight
            out[:, c] += st.val

    def _midpoint(self, dt: float, step: int) -> None:
        """X* = X^n + dt/2 I[u^n](X^n) and F(X*) (stencils left at X*)."""
        have_old = self._ready_step == step
        energy = 0.0
        for k, (net, st) in enumerate(zip(self.networks, self._state, strict=True)):
            np.copyto(st.x0, net.x)
            np.copyto(st.xs, net.x)
            if have_old:
                st.U.fill(0.0)
                self._stencils(st, net.x)
                self._interpolate(st, self._u_old, st.U, 1.0)
                st.U[st.fixed] = 0.0
                st.U *= 0.5 * dt
                st.xs += st.U
            if not np.isfinite(st.xs).all():
                raise SolverDiverged(f"Membrane nodes are not finite at step {step}.", step=step,
                                     time_s=net.time_s, cause="nan")
            self._stencils(st, st.xs)
            energy += net.forces(st.xs, st.F)
            if st.closed:
                if self.volume_modulus_Pa > 0.0:
                    self.volumes_m3[k] = add_volume_penalty(st.xs, net.mesh.faces, self.volume_modulus_Pa,
                                                            st.v_ref, st.F)
                else:
                    self.volumes_m3[k] = enclosed_volume(st.xs, net.mesh.faces)
            st.F[st.fixed] = 0.0
        self.elastic_energy_J = energy

    def __call__(self, stage: Substep) -> None:
        if stage.substep == 0:
            self._midpoint(stage.dt_substep_s / self._alpha0, stage.step)
        for st in self._state:
            for c, (name, f) in enumerate(zip("uvw", (stage.fx, stage.fy, stage.fz), strict=True)):
                np.copyto(st.val, st.F[:, c])
                IK.spread(st.val, st.coef, st.idx[name], st.phi[name], f)

    def _after_step(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        new = [fluid.padded[n] for n in "uvw"]
        for net, st in zip(self.networks, self._state, strict=True):
            U = st.U
            U.fill(0.0)
            self._interpolate(st, self._u_old, U, 0.5)
            self._interpolate(st, new, U, 0.5)
            U[st.fixed] = 0.0
            x = st.xn
            np.multiply(U, dt_s, out=x)
            x += st.x0
            if not np.isfinite(x).all():
                raise SolverDiverged(f"Membrane nodes are not finite at step {step}.", step=step,
                                     time_s=time_s, cause="nan")
            net.set_positions(x, U)
            net.time_s = time_s
        for c in range(3):
            np.copyto(self._u_old[c], new[c])
        self._ready_step = step + 1

    def time_step_estimate(self, safety: float = 0.5) -> float:
        """``safety * sqrt(rho h^3 / k_max)``: the explicit-force limit of this scheme, ``k_max`` the
        largest small-strain edge stiffness of the networks (N/m), ``h^3`` the cell volume. Measured
        (``docs/validation-fsi.md``, 20^3, linear springs): stable at 0.85 (E h = 10 N/m) and 0.67
        (100 N/m) of the square root, unstable at 1.7 and 1.35. Fung springs stiffen with strain and
        bending and the volume penalty add stiffness: keep a margin."""
        k_max = max(float(net.edge_stiffness_N_per_m.max()) for net in self.networks)
        return safety * math.sqrt(self.density * self.box.cell_volume / k_max)

    def force_on_fluid(self, k: int) -> np.ndarray:
        """Total force (N) network ``k`` puts on the fluid (its free nodes' elastic + penalty force)."""
        return self._state[k].F.sum(axis=0)


class FSICoupler:
    """Couples ``fluid`` with deformable ``networks`` (and any other IB bodies in ``extra_bodies``).

    ``scheme="explicit"`` (default) or ``"immersed_boundary"`` (module docstring). ``sides`` are the
    wet sides of each deformable surface for the loads ((+1, -1) for membranes wetted on both faces,
    (+1,) for a closed body whose normals point into the fluid outside); the immersed-boundary scheme
    evaluates them after each step for the diagnostics (``evaluate_loads=False`` skips that).
    ``volume_modulus_Pa`` is the immersed-boundary scheme's volume penalty (closed networks only).
    """

    def __init__(self, fluid: FluidSolver, networks: list[SpringNetwork], extra_bodies: list | None = None,
                 sides: tuple[int, ...] = (1, -1), iterations: int = 2, probe_cells: float = 1.5,
                 scheme: str = "explicit", volume_modulus_Pa: float = 0.0, evaluate_loads: bool = True):
        if not networks:
            raise InputError("Give at least one spring network.", field="networks")
        if scheme not in FSI_SCHEMES:
            raise InputError(f"scheme must be one of {FSI_SCHEMES}, got {scheme!r}.", field="scheme")
        if scheme == "explicit" and volume_modulus_Pa != 0.0:
            raise InputError("volume_modulus_Pa is an option of the immersed_boundary scheme (the explicit "
                             "scheme uses the network's own volume term).", field="volume_modulus_Pa")
        self.fluid = fluid
        self.networks = networks
        self.scheme = scheme
        self.evaluate_loads = evaluate_loads or scheme == "explicit"
        rho = fluid.fluid.density_kg_per_m3
        self.membranes: ImmersedMembranes | None = None
        self.ib: ImmersedBoundary | None
        if scheme == "explicit":
            bodies = [DeformableBody(n) for n in networks] + list(extra_bodies or [])
            self.ib = ImmersedBoundary(fluid.box, bodies, iterations=iterations, density_kg_per_m3=rho)
            fluid.add_forcing(self.ib)
        else:
            self.membranes = ImmersedMembranes(fluid.box, networks, rho, volume_modulus_Pa)
            self.membranes.attach(fluid)
            self.ib = None
            if extra_bodies:
                self.ib = ImmersedBoundary(fluid.box, list(extra_bodies), iterations=iterations,
                                           density_kg_per_m3=rho)
                fluid.add_forcing(self.ib)
        self.loads = [LoadEvaluator(fluid.box, n.mesh.n_faces, probe_cells, sides) for n in networks]
        self._node_loads = [np.zeros_like(n.x) for n in networks]
        self._face = [(np.zeros((n.mesh.n_faces, 3)), np.zeros((n.mesh.n_faces, 3)),
                       np.zeros((n.mesh.n_faces, 3)), np.zeros(n.mesh.n_faces)) for n in networks]
        self.step_count = 0

    def _markers(self, k: int):
        if self.scheme == "explicit":
            assert self.ib is not None
            mk = self.ib.markers
            s, e = mk.ranges[k]
            return mk.X[s:e], mk.normal[s:e], mk.area[s:e]
        net = self.networks[k]
        X, U, nrm, area = self._face[k]
        IK.face_markers(net.x, net.v, net.mesh.faces, 0, X, U, nrm, area)
        return X, nrm, area

    def step(self, dt: float) -> CouplingDiagnostics:
        """One fluid step of ``dt`` with the coupling (and the loads); the whole step, the fluid's
        diagnostics included, runs with the fluid's ``threads`` (if it set any)."""
        fl = self.fluid
        previous = numba.get_num_threads()
        if fl.threads:
            numba.set_num_threads(fl.threads)
        try:
            return self._step(dt)
        finally:
            numba.set_num_threads(previous)

    def _step(self, dt: float) -> CouplingDiagnostics:
        fl = self.fluid
        fl.advance(steps=1, dt=dt)
        subs = 0
        wss = 0.0
        rho, nu = fl.fluid.density_kg_per_m3, fl.nu
        for k, (net, ev, nl) in enumerate(zip(self.networks, self.loads, self._node_loads, strict=True)):
            if self.evaluate_loads:
                X, nrm, area = self._markers(k)
                ev.evaluate(fl.padded, X, nrm, area, rho, nu)
                wss = max(wss, float(ev.wss_Pa.max()))
            if self.scheme == "explicit":
                IK.faces_to_nodes(ev.force_N, net.mesh.faces, nl)
        if self.scheme == "explicit":  # (the loads read the IB's markers, not the networks: same loads)
            subs = sum(advance_networks(self.networks, dt, self._node_loads))
        self.step_count += 1
        vmax = max(float(np.abs(n.v).max()) for n in self.networks)
        if not math.isfinite(vmax):
            raise SolverDiverged(f"Structure velocity is not finite at step {self.step_count}.",
                                 step=self.step_count, time_s=fl.time_s, cause="nan")
        return CouplingDiagnostics(self.step_count, fl.time_s, subs, vmax, wss)
