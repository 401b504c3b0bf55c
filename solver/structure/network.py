"""Spring network on a triangle mesh (Fedosov-type potentials): the structural model of thin tissue.

Newton's law per node (the paper's eq. for ``m_n x_n''``)::

    m_n x_n'' = F_n^ext + F_n^int - damping m_n x_n',    F^int = -dE/dx

with ``E`` the sum of Fung edge springs, dihedral bending and an optional global volume term
(:mod:`solver.structure.kernels`). Masses are lumped: each face gives a third of
``density * thickness * area`` to each of its nodes. Two integrators (``integrator=``):

- ``"verlet"`` (default): velocity Verlet, explicit, sub-cycled inside a fluid step: the substep is
  ``safety * 2 / sqrt(lambda)``, where ``lambda`` is a Gershgorin upper bound of the largest eigenvalue
  of ``M^-1 K`` at the current positions (so the stated stability limit ``dt < 2 / omega_max`` of the
  undamped scheme holds with margin).
- ``"implicit"`` (backward Euler, first order, dissipates the unresolved stiff modes) or
  ``"trapezoidal"`` (Newmark average acceleration, second order, no numerical damping): one step per
  :meth:`SpringNetwork.advance` call whatever ``dt``, Newton on ``x_1`` with the positive-projected
  tangent stiffness, each linear system ``(1 + c g dt) M + b dt^2 K`` solved matrix-free by CG
  (:func:`solver.structure.kernels.implicit_step`), preconditioned by its 3 x 3 node blocks
  (``linear_solver="cg"``) or by the sparse LU factors of the assembled system of a former step
  (``linear_solver="factorised"``, :mod:`solver.structure.linear`).
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import InputError, SolverDiverged
from solver.structure import kernels as K
from solver.structure.linear import NO_FACTORS, FactorisedPreconditioner
from solver.structure.material import POISSON_RATIO_NETWORK, MembraneMaterial
from solver.structure.mesh import TriangleMesh, enclosed_volume, face_geometry

#: (b0, b1, g0, g1) of ``x_1 = x_0 + dt v_0 + dt^2 (b0 a_0 + b1 a_1)``, ``v_1 = v_0 + dt (g0 a_0 + g1 a_1)``
INTEGRATORS = {"verlet": (0.0, 0.0, 0.0, 0.0), "implicit": (0.0, 1.0, 0.0, 1.0),
               "trapezoidal": (0.25, 0.25, 0.5, 0.5)}
#: preconditioners of the implicit integrators' CG (``SpringNetwork(linear_solver=...)``)
LINEAR_SOLVERS = ("cg", "factorised")


def substep_count(dt: float, dt_stable: float, max_substeps: int, time_s: float, what: str) -> int:
    """Explicit substeps for a step ``dt`` under the stable step ``dt_stable`` (1 if unbounded);
    :class:`SolverDiverged` (cause "stiffness") naming ``what`` if more than ``max_substeps``."""
    nsub = 1 if not math.isfinite(dt_stable) else max(1, math.ceil(dt / dt_stable))
    if nsub > max_substeps:
        raise SolverDiverged(f"{what} needs {nsub} substeps (stable step {dt_stable:.3g} s) for a step of "
                             f"{dt:.3g} s at t = {time_s:.6g} s: too stiff or too strained.",
                             time_s=time_s, cause="stiffness")
    return nsub


class SpringNetwork:
    """State and parameters of one deformable body.

    Parameters
    ----------
    mesh : the stress-free configuration (rest lengths, rest dihedral angles, rest volume).
    material : :class:`MembraneMaterial`.
    thickness_m : a number or one value per node (graded thickness).
    fibre_direction : None (isotropic: mean of fibre and cross values), a (3,) vector, or (F, 3) per face.
    clamped : boolean mask of nodes that do not move under forces (sutured, frozen, prescribed).
    volume_modulus_Pa : ``kV`` of the global volume term (closed surfaces only; 0 disables it).
    stiffness_factor : multiplies every stiffness (kept separate so a sweep can reuse a material).
    integrator : ``"verlet"`` (explicit, sub-cycled at the stability limit; the default),
        ``"implicit"`` (backward Euler) or ``"trapezoidal"`` (Newmark average acceleration): one step
        per ``advance`` call. May be changed between calls (``net.integrator = "implicit"``).
    newton_iterations, newton_tolerance : implicit integrators: at most this many Newton iterations
        per step, fewer once the (preconditioned) residual has fallen by ``newton_tolerance``. The
        default, 1, is the linearly implicit scheme (one linear solve per step).
    linear_tolerance, max_linear_iterations : relative residual and iteration cap of each CG solve.
        Defaults (1e-3, 500) are what a fluid step needs: on a leaflet-like sphere (E = 2 MPa, 0.2 mm
        edges) at a 0.22 ms step, with block Jacobi (``linear_solver="cg"``) ~130 CG iterations,
        positions within 1 % of a converged backward Euler solve; 20 iterations there are unstable, 50
        give 17 % errors. With the factorised preconditioner: 1-2 iterations.
    linear_solver : preconditioner of that CG: ``"factorised"`` (the default: the sparse LDL^T factors
        of the assembled system, volume term left out, of a former step; refactorised before the next
        step when a step needed more than ``refactor_iterations`` CG iterations per Newton iteration,
        or when dt or the integrator changed; if a factorisation fails, block Jacobi for that step) or
        ``"cg"`` (the inverse 3 x 3 node blocks, matrix-free only). The CG and its stopping test are the
        same (on the current system, in the block-Jacobi norm); only the preconditioner differs. With
        the factors the CG converges in 1-2 iterations where block Jacobi needs hundreds or stops at the
        cap; a factorisation costs ~0.2 s at 2.5k nodes and ~1.6 s at 10k nodes (8M entries of L, 32 MB),
        once: measured in ``docs/performance-ib.md``.

    After an implicit ``advance``: ``last_newton_iterations``, ``last_linear_iterations`` (CG total),
    ``factorisations`` (``"factorised"``: how many so far).
    """

    def __init__(self, mesh: TriangleMesh, material: MembraneMaterial, thickness_m: float | np.ndarray,
                 fibre_direction: np.ndarray | None = None, clamped: np.ndarray | None = None,
                 volume_modulus_Pa: float = 0.0, stiffness_factor: float = 1.0, integrator: str = "verlet",
                 newton_iterations: int = 1, newton_tolerance: float = 1e-6, linear_tolerance: float = 1e-3,
                 max_linear_iterations: int = 500, linear_solver: str = "factorised",
                 refactor_iterations: int = 10):
        self.mesh = mesh
        self.material = material
        n, nf = mesh.n_nodes, mesh.n_faces
        h = np.broadcast_to(np.asarray(thickness_m, dtype=float), (n,)).copy()
        if not (np.isfinite(h).all() and (h > 0).all()):
            raise InputError("thickness_m must be positive and finite.", field="thickness_m")
        if not (math.isfinite(volume_modulus_Pa) and volume_modulus_Pa >= 0.0):
            raise InputError("volume_modulus_Pa must be finite and >= 0.", field="volume_modulus_Pa")
        if not (math.isfinite(stiffness_factor) and stiffness_factor > 0.0):
            raise InputError("stiffness_factor must be positive.", field="stiffness_factor")
        self.integrator = integrator
        self._check_integrator()
        if not (1 <= newton_iterations <= 100 and 1 <= max_linear_iterations <= 100000):
            raise InputError("newton_iterations must be in 1..100, max_linear_iterations in 1..100000.",
                             field="newton_iterations")
        if not (0.0 <= newton_tolerance < 1.0 and 0.0 < linear_tolerance < 1.0):
            raise InputError("newton_tolerance must be in [0, 1), linear_tolerance in (0, 1).",
                             field="linear_tolerance")
        self.newton_iterations = int(newton_iterations)
        self.newton_tolerance = float(newton_tolerance)
        self.linear_tolerance = float(linear_tolerance)
        self.max_linear_iterations = int(max_linear_iterations)
        if linear_solver not in LINEAR_SOLVERS:
            raise InputError(f"linear_solver must be one of {LINEAR_SOLVERS}, got {linear_solver!r}.",
                             field="linear_solver")
        if not 1 <= refactor_iterations <= 100000:
            raise InputError("refactor_iterations must be in 1..100000.", field="refactor_iterations")
        self.linear_solver = linear_solver
        self.refactor_iterations = int(refactor_iterations)
        self._factors: FactorisedPreconditioner | None = None
        self._refactor = True
        self.thickness_m = h
        x0 = mesh.nodes
        faces, edges, hinges = mesh.faces, mesh.edges, mesh.hinges
        _, normals, areas = face_geometry(x0, faces)
        if (areas <= 0).any():
            raise InputError("The mesh has degenerate (zero-area) faces.", field="mesh")
        h_face = h[faces].mean(axis=1)
        # edge -> adjacent faces (sum of areas, mean normal, mean fibre)
        key = edges[:, 0] * n + edges[:, 1]
        fe = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        fkey = np.minimum(fe[:, 0], fe[:, 1]) * n + np.maximum(fe[:, 0], fe[:, 1])
        eidx = np.searchsorted(key, fkey)
        fid = np.tile(np.arange(nf), 3)
        ah_e = np.bincount(eidx, weights=(areas * h_face)[fid], minlength=len(edges))
        l0 = np.linalg.norm(x0[edges[:, 0]] - x0[edges[:, 1]], axis=1)
        if fibre_direction is None:
            cos2 = np.full(len(edges), 0.5)
        else:
            fd = np.asarray(fibre_direction, dtype=float)
            fd = np.broadcast_to(fd, (nf, 3)) if fd.shape == (3,) else fd
            if fd.shape != (nf, 3):
                raise InputError("fibre_direction must be (3,) or one vector per face.",
                                 field="fibre_direction")
            fproj = fd - np.einsum("ij,ij->i", fd, normals)[:, None] * normals
            fproj /= np.maximum(np.linalg.norm(fproj, axis=1), 1e-300)[:, None]
            fe_n = np.zeros((len(edges), 3))
            fe_n[eidx] = fproj[fid]  # the fibre of one adjacent face (a direction: not averaged)
            t = (x0[edges[:, 1]] - x0[edges[:, 0]]) / l0[:, None]
            cos2 = np.einsum("ij,ij->i", t, fe_n) ** 2
        mat = material
        E_e = (mat.young_modulus_fibre_kPa * cos2 + mat.young_modulus_cross_kPa * (1 - cos2)) * 1e3
        E_e *= stiffness_factor
        a_e = mat.fung_exponent_fibre * cos2 + mat.fung_exponent_cross * (1 - cos2)
        # small-strain edge stiffness k_e = E h sum(A_T) / l0^2 (a regular triangular net of such springs
        # has the 2D Young's modulus E h); W = c/2 (exp(a eps^2) - 1) with c a = k l0^2
        k_e = E_e * ah_e / l0 ** 2
        self.edge_stiffness_N_per_m = k_e
        self._l0 = l0
        self._a = a_e
        self._c = np.where(a_e > 0.0, k_e * l0 ** 2 / np.where(a_e > 0, a_e, 1.0), k_e * l0 ** 2)
        g = np.zeros((4, 3))
        self._theta0 = np.array([K.dihedral_gradient(x0, hg[0], hg[1], hg[2], hg[3], g) for hg in hinges])
        self._theta0 = self._theta0.reshape(len(hinges))
        self._cos0, self._sin0 = np.cos(self._theta0), np.sin(self._theta0)  # the kernels' form of theta0
        h_hinge = h[hinges].mean(axis=1) if len(hinges) else np.zeros(0)
        nu = POISSON_RATIO_NETWORK
        rigidity = mat.bending_kPa * 1e3 * stiffness_factor * h_hinge ** 3 / (12 * (1 - nu ** 2))
        self._kb = 2.0 / math.sqrt(3.0) * rigidity
        mass = np.zeros(n)
        np.add.at(mass, faces.reshape(-1), np.repeat(mat.density_kg_per_m3 * h_face * areas / 3.0, 3))
        self.mass_kg = mass
        self.clamped = np.zeros(n, dtype=bool) if clamped is None else np.asarray(clamped, dtype=bool).copy()
        if self.clamped.shape != (n,):
            raise InputError("clamped must be one boolean per node.", field="clamped")
        self._inv_mass = np.where(self.clamped, 0.0, 1.0 / mass)
        self._kv = float(volume_modulus_Pa)
        self._v0 = enclosed_volume(x0, faces) if self._kv > 0 else 1.0
        if self._kv > 0 and not self._v0 > 0:
            raise InputError("The volume term needs a closed, outward-oriented surface.",
                             field="volume_modulus_Pa")
        self.damping_per_s = mat.damping_per_s
        # state
        self.x = x0.copy()
        self.v = np.zeros_like(x0)
        self.a = np.zeros_like(x0)  # implicit integrators: the last step's acceleration (the predictor's)
        self.f = np.zeros_like(x0)
        self.f_ext = np.zeros_like(x0)
        self._work = np.zeros(n)
        self._implicit_work: tuple[np.ndarray, ...] | None = None  # allocated on the first implicit step
        self._stats = np.zeros(2, dtype=np.int64)
        self.last_newton_iterations = 0
        self.last_linear_iterations = 0
        self.time_s = 0.0
        self.substeps_taken = 0
        self.energy_J = self.forces(self.x, self.f)

    # ---- energy and forces --------------------------------------------------------------------
    def forces(self, x: np.ndarray, out: np.ndarray) -> float:
        """Internal forces -dE/dx into ``out`` (N, 3); returns the elastic energy E (J)."""
        m = self.mesh
        e1, e2, e3 = np.empty(0), np.empty((0, 2)), np.empty((0, 4, 3))  # no tangent wanted
        energy, _ = K.elastic_state(x, m.edges, self._l0, self._c, self._a, m.hinges, self._cos0, self._sin0,
                                    self._kb, m.faces, self._kv, self._v0, out, e2, e2, e3, e1, e2, e2)
        return float(energy)

    def energy(self, x: np.ndarray) -> float:
        return self.forces(x, np.empty_like(x))

    # ---- time integration ---------------------------------------------------------------------
    def stable_time_step(self, safety: float = 0.8) -> float:
        """``safety * 2 / sqrt(lambda)``, lambda a Gershgorin bound of max eig(M^-1 K) at the current x."""
        m = self.mesh
        lam = K.stiffness_bound(self.x, m.edges, self._l0, self._c, self._a, m.hinges, self._kb,
                                self._inv_mass, self._work)
        if not math.isfinite(lam):
            raise SolverDiverged("Structure stiffness is not finite (NaN positions).", time_s=self.time_s,
                                 cause="nan")
        return math.inf if lam <= 0.0 else safety * 2.0 / math.sqrt(lam)

    def _check_integrator(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise InputError(f"integrator must be one of {tuple(INTEGRATORS)}, got {self.integrator!r}.",
                             field="integrator")

    def advance(self, dt: float, external_forces: np.ndarray | None = None, safety: float = 0.8,
                max_substeps: int = 100000) -> int:
        """Advance by ``dt`` s with ``external_forces`` (N, 3) held constant; returns the substep count
        (1 for the implicit integrators; ``safety`` and ``max_substeps`` concern ``"verlet"`` only).

        Raises :class:`SolverDiverged` if the stability limit asks for more than ``max_substeps``
        substeps or the positions become non-finite.
        """
        if external_forces is not None:
            np.copyto(self.f_ext, external_forces)
        self._check_integrator()
        if self.integrator != "verlet":
            return self._advance_implicit(dt)
        nsub = substep_count(dt, self.stable_time_step(safety), max_substeps, self.time_s, "Structure")
        m = self.mesh
        self.energy_J = K.verlet_substeps(self.x, self.v, self.f, self.f_ext, self._inv_mass,
                                          self.damping_per_s, dt / nsub, nsub, m.edges, self._l0, self._c,
                                          self._a, m.hinges, self._theta0, self._kb, m.faces, self._kv,
                                          self._v0)
        self.time_s += dt
        self.substeps_taken += nsub
        if not math.isfinite(self.energy_J):
            raise SolverDiverged(f"Structure positions are not finite at t = {self.time_s:.6g} s.",
                                 time_s=self.time_s, cause="nan")
        return nsub

    def _advance_implicit(self, dt: float) -> int:
        if not (math.isfinite(dt) and dt > 0.0):
            raise InputError("dt must be positive.", field="dt")
        m = self.mesh
        if self._implicit_work is None:
            n, ne, nh = m.n_nodes, len(m.edges), len(m.hinges)
            self._implicit_work = (np.zeros((10, n, 3)), np.zeros((n, 6)), np.zeros((n, 6)),
                                   np.zeros((ne, 2)), np.zeros((ne, 3)), np.zeros((nh, 4, 3)), np.zeros(nh),
                                   np.zeros((n, 3)))
        work, blk, pinv, ek, ed, hg, hk, gv = self._implicit_work
        b0, b1, g0, g1 = INTEGRATORS[self.integrator]
        lu: tuple[np.ndarray, ...] = NO_FACTORS
        if self.linear_solver == "factorised":
            key = (1.0 + self.damping_per_s * g1 * dt, b1 * dt * dt)
            if self._factors is None:
                self._factors = FactorisedPreconditioner(m.n_nodes, m.edges, m.hinges)
            if self._refactor or not np.allclose(self._factors.key, key, rtol=1e-9, atol=0.0):
                # the tangent at the current positions (the step's own is not known yet)
                K.tangent_stiffness(self.x, m.edges, self._l0, self._c, self._a, m.hinges, self._theta0,
                                    self._kb, m.faces, self._kv, self._v0, ek, ed, hg, hk, gv, blk)
                try:
                    self._factors.factorise(*key, m.edges, ek, ed, m.hinges, hk, hg, self.mass_kg,
                                            self._inv_mass)
                except RuntimeError:  # singular or pivoted (J not positive definite): block Jacobi
                    self._factors.arrays = None
                    self._factors.key = (math.nan, math.nan)
                self._refactor = False
            lu = self._factors.arrays if self._factors.arrays is not None else NO_FACTORS
        self.energy_J = K.implicit_step(self.x, self.v, self.a, self.f, self.f_ext, self.mass_kg,
                                        self._inv_mass, self.damping_per_s, dt, b0, b1, g0, g1,
                                        self.newton_iterations,
                                        self.newton_tolerance, self.linear_tolerance,
                                        self.max_linear_iterations, m.edges, self._l0, self._c, self._a,
                                        m.hinges, self._cos0, self._sin0, self._kb, m.faces, self._kv,
                                        self._v0, work, blk, pinv, ek, ed, hg, hk, gv, self._stats, lu)
        self.last_newton_iterations = int(self._stats[0])
        self.last_linear_iterations = int(self._stats[1])
        if self.linear_solver == "factorised" and (
                self.last_linear_iterations > self.refactor_iterations * max(self.last_newton_iterations, 1)):
            self._refactor = True  # the factors are too far from the current system: redo them next step
        self.time_s += dt
        self.substeps_taken += 1
        if not (math.isfinite(self.energy_J) and np.isfinite(self.v).all()):
            raise SolverDiverged(f"Structure positions are not finite at t = {self.time_s:.6g} s.",
                                 time_s=self.time_s, cause="nan")
        return 1

    @property
    def factorisations(self) -> int:
        """Sparse factorisations of the implicit system so far (``linear_solver="factorised"``)."""
        return 0 if self._factors is None else self._factors.factorisations

    def set_positions(self, x: np.ndarray, v: np.ndarray | None = None) -> None:
        """Overwrite positions (e.g. prescribed motion of clamped nodes) and recompute the forces."""
        np.copyto(self.x, x)
        if v is not None:
            np.copyto(self.v, v)
        self.a.fill(0.0)
        self.energy_J = self.forces(self.x, self.f)

    def kinetic_energy(self) -> float:
        return 0.5 * float(np.einsum("i,ij,ij->", self.mass_kg, self.v, self.v))

    def enclosed_volume(self) -> float:
        return enclosed_volume(self.x, self.mesh.faces)
