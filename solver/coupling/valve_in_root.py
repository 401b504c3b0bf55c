"""The valve-in-root scene (issue #5, first 3D clinical level): aortic valve in its root over one systole.

Set-up (SI units, root axis along +z, ``z = 0`` at the annulus, :mod:`solver.geometry`)::

    box       x, y in [-W, W] (W = the largest sinus radius + one cell), z over the root's length
    z-        Inflow: a plug profile inside the LVOT (r < R - h/2), scaled every substep so that the
              face flux is Q(t): ``inflow="0d"`` (default) the 0D model's aortic flow; ``inflow="lumped"``
              the flux of :class:`solver.coupling.lumped.SystolicLoop` (LV elastance + LVOT inertance
              driven by the measured 3D drop, Windkessel downstream; Q may reverse)
    z+        Open (p = 0, zero-gradient velocity; with the loop the absolute outlet pressure is the
              Windkessel's)
    x, y      resting walls
    root      RigidBody (the wall of :func:`aortic_root_mesh`, open tube from the LV side to the
              ascending aorta, reaching both z faces so that no flow bypasses the valve)
    cusps     three PrescribedBody on the opening path ``x = x_closed + s (x_open - x_closed)``
              (``x_open`` :func:`open_configuration`: the mobile part swung parallel to the axis about the
              band's edge; the calcified band ``t <= t_b`` never moves):
              ``leaflets="kinematic"`` (default): s = zeta(t), the 0D model's aortic opening state, no
              leaflet mechanics;
              ``leaflets="fsi"``: s = q_k(t), one coordinate per cusp obeying
              ``I q'' + c q' + k q = Q_k`` (:mod:`solver.coupling.cusps`), Q_k the virtual work of the 3D
              loads on the cusp's faces after every fluid step (``fsi_loads="ib"``: the reaction of the
              direct forcing on its markers), k the hinge stiffness (the calibrated opening pressure
              OPENING_PRESSURE_MMHG x the Case's ``stiffness_scale``), the fluid's added inertia
              (ADDED_MASS_FACTOR x the free-plate estimate) and damping (ADDED_DAMPING_VELOCITY)
              implicit with their lagged consistent terms, stops at q = 0 (coapted) and 1
    exterior  direct forcing u = 0 on the staggered points more than one cell outside the root wall
              (the box corners are not part of the scene; without it the diffuse IB wall leaked the LV
              pressure into a bypass around the valve)
    fluid     blood density 1060 kg/m^3; viscosity by default max(3.5e-6, V_SCALE h / CELL_REYNOLDS)
              m^2/s, a COARSE-GRID STABILISING FLOOR (5e-4 m^2/s at h = 2.5 mm, 143x blood) for the
              energy-conserving central scheme, which blew up with blood's viscosity;
              ``advection="upwind3"`` (the fluid core's upwind-biased option) runs blood's viscosity
              (``viscosity_m2_per_s=3.5e-6``); explicit viscous terms, RK3, adaptive CFL 0.5 with a cap
              0.5 h / (expected jet speed); MLS direct forcing (``scheme="predictor"``, IB_ITERATIONS = 4
              sweeps) on root and cusps, cusp markers every LEAFLET_MARKERS = 0.5 cells (2 sweeps and
              0.8-cell markers let the stenotic band leak: severe jet 3.7 m/s below moderate's 6.3 m/s)

Why the FSI is reduced-order: the explicit coupler of full spring-network leaflets
(:mod:`solver.coupling.fsi`) is unstable for a light membrane (added mass). One coordinate per cusp
keeps the paper's frozen band and a mobile part that the flow opens and the reverse pressure closes;
its added inertia and damping can be measured and treated implicitly (``docs/validation-valve.md``).

Outputs, sampled after every fluid step over the run (kinematic: the 0D ejection; fsi: ``lead_s``
before the 0D opening to ``tail_s`` after the 0D closure, at most until the 0D mitral opening):

- peak jet velocity: max |u| (cell centres) for ``0 <= z <= z_STJ`` and ``r < R_annulus``, over the samples
  with the opening (zeta, or the mean q) at least half its maximum (as the 0D metric);
- geometric orifice area (:func:`solver.geometry.geometric_orifice_area` of the cusp triangles) at
  the widest opening; EOA by continuity (forward volume / VTI of the axial jet);
- pressure drop ``p(LV probe) - p(aortic probe)`` (probes on the axis at mid-LVOT and at the STJ +
  a third of the ascending part), mean (time-weighted) and peak over the samples with forward inflow;
  absolute LV and aortic peaks (``p_lv_peak_mmHg``, ``p_ao_peak_mmHg``: the loop's, or the 0D aortic
  pressure plus the probes);
- forward / backward volume through the annulus plane and the regurgitant fraction;
- aortic wall WSS at peak flow: the root's faces above the annulus (sinuses, STJ, ascending part), lumen
  side, through :class:`solver.ib.LoadEvaluator` (``aortic_wss_max_Pa``, ``_p99_Pa``, ``_mean_Pa``);
- leaflet WSS per face and wet side at peak flow through :class:`solver.ib.LoadEvaluator`
  (``fields["leaflet_wss_Pa"]``, (F, 2) per cusp, NaN on a side whose probes leave the fluid) and per
  face without NaN (``leaflet_wss_face_Pa``: the larger wet side, 0 where ``leaflet_wss_wet`` is False).

Design, measured numbers and limits: ``docs/ib-structure.md`` ("Valve in root") and
``docs/validation-valve.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from solver.case import Case
from solver.coupling.cusps import Cusp, leaflet_properties
from solver.coupling.root_scene import (
    build_root_scene,
    exterior_forcing,
    inflow_mask,
    lumped_loop,
    probes,
    trilinear_centres,
)
from solver.errors import Cancelled, InputError, SolverDiverged
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.geometry import (
    geometric_orifice_area,
    open_configuration,
)
from solver.ib import Body, ImmersedBoundary, LoadEvaluator, PrescribedBody, RigidBody
from solver.metrics.flow3d import wss_summary
from solver.structure.material import MembraneMaterial

RHO_BLOOD = 1060.0
NU_BLOOD = 3.5e-6
MMHG = 133.322
#: Cell Reynolds number of the expected jet that sets the coarse-grid viscosity floor.
CELL_REYNOLDS = 20.0
#: Velocity scale (m/s) of that floor (a normal peak jet is about 1.3 m/s, a severe one 4-5 m/s).
V_SCALE = 4.0
#: Leaflet mesh spacing in cells and direct-forcing sweeps (a tight band against the stenotic pressure drop).
LEAFLET_MARKERS = 0.5
IB_ITERATIONS = 4
#: Leaflet modes of :func:`run_valve_in_root`.
LEAFLET_MODES = ("kinematic", "fsi")
#: Inflow modes: the 0D aortic flow imposed, or the lumped LV/Windkessel loop around the 3D domain.
INFLOW_MODES = ("0d", "lumped")
#: Structural damping ratio of the FSI cusps (the fluid adds its own).
DAMPING_RATIO = 0.2
#: Multiple of the free-plate estimate rho l sum A |dx/dq|^2 used as the implicit added inertia: the
#: confined root's added inertia is far larger (factors 1, 2.5, 10 diverged in the normal case at 2.5 mm,
#: 30 ran; docs/validation-valve.md)
ADDED_MASS_FACTOR = 7.0
#: u_d of the added damping estimate c_a = rho_f L sum A |dx/dq|^2 u_d / h^2 (solver.coupling.cusps): the
#: measured damping of the normal cusp at 2.5 mm, 2.4e-4 (q = 0.5) to 4e-3 J s (q = 0.9), brackets it
ADDED_DAMPING_VELOCITY = 0.2
#: Pressure difference that holds an FSI cusp fully open at stiffness scale 1, the same for every mobile part
#: (solver.coupling.cusps). The normal cusp's plate hinge (bending modulus 500 kPa, 1.5 mm) gives 3.0 mmHg;
#: CALIBRATED to 6: the normal valve's regurgitant fraction (fsi + lumped loop, upwind3, blood's viscosity)
#: was 7.0 / 6.2 / 4.1 / 3.2 % for 1.5 / 3 / 6 / 12 mmHg at 2.5 mm and 12.5 / 4.2 % for 3 / 6 at 2.0 mm
#: (docs/validation-valve.md); 6 is the lowest tried below 5 % at both grids
OPENING_PRESSURE_MMHG = 6.0

#: Where the FSI cusps take their loads from: the direct-forcing reaction on their markers, or the
#: LoadEvaluator's probes 1.5 and 3 cells off each face.
FSI_LOAD_SOURCES = ("ib", "probes")
FSI_LABEL = ("reduced-order FSI (one opening coordinate per cusp driven by the 3D loads, hinge stiffness "
             "from an opening pressure, added inertia and damping implicit), band frozen")

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


def cusp_constants() -> dict[str, float]:
    """The reduced-order cusps' coupling constants every scene with FSI cusps uses (for the levels'
    model fingerprints, :attr:`solver.fidelity.FidelityLevel.model_defaults`)."""
    return {"added_mass_factor": ADDED_MASS_FACTOR, "added_damping_velocity": ADDED_DAMPING_VELOCITY,
            "damping_ratio": DAMPING_RATIO}


def _zeta_series(t: np.ndarray, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = np.clip(np.asarray(zeta, float), 0.0, 1.0)
    return z, np.gradient(z, t)


class _Cusp:
    """Kinematic cusp: linear blend between the closed and open node positions by zeta(t)."""

    def __init__(self, closed: np.ndarray, opened: np.ndarray, t_s: np.ndarray, zeta: np.ndarray,
                 dzeta: np.ndarray):
        self.closed, self.delta = closed, opened - closed
        self.t_s, self.zeta, self.dzeta = t_s, zeta, dzeta
        self._x = closed.copy()
        self._v = np.zeros_like(closed)

    def __call__(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        z = float(np.interp(time_s, self.t_s, self.zeta))
        dz = float(np.interp(time_s, self.t_s, self.dzeta))
        np.multiply(self.delta, z, out=self._x)
        self._x += self.closed
        np.multiply(self.delta, dz, out=self._v)
        return self._x, self._v




def run_valve_in_root(case: Case, resolution_mm: float = 2.0, progress: ProgressFn | None = None,
                      should_cancel: CancelFn | None = None, *, window_s: tuple[float, float] | None = None,
                      dt_s: float | None = None, flow_scale: float = 1.0, threads: int = 1,
                      chunks: int = 20, zeroD: Any = None, leaflets: str = "kinematic",
                      added_mass_factor: float | None = None, damping_ratio: float = DAMPING_RATIO,
                      lead_s: float = 0.0, tail_s: float = 0.0, inflow: str = "0d",
                      advection: str = "central", viscosity_m2_per_s: float | None = None,
                      fsi_loads: str = "ib", added_damping_velocity: float | None = None,
                      cusp_q0: float = 0.0,
                      cusp_prescribed: Callable[[float], tuple[float, float]] | None = None,
                      coaptation_gap_mm: float | None = None,
                      ) -> dict[str, Any]:
    """Run the valve-in-root scene for ``case`` over the 0D model's ejection and return metrics and fields.

    Parameters
    ----------
    resolution_mm : grid spacing (and marker spacing) in mm; 2-2.5 mm runs a systole in about a minute
        on one core (``docs/validation-valve.md``).
    progress, should_cancel : as :func:`solver.run.simulate` (polled between ``chunks`` chunks).
    window_s : optional (start, end) within the ejection, s (tests run a short window around peak).
    dt_s : fixed fluid step instead of the adaptive one (a too large step raises SolverDiverged).
    flow_scale : multiplies the 0D flow (1 = the case's own flow).
    zeroD : a precomputed ``simulate(case, "0d")`` result for the same case (else it is run here).
    leaflets : ``"kinematic"`` (opened by the 0D state zeta) or ``"fsi"`` (reduced-order FSI,
        :mod:`solver.coupling.cusps`: one opening coordinate per cusp driven by the 3D loads, hinge
        stiffness from an opening pressure times the Case's ``stiffness_scale``).
    added_mass_factor, damping_ratio : FSI only, see :func:`solver.coupling.cusps.leaflet_properties`
        (``added_mass_factor=0`` is the plain explicit coupling, kept to measure its instability).
    lead_s, tail_s : FSI only: start this long before the 0D opening (the cusps start closed, q = 0) and
        go on this long after the end of the 0D ejection (the closure), at most until the 0D mitral
        opening (the lumped loop has the mitral valve closed).
    inflow : ``"0d"`` (the plug carries the 0D model's aortic flow, outflow p = 0) or ``"lumped"``
        (:class:`solver.coupling.lumped.SystolicLoop`: LV elastance + LVOT inertance drive the plug
        flux from the 3D pressure drop, a Windkessel gives the absolute aortic pressure; Q may reverse,
        so closure and regurgitation are the 3D valve's own).
    advection : the fluid's advection scheme (:data:`solver.fluid.parameters.ADVECTION_SCHEMES`;
        ``"upwind3"`` adds an upwind-biased dissipation that lets a lower viscosity run).
    fsi_loads : FSI only: ``"ib"`` (default) the reaction ``-rho F A h`` of the direct forcing on each cusp
        marker (last RK substep), or ``"probes"``, :class:`solver.ib.LoadEvaluator` (``(-p n + tau . n) A``
        from probes 1.5 and 3 cells off each face; next to the root wall they reach the exterior and,
        measured, held the open cusps open under reverse flow).
    added_damping_velocity : FSI only: ``u_d`` of the added damping estimate (None: ADDED_DAMPING_VELOCITY;
        0 leaves the fluid's damping explicit).
    cusp_q0, cusp_prescribed : FSI only: initial opening of the cusps, and a prescribed ``q(t) -> (q, dq/dt)``
        for all three (measurement mode of :class:`solver.coupling.cusps.Cusp`; the loads are recorded in
        ``fields["cusp_history"]``).
    viscosity_m2_per_s : kinematic viscosity; None: the coarse-grid floor ``max(3.5e-6, V_SCALE h /
        CELL_REYNOLDS)``.
    coaptation_gap_mm : gap between the closed cusps' free edges
        (:class:`solver.geometry.leaflets.LeafletParameters`; None: its default, 0.4 mm).

    Raises
    ------
    InputError for bad arguments; SolverDiverged (with ``cause`` and step/time) when the flow blows up;
    Cancelled when ``should_cancel()`` is true.
    """
    if not (isinstance(resolution_mm, (int, float)) and 0.25 <= resolution_mm <= 5.0):
        raise InputError("resolution_mm must be between 0.25 and 5.", field="resolution_mm")
    if not (math.isfinite(flow_scale) and flow_scale >= 0.0):
        raise InputError("flow_scale must be a finite number >= 0.", field="flow_scale")
    if chunks < 1:
        raise InputError("chunks must be >= 1.", field="chunks")
    if leaflets not in LEAFLET_MODES:
        raise InputError(f"leaflets must be one of {LEAFLET_MODES}.", field="leaflets")
    for name, val in (("lead_s", lead_s), ("tail_s", tail_s)):
        if not (math.isfinite(val) and 0.0 <= val <= 0.2):
            raise InputError(f"{name} must be in [0, 0.2] s.", field=name)
    if added_mass_factor is None:
        added_mass_factor = ADDED_MASS_FACTOR
    if added_damping_velocity is None:
        added_damping_velocity = ADDED_DAMPING_VELOCITY
    if not (math.isfinite(added_damping_velocity) and added_damping_velocity >= 0.0):
        raise InputError("added_damping_velocity must be >= 0.", field="added_damping_velocity")
    if not 0.0 <= cusp_q0 <= 1.0:
        raise InputError("cusp_q0 must be in [0, 1].", field="cusp_q0")
    fsi = leaflets == "fsi"
    if inflow not in INFLOW_MODES:
        raise InputError(f"inflow must be one of {INFLOW_MODES}.", field="inflow")
    lumped = inflow == "lumped"
    if fsi_loads not in FSI_LOAD_SOURCES:
        raise InputError(f"fsi_loads must be one of {FSI_LOAD_SOURCES}.", field="fsi_loads")
    wall0 = time.perf_counter()
    if zeroD is None:
        from solver.run import simulate
        zeroD = simulate(case, "0d")
    ts = zeroD.timeseries
    t0d = np.asarray(ts["t_s"], float)
    Q0d = np.asarray(ts["Q_aortic_mL_per_s"], float) * 1e-6 * flow_scale  # m^3/s
    zeta, dzeta = _zeta_series(t0d, np.asarray(ts["zeta_aortic"], float))
    fwd = np.nonzero(Q0d > 0.0)[0]
    if fwd.size < 2:
        raise InputError("The 0D beat has no ejection (no forward aortic flow).", field="case")
    t_open = float(t0d[fwd[0]]) - (lead_s if fsi else 0.0)
    t_close = float(t0d[fwd[-1]]) + (tail_s if fsi else 0.0)
    if tail_s > 0.0 and fsi:
        qm = np.asarray(ts["Q_mitral_mL_per_s"], float)
        m_open = np.nonzero((qm > 0.0) & (t0d > t0d[fwd[-1]]))[0]
        if m_open.size:
            t_close = min(t_close, float(t0d[m_open[0]]) - 0.002)
    if window_s is not None:
        t_start, t_end = max(t_open, float(window_s[0])), min(t_close, float(window_s[1]))
        if not t_end > t_start:
            raise InputError("window_s must overlap the ejection.", field="window_s")
    else:
        t_start, t_end = t_open, t_close
    i_peak = int(np.argmax(np.where((t0d >= t_start) & (t0d <= t_end), Q0d, -np.inf)))
    t_peak = float(t0d[i_peak])

    # ---- geometry ----------------------------------------------------------------------------
    h = 1e-3 * float(resolution_mm)
    nu_eff = (max(NU_BLOOD, V_SCALE * h / CELL_REYNOLDS) if viscosity_m2_per_s is None
              else float(viscosity_m2_per_s))
    if not (math.isfinite(nu_eff) and nu_eff > 0.0):
        raise InputError("viscosity_m2_per_s must be a positive number.", field="viscosity_m2_per_s")
    scene = build_root_scene(case, resolution_mm, LEAFLET_MARKERS, coaptation_gap_mm)
    root, lp, cusp_leaflets, root_mesh = scene.root, scene.leaflet_parameters, scene.leaflets, scene.root_mesh
    n_s, n_t, R, box = scene.n_s, scene.n_t, scene.annulus_radius_m, scene.box
    cusps: list[Any] = []
    material = MembraneMaterial()
    for k, lf in enumerate(cusp_leaflets):
        opened = open_configuration(lf, root, lp, k=k)
        if fsi:
            idx = np.arange(lf.mesh.n_nodes).reshape(n_s, n_t)
            j_band = int(np.argmin(np.abs(lf.t.reshape(n_s, n_t)[0] - lf.band_t)))
            props = leaflet_properties(lf.mesh.nodes, opened, lf.mesh.faces, lf.thickness_m, idx[:, j_band],
                                       idx[:, -1], material, stiffness_scale=case.stiffness_scale,
                                       fluid_density=RHO_BLOOD, added_mass_factor=added_mass_factor,
                                       damping_ratio=damping_ratio,
                                       damping_velocity_m_per_s=added_damping_velocity, gap_m=h,
                                       opening_pressure_Pa=OPENING_PRESSURE_MMHG * MMHG)
            cusps.append(Cusp(lf.mesh.nodes.copy(), opened, lf.mesh.faces, props, q0=cusp_q0, time_s=t_start,
                              prescribed=cusp_prescribed))
        else:
            cusps.append(_Cusp(lf.mesh.nodes.copy(), opened, t0d, zeta, dzeta))

    # ---- fluid --------------------------------------------------------------------------------
    # cap the step by the expected jet speed (peak flow through the open orifice) and the cusps' speed:
    # the adaptive step alone would take a huge first step from rest at the opening
    q_ref = float(np.max(Q0d[fwd]))
    goa_open = geometric_orifice_area([c.closed[lf.mesh.faces] + c.delta[lf.mesh.faces]
                                       for c, lf in zip(cusps, cusp_leaflets, strict=True)], R, 200)
    v_ref = q_ref / max(goa_open, 0.05 * R * R)
    v_cusp = float(np.abs(dzeta).max()) * max(float(np.abs(c.delta).max()) for c in cusps)
    stepping = TimeStepping(viscous="explicit", cfl=0.5, dt_max_s=0.5 * h / max(v_ref, v_cusp, 0.1),
                            advection=advection)
    # coarse-grid stabilising viscosity: the energy-conserving central scheme has no numerical
    # dissipation, and at cell Reynolds numbers of thousands (blood, h = 2 mm, 1-4 m/s) the run blew up;
    # nu_eff = max(nu_blood, V_SCALE h / CELL_REYNOLDS), the same for every case at a given grid
    params = FluidParameters(kinematic_viscosity_m2_per_s=nu_eff, density_kg_per_m3=RHO_BLOOD)
    fluid = FluidSolver(box, params, stepping, threads=threads, planner_effort="FFTW_ESTIMATE")
    inflow_face = fluid.face_velocity("z-")
    mask = inflow_mask(scene, fluid)
    plug_area = float(mask.sum()) * box.spacing[0] * box.spacing[1]

    def boundary(fl: FluidSolver, time_s: float) -> None:
        q = float(np.interp(time_s, t0d, Q0d))
        np.multiply(mask, q / plug_area, out=inflow_face.w)

    loop = None
    if lumped:
        loop = lumped_loop(case, scene, t_start, zeroD)
    else:
        fluid.add_boundary_update(boundary)
    # the fluid outside the root is not part of the scene (registered before the IB)
    fluid.add_forcing(exterior_forcing(scene))
    bodies: list[Body] = [RigidBody(root_mesh)]
    bodies += [PrescribedBody(lf.mesh, c) for lf, c in zip(cusp_leaflets, cusps, strict=True)]
    ib = ImmersedBoundary(box, bodies, iterations=IB_ITERATIONS, density_kg_per_m3=RHO_BLOOD)
    ib.attach(fluid, scheme="predictor")
    fluid.time_s = t_start
    if loop is not None:
        loop.attach(fluid, mask)
    else:
        boundary(fluid, t_start)
    # FSI: the loads on the cusps after every fluid step drive their opening coordinates (one
    # evaluator over the three cusps' markers, contiguous after the root's)
    mk = ib.markers
    c_lo, c_hi = mk.ranges[1][0], mk.ranges[3][1]
    probe_loads = LoadEvaluator(box, c_hi - c_lo, 1.5, (1, -1)) if fsi and fsi_loads == "probes" else None

    ib_force = np.zeros((c_hi - c_lo, 3))
    h_cell = float(np.cbrt(box.cell_volume))

    def fsi_update(fl: FluidSolver, step: int, time_s: float, step_dt: float) -> None:
        if probe_loads is None:
            # the reaction of the direct forcing on the cusp markers (last substep): -rho F A h
            np.multiply(ib.marker_force[c_lo:c_hi], (-RHO_BLOOD * h_cell * mk.area[c_lo:c_hi])[:, None],
                        out=ib_force)
            forces = ib_force
        else:
            probe_loads.evaluate(fl.padded, mk.X[c_lo:c_hi], mk.normal[c_lo:c_hi], mk.area[c_lo:c_hi],
                                 RHO_BLOOD, fl.nu)
            forces = probe_loads.force_N
        for k, c in enumerate(cusps):
            s, e = mk.ranges[k + 1]
            c.update(time_s, c.generalized_force(forces[s - c_lo:e - c_lo]))

    if fsi:
        fluid.add_post_step(fsi_update)

    # ---- sampling -----------------------------------------------------------------------------
    pr = probes(scene)
    jet_region, p_lv_at, p_ao_at = pr.jet_region, pr.p_lv_at, pr.p_ao_at
    rec: dict[str, list[float]] = {k: [] for k in ("t_s", "dt_s", "Q_mL_per_s", "zeta", "jet_m_per_s",
                                                   "jet_axial_m_per_s", "p_lv_mmHg", "p_ao_mmHg", "opening",
                                                   "Q_annulus_mL_per_s", "p_ao_0d_mmHg", "p_lv_0d_mmHg")}
    if fsi:
        rec.update({f"q_cusp{k}": [] for k in range(3)})
    # flux through the annulus plane (the w faces nearest z = 0, inside the annulus)
    k_ann = int(np.argmin(np.abs(box.padded_coordinates("w", 2))))
    XW, YW = np.meshgrid(box.padded_coordinates("w", 0), box.padded_coordinates("w", 1), indexing="ij")
    ann_mask = (np.hypot(XW, YW) < R).astype(float) * (box.spacing[0] * box.spacing[1])
    pao0d = np.asarray(ts["P_Ao_mmHg"], float)
    plv0d = np.asarray(ts["P_LV_mmHg"], float)
    evaluators = [LoadEvaluator(box, lf.mesh.n_faces, 1.5, (1, -1)) for lf in cusp_leaflets]
    # aortic wall WSS: the root body's faces on the aortic side of the annulus (sinuses, STJ, ascending
    # part), evaluated on the lumen side (the side the face normal points to when it points at the axis)
    root_faces_z = root_mesh.nodes[root_mesh.faces].mean(axis=1)
    aortic_faces = root_faces_z[:, 2] >= 0.0
    root_eval = LoadEvaluator(box, root_mesh.n_faces, 1.5, (1, -1))
    peak: dict[str, Any] = {}
    widest: dict[str, Any] = {"opening": -1.0, "nodes": None}

    def centre_speed(fl: FluidSolver) -> np.ndarray:
        P = fl.padded
        u, v, w = P["u"], P["v"], P["w"]
        uc = 0.5 * (u[:-2, 1:-1, 1:-1] + u[1:-1, 1:-1, 1:-1])
        vc = 0.5 * (v[1:-1, :-2, 1:-1] + v[1:-1, 1:-1, 1:-1])
        wc = 0.5 * (w[1:-1, 1:-1, :-2] + w[1:-1, 1:-1, 1:-1])
        return np.sqrt(uc * uc + vc * vc + wc * wc)

    def wc_axial(fl: FluidSolver) -> np.ndarray:
        w = fl.padded["w"]
        return 0.5 * (w[1:-1, 1:-1, :-2] + w[1:-1, 1:-1, 1:-1])

    def sample(fl: FluidSolver, step: int, time_s: float, step_dt: float) -> None:
        speed = centre_speed(fl)
        p = fl.padded["p"]
        rec["t_s"].append(time_s)
        rec["dt_s"].append(step_dt)
        if loop is not None:
            q_now, pao_now, plv_now = loop.flow_m3_per_s, loop.p_ao_Pa / MMHG, loop.p_lv_Pa / MMHG
        else:
            q_now = float(np.interp(time_s, t0d, Q0d))
            pao_now, plv_now = float(np.interp(time_s, t0d, pao0d)), float(np.interp(time_s, t0d, plv0d))
        rec["Q_mL_per_s"].append(q_now * 1e6)
        rec["zeta"].append(float(np.interp(time_s, t0d, zeta)))
        rec["jet_m_per_s"].append(float(speed[jet_region].max()))
        rec["jet_axial_m_per_s"].append(float(wc_axial(fl)[jet_region].max()))
        rec["p_lv_mmHg"].append(RHO_BLOOD * trilinear_centres(p, box, p_lv_at) / MMHG)
        rec["p_ao_mmHg"].append(RHO_BLOOD * trilinear_centres(p, box, p_ao_at) / MMHG)
        rec["p_ao_0d_mmHg"].append(pao_now)
        rec["p_lv_0d_mmHg"].append(plv_now)
        rec["Q_annulus_mL_per_s"].append(float(np.sum(fl.padded["w"][:, :, k_ann] * ann_mask)) * 1e6)
        if fsi:
            qs = [c.q_at(time_s)[0] for c in cusps]
            for k, q in enumerate(qs):
                rec[f"q_cusp{k}"].append(q)
            rec["opening"].append(float(np.mean(qs)))
        else:
            rec["opening"].append(rec["zeta"][-1])
        if rec["opening"][-1] > widest["opening"]:
            widest.update(opening=rec["opening"][-1], nodes=[c(time_s)[0].copy() for c in cusps])
        if not peak and time_s >= t_peak - 1e-12:
            mk = ib.markers
            wss = []
            for k, ev in enumerate(evaluators):
                s, e = mk.ranges[k + 1]
                ev.evaluate(fl.padded, mk.X[s:e], mk.normal[s:e], mk.area[s:e], RHO_BLOOD, fl.nu)
                wss.append(ev.wss_Pa.copy())
            areas = [mk.area[slice(*mk.ranges[k + 1])].copy() for k in range(3)]
            s0, e0 = mk.ranges[0]
            root_eval.evaluate(fl.padded, mk.X[s0:e0], mk.normal[s0:e0], mk.area[s0:e0], RHO_BLOOD, fl.nu)
            # lumen side: +1 where the normal points towards the axis, else -1 (column 1)
            inward = np.einsum("ij,ij->i", mk.normal[s0:e0], -root_faces_z * np.array([1.0, 1.0, 0.0])) > 0.0
            wall = np.where(inward, root_eval.wss_Pa[:, 0], root_eval.wss_Pa[:, 1])
            peak.update(aorta_wss=wall, aorta_area=mk.area[s0:e0].copy())
            peak.update(time_s=time_s, wss=wss, area=areas,
                        nodes=[c(time_s)[0].copy() for c in cusps])

    fluid.add_post_step(sample)
    e_ref = 0.5 * v_ref ** 2 * float(np.prod(box.lengths))
    duration = t_end - t_start
    if dt_s is not None and not (math.isfinite(dt_s) and dt_s > 0.0):
        raise InputError("dt_s must be a positive number.", field="dt_s")
    n_chunks = chunks if dt_s is None else 1
    for c in range(n_chunks):
        if should_cancel is not None and should_cancel():
            raise Cancelled("valve-in-root run cancelled")
        if dt_s is not None:
            n_steps = max(1, int(math.ceil(duration / dt_s)))
            fluid.advance(steps=n_steps, dt=dt_s, energy_reference=e_ref)
        else:
            fluid.advance(duration=duration / n_chunks, energy_reference=e_ref)
        if progress is not None:
            progress((c + 1) / n_chunks, "valve_in_root")
    if not peak:  # the window ended before the peak was reached by a step (cannot happen; be safe)
        sample(fluid, fluid.step_count - 1, fluid.time_s, fluid.dt_s)

    # ---- metrics ------------------------------------------------------------------------------
    arr = {k: np.asarray(v) for k, v in rec.items()}
    dp = arr["p_lv_mmHg"] - arr["p_ao_mmHg"]
    # the clinical mean gradient is over the ejection: the samples with forward inflow (all of a kinematic
    # run; an FSI run also covers the closure and the reverse pressure after it)
    ejecting = arr["Q_mL_per_s"] > 0.0
    if not ejecting.any():
        ejecting = np.ones_like(dp, dtype=bool)
    wdt = arr["dt_s"]
    opening = arr["opening"]
    # as the 0D metric: the jet while the valve is at least half open (the opening transient, flow forced
    # through the nearly closed kinematic cusps, gives spikes that are not the clinical peak jet)
    half = opening >= 0.5 * opening.max()
    tris = [x[lf.mesh.faces] for x, lf in zip(widest["nodes"], cusp_leaflets, strict=True)]
    goa_m2 = geometric_orifice_area(tris, R, 400)
    # a side whose probes leave the box (cusp faces against the root wall, probes 3 cells off the
    # face) has no fluid to sample: NaN there, the face's WSS is that of its other side
    wss_all = np.concatenate([np.max(np.where(np.isfinite(w), w, -np.inf), axis=1) for w in peak["wss"]])
    area_all = np.concatenate(peak["area"])
    wet = np.isfinite(wss_all)
    # per face, NaN-free: the larger wet side; a face with neither side wet is 0 and marked dry
    wss_face, wet_fields = [], []
    for w in peak["wss"]:
        best = np.max(np.where(np.isfinite(w), w, -np.inf), axis=1)
        ok = np.isfinite(best)
        wss_face.append(np.where(ok, best, 0.0))
        wet_fields.append(ok)
    if not wet.any():
        raise SolverDiverged("No leaflet face has a finite WSS at peak systole.", step=fluid.step_count,
                             time_s=fluid.time_s, cause="nan")
    ws = wss_summary(wss_all[wet], area_all[wet])
    aw = peak["aorta_wss"]
    aortic_wet = aortic_faces & np.isfinite(aw)
    if not aortic_wet.any():
        raise SolverDiverged("No aortic wall face has a finite WSS at peak systole.", step=fluid.step_count,
                             time_s=fluid.time_s, cause="nan")
    wa = wss_summary(aw[aortic_wet], peak["aorta_area"][aortic_wet])
    metrics = {
        "jet_velocity_peak_m_per_s": float(arr["jet_m_per_s"][half].max()),
        "jet_axial_velocity_peak_m_per_s": float(arr["jet_axial_m_per_s"][half].max()),
        "jet_velocity_max_any_m_per_s": float(arr["jet_m_per_s"].max()),
        "goa_cm2": goa_m2 * 1e4,
        "goa_over_annulus": goa_m2 / root.annulus_area_m2,
        "tpd_mean_mmHg": float(np.sum((dp * wdt)[ejecting]) / np.sum(wdt[ejecting])),
        "tpd_peak_mmHg": float(dp[ejecting].max()),
        "leaflet_wss_max_Pa": ws["max"], "leaflet_wss_p99_Pa": ws["p99"], "leaflet_wss_mean_Pa": ws["mean"],
        "leaflet_faces_wet_fraction": float(wet.mean()),
        "aortic_wss_max_Pa": wa["max"], "aortic_wss_p99_Pa": wa["p99"], "aortic_wss_mean_Pa": wa["mean"],
        "zeta_peak": float(arr["zeta"].max()),
        "q_peak_mL_per_s": float(arr["Q_mL_per_s"].max()),
    }
    # through the annulus plane: forward and backward volumes, regurgitant fraction; EOA by continuity
    # (forward volume / velocity-time integral of the axial jet over the forward flow)
    qa = arr["Q_annulus_mL_per_s"]
    fwd_ml = float(np.sum(np.maximum(qa, 0.0) * wdt))
    back_ml = float(np.sum(np.maximum(-qa, 0.0) * wdt))
    vti_m = float(np.sum(np.where(qa > 0.0, np.maximum(arr["jet_axial_m_per_s"], 0.0), 0.0) * wdt))
    if loop is not None:  # the loop's own LV and outlet (absolute) pressures
        p_ao_abs, p_lv_abs = arr["p_ao_0d_mmHg"], arr["p_lv_0d_mmHg"]
    else:  # the 0D aortic pressure at the outlet (3D pressures are relative to it)
        p_ao_abs = arr["p_ao_0d_mmHg"] + arr["p_ao_mmHg"]
        p_lv_abs = arr["p_ao_0d_mmHg"] + arr["p_lv_mmHg"]
    metrics.update({
        "opening_peak": float(opening.max()),
        "forward_volume_mL": fwd_ml,
        "backward_volume_mL": back_ml,
        "regurgitant_fraction": back_ml / fwd_ml if fwd_ml > 0.0 else 0.0,
        "eoa_cm2": (fwd_ml * 1e-6 / vti_m * 1e4) if vti_m > 0.0 else 0.0,
        "p_lv_peak_mmHg": float(p_lv_abs.max()),
        "p_ao_peak_mmHg": float(p_ao_abs.max()),
    })
    bad = [k for k, v in metrics.items() if not math.isfinite(v)]
    if bad:
        raise SolverDiverged(f"Valve-in-root metrics are not finite ({', '.join(bad)}).",
                             step=fluid.step_count, time_s=fluid.time_s, cause="nan")
    return {
        "metrics": metrics,
        "timeseries": {k: v for k, v in arr.items()},
        "fields": {"leaflet_wss_Pa": peak["wss"], "leaflet_wss_face_Pa": wss_face,
                   "leaflet_wss_wet": wet_fields,
                   "cusp_history": ([{k: np.asarray(v) for k, v in c.history.items()} for c in cusps]
                                    if fsi else None),
                   "leaflet_face_area_m2": peak["area"],
                   "leaflet_nodes_peak_m": peak["nodes"],
                   "leaflet_faces": [lf.mesh.faces for lf in cusp_leaflets],
                   "wss_time_s": peak["time_s"],
                   "aorta_wss_Pa": np.where(aortic_wet, aw, 0.0), "aorta_wss_wet": aortic_wet,
                   "aorta_nodes_m": root_mesh.nodes.copy(), "aorta_faces": root_mesh.faces.copy()},
        "info": {"resolution_mm": float(resolution_mm), "cells": box.cells, "steps": fluid.step_count,
                 "markers": ib.markers.n, "window_s": (t_start, t_end), "t_peak_s": t_peak,
                 "blocked_fraction": case.resolved_blocked_fraction, "viscosity_m2_per_s": nu_eff,
                 "v_ref_m_per_s": v_ref, "band_t": cusp_leaflets[0].band_t,
                 "wall_s": time.perf_counter() - wall0,
                 "leaflets": (FSI_LABEL if fsi else
                              "kinematic (prescribed by the 0D opening state zeta_aortic), band frozen"),
                 "inflow": inflow, "loop_volumes": loop.volumes() if loop is not None else None,
                 "cusps": ([{"inertia_kg_m2": c.props.inertia, "added_inertia_kg_m2": c.props.added_inertia,
                             "stiffness_J": c.props.stiffness, "damping_J_s": c.props.damping,
                             "added_damping_J_s": c.props.added_damping}
                            for c in cusps] if fsi else None)},
    }
