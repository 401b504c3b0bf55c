"""Valve in root with DEFORMING spring-network cusps (issue #5 scope gap, groundwork for issue #8).

The valve-in-root scene (:mod:`solver.coupling.valve_in_root`) moves each cusp along one opening
coordinate (:mod:`solver.coupling.cusps`). Here the three cusps are the paper's structural model instead:
spring networks (:class:`solver.structure.SpringNetwork`: anisotropic Fung edge springs, fibres
circumferential, dihedral bending, lumped masses) on the cusp meshes of :func:`aortic_leaflets`, clamped
along the attachment line and over the calcified band (``Leaflet.clamped``), coupled to the fluid by the
Peskin-type immersed boundary that is stable for light membranes
(:class:`solver.coupling.fsi.ImmersedMembranes`, ``docs/validation-fsi.md``). Set-up, SI units::

    box, root, exterior, inflow/outflow   as the scene (imported helpers): rigid IB root (direct forcing),
              u = 0 more than one cell outside the root wall, plug inflow at z- carrying the flux of
              :class:`solver.coupling.lumped.SystolicLoop` (LV elastance + LVOT inertance driven by the
              measured 3D drop, Windkessel downstream), Open outlet at z+
    cusps     three SpringNetwork, Peskin IB: nodes move with the interpolated fluid velocity, the
              network's force -dE/dX at the midpoint is spread as a body force (no inertia of their own:
              the membranes' mass is that of the fluid they occupy; ``MembraneMaterial.density`` and the
              lumped masses are not used by this scheme); clamped nodes do not move and their force is
              not spread
    band      the clamped faces (all three nodes clamped: the calcified band, and the attachment strip
              where it exists) are a RigidBody held by the direct forcing with the root, so the frozen
              band blocks the flow (a clamped Peskin node alone spreads nothing and would let the flow
              through)
    fluid     blood (1060 kg/m^3, 3.5e-6 m^2/s), ``advection="upwind3"``, explicit viscous terms, RK3,
              adaptive CFL 0.5 with the step capped at min(0.5 h / v_ref, the membranes' limit)

Time step (how this lives with the stiff leaflets): the elastic force is explicit in X, so the step is
limited by the membranes' stiffness, ``dt < C sqrt(rho h^3 / k_max)`` (as
``ImmersedMembranes.time_step_estimate``; C = 0.85-1.35 measured on capsules, ``docs/validation-fsi.md``).
This module CAPS THE FLUID STEP at ``dt_safety`` (default DT_SAFETY, measured) times
``sqrt(rho h^3 / k_t)``, ``k_t`` the largest Fung tangent stiffness ``k_e (1 + 2 a eps^2) exp(a eps^2)`` of
the edges with a free node at the current strain (updated after every step, ``fluid.stepping.dt_max_s``):
the membrane is massless in this scheme, so it cannot be sub-cycled without sub-cycling the fluid, and an
implicit IB force is not available. The measured stable step and the cost per simulated ms are in
``docs/validation-valve-network.md`` (``benchmarks/validate_valve_network.py``).

Measured at 2.5 mm (``docs/validation-valve-network.md``): stable up to 4 x ``sqrt(rho h^3 / k_max)`` (139
us), diverging at 6 x; 0.22 s wall per simulated ms for the normal valve (9x the reduced-order cusps, the
same cost per step). **With the paper's geometry the valve does not open at this grid**: the 0.4 mm
coaptation gap is 0.16 cells, the three free edges move with one interpolated velocity and the cusps inflate
as one closed dome (forward volume 1.8 mL against 71 mL). A coaptation gap of a cell (``coaptation_gap_mm``)
lets them start to open but the paper material then blows up at a commissure (strain 1, t = 0.295 s); softer
leaflets (E x 0.1) open (GOA 0.7-0.77 of the annulus) and do not seal within 80 ms (RF 10-19 %). At 1.25 mm
(gap 0.32 cells) the paper valve bursts open at a 57 mmHg drop (GOA 0.57 of the annulus) and, with
``dt_safety=1`` (2 diverged), closes and seals (RF 1.8 %), with pressure spikes; 3.9 s per simulated ms.

Outputs (as the scene where the quantity is the same): geometric orifice area over time (projection of the
current cusp triangles, :func:`geometric_orifice_area`, every ``goa_every_s``), peak jet velocity (max |u|
at cell centres in the root between annulus and STJ while the GOA is at least half its maximum), mean and
peak pressure drop over the forward flow (axis probes, as the scene), forward / backward volume through the
annulus plane and the regurgitant fraction, EOA by continuity, the loop's LV and aortic peaks, leaflet WSS
at the first step after peak flow (:class:`solver.ib.LoadEvaluator` on the cusps' faces), per-cusp free-edge
displacement, node speeds and edge strains. Blow-up: non-finite nodes or fluid (``SolverDiverged`` from the
IB or the fluid), an edge strain above ``MAX_EDGE_STRAIN`` or nodes leaving the box (``cause="stiffness"``);
non-finite metrics raise ``SolverDiverged(cause="nan")``. A SolverDiverged raised during the run carries
what was recorded until then in ``e.partial`` (``"timeseries"``, ``"goa"``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from solver.case import Case
from solver.coupling.fsi import ImmersedMembranes
from solver.coupling.root_scene import (
    build_root_scene,
    exterior_forcing,
    inflow_mask,
    lumped_loop,
    probes,
    trilinear_centres,
)
from solver.coupling.valve_in_root import (
    IB_ITERATIONS,
    LEAFLET_MARKERS,
    MMHG,
    NU_BLOOD,
    RHO_BLOOD,
)
from solver.errors import Cancelled, InputError, SolverDiverged
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.geometry import (
    geometric_orifice_area,
    open_configuration,
)
from solver.ib import Body, ImmersedBoundary, LoadEvaluator, RigidBody
from solver.ib import kernels as IK
from solver.metrics.flow3d import wss_summary
from solver.structure import SpringNetwork
from solver.structure.material import MembraneMaterial
from solver.structure.mesh import TriangleMesh

#: Multiple of ``sqrt(rho h^3 / k)`` (k the largest Fung tangent edge stiffness at the current strain) that
#: caps the fluid step. Measured at 2.5 mm (normal valve, fixed steps over the first 40 ms, edge strains up to
#: 5 %): stable at 1, 2, 3, 4 x the small-strain value, SolverDiverged (cfl) at 6 and 8 x
#: (docs/validation-valve-network.md); 2 is half the largest stable factor.
DT_SAFETY = 2.0
#: An edge stretched beyond this Green strain means the explicit membrane force has blown up.
MAX_EDGE_STRAIN = 1.0
#: Raster resolution of the geometric orifice area over time.
GOA_RESOLUTION = 200
LABEL = ("spring-network cusps (Fung edge springs, fibres circumferential, dihedral bending; Peskin-type "
         "immersed boundary, massless), attachment line and calcified band clamped, band a rigid IB body")

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


def _clamped_strip(mesh: TriangleMesh, clamped: np.ndarray) -> TriangleMesh | None:
    """The faces whose three nodes are clamped (the frozen band, the attachment strip) as a mesh."""
    faces = mesh.faces[clamped[mesh.faces].all(axis=1)]
    if len(faces) == 0:
        return None
    used = np.unique(faces)
    remap = np.full(mesh.n_nodes, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return TriangleMesh(mesh.nodes[used].copy(), remap[faces])


def _free_edge(n_s: int, n_t: int) -> np.ndarray:
    """Node indices of the free edge (t = 1) of an n_s x n_t cusp grid, commissures excluded."""
    return np.arange(n_s * n_t).reshape(n_s, n_t)[1:-1, -1]


def run_network_valve(case: Case, h_mm: float = 2.5, progress: ProgressFn | None = None,
                      should_cancel: CancelFn | None = None, *, window_s: tuple[float, float] | None = None,
                      lead_s: float = 0.005, tail_s: float = 0.08, dt_safety: float = DT_SAFETY,
                      dt_s: float | None = None, threads: int = 1, chunks: int = 20, zeroD: Any = None,
                      material: MembraneMaterial | None = None, advection: str = "upwind3",
                      viscosity_m2_per_s: float = NU_BLOOD, goa_every_s: float = 1e-3,
                      marker_cells: float = LEAFLET_MARKERS, coaptation_gap_mm: float | None = None,
                      ) -> dict[str, Any]:
    """Run the valve in its root with spring-network cusps coupled to the fluid (module docstring).

    Parameters
    ----------
    h_mm : grid spacing in mm (cusp nodes every ``marker_cells`` cells, as the scene's markers).
    window_s : optional (start, end) inside [0D opening - lead_s, 0D closure + tail_s] (short runs).
    lead_s, tail_s : start this long before the 0D opening, stop this long after the 0D closure (at most
        until the 0D mitral opening: the loop keeps the mitral valve closed); the scene's level values.
    dt_safety : the fluid step is capped at ``dt_safety * sqrt(rho h^3 / k_t)`` (the membranes' explicit
        limit at the current Fung tangent stiffness, module docstring).
    dt_s : a FIXED fluid step instead (the stable-step measurement; a too large one raises SolverDiverged).
    material : the cusps' material (default :class:`MembraneMaterial`, E_f 2 MPa, E_c 0.5 MPa, Fung 10 / 5),
        scaled by the Case's ``stiffness_scale``.
    goa_every_s : interval of the geometric-orifice-area samples (the GOA is also taken at the end).
    marker_cells : cusp node spacing in cells (the scene's LEAFLET_MARKERS).
    coaptation_gap_mm : the closed cusps' gap (:class:`LeafletParameters`; None: its 0.4 mm). Below about
        two cells the free edges move together (module docstring).

    Returns ``{"metrics", "timeseries", "goa", "fields", "info"}``. Raises InputError, SolverDiverged (with
    ``cause``, step and time) and Cancelled.
    """
    if not (isinstance(h_mm, (int, float)) and 0.25 <= h_mm <= 5.0):
        raise InputError("h_mm must be between 0.25 and 5.", field="h_mm")
    if chunks < 1:
        raise InputError("chunks must be >= 1.", field="chunks")
    for name, val in (("lead_s", lead_s), ("tail_s", tail_s)):
        if not (math.isfinite(val) and 0.0 <= val <= 0.2):
            raise InputError(f"{name} must be in [0, 0.2] s.", field=name)
    if not (math.isfinite(dt_safety) and 0.0 < dt_safety <= 5.0):
        raise InputError("dt_safety must be in (0, 5].", field="dt_safety")
    if dt_s is not None and not (math.isfinite(dt_s) and dt_s > 0.0):
        raise InputError("dt_s must be a positive number.", field="dt_s")
    if not (math.isfinite(viscosity_m2_per_s) and viscosity_m2_per_s > 0.0):
        raise InputError("viscosity_m2_per_s must be a positive number.", field="viscosity_m2_per_s")
    if not (math.isfinite(goa_every_s) and goa_every_s > 0.0):
        raise InputError("goa_every_s must be > 0.", field="goa_every_s")
    if not 0.2 <= marker_cells <= 1.5:
        raise InputError("marker_cells must be in [0.2, 1.5].", field="marker_cells")
    wall0 = time.perf_counter()
    if zeroD is None:
        from solver.run import simulate
        zeroD = simulate(case, "0d")
    ts = zeroD.timeseries
    t0d = np.asarray(ts["t_s"], float)
    Q0d = np.asarray(ts["Q_aortic_mL_per_s"], float) * 1e-6
    fwd = np.nonzero(Q0d > 0.0)[0]
    if fwd.size < 2:
        raise InputError("The 0D beat has no ejection (no forward aortic flow).", field="case")
    t_open = float(t0d[fwd[0]]) - lead_s
    t_close = float(t0d[fwd[-1]]) + tail_s
    qm = np.asarray(ts["Q_mitral_mL_per_s"], float)
    m_open = np.nonzero((qm > 0.0) & (t0d > t0d[fwd[-1]]))[0]
    if tail_s > 0.0 and m_open.size:
        t_close = min(t_close, float(t0d[m_open[0]]) - 0.002)
    t_start, t_end = t_open, t_close
    if window_s is not None:
        t_start, t_end = max(t_open, float(window_s[0])), min(t_close, float(window_s[1]))
        if not t_end > t_start:
            raise InputError("window_s must overlap the run [opening - lead_s, closure + tail_s].",
                             field="window_s")
    i_peak = int(np.argmax(np.where((t0d >= t_start) & (t0d <= t_end), Q0d, -np.inf)))
    t_peak = float(t0d[i_peak])

    # ---- geometry and networks ----------------------------------------------------------------
    scene = build_root_scene(case, h_mm, marker_cells, coaptation_gap_mm)
    h, root, lp, leaflets = scene.h, scene.root, scene.leaflet_parameters, scene.leaflets
    root_mesh = scene.root_mesh
    n_s, n_t, z0, z1, R, box = scene.n_s, scene.n_t, scene.z0, scene.z1, scene.annulus_radius_m, scene.box
    mat = material or MembraneMaterial()
    nets = [SpringNetwork(lf.mesh, mat, lf.thickness_m, fibre_direction=lf.fibre, clamped=lf.clamped,
                          stiffness_factor=case.stiffness_scale) for lf in leaflets]
    x_init = [n.x.copy() for n in nets]
    strips = [s for s in (_clamped_strip(lf.mesh, lf.clamped) for lf in leaflets) if s is not None]
    free_edge = _free_edge(n_s, n_t)

    # ---- fluid ----------------------------------------------------------------------------------
    membranes = ImmersedMembranes(box, nets, RHO_BLOOD)
    # the membranes' explicit limit sqrt(rho h^3 / k) over the edges with a free node (edges between two
    # clamped nodes exert no force on the fluid), k the Fung tangent stiffness at the current strain
    a_max = max(mat.fung_exponent_fibre, mat.fung_exponent_cross)
    free_edges = [~(n.clamped[n.mesh.edges[:, 0]] & n.clamped[n.mesh.edges[:, 1]]) for n in nets]
    k_free = [n.edge_stiffness_N_per_m[f] for n, f in zip(nets, free_edges, strict=True)]
    rho_h3 = RHO_BLOOD * box.cell_volume
    dt_membrane = math.sqrt(rho_h3 / max(float(k.max()) for k in k_free))
    q_ref = float(np.max(Q0d[fwd]))
    goa_open = geometric_orifice_area([open_configuration(lf, root, lp, k=k)[lf.mesh.faces]
                                       for k, lf in enumerate(leaflets)], R, GOA_RESOLUTION)
    v_ref = q_ref / max(goa_open, 0.05 * R * R)
    dt_fluid_cap = 0.5 * h / max(v_ref, 0.1)
    dt_cap = min(dt_fluid_cap, dt_safety * dt_membrane)
    stepping = TimeStepping(viscous="explicit", cfl=0.5, dt_max_s=dt_cap, advection=advection)
    params = FluidParameters(kinematic_viscosity_m2_per_s=float(viscosity_m2_per_s),
                             density_kg_per_m3=RHO_BLOOD)
    fluid = FluidSolver(box, params, stepping, threads=threads, planner_effort="FFTW_ESTIMATE")
    mask = inflow_mask(scene, fluid)
    loop = lumped_loop(case, scene, t_start, zeroD)
    # the fluid outside the root is not part of the scene (as valve_in_root: u = 0 more than a cell out)
    fluid.add_forcing(exterior_forcing(scene))
    fluid.time_s = t_start
    # the membranes' force first, then the direct forcing of the root and the frozen bands honours it
    membranes.attach(fluid)
    bodies: list[Body] = [RigidBody(root_mesh)]
    bodies += [RigidBody(s) for s in strips]
    ib = ImmersedBoundary(box, bodies, iterations=IB_ITERATIONS, density_kg_per_m3=RHO_BLOOD)
    ib.attach(fluid, scheme="predictor")
    loop.attach(fluid, mask)

    # ---- sampling -------------------------------------------------------------------------------
    pr = probes(scene)
    jet_region, p_lv_at, p_ao_at = pr.jet_region, pr.p_lv_at, pr.p_ao_at
    k_ann = int(np.argmin(np.abs(box.padded_coordinates("w", 2))))
    XW, YW = np.meshgrid(box.padded_coordinates("w", 0), box.padded_coordinates("w", 1), indexing="ij")
    ann_mask = (np.hypot(XW, YW) < R).astype(float) * (box.spacing[0] * box.spacing[1])
    lo = np.asarray(box.origin) + 0.5 * h
    hi = np.asarray(box.origin) + np.asarray(box.lengths) - 0.5 * h
    keys: tuple[str, ...] = ("t_s", "dt_s", "Q_mL_per_s", "Q_annulus_mL_per_s", "jet_m_per_s",
                             "jet_axial_m_per_s", "p_lv_mmHg", "p_ao_mmHg", "p_lv_loop_mmHg",
                             "p_ao_loop_mmHg",
                             "node_speed_max_m_per_s", "edge_strain_max", "elastic_energy_J", "dt_cap_s")
    keys += tuple(f"free_edge_dz_mm_{k}" for k in range(3))
    rec: dict[str, list[float]] = {k: [] for k in keys}
    goa_rec: dict[str, list[float]] = {"t_s": [], "goa_cm2": []}
    widest: dict[str, Any] = {"goa": -1.0, "nodes": None, "t_s": math.nan}
    peak: dict[str, Any] = {}
    edges = [n.mesh.edges for n in nets]
    l0 = [np.linalg.norm(n.x[e[:, 0]] - n.x[e[:, 1]], axis=1) for n, e in zip(nets, edges, strict=True)]
    face_work = [(np.zeros((n.mesh.n_faces, 3)), np.zeros((n.mesh.n_faces, 3)), np.zeros((n.mesh.n_faces, 3)),
                  np.zeros(n.mesh.n_faces)) for n in nets]
    evaluators = [LoadEvaluator(box, n.mesh.n_faces, 1.5, (1, -1)) for n in nets]

    def centre_speed(P: dict[str, np.ndarray]) -> np.ndarray:
        u, v, w = P["u"], P["v"], P["w"]
        uc = 0.5 * (u[:-2, 1:-1, 1:-1] + u[1:-1, 1:-1, 1:-1])
        vc = 0.5 * (v[1:-1, :-2, 1:-1] + v[1:-1, 1:-1, 1:-1])
        wc = 0.5 * (w[1:-1, 1:-1, :-2] + w[1:-1, 1:-1, 1:-1])
        return np.sqrt(uc * uc + vc * vc + wc * wc)

    def goa_now(time_s: float) -> None:
        g = geometric_orifice_area([n.x[n.mesh.faces] for n in nets], R, GOA_RESOLUTION)
        goa_rec["t_s"].append(time_s)
        goa_rec["goa_cm2"].append(g * 1e4)
        if g > widest["goa"]:
            widest.update(goa=g, nodes=[n.x.copy() for n in nets], t_s=time_s)

    next_goa = [t_start]

    def sample(fl: FluidSolver, step: int, time_s: float, step_dt: float) -> None:
        P = fl.padded
        strain = 0.0
        k_t = 0.0
        where: tuple[int, ...] = ()
        for kc, (n, e, l, fe, kf) in enumerate(zip(nets, edges, l0, free_edges, k_free, strict=True)):
            d = n.x[e[fe, 0]] - n.x[e[fe, 1]]
            ln2 = np.einsum("ij,ij->i", d, d)
            eps = (ln2 - l[fe] * l[fe]) / (2 * l[fe] * l[fe])
            j = int(np.argmax(np.abs(eps)))
            if abs(eps[j]) > strain:
                strain = float(abs(eps[j]))
                where = (kc, *e[fe][j])
            # Fung tangent stiffness along the edge, (1 + 2 a eps^2) exp(a eps^2) x the small-strain one
            e2 = np.minimum(eps * eps, 1.0)
            k_t = max(k_t, float(np.max(kf * (1.0 + 2.0 * a_max * e2) * np.exp(a_max * e2))))
        vmax = max(float(np.abs(n.v).max()) for n in nets)
        out_of_box = any(bool(((n.x < lo - 1.5 * h) | (n.x > hi + 1.5 * h)).any()) for n in nets)
        if not (math.isfinite(strain) and strain <= MAX_EDGE_STRAIN) or out_of_box:
            at = ""
            if where:
                kc, a_, b_ = where
                xm = 0.5 * (nets[kc].x[a_] + nets[kc].x[b_])
                r_w = float(root.wall_radius_m(math.atan2(xm[1], xm[0]), min(max(xm[2], z0), z1)))
                at = (f" in cusp {kc} between nodes (s, t) = {divmod(int(a_), n_t)} and "
                      f"{divmod(int(b_), n_t)}"
                      f" at r = {1e3 * math.hypot(xm[0], xm[1]):.1f} mm (root wall {1e3 * r_w:.1f} mm), "
                      f"z = {1e3 * xm[2]:.1f} mm")
            raise SolverDiverged(f"Leaflet network blew up at step {step}, t = {time_s:.6g} s (edge strain "
                                 f"{strain:.3g}{at}, nodes out of the box: {out_of_box}): the explicit "
                                 f"membrane force is unstable at dt = {step_dt:.3g} s.", step=step,
                                 time_s=time_s, cause="stiffness")
        if dt_s is None:  # the cap follows the membranes' stiffening (Fung) under load
            dt_now = min(dt_fluid_cap, dt_safety * math.sqrt(rho_h3 / k_t))
            fl.stepping = dataclasses.replace(fl.stepping, dt_max_s=dt_now)
            rec["dt_cap_s"].append(dt_now)
        else:
            rec["dt_cap_s"].append(dt_s)
        speed = centre_speed(P)
        p = P["p"]
        rec["t_s"].append(time_s)
        rec["dt_s"].append(step_dt)
        rec["Q_mL_per_s"].append(loop.flow_m3_per_s * 1e6)
        rec["Q_annulus_mL_per_s"].append(float(np.sum(P["w"][:, :, k_ann] * ann_mask)) * 1e6)
        rec["jet_m_per_s"].append(float(speed[jet_region].max()))
        w = P["w"]
        w_axial = 0.5 * (w[1:-1, 1:-1, :-2] + w[1:-1, 1:-1, 1:-1])
        rec["jet_axial_m_per_s"].append(float(w_axial[jet_region].max()))
        rec["p_lv_mmHg"].append(RHO_BLOOD * trilinear_centres(p, box, p_lv_at) / MMHG)
        rec["p_ao_mmHg"].append(RHO_BLOOD * trilinear_centres(p, box, p_ao_at) / MMHG)
        rec["p_lv_loop_mmHg"].append(loop.p_lv_Pa / MMHG)
        rec["p_ao_loop_mmHg"].append(loop.p_ao_Pa / MMHG)
        rec["node_speed_max_m_per_s"].append(vmax)
        rec["edge_strain_max"].append(strain)
        rec["elastic_energy_J"].append(membranes.elastic_energy_J)
        for k, n in enumerate(nets):
            dz = n.x[free_edge, 2] - x_init[k][free_edge, 2]
            rec[f"free_edge_dz_mm_{k}"].append(1e3 * float(np.mean(dz)))
        if time_s >= next_goa[0] - 1e-12:
            goa_now(time_s)
            next_goa[0] = time_s + goa_every_s
        if not peak and time_s >= t_peak - 1e-12:
            wss, areas = [], []
            for n, ev, (Xf, Uf, nrm, area) in zip(nets, evaluators, face_work, strict=True):
                IK.face_markers(n.x, n.v, n.mesh.faces, 0, Xf, Uf, nrm, area)
                ev.evaluate(P, Xf, nrm, area, RHO_BLOOD, fl.nu)
                wss.append(ev.wss_Pa.copy())
                areas.append(area.copy())
            peak.update(time_s=time_s, wss=wss, area=areas, nodes=[n.x.copy() for n in nets])

    fluid.add_post_step(sample)
    e_ref = 0.5 * v_ref ** 2 * float(np.prod(box.lengths))
    duration = t_end - t_start
    n_chunks = chunks
    n_fixed = None if dt_s is None else max(1, int(math.ceil(duration / dt_s)))
    done = 0
    try:
        for c in range(n_chunks):
            if should_cancel is not None and should_cancel():
                raise Cancelled("network-valve run cancelled")
            if n_fixed is not None:
                n_c = (n_fixed * (c + 1)) // n_chunks - done
                if n_c > 0:
                    fluid.advance(steps=n_c, dt=dt_s, energy_reference=e_ref)
                done += n_c
            else:
                fluid.advance(duration=duration / n_chunks, energy_reference=e_ref)
            if progress is not None:
                progress((c + 1) / n_chunks, "network_valve")
    except SolverDiverged as e:
        # what was recorded up to the failure, for the diagnosis (e.partial["timeseries"], ["goa"])
        n_ok = min(len(v) for v in rec.values())
        e.partial = {"timeseries": {k: np.asarray(v[:n_ok]) for k, v in rec.items()},  # type: ignore[attr-defined]
                     "goa": {k: np.asarray(v) for k, v in goa_rec.items()}}
        raise
    goa_now(fluid.time_s)
    if not peak:
        sample(fluid, fluid.step_count - 1, fluid.time_s, fluid.dt_s)

    # ---- metrics ----------------------------------------------------------------------------------
    arr = {k: np.asarray(v) for k, v in rec.items()}
    garr = {k: np.asarray(v) for k, v in goa_rec.items()}
    wdt = arr["dt_s"]
    dp = arr["p_lv_mmHg"] - arr["p_ao_mmHg"]
    ejecting = arr["Q_mL_per_s"] > 0.0
    if not ejecting.any():
        ejecting = np.ones_like(dp, dtype=bool)
    goa_t = np.interp(arr["t_s"], garr["t_s"], garr["goa_cm2"])
    half = goa_t >= 0.5 * garr["goa_cm2"].max()
    if not half.any():
        half = np.ones_like(goa_t, dtype=bool)
    qa = arr["Q_annulus_mL_per_s"]
    fwd_ml = float(np.sum(np.maximum(qa, 0.0) * wdt))
    back_ml = float(np.sum(np.maximum(-qa, 0.0) * wdt))
    vti_m = float(np.sum(np.where(qa > 0.0, np.maximum(arr["jet_axial_m_per_s"], 0.0), 0.0) * wdt))
    wss_all = np.concatenate([np.max(np.where(np.isfinite(w), w, -np.inf), axis=1) for w in peak["wss"]])
    area_all = np.concatenate(peak["area"])
    wet = np.isfinite(wss_all)
    ws = (wss_summary(wss_all[wet], area_all[wet]) if wet.any()
          else {"max": math.nan, "p99": math.nan, "mean": math.nan})
    clamp_move = max(float(np.abs(n.x[n.clamped] - x0[n.clamped]).max()) if n.clamped.any() else 0.0
                     for n, x0 in zip(nets, x_init, strict=True))
    simulated_ms = 1e3 * (fluid.time_s - t_start)
    wall = time.perf_counter() - wall0
    metrics = {
        "jet_velocity_peak_m_per_s": float(arr["jet_m_per_s"][half].max()),
        "jet_axial_velocity_peak_m_per_s": float(arr["jet_axial_m_per_s"][half].max()),
        "goa_cm2": float(garr["goa_cm2"].max()),
        "goa_over_annulus": float(garr["goa_cm2"].max()) * 1e-4 / root.annulus_area_m2,
        "goa_end_cm2": float(garr["goa_cm2"][-1]),
        "tpd_mean_mmHg": float(np.sum((dp * wdt)[ejecting]) / np.sum(wdt[ejecting])),
        "tpd_peak_mmHg": float(dp[ejecting].max()),
        "forward_volume_mL": fwd_ml,
        "backward_volume_mL": back_ml,
        "regurgitant_fraction": back_ml / fwd_ml if fwd_ml > 0.0 else 0.0,
        "eoa_cm2": (fwd_ml * 1e-6 / vti_m * 1e4) if vti_m > 0.0 else 0.0,
        "p_lv_peak_mmHg": float(arr["p_lv_loop_mmHg"].max()),
        "p_ao_peak_mmHg": float(arr["p_ao_loop_mmHg"].max()),
        "q_peak_mL_per_s": float(arr["Q_mL_per_s"].max()),
        "free_edge_dz_max_mm": float(max(arr[f"free_edge_dz_mm_{k}"].max() for k in range(3))),
        "edge_strain_max": float(arr["edge_strain_max"].max()),
        "node_speed_max_m_per_s": float(arr["node_speed_max_m_per_s"].max()),
        "clamped_node_motion_m": clamp_move,
        "dt_mean_s": float(wdt.mean()),
    }
    bad = [k for k, v in metrics.items() if not math.isfinite(v)]
    if bad:
        raise SolverDiverged(f"Network-valve metrics are not finite ({', '.join(bad)}).",
                             step=fluid.step_count, time_s=fluid.time_s, cause="nan")
    metrics.update({"leaflet_wss_max_Pa": ws["max"], "leaflet_wss_p99_Pa": ws["p99"],
                    "leaflet_wss_mean_Pa": ws["mean"], "leaflet_faces_wet_fraction": float(wet.mean())})
    return {
        "metrics": metrics,
        "timeseries": arr,
        "goa": garr,
        "fields": {"leaflet_nodes_widest_m": widest["nodes"],
                   "leaflet_nodes_end_m": [n.x.copy() for n in nets],
                   "leaflet_nodes_initial_m": x_init, "leaflet_faces": [n.mesh.faces for n in nets],
                   "leaflet_wss_Pa": peak["wss"], "wss_time_s": peak["time_s"],
                   "clamped": [n.clamped.copy() for n in nets]},
        "info": {"h_mm": float(h_mm), "cells": box.cells, "steps": fluid.step_count,
                 "nodes": sum(n.mesh.n_nodes for n in nets), "window_s": (t_start, t_end),
                 "t_peak_s": t_peak, "blocked_fraction": case.resolved_blocked_fraction,
                 "band_t": leaflets[0].band_t,
                 "dt_membrane_estimate_s": dt_membrane, "dt_cap_s": dt_cap, "dt_fixed_s": dt_s,
                 "dt_cap_min_s": float(np.min(arr["dt_cap_s"])),
                 "k_max_N_per_m": max(float(k.max()) for k in k_free),
                 "goa_open_cm2": goa_open * 1e4, "annulus_cm2": root.annulus_area_m2 * 1e4,
                 "wall_s": wall, "simulated_ms": simulated_ms,
                 "wall_s_per_simulated_ms": wall / simulated_ms if simulated_ms > 0 else math.nan,
                 "leaflets": LABEL, "loop_volumes": loop.volumes(), "widest_t_s": widest["t_s"]},
    }
