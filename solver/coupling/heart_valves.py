"""Reduced-order mitral and aortic valves of the left heart: one opening coordinate per leaflet.

Every mitral leaflet (anterior, posterior) and every aortic cusp is a :class:`solver.coupling.cusps.Cusp`
on its opening path ``x(q) = x_closed + q (x_open - x_closed)`` (the ends from
:mod:`solver.geometry.mitral_motion`: the coapted and the open mitral shapes; the valve level's cusps with
the Case's calcified band and :func:`solver.geometry.leaflets.open_configuration` for the aortic valve),
driven by the 3D loads on its faces after every fluid step (the caller passes them: the direct-forcing
reaction on the markers or :class:`solver.ib.LoadEvaluator`, as in :mod:`solver.coupling.valve_in_root`).

Coefficients (:func:`solver.coupling.cusps.leaflet_properties`):

- hinge stiffness calibrated by an opening pressure (the uniform pressure difference that holds the
  leaflet fully open, static ``q = dp / p_open``) times the Case's ``stiffness_scale``. Aortic: the valve
  level's :data:`solver.coupling.valve_in_root.OPENING_PRESSURE_MMHG` (6 mmHg, calibrated there on the
  regurgitant fraction). Mitral: :data:`MITRAL_OPENING_PRESSURE_MMHG` = 1.5 mmHg, a CHOICE, not a
  calibration: the normal mean diastolic transmitral gradient is about 1 mmHg and the E-wave peak 2-4
  mmHg, so the mitral valve is fully open at the early-filling gradient and partly open in diastasis.
- added inertia ``ADDED_MASS_FACTOR`` x the free-plate estimate and added damping with ``u_d =
  ADDED_DAMPING_VELOCITY``, the gap the grid cell (the valve level's values, measured there on the aortic
  cusp; not measured for the mitral leaflets), structural damping ratio ``DAMPING_RATIO``.
- the aortic band (``t <= t_b``) follows ``case.resolved_blocked_fraction`` as in the valve level
  (:func:`solver.geometry.mitral_motion.aortic_cusps`); the heart's own cusps are not used.

Measured with uniform pressure loads on the current shape (no fluid, so the structure alone: added
inertia and damping estimates off, since their lagged consistent terms expect the fluid's reaction in the
loads and without it they drive an oscillation; ``tests/solver/coupling/test_heart_valves.py``, 2.5 mm
leaflet meshes): forward 4 mmHg (mitral) / 15 mmHg (aortic) opens the anterior / posterior leaflet
fully in 11.8 / 8.3 ms and the cusps in 4.5 ms; the reverse closes them in 11.1 / 6.6 / 3.5 ms; with
loads on the closed shape the static opening is ``dp / (p_open stiffness_scale)`` to 1e-4. Geometric
orifice areas (annulus fractions): mitral 0.016 closed, 0.676 open; normal aortic 0.042 closed (the
valve level's coaptation gap), 1.0 open. 3D smoke run (real fluid and IB, 5 mm cells, rigid LA and LV,
a body force of 50 m/s^2 pushing the atrium's blood towards the ventricle, loads by
:meth:`HeartValves.update_from_ib`): after 32 ms q = 0.21 posterior, 0.027 anterior (the anterior's load
is a fifth of the posterior's), aortic <= 0.006. Not measured: the mitral leaflets' own added inertia and
damping (the aortic cusp's estimates are used), a whole beat.

Use with the fluid (one post-step hook)::

    valves = HeartValves(heart, case, box, RHO_BLOOD, time_s=fluid.time_s)
    ib = ImmersedBoundary(box, [..., *valves.bodies], ...)
    def hook(fl, step, time_s, dt):            # forces: (F_k, 3) per valve body, N
        valves.update(time_s, [forces_of_body(k) for k in range(len(valves.bodies))])
    fluid.add_post_step(hook)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from solver.case import Case
from solver.coupling.cusps import Cusp, leaflet_properties
from solver.coupling.valve_in_root import (
    ADDED_DAMPING_VELOCITY,
    ADDED_MASS_FACTOR,
    DAMPING_RATIO,
    MMHG,
    OPENING_PRESSURE_MMHG,
    RHO_BLOOD,
)
from solver.errors import InputError
from solver.geometry.left_heart import LeftHeart
from solver.geometry.mitral_motion import (
    aortic_annulus_centre_m,
    aortic_configurations,
    aortic_cusps,
    leaflet_columns,
    mitral_configurations,
    mitral_frame,
)
from solver.ib import PrescribedBody
from solver.metrics.flow3d import geometric_orifice_area
from solver.structure.material import MembraneMaterial
from solver.structure.mesh import TriangleMesh

#: Uniform pressure difference (mmHg, LA over LV) that holds a mitral leaflet fully open at stiffness
#: scale 1 (a choice, module docstring).
MITRAL_OPENING_PRESSURE_MMHG = 1.5
#: Leaflet names in the order of :attr:`HeartValves.bodies`.
NAMES = ("mitral_anterior", "mitral_posterior", "aortic_0", "aortic_1", "aortic_2")
#: Per valve: indices into NAMES.
VALVES = {"mitral": (0, 1), "aortic": (2, 3, 4)}


#: the open scales :func:`_clear_scale` tries, largest first
_SCALES = tuple(round(1.0 - 0.05 * k, 2) for k in range(19))


def _clear_scale(heart: LeftHeart, aortic: list[tuple[np.ndarray, np.ndarray]], largest: float,
                 cell_m: float, clearance_cells: float) -> float:
    """The largest scale of the aortic cusps' opening path (at most ``largest``, from :data:`_SCALES`)
    at which the median distance of their mobile nodes (those the full path moves by more than a
    quarter of a cell) from the aorta's wall (its nodes and face centroids, where its direct forcing's
    markers are) is at least ``clearance_cells`` cells; the smallest tried if none is."""
    from scipy.spatial import cKDTree

    ao = heart.aorta
    tree = cKDTree(np.vstack([ao.nodes[ao.faces].mean(axis=1), ao.nodes]))
    moving = [(closed, opened - closed) for closed, opened in aortic]
    masks = [np.linalg.norm(d, axis=1) > 0.25 * cell_m for _, d in moving]
    scales = [x for x in _SCALES if x <= largest + 1e-12]
    for x in scales:
        pts = np.vstack([(c + x * d)[m] for (c, d), m in zip(moving, masks, strict=True)])
        if len(pts) == 0 or float(np.median(tree.query(pts)[0])) >= clearance_cells * cell_m:
            return x
    return scales[-1]


class HeartValves:
    """The five reduced-order leaflets of the left heart and their ``PrescribedBody`` objects.

    Parameters
    ----------
    heart : :func:`solver.geometry.left_heart.left_heart` (its leaflet meshes are the bodies' meshes;
        the aortic cusps are rebuilt with ``case``'s band on the same grid).
    case : the Case (``stiffness_scale``, ``resolved_blocked_fraction``).
    box : the fluid's :class:`solver.grid.Box` (its cell is the gap of the added-damping estimate).
    fluid_density : kg/m^3.
    mitral_opening_pressure_mmHg, aortic_opening_pressure_mmHg : the hinge calibration (times the
        Case's ``stiffness_scale``).
    q0 : initial openings, one per leaflet in ``NAMES`` order, or a mapping name -> q (default all 0).
    """

    def __init__(self, heart: LeftHeart, case: Case, box: Any, fluid_density: float = RHO_BLOOD, *,
                 mitral_opening_pressure_mmHg: float = MITRAL_OPENING_PRESSURE_MMHG,
                 aortic_opening_pressure_mmHg: float = OPENING_PRESSURE_MMHG,
                 added_mass_factor: float = ADDED_MASS_FACTOR, damping_ratio: float = DAMPING_RATIO,
                 added_damping_velocity: float = ADDED_DAMPING_VELOCITY,
                 material: MembraneMaterial | None = None, aortic_open_scale: float = 1.0,
                 aortic_open_clearance_cells: float = 0.0, blocked_fraction: float | None = None,
                 q0: Any = None, time_s: float = 0.0):
        if not (math.isfinite(fluid_density) and fluid_density > 0.0):
            raise InputError("fluid_density must be > 0.", field="fluid_density")
        for name, val in (("mitral_opening_pressure_mmHg", mitral_opening_pressure_mmHg),
                          ("aortic_opening_pressure_mmHg", aortic_opening_pressure_mmHg)):
            if not (math.isfinite(val) and val > 0.0):
                raise InputError(f"{name} must be > 0.", field=name)
        if not (math.isfinite(aortic_open_scale) and 0.1 <= aortic_open_scale <= 1.0):
            raise InputError("aortic_open_scale must be in [0.1, 1].", field="aortic_open_scale")
        c = aortic_open_clearance_cells
        if not (isinstance(c, int | float) and math.isfinite(c) and 0.0 <= c <= 3.0):
            raise InputError("aortic_open_clearance_cells must be between 0 and 3.",
                             field="aortic_open_clearance_cells")
        q_init = self._initial(q0)
        material = material or MembraneMaterial()
        h = float(min(box.spacing))
        self.heart = heart
        self.fluid_density = float(fluid_density)
        common = dict(stiffness_scale=case.stiffness_scale, fluid_density=fluid_density,
                      added_mass_factor=added_mass_factor, damping_ratio=damping_ratio,
                      damping_velocity_m_per_s=added_damping_velocity, gap_m=h)
        meshes: list[TriangleMesh] = []
        cusps: list[Cusp] = []
        for lf, (closed, opened) in zip(heart.mitral_leaflets, mitral_configurations(heart), strict=True):
            idx, _ = leaflet_columns(lf)
            props = leaflet_properties(closed, opened, lf.mesh.faces, lf.thickness_m, idx[:, 0], idx[:, -1],
                                       material, opening_pressure_Pa=mitral_opening_pressure_mmHg * MMHG,
                                       **common)  # type: ignore[arg-type]
            meshes.append(lf.mesh.with_nodes(closed))
            cusps.append(Cusp(closed, opened, lf.mesh.faces, props, q0=q_init[len(cusps)], time_s=time_s))
        blocked = case.resolved_blocked_fraction if blocked_fraction is None else float(blocked_fraction)
        self.aortic_leaflets = aortic_cusps(heart, blocked)
        aortic = aortic_configurations(heart, blocked, self.aortic_leaflets)
        #: the aortic cusps' open end, as a fraction of the valve level's open configuration
        self.aortic_open_scale = (_clear_scale(heart, aortic, aortic_open_scale, h, c) if c > 0.0
                                  else float(aortic_open_scale))
        for cp, (closed, opened) in zip(self.aortic_leaflets, aortic, strict=True):
            opened = closed + self.aortic_open_scale * (opened - closed)  # the path's open end, pulled in
            n_s = len(np.unique(np.round(cp.s, 12)))
            n_t = cp.mesh.n_nodes // n_s
            idx = np.arange(cp.mesh.n_nodes).reshape(n_s, n_t)
            j_band = int(np.argmin(np.abs(cp.t.reshape(n_s, n_t)[0] - cp.band_t)))
            props = leaflet_properties(closed, opened, cp.mesh.faces, cp.thickness_m, idx[:, j_band],
                                       idx[:, -1], material,
                                       opening_pressure_Pa=aortic_opening_pressure_mmHg * MMHG, **common)  # type: ignore[arg-type]
            meshes.append(cp.mesh)
            cusps.append(Cusp(closed, opened, cp.mesh.faces, props, q0=q_init[len(cusps)], time_s=time_s))
        self.names = NAMES
        self.cusps = cusps
        self.meshes = meshes
        self.bodies = [PrescribedBody(m, c.motion) for m, c in zip(meshes, cusps, strict=True)]
        self._ib_rows: list[tuple[int, int]] | None = None
        self._ib_id = 0
        self._ib_force: list[np.ndarray] = []
        self._ib_scale = 0.0

    @staticmethod
    def _initial(q0: Any) -> list[float]:
        if q0 is None:
            return [0.0] * len(NAMES)
        if isinstance(q0, dict):
            bad = set(q0) - set(NAMES)
            if bad:
                raise InputError(f"Unknown leaflet names {sorted(bad)}; use {NAMES}.", field="q0")
            return [float(q0.get(n, 0.0)) for n in NAMES]
        vals = [float(x) for x in q0]
        if len(vals) != len(NAMES):
            raise InputError(f"q0 needs {len(NAMES)} values ({NAMES}).", field="q0")
        return vals

    # ---- coupling ---------------------------------------------------------------------------------
    def update(self, time_s: float, face_forces_per_body: list[np.ndarray]) -> None:
        """After a fluid step ending at ``time_s``: ``face_forces_per_body[k]`` the (F_k, 3) hydrodynamic
        load (N) on the faces of ``bodies[k]``."""
        if len(face_forces_per_body) != len(self.cusps):
            raise InputError(f"update needs one force array per body ({len(self.cusps)}).",
                             field="face_forces_per_body")
        for c, f in zip(self.cusps, face_forces_per_body, strict=True):
            if f.shape != (len(c.faces), 3):
                raise InputError("A body's face forces must be (n_faces, 3).", field="face_forces_per_body")
            c.update(time_s, c.generalized_force(f))

    def update_from_ib(self, ib: Any, time_s: float) -> None:
        """:meth:`update` with the loads of the direct forcing: the reaction ``-rho F A h`` on every marker
        (one per face) of the valve bodies in ``ib`` (:class:`solver.ib.ImmersedBoundary`, last RK
        substep, as ``valve_in_root``'s ``fsi_loads="ib"``). The bodies are found in ``ib`` by identity."""
        if self._ib_rows is None or self._ib_id != id(ib):
            listed = [id(b) for b in ib.markers.bodies]
            try:
                rows = [ib.markers.ranges[listed.index(id(b))] for b in self.bodies]
            except ValueError as err:
                raise InputError("The valve bodies are not in this ImmersedBoundary.", field="ib") from err
            self._ib_rows, self._ib_id = rows, id(ib)
            self._ib_force = [np.zeros((hi - lo, 3)) for lo, hi in rows]
            self._ib_scale = -self.fluid_density * float(np.cbrt(ib.box.cell_volume))
        mk = ib.markers
        for (s, e), buf in zip(self._ib_rows, self._ib_force, strict=True):
            np.multiply(ib.marker_force[s:e], (self._ib_scale * mk.area[s:e])[:, None], out=buf)
        self.update(time_s, self._ib_force)

    @property
    def opening(self) -> dict[str, np.ndarray]:
        """Opening q of every leaflet at the end of the last update (0 closed, 1 fully open), per valve:
        ``{"mitral": [anterior, posterior], "aortic": [cusp 0, 1, 2]}``."""
        return {v: np.array([self.cusps[i].q for i in ids]) for v, ids in VALVES.items()}

    @property
    def opening_by_leaflet(self) -> dict[str, float]:
        """The same by leaflet name (``NAMES``)."""
        return {n: c.q for n, c in zip(self.names, self.cusps, strict=True)}

    def nodes(self, time_s: float | None = None) -> list[np.ndarray]:
        """Node positions of every leaflet at ``time_s`` (default: the last update's time)."""
        return [c.motion(c.t if time_s is None else time_s)[0] for c in self.cusps]

    # ---- checkpoints ------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The dynamic state (q, v, the last velocity jump, time, last load per leaflet, history length)."""
        return {"q": np.array([c.q for c in self.cusps]), "v": np.array([c.v for c in self.cusps]),
                "dv": np.array([c.dv for c in self.cusps]), "t": np.array([c.t for c in self.cusps]),
                "last_Q": np.array([c.last_Q for c in self.cusps]),
                "history_len": np.array([len(c.history["t_s"]) for c in self.cusps])}

    def restore(self, state: dict[str, Any]) -> None:
        """Set the state of :meth:`state` back (the histories are cut to their recorded length)."""
        for k, c in enumerate(self.cusps):
            c.q, c.v, c.dv = float(state["q"][k]), float(state["v"][k]), float(state["dv"][k])
            c.t, c.last_Q = float(state["t"][k]), float(state["last_Q"][k])
            c._cache_t = math.nan
            n = int(state["history_len"][k])
            for key in c.history:
                del c.history[key][n:]

    # ---- metrics ----------------------------------------------------------------------------------
    def geometric_orifice_areas(self, time_s: float | None = None, resolution: int = 400,
                                valves: tuple[str, ...] = tuple(VALVES)) -> dict[str, float]:
        """Projected open area (m^2) of each of ``valves``' annulus disc at ``time_s``
        (:func:`solver.metrics.flow3d.geometric_orifice_area`)."""
        x = self.nodes(time_s)
        c_m, n_m, _, _, r_m = mitral_frame(self.heart)
        frames = {"mitral": (c_m, n_m, r_m),
                  "aortic": (aortic_annulus_centre_m(self.heart), np.array([0.0, 0.0, 1.0]),
                             0.5e-3 * self.heart.params.aortic_diameter_mm)}
        out = {}
        for valve in valves:
            ids = VALVES[valve]
            offs = np.cumsum([0] + [len(x[i]) for i in ids])[:-1]
            verts = np.concatenate([x[i] for i in ids])
            tris = np.concatenate([self.cusps[i].faces + o for i, o in zip(ids, offs, strict=True)])
            centre, axis, radius = frames[valve]
            out[valve] = geometric_orifice_area(verts, tris, centre, axis, radius, resolution)
        return out
