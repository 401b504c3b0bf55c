"""Couplings between the solvers: fluid <-> IB <-> structure (and, later, the 0D model and EP).

Public API
----------
- :class:`FSICoupler` ``(fluid, networks, extra_bodies, sides)``: ``step(dt)`` advances the fluid one
  step with the IB, evaluates the face loads on every deformable surface and advances each spring
  network by dt under them; returns :class:`CouplingDiagnostics`.
- :class:`MyocardiumCoupling` ``(fluid, ib, body, active_tension)``: a :class:`TetSolid` myocardium
  coupled through its wetted surface (:class:`SolidSurfaceBody`, an IB body) after every fluid step:
  blood-side loads -> nodes -> the solid sub-cycled over the step with T_a(t); records per step.
- :func:`solver.coupling.valve_in_root.run_valve_in_root` ``(case, resolution_mm)``: the valve-in-root
  scene over one systole (kinematic cusps, frozen band; import it from its module, it is not loaded here).
"""

from solver.coupling.fsi import CouplingDiagnostics, FSICoupler
from solver.coupling.myocardium import MyocardiumCoupling, MyocardiumRecord, SolidSurfaceBody

__all__ = ["CouplingDiagnostics", "FSICoupler", "MyocardiumCoupling", "MyocardiumRecord", "SolidSurfaceBody"]
