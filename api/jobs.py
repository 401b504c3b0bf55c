"""Job service logic shared by the routes: plan, deduplicate, persist, enqueue, cancel.

Routes stay thin and call these functions. A simulation is identified for deduplication by the
content hash of its canonical case, fidelity and solver version; one API key has at most one
simulation per hash, and the result file for a hash is computed once and shared by every key.
"""

from __future__ import annotations

import hashlib
import json
import logging
import secrets
from dataclasses import dataclass
from typing import Any

from sqlalchemy import bindparam, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

import solver
from api.models import TERMINAL, IdempotencyRecord, Simulation, utcnow
from api.problems import ProblemError
from api.schemas import SceneIn
from api.settings import Settings
from solver import fidelity as fidelity_registry
from solver import scene as scene_planner
from solver.case import Case
from solver.errors import InputError

log = logging.getLogger("fsei.jobs")


@dataclass(frozen=True)
class Planned:
    fidelity: str
    scene: dict[str, Any] | None


def plan(fidelity: str | None, scene: SceneIn | None) -> Planned:
    """Resolve the fidelity level: as given, or the cheapest one able to produce the scene."""
    if fidelity is not None and scene is not None:
        raise InputError(
            "give either fidelity or scene, not both; with a scene the server picks the level.",
            field="fidelity",
        )
    if scene is not None:
        outputs = list(dict.fromkeys(scene.outputs))
        accuracy = dict(scene.accuracy) if scene.accuracy else None
        p = scene_planner.plan(outputs, accuracy)
        return Planned(
            p.fidelity,
            {
                "outputs": outputs,
                "accuracy": accuracy,
                "reason": p.reason,
                "expected_relative_error": dict(p.expected_relative_error),
            },
        )
    name = fidelity or "0d"
    level = fidelity_registry.get(name)
    if not level.available:
        avail = ", ".join(sorted(n for n, lv in fidelity_registry.REGISTRY.items() if lv.available))
        raise InputError(f"fidelity {name!r} is not available yet; available: {avail}.", field="fidelity")
    return Planned(name, None)


def request_hash(doc: Any) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


# --- broker ------------------------------------------------------------------------------------
def publish(settings: Settings, sim_id: str, fidelity: str) -> bool:
    """Send the task for a simulation; False (logged) when the broker cannot be reached.

    The job is already durable in the database: the reaper re-sends messages that never reached
    the broker, so a broker outage delays a job but never loses it.
    """
    from worker.celery_app import TASK_NAME, app_for

    soft, hard = settings.time_limits(fidelity)
    try:
        app_for(settings).send_task(
            TASK_NAME,
            args=[sim_id],
            task_id=f"{sim_id}:{secrets.token_hex(4)}",
            soft_time_limit=soft,
            time_limit=hard,
        )
        return True
    except Exception as exc:  # the broker is down: keep the job queued, the reaper retries
        log.warning("could not publish %s: %s", sim_id, exc)
        return False


def mark_enqueued(session: Session, sim_id: str) -> None:
    session.execute(
        update(Simulation)
        .where(Simulation.id == sim_id, Simulation.state == "queued")
        .values(enqueued_at=utcnow())
    )
    session.commit()


def enqueue(session: Session, settings: Settings, sim: Simulation) -> None:
    if publish(settings, sim.id, sim.fidelity):
        mark_enqueued(session, sim.id)


# --- create ------------------------------------------------------------------------------------
def _retryable(sim: Simulation) -> bool:
    return sim.state == "canceled" or (sim.state == "failed" and sim.error_kind == "system")


def get_or_create(session: Session, owner: str, case: Case, planned: Planned) -> tuple[Simulation, bool]:
    """The owner's simulation for this content hash, created (queued) when new.

    Returns (simulation, needs_enqueue). A canceled or system-failed simulation submitted again is
    reset to queued (same id); any other existing one is returned as it is.
    """
    h = fidelity_registry.address(case, planned.fidelity, solver.__version__)
    existing = session.execute(
        select(Simulation).where(Simulation.owner_id == owner, Simulation.content_hash == h)
    ).scalar_one_or_none()
    if existing is not None:
        if _retryable(existing):
            res = session.execute(
                update(Simulation)
                .where(Simulation.pk == existing.pk, Simulation.state.in_(("canceled", "failed")))
                .values(
                    state="queued",
                    attempts=0,
                    cancel_requested=False,
                    error_kind=None,
                    error_message=None,
                    error_field=None,
                    progress_fraction=0.0,
                    progress_stage="queued",
                    eta_s=None,
                    started_at=None,
                    finished_at=None,
                    enqueued_at=None,
                    worker_id=None,
                    heartbeat_at=None,
                    created_at=utcnow(),
                    revision=Simulation.revision + 1,
                )
            )
            session.commit()
            session.refresh(existing)
            return existing, bool(getattr(res, "rowcount", 0))
        return existing, False
    sim = Simulation(
        owner_id=owner,
        content_hash=h,
        case=case.to_dict(),
        fidelity=planned.fidelity,
        solver_version=solver.__version__,
        scene=planned.scene,
    )
    session.add(sim)
    try:
        session.commit()
    except IntegrityError:  # an identical request won the race
        session.rollback()
        return session.execute(
            select(Simulation).where(Simulation.owner_id == owner, Simulation.content_hash == h)
        ).scalar_one(), False
    return sim, True


def idempotent_lookup(session: Session, owner: str, key: str | None, scope: str, req_hash: str) -> str | None:
    """Resource id recorded for an Idempotency-Key, or None; 422 when reused for another request."""
    if not key:
        return None
    rec = session.execute(
        select(IdempotencyRecord).where(IdempotencyRecord.owner_id == owner, IdempotencyRecord.key == key)
    ).scalar_one_or_none()
    if rec is None:
        return None
    if rec.scope != scope or rec.request_hash != req_hash:
        raise ProblemError(
            422,
            "Idempotency-Key reused",
            "This Idempotency-Key was already used with a different request; use a new key.",
            errors=[{"field": "Idempotency-Key", "message": "reused with a different request"}],
        )
    return rec.resource_id


def idempotent_record(
    session: Session, owner: str, key: str | None, scope: str, req_hash: str, resource_id: str
) -> str:
    """Remember the resource for a key; returns the id recorded (the earlier one on a race)."""
    if not key:
        return resource_id
    session.add(
        IdempotencyRecord(
            owner_id=owner, key=key, scope=scope, request_hash=req_hash, resource_id=resource_id
        )
    )
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        found = idempotent_lookup(session, owner, key, scope, req_hash)
        return found or resource_id
    return resource_id


#: Built once: the polling hot path then skips SQL construction and hits the compiled cache.
_OWNED = select(Simulation).where(
    Simulation.id == bindparam("sim_id"), Simulation.owner_id == bindparam("owner")
)


def owned(session: Session, owner: str, sim_id: str) -> Simulation | None:
    return session.execute(_OWNED, {"sim_id": sim_id, "owner": owner}).scalar_one_or_none()


# --- cancel ------------------------------------------------------------------------------------
def cancel(session: Session, sim: Simulation) -> Simulation:
    """Queued → canceled at once; running → canceling (the worker stops within seconds)."""
    now = utcnow()
    session.execute(
        update(Simulation)
        .where(Simulation.pk == sim.pk, Simulation.state == "queued")
        .values(
            state="canceled",
            cancel_requested=True,
            finished_at=now,
            progress_stage="canceled",
            revision=Simulation.revision + 1,
        )
    )
    session.execute(
        update(Simulation)
        .where(Simulation.pk == sim.pk, Simulation.state == "running")
        .values(
            state="canceling",
            cancel_requested=True,
            progress_stage="canceling",
            revision=Simulation.revision + 1,
        )
    )
    session.commit()
    session.refresh(sim)
    return sim


def is_terminal(sim: Simulation) -> bool:
    return sim.state in TERMINAL
