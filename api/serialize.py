"""Database rows → public response models."""

from __future__ import annotations

import datetime as dt
from typing import Any

from api.models import Simulation
from api.schemas import (
    ErrorInfo,
    FidelityPublic,
    PlanPublic,
    Progress,
    ScenePlan,
    SimulationPublic,
    Timings,
)
from solver.fidelity import FidelityLevel


def utc(d: dt.datetime) -> dt.datetime:
    """Database times are naive UTC; the API says so (RFC 3339 with an offset)."""
    return d.replace(tzinfo=dt.UTC) if d.tzinfo is None else d


def utc_or_none(d: dt.datetime | None) -> dt.datetime | None:
    return None if d is None else utc(d)


#: Result images beyond the base ones: artifact (``worker.results_store``) -> (link name, route).
IMAGE_LINKS = {"leaflet_wss": ("wss_leaflets_png", "leaflet_wss.png"),
               "aorta_wss": ("wss_aorta_png", "aorta_wss.png"),
               "plane_velocity": ("symmetry_plane_velocity_png", "plane_velocity.png"),
               "plane_pressure": ("symmetry_plane_pressure_png", "plane_pressure.png"),
               "potential": ("transmembrane_potential_png", "potential.png")}


def links(sim_id: str, fidelity: str | None = None) -> dict[str, str]:
    """The result's links; a level with 3D images (``results_store.artifacts_for``) links them too."""
    from worker.results_store import artifacts_for

    base = f"/v1/simulations/{sim_id}"
    extra = {IMAGE_LINKS[a][0]: f"{base}/{IMAGE_LINKS[a][1]}"
             for a in artifacts_for(fidelity) if a in IMAGE_LINKS}
    return {
        "self": base,
        "events": f"{base}/events",
        "metrics": f"{base}/metrics",
        "timeseries": f"{base}/timeseries",
        "wiggers_png": f"{base}/wiggers.png",
        "pv_loop_png": f"{base}/pv-loop.png",
        "hdf5": f"{base}/result.h5",
        **extra,
    }


def simulation_public(sim: Simulation) -> SimulationPublic:
    queued_s = run_s = None
    if sim.started_at is not None:
        queued_s = max(0.0, (sim.started_at - sim.created_at).total_seconds())
        if sim.finished_at is not None:
            run_s = max(0.0, (sim.finished_at - sim.started_at).total_seconds())
    error = None
    if sim.error_kind in ("input", "system"):
        error = ErrorInfo(kind=sim.error_kind, message=sim.error_message or "", field=sim.error_field)  # type: ignore[arg-type]
    return SimulationPublic(
        id=sim.id,
        state=sim.state,  # type: ignore[arg-type]
        case=sim.case,
        fidelity=sim.fidelity,
        solver_version=sim.solver_version,
        content_hash=sim.content_hash,
        scene=ScenePlan(**sim.scene) if sim.scene else None,
        progress=Progress(
            fraction=min(max(sim.progress_fraction or 0.0, 0.0), 1.0),
            stage=sim.progress_stage or "",
            eta_s=sim.eta_s,
        ),
        attempts=sim.attempts,
        timings=Timings(
            created_at=utc(sim.created_at),
            started_at=utc_or_none(sim.started_at),
            finished_at=utc_or_none(sim.finished_at),
            queued_s=queued_s,
            run_s=run_s,
        ),
        error=error,
        links=links(sim.id, sim.fidelity),
    )


def fidelity_public(level: FidelityLevel, measured_levels: dict[str, Any]) -> FidelityPublic:
    """A registered level with its measured cost and accuracy (``solver.fidelity.measured()``)."""
    m = measured_levels.get(level.name)
    return FidelityPublic(
        name=level.name,
        description=level.description,
        outputs=sorted(level.outputs),
        available=level.available,
        measured=m,
        measurement_status="measured" if m else "not yet measured",
    )


def plan_public(
    fidelity: str, scene: dict[str, Any] | None, asked_fidelity: str | None, level: FidelityPublic
) -> PlanPublic:
    """The plan preview: which level a submission would run, and why."""
    if scene is not None:
        chosen_by, reason = "planner", str(scene["reason"])
    elif asked_fidelity is not None:
        chosen_by, reason = "request", f"{fidelity} was asked for by name (fidelity)."
    else:
        chosen_by = "default"
        reason = f"{fidelity} is the default level when neither fidelity nor scene is given."
    return PlanPublic(
        fidelity=fidelity,
        chosen_by=chosen_by,  # type: ignore[arg-type]
        reason=reason,
        scene=ScenePlan(**scene) if scene else None,
        level=level,
    )
