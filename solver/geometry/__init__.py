"""Parametric geometry of the valve-in-root scene: aortic root, three cusps, stenosis band.

Public API
----------
- :class:`AorticRootParameters` (mm), :func:`aortic_root_mesh` (the root wall as a TriangleMesh).
- :class:`LeafletParameters` (thickness 1.5 mm, graded ``thickness_ratio``), :class:`Stenosis`
  (blocked fraction, or target AVA; :meth:`Stenosis.from_label`), :func:`aortic_leaflets` -> three
  :class:`Leaflet` (mesh, parameters s/t, frozen band, clamped nodes, thickness, fibres),
  :func:`solve_band`, :func:`band_fraction`, :func:`open_configuration`.
- :func:`geometric_orifice_area` of any set of (deformed) leaflet triangles.
- :class:`LeftHeartParameters` (mm, degrees), :func:`left_heart` -> :class:`LeftHeart` (LV wall tets
  with fibres, LV/LA endocardia, aorta with arch, mitral and aortic leaflets, pulmonary inlets, box,
  coupling rings), :func:`cap_holes`; :func:`aorta_mesh` (root + arch + descending tube).
"""

from solver.geometry.aorta import AortaCentreline, aorta_mesh
from solver.geometry.aortic_root import CUSP_CENTRES_RAD, AorticRootParameters, aortic_root_mesh
from solver.geometry.leaflets import (
    BLOCKED_FRACTION,
    Leaflet,
    LeafletParameters,
    Stenosis,
    aortic_leaflets,
    band_fraction,
    open_configuration,
    solve_band,
)
from solver.geometry.left_heart import (
    Box,
    Coupling,
    LeftHeart,
    LeftHeartParameters,
    MitralLeaflet,
    PulmonaryInlets,
    cap_holes,
    left_heart,
    lv_fibre,
)
from solver.geometry.orifice import geometric_orifice_area

__all__ = ["BLOCKED_FRACTION", "CUSP_CENTRES_RAD", "AortaCentreline", "AorticRootParameters", "Box",
           "Coupling", "Leaflet", "LeafletParameters", "LeftHeart", "LeftHeartParameters", "MitralLeaflet",
           "PulmonaryInlets", "Stenosis", "aorta_mesh", "aortic_leaflets", "aortic_root_mesh",
           "band_fraction", "cap_holes", "geometric_orifice_area", "left_heart", "lv_fibre",
           "open_configuration", "solve_band"]
