"""Spring-network structural model of thin tissue on triangle meshes (valve leaflets, vessel walls).

Fedosov-type potentials as in the paper: Fung edge springs ``W = c/2 (e^Q - 1)``, ``Q = a eps^2``
with fibre/cross-fibre anisotropy, dihedral bending ``W_b = k_b [1 - cos(theta - theta0)]``,
optional global volume term; masses lumped at nodes from thickness x density x area; velocity
Verlet sub-cycled under a Gershgorin stability bound. Design and verification: ``docs/ib-structure.md``.

Public API
----------
- :class:`TriangleMesh` (nodes, faces -> edges, hinges), :func:`icosphere`, :func:`grid_surface`,
  :func:`face_geometry`, :func:`enclosed_volume`, :func:`surface_area`.
- :class:`MembraneMaterial` (moduli in kPa, Fung exponents, density, damping).
- :class:`SpringNetwork`: ``forces(x, out) -> energy``, ``stable_time_step()``,
  ``advance(dt, external_forces) -> substeps``, state ``x, v, f``, ``mass_kg``, ``clamped``.
- :class:`TetSolid` (:mod:`solver.structure.solid`): the 3D myocardium on linear tetrahedra, Guccione
  Fung + volume penalty + active fibre stress, same API plus ``active_forces(x, Ta_kPa, out)``,
  ``advance(dt, external_forces, Ta_kPa)``, ``volume()``, ``cavity_volume(faces)``;
  :class:`MyocardiumMaterial`, :func:`boundary_faces`, :func:`cavity_volume`.

>>> from solver.structure import icosphere, MembraneMaterial, SpringNetwork
>>> net = SpringNetwork(icosphere(2, 0.005), MembraneMaterial(), thickness_m=1e-3)
>>> net.energy(net.x) == 0.0
True
"""

from solver.structure.material import MembraneMaterial
from solver.structure.mesh import (
    TriangleMesh,
    enclosed_volume,
    face_geometry,
    grid_surface,
    icosphere,
    surface_area,
)
from solver.structure.network import SpringNetwork
from solver.structure.solid import MyocardiumMaterial, TetSolid, boundary_faces, cavity_volume

__all__ = ["MembraneMaterial", "MyocardiumMaterial", "SpringNetwork", "TetSolid", "TriangleMesh",
           "boundary_faces", "cavity_volume", "enclosed_volume", "face_geometry", "grid_surface", "icosphere",
           "surface_area"]
