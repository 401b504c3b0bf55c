"""Myocardium mechanics on a tetrahedral mesh: passive Fung (Guccione) + active fibre stress, lumped masses.

Model. The paper (Sec. 2) solves the 3D ventricular and atrial myocardium on the tetrahedral mesh of
the electrophysiology, masses concentrated at the nodes, with the Fung strain energy
``W = c/2 (e^Q - 1)``, ``Q = a_f eps_ff^2 + a_s eps_ss^2 + a_n eps_nn^2`` in the Green strain components
along fibre, sheet and sheet-normal (its spring network discretises that energy edge by edge). Here
the same energy is evaluated per linear tetrahedron as a continuum (the element's constant Green
strain), in Guccione's transversely isotropic form (Guccione, McCulloch & Waldman 1991, J Biomech
Eng 113:42, DOI 10.1115/1.2894084; parameters of Guccione et al. 1995, J Biomech 28:1167)::

    Q = b_f E_ff^2 + b_t (E_ss^2 + E_nn^2 + 2 E_sn^2) + 2 b_fs (E_fs^2 + E_fn^2)
    W = C / 2 (exp(Q) - 1) + kappa / 2 (J - 1)^2        (J - 1 per node by default, see below)

Why a continuum and not a 3D spring network: the paper's Q uses only the normal strains, which in
a continuum leaves shear unresisted; the Guccione shear terms close that, and the penalty ``kappa``
makes the tissue nearly incompressible, which a tetrahedral spring network cannot be (its Poisson
ratio is fixed at 1/4). The penalty acts on nodal volume ratios by default (averaged nodal pressure
tetrahedron, :mod:`solver.structure.solid_kernels`): per-element penalties lock linear tets (on
the LV shell of the tests, a uniform T_a ejects two thirds as much as with nodal pressures).
Linear tets reproduce a homogeneous deformation exactly, so a slab's stress can be checked against
the closed form. Only the fibre direction is needed (sheet and normal enter
through ``P_T = I - f f^T``), which is what :mod:`solver.electrophysiology.meshes` provides.

Active stress as in :mod:`solver.electrophysiology.tension`: Cauchy ``sigma = T_a f_c f_c^T`` along the
current fibre ``f_c = F f / |F f|``; on a tet the nodal force ``-|e| sigma grad(phi_a)`` of
:func:`~solver.electrophysiology.tension.active_nodal_forces` on the current configuration with
``f_c`` (that function, in mm and mN, gives the same forces times 1e3). ``T_a`` is given in kPa.

Units: SI as :class:`~solver.structure.SpringNetwork`: positions m, forces N, energies J, masses kg;
moduli and T_a in kPa (converted to Pa), density kg/m^3, damping 1/s (mass-proportional,
``F = -damping m v``). :meth:`TetSolid.from_mesh` converts a mm :class:`SimplexMesh`.

Time stepping: velocity Verlet sub-cycled inside ``advance(dt)`` at ``safety * 2 / sqrt(lambda)``,
``lambda`` an upper bound of ``lam_max(M^-1 K)`` at the current positions and tension: element by
element (:func:`solver.structure.solid_kernels.solid_forces`, in the forces' pass) plus, with nodal
pressures, a node-operator bound of the dominant dilatational term
(:func:`~solver.structure.solid_kernels.nodal_volume_bound`: Collatz-Wielandt, a guaranteed bound at
every call, tightened by a few power steps warm started from the last call, so it shrinks a little
over the first calls); the undamped scheme is stable for ``dt < 2 / omega_max``, so ``safety <= 1``
is stable. On a 1 mm Kuhn slab at rest the true limit is 1.37x the bound's (1.87x with the
element-by-element dilatational bound; 1.53x with per-element pressures), on the LV wall of
``left_heart(spacing_mm=2.5)`` 1.62x at rest and 1.91x at T_a = 20 kPa (3.76x, 3.88x before: 19 -> 10
substeps per 250 us fluid step under 20 kPa); the explicit scheme is stable at 0.95x the true limit
and diverges at 1.05x (``tests/solver/structure/test_solid.py``). Scale: ``dt ~ h / sqrt((kappa +
4/3 mu) / rho)``, ~25 us at h = 1 mm and kappa = 1 MPa.

Limits: explicit only (no implicit integrator yet). Without blood pressure a Nash-Panfilov beat
(T_a up to ~41 kPa) on :class:`~solver.electrophysiology.meshes.EllipsoidLV` with only the base
clamped inverts the small tets ringing the open apical hole (~170 ms, cause ``"inverted"``): that
free ring is pulled shut by the circumferential fibres; with the apical ring clamped too, the same
beat runs (cavity 90 -> 40 ml and back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from solver.errors import InputError, SolverDiverged
from solver.structure import solid_kernels as SK
from solver.structure.network import substep_count

if TYPE_CHECKING:
    from solver.electrophysiology.meshes import SimplexMesh

#: volumetric penalty per node (averaged nodal pressure) or per element
VOLUMETRIC = ("nodal", "element")
#: Collatz-Wielandt steps of the nodal volume bound per evaluation (each one a guaranteed bound; warm
#: started from the last evaluation's vector)
BOUND_ITERATIONS = 4


@dataclass(frozen=True)
class MyocardiumMaterial:
    """Guccione transversely isotropic Fung material, nearly incompressible.

    ``stiffness_kPa`` is C, ``fung_fibre``, ``fung_cross``, ``fung_shear`` are b_f, b_t, b_fs
    (dimensionless; Guccione et al. 1995: C = 0.876 kPa, 18.48, 3.58, 1.627). ``bulk_modulus_kPa``
    (kappa) penalises volume change; the default 1 MPa is ~60x the small-strain fibre modulus
    C b_f and ~600x the cross-fibre shear modulus, so that an active tension of T_a changes the
    volume by ~T_a / (3 kappa) (0.7 % at 20 kPa on the LV shell of the tests; 100 kPa gave 3.4 %).
    Small-strain shear moduli: C b_t / 2 (cross-fibre), C b_fs / 2 (fibre-cross).
    """

    stiffness_kPa: float = 0.876
    fung_fibre: float = 18.48
    fung_cross: float = 3.58
    fung_shear: float = 1.627
    bulk_modulus_kPa: float = 1000.0
    density_kg_per_m3: float = 1050.0
    damping_per_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("stiffness_kPa", "density_kg_per_m3"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise InputError(f"{name} must be a positive finite number.", field=name)
        for name in ("fung_fibre", "fung_cross", "fung_shear", "bulk_modulus_kPa", "damping_per_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0.0):
                raise InputError(f"{name} must be finite and >= 0.", field=name)
        if min(self.fung_cross, self.fung_shear) <= 0.0:
            raise InputError("fung_cross and fung_shear must be positive (else shear is unresisted).",
                             field="fung_cross")

    def as_array(self) -> np.ndarray:
        """``(C [Pa], b_f, b_t, b_fs, kappa [Pa])``, the kernels' form."""
        return np.array([self.stiffness_kPa * 1e3, self.fung_fibre, self.fung_cross, self.fung_shear,
                         self.bulk_modulus_kPa * 1e3])


def boundary_faces(tets: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Triangles (B, 3) on the boundary of a tet mesh (faces of one tet only), oriented outward."""
    tets = np.asarray(tets, dtype=np.int64)
    loc = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # face k opposite node k
    tri = tets[:, loc].reshape(-1, 3)
    opp = tets[:, [0, 1, 2, 3]].reshape(-1)
    key = np.sort(tri, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = cnt[inv.reshape(-1)] == 1
    tri, opp = tri[once], opp[once]
    a, b, c = nodes[tri[:, 0]], nodes[tri[:, 1]], nodes[tri[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), nodes[opp] - a) > 0.0
    tri[inward] = tri[inward][:, [0, 2, 1]]
    return tri


def cavity_volume(x: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by the triangles ``faces`` (oriented with normals out of the cavity), each open
    boundary loop closed by a fan to the loop's centroid (e.g. the endocardium with its base and apex
    openings). Exact for a closed surface and for planar openings."""
    faces = np.asarray(faces, dtype=np.int64)
    a, b, c = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    vol = float(np.einsum("ij,ij->", a, np.cross(b, c)))
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    present = {(int(i), int(j)) for i, j in directed}
    nxt: dict[int, int] = {}
    for i, j in present:
        if (j, i) not in present:
            if i in nxt:
                raise InputError("The surface's boundary is not a set of simple loops.", field="faces")
            nxt[i] = j
    while nxt:
        start = next(iter(nxt))
        loop = [start]
        k = nxt.pop(start)
        while k != start:
            if k not in nxt:
                raise InputError("The surface's boundary is not a set of simple loops.", field="faces")
            loop.append(k)
            k = nxt.pop(k)
        lp = np.array(loop)
        ctr = x[lp].mean(axis=0)
        xi, xj = x[lp], x[np.roll(lp, -1)]  # boundary edges i -> j; the cap traverses j -> i
        vol += float(np.einsum("ij,ij->", xj, np.cross(xi, np.broadcast_to(ctr, xi.shape))))
    return vol / 6.0


class TetSolid:
    """State and parameters of a tetrahedral myocardium.

    Parameters
    ----------
    nodes_m : (N, 3) stress-free positions, m.
    tets : (M, 4) node indices (either orientation).
    fibres : (M, 3) or (3,) fibre direction per tet in the reference configuration (normalised here).
    material : :class:`MyocardiumMaterial`.
    clamped : boolean mask of nodes that do not move under forces.
    volumetric : ``"nodal"`` (the default: the volume penalty on nodal volume ratios, averaged nodal
        pressure tet; relieves volumetric locking) or ``"element"`` (per tet; locks in bending when
        kappa >> the shear moduli, see the tests' LV numbers).

    State ``x, v`` (m, m/s), ``f`` (internal + active forces at ``x``, N), ``f_ext``, ``mass_kg``,
    ``time_s``, ``substeps_taken``, ``energy_J`` (passive elastic energy).
    """

    def __init__(self, nodes_m: np.ndarray, tets: np.ndarray, fibres: np.ndarray,
                 material: MyocardiumMaterial | None = None, clamped: np.ndarray | None = None,
                 volumetric: str = "nodal"):
        x0 = np.ascontiguousarray(nodes_m, dtype=np.float64)
        if x0.ndim != 2 or x0.shape[1] != 3 or len(x0) < 4 or not np.isfinite(x0).all():
            raise InputError("nodes_m must be a finite (N, 3) array with N >= 4.", field="nodes_m")
        t = np.ascontiguousarray(tets, dtype=np.int64)
        if t.ndim != 2 or t.shape[1] != 4 or len(t) < 1:
            raise InputError("tets must be an (M, 4) integer array.", field="tets")
        n, m = len(x0), len(t)
        if t.min() < 0 or t.max() >= n:
            raise InputError("tets refer to nodes that do not exist.", field="tets")
        fb = np.asarray(fibres, dtype=np.float64)
        fb = np.broadcast_to(fb, (m, 3)) if fb.shape == (3,) else fb
        if fb.shape != (m, 3):
            raise InputError("fibres must be (3,) or one vector per tet.", field="fibres")
        nf = np.linalg.norm(fb, axis=1)
        if not (np.isfinite(nf).all() and (nf > 0).all()):
            raise InputError("fibres must be finite and non-zero.", field="fibres")
        self.material = material if material is not None else MyocardiumMaterial()
        self.tets = t
        self.fibres = np.ascontiguousarray(fb / nf[:, None])
        # reference basis gradients (1/m) and volumes
        xe = x0[t]
        Jm = np.stack([xe[:, 1] - xe[:, 0], xe[:, 2] - xe[:, 0], xe[:, 3] - xe[:, 0]], axis=1)
        det = np.linalg.det(Jm)
        scale = np.max(np.linalg.norm(Jm, axis=2), axis=1) ** 3
        if not (np.abs(det) > 1e-9 * scale).all():
            raise InputError("The mesh has degenerate (zero-volume) tetrahedra.", field="tets")
        g = np.transpose(np.linalg.inv(Jm), (0, 2, 1))
        self._grads = np.ascontiguousarray(np.concatenate([-g.sum(axis=1, keepdims=True), g], axis=1))
        self.volume0_m3 = np.abs(det) / 6.0
        self._gamma = np.linalg.eigvalsh(np.einsum("mai,maj->mij", self._grads, self._grads))[:, -1].copy()
        self._p = self.material.as_array()
        rho = self.material.density_kg_per_m3
        mass = np.zeros(n)
        np.add.at(mass, t.reshape(-1), np.repeat(rho * self.volume0_m3 / 4.0, 4))
        if not (mass > 0).all():
            raise InputError("Every node must belong to a tetrahedron.", field="tets")
        self.mass_kg = mass
        if volumetric not in VOLUMETRIC:
            raise InputError(f"volumetric must be one of {VOLUMETRIC}, got {volumetric!r}.",
                             field="volumetric")
        self.volumetric = volumetric
        self._nodal = 1 if volumetric == "nodal" else 0
        self._vn0 = mass / rho  # nodal reference volumes (a quarter of each tet)
        self._pn = np.zeros(n)
        # node pairs (n, k in the patch of n) of the nodal volume bound, its work arrays and warm start
        keys = (t[:, :, None] * n + t[:, None, :]).reshape(-1)
        uk, inv = np.unique(keys, return_inverse=True)
        self._pidx = np.ascontiguousarray(inv.reshape(m, 4, 4), dtype=np.int64)
        self._pown = np.ascontiguousarray(uk // n)
        self._pk = np.ascontiguousarray(uk % n)
        self._pb = np.zeros((len(uk), 3))
        self._pnb = np.zeros(len(uk))
        self._pu = np.ones(n)
        self._pt = np.zeros(n)
        self._pgu = np.zeros(n)
        self.clamped = np.zeros(n, dtype=bool) if clamped is None else np.asarray(clamped, dtype=bool).copy()
        if self.clamped.shape != (n,):
            raise InputError("clamped must be one boolean per node.", field="clamped")
        self._inv_mass = np.where(self.clamped, 0.0, 1.0 / mass)
        self.damping_per_s = self.material.damping_per_s
        self.nodes0_m = x0.copy()
        self.x = x0.copy()
        self.v = np.zeros_like(x0)
        self.f = np.zeros_like(x0)
        self.f_ext = np.zeros_like(x0)
        self._stats = np.zeros(3)
        self._cofs = np.zeros((m, 3, 3))
        self._bw = np.zeros((m, 3))
        self._no_ta = np.zeros(0)
        self._ta = np.zeros(m)
        self.time_s = 0.0
        self.substeps_taken = 0
        self.energy_J = self.forces(self.x, self.f)

    @classmethod
    def from_mesh(cls, mesh: SimplexMesh, material: MyocardiumMaterial | None = None,
                  clamped: np.ndarray | None = None, length_scale_m: float = 1e-3,
                  volumetric: str = "nodal") -> TetSolid:
        """From a tetrahedral :class:`~solver.electrophysiology.meshes.SimplexMesh` (mm by default)."""
        if mesh.cells.shape[1] != 4:
            raise InputError("TetSolid needs a tetrahedral mesh.", field="mesh")
        return cls(mesh.points * length_scale_m, mesh.cells, mesh.fibres, material, clamped, volumetric)

    @property
    def n_nodes(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])

    # ---- forces -------------------------------------------------------------------------------
    def _tension_Pa(self, Ta_kPa: float | np.ndarray | None) -> np.ndarray:
        if Ta_kPa is None:
            return self._no_ta
        ta_in = np.asarray(Ta_kPa, dtype=np.float64)
        if ta_in.shape not in ((), (1,), (self.n_tets,)):
            raise InputError(f"Ta_kPa must be one value or one per tet ({self.n_tets}).", field="Ta_kPa")
        ta = np.broadcast_to(ta_in, (self.n_tets,))
        if not np.isfinite(ta).all():
            raise InputError("Ta_kPa must be finite.", field="Ta_kPa")
        np.multiply(ta, 1e3, out=self._ta)
        return self._ta

    def _eval(self, x: np.ndarray, out: np.ndarray, passive: int, ta: np.ndarray, want_bound: int) -> float:
        energy = float(SK.solid_forces(x, self.tets, self._grads, self.volume0_m3, self._gamma, self.fibres,
                                       self._p, self.material.density_kg_per_m3, passive, ta, self._nodal,
                                       self._vn0, self._pn, self._cofs, self._bw, want_bound, out,
                                       self._stats))
        if want_bound and passive and self._nodal:
            self._stats[2] += SK.nodal_volume_bound(
                self.tets, self._grads, self.volume0_m3, self._vn0, self._cofs, self._pidx, self._pown,
                self._pk, self._p[4], self.material.density_kg_per_m3, BOUND_ITERATIONS, self._pb,
                self._pnb, self._pu, self._pt, self._pgu)
        return energy

    def forces(self, x: np.ndarray, out: np.ndarray) -> float:
        """Passive internal forces ``-dE/dx`` (N, 3), N, into ``out``; returns the elastic energy E (J)."""
        return self._eval(x, out, 1, self._no_ta, 0)

    def energy(self, x: np.ndarray) -> float:
        return self.forces(x, np.empty_like(x))

    def active_forces(self, x: np.ndarray, Ta_kPa: float | np.ndarray, out: np.ndarray) -> np.ndarray:
        """Nodal forces (N, 3), N, of the active Cauchy stress ``T_a f_c f_c^T`` (T_a per tet or one
        value, kPa) at positions ``x``, into ``out`` (returned)."""
        self._eval(x, out, 0, self._tension_Pa(Ta_kPa), 0)
        return out

    def min_jacobian(self, x: np.ndarray | None = None) -> float:
        """Smallest ``J = det F`` over the tets (<= 0: an inverted element)."""
        self.forces(self.x if x is None else x, np.empty_like(self.x))
        return float(self._stats[0])

    # ---- time integration ---------------------------------------------------------------------
    def stable_time_step(self, safety: float = 0.8, Ta_kPa: float | np.ndarray | None = None) -> float:
        """``safety * 2 / sqrt(lambda)``, lambda an upper bound of max eig(M^-1 K) at the current x and
        tension (kPa); with nodal pressures each call also advances the warm start of the volume bound
        (a bound at every call, slightly tighter on repeated calls)."""
        self._eval(self.x, np.empty_like(self.x), 1, self._tension_Pa(Ta_kPa), 1)
        return self._time_step(safety)

    def _time_step(self, safety: float) -> float:
        lam = float(self._stats[2])
        if not math.isfinite(lam):
            raise SolverDiverged(f"Myocardium stiffness is not finite at t = {self.time_s:.6g} s.",
                                 time_s=self.time_s, cause="nan")
        return math.inf if lam <= 0.0 else safety * 2.0 / math.sqrt(lam)

    def advance(self, dt: float, external_forces: np.ndarray | None = None,
                Ta_kPa: float | np.ndarray | None = None, safety: float = 0.8,
                max_substeps: int = 100000) -> int:
        """Advance by ``dt`` s with ``external_forces`` (N, 3, newtons) and ``Ta_kPa`` (per tet or one
        value) held constant; explicit velocity Verlet sub-cycled at ``safety`` times the stability
        limit (evaluated at the start of the step, in the same pass as the forces). Returns the
        substep count.

        Raises :class:`SolverDiverged` if more than ``max_substeps`` substeps are needed, or the
        positions become non-finite or a tetrahedron inverts (``det F <= 0``).
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise InputError("dt must be positive.", field="dt")
        if not (math.isfinite(safety) and safety > 0.0):
            raise InputError("safety must be positive.", field="safety")
        if external_forces is not None:
            fe = np.asarray(external_forces, dtype=np.float64)
            if fe.shape != self.f_ext.shape or not np.isfinite(fe).all():
                raise InputError("external_forces must be finite, (N, 3) newtons.", field="external_forces")
            np.copyto(self.f_ext, fe)
        ta = self._tension_Pa(Ta_kPa)
        # f at the current positions with this step's tension (T_a may have changed since the last
        # step), and the stability bound
        self._eval(self.x, self.f, 1, ta, 1)
        nsub = substep_count(dt, self._time_step(safety), max_substeps, self.time_s, "Myocardium")
        done = SK.verlet_substeps(self.x, self.v, self.f, self.f_ext, self._inv_mass, self.damping_per_s,
                                  dt / nsub, nsub, self.tets, self._grads, self.volume0_m3, self._gamma,
                                  self.fibres, self._p, self.material.density_kg_per_m3, ta, self._nodal,
                                  self._vn0, self._pn, self._cofs, self._bw, self._stats)
        self.substeps_taken += done
        self.time_s += dt * done / nsub
        self.energy_J = float(self._stats[1])
        if not (math.isfinite(self.energy_J) and np.isfinite(self.x).all()):
            raise SolverDiverged(f"Myocardium positions are not finite at t = {self.time_s:.6g} s.",
                                 time_s=self.time_s, cause="nan")
        if self._stats[0] <= 0.0:
            raise SolverDiverged(f"A myocardium tetrahedron inverted (det F = {self._stats[0]:.3g}) at "
                                 f"t = {self.time_s:.6g} s.", time_s=self.time_s, cause="inverted")
        return nsub

    # ---- diagnostics --------------------------------------------------------------------------
    def volume(self, x: np.ndarray | None = None) -> float:
        """Current tissue volume ``sum_e J_e V0_e`` (m^3): the tets' volumes, orientation kept."""
        xx = self.x if x is None else x
        xe = xx[self.tets]
        F = np.einsum("mai,maj->mij", xe, self._grads)
        return float(np.dot(np.linalg.det(F), self.volume0_m3))

    def cavity_volume(self, faces: np.ndarray) -> float:
        """:func:`cavity_volume` of ``faces`` at the current positions (m^3)."""
        return cavity_volume(self.x, faces)

    def kinetic_energy(self) -> float:
        return 0.5 * float(np.einsum("i,ij,ij->", self.mass_kg, self.v, self.v))

    def set_positions(self, x: np.ndarray, v: np.ndarray | None = None) -> None:
        """Overwrite positions (and velocities) and recompute the passive forces."""
        np.copyto(self.x, x)
        if v is not None:
            np.copyto(self.v, v)
        self.energy_J = self.forces(self.x, self.f)
