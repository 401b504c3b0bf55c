"""What the valve-in-root scenes share: the root and cusp geometry on the grid, the box, the exterior
forcing, the lumped loop around the domain and the pressure probes.

Used by :mod:`solver.coupling.valve_in_root` (kinematic and reduced-order FSI cusps) and
:mod:`solver.coupling.network_valve` (spring-network cusps), so both scenes run the same domain and
measure at the same places. Set-up and units: the module docstring of ``valve_in_root``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from solver.case import Case
from solver.fluid import FluidSolver, Substep
from solver.geometry import (
    AorticRootParameters,
    LeafletParameters,
    Stenosis,
    aortic_leaflets,
    aortic_root_mesh,
)
from solver.geometry.leaflets import Leaflet
from solver.grid import Box, Inflow, Open, Wall
from solver.structure.mesh import TriangleMesh


def root_parameters(resolution_mm: float) -> AorticRootParameters:
    """The paper's root with a short LVOT and ascending aorta (the probes sit inside them), so that
    the box stays small."""
    return AorticRootParameters(lvot_length_mm=max(8.0, 3 * resolution_mm),
                                ascending_length_mm=max(12.0, 5 * resolution_mm))


@dataclass
class RootScene:
    """The root, the three cusps (``n_s x n_t`` nodes each, closed) and the box around them."""

    h: float                     # grid spacing (m)
    root: AorticRootParameters
    leaflet_parameters: LeafletParameters
    leaflets: list[Leaflet]
    n_s: int
    n_t: int
    root_mesh: TriangleMesh
    z0: float                    # the root's z range (m); z = 0 at the annulus
    z1: float
    annulus_radius_m: float
    box: Box


def build_root_scene(case: Case, resolution_mm: float, marker_cells: float,
                     coaptation_gap_mm: float | None = None) -> RootScene:
    """Geometry and box of a valve-in-root run: cusp nodes every ``marker_cells`` cells, the root's
    wall every 0.8 cells, the calcified band from the case's blocked fraction; x, y in [-W, W]
    (W the largest wall radius plus a cell, rounded up to whole cells), z over the root's length;
    z- an inflow face (its velocity set by the caller), z+ open, x and y resting walls."""
    h = 1e-3 * float(resolution_mm)
    root = root_parameters(resolution_mm)
    lp = (LeafletParameters() if coaptation_gap_mm is None
          else LeafletParameters(coaptation_gap_mm=float(coaptation_gap_mm)))
    n_s = max(9, int(math.ceil(20e-3 / (marker_cells * h))) + 1)
    n_t = max(6, int(math.ceil(12e-3 / (marker_cells * h))) + 1)
    leaflets = aortic_leaflets(root, lp, Stenosis(blocked_fraction=case.resolved_blocked_fraction),
                               n_s=n_s, n_t=n_t)
    root_mesh = aortic_root_mesh(root, spacing_mm=0.8 * resolution_mm)
    z0, z1 = root.z_range_m()
    r_max = float(np.hypot(root_mesh.nodes[:, 0], root_mesh.nodes[:, 1]).max())
    nxy = int(math.ceil((r_max + h) / h))
    W = nxy * h
    nz = int(math.ceil((z1 - z0) / h))
    # the root tube spans [z0, z1] inside the box [z0, z0 + nz h]
    box = Box((2 * nxy, 2 * nxy, nz), (2 * W, 2 * W, nz * h),
              {"z-": Inflow(normal_velocity=0.0), "z+": Open(), "x": Wall(), "y": Wall()},
              origin=(-W, -W, z0))
    return RootScene(h, root, lp, leaflets, n_s, n_t, root_mesh, z0, z1, root.annulus_radius_m, box)


def inflow_mask(scene: RootScene, fluid: FluidSolver) -> np.ndarray:
    """1 on the z- face's points inside the LVOT (r < R - h/2), else 0: the plug profile's support."""
    X, Y = fluid.face_velocity("z-").coordinates(2)
    return (np.hypot(X, Y) < scene.annulus_radius_m - 0.5 * scene.h).astype(float)


def inside_root(scene: RootScene) -> np.ndarray:
    """Cell centres inside the root's wall (boolean, the box's cells)."""
    box, root = scene.box, scene.root
    XC, YC, ZC = np.moveaxis(box.cell_centre_points(), -1, 0)
    return np.hypot(XC, YC) < root.wall_radius_m(np.arctan2(YC, XC), np.clip(ZC, scene.z0, scene.z1))


def lumped_loop(case: Case, scene: RootScene, t_start: float, zeroD: Any = None):
    """The LV elastance + LVOT inertance + Windkessel loop around the root's lumen
    (:class:`solver.coupling.lumped.SystolicLoop`), started at ``t_start``."""
    from solver.coupling.lumped import SystolicLoop, domain_inertance_from_cells
    return SystolicLoop.from_case(case, t_start, zeroD=zeroD,
                                  domain_inertance=domain_inertance_from_cells(inside_root(scene),
                                                                               scene.box.spacing))


def exterior_forcing(scene: RootScene):
    """Direct forcing ``u = 0`` on the staggered points more than one cell outside the root's wall:
    the fluid there is not part of the scene, and without it the diffuse IB wall leaked the LV
    pressure into a bypass around the valve. Register it before the IB (``u* = 0`` there exactly)."""
    box, root = scene.box, scene.root
    outside = []
    for name in "uvw":
        Xp, Yp, Zp = np.meshgrid(*(box.padded_coordinates(name, a) for a in range(3)), indexing="ij")
        r_wall = root.wall_radius_m(np.arctan2(Yp, Xp), np.clip(Zp, scene.z0, scene.z1))
        outside.append(np.hypot(Xp, Yp) > r_wall + scene.h)

    def exterior(stage: Substep) -> None:
        for m, u, f in zip(outside, (stage.u, stage.v, stage.w), (stage.fx, stage.fy, stage.fz), strict=True):
            f[m] = -u[m] / stage.dt_substep_s

    return exterior


@dataclass
class Probes:
    """Where both scenes measure: the jet region (cell centres with r < R and 0 <= z <= z_STJ) and
    the pressure probes on the axis (LV: mid-LVOT; aorta: STJ + a third of the ascending part)."""

    jet_region: np.ndarray
    p_lv_at: np.ndarray
    p_ao_at: np.ndarray
    z_stj: float


def probes(scene: RootScene) -> Probes:
    box = scene.box
    XC, YC, ZC = np.moveaxis(box.cell_centre_points(), -1, 0)
    z_stj = 1e-3 * scene.root.sinus_height_mm
    jet_region = (np.hypot(XC, YC) < scene.annulus_radius_m) & (ZC >= 0.0) & (ZC <= z_stj)
    return Probes(jet_region, np.array([0.0, 0.0, 0.5 * scene.z0]),
                  np.array([0.0, 0.0, z_stj + (scene.z1 - z_stj) / 3.0]), z_stj)


def trilinear_centres(p: np.ndarray, box: Box, point: np.ndarray) -> float:
    """Trilinear interpolation of a padded cell-centred field (centre of padded index i at
    origin + (i - 1/2) h)."""
    h = np.asarray(box.spacing)
    g = (point - np.asarray(box.origin)) / h + 0.5
    i0 = np.clip(np.floor(g).astype(int), 0, np.asarray(p.shape) - 2)
    f = g - i0
    val = 0.0
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                w = ((f[0] if di else 1 - f[0]) * (f[1] if dj else 1 - f[1]) * (f[2] if dk else 1 - f[2]))
                val += w * p[i0[0] + di, i0[1] + dj, i0[2] + dk]
    return float(val)
