"""Cardiac electrophysiology: ionic models, monodomain/bidomain tissue, Nash–Panfilov tension.

Public API (units mm, ms, mV, kPa):

- ionic models by name: :func:`get_ionic_model`, :func:`ionic_model_names`
  ("tnnp2006_endo", "tnnp2006_epi", "tnnp2006_M", "mitchell_schaeffer");
- single cell: :func:`pace_cell` -> :class:`PacedCell` with :class:`ActionPotential` measures;
- meshes: :class:`SimplexMesh`, :func:`slab_tets`, :func:`slab_triangles`, :class:`EllipsoidLV`;
- stimulation: :class:`StimulusSite`, :class:`StimulusProtocol` (His / Bachmann bundle sites);
- tissue: :class:`Monodomain`, :class:`Bidomain`, :class:`Conductivity`, :func:`conduction_velocity`;
  ``solver.advance(ms)``, then ``solver.V``, ``solver.activation_time_ms``, ``solver.apd90_ms``;
- tension: :class:`ActiveTension` (``step(V, dt) -> T_a`` per element), :func:`active_stress`,
  :func:`active_nodal_forces`;
- HDF5: :func:`write_ep_group`, :func:`read_ep_group`;
- left heart: :class:`HeartEP` (LV tets + LA triangles of a ``LeftHeart``, Bachmann and His stimuli,
  fast endocardial layer, ``step(dt)`` / ``advance_to(t)``, ``activation_times()``,
  ``tension_kPa()``, ``state`` / ``restore``), :class:`HeartEPParameters`.
"""

from .cell import ActionPotential, PacedCell, measure_action_potential, pace_cell
from .heart import HeartEP, HeartEPParameters
from .ionic import IonicModel, get_ionic_model, ionic_model_names, register_ionic_model
from .meshes import EllipsoidLV, SimplexMesh, slab_tets, slab_triangles
from .output import EPOutput, read_ep_group, write_ep_group
from .stimulus import DEFAULT_DELAYS_ms, StimulusProtocol, StimulusSite
from .tension import ActiveTension, NashPanfilovParams, active_nodal_forces, active_stress
from .tissue import Bidomain, Conductivity, Monodomain, conduction_velocity

__all__ = [
    "ActionPotential", "ActiveTension", "Bidomain", "Conductivity", "DEFAULT_DELAYS_ms", "EPOutput",
    "EllipsoidLV", "HeartEP", "HeartEPParameters", "IonicModel", "Monodomain", "NashPanfilovParams",
    "PacedCell", "SimplexMesh",
    "StimulusProtocol", "StimulusSite", "active_nodal_forces", "active_stress", "conduction_velocity",
    "get_ionic_model", "ionic_model_names", "measure_action_potential", "pace_cell", "read_ep_group",
    "register_ionic_model", "slab_tets", "slab_triangles", "write_ep_group",
]
