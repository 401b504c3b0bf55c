"""Myocardium <-> blood through the MLS immersed boundary: the wetted surface of a :class:`TetSolid`.

:class:`SolidSurfaceBody` is an IB body whose nodes are surface nodes of a
:class:`~solver.structure.solid.TetSolid` (the endocardium of the LV wall): its markers (face
centroids) follow the solid's current positions and impose its velocities on the fluid.
:class:`MyocardiumCoupling` closes the loop after every fluid step (a post-step hook, so it works with
``fluid.advance(steps=..., dt=...)`` and ``advance(duration=...)``; explicit coupling)::

    1. fluid RK3 step: the IB imposes the wall's node velocities at the markers
    2. blood-side loads F = (-(p - p_ref) n_b + tau . n_b) A per wetted face (LoadEvaluator, one side:
       n_b the normal into the blood)
    3. a third of each face's load to each of its nodes (the solid's external forces)
    4. the solid advances over the fluid step with those loads and T_a(t_n + dt/2) held constant,
       sub-cycled by velocity Verlet at its own stability limit (TetSolid.advance)

The structure lags the fluid by one step (loose, explicit coupling, as ``FSICoupler``'s explicit
scheme), so it is subject to the added-mass instability: where the blood's added mass on the wall
(for the LV, the blood pushed through the base opening) exceeds the wall's mass, the lagged loads
alternate in sign and grow. Measured on ``left_heart(spacing_mm=5)``'s LV wall (10 mm, base clamped)
in 3-4 mm cells: at the physiological density (1050 kg/m^3) round-off grows x4.5 per fluid step,
with or without active tension, whatever dt; ten times as dense it is marginal (x1.3 per step during
a 20 kPa ramp). ``relaxation`` w < 1 applies ``F = w F_new + (1 - w) F_prev`` (for a single mode of
added-mass ratio r the lagged loads' factor per step is ``(1 - w) - w r``, stable for w < 2 / (1 + r)):
w = 0.5 makes the dense wall smooth, but at the physiological density w = 0.3 only delays it (a
slow, growing pressure oscillation from ~25 ms) and w = 0.15 is unstable again.

:meth:`MyocardiumCoupling.step` is the strongly coupled alternative (drive the fluid with it instead
of attaching the hook): per fluid step, iterations on the wetted nodes' loads, the fluid and the
solid restarted from copies of their states each iteration, accelerated by interface quasi-Newton
IQN-ILS (default; the least-squares inverse Jacobian from this and the last ``iqn_reuse`` = 8
steps' iterates) or by Aitken's dynamic relaxation (``coupling_method="aitken"``). At the
physiological density, same scene, 24^3, 30 ms ramp, relative load residual 1e-3: Aitken 9.5
iterations per step (max 10), IQN-ILS 5.8 (max 9, the first step, without past columns; 8.5 with
``iqn_reuse=0``), each step started from the last one's loads (``predictor="last"``); from their
linear extrapolation (``predictor="extrapolate"``, the default) Aitken 8.4 (max 11), IQN-ILS 5.2
(max 9), volumes within 1.2e-4 of the ejected volume and mean pressures within 1.8 Pa of the other
predictor's. With ``"last"``, the two methods' volumes agree to 5e-5 of the volume (2e-4 of the
22.8 mL ejected) and their mean pressures to 2.2 Pa (0.08 % of the peak); off a run converged to
1e-5 (IQN-ILS 9.2 iterations a step, Aitken 17.5), Aitken's volumes by 5e-3 mL and 1.6 Pa,
IQN-ILS's by 2e-4 mL and 0.9 Pa. Each iteration costs a fluid and a solid step (the solid, 5994
tets sub-cycled 35 times, is most of it at this size); IQN-ILS's own least squares add ~2 ms an
iteration (521 wetted nodes).

Conventions. The body's faces are oriented with normals out of the blood (into the tissue), like
``left_heart``'s surfaces (the constructor flips faces given the other way, deciding from the tet
each face bounds), so :meth:`SolidSurfaceBody.cavity_volume` is positive and the blood is on the
``-n`` side (``sides=(-1,)`` of :class:`~solver.ib.LoadEvaluator`). Only the blood side is loaded:
the tissue's other surfaces are traction-free, so the pressure level matters; ``reference_point_m``
(a point in the fluid outside the heart) sets ``p_ref`` each step to the pressure there, so the
endocardium feels the transmural pressure (else the solver's gauge plus ``p_ref_Pa``).

Records (``history``, one :class:`MyocardiumRecord` per fluid step): cavity volume (openings capped
by fans, :func:`~solver.structure.solid.cavity_volume`), the wetted surface's volume flux
``sum_f A_f n_f . v_f`` (the rate at which the wall displaces blood, = dV/dt of the cavity when its
openings do not move), the area-mean blood-side pressure, the power of the fluid loads on the solid,
its kinetic and passive elastic energies, substeps (and :meth:`~MyocardiumCoupling.step`'s
iterations and residual). ``timings_s`` accumulates the wall time of the loads and of the solid (and,
with ``step``, of the fluid steps, IB included). Divergence (non-finite loads, the solid's own
checks, a node speed above ``max_speed_m_per_s``) raises :class:`~solver.errors.SolverDiverged`
naming the step and the cause.

Helpers: :func:`probe_pressure` (trilinear pressure at a point, Pa) and :func:`disk_flux` (the fluid's
volume flux through a disk on a grid face plane, exact on the staggered grid).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_triangular

from solver.errors import InputError, SolverDiverged
from solver.fluid import FluidSolver
from solver.ib import kernels as IK
from solver.ib.bodies import Body
from solver.ib.forcing import ImmersedBoundary
from solver.ib.loads import LoadEvaluator
from solver.structure.solid import TetSolid, cavity_volume

#: T_a(t) in kPa: one value or one per tet
ActiveTension = Callable[[float], "float | np.ndarray"]

_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # face k opposite node k


def _face_owners(tets: np.ndarray, n_nodes: int, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each triangle of ``faces`` (solid node indices): the tet it bounds and that tet's node
    opposite it. InputError if a triangle is no tet face or an interior face (two tets)."""
    tri = np.sort(tets[:, _TET_FACES].reshape(-1, 3), axis=1)
    n = np.int64(n_nodes)
    key = (tri[:, 0] * n + tri[:, 1]) * n + tri[:, 2]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    fs = np.sort(faces, axis=1)
    fk = (fs[:, 0] * n + fs[:, 1]) * n + fs[:, 2]
    lo = np.searchsorted(ks, fk, side="left")
    hi = np.searchsorted(ks, fk, side="right")
    if np.any(hi - lo == 0):
        raise InputError("Some faces are not faces of the solid's tetrahedra.", field="faces")
    if np.any(hi - lo > 1):
        raise InputError("Some faces are interior (shared by two tetrahedra): give boundary faces.",
                         field="faces")
    flat = order[lo]
    tet = flat // 4
    opp = tets[tet, flat % 4]
    return tet, opp


def _midpoint_refinement(faces: np.ndarray, n_nodes: int) -> tuple[np.ndarray, sp.csr_matrix]:
    """Split every triangle in four at its edge midpoints (orientation kept): the new faces and the
    interpolation (n_nodes + edges, n_nodes) from the old nodes to the old nodes and the midpoints."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    nf = len(faces)
    ab, bc, ca = (n_nodes + inv[k * nf:(k + 1) * nf] for k in range(3))
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    new = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1), np.stack([ca, bc, c], 1),
                          np.stack([ab, bc, ca], 1)])
    ne = len(edges)
    rows = np.concatenate([np.arange(n_nodes), np.repeat(n_nodes + np.arange(ne), 2)])
    cols = np.concatenate([np.arange(n_nodes), edges.reshape(-1)])
    vals = np.concatenate([np.ones(n_nodes), np.full(2 * ne, 0.5)])
    return new, sp.csr_matrix((vals, (rows, cols)), shape=(n_nodes + ne, n_nodes))


class SolidSurfaceBody(Body):
    """IB body on boundary faces of a :class:`TetSolid` (the wetted surface).

    ``faces`` (F, 3) index the surface's nodes; ``node_map`` (S,) maps surface node i to solid node
    ``node_map[i]`` (e.g. ``left_heart``'s ``lv_endocardium_myo`` with the faces whose nodes all map,
    ``>= 0``); without ``node_map`` the faces index the solid's nodes directly (e.g. a subset of
    :func:`~solver.structure.solid.boundary_faces`). Each face must be a boundary face of one tet.

    ``refine`` levels of midpoint subdivision make the markers denser than the solid's faces (each
    level splits every face in four; the new nodes follow the linear interpolation of the face, so
    the surface, its volume and its flux are unchanged, and loads go back to the solid's nodes by
    the transpose of that interpolation). The MLS forcing leaks where markers are sparser than the
    fluid cells: keep the marker spacing (about ``sqrt(2 A)``) at or below the cell size.

    Stored: ``solid_nodes`` (S,) the solid node of each surface node, ``coarse_faces`` the given
    faces in those indices, and ``faces`` the (refined) marker faces, all oriented with normals out
    of the blood (into the tissue); ``flipped`` counts the given faces turned. ``nodes(t)`` /
    ``node_velocities(t)`` are the solid's current ones (interpolated on the refined nodes; the
    coupling advances the solid between fluid steps; ``t`` is ignored).
    """

    #: the side of the faces' normals wetted by blood (LoadEvaluator ``sides``)
    blood_side = -1

    def __init__(self, solid: TetSolid, faces: np.ndarray, node_map: np.ndarray | None = None,
                 refine: int = 0):
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or len(f) < 1 or not np.issubdtype(f.dtype, np.integer):
            raise InputError("faces must be a non-empty (F, 3) integer array.", field="faces")
        if not (isinstance(refine, int) and 0 <= refine <= 3):
            raise InputError("refine must be an integer in 0..3.", field="refine")
        f = f.astype(np.int64)
        if node_map is not None:
            nm = np.asarray(node_map, dtype=np.int64)
            if nm.ndim != 1 or f.min() < 0 or f.max() >= len(nm):
                raise InputError("faces refer to surface nodes outside node_map.", field="faces")
            f = nm[f]
        if f.min() < 0 or f.max() >= solid.n_nodes:
            raise InputError("Some faces' nodes map to no solid node (e.g. a base membrane): give those "
                             "faces to another body.", field="node_map")
        tet, opp = _face_owners(solid.tets, solid.n_nodes, f)
        x = solid.x
        a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
        into_tissue = np.einsum("ij,ij->i", np.cross(b - a, c - a), x[opp] - a) > 0.0
        f[~into_tissue] = f[~into_tissue][:, [0, 2, 1]]
        self.flipped = int((~into_tissue).sum())
        self.solid = solid
        self.solid_nodes = np.unique(f)
        self.coarse_faces = np.ascontiguousarray(np.searchsorted(self.solid_nodes, f))
        self.owner_tets = tet
        self.refine = refine
        self.moving = True
        n = len(self.solid_nodes)
        faces_r = self.coarse_faces
        interp: sp.csr_matrix | None = None
        for _ in range(refine):
            faces_r, level = _midpoint_refinement(faces_r, faces_r.max() + 1)
            interp = level if interp is None else (level @ interp).tocsr()
        self.faces = np.ascontiguousarray(faces_r)
        self._interp = interp
        self._interp_t = None if interp is None else interp.T.tocsr()
        self._xs = np.zeros((n, 3))
        self._vs = np.zeros((n, 3))
        n_ref = n if interp is None else interp.shape[0]
        self._local = np.zeros((n_ref, 3))

    @property
    def n_nodes(self) -> int:
        """Surface nodes of the solid (before refinement)."""
        return int(self.solid_nodes.shape[0])

    def nodes(self, time_s: float) -> np.ndarray:
        np.take(self.solid.x, self.solid_nodes, axis=0, out=self._xs)
        return self._xs if self._interp is None else self._interp @ self._xs

    def node_velocities(self, time_s: float) -> np.ndarray:
        np.take(self.solid.v, self.solid_nodes, axis=0, out=self._vs)
        return self._vs if self._interp is None else self._interp @ self._vs

    def cavity_volume(self) -> float:
        """Volume (m^3) bounded by the surface, its openings capped by fans (positive)."""
        np.take(self.solid.x, self.solid_nodes, axis=0, out=self._xs)
        return cavity_volume(self._xs, self.coarse_faces)

    def wall_flux(self) -> float:
        """``sum_f A_f n_f . mean(v)_f`` (m^3/s, normals out of the blood): the rate of change of the
        cavity volume due to the wall's motion (negative when the wall moves into the blood)."""
        fc = self.coarse_faces
        x = np.take(self.solid.x, self.solid_nodes, axis=0)
        v = np.take(self.solid.v, self.solid_nodes, axis=0)
        a, b, c = x[fc[:, 0]], x[fc[:, 1]], x[fc[:, 2]]
        an = 0.5 * np.cross(b - a, c - a)  # area times unit normal
        vm = (v[fc[:, 0]] + v[fc[:, 1]] + v[fc[:, 2]]) / 3.0
        return float(np.einsum("ij,ij->", an, vm))

    def node_areas(self) -> np.ndarray:
        """Wetted area (m^2) of each surface node (a third of each adjacent solid face's), (S,)."""
        np.take(self.solid.x, self.solid_nodes, axis=0, out=self._xs)
        x, fc = self._xs, self.coarse_faces
        a, b, c = x[fc[:, 0]], x[fc[:, 1]], x[fc[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        out = np.zeros(self.n_nodes)
        np.add.at(out, fc.reshape(-1), np.repeat(area / 3.0, 3))
        return out

    def to_solid(self, face_forces: np.ndarray, out: np.ndarray) -> np.ndarray:
        """A third of each marker face's force (F, 3) to each of its nodes (and the refined nodes'
        back to the solid's by the transpose of the interpolation), into the solid-sized ``out``
        (N, 3), zeroed first; returns ``out``."""
        IK.faces_to_nodes(face_forces, self.faces, self._local)
        out.fill(0.0)
        out[self.solid_nodes] = self._local if self._interp_t is None else self._interp_t @ self._local
        return out


def probe_pressure(fluid: FluidSolver, point_m: Sequence[float]) -> float:
    """Pressure (Pa, the solver's gauge) at ``point_m``, trilinear in the cell centres (clamped to
    the box's centre range)."""
    box = fluid.box
    p = fluid.padded["p"]
    idx, wts = [], []
    for ax in range(3):
        s = (float(point_m[ax]) - box.origin[ax]) / box.spacing[ax] - 0.5  # cell-centre index
        s = min(max(s, 0.0), box.cells[ax] - 1.0)
        i0 = min(int(math.floor(s)), box.cells[ax] - 2) if box.cells[ax] > 1 else 0
        idx.append(i0 + 1)  # padded index of centre i0
        wts.append(s - i0)
    val = 0.0
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                w = ((wts[0] if di else 1.0 - wts[0]) * (wts[1] if dj else 1.0 - wts[1])
                     * (wts[2] if dk else 1.0 - wts[2]))
                if w:
                    val += w * float(p[idx[0] + di, idx[1] + dj, idx[2] + dk])
    return val * fluid.fluid.density_kg_per_m3


def disk_flux(fluid: FluidSolver, axis: int, position_m: float, centre_m: Sequence[float],
              radius_m: float) -> float:
    """Volume flux (m^3/s, towards +axis) through the grid face plane normal to ``axis`` nearest to
    ``position_m``, over the faces whose centres lie within ``radius_m`` of ``centre_m`` (the other
    two coordinates): the discrete flux the projection conserves."""
    if axis not in (0, 1, 2):
        raise InputError("axis must be 0, 1 or 2.", field="axis")
    box = fluid.box
    name = "uvw"[axis]
    comp = {"u": fluid.u, "v": fluid.v, "w": fluid.w}[name]
    coords = box.coordinates(name)
    k = int(np.argmin(np.abs(coords[axis] - position_m)))
    b1, b2 = (b for b in range(3) if b != axis)
    c1, c2 = np.meshgrid(coords[b1], coords[b2], indexing="ij")
    inside = (c1 - centre_m[b1]) ** 2 + (c2 - centre_m[b2]) ** 2 <= radius_m ** 2
    plane = np.take(comp, k, axis=axis)
    return float(plane[inside].sum()) * box.spacing[b1] * box.spacing[b2]


@dataclass(frozen=True)
class MyocardiumRecord:
    """One fluid step of :class:`MyocardiumCoupling` (SI units; pressures relative to ``p_ref``)."""

    step: int
    time_s: float
    cavity_volume_m3: float
    wall_flux_m3_per_s: float
    mean_pressure_Pa: float
    fluid_power_W: float
    kinetic_energy_J: float
    elastic_energy_J: float
    substeps: int
    max_node_speed_m_per_s: float
    iterations: int = 1
    load_residual: float = 0.0


class MyocardiumCoupling:
    """Couples ``solid`` (through the IB body ``body``, one of ``ib``'s bodies) to ``fluid``.

    Parameters
    ----------
    fluid, ib : the fluid and the immersed boundary (already attached: ``ib.attach(fluid)``) whose
        bodies include ``body``.
    body : the :class:`SolidSurfaceBody` of the solid's wetted surface.
    active_tension : ``T_a(t)`` in kPa (one value or one per tet), evaluated at the middle of each
        fluid step; None: no active stress.
    probe_cells, extrapolate : the loads' probe distance (cells) and wall extrapolation
        (:class:`~solver.ib.LoadEvaluator`).
    reference_point_m : a fluid point outside the heart whose pressure is the reference ``p_ref``
        each step (None: the solver's gauge plus ``p_ref_Pa``).
    safety, max_substeps : of :meth:`TetSolid.advance`.
    relaxation : weight w of the new loads, ``F = w F_new + (1 - w) F_prev`` (module docstring); 1 =
        plain explicit.
    max_speed_m_per_s : a node speed above this raises :class:`SolverDiverged` (cause ``"speed"``).
    coupling_method : :meth:`step`'s iterations, ``"iqn-ils"`` (interface quasi-Newton) or ``"aitken"``.
    iqn_reuse, iqn_filter : IQN-ILS's past steps whose columns it reuses, and its QR filter (a column
        whose part orthogonal to the newer ones is below this fraction of its norm is dropped).
    predictor : :meth:`step`'s first guess of the loads, ``"extrapolate"`` (linear in time from the
        last two steps' converged loads, ``2 H_n - H_n-1``; ``H_n`` while there is one) or ``"last"``
        (``H_n``).

    Register with :meth:`attach` (after ``ib.attach``; explicit), or call :meth:`step` for each
    fluid step instead (strongly coupled); ``history`` holds a
    :class:`MyocardiumRecord` per fluid step, ``loads`` the evaluator (``force_N``, ``pressure_Pa``
    per face of the last step), ``node_forces_N`` the nodal fluid loads of the last step and
    ``applied_forces_N`` the (relaxed) external forces the solid advanced with.
    """

    def __init__(self, fluid: FluidSolver, ib: ImmersedBoundary, body: SolidSurfaceBody,
                 active_tension: ActiveTension | None = None, probe_cells: float = 1.5,
                 reference_point_m: Sequence[float] | None = None, p_ref_Pa: float = 0.0,
                 safety: float = 0.8, max_substeps: int = 100000, relaxation: float = 1.0,
                 max_speed_m_per_s: float = 10.0, extrapolate: bool = True,
                 coupling_method: str = "iqn-ils", iqn_reuse: int = 8, iqn_filter: float = 1e-2,
                 predictor: str = "extrapolate"):
        bodies = ib.markers.bodies
        matches = [k for k, b in enumerate(bodies) if b is body]
        if not matches:
            raise InputError("body is not one of the immersed boundary's bodies.", field="body")
        if ib.box is not fluid.box and ib.box.cells != fluid.box.cells:
            raise InputError("The immersed boundary was built for another box.", field="ib")
        if not (math.isfinite(relaxation) and 0.0 < relaxation <= 1.0):
            raise InputError("relaxation must be in (0, 1].", field="relaxation")
        if not max_speed_m_per_s > 0.0:
            raise InputError("max_speed_m_per_s must be > 0.", field="max_speed_m_per_s")
        if coupling_method not in ("aitken", "iqn-ils"):
            raise InputError('coupling_method must be "aitken" or "iqn-ils".', field="coupling_method")
        if not (isinstance(iqn_reuse, int) and iqn_reuse >= 0):
            raise InputError("iqn_reuse must be an integer >= 0.", field="iqn_reuse")
        if not (math.isfinite(iqn_filter) and 0.0 < iqn_filter < 1.0):
            raise InputError("iqn_filter must be in (0, 1).", field="iqn_filter")
        if predictor not in ("extrapolate", "last"):
            raise InputError('predictor must be "extrapolate" or "last".', field="predictor")
        if reference_point_m is not None and len(reference_point_m) != 3:
            raise InputError("reference_point_m needs three coordinates.", field="reference_point_m")
        self.fluid = fluid
        self.ib = ib
        self.body = body
        self.solid = body.solid
        self.index = matches[0]
        self.active_tension = active_tension
        self.reference_point_m = (None if reference_point_m is None
                                  else tuple(float(c) for c in reference_point_m))
        self.p_ref_Pa = float(p_ref_Pa)
        self.safety = float(safety)
        self.max_substeps = int(max_substeps)
        self.max_speed_m_per_s = float(max_speed_m_per_s)
        self.relaxation = float(relaxation)
        self.coupling_method = coupling_method
        self.iqn_reuse = iqn_reuse
        self.iqn_filter = float(iqn_filter)
        self.predictor = predictor
        #: the last two steps' converged loads H_n, H_n-1 (newest first), for the predictor
        self._converged: list[np.ndarray] = []
        #: IQN-ILS: (V, W) column lists (residual and load differences, newest first) of past steps
        self._iqn_past: list[tuple[list[np.ndarray], list[np.ndarray]]] = []
        self.loads = LoadEvaluator(fluid.box, body.n_markers, probe_cells, (body.blood_side,), extrapolate)
        n = self.solid.n_nodes
        self.node_forces_N = np.zeros((n, 3))
        self.applied_forces_N = np.zeros((n, 3))
        self._first = True
        self._saved: dict[str, np.ndarray] | None = None
        self.history: list[MyocardiumRecord] = []
        self.timings_s = {"loads": 0.0, "solid": 0.0, "fluid": 0.0}
        self.p_ref_last_Pa = self.p_ref_Pa
        self._attached = False

    # ---- set-up ---------------------------------------------------------------------------------
    def attach(self) -> None:
        """Register the post-step hook on the fluid."""
        if self._attached:
            raise InputError("The coupling is attached already.", field="attach")
        self.fluid.add_post_step(self)
        self._attached = True

    # ---- the step -------------------------------------------------------------------------------
    def _tension(self, t: float) -> float | np.ndarray | None:
        if self.active_tension is None:
            return None
        return self.active_tension(t)

    def _fluid_loads(self, fluid: FluidSolver, step: int, time_s: float) -> float:
        """Blood-side loads of the current fluid fields into ``node_forces_N``; the mean pressure."""
        mk = self.ib.markers
        s, e = mk.ranges[self.index]
        if self.reference_point_m is not None:
            self.p_ref_last_Pa = self.p_ref_Pa - probe_pressure(fluid, self.reference_point_m)
        ev = self.loads
        ev.evaluate(fluid.padded, mk.X[s:e], mk.normal[s:e], mk.area[s:e], fluid.fluid.density_kg_per_m3,
                    fluid.nu, self.p_ref_last_Pa)
        if not np.isfinite(ev.force_N).all():
            raise SolverDiverged(f"Fluid loads on the myocardium are not finite at step {step}.", step=step,
                                 time_s=time_s, cause="nan")
        self.body.to_solid(ev.force_N, self.node_forces_N)
        area = mk.area[s:e]
        return float(np.dot(ev.pressure_Pa[:, 0], area) / area.sum())

    def _advance_solid(self, dt_s: float, forces: np.ndarray, ta: float | np.ndarray | None, step: int,
                       time_s: float) -> int:
        sol = self.solid
        try:
            subs = sol.advance(dt_s, forces, ta, safety=self.safety, max_substeps=self.max_substeps)
        except SolverDiverged as err:
            raise SolverDiverged(f"Myocardium coupling, fluid step {step}: {err}", step=step, time_s=time_s,
                                 cause=err.cause) from err
        vmax = float(np.sqrt(np.einsum("ij,ij->i", sol.v, sol.v).max()))
        if not vmax <= self.max_speed_m_per_s:
            raise SolverDiverged(f"Myocardium node speed {vmax:.3g} m/s above {self.max_speed_m_per_s:g} m/s "
                                 f"at fluid step {step}, t = {time_s:.6g} s (unstable coupling: the blood's "
                                 "added mass above the wall's? see solver.coupling.myocardium).",
                                 step=step, time_s=time_s, cause="speed")
        return subs

    def _record(self, step: int, time_s: float, mean_p: float, power: float, subs: int, iterations: int,
                residual: float) -> None:
        sol = self.solid
        vmax = float(np.sqrt(np.einsum("ij,ij->i", sol.v, sol.v).max()))
        self.history.append(MyocardiumRecord(step, time_s, self.body.cavity_volume(), self.body.wall_flux(),
                                             mean_p, power, sol.kinetic_energy(), sol.energy_J, subs, vmax,
                                             iterations, residual))

    def __call__(self, fluid: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        """The explicit coupling: the post-step hook :meth:`attach` registers."""
        t0 = time.perf_counter()
        mean_p = self._fluid_loads(fluid, step, time_s)
        fext = self.applied_forces_N
        if self._first or self.relaxation == 1.0:
            np.copyto(fext, self.node_forces_N)
            self._first = False
        else:  # F_applied = w F + (1 - w) F_applied,prev
            fext *= 1.0 - self.relaxation
            fext += self.relaxation * self.node_forces_N
        t1 = time.perf_counter()
        power = float(np.einsum("ij,ij->", self.node_forces_N, self.solid.v))  # at the step's start
        subs = self._advance_solid(dt_s, fext, self._tension(time_s - 0.5 * dt_s), step, time_s)
        t2 = time.perf_counter()
        self.timings_s["loads"] += t1 - t0
        self.timings_s["solid"] += t2 - t1
        self._record(step, time_s, mean_p, power, subs, 1, 0.0)

    def step(self, dt_s: float, tolerance: float = 1e-3, max_iterations: int = 30,
             omega0: float = 0.3) -> int:
        """One strongly coupled step of ``dt_s`` (do not :meth:`attach` for this): iterations on the
        wetted nodes' loads, by ``coupling_method``::

            F~_0 = the predictor: 2 H_n - H_n-1 ("extrapolate", the last two steps' converged loads;
                   H_n on the second step, zero on the first) or H_n ("last")
            repeat: solid from t_n with F~_k (and T_a(t_n + dt/2)) -> x, v at t_n+1
                    fluid from t_n with the IB at x, v                -> loads H_k = F(F~_k)
                    R_k = H_k - F~_k;  stop when |R_k| < tolerance |H_k|
                    F~_k+1 = the update below

        ``"aitken"``: Aitken's dynamic relaxation (Kuettler & Wall 2008), ``F~_k+1 = F~_k + w_k R_k``
        with ``w_k = -w_k-1 (R_k-1 . (R_k - R_k-1)) / |R_k - R_k-1|^2`` (w_0 = omega0, clipped to
        [0.02, 1]). ``"iqn-ils"``: interface quasi-Newton with an inverse Jacobian from least squares
        (Degroote, Bathe & Vierendeels 2009): the columns of V and W are the differences of successive
        residuals and of successive loads H of this step (and of the last ``iqn_reuse`` steps), newest
        first, filtered by a QR (Gram-Schmidt) pass that drops a column whose part orthogonal to the
        newer ones is below ``iqn_filter`` of its norm; ``c = argmin |V c + R_k|``, ``F~_k+1 = H_k + W c``
        (``F~_k + omega0 R_k`` while there are no columns). The columns are differences of iterates
        within one step (each with its own R = H - F~), never across steps, so the predicted F~_0 enters
        them only as this step's first iterate: a past step's columns stay valid whatever its start.

        Both states are restored from copies before each iteration after the first (the fluid's
        velocity, pressure, time and step count; the solid's positions, velocities, time, substep count
        and the warm start of its stability bound: a restarted iteration repeats the first bit for
        bit), so the fluid's other post-step hooks are held back and run once, after the converged
        iteration; use the IB's ``"predictor"`` forcing scheme (the two-stage one accumulates forces
        across calls). Stable where the explicit coupling is not (the added-mass ratio above one);
        each iteration costs a fluid step and a solid step. Returns the iterations;
        :class:`SolverDiverged` (cause ``"coupling"``) if they do not converge. The whole step runs
        with the fluid's ``threads`` (if it set any)."""
        if self._attached:
            raise InputError("step() drives the fluid itself: do not attach() the coupling as well.",
                             field="attach")
        if not (math.isfinite(tolerance) and tolerance > 0.0) or max_iterations < 1:
            raise InputError("tolerance must be > 0 and max_iterations >= 1.", field="tolerance")
        previous = numba.get_num_threads()
        if self.fluid.threads:  # the loads and the solid with the fluid's threads, as inside its steps
            numba.set_num_threads(self.fluid.threads)
        try:
            return self._step(dt_s, tolerance, max_iterations, omega0)
        finally:
            numba.set_num_threads(previous)

    def _iqn_update(self, V: list[np.ndarray], W: list[np.ndarray], r: np.ndarray,
                    h: np.ndarray) -> np.ndarray | None:
        """IQN-ILS: ``H + W c`` with ``c = argmin |V c + r|`` over the QR-filtered columns (this step's
        ``V``, ``W`` then the past steps', newest first); None without columns."""
        Vs, Ws = list(V), list(W)
        for pv, pw in self._iqn_past:
            Vs += pv
            Ws += pw
        q: list[np.ndarray] = []
        rcols: list[list[float]] = []
        keep: list[int] = []
        for j, v in enumerate(Vs):  # modified Gram-Schmidt, newest first: drop near-dependent columns
            nv = float(np.linalg.norm(v))
            if not nv > 0.0:
                continue
            u = v.copy()
            coef = []
            for qi in q:
                c_i = float(qi @ u)
                u -= c_i * qi
                coef.append(c_i)
            nu = float(np.linalg.norm(u))
            if nu < self.iqn_filter * nv:
                continue
            q.append(u / nu)
            rcols.append(coef + [nu])
            keep.append(j)
        if not keep:
            return None
        k = len(keep)
        Rm = np.zeros((k, k))
        for j, col in enumerate(rcols):
            Rm[:j + 1, j] = col
        c = solve_triangular(Rm, -(np.stack(q) @ r))  # V_k = Q R: c = argmin |V_k c + r|
        Wk = np.stack([Ws[j] for j in keep], axis=1)
        return h + Wk @ c

    def _step(self, dt_s: float, tolerance: float, max_iterations: int, omega0: float) -> int:
        fl, sol = self.fluid, self.solid
        if self._saved is None:
            self._saved = {k: a.copy() for k, a in fl.padded.items()}
        else:
            for k, a in fl.padded.items():
                np.copyto(self._saved[k], a)
        t_f, n_f = fl.time_s, fl.step_count
        # the solid's mutable state across advance(): x, v, time, substep count and the warm start of
        # its stability bound (TetSolid._pu, no public accessor); f, f_ext, energy_J and the work
        # arrays are recomputed (set_positions, advance), so a restart repeats an iteration exactly
        x0, v0, t_s, n_s, pu0 = sol.x.copy(), sol.v.copy(), sol.time_s, sol.substeps_taken, sol._pu.copy()
        ta = self._tension(t_f + 0.5 * dt_s)
        Ft = self.applied_forces_N  # the last step's converged loads H_n (zero at the start)
        hist = self._converged
        if self.predictor == "extrapolate" and len(hist) == 2:
            np.subtract(2.0 * hist[0], hist[1], out=Ft)  # 2 H_n - H_n-1 (hist[0] is H_n)
        iqn = self.coupling_method == "iqn-ils"
        wet = self.body.solid_nodes
        omega = float(omega0)
        R_prev: np.ndarray | None = None
        H_prev: np.ndarray | None = None
        V: list[np.ndarray] = []
        W: list[np.ndarray] = []
        hooks = fl._post_steps
        fl._post_steps = []
        res = math.inf
        try:
            for it in range(max_iterations):
                if it:
                    sol.set_positions(x0, v0)
                    sol.time_s, sol.substeps_taken = t_s, n_s
                    np.copyto(sol._pu, pu0)
                    for k, a in fl.padded.items():
                        np.copyto(a, self._saved[k])
                    fl.time_s, fl.step_count = t_f, n_f
                t0 = time.perf_counter()
                subs = self._advance_solid(dt_s, Ft, ta, n_f, t_f + dt_s)
                t1 = time.perf_counter()
                fl.advance(steps=1, dt=dt_s)
                t2 = time.perf_counter()
                mean_p = self._fluid_loads(fl, n_f, fl.time_s)
                self.timings_s["solid"] += t1 - t0
                self.timings_s["fluid"] += t2 - t1
                self.timings_s["loads"] += time.perf_counter() - t2
                if iqn:
                    H = self.node_forces_N[wet].reshape(-1)
                    R = H - Ft[wet].reshape(-1)
                    if R_prev is not None and H_prev is not None:
                        V.insert(0, R - R_prev)
                        W.insert(0, H - H_prev)
                    R_prev, H_prev = R, H
                    res = float(np.linalg.norm(R)) / max(float(np.linalg.norm(H)), 1e-300)
                    if res < tolerance:
                        break
                    new = self._iqn_update(V, W, R, H)
                    Ft[wet] = (Ft[wet] + omega * R.reshape(-1, 3)) if new is None else new.reshape(-1, 3)
                    continue
                R = self.node_forces_N - Ft
                res = float(np.linalg.norm(R)) / max(float(np.linalg.norm(self.node_forces_N)), 1e-300)
                if res < tolerance:
                    break
                if R_prev is not None:
                    d = R - R_prev
                    dd = float(np.einsum("ij,ij->", d, d))
                    if dd > 0.0:
                        omega = -omega * float(np.einsum("ij,ij->", R_prev, d)) / dd
                    omega = min(max(omega, 0.02), 1.0)
                    R_prev += d  # R_prev = R
                else:
                    R_prev = R.copy()
                Ft += omega * R
            else:
                raise SolverDiverged(f"Myocardium coupling did not converge in {max_iterations} iterations "
                                     f"at step {n_f} (relative load residual {res:.3g}).", step=n_f,
                                     time_s=fl.time_s, cause="coupling")
        finally:
            fl._post_steps = hooks
        if iqn and self.iqn_reuse > 0 and V:  # keep this step's columns for the next ones
            self._iqn_past.insert(0, (V, W))
            del self._iqn_past[self.iqn_reuse:]
        np.copyto(Ft, self.node_forces_N)  # the converged loads H_n+1 (the next step's predictor's)
        hn = hist.pop() if len(hist) == 2 else np.empty_like(Ft)
        np.copyto(hn, self.node_forces_N)
        hist.insert(0, hn)
        power = float(np.einsum("ij,ij->", self.node_forces_N, v0))  # at the step's start velocities
        self._record(n_f, fl.time_s, mean_p, power, subs, it + 1, res)
        for hook in hooks:
            hook(fl, n_f, fl.time_s, dt_s)
        return it + 1

    def series(self, name: str) -> np.ndarray:
        """One field of ``history`` as an array (e.g. ``"cavity_volume_m3"``)."""
        return np.array([getattr(r, name) for r in self.history])
