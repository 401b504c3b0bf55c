"""The coupled left heart (issue #8): one box of blood, the heart immersed in it, every part assembled.

Set-up (SI units, the frame and parts of :func:`solver.geometry.left_heart.left_heart`)::

    box        the paper's cross-section 120 x 120 mm, ~160 mm long, cells of ``spacing_mm`` (2.5 mm:
               48 x 48 x 64); resting walls except z- (below the apex and the descending aorta's end),
               open at the reference pressure p = 0: the fluid outside the heart (a pericardial bath)
               exchanges volume there, so the heart may change its volume
    myocardium the LV wall's tets as a Peskin-type immersed solid (:class:`~solver.coupling.
               immersed_solid.ImmersedSolid`): its nodes move with the interpolated blood velocity, its
               Guccione passive and EP-driven active forces are spread into the blood. No inertia of its
               own (density ratio ~1), hence no added-mass instability and no coupling iterations (the
               partitioned scheme of :mod:`solver.coupling.myocardium` needed ~5 per step); the base ring
               is clamped (the valve plane does not move), and so is the apical cap (``apex_clamp_mm``);
               the endocardium is a sealed surface (forces spread at the triangles' centroids)
    EP         :class:`~solver.electrophysiology.heart.HeartEP` (Bachmann at 0, His after the AV delay),
               sub-cycled at its own step inside each fluid step; its LV tension per tet drives the solid
    rigid      direct-forcing MLS bodies (:class:`~solver.ib.RigidBody`): the base membrane between the
               orifices, the aorta (root, arch, descending), the LA wall, the four vein tubes; the base,
               which holds the LV's systolic pressure, meshed at half the cell; the fluid behind the
               walls held (heart_walls), in the aorta's channel between wall and shell damped
    valves     reduced-order leaflets (:mod:`solver.coupling.heart_valves`): two mitral leaflets and the
               three aortic cusps, each with one opening coordinate driven by the 3D loads; the aortic
               cusps carry the paper's frozen calcified band of the Case's blocked fraction, the hinges
               scale with the Case's ``stiffness_scale``
    0D ends    pressure plugs (:mod:`solver.coupling.ends`): in each vein tube the venous reservoir's
               pressure (minus its resistance times the flow) drives blood into the atrium; in the last
               part of the descending aorta the Windkessel's pressure (the 0D model's systemic values)
               holds the aortic pressure against the bath; the ascending aorta's and arch's compliance
               (taken from the Windkessel's) a sink over their lumen, implicit in the projection

Not the paper's: the LA and the aorta are rigid here (the paper's are deforming membranes; the aorta's
stretch is stood for by the sink over its lumen, which takes the volume but not the wall's motion), the
valve plane is fixed, the leaflets are reduced-order, and the blood is Newtonian with the upwind-biased
advection of the fluid core at these coarse grids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from solver.case import Case
from solver.circulation.parameters import MMHG_PA as MMHG
from solver.circulation.parameters import ModelParams
from solver.coupling.ends import InletEnd, OutletEnd, PressurePlug, VenousReservoir, Windkessel
from solver.coupling.heart_sensors import DiscFlux, PointProbes, region_mask
from solver.coupling.heart_valves import HeartValves
from solver.coupling.heart_walls import WallShell, open_end, shell_mask
from solver.coupling.immersed_solid import ImmersedSolid
from solver.coupling.valve_in_root import OPENING_PRESSURE_MMHG
from solver.electrophysiology.heart import HeartEP, HeartEPParameters
from solver.electrophysiology.tension import NashPanfilovParams
from solver.errors import InputError
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.fluid.compliance import CompliantRegion
from solver.geometry.left_heart import BASE_RIM_MM, LeftHeart, LeftHeartParameters, left_heart
from solver.geometry.veins import plug_specs, vein_tubes
from solver.grid import Box
from solver.grid.boundary import Open
from solver.ib import ImmersedBoundary, RigidBody
from solver.structure.mesh import TriangleMesh
from solver.structure.solid import MyocardiumMaterial, TetSolid

RHO_BLOOD = 1060.0
NU_BLOOD = 3.5e-6


#: a velocity component faster than this anywhere in the box (m/s) fails the run as diverged (the fluid's
#: ``TimeStepping.speed_abort_m_per_s``): the fastest jets of critical stenoses are 6-7 m/s (4 v^2 = 900
#: mmHg across the valve at 15). The fluid's other checks let a slow blow-up through: the normal case
#: with one direct-forcing sweep (``ib_iterations=1``, 2.5 mm, ``benchmarks/heart_force_velocity.py``)
#: reached a 110 m/s "jet" and 3e5 mmHg in the LV by 0.55 s and wrote them as its metrics. The kept runs
#: stay below it (their steps never fell to the CFL limit, so |u| + |v| + |w| < 11.3 m/s everywhere).
MAX_BLOOD_SPEED_M_PER_S = 15.0


@dataclass(frozen=True)
class HeartSceneParameters:
    """Numerical and physiological settings of the coupled scene (the Case gives the valve)."""

    spacing_mm: float = 2.5
    viscosity_m2_per_s: float = NU_BLOOD
    advection: str = "upwind3"
    cfl: float = 0.5
    #: the fluid step's cap as a multiple of the immersed myocardium's explicit-force limit (measured
    #: stable at 1 under 40 kPa of tension at 2.5 mm; tests raise it to see the run fail cleanly)
    dt_scale: float = 1.0
    #: also clamp the myocardium's nodes this far above the epicardial apex (0: the base ring only; free,
    #: the diastolic mitral jet carried the apex 10 mm and the run diverged at the onset of systole;
    #: clamped 4 mm without the pericardium, tets just above the clamp inverted in the second filling at
    #: 0.80 s; unclamped from a systolic state, with the pericardium, the apex's nodes went non-finite
    #: within 10 ms; clamped 10 mm with the apical tether to 25 mm, tets at the clamp's edge inverted in
    #: early systole, 0.268 s)
    apex_clamp_mm: float = 4.0
    #: the pericardium: normal springs on the epicardium to its rest position (Strocchi et al. 2020,
    #: J Biomech 101:109645, spatially varying Robin conditions), this stiff at the apex (kPa per mm of
    #: normal displacement), falling linearly to zero at ``pericardium_reach`` of the way to the base
    pericardium_kPa_per_mm: float = 1.0
    pericardium_reach: float = 0.6
    #: isotropic springs to rest on every node from the apical clamp up to this height above the
    #: epicardial apex, ``apex_tether_N_per_m`` per node at the clamp falling linearly to 0 (0: none;
    #: 15 mm at 200 N/m above the 4 mm clamp: tets inverted in early systole, 0.265 s, so it is off)
    apex_tether_mm: float = 0.0
    apex_tether_N_per_m: float = 100.0
    #: direct-forcing sweeps per substep on the rigid walls and the leaflets. Normal case, first systole
    #: at 2.5 mm (docs/left-heart.md, "The wall's layer"): 3 sweeps took the peak jet from 2.39 to
    #: 2.33 m/s and 2 to 2.21, with the aorta leaking 15.3 and 25.0 mL to the bath instead of 10.4;
    #: with 1 the run diverged (16 m/s at 9 ms from rest)
    ib_iterations: int = 4
    #: the endocardium's forces spread at (and its nodes moved with) k x k points per surface triangle
    #: (ImmersedSolid's sealed surface; 0: at the nodes only). In systole at 2.5 mm (10 ms from the
    #: normal run's state at 0.30 s) the endocardium swept the cavity at 206 mL/s while the blood crossed
    #: it at 74 (k = 0), 117 against 76 (k = 1), 130 against 79 (k = 2)
    seal_points_per_edge: int = 1
    #: the held shell behind the rigid walls, from/to this many cells off the wall (heart_walls)
    shell_inner_cells: float = 1.0
    shell_outer_cells: float = 3.0
    #: the fraction of the velocity taken out every substep in the aorta's channel between its wall and
    #: the shell (holding it, 1, is unstable next to the direct forcing; 0: free). At 2.5 mm in systole
    #: the aorta lost 49 of the 65 mL/s it took in to the bath free, 24 damped at 0.5 (heart_walls)
    channel_damping: float = 0.5
    #: the aortic cusps' open end pulled towards the closed one until the median distance of their mobile
    #: nodes from the aorta's wall markers is at least this many cells (HeartValves; 0: the valve level's
    #: open configuration). Fully open, the normal cusps lay within a median 0.30 cells of the sinus wall,
    #: in its direct forcing's reach, and stayed open while 240 mL/s flowed back (their load equal to the
    #: hinge's k q; regurgitant fraction 0.74 over the kept beat, 2.5 mm); pulled in to 0.6 of the path
    #: (0.65 cells) they closed by 0.5 s, the back-flow fell to 14 mL/s and the aortic pressure held. Mild
    #: (0.93 cells fully open), moderate (1.71) and severe (2.20) closed fully open (regurgitant fraction
    #: 0.15, 0.15, 0.21), and pulling the severe case in to 0.6 narrowed its jet from 3.61 to 2.36 m/s:
    #: so only the normal valve is pulled in (to 0.6 at 2.5 mm, 0.7 at 2.0)
    aortic_open_clearance_cells: float = 0.6
    #: the pressure difference that holds an aortic cusp fully open at stiffness scale 1 (its hinge's
    #: calibration, times the Case's stiffness scale; HeartValves): the valve level's value, calibrated
    #: there on the regurgitant fraction (solver.coupling.valve_in_root.OPENING_PRESSURE_MMHG)
    aortic_opening_pressure_mmHg: float = OPENING_PRESSURE_MMHG
    #: the myocardium's tissue drag (ImmersedSolid.set_drag): the fraction of the blood's motion
    #: relative to the tissue's taken out every substep inside the wall and within a kernel width of it
    #: (0: none). Severe case from rest to 0.5 s at 2.5 mm: free (0), the LV's pressure stopped at 117
    #: mmHg and its volume balance was -24 mL with 7.3 mL through the valve; at 0.5 the LV reached 227
    #: mmHg (paper 234), -7.6 mL, 17.0 mL through the valve, jet 3.85 m/s (2.10 free)
    tissue_drag: float = 0.5
    #: the tissue's bulk modulus (its explicit limit is not in the step bound: the fluid carries the
    #: dilatation). At 1000 kPa the apical wall's tets, compressed under the refilling jet, oscillated
    #: node by node and inverted at 0.817 s (0.803 s with a quarter of the veins' resistance); at 200
    #: the normal run went through its whole first beat (2.5 mm, from rest)
    bulk_modulus_kPa: float = 200.0
    #: the LV's Nash-Panfilov amplitude k_Ta (Nash & Panfilov 2004: 47.9 kPa). The paper does not give
    #: its value. Without the tissue drag the LV's pressure stopped at 71-78 mmHg at 47.9 whatever the
    #: valve (the leak through the wall relieved it); 76.6 gave 118 mmHg. With the drag (2.5 mm, from
    #: rest, first systole): 76.6 gave normal 225 mmHg (EF 0.63), severe 227; 76.6 with the length
    #: dependence at 6: normal 193 (EF 0.40), severe 220; 60 at 4: normal 162 (EF 0.41). With the
    #: force-velocity relation (tension_vmax_per_s) the tension the ejecting fibre keeps is a fraction
    #: of this, so it was raised with it (benchmarks/heart_force_velocity.py: the normal case's first
    #: systole from rest at 2.5 mm with the levels' aortic offset, length dependence 4): 60 isometric
    #: ejected 48.7 mL through the valve in 168 ms, at up to 689 mL/s, jet 3.84 m/s, LV 141 mmHg; 100 at
    #: v_max 5 /s: 52.2 mL in 228 ms, 504 mL/s, 2.87 m/s, 127 mmHg; 140 at 3 /s: 54.6 mL in 237 ms,
    #: 492 mL/s, 2.78 m/s, 131 mmHg
    lv_k_ta_kPa: float = 140.0
    #: the LV tension's length dependence (ImmersedSolid.set_length_dependence; 0: isometric). It lowers
    #: the pressure of an ejecting LV more than that of one held by a stenosis: at k_Ta 76.6, 0 -> 6 took
    #: the normal case from 225 to 193 mmHg and the severe from 227 to 220 (lv_k_ta_kPa)
    tension_length_beta: float = 4.0
    #: the LV tension's force-velocity relation (ImmersedSolid.set_velocity_dependence): Hill's
    #: hyperbola of the fibre's filtered shortening rate with this unloaded rate (1/s; 0: off) and
    #: curvature a / T0 (Hill's 0.25). What it does to the ejection: lv_k_ta_kPa
    tension_vmax_per_s: float = 3.0
    tension_hill_curvature: float = 0.25
    #: the ascending aorta's and arch's compliance (mL/mmHg; 0: the rigid tube): a sink over their lumen
    #: coupled implicitly in the projection (solver.fluid.compliance), taken from the Windkessel's so the
    #: total stays the 0D model's (of its 1.55 in all; a Case's own total scales it). Rigid, the column
    #: from the root to the outlet plug (fitted inertance 8.6e5 Pa s^2/m^3) raised the normal LV 50-80
    #: mmHg above its aorta in the acceleration and made a 249 mmHg water-hammer at the aortic closure
    aorta_compliance_mL_per_mmHg: float = 0.5
    #: the wall's viscous resistance in series with that compliance (mmHg s/mL): the 0D model's
    #: characteristic impedance Zc (ModelParams), what the aorta's input impedance tends to at high
    #: frequency. With 0 the root saw a bare compliance and the valve's opening let a burst through:
    #: the mild case's first systole from rest at 2.5 mm (benchmarks/heart_force_velocity.py --case mild)
    #: peaked at 492 mL/s 20 ms after the opening, jet 3.15 m/s; 0.07: 414 mL/s, jet 2.71 m/s, aortic
    #: pressure over the ejection 97 -> 101 mmHg; 0.15: 387 mL/s, 2.67 m/s, 113 mmHg
    aorta_wall_resistance_mmHg_s_per_mL: float = 0.07
    venous_pressure_mmHg: float = 8.0
    #: the pulmonary veins' resistance as a multiple of the 0D model's
    vein_resistance_scale: float = 1.0
    vein_tube_mm: float = 12.0
    threads: int = 0
    #: mesh spacing of the rigid walls (markers at their face centroids); None: ``spacing_mm``
    wall_mesh_mm: float | None = None
    #: the walls that hold the systolic pressures against the bath (the base between the orifices, the
    #: aorta) meshed at this fraction of ``spacing_mm`` (markers at face centroids; direct forcing with
    #: markers a cell apart leaks: at 2.5 mm the base let 57 mL/s of the LV's out in systole, 5 at 0.5)
    pressure_wall_mesh_ratio: float = 0.5
    #: the aorta's own ratio (None: ``pressure_wall_mesh_ratio``). With its channel damped the aorta lost
    #: 14.5 mL/s over 20 ms of systole at 1 and 15 at 0.5 (four times the markers, the step 1.5-1.9x
    #: dearer, bench_fsei): so the cell's mesh
    aorta_mesh_ratio: float | None = 1.0
    #: the aortic side (LVOT, root, cusps, aorta) built this many cells wider in radius than
    #: ``geometry`` says, and the calcified band's free orifice as much wider, so that the lumen the
    #: blood sees through the direct forcing's diffuse layer is the one asked for (built_geometry,
    #: built_blocked_fraction; 0: as ``geometry`` says; the heart levels' value and its measurement:
    #: solver.coupling.heart_level.HYDRAULIC_OFFSET_MM)
    aortic_hydraulic_offset_cells: float = 0.0
    geometry: LeftHeartParameters = field(default_factory=LeftHeartParameters)

    @property
    def aortic_hydraulic_offset_mm(self) -> float:
        return self.aortic_hydraulic_offset_cells * self.spacing_mm

    def __post_init__(self) -> None:
        if not (isinstance(self.spacing_mm, (int, float)) and 1.0 <= self.spacing_mm <= 5.0):
            raise InputError("spacing_mm must be between 1 and 5.", field="spacing_mm")
        if not (isinstance(self.seal_points_per_edge, int) and 0 <= self.seal_points_per_edge <= 8):
            raise InputError("seal_points_per_edge must be an integer in [0, 8].",
                             field="seal_points_per_edge")
        for name in ("pressure_wall_mesh_ratio", "aorta_mesh_ratio"):
            r = getattr(self, name)
            if r is not None and not (isinstance(r, (int, float)) and 0.25 <= r <= 1.0):
                raise InputError(f"{name} must be between 0.25 and 1.", field=name)
        if not (math.isfinite(self.pericardium_kPa_per_mm) and 0.0 <= self.pericardium_kPa_per_mm <= 100.0):
            raise InputError("pericardium_kPa_per_mm must be between 0 and 100.",
                             field="pericardium_kPa_per_mm")
        if not (math.isfinite(self.apex_tether_mm) and 0.0 <= self.apex_tether_mm <= 60.0):
            raise InputError("apex_tether_mm must be between 0 and 60.", field="apex_tether_mm")
        if not (math.isfinite(self.apex_tether_N_per_m) and 0.0 <= self.apex_tether_N_per_m <= 1e4):
            raise InputError("apex_tether_N_per_m must be between 0 and 1e4.", field="apex_tether_N_per_m")
        if not (math.isfinite(self.pericardium_reach) and 0.0 < self.pericardium_reach <= 1.0):
            raise InputError("pericardium_reach must be in (0, 1].", field="pericardium_reach")
        if not (isinstance(self.channel_damping, (int, float)) and 0.0 <= self.channel_damping <= 1.0):
            raise InputError("channel_damping must be between 0 and 1.", field="channel_damping")
        beta = self.tension_length_beta
        if not (isinstance(beta, (int, float)) and 0.0 <= beta <= 20.0):
            raise InputError("tension_length_beta must be between 0 and 20.", field="tension_length_beta")
        v = self.tension_vmax_per_s
        if not (isinstance(v, (int, float)) and (v == 0.0 or 0.1 <= v <= 100.0)):
            raise InputError("tension_vmax_per_s must be 0 (off) or between 0.1 and 100.",
                             field="tension_vmax_per_s")
        a = self.tension_hill_curvature
        if not (isinstance(a, (int, float)) and 0.05 <= a <= 10.0):
            raise InputError("tension_hill_curvature must be between 0.05 and 10.",
                             field="tension_hill_curvature")
        po = self.aortic_opening_pressure_mmHg
        if not (isinstance(po, (int, float)) and 0.5 <= po <= 50.0):
            raise InputError("aortic_opening_pressure_mmHg must be between 0.5 and 50.",
                             field="aortic_opening_pressure_mmHg")
        c = self.aortic_open_clearance_cells
        if not (isinstance(c, (int, float)) and 0.0 <= c <= 3.0):
            raise InputError("aortic_open_clearance_cells must be between 0 and 3.",
                             field="aortic_open_clearance_cells")
        o = self.aortic_hydraulic_offset_cells
        if not (isinstance(o, (int, float)) and 0.0 <= o <= 2.0):
            raise InputError("aortic_hydraulic_offset_cells must be between 0 and 2.",
                             field="aortic_hydraulic_offset_cells")
        if o > 0.0:
            built_geometry(self)  # the wider aortic side must still fit (names the geometry's field)
        if not (isinstance(self.tissue_drag, (int, float)) and 0.0 <= self.tissue_drag < 1.0):
            raise InputError("tissue_drag must be in [0, 1).", field="tissue_drag")
        c_ao = self.aorta_compliance_mL_per_mmHg
        if not (isinstance(c_ao, (int, float)) and 0.0 <= c_ao <= 1.2):
            raise InputError("aorta_compliance_mL_per_mmHg must be between 0 and 1.2 (the 0D model's total "
                             "arterial compliance is 1.55).", field="aorta_compliance_mL_per_mmHg")
        r_w = self.aorta_wall_resistance_mmHg_s_per_mL
        if not (isinstance(r_w, (int, float)) and 0.0 <= r_w <= 1.0):
            raise InputError("aorta_wall_resistance_mmHg_s_per_mL must be between 0 and 1.",
                             field="aorta_wall_resistance_mmHg_s_per_mL")
        for name in ("viscosity_m2_per_s", "cfl", "dt_scale", "bulk_modulus_kPa", "venous_pressure_mmHg",
                     "vein_tube_mm", "lv_k_ta_kPa", "vein_resistance_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"{name} must be a positive number.", field=name)


@dataclass
class HeartScene:
    """Everything the run loop advances and measures (built by :func:`build_heart_scene`)."""

    case: Case
    params: HeartSceneParameters
    heart: LeftHeart
    box: Box
    fluid: FluidSolver
    solid: TetSolid
    myocardium: ImmersedSolid
    ep: HeartEP
    valves: HeartValves
    ib: ImmersedBoundary
    inlets: list[InletEnd]
    outlet: OutletEnd
    windkessel: Windkessel
    sensors: dict[str, Any]
    rigid: list[RigidBody]
    #: the aorta's wall among ``rigid`` (the snapshot's WSS surface)
    aorta: RigidBody
    #: the ascending aorta's and arch's compliance (None: rigid)
    aortic_wall: CompliantRegion | None = None


def _base_faces(heart: LeftHeart) -> TriangleMesh:
    """The base membrane: the faces of ``lv_endocardium`` with no node on the myocardium's endocardium
    (the wall part moves with the solid; the base between the orifices is held rigid)."""
    m = heart.lv_endocardium
    on_wall = heart.lv_endocardium_myo >= 0
    keep = ~on_wall[m.faces].all(axis=1)
    faces = m.faces[keep]
    used = np.unique(faces)
    remap = -np.ones(m.n_nodes, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return TriangleMesh(m.nodes[used].copy(), remap[faces])


def _pericardium(heart: LeftHeart, solid: TetSolid, kpa_per_mm: float, reach: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per node: the pericardial spring stiffness (N/m: kappa(z) times the node's share of the epicardial
    area) and the epicardium's rest outward normal; kappa falls linearly from ``kpa_per_mm`` at the apex
    to 0 at ``reach`` of the apex-to-base height. The epicardium: the tissue's boundary faces less the
    endocardium and the base plane."""
    from solver.structure.solid import boundary_faces
    x0 = solid.nodes0_m
    bf = boundary_faces(solid.tets, x0)  # normals out of the tissue
    endo = np.zeros(solid.n_nodes, dtype=bool)
    nm = heart.lv_endocardium_myo
    endo[nm[nm >= 0]] = True
    hp = heart.params
    zb, za = 1e-3 * hp.base_z_mm, 1e-3 * hp.lv_apex_z_mm
    base = np.abs(x0[:, 2] - zb) < 1e-9
    epi = bf[~(endo[bf].all(axis=1) | base[bf].all(axis=1))]
    n2 = np.cross(x0[epi[:, 1]] - x0[epi[:, 0]], x0[epi[:, 2]] - x0[epi[:, 0]])  # 2 * area * normal
    normals = np.zeros_like(x0)
    for j in range(3):
        np.add.at(normals, epi[:, j], n2)
    area = np.linalg.norm(normals, axis=1) / 6.0  # a third of the faces' area around each node
    ok = area > 0.0
    normals[ok] /= (6.0 * area[ok])[:, None]
    normals[ok] /= np.linalg.norm(normals[ok], axis=1)[:, None]
    s = (x0[:, 2] - za) / (zb - za)
    kappa = 1e6 * kpa_per_mm * np.clip(1.0 - s / reach, 0.0, 1.0)  # Pa/m
    return np.where(ok, kappa * area, 0.0), normals


def _compliant_aorta(heart: LeftHeart, box: Box, lumen: np.ndarray) -> np.ndarray:
    """The lumen's cells from the sinotubular junction to the end of the arch (nearest centreline sample
    past the junction, in the root/ascending or arch segment): the part of the aorta whose stretch the
    sink stands for."""
    from scipy.spatial import cKDTree

    cl = heart.aorta_centreline
    hp = heart.params
    s_stj = cl.arc_length[0] + 1e-3 * (hp.sinus_height_mm + hp.lvot_length_mm)
    idx = np.flatnonzero(lumen.ravel())
    ijk = np.unravel_index(idx, box.cells)
    centres = np.stack([box.centres(a)[ijk[a]] for a in range(3)], axis=-1)  # the lumen's cells only
    _, near = cKDTree(cl.points).query(centres)
    keep = (cl.arc_length[near] >= s_stj) & (cl.segment[near] <= 1)
    mask = np.zeros(box.cells, dtype=bool)
    mask.reshape(-1)[idx[keep]] = True
    return mask


def _box(heart: LeftHeart, spacing_mm: float) -> Box:
    b = heart.box
    h = 1e-3 * spacing_mm
    nx, ny, nz = (max(8, int(round(float(L) / h))) for L in b.lengths_m)
    ox, oy, oz = (float(o) for o in b.origin_m)
    return Box((nx, ny, nz), (nx * h, ny * h, nz * h), {"z-": Open()}, origin=(ox, oy, oz))


def _sensors(heart: LeftHeart, box: Box, lumens: dict[str, np.ndarray], shell: WallShell, dt_solid: float,
             period: float) -> dict[str, Any]:
    """Probes (LA centre, mid-LV on its axis, ascending aorta), discs (mitral annulus, aortic annulus, LVOT),
    the cavity and jet masks, and the scene's constants the run needs."""
    h = box.spacing[0]
    cl = heart.aorta_centreline
    hp = heart.params
    mitral_c = 1e-3 * hp.mitral_centre_mm
    mitral_n = -np.asarray(hp.mitral_axis, dtype=float)
    aortic_c = 1e-3 * hp.aortic_centre_mm
    aortic_n = cl.tangents[0]
    # LA -> LV: the LA centre lies on the side the flow comes from
    if float((1e-3 * hp.la_centre_mm - mitral_c) @ mitral_n) > 0.0:
        mitral_n = -mitral_n
    r_m, r_a = 0.5e-3 * hp.mitral_diameter_mm, 0.5e-3 * hp.aortic_diameter_mm
    shift, r_in = hp.root_parameters().lvot_inlet_m()
    lv_probe = 1e-3 * np.array([hp.lv_axis_x_mm, hp.lv_axis_y_mm,
                                hp.lv_apex_z_mm + 0.55 * (hp.base_z_mm - hp.lv_apex_z_mm)])
    s_probe = cl.arc_length[0] + 1e-3 * (hp.sinus_height_mm + 0.5 * hp.ascending_length_mm)
    ao_probe = cl.points[int(np.searchsorted(cl.arc_length, s_probe))]
    la_probe = 1e-3 * hp.la_centre_mm
    probes = PointProbes(box, np.stack([la_probe, lv_probe, ao_probe]), RHO_BLOOD)
    lvot_c = aortic_c - (0.5e-3 * hp.lvot_length_mm + 1.5 * h) * aortic_n
    lvot = DiscFlux(box, lvot_c, aortic_n, r_a)
    sensors: dict[str, Any] = {
        "probes": probes,
        "mitral": DiscFlux(box, mitral_c, mitral_n, r_m),
        "aortic": DiscFlux(box, aortic_c + np.array([shift, 0.0, 0.0]), aortic_n, r_in),  # the base's hole
        "lvot": lvot,
        "masks": {**lumens, "shell": shell.cells},
        "dt_solid_s": dt_solid,
        "v_la_m3": 1e-6 * heart.la_cavity_volume_ml(),
        "period_s": period,
    }
    s_stj = cl.arc_length[0] + 1e-3 * (hp.sinus_height_mm + hp.lvot_length_mm)
    root = cl.segment == 0
    near = root & (cl.arc_length <= s_stj)
    XC = box.cell_centre_points()
    jet = np.zeros(box.cells, dtype=bool)
    for k in np.nonzero(near)[0]:
        d = XC - cl.points[k]
        along = d @ cl.tangents[k]
        radial = np.linalg.norm(d - along[..., None] * cl.tangents[k], axis=-1)
        jet |= (np.abs(along) <= 0.5 * h) & (radial < cl.radii[k])
    sensors["masks"]["jet"] = jet & sensors["masks"]["aorta"]
    return sensors


def built_geometry(p: HeartSceneParameters) -> LeftHeartParameters:
    """``p.geometry`` with the aortic side ``p.aortic_hydraulic_offset_cells`` cells wider in radius (the
    annulus, the sinotubular junction and the descending aorta), its centre moved towards the LV axis
    only as far as keeps the base's rim round it (:data:`solver.geometry.left_heart.BASE_RIM_MM`)."""
    g = p.geometry
    d = p.aortic_hydraulic_offset_mm
    if d == 0.0:
        return g
    r = 0.5 * g.aortic_diameter_mm + d
    return replace(g, aortic_diameter_mm=2.0 * r, stj_diameter_mm=g.stj_diameter_mm + 2.0 * d,
                   descending_diameter_mm=g.descending_diameter_mm + 2.0 * d,
                   aortic_offset_mm=min(g.aortic_offset_mm, g.lv_base_radius_mm - BASE_RIM_MM - r))


def built_blocked_fraction(p: HeartSceneParameters, blocked: float) -> float:
    """The calcified band's blocked fraction of the built annulus whose free orifice is the asked one's
    (``1 - blocked`` of the asked annulus) with its radius ``p.aortic_hydraulic_offset_cells`` cells
    wider, as the built annulus is."""
    d = p.aortic_hydraulic_offset_mm
    if d == 0.0 or blocked <= 0.0:
        return blocked
    r = 0.5 * p.geometry.aortic_diameter_mm
    return 1.0 - ((math.sqrt(1.0 - blocked) * r + d) / (r + d)) ** 2


def build_heart_scene(case: Case, params: HeartSceneParameters | None = None) -> HeartScene:
    """Assemble the coupled scene for ``case`` at rest (t = 0, the start of the Bachmann stimulus)."""
    p = params if params is not None else HeartSceneParameters()
    geom = built_geometry(p)
    heart = left_heart(geom, spacing_mm=p.spacing_mm)
    box = _box(heart, p.spacing_mm)
    circ = ModelParams().with_case(case)
    period = 60.0 / case.heart_rate_bpm

    # ---- myocardium (Peskin-type, registered before the direct forcing) and the fluid -------------
    myo = heart.myocardium
    clamped = np.abs(myo.points[:, 2] - heart.params.base_z_mm) < 1e-6
    if p.apex_clamp_mm > 0.0:
        clamped |= myo.points[:, 2] < heart.params.lv_apex_z_mm + p.apex_clamp_mm
    solid = TetSolid.from_mesh(myo, MyocardiumMaterial(bulk_modulus_kPa=p.bulk_modulus_kPa), clamped=clamped)
    endo = heart.lv_endocardium
    on_wall = heart.lv_endocardium_myo >= 0
    wall_faces = endo.faces[on_wall[endo.faces].all(axis=1)]
    sealed = heart.lv_endocardium_myo[wall_faces] if p.seal_points_per_edge else None
    immersed = ImmersedSolid(box, solid, RHO_BLOOD, sealed_faces=sealed,
                             seal_points_per_edge=max(1, p.seal_points_per_edge))
    immersed.set_drag(p.tissue_drag)
    immersed.set_length_dependence(p.tension_length_beta)
    immersed.set_velocity_dependence(p.tension_vmax_per_s, p.tension_hill_curvature)
    if p.pericardium_kPa_per_mm > 0.0:
        k, normals = _pericardium(heart, solid, p.pericardium_kPa_per_mm, p.pericardium_reach)
        immersed.set_tether(k, normals)
    if p.apex_tether_mm > p.apex_clamp_mm:
        z = myo.points[:, 2] - heart.params.lv_apex_z_mm
        ramp = np.clip((p.apex_tether_mm - z) / (p.apex_tether_mm - p.apex_clamp_mm), 0.0, 1.0)
        immersed.add_tether(np.where(solid.clamped, 0.0, p.apex_tether_N_per_m * ramp))
    dt_solid = p.dt_scale * immersed.time_step_estimate()
    stepping = TimeStepping(viscous="explicit", cfl=p.cfl, advection=p.advection, dt_max_s=dt_solid,
                            speed_abort_m_per_s=MAX_BLOOD_SPEED_M_PER_S)
    fluid = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=p.viscosity_m2_per_s,
                                             density_kg_per_m3=RHO_BLOOD),
                        stepping, threads=p.threads, planner_effort="FFTW_ESTIMATE")
    # ---- rigid walls and valves (direct forcing), the fluid held behind them -----------------------
    walls_heart = heart if p.wall_mesh_mm is None else left_heart(geom, spacing_mm=p.wall_mesh_mm)
    la = walls_heart.la_endocardium
    meshes: dict[float, LeftHeart] = {1.0: walls_heart}

    def walls_at(ratio: float) -> LeftHeart:
        if ratio not in meshes:
            meshes[ratio] = left_heart(geom, spacing_mm=ratio * p.spacing_mm)
        return meshes[ratio]

    base_mesh = _base_faces(walls_at(p.pressure_wall_mesh_ratio))
    ao_ratio = p.pressure_wall_mesh_ratio if p.aorta_mesh_ratio is None else p.aorta_mesh_ratio
    aorta_mesh = walls_at(ao_ratio).aorta
    tubes = vein_tubes(walls_heart, p.vein_tube_mm)
    aorta_body = RigidBody(aorta_mesh)
    rigid = [RigidBody(base_mesh), RigidBody(la), aorta_body]
    rigid += [RigidBody(t) for t in tubes]
    lumens = {"la": region_mask(box, la.nodes, la.faces),
              "aorta": region_mask(box, heart.aorta.nodes, heart.aorta.faces),
              "lv": region_mask(box, heart.lv_endocardium.nodes, heart.lv_endocardium.faces)}
    free = lumens["la"] | lumens["aorta"] | lumens["lv"]
    for t in tubes:
        free |= region_mask(box, t.nodes, t.faces)
    cl = heart.aorta_centreline
    free |= open_end(box, cl.points[-1], cl.tangents[-1], float(cl.radii[-1]))
    pv = heart.pulmonary_inlets
    for c, n in zip(pv.centres_m, pv.inward_normals, strict=True):
        free |= open_end(box, c - 1e-3 * p.vein_tube_mm * n, -n, pv.radius_m)
    walls = [(b.mesh.nodes, b.mesh.faces) for b in rigid]
    shell = WallShell(box, shell_mask(box, walls, free, solid.nodes0_m, inner=p.shell_inner_cells,
                                      outer=p.shell_outer_cells))

    immersed.attach(fluid)

    # ---- 0D ends (body forces, before the direct forcing) -----------------------------------------
    specs = plug_specs(heart, p.vein_tube_mm)
    # the aorta's share of the arterial compliance, kept when the Case sets its own total
    c_ao = (p.aorta_compliance_mL_per_mmHg * circ.arterial_compliance_mL_per_mmHg
            / ModelParams().arterial_compliance_mL_per_mmHg)
    wk = Windkessel(circ.characteristic_impedance_mmHg_s_per_mL * MMHG * 1e6,
                    (circ.arterial_compliance_mL_per_mmHg - c_ao) * 1e-6 / MMHG,
                    circ.systemic_resistance_mmHg_s_per_mL * MMHG * 1e6, p0_Pa=80.0 * MMHG)
    aortic_wall = None
    if c_ao > 0.0:
        aortic_wall = CompliantRegion(_compliant_aorta(heart, box, lumens["aorta"]), c_ao * 1e-6 / MMHG,
                                      RHO_BLOOD, p.aorta_wall_resistance_mmHg_s_per_mL * MMHG * 1e6,
                                      p0_Pa=wk.p_C)
        fluid.add_volume_sink(aortic_wall)
    ao = specs["aorta"]
    ao_plug = PressurePlug(box, ao["centre_m"], ao["axis"], ao["radius_m"], ao["length_m"], RHO_BLOOD)
    outlet = OutletEnd(ao_plug, wk)
    outlet.attach(fluid)
    # four veins in parallel, each four times the 0D model's pulmonary venous resistance
    r_vein = 4.0 * p.vein_resistance_scale * circ.pulmonary_venous_resistance_mmHg_s_per_mL * MMHG * 1e6
    inlets: list[InletEnd] = []
    for s in specs["veins"]:
        end = InletEnd(PressurePlug(box, s["centre_m"], s["axis"], s["radius_m"], s["length_m"], RHO_BLOOD),
                       VenousReservoir(p.venous_pressure_mmHg * MMHG, r_vein))
        end.attach(fluid)
        inlets.append(end)

    fluid.add_forcing(shell)  # before the direct forcing, which then sees u* = 0 in the shell
    if p.channel_damping > 0.0:  # the aorta's channel between its wall and the shell, damped
        channel = shell_mask(box, [(aorta_mesh.nodes, aorta_mesh.faces)], free, solid.nodes0_m, inner=0.0,
                             outer=p.shell_inner_cells)
        fluid.add_forcing(WallShell(box, channel | shell.cells, fraction=p.channel_damping, exclude=shell))
    valves = HeartValves(heart, case, box, RHO_BLOOD,
                         aortic_open_clearance_cells=p.aortic_open_clearance_cells,
                         aortic_opening_pressure_mmHg=p.aortic_opening_pressure_mmHg,
                         blocked_fraction=built_blocked_fraction(p, case.resolved_blocked_fraction))
    ib = ImmersedBoundary(box, [*rigid, *valves.bodies], iterations=p.ib_iterations,
                          density_kg_per_m3=RHO_BLOOD)
    ib.attach(fluid, scheme="predictor")

    # ---- EP -----------------------------------------------------------------------------------------
    ep = HeartEP(heart, HeartEPParameters(heart_rate_bpm=case.heart_rate_bpm,
                                          lv_tension=NashPanfilovParams(k_Ta_kPa=p.lv_k_ta_kPa)))

    sensors = _sensors(heart, box, lumens, shell, dt_solid, period)
    return HeartScene(case=case, params=p, heart=heart, box=box, fluid=fluid, solid=solid,
                      myocardium=immersed, ep=ep, valves=valves, ib=ib, inlets=inlets, outlet=outlet,
                      windkessel=wk, sensors=sensors, rigid=rigid, aorta=aorta_body, aortic_wall=aortic_wall)
