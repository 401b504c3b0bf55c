"""Registry of fidelity levels: what each can produce and how to run it.

Measured cost and accuracy are *not* written here: they come from the validation runs
(``make validate`` writes ``solver/data/fidelities.json``), read by :func:`measured`.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from solver.case import Case

DATA_FILE = Path(__file__).parent / "data" / "fidelities.json"
#: Each registered level's model fingerprint (:meth:`FidelityLevel.model_fingerprint`).
FINGERPRINT_FILE = Path(__file__).parent / "data" / "model_fingerprints.json"


@dataclass(frozen=True)
class FidelityLevel:
    name: str
    description: str
    outputs: frozenset[str]
    #: "module:function" of the runner, called as runner(case, progress=..., should_cancel=...)
    runner: str
    #: Rough order of cost, used only to sort before measurements exist.
    cost_rank: int
    #: "module:function" called as function(name): the defaults that shape this level's results (its
    #: model's parameters, resolution, numerics), hashed into every result's address
    #: (:meth:`model_fingerprint`), so that a result computed under an older default is never served
    #: for a newer one. Changes to the code itself are the solver version's.
    model_defaults: str
    available: bool = True

    def load_runner(self):
        mod, fn = self.runner.split(":")
        return getattr(importlib.import_module(mod), fn)

    def model_fingerprint(self) -> str:
        """16 hex digits of the SHA-256 of this level's :attr:`model_defaults`: read from
        :data:`FINGERPRINT_FILE` where it lists the level (so that the API need not import the
        solvers' modules; ``tests/solver/test_fidelity_fingerprints.py`` keeps the file current),
        computed otherwise."""
        stored = _stored_fingerprints().get(self.name)
        return stored if stored is not None else compute_fingerprint(self)


def _jsonable(v: Any) -> Any:
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        return v.tolist()
    raise TypeError(f"model defaults must be plain data, got {type(v).__name__}")


@functools.cache
def compute_fingerprint(level: FidelityLevel) -> str:
    """:meth:`FidelityLevel.model_fingerprint` computed from the level's defaults (imports its modules)."""
    mod, fn = level.model_defaults.split(":")
    doc = getattr(importlib.import_module(mod), fn)(level.name)
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=_jsonable).encode()).hexdigest()[:16]


@functools.cache
def _stored_fingerprints() -> dict[str, str]:
    if not FINGERPRINT_FILE.exists():
        return {}
    return dict(json.loads(FINGERPRINT_FILE.read_text())["fingerprints"])


def write_fingerprints() -> dict[str, str]:
    """Compute every registered level's fingerprint and write :data:`FINGERPRINT_FILE`."""
    prints = {name: compute_fingerprint(level) for name, level in sorted(REGISTRY.items())}
    doc = {"generated_by": "python -m solver.fidelity --write-fingerprints", "fingerprints": prints}
    FINGERPRINT_FILE.write_text(json.dumps(doc, indent=1) + "\n")
    _stored_fingerprints.cache_clear()
    return prints


#: Outputs a 0D lumped model can deliver.
OUTPUTS_0D = frozenset({
    "wiggers", "pv_loop", "tpd", "jet_velocity", "ava", "pressures", "volumes", "stroke_volume",
    "ejection_fraction", "cardiac_output", "valve_events", "stroke_work", "zva",
})

#: Outputs the valve-in-root scene delivers (solver/coupling/valve_level.py): jet velocity, the
#: LV-aorta pressure drop, the geometric orifice area, the leaflet WSS and the aortic wall WSS (root
#: and proximal ascending aorta, no arch) at peak flow.
OUTPUTS_3D_VALVE = frozenset({"tpd", "jet_velocity", "ava", "geometric_ava", "wss_leaflets", "wss_aorta"})

_VALVE_LIMITS = (
    "Flow-driven cusps with ONE opening coordinate each (rigid swing of the mobile part about the frozen "
    "calcified band; hinge calibrated by a 6 mmHg opening pressure x the stiffness scale; not a deforming "
    "spring network), rigid root, LV elastance + LVOT inertance upstream and the 0d Windkessel downstream "
    "(mitral closed), blood viscosity with third-order upwind-biased advection, diffuse IB narrowing an "
    "under-resolved orifice (severe: slits 1-2 cells wide at 2-2.5 mm); systole plus 80 ms of closure, "
    "not a beat. "
    "See the measured errors (docs/fidelity.md) and docs/validation-valve.md."
)

REGISTRY: dict[str, FidelityLevel] = {}


def register(level: FidelityLevel) -> FidelityLevel:
    if level.name in REGISTRY:
        raise ValueError(f"fidelity {level.name!r} registered twice")
    REGISTRY[level.name] = level
    return level


register(FidelityLevel(
    name="0d",
    description="Closed-loop lumped left heart: elastance LA/LV, Mynard valves with stenosis, "
                "Garcia energy-loss TPD, 3-element Windkessel; periodic steady state.",
    outputs=OUTPUTS_0D,
    runner="solver.circulation.run:run_0d",
    model_defaults="solver.circulation.run:model_defaults",
    cost_rank=0,
))
register(FidelityLevel(
    name="0d-reference",
    description="The 0d model at a 200x smaller time step and 100x tighter periodicity tolerance: the "
                "reference the 0d level's discretisation error is measured against (seconds, not ms).",
    outputs=OUTPUTS_0D,
    runner="solver.circulation.run:run_0d_reference",
    model_defaults="solver.circulation.run:model_defaults",
    cost_rank=1,
))

register(FidelityLevel(
    name="3d-valve-coarse",
    description="Aortic valve in its root, 3D incompressible flow at h = 2.5 mm over one systole, driven "
                "by the 0d model's state and parameters (Wiggers/PV plots are the 0d driver's). "
                + _VALVE_LIMITS,
    outputs=OUTPUTS_3D_VALVE,
    runner="solver.coupling.valve_level:run_3d_valve_coarse",
    model_defaults="solver.coupling.valve_level:model_defaults",
    cost_rank=10,
))
register(FidelityLevel(
    name="3d-valve-medium",
    description="The 3d-valve-coarse scene at h = 2.0 mm. " + _VALVE_LIMITS,
    outputs=OUTPUTS_3D_VALVE,
    runner="solver.coupling.valve_level:run_3d_valve_medium",
    model_defaults="solver.coupling.valve_level:model_defaults",
    cost_rank=11,
))
register(FidelityLevel(
    name="3d-valve-fine",
    description="The 3d-valve-coarse scene at h = 1.25 mm (the finest 3D level: the reference the other 3D "
                "and the 0D levels are compared with). " + _VALVE_LIMITS,
    outputs=OUTPUTS_3D_VALVE,
    runner="solver.coupling.valve_level:run_3d_valve_fine",
    model_defaults="solver.coupling.valve_level:model_defaults",
    cost_rank=12,
))

#: Outputs of the coupled left heart (solver/coupling/heart_level.py): the 0D set from the 3D run's own
#: probes, volumes and fluxes, plus the 3D-only ones.
OUTPUTS_3D_HEART = frozenset({
    "wiggers", "pv_loop", "tpd", "jet_velocity", "ava", "geometric_ava", "pressures", "volumes",
    "stroke_volume", "ejection_fraction", "cardiac_output", "kinetic_energy",
    "wss_leaflets", "wss_aorta", "velocity_field", "transmembrane_potential",
})

#: What the heart levels' results are and are not (their measured cost and error against the paper are in
#: ``fidelities.json``, from ``benchmarks/validate_3d_heart.py --publish``).
_HEART_LIMITS = (
    "Measured against the paper (issue #8 open): at 2.5 mm the aortic side is built 0.6 cells "
    "wider than asked against its diffuse walls, which with the leaflets' still narrow the effective "
    "orifice to about half the geometric one (at 2.0 mm as well): the mild, moderate and severe jets and "
    "mean TPD are in their grade at 2.5 mm (at 2.0 mm the mild jet is a grade too fast), the normal "
    "valve grades mild and the AVA by continuity a grade too severe; the severe jet is barely resolved; "
    "the aorta's wall is rigid with its compliance as a sink over the lumen; the rigid LA, aorta "
    "and base walls are diffuse immersed boundaries, and the aorta loses about 10 mL per beat through "
    "its wall, so the aortic pressure is low (85-92 mmHg over the ejection, 60 in the severe case); "
    "the valve plane is fixed, the leaflets are reduced-order (one opening coordinate each); two beats "
    "from rest with the first discarded. See docs/left-heart.md and docs/validation-3d.md."
)

register(FidelityLevel(
    name="3d-coarse",
    description="The coupled left heart (EP -> active tension -> Guccione myocardium immersed in the blood, "
                "reduced-order mitral and aortic leaflets, venous reservoir and Windkessel ends) at "
                "h = 2.5 mm over two beats. " + _HEART_LIMITS,
    outputs=OUTPUTS_3D_HEART,
    runner="solver.coupling.heart_level:run_3d_coarse",
    model_defaults="solver.coupling.heart_level:model_defaults",
    cost_rank=20,
))
register(FidelityLevel(
    name="3d-medium",
    description="The 3d-coarse left heart at h = 2.0 mm. " + _HEART_LIMITS,
    outputs=OUTPUTS_3D_HEART,
    runner="solver.coupling.heart_level:run_3d_medium",
    model_defaults="solver.coupling.heart_level:model_defaults",
    cost_rank=21,
))


def get(name: str) -> FidelityLevel:
    try:
        return REGISTRY[name]
    except KeyError:
        from solver.errors import InputError
        raise InputError(
            f"fidelity must be one of {', '.join(sorted(REGISTRY))}, got {name!r}.", field="fidelity"
        ) from None


def address(case: Case, name: str, solver_version: str) -> str:
    """The content address of ``case``'s result at level ``name``: the case, the level, the solver
    version and the level's model fingerprint (:meth:`solver.case.Case.content_hash`)."""
    return case.content_hash(name, solver_version, get(name).model_fingerprint())


def measured() -> dict[str, Any]:
    """Measured cost/accuracy per level from the last validation run ({} if none yet)."""
    if DATA_FILE.exists():
        return json.loads(DATA_FILE.read_text())
    return {}


def update_measured(levels: dict[str, dict[str, Any]], generated_by: str, generated_at: str,
                    machine: dict[str, Any]) -> dict[str, Any]:
    """Merge one validation script's measurements into ``DATA_FILE`` and write it.

    Several scripts measure the ladder (``benchmarks/validate_0d.py`` the 0D levels,
    ``benchmarks/validate_3d_levels.py`` the 3D ones and the 0D level's error against them): each
    replaces the keys it measured and keeps the others, and ``runs`` records when each last ran.
    """
    data = measured()
    legacy = (data.pop("generated_by", None), data.pop("generated_at", None), data.pop("machine", None))
    runs = data.setdefault("runs", {})
    if legacy[0] and legacy[1] and " ; " not in legacy[0] and legacy[0] not in runs:
        runs[legacy[0]] = {"generated_at": legacy[1], "machine": legacy[2] or {}}  # a file from one script
    runs[generated_by] = {"generated_at": generated_at, "machine": machine}
    for name, entry in levels.items():
        data.setdefault("levels", {}).setdefault(name, {}).update(entry)
    last = max(runs, key=lambda k: runs[k]["generated_at"])
    out = {"generated_by": " ; ".join(sorted(runs)), "generated_at": runs[last]["generated_at"],
           "machine": runs[last]["machine"], **data}
    DATA_FILE.parent.mkdir(parents=True, exist_ok=True)
    tmp = DATA_FILE.with_name(f".tmp-{os.getpid()}-{DATA_FILE.name}")
    tmp.write_text(json.dumps(out, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, DATA_FILE)  # readers (the API) see the old file or the new one, never half
    return out


if __name__ == "__main__":
    import sys

    from solver import fidelity as registry  # the importable module, not this __main__ copy

    if sys.argv[1:] != ["--write-fingerprints"]:
        sys.exit("usage: python -m solver.fidelity --write-fingerprints")
    for name, value in registry.write_fingerprints().items():
        print(f"{name:18s} {value}")
