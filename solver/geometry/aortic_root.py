"""Parametric aortic root: LVOT tube, three Valsalva sinuses, ascending aorta as a tube.

Axis along +z (flow direction in systole), centred on the z axis, ``z = 0`` at the annulus (the
lowest point of the leaflet attachment). Lengths in the parameters are mm; meshes are in metres.

Wall radius (``phi`` the azimuth, cusp centres at 30, 150, 270 deg, commissures at 90, 210, 330)::

    z < 0          r = the circle of radius R + f g, centre -f g on x, g = 1 - cos(pi/2 (-z/L))   (LVOT)
    0 <= z <= Hs   r = R + (R_stj - R) z/Hs + b sin(pi z/Hs) (1 + cos 3(phi - 30 deg)) / 2
    z > Hs         r = R_stj                                          (ascending aorta)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.errors import InputError
from solver.structure.mesh import TriangleMesh, grid_surface

#: Azimuths of the cusp centres (rad); commissures sit 60 deg either side.
CUSP_CENTRES_RAD = (math.radians(30.0), math.radians(150.0), math.radians(270.0))


@dataclass(frozen=True)
class AorticRootParameters:
    """Dimensions of the root (mm). Defaults: the paper's 20 mm annulus and adult proportions
    (sinus height about 0.9 D, sinus bulge giving a sinus diameter about 1.4 D, commissures at 0.7 D)."""

    annulus_diameter_mm: float = 20.0
    stj_diameter_mm: float = 22.0
    sinus_height_mm: float = 18.0
    sinus_bulge_mm: float = 4.0
    commissure_height_mm: float = 14.0
    lvot_length_mm: float = 10.0
    ascending_length_mm: float = 40.0
    #: how much wider (radius, mm) the LVOT is at its inlet (z = -lvot_length) than at the annulus: a
    #: funnel, tangent to the annulus' tube, that takes the flow in without the sharp edge of a hole in
    #: a plate (whose jet contracts to about 0.6 of the hole past it). Eccentric: its rings stay
    #: tangent to the annulus' cylinder at azimuth 0 (+x, where the LV wall runs on into the LVOT) and
    #: flare by twice this at 180 deg (-x, the aorto-mitral side)
    lvot_flare_mm: float = 0.0

    def __post_init__(self) -> None:
        for name in ("annulus_diameter_mm", "stj_diameter_mm", "sinus_height_mm", "commissure_height_mm",
                     "lvot_length_mm", "ascending_length_mm"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"{name} must be a positive number.", field=name)
        for name in ("sinus_bulge_mm", "lvot_flare_mm"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"{name} must be >= 0.", field=name)
        if self.commissure_height_mm >= self.sinus_height_mm:
            raise InputError("The commissures must lie below the sinotubular junction.",
                             field="commissure_height_mm")

    @property
    def annulus_radius_m(self) -> float:
        return 0.5e-3 * self.annulus_diameter_mm

    @property
    def annulus_area_m2(self) -> float:
        return math.pi * self.annulus_radius_m ** 2

    def wall_radius_m(self, phi: np.ndarray | float, z_m: np.ndarray | float) -> np.ndarray:
        """Wall radius (m) at azimuth ``phi`` (rad) and height ``z_m`` (m), broadcasting."""
        R = self.annulus_radius_m
        Rs = 0.5e-3 * self.stj_diameter_mm
        Hs = 1e-3 * self.sinus_height_mm
        b = 1e-3 * self.sinus_bulge_mm
        z = np.asarray(z_m, dtype=float)
        zeta = np.clip(z / Hs, 0.0, 1.0)
        lobe = 0.5 * (1.0 + np.cos(3.0 * (np.asarray(phi) - CUSP_CENTRES_RAD[0])))
        r = R + (Rs - R) * zeta + b * np.sin(np.pi * zeta) * lobe
        if self.lvot_flare_mm > 0.0:  # the LVOT's ring through z: a circle of radius R + c centred at -c x
            depth = np.clip(-z / (1e-3 * self.lvot_length_mm), 0.0, 1.0)
            c = 1e-3 * self.lvot_flare_mm * (1.0 - np.cos(0.5 * np.pi * depth))
            sin_phi, cos_phi = np.sin(phi), np.cos(phi)
            r = r + (-c * cos_phi + np.sqrt((R + c) ** 2 - (c * sin_phi) ** 2) - R)
        return r

    def lvot_inlet_m(self) -> tuple[float, float]:
        """The LVOT's inlet circle (z = -lvot_length): its centre's shift along x (m, <= 0) and radius."""
        f = 1e-3 * self.lvot_flare_mm
        return -f, self.annulus_radius_m + f

    def z_range_m(self) -> tuple[float, float]:
        return -1e-3 * self.lvot_length_mm, 1e-3 * (self.sinus_height_mm + self.ascending_length_mm)


def aortic_root_mesh(params: AorticRootParameters, spacing_mm: float = 1.0) -> TriangleMesh:
    """Triangulated root wall (a tube, open at both ends) with edges of about ``spacing_mm``."""
    if not spacing_mm > 0.0:
        raise InputError("spacing_mm must be > 0.", field="spacing_mm")
    z0, z1 = params.z_range_m()
    r_max = float(params.wall_radius_m(np.array(CUSP_CENTRES_RAD[0]), 0.5e-3 * params.sinus_height_mm))
    n_phi = max(12, int(math.ceil(2 * math.pi * r_max / (1e-3 * spacing_mm))))
    n_z = max(3, int(math.ceil((z1 - z0) / (1e-3 * spacing_mm))) + 1)
    # make sure z = 0 and z = Hs are grid lines (the kinks of the radius profile)
    hs = 1e-3 * params.sinus_height_mm
    pieces = [(z0, 0.0), (0.0, hs), (hs, z1)]
    zs = [np.linspace(a, b, max(2, int(round((b - a) / (z1 - z0) * (n_z - 1))) + 1)) for a, b in pieces]
    if params.lvot_flare_mm > 0.0:  # the flared LVOT's rings evenly spaced along its profile, not in z
        zf = np.linspace(z0, 0.0, 257)
        rf = params.wall_radius_m(np.pi, zf)  # the most flared azimuth
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(zf), np.diff(rf)))])
        n = max(2, int(math.ceil(arc[-1] / (1e-3 * spacing_mm))) + 1)
        zs[0] = np.interp(np.linspace(0.0, arc[-1], n), arc, zf)
    z = np.concatenate([zs[0], zs[1][1:], zs[2][1:]])
    phi = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    P, Z = np.meshgrid(phi, z, indexing="ij")
    r = params.wall_radius_m(P, Z)
    pts = np.stack([r * np.cos(P), r * np.sin(P), Z], axis=-1)
    return grid_surface(pts, periodic_u=True)
