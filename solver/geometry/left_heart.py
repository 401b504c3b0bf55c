"""Parametric left heart after the paper: ventricle, atrium, mitral and aortic valves, aorta, box.

Usage::

    from solver.geometry import LeftHeartParameters, left_heart
    heart = left_heart(LeftHeartParameters(), spacing_mm=2.0)
    heart.lv_cavity_volume_ml(), heart.la_cavity_volume_ml()     # about 125 and 40 mL
    heart.myocardium            # SimplexMesh (mm) of LV wall tets with helix fibres, for EP/tension
    heart.lv_endocardium, heart.la_endocardium, heart.aorta    # TriangleMesh (m), IB wetted surfaces

Frame and units. One Cartesian frame whose origin is the corner of the Eulerian box; z is the long
axis (LV apex down, aorta up); the x-z plane through the LV axis (the paper's symmetry plane) holds
the mitral and aortic centres and axes (mitral towards -x, aortic towards +x); the arch leaves it at
``arch_azimuth_deg`` to pass beside the ventricle. Parameters are mm and degrees.
TriangleMesh nodes are metres (as :func:`aortic_root_mesh`); the tetrahedral ``myocardium`` is a
:class:`~solver.electrophysiology.meshes.SimplexMesh` in mm (the EP package's unit) in the same frame:
``myocardium.points * 1e-3`` are its metre coordinates, and ``lv_endocardium_myo[i]`` the myocardium
node of endocardial node ``i``.

Parts.
- LV: truncated prolate ellipsoidal shell (endocardial semi-axes ``a`` equatorial, ``c`` to the apex,
  epicardial ``a + w_eq``, ``c + w_apex``), closed at the apex, cut by the flat base plane
  ``lv_base_height_mm`` above the equator. Wall coordinates ``(s, phi, t)``: ``u = s u_b(t)`` with
  ``-c(t) cos u_b(t) = h`` so every layer ends on the base plane; ``t`` 0 endo .. 1 epi. Meshed as
  a layer triangulation in ``(s, phi)`` (an apex node, rings whose node count follows the
  circumference, so no slivers at the apex) extruded through the wall in prisms, each split into
  three tets. Fibres: ``cos(alpha) e_circ + sin(alpha) e_long`` on the surfaces of constant ``t``,
  helix angle ``alpha`` linear in ``t`` from +60 deg (endo) to -60 deg (epi), per tet at its mean
  ``(s, t)`` and its centroid's azimuth.
- Base (fibrous skeleton): a membrane from the LV endocardial base ring to the mitral and aortic
  annuli (2-D Delaunay in the base plane, lifted to the tilted mitral annulus by a smooth blend). It is
  part of ``lv_endocardium``, so that surface is closed but for the two orifices.
- Mitral annulus: a circle of ``mitral_diameter_mm`` whose axis is tilted by ``mitral_aortic_angle_deg``
  from the aortic axis (+z) towards -x, its lowest point ``mitral_annulus_lift_mm`` above the base plane.
  Anterior (towards the aorta, ``mitral_anterior_arc_deg`` of the annulus) and posterior leaflets are
  ruled membranes hanging into the LV at ``mitral_leaflet_angle_deg`` from the mitral axis, a
  half-open stress-free shape, their annulus nodes the annulus ring's nodes (clamped). Both have the
  same node count along their length, so at each commissure the two leaflets' edge nodes coincide
  (anterior column 0 with the posterior's last, anterior's last with posterior column 0).
- LA: a spheroid (axis along the mitral axis) truncated by the mitral annulus plane exactly at the
  annulus, with four pulmonary-vein holes (axis-parallel cylinders of ``pv_radius_mm`` about the outward
  normal at the given polar/azimuth angles, azimuth 0 towards the aorta). A triangulated membrane of
  thickness ``la_wall_thickness_mm`` (2 mm is ~4 cells of the paper's grid and one of a coarse
  Lagrangian mesh: a tet layer would be slivers), with a circumferential fibre field ``la_wall``.
- Aorta: :func:`aortic_root_mesh` (its LVOT collar sits on the base plane, so the aortic orifice is
  the annulus, 20 mm; with ``lvot_flare_mm`` the collar is a funnel from a hole that much wider in
  radius, see :class:`AorticRootParameters`) continued by a 180 deg arch and the descending aorta
  (:mod:`.aorta`).
  ``aortic_leaflets`` are the existing three cusps moved to the annulus.

Normals: every closed-chamber surface (``lv_endocardium``, ``la_endocardium``, ``aorta``) has its face
normals pointing out of the blood pool (into the wall), like :func:`aortic_root_mesh`, so the
capped surfaces have positive :func:`enclosed_volume`; the fluid side is ``-n``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

import numpy as np

from solver.errors import InputError
from solver.geometry.aorta import AortaCentreline, aorta_mesh
from solver.geometry.aortic_root import AorticRootParameters
from solver.geometry.leaflets import Leaflet, LeafletParameters, Stenosis, aortic_leaflets
from solver.structure.mesh import TriangleMesh, enclosed_volume, face_geometry, grid_surface

if TYPE_CHECKING:
    from solver.electrophysiology.meshes import SimplexMesh


#: the least rim (mm) of the LV base left around each orifice
BASE_RIM_MM = 1.0


@dataclass(frozen=True)
class LeftHeartParameters:
    """Every dimension of the left heart (mm, degrees). Defaults: the paper's orifices (mitral 24 mm,
    aortic 20 mm), leaflet thicknesses (2 and 1.5 mm), stress-free volumes (LV ~125 mL, LA ~40 mL),
    box (257 x 257 x 343 nodes, 120 x 120 mm cross-section, equal spacing so ~160 mm long); the rest
    adult proportions chosen to fit the box (not given in the paper)."""

    # left ventricle (endocardial semi-axes; the epicardium adds the wall thicknesses)
    lv_equatorial_radius_mm: float = 27.0
    lv_long_semi_axis_mm: float = 60.5
    lv_base_height_mm: float = 12.0
    lv_wall_thickness_mm: float = 10.0
    lv_apex_wall_thickness_mm: float = 8.0
    lv_helix_endo_deg: float = 60.0
    lv_helix_epi_deg: float = -60.0
    lv_axis_x_mm: float = 52.0
    lv_axis_y_mm: float = 52.0
    lv_apex_z_mm: float = 5.0
    # orifices on the LV base (centre offsets from the LV axis along -x / +x)
    mitral_diameter_mm: float = 24.0
    mitral_offset_mm: float = 14.1
    mitral_aortic_angle_deg: float = 30.0
    mitral_annulus_lift_mm: float = 1.0
    aortic_offset_mm: float = 14.5
    # mitral leaflets
    mitral_leaflet_thickness_mm: float = 2.0
    mitral_anterior_length_mm: float = 23.0
    mitral_posterior_length_mm: float = 14.0
    mitral_commissure_length_mm: float = 6.0
    mitral_anterior_arc_deg: float = 120.0
    mitral_leaflet_angle_deg: float = 25.0
    # aortic root and cusps (see AorticRootParameters; aortic_diameter_mm is its annulus)
    aortic_diameter_mm: float = 20.0
    stj_diameter_mm: float = 22.0
    sinus_height_mm: float = 18.0
    sinus_bulge_mm: float = 4.0
    commissure_height_mm: float = 14.0
    lvot_length_mm: float = 4.0
    lvot_flare_mm: float = 0.0
    aortic_leaflet_thickness_mm: float = 1.5
    # aorta
    ascending_length_mm: float = 15.0
    arch_radius_mm: float = 20.0
    arch_angle_deg: float = 180.0
    arch_azimuth_deg: float = 45.0
    descending_length_mm: float = 100.0
    descending_diameter_mm: float = 20.0
    # left atrium (spheroid about the mitral axis) and pulmonary veins
    la_equatorial_semi_axis_mm: float = 22.0
    la_polar_semi_axis_mm: float = 20.0
    la_wall_thickness_mm: float = 2.0
    pv_radius_mm: float = 6.0
    pv_polar_deg: tuple[float, float, float, float] = (55.0, 55.0, 55.0, 55.0)
    pv_azimuth_deg: tuple[float, float, float, float] = (60.0, 120.0, 240.0, 300.0)
    # Eulerian box: width (x and y), node counts, margin kept free around the geometry
    box_width_mm: float = 120.0
    box_nodes_xy: int = 257
    box_nodes_z: int = 343
    box_margin_mm: float = 3.0

    def __post_init__(self) -> None:
        self.validate()

    # ---- derived quantities -------------------------------------------------------------------
    @property
    def box_spacing_mm(self) -> float:
        return self.box_width_mm / (self.box_nodes_xy - 1)

    @property
    def box_lengths_mm(self) -> tuple[float, float, float]:
        return self.box_width_mm, self.box_width_mm, self.box_spacing_mm * (self.box_nodes_z - 1)

    @property
    def lv_epi_radius_mm(self) -> float:
        return self.lv_equatorial_radius_mm + self.lv_wall_thickness_mm

    @property
    def lv_epi_long_mm(self) -> float:
        return self.lv_long_semi_axis_mm + self.lv_apex_wall_thickness_mm

    @property
    def lv_equator_z_mm(self) -> float:
        return self.lv_apex_z_mm + self.lv_epi_long_mm

    @property
    def base_z_mm(self) -> float:
        return self.lv_equator_z_mm + self.lv_base_height_mm

    @property
    def lv_base_radius_mm(self) -> float:
        """Endocardial radius at the base plane."""
        a, c, h = self.lv_equatorial_radius_mm, self.lv_long_semi_axis_mm, self.lv_base_height_mm
        return a * math.sqrt(1.0 - (h / c) ** 2)

    def lv_ellipsoid_volume_ml(self) -> float:
        """Analytic volume of the truncated endocardial ellipsoid (apex to base plane), mL; the LV
        cavity adds the vestibule under the raised mitral annulus."""
        a, c, h = self.lv_equatorial_radius_mm, self.lv_long_semi_axis_mm, self.lv_base_height_mm
        return 1e-3 * math.pi * a * a * ((h + c) - (h ** 3 + c ** 3) / (3.0 * c * c))

    def la_spheroid_volume_ml(self) -> float:
        """Analytic volume of the truncated LA spheroid (before the vein holes), mL."""
        a, c, d = self.la_equatorial_semi_axis_mm, self.la_polar_semi_axis_mm, self.la_cut_depth_mm
        return 1e-3 * math.pi * a * a * ((c + d) - (c ** 3 + d ** 3) / (3.0 * c * c))

    @property
    def la_cut_depth_mm(self) -> float:
        """Distance from the LA centre to the mitral annulus plane along the mitral axis."""
        r = 0.5 * self.mitral_diameter_mm
        return self.la_polar_semi_axis_mm * math.sqrt(1.0 - (r / self.la_equatorial_semi_axis_mm) ** 2)

    @property
    def mitral_axis(self) -> np.ndarray:
        """Unit mitral axis (from the LV into the LA), tilted from +z towards -x."""
        b = math.radians(self.mitral_aortic_angle_deg)
        return np.array([-math.sin(b), 0.0, math.cos(b)])

    @property
    def mitral_e1(self) -> np.ndarray:
        """In-plane mitral direction towards the aorta (azimuth 0 of the annulus)."""
        b = math.radians(self.mitral_aortic_angle_deg)
        return np.array([math.cos(b), 0.0, math.sin(b)])

    @property
    def mitral_centre_mm(self) -> np.ndarray:
        r = 0.5 * self.mitral_diameter_mm
        b = math.radians(self.mitral_aortic_angle_deg)
        z = self.base_z_mm + self.mitral_annulus_lift_mm + r * math.sin(b)
        return np.array([self.lv_axis_x_mm - self.mitral_offset_mm, self.lv_axis_y_mm, z])

    @property
    def aortic_centre_mm(self) -> np.ndarray:
        """Centre of the aortic inlet ring (the root's LVOT collar) on the base plane."""
        return np.array([self.lv_axis_x_mm + self.aortic_offset_mm, self.lv_axis_y_mm, self.base_z_mm])

    @property
    def la_centre_mm(self) -> np.ndarray:
        return self.mitral_centre_mm + self.la_cut_depth_mm * self.mitral_axis

    def root_parameters(self) -> AorticRootParameters:
        try:
            return AorticRootParameters(
                annulus_diameter_mm=self.aortic_diameter_mm, stj_diameter_mm=self.stj_diameter_mm,
                sinus_height_mm=self.sinus_height_mm, sinus_bulge_mm=self.sinus_bulge_mm,
                commissure_height_mm=self.commissure_height_mm, lvot_length_mm=self.lvot_length_mm,
                ascending_length_mm=self.ascending_length_mm, lvot_flare_mm=self.lvot_flare_mm)
        except InputError as e:
            name = "aortic_diameter_mm" if e.field == "annulus_diameter_mm" else e.field
            raise InputError(str(e).replace("annulus_diameter_mm", "aortic_diameter_mm"), field=name) from e

    # ---- validation ---------------------------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`InputError` naming the first offending field."""
        positive = ("lv_equatorial_radius_mm", "lv_long_semi_axis_mm", "lv_wall_thickness_mm",
                    "lv_apex_wall_thickness_mm", "mitral_diameter_mm", "mitral_offset_mm",
                    "aortic_offset_mm", "mitral_leaflet_thickness_mm", "mitral_anterior_length_mm",
                    "mitral_posterior_length_mm", "mitral_commissure_length_mm", "mitral_anterior_arc_deg",
                    "aortic_leaflet_thickness_mm", "arch_radius_mm", "arch_angle_deg",
                    "descending_length_mm", "descending_diameter_mm", "la_equatorial_semi_axis_mm",
                    "la_polar_semi_axis_mm", "la_wall_thickness_mm", "pv_radius_mm", "box_width_mm")
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                    raise InputError(f"{f.name} must be a finite number.", field=f.name)
            if f.name in positive and not v > 0.0:
                raise InputError(f"{f.name} must be > 0.", field=f.name)
        for name in ("lv_base_height_mm", "mitral_annulus_lift_mm", "lv_apex_z_mm", "box_margin_mm",
                     "mitral_aortic_angle_deg", "lv_axis_x_mm", "lv_axis_y_mm"):
            if getattr(self, name) < 0.0:
                raise InputError(f"{name} must be >= 0.", field=name)
        if self.lv_base_height_mm >= 0.5 * self.lv_long_semi_axis_mm:
            raise InputError("lv_base_height_mm must be below half the long semi-axis.",
                             field="lv_base_height_mm")
        for name in ("lv_helix_endo_deg", "lv_helix_epi_deg"):
            if abs(getattr(self, name)) > 90.0:
                raise InputError(f"{name} must be in [-90, 90].", field=name)
        if self.mitral_aortic_angle_deg > 60.0:
            raise InputError("mitral_aortic_angle_deg must be in [0, 60].", field="mitral_aortic_angle_deg")
        if not 0.0 < self.mitral_leaflet_angle_deg < 80.0:
            raise InputError("mitral_leaflet_angle_deg must be in (0, 80).", field="mitral_leaflet_angle_deg")
        if not 30.0 <= self.mitral_anterior_arc_deg <= 240.0:
            raise InputError("mitral_anterior_arc_deg must be in [30, 240].", field="mitral_anterior_arc_deg")
        if not 0.0 < self.arch_angle_deg <= 180.0:
            raise InputError("arch_angle_deg must be in (0, 180].", field="arch_angle_deg")
        if not isinstance(self.pv_polar_deg, tuple) or len(self.pv_polar_deg) != 4:
            raise InputError("pv_polar_deg must give 4 angles.", field="pv_polar_deg")
        if not isinstance(self.pv_azimuth_deg, tuple) or len(self.pv_azimuth_deg) != 4:
            raise InputError("pv_azimuth_deg must give 4 angles.", field="pv_azimuth_deg")
        for name in ("box_nodes_xy", "box_nodes_z"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 9:
                raise InputError(f"{name} must be an integer >= 9.", field=name)
        r_m = 0.5 * self.mitral_diameter_mm
        for name, length in (("mitral_anterior_length_mm", self.mitral_anterior_length_mm),
                             ("mitral_posterior_length_mm", self.mitral_posterior_length_mm)):
            if r_m - length * math.sin(math.radians(self.mitral_leaflet_angle_deg)) < 0.5:
                raise InputError(f"{name} is too long for mitral_leaflet_angle_deg: the leaflet would "
                                 "cross the mitral axis.", field=name)
            if self.mitral_commissure_length_mm > length:
                raise InputError("mitral_commissure_length_mm must not exceed the leaflet lengths.",
                                 field="mitral_commissure_length_mm")
        root = self.root_parameters()
        if self.descending_diameter_mm > 2.0 * self.arch_radius_mm - 2.0:
            raise InputError("arch_radius_mm must exceed the aortic radius.", field="arch_radius_mm")
        if self.stj_diameter_mm > 2.0 * self.arch_radius_mm - 2.0:
            raise InputError("arch_radius_mm must exceed the aortic radius.", field="arch_radius_mm")
        if self.la_equatorial_semi_axis_mm <= r_m + 1.0:
            raise InputError("la_equatorial_semi_axis_mm must exceed the mitral radius by 1 mm.",
                             field="la_equatorial_semi_axis_mm")
        self._validate_base(r_m, root)
        self._validate_veins()
        self._validate_box(root)

    def _validate_base(self, r_m: float, root: AorticRootParameters) -> None:
        gap = BASE_RIM_MM
        R_b = self.lv_base_radius_mm
        b = math.radians(self.mitral_aortic_angle_deg)
        phi = np.linspace(0.0, 2 * math.pi, 181)
        ex = -self.mitral_offset_mm + r_m * math.cos(b) * np.cos(phi)
        ey = r_m * np.sin(phi)
        if np.hypot(ex, ey).max() > R_b - gap:
            raise InputError(f"The mitral orifice does not fit in the LV base (radius {R_b:.1f} mm) with "
                             f"a {gap} mm rim.", field="mitral_offset_mm")
        shift, r_in = (1e3 * v for v in root.lvot_inlet_m())  # the hole in the base: the LVOT's inlet
        r_a = 0.5 * root.annulus_diameter_mm
        if self.aortic_offset_mm + r_a > R_b - gap:
            raise InputError(f"The aortic orifice does not fit in the LV base (radius {R_b:.1f} mm) with "
                             f"a {gap} mm rim.", field="aortic_offset_mm")
        if np.hypot(ex - self.aortic_offset_mm - shift, ey).min() < r_in + gap:
            flared = self.lvot_flare_mm > 0.0 and np.hypot(ex - self.aortic_offset_mm, ey).min() >= r_a + gap
            raise InputError("The mitral and aortic orifices overlap on the LV base"
                             + (" (the LVOT's flared inlet)." if flared else "."),
                             field="lvot_flare_mm" if flared else "aortic_offset_mm")
        if self.lvot_length_mm <= 0.0:
            raise InputError("lvot_length_mm must be > 0.", field="lvot_length_mm")

    def _validate_veins(self) -> None:
        a, c = self.la_equatorial_semi_axis_mm, self.la_polar_semi_axis_mm
        theta_cut = math.degrees(math.acos(-self.la_cut_depth_mm / c))
        for k, th in enumerate(self.pv_polar_deg):
            if not 5.0 < th < theta_cut - 15.0:
                raise InputError(f"pv_polar_deg[{k}] must be in (5, {theta_cut - 15.0:.0f}) deg "
                                 "(above the mitral annulus).", field="pv_polar_deg")
        if self.pv_radius_mm > 0.35 * min(a, c):
            raise InputError("pv_radius_mm is too large for the atrium.", field="pv_radius_mm")
        # holes must not touch: angular distance between inlet directions
        dirs = [_pv_direction(th, az) for th, az in zip(self.pv_polar_deg, self.pv_azimuth_deg, strict=True)]
        for i in range(4):
            for j in range(i + 1, 4):
                ang = math.acos(float(np.clip(dirs[i] @ dirs[j], -1.0, 1.0)))
                if ang * min(a, c) < 2.0 * self.pv_radius_mm + 2.0:
                    raise InputError(f"Pulmonary veins {i} and {j} overlap.", field="pv_azimuth_deg")

    def _validate_box(self, root: AorticRootParameters) -> None:
        lo = self.box_margin_mm
        Lx, Ly, Lz = self.box_lengths_mm
        x, y = self.lv_axis_x_mm, self.lv_axis_y_mm
        Re = self.lv_epi_radius_mm
        if x - Re < lo or y - Re < lo or x + Re > Lx - lo or y + Re > Ly - lo:
            raise InputError("The ventricle leaves the box (with the margin).",
                             field="lv_equatorial_radius_mm")
        if self.lv_apex_z_mm < lo:
            raise InputError("The LV apex is below the box margin.", field="lv_apex_z_mm")
        ext = _la_extent(self)
        if (ext[0] < lo).any() or ext[1][0] > Lx - lo or ext[1][1] > Ly - lo or ext[1][2] > Lz - lo:
            raise InputError("The atrium leaves the box (with the margin).",
                             field="la_equatorial_semi_axis_mm")
        # aorta: centreline +- radius
        r_s = max(0.5 * self.stj_diameter_mm, 0.5 * self.aortic_diameter_mm + self.sinus_bulge_mm
                  + 0.5 * (self.stj_diameter_mm - self.aortic_diameter_mm))
        A = self.aortic_centre_mm
        top = self.base_z_mm + self.lvot_length_mm + self.sinus_height_mm + self.ascending_length_mm
        psi = math.radians(self.arch_azimuth_deg)
        d = np.array([math.cos(psi), math.sin(psi), 0.0])
        ang = math.radians(self.arch_angle_deg)
        R = self.arch_radius_mm
        a = np.linspace(0.0, ang, 91)
        arch = (A[None, :] + np.array([0.0, 0.0, top - A[2]]) + R * (1 - np.cos(a))[:, None] * d
                + R * np.sin(a)[:, None] * np.array([0.0, 0.0, 1.0]))
        t_end = math.cos(ang) * np.array([0.0, 0.0, 1.0]) + math.sin(ang) * d
        end = arch[-1] + self.descending_length_mm * t_end
        r = max(0.5 * self.stj_diameter_mm, 0.5 * self.descending_diameter_mm)
        pts = np.concatenate([arch, end[None]])
        if pts[:, 2].max() + r > Lz - lo:
            raise InputError("The aortic arch leaves the top of the box.", field="ascending_length_mm")
        if end[2] - r < lo:
            raise InputError("The descending aorta leaves the bottom of the box.",
                             field="descending_length_mm")
        if (pts[:, :2].min(axis=0) - r < lo).any() or pts[:, 0].max() + r > Lx - lo \
                or pts[:, 1].max() + r > Ly - lo or A[0] + r_s > Lx - lo:
            raise InputError("The aorta leaves the side of the box.", field="arch_radius_mm")


def _pv_direction(polar_deg: float, azimuth_deg: float) -> np.ndarray:
    """Inlet direction in the LA frame (e1 towards the aorta, e2 = +y, e3 the mitral axis)."""
    th, az = math.radians(polar_deg), math.radians(azimuth_deg)
    return np.array([math.sin(th) * math.cos(az), math.sin(th) * math.sin(az), math.cos(th)])


def _la_frame(p: LeftHeartParameters) -> np.ndarray:
    """Rows e1, e2, e3 (e3 the mitral axis)."""
    return np.stack([p.mitral_e1, np.array([0.0, 1.0, 0.0]), p.mitral_axis])


def _la_extent(p: LeftHeartParameters) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (mm) of the truncated LA spheroid (sampled)."""
    a, c, d = p.la_equatorial_semi_axis_mm, p.la_polar_semi_axis_mm, p.la_cut_depth_mm
    th = np.linspace(0.0, math.acos(-d / c), 60)
    ph = np.linspace(0.0, 2 * math.pi, 73)
    T, P = np.meshgrid(th, ph, indexing="ij")
    loc = np.stack([a * np.sin(T) * np.cos(P), a * np.sin(T) * np.sin(P), c * np.cos(T)], -1).reshape(-1, 3)
    x = p.la_centre_mm + loc @ _la_frame(p)
    return x.min(axis=0), x.max(axis=0)


# ---------------------------------------------------------------------------------------------------
# Result containers


@dataclass(frozen=True)
class Box:
    """The Eulerian box: origin and lengths (m), node counts, uniform spacing (m), free margin (m)."""

    origin_m: np.ndarray
    lengths_m: np.ndarray
    nodes: tuple[int, int, int]
    spacing_m: float
    margin_m: float


@dataclass(frozen=True)
class MitralLeaflet:
    """One mitral leaflet (``name`` "anterior" or "posterior"): mesh (m), ``annulus`` its annulus nodes
    by increasing annulus azimuth and ``ring_index`` the mitral-ring positions they sit on, ``clamped``
    (bool per node, the annulus, as :class:`Leaflet`), nodal thickness (m), face fibres
    (circumferential, along the annulus)."""

    name: str
    mesh: TriangleMesh
    annulus: np.ndarray
    ring_index: np.ndarray
    clamped: np.ndarray
    thickness_m: np.ndarray
    fibre: np.ndarray


@dataclass(frozen=True)
class PulmonaryInlets:
    """Four vein inlets: ring centroids (4, 3) m, unit normals into the atrium (4, 3), radius (m, in
    projection along the normal), and each hole's ring nodes in ``la_endocardium``."""

    centres_m: np.ndarray
    inward_normals: np.ndarray
    radius_m: float
    rings: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class Coupling:
    """Node sets joining the parts, each an ordered ring; sets of one ring correspond entry by entry
    and sit at the same positions.

    - ``lv_base_ring_myo`` / ``lv_base_ring_endo``: the LV endocardial base ring in ``myocardium`` and in
      ``lv_endocardium`` (where the base membrane meets the wall).
    - ``mitral_ring_lv`` / ``mitral_ring_la``: the mitral annulus in ``lv_endocardium`` and
      ``la_endocardium``; the leaflets' ``clamped`` nodes sit on ``mitral_ring_*[leaflet.ring_index]``.
    - ``aortic_ring_lv`` / ``aortic_ring_aorta``: the aortic inlet ring (LVOT collar) in
      ``lv_endocardium`` and ``aorta``.
    """

    lv_base_ring_myo: np.ndarray
    lv_base_ring_endo: np.ndarray
    mitral_ring_lv: np.ndarray
    mitral_ring_la: np.ndarray
    aortic_ring_lv: np.ndarray
    aortic_ring_aorta: np.ndarray


@dataclass(frozen=True)
class LeftHeart:
    """The assembled left heart (see the module docstring for frames, units and normals)."""

    params: LeftHeartParameters
    myocardium: SimplexMesh
    lv_endocardium: TriangleMesh
    lv_endocardium_myo: np.ndarray
    la_endocardium: TriangleMesh
    la_wall: SimplexMesh
    la_wall_thickness_m: float
    aorta: TriangleMesh
    aorta_centreline: AortaCentreline
    mitral_leaflets: tuple[MitralLeaflet, MitralLeaflet]
    aortic_leaflets: tuple[Leaflet, ...]
    pulmonary_inlets: PulmonaryInlets
    box: Box
    coupling: Coupling

    def lv_cavity_volume_ml(self) -> float:
        """LV cavity volume: ``lv_endocardium`` with the mitral and aortic orifices capped flat."""
        m = cap_holes(self.lv_endocardium, [self.coupling.mitral_ring_lv, self.coupling.aortic_ring_lv])
        return 1e6 * enclosed_volume(m.nodes, m.faces)

    def la_cavity_volume_ml(self) -> float:
        """LA cavity volume: ``la_endocardium`` with the mitral orifice and the veins capped flat."""
        m = cap_holes(self.la_endocardium, [self.coupling.mitral_ring_la, *self.pulmonary_inlets.rings])
        return 1e6 * enclosed_volume(m.nodes, m.faces)


def cap_holes(mesh: TriangleMesh, rings: list[np.ndarray]) -> TriangleMesh:
    """Close each boundary loop whose nodes are ``rings[k]`` with a fan from the ring's centroid,
    oriented like the mesh (each boundary edge a -> b gets the cap face b, a, centre)."""
    f = mesh.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = mesh.n_nodes
    key = e[:, 0] * n + e[:, 1]
    rev = e[:, 1] * n + e[:, 0]
    boundary = e[~np.isin(key, rev)]
    nodes = [mesh.nodes]
    faces = [f]
    k = n
    for ring in rings:
        inring = np.isin(boundary[:, 0], ring) & np.isin(boundary[:, 1], ring)
        be = boundary[inring]
        nodes.append(mesh.nodes[ring].mean(axis=0)[None])
        faces.append(np.stack([be[:, 1], be[:, 0], np.full(len(be), k)], axis=1))
        k += 1
    return TriangleMesh(np.concatenate(nodes), np.concatenate(faces))


# ---------------------------------------------------------------------------------------------------
# LV wall


def _lv_coords(p: LeftHeartParameters, s: np.ndarray, phi: np.ndarray, t: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (mm, box frame) and the (r, c, u) of the wall coordinates."""
    r = p.lv_equatorial_radius_mm + p.lv_wall_thickness_mm * t
    c = p.lv_long_semi_axis_mm + p.lv_apex_wall_thickness_mm * t
    u = s * np.arccos(-p.lv_base_height_mm / c)
    x = np.stack([r * np.sin(u) * np.cos(phi), r * np.sin(u) * np.sin(phi), -c * np.cos(u)], axis=-1)
    x = x + np.array([p.lv_axis_x_mm, p.lv_axis_y_mm, p.lv_equator_z_mm])
    return x, r, c, u


def lv_fibre(p: LeftHeartParameters, s: np.ndarray, phi: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rule-based fibre at wall coordinates: helix angle linear in ``t`` on the constant-t surface."""
    _, r, c, u = _lv_coords(p, s, phi, t)
    e_circ = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=-1)
    e_long = np.stack([r * np.cos(u) * np.cos(phi), r * np.cos(u) * np.sin(phi), c * np.sin(u)], axis=-1)
    e_long /= np.linalg.norm(e_long, axis=-1, keepdims=True)
    a = np.deg2rad(p.lv_helix_endo_deg + (p.lv_helix_epi_deg - p.lv_helix_endo_deg) * t)[..., None]
    return np.cos(a) * e_circ + np.sin(a) * e_long


def _zip_rings(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Triangles joining two closed rings of node indices (both starting at azimuth 0, increasing)."""
    na, nb = len(a), len(b)
    out = []
    i = j = 0
    while i < na or j < nb:
        if j >= nb or (i < na and (i + 1) / na <= (j + 1) / nb):
            out.append((a[i], a[(i + 1) % na], b[j % nb]))
            i += 1
        else:
            out.append((a[i % na], b[(j + 1) % nb], b[j]))
            j += 1
    return np.array(out, dtype=np.int64)


def _split_prisms(pr: np.ndarray) -> np.ndarray:
    """Prisms (M, 6) (bottom triangle, then the top nodes above them) -> 3 tets each, every quad face
    cut through its lowest global node index: neighbours agree, so the tets are conforming
    (Dompierre et al. 1999; the rule never gives a prism's impossible cyclic configuration)."""
    pr = pr.copy()
    top = pr.argmin(axis=1) >= 3
    pr[top] = pr[top][:, [3, 4, 5, 0, 1, 2]]
    r = pr[:, :3].argmin(axis=1)
    for k, perm in ((1, [1, 2, 0, 4, 5, 3]), (2, [2, 0, 1, 5, 3, 4])):
        pr[r == k] = pr[r == k][:, perm]
    v = [pr[:, i] for i in range(6)]
    d15 = np.minimum(v[1], v[5]) < np.minimum(v[2], v[4])
    t1 = np.where(d15[:, None], np.stack([v[0], v[1], v[2], v[5]], 1), np.stack([v[0], v[1], v[2], v[4]], 1))
    t2 = np.where(d15[:, None], np.stack([v[0], v[1], v[5], v[4]], 1), np.stack([v[0], v[4], v[2], v[5]], 1))
    t3 = np.stack([v[0], v[4], v[5], v[3]], 1)
    return np.concatenate([t1, t2, t3])


def _lv_wall(p: LeftHeartParameters, spacing_mm: float):
    """LV wall tets: a triangulated layer surface in (s, phi) (a pole node, then rings whose node
    count follows the circumference, the base ring with ``n_phi``), extruded through ``n_t`` layers
    of prisms split into tets."""
    from solver.electrophysiology.meshes import SimplexMesh

    h = spacing_mm
    n_t = max(1, int(math.ceil(p.lv_wall_thickness_mm / h)))
    r_mid = p.lv_equatorial_radius_mm + 0.5 * p.lv_wall_thickness_mm
    n_phi = max(12, int(math.ceil(2 * math.pi * r_mid / h)))
    ss = np.linspace(0.0, 1.0, 400)
    xm, _, _, _ = _lv_coords(p, ss, np.zeros_like(ss), np.full_like(ss, 0.5))
    arc = float(np.linalg.norm(np.diff(xm, axis=0), axis=1).sum())
    n_s = max(4, int(math.ceil(arc / h)))
    s = np.linspace(0.0, 1.0, n_s + 1)
    xr, _, _, _ = _lv_coords(p, s, np.zeros_like(s), np.full_like(s, 0.5))
    rho = np.hypot(xr[:, 0] - p.lv_axis_x_mm, xr[:, 1] - p.lv_axis_y_mm)
    counts = np.clip(np.ceil(2 * np.pi * rho / h).astype(int), 6, n_phi)
    counts[-1] = n_phi
    # layer surface: node 0 the apex, then ring by ring
    s_surf, p_surf, rings = [np.zeros(1)], [np.zeros(1)], []
    start = 1
    for i in range(1, n_s + 1):
        n = int(counts[i])
        s_surf.append(np.full(n, s[i]))
        p_surf.append(2.0 * np.pi * np.arange(n) / n)
        rings.append(start + np.arange(n))
        start += n
    tris = [np.stack([np.zeros(len(rings[0]), np.int64), rings[0], np.roll(rings[0], -1)], axis=1)]
    tris += [_zip_rings(rings[i], rings[i + 1]) for i in range(n_s - 1)]
    tri = np.concatenate(tris)
    S1, P1 = np.concatenate(s_surf), np.concatenate(p_surf)
    t = np.linspace(0.0, 1.0, n_t + 1)
    Sn = np.repeat(S1, n_t + 1)
    Pn = np.repeat(P1, n_t + 1)
    Tn = np.tile(t, len(S1))
    pts, _, _, _ = _lv_coords(p, Sn, Pn, Tn)
    k = np.arange(n_t)
    bottom = (tri[:, None, :] * (n_t + 1) + k[None, :, None]).reshape(-1, 3)
    cells = _split_prisms(np.concatenate([bottom, bottom + 1], axis=1))
    x = pts[cells]
    vol = np.einsum("ij,ij->i", x[:, 1] - x[:, 0], np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]))
    neg = vol < 0
    cells[neg] = cells[neg][:, [0, 2, 1, 3]]
    # cell coordinates for the fibres: mean s and t, the centroid's azimuth about the LV axis
    sc = Sn[cells].mean(axis=1)
    tc = Tn[cells].mean(axis=1)
    cen = pts[cells].mean(axis=1)
    pc = np.arctan2(cen[:, 1] - p.lv_axis_y_mm, cen[:, 0] - p.lv_axis_x_mm)
    fib = lv_fibre(p, sc, pc, tc)
    fib /= np.linalg.norm(fib, axis=1, keepdims=True)
    myo = SimplexMesh(pts, cells.astype(np.int64), fib,
                      {"transmural": Tn.copy(), "s": Sn.copy(), "phi": Pn.copy()})
    # endocardial boundary faces (t = 0), oriented out of the cavity (into the wall)
    faces = np.concatenate([cells[:, [1, 2, 3]], cells[:, [0, 3, 2]], cells[:, [0, 1, 3]],
                            cells[:, [0, 2, 1]]])
    endo = (Tn[faces] == 0.0).all(axis=1)
    fe = faces[endo]  # tet-outward = into the cavity; flip below
    fe = fe[:, [0, 2, 1]]
    base_ring = rings[-1] * (n_t + 1)
    return myo, fe, base_ring


# ---------------------------------------------------------------------------------------------------
# base membrane (LV base ring -> mitral and aortic annuli)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _base_membrane(p: LeftHeartParameters, outer: np.ndarray, mitral: np.ndarray, aortic: np.ndarray,
                   h: float) -> tuple[np.ndarray, np.ndarray]:
    """Interior nodes (mm) and faces over [outer, mitral, aortic, interior] numbering, oriented +z."""
    from scipy.spatial import Delaunay

    zb = p.base_z_mm
    c0 = np.array([p.lv_axis_x_mm, p.lv_axis_y_mm])
    R_b = p.lv_base_radius_mm
    M = p.mitral_centre_mm
    r_m = 0.5 * p.mitral_diameter_mm
    cb = math.cos(math.radians(p.mitral_aortic_angle_deg))
    shift, r_a = (1e3 * v for v in p.root_parameters().lvot_inlet_m())  # the hole: the LVOT's inlet
    A = p.aortic_centre_mm[:2] + np.array([shift, 0.0])
    rings = np.concatenate([outer[:, :2], mitral[:, :2], aortic[:, :2]])
    # hexagonal lattice inside the base disc, away from the rings and outside the holes
    ny = int(math.ceil(2 * R_b / (h * math.sqrt(3) / 2))) + 2
    nx = int(math.ceil(2 * R_b / h)) + 2
    J, I = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    X = c0[0] - R_b - h + (I + 0.5 * (J % 2)) * h
    Y = c0[1] - R_b - h + J * h * math.sqrt(3) / 2
    q = np.stack([X.ravel(), Y.ravel()], axis=1)
    rho = np.hypot((q[:, 0] - M[0]) / (r_m * cb), (q[:, 1] - M[1]) / r_m)
    inside = (np.hypot(*(q - c0).T) < R_b) & (rho > 1.0) & (np.hypot(*(q - A).T) > r_a)
    q = q[inside]
    dmin = np.full(len(q), np.inf)
    for k in range(0, len(rings), 256):
        dd = np.linalg.norm(q[:, None, :] - rings[None, k:k + 256], axis=2).min(axis=1)
        dmin = np.minimum(dmin, dd)
    q = q[dmin > 0.75 * h]
    allp = np.concatenate([rings, q])
    tri = Delaunay(allp).simplices.astype(np.int64)
    cen = allp[tri].mean(axis=1)
    rho_c = np.hypot((cen[:, 0] - M[0]) / (r_m * cb), (cen[:, 1] - M[1]) / r_m)
    tri = tri[(rho_c > 1.0) & (np.hypot(*(cen - A).T) > r_a)]
    x = allp[tri]
    e1, e2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    tri[area < 0] = tri[area < 0][:, [0, 2, 1]]
    # lift the interior nodes towards the tilted mitral annulus: weight 1 on the annulus, 0 on the
    # LV base ring and within the sinus bulge's reach of the aortic ring (kept flat there, so the
    # membrane passes under the Valsalva sinuses), blended by the distances to them
    n_m = p.mitral_axis
    rel = q - M[:2]
    g = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    ell = np.stack([r_m * cb * np.cos(g), r_m * np.sin(g)], axis=1)
    d_m = np.full(len(q), np.inf)
    for k in range(0, len(ell), 120):
        d_m = np.minimum(d_m, np.linalg.norm(rel[:, None, :] - ell[None, k:k + 120], axis=2).min(axis=1))
    bulge = p.sinus_bulge_mm + 0.5 * max(p.stj_diameter_mm - p.aortic_diameter_mm, 0.0) + 0.5 * h
    d_o = np.minimum(R_b - np.hypot(*(q - c0).T),
                     np.maximum(np.hypot(*(q - A).T) - r_a - bulge, 0.0))
    wgt = 1.0 - _smoothstep(d_m / np.maximum(d_m + d_o, 1e-12))
    plane = M[2] - (n_m[0] * rel[:, 0] + n_m[1] * rel[:, 1]) / n_m[2]
    z = zb + wgt * np.maximum(plane - zb, 0.0)
    interior = np.concatenate([q, z[:, None]], axis=1)
    return interior, tri


# ---------------------------------------------------------------------------------------------------
# mitral annulus and leaflets


def _tangent_fibres(mesh: TriangleMesh, nodal: np.ndarray) -> np.ndarray:
    """Face fibres: the mean of a nodal direction field, projected on each face's plane, unit."""
    _, n, _ = face_geometry(mesh.nodes, mesh.faces)
    f = nodal[mesh.faces].mean(axis=1)
    f -= np.einsum("ij,ij->i", f, n)[:, None] * n
    return f / np.linalg.norm(f, axis=1, keepdims=True)


def _mitral_ring(p: LeftHeartParameters, h: float) -> tuple[np.ndarray, np.ndarray]:
    r_m = 0.5 * p.mitral_diameter_mm
    n = max(12, int(math.ceil(2 * math.pi * r_m / h)))
    phi = 2.0 * np.pi * np.arange(n) / n
    e1, e2 = p.mitral_e1, np.array([0.0, 1.0, 0.0])
    pts = p.mitral_centre_mm + r_m * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    return pts, phi


def _mitral_leaflets(p: LeftHeartParameters, ring: np.ndarray, phi: np.ndarray, h: float
                     ) -> tuple[MitralLeaflet, MitralLeaflet]:
    n = len(phi)
    half = int(round(0.5 * math.radians(p.mitral_anterior_arc_deg) / (2 * math.pi) * n))
    half = min(max(half, 2), n // 2 - 2)
    e1, e2, n_m = p.mitral_e1, np.array([0.0, 1.0, 0.0]), p.mitral_axis
    th = math.radians(p.mitral_leaflet_angle_deg)
    out = []
    for name, idx, Lmax in (("anterior", np.arange(-half, half + 1) % n, p.mitral_anterior_length_mm),
                            ("posterior", np.arange(half, n - half + 1) % n, p.mitral_posterior_length_mm)):
        ph = phi[idx].copy()
        ph = np.unwrap(ph)
        xi = (ph - ph[0]) / (ph[-1] - ph[0])
        L = p.mitral_commissure_length_mm + (Lmax - p.mitral_commissure_length_mm) * np.sin(np.pi * xi)
        n_v = max(3, int(math.ceil(max(p.mitral_anterior_length_mm, p.mitral_posterior_length_mm) / h)) + 1)
        v = np.linspace(0.0, 1.0, n_v)
        er = np.cos(ph)[:, None] * e1 + np.sin(ph)[:, None] * e2
        d = -math.cos(th) * n_m[None, :] - math.sin(th) * er
        pts = ring[idx][:, None, :] + (v[None, :, None] * L[:, None, None]) * d[:, None, :]
        mesh = grid_surface(1e-3 * pts)
        clamped = np.arange(len(idx)) * n_v
        fib = _tangent_fibres(mesh, np.gradient(pts, axis=0).reshape(-1, 3))
        thick = np.full(mesh.n_nodes, 1e-3 * p.mitral_leaflet_thickness_mm)
        mask = np.zeros(mesh.n_nodes, dtype=bool)
        mask[clamped] = True
        out.append(MitralLeaflet(name, mesh, clamped.astype(np.int64), idx.astype(np.int64), mask, thick,
                                 fib))
    return out[0], out[1]


# ---------------------------------------------------------------------------------------------------
# left atrium


def _la_surface(p: LeftHeartParameters, mitral: np.ndarray, h: float):
    """Nodes (mm), faces (outward), mitral-ring node indices, vein rings, vein centres and normals."""
    from scipy.spatial import ConvexHull

    a, c, dcut = p.la_equatorial_semi_axis_mm, p.la_polar_semi_axis_mm, p.la_cut_depth_mm
    C = p.la_centre_mm
    Fr = _la_frame(p)
    to_loc = lambda x: (x - C) @ Fr.T  # noqa: E731
    to_box = lambda y: C + y @ Fr  # noqa: E731
    scale = np.array([a, a, c])

    def normal(y):
        g = y / scale ** 2
        return g / np.linalg.norm(g, axis=-1, keepdims=True)

    def project(y0, dirn):
        """Points y0 + lam dirn on the spheroid, lam nearest 0."""
        A = ((dirn / scale) ** 2).sum(axis=-1)
        B = 2 * ((y0 * dirn) / scale ** 2).sum(axis=-1)
        Cq = ((y0 / scale) ** 2).sum(axis=-1) - 1.0
        sq = np.sqrt(np.maximum(B * B - 4 * A * Cq, 0.0))
        l1, l2 = (-B + sq) / (2 * A), (-B - sq) / (2 * A)
        lam = np.where(np.abs(l1) < np.abs(l2), l1, l2)
        return y0 + lam[..., None] * dirn

    # vein rings: circles of pv_radius about the outward normal line at the inlet point
    rings_loc, centres, normals = [], [], []
    r_pv = p.pv_radius_mm
    n_pv = max(8, int(math.ceil(2 * math.pi * r_pv / h)))
    g = 2 * np.pi * np.arange(n_pv) / n_pv
    for th, az in zip(p.pv_polar_deg, p.pv_azimuth_deg, strict=True):
        q = _pv_direction(th, az)
        P0 = q / np.linalg.norm(q / scale)  # the spheroid point along direction q
        N0 = normal(P0)
        u = np.cross(N0, [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        v = np.cross(N0, u)
        y0 = P0 + r_pv * (np.cos(g)[:, None] * u + np.sin(g)[:, None] * v)
        rl = project(y0, np.tile(N0, (n_pv, 1)))
        rings_loc.append((rl, P0, N0))
        centres.append(to_box(rl.mean(axis=0)))
        normals.append(-(N0 @ Fr))
    # surface points on latitude rings (theta from the top pole down to the cut)
    th_cut = math.acos(-dcut / c)
    arc_t = np.linspace(0.0, th_cut, 400)
    seg = np.hypot(np.diff(a * np.sin(arc_t)), np.diff(c * np.cos(arc_t)))
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n_lat = max(3, int(math.ceil(cum[-1] / h)))
    pts = [np.array([[0.0, 0.0, c]])]
    for k in range(1, n_lat):
        tk = float(np.interp(k * cum[-1] / n_lat, cum, arc_t))
        nk = max(6, int(math.ceil(2 * math.pi * a * math.sin(tk) / h)))
        pk = 2 * np.pi * (np.arange(nk) + 0.5 * (k % 2)) / nk
        pts.append(np.stack([a * math.sin(tk) * np.cos(pk), a * math.sin(tk) * np.sin(pk),
                             np.full(nk, c * math.cos(tk))], axis=1))
    surf = np.concatenate(pts)
    mit_loc = to_loc(mitral)
    keep = np.ones(len(surf), bool)
    for rl, P0, N0 in rings_loc:
        rel = surf - P0
        radial = np.linalg.norm(rel - (rel @ N0)[:, None] * N0, axis=1)
        keep &= ~((radial < r_pv) & (surf @ N0 > 0))
        keep &= np.linalg.norm(surf[:, None] - rl[None], axis=2).min(axis=1) > 0.75 * h
    keep &= np.linalg.norm(surf[:, None] - mit_loc[None], axis=2).min(axis=1) > 0.75 * h
    keep &= surf[:, 2] > -dcut + 0.3 * h
    surf = surf[keep]
    ring_blocks = [mit_loc] + [rl for rl, _, _ in rings_loc]
    loc = np.concatenate(ring_blocks + [surf])
    hull = ConvexHull(loc)
    f = hull.simplices.astype(np.int64)
    # orient outward using the hull's facet normals
    x = loc[f]
    nrm = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    flip = np.einsum("ij,ij->i", nrm, hull.equations[:, :3]) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    # drop the faces spanning a hole (all three nodes on one ring)
    starts = np.cumsum([0] + [len(b) for b in ring_blocks])
    label = np.full(len(loc), -1)
    for k in range(len(ring_blocks)):
        label[starts[k]:starts[k + 1]] = k
    lab = label[f]
    hole = (lab[:, 0] >= 0) & (lab[:, 0] == lab[:, 1]) & (lab[:, 1] == lab[:, 2])
    f = f[~hole]
    rings = tuple(np.arange(starts[k], starts[k + 1], dtype=np.int64) for k in range(len(ring_blocks)))
    nodes = to_box(loc)
    nloc = normal(loc)
    # fibres: circumferential about the LA axis on the surface (a rule; y where that is undefined)
    axis = np.array([0.0, 0.0, 1.0])
    fc = np.cross(axis, nloc)
    bad = np.linalg.norm(fc, axis=1) < 1e-6
    fc[bad] = np.cross(np.array([0.0, 1.0, 0.0]), nloc[bad])
    fc /= np.linalg.norm(fc, axis=1, keepdims=True)
    fib = _tangent_fibres(TriangleMesh(nodes, f), fc @ Fr)
    return nodes, f, rings, np.array(centres), np.array(normals), fib


# ---------------------------------------------------------------------------------------------------


def _check_clearances(p: LeftHeartParameters, la_nodes_mm: np.ndarray, aorta: TriangleMesh,
                      cl: AortaCentreline, n_phi: int) -> None:
    """Parameters can pass their own checks and still make parts collide: the atrium with the aortic
    root or arch, the descending aorta with the ventricle. Raise InputError if they do."""
    grid = 1e3 * aorta.nodes.reshape(n_phi, -1, 3)
    c = 1e3 * cl.points
    rmax = np.linalg.norm(grid - c[None], axis=2).max(axis=0)
    gap = np.full(len(la_nodes_mm), np.inf)
    seg = np.full(len(la_nodes_mm), -1)
    for k in range(0, len(c), 64):
        d = np.linalg.norm(la_nodes_mm[:, None] - c[None, k:k + 64], axis=2) - rmax[None, k:k + 64]
        j = d.argmin(axis=1)
        better = d[np.arange(len(d)), j] < gap
        gap[better] = d[np.arange(len(d)), j][better]
        seg[better] = cl.segment[k + j[better]]
    if gap.min() < 0.0:
        where = "root" if seg[gap.argmin()] == 0 else "arch"
        raise InputError(f"The atrium collides with the aortic {where}.",
                         field="mitral_aortic_angle_deg" if where == "root" else "arch_azimuth_deg")
    x = grid.reshape(-1, 3) - np.array([p.lv_axis_x_mm, p.lv_axis_y_mm, p.lv_equator_z_mm])
    below = x[:, 2] < p.lv_base_height_mm
    level = ((x[below, 0] ** 2 + x[below, 1] ** 2) / p.lv_epi_radius_mm ** 2
             + (x[below, 2] / p.lv_epi_long_mm) ** 2)
    if below.any() and level.min() <= 1.0:
        raise InputError("The descending aorta collides with the ventricle.", field="arch_azimuth_deg")


def left_heart(params: LeftHeartParameters | None = None, spacing_mm: float = 2.0,
               stenosis: Stenosis | None = None, thickness_ratio: float = 1.0) -> LeftHeart:
    """Build the left heart with Lagrangian edges of about ``spacing_mm``; ``stenosis`` and
    ``thickness_ratio`` go to :func:`aortic_leaflets` (the paper's frozen calcified band, graded
    thickness). Raises :class:`InputError` for parameters whose parts collide (atrium with the aortic
    root or arch, descending aorta with the ventricle; checked on the nodes)."""
    from solver.electrophysiology.meshes import SimplexMesh

    p = params or LeftHeartParameters()
    if not (isinstance(spacing_mm, int | float) and math.isfinite(spacing_mm) and 0.2 <= spacing_mm <= 8.0):
        raise InputError("spacing_mm must be in [0.2, 8].", field="spacing_mm")
    h = float(spacing_mm)
    myo, endo_faces, base_ring = _lv_wall(p, h)
    # aorta first: its inlet ring is the aortic hole of the base membrane
    root = p.root_parameters()
    aorta, _, centreline, aortic_in = aorta_mesh(
        root, 1e-3 * p.aortic_centre_mm, p.arch_radius_mm, p.arch_angle_deg, p.arch_azimuth_deg,
        p.descending_length_mm, p.descending_diameter_mm, h)
    aortic_ring = 1e3 * aorta.nodes[aortic_in]
    mitral, mphi = _mitral_ring(p, h)
    outer = myo.points[base_ring]
    interior, tri = _base_membrane(p, outer, mitral, aortic_ring, h)
    # lv_endocardium numbering: endocardial myocardium nodes, then mitral ring, aortic ring, interior
    endo_nodes = np.unique(endo_faces)
    g = np.full(myo.n_nodes, -1, dtype=np.int64)
    g[endo_nodes] = np.arange(len(endo_nodes))
    n_e, n_m, n_a = len(endo_nodes), len(mitral), len(aortic_ring)
    mitral_idx = n_e + np.arange(n_m)
    aortic_idx = n_e + n_m + np.arange(n_a)
    memb_map = np.concatenate([g[base_ring], mitral_idx, aortic_idx,
                               n_e + n_m + n_a + np.arange(len(interior))])
    nodes_mm = np.concatenate([myo.points[endo_nodes], mitral, aortic_ring, interior])
    faces = np.concatenate([g[endo_faces], memb_map[tri]])
    lv_endo = TriangleMesh(1e-3 * nodes_mm, faces)
    lv_endo_myo = np.concatenate([endo_nodes, np.full(len(nodes_mm) - n_e, -1, dtype=np.int64)])
    # left atrium
    la_nodes, la_faces, la_rings, pv_c, pv_n, la_fib = _la_surface(p, mitral, h)
    la_endo = TriangleMesh(1e-3 * la_nodes, la_faces)
    la_wall = SimplexMesh(la_nodes, la_faces, la_fib)
    inlets = PulmonaryInlets(1e-3 * pv_c, pv_n, 1e-3 * p.pv_radius_mm, la_rings[1:])
    leaflets = _mitral_leaflets(p, mitral, mphi, h)
    # aortic cusps at the annulus (root frame z = 0)
    ann = 1e-3 * (p.aortic_centre_mm + np.array([0.0, 0.0, p.lvot_length_mm]))
    lp = LeafletParameters(thickness_mm=p.aortic_leaflet_thickness_mm, thickness_ratio=thickness_ratio)
    arc = 2 * math.pi * 0.5 * p.aortic_diameter_mm / 3
    cusps = aortic_leaflets(root, lp, stenosis, n_s=max(9, int(math.ceil(arc / h)) + 1),
                            n_t=max(5, int(math.ceil(0.6 * p.aortic_diameter_mm / h)) + 1))
    cusps = [replace(cp, mesh=cp.mesh.with_nodes(cp.mesh.nodes + ann)) for cp in cusps]
    _check_clearances(p, la_nodes, aorta, centreline, len(aortic_in))
    Lx, Ly, Lz = p.box_lengths_mm
    box = Box(np.zeros(3), 1e-3 * np.array([Lx, Ly, Lz]), (p.box_nodes_xy, p.box_nodes_xy, p.box_nodes_z),
              1e-3 * p.box_spacing_mm, 1e-3 * p.box_margin_mm)
    coupling = Coupling(base_ring.astype(np.int64), g[base_ring], mitral_idx, la_rings[0], aortic_idx,
                        aortic_in)
    return LeftHeart(p, myo, lv_endo, lv_endo_myo, la_endo, la_wall, 1e-3 * p.la_wall_thickness_mm, aorta,
                     centreline, leaflets, tuple(cusps), inlets, box, coupling)
