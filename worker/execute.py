"""Run one simulation job: claim it, simulate with heartbeat and cancel checks, store the result.

Every state change is a conditional UPDATE in the job database, so two deliveries of the same
message (a redelivery after a lost worker, a reaper re-send) can never both run a job:

- claim: ``queued → running`` (or a ``running`` job whose heartbeat went stale), counting the
  attempt; more than ``max_attempts`` starts fail the job as a system error;
- a heartbeat thread refreshes ``heartbeat_at``, writes progress and reads the cancel flag;
- finish: ``running|canceling → succeeded|failed|canceled``, only by the worker that claimed it.

Results are content-addressed: if the files for the job's hash already exist (an earlier run,
another key's identical job) the job succeeds without computing again (rendering only the images of
its level that are missing). A 3D level's images are rendered after the solve, from the HDF5 file; a
failed render is recorded on that image (``<image>.error``) and the job still succeeds.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math
import os
import socket
import threading
import time
from typing import Any

from sqlalchemy import or_, select, update

from api.db import session_scope
from api.models import Simulation, utcnow
from api.settings import Settings
from worker import results_store

log = logging.getLogger("fsei.worker")


def jsonable(obj: Any) -> Any:
    """Plain JSON types only (numpy scalars → float, NaN/Inf → None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return obj
    try:
        f = float(obj)
    except (TypeError, ValueError):
        return str(obj)
    if hasattr(obj, "dtype") and getattr(obj.dtype, "kind", "") in "iu":
        return int(obj)
    return f if math.isfinite(f) else None


class Heartbeat(threading.Thread):
    """Keeps the claim alive, flushes progress and watches the cancel flag."""

    def __init__(self, settings: Settings, sim_id: str, worker_id: str):
        super().__init__(name=f"heartbeat-{sim_id}", daemon=True)
        self.settings, self.sim_id, self.worker_id = settings, sim_id, worker_id
        self.cancel = threading.Event()
        self.stop_event = threading.Event()
        self.lock = threading.Lock()
        self.progress: tuple[float, str] = (0.0, "starting")
        self.written: tuple[float, str] | None = None
        self.t0 = time.monotonic()

    def report(self, fraction: float, stage: str) -> None:
        with self.lock:
            self.progress = (min(max(float(fraction), 0.0), 1.0), str(stage)[:64])

    def beat(self) -> None:
        with self.lock:
            frac, stage = self.progress
        values: dict[str, Any] = {"heartbeat_at": utcnow()}
        if (frac, stage) != self.written:
            elapsed = time.monotonic() - self.t0
            values.update(
                progress_fraction=frac,
                progress_stage=stage,
                revision=Simulation.revision + 1,
                eta_s=(elapsed * (1 - frac) / frac) if frac > 0.02 else None,
            )
        with session_scope(self.settings.database_url_resolved) as s:
            s.execute(
                update(Simulation)
                .where(
                    Simulation.id == self.sim_id,
                    Simulation.worker_id == self.worker_id,
                    Simulation.state.in_(("running", "canceling")),
                )
                .values(**values)
            )
            s.commit()
            flag = s.execute(select(Simulation.cancel_requested).where(Simulation.id == self.sim_id)).scalar()
        self.written = (frac, stage)
        if flag:
            self.cancel.set()

    def run(self) -> None:
        while not self.stop_event.wait(self.settings.heartbeat_s):
            try:
                self.beat()
            except Exception as exc:  # a database hiccup must not kill the job; the next beat retries
                log.warning("heartbeat of %s failed: %s", self.sim_id, exc)

    def stop(self) -> None:
        self.stop_event.set()
        self.join(timeout=5)


def _claimed(worker_id: str, now: dt.datetime, stage: str) -> dict:
    """Column values of a job this worker has just claimed (a new attempt)."""
    return {
        "state": "running",
        "attempts": Simulation.attempts + 1,
        "worker_id": worker_id,
        "heartbeat_at": now,
        "started_at": now,
        "progress_fraction": 0.0,
        "progress_stage": stage,
        "eta_s": None,
        "revision": Simulation.revision + 1,
    }


def claim(settings: Settings, sim_id: str, worker_id: str) -> Simulation | None:
    """Atomically take the job; None when it is not ours to run (done, canceled, running elsewhere)."""
    now = utcnow()
    stale = now - dt.timedelta(seconds=settings.stale_after_s)
    with session_scope(settings.database_url_resolved) as s:
        res = s.execute(
            update(Simulation)
            .where(
                Simulation.id == sim_id,
                or_(
                    Simulation.state == "queued",
                    (Simulation.state == "running") & (Simulation.heartbeat_at < stale),
                ),
            )
            .values(**_claimed(worker_id, now, "starting"))
        )
        s.commit()
        if not getattr(res, "rowcount", 0):
            # A child of this same worker host that died mid-job (killed by the hard time limit, the
            # OOM killer, a crash) holds a claim nobody will release: take it over at once instead
            # of waiting for its heartbeat to go stale.
            holder = s.execute(
                select(Simulation.worker_id).where(Simulation.id == sim_id, Simulation.state == "running")
            ).scalar()
            if not holder or not _dead_local(holder):
                return None
            res = s.execute(
                update(Simulation)
                .where(Simulation.id == sim_id, Simulation.state == "running", Simulation.worker_id == holder)
                .values(**_claimed(worker_id, now, "restarting"))
            )
            s.commit()
            if not getattr(res, "rowcount", 0):
                return None
            log.warning("simulation %s: took over from dead process %s", sim_id, holder)
        return s.execute(select(Simulation).where(Simulation.id == sim_id)).scalar_one()


def _dead_local(holder: str) -> bool:
    """True when ``holder`` ("host:pid") names a process of this host that no longer exists."""
    host, _, pid = holder.rpartition(":")
    if host != socket.gethostname() or not pid.isdigit() or int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def finish(
    settings: Settings,
    sim_id: str,
    worker_id: str,
    state: str,
    *,
    summary: dict | None = None,
    result_hash: str | None = None,
    error_kind: str | None = None,
    error_message: str | None = None,
    error_field: str | None = None,
) -> str:
    """Record the outcome; a success after a cancel request is recorded as canceled."""
    with session_scope(settings.database_url_resolved) as s:
        cancel = s.execute(select(Simulation.cancel_requested).where(Simulation.id == sim_id)).scalar()
        if cancel and state == "succeeded":
            state, summary = "canceled", None
        values: dict[str, Any] = dict(
            state=state,
            finished_at=utcnow(),
            heartbeat_at=utcnow(),
            revision=Simulation.revision + 1,
            progress_stage=state,
            error_kind=error_kind,
            error_message=error_message,
            error_field=error_field,
        )
        if state == "succeeded":
            values.update(summary=summary, result_hash=result_hash, progress_fraction=1.0, eta_s=0.0)
        s.execute(
            update(Simulation)
            .where(
                Simulation.id == sim_id,
                Simulation.worker_id == worker_id,
                Simulation.state.in_(("running", "canceling")),
            )
            .values(**values)
        )
        s.commit()
    log.info("simulation %s %s", sim_id, state)
    return state


def _write_results(settings: Settings, content_hash: str, result: Any, title: str) -> None:
    """PNGs first, HDF5 last: the HDF5 file marks a solved result (images rendered from it follow)."""
    from solver.output import hdf5, plots  # type: ignore[attr-defined]

    ts = result.timeseries
    results_store.write_atomically(
        results_store.artifact_path(settings.results_dir, content_hash, "wiggers"),
        lambda p: plots.plot_wiggers(ts, result.events, p, title=title),
    )
    results_store.write_atomically(
        results_store.artifact_path(settings.results_dir, content_hash, "pv_loop"),
        lambda p: plots.plot_pv_loop(ts, p, title=title),
    )
    results_store.write_atomically(
        results_store.artifact_path(settings.results_dir, content_hash, "hdf5"),
        lambda p: hdf5.write_result(result, p),
    )


def _has_heart_fields(h5: Any) -> bool:
    """True for a coupled left-heart result (``/fields/heart/potential``, solver.output.heart_fields)."""
    import h5py

    with h5py.File(h5, "r") as f:
        return "fields/heart/potential" in f


def _render_leaflet_wss(h5: Any, png: Any) -> None:
    """The valve level's cusps (seen from the aorta) or, for a left-heart result, its five leaflets."""
    from worker.render import render_heart_leaflet_wss, render_leaflet_wss

    (render_heart_leaflet_wss if _has_heart_fields(h5) else render_leaflet_wss)(h5, png)


def _render_aorta_wss(h5: Any, png: Any) -> None:
    from worker.render import render_aorta_wss

    render_aorta_wss(h5, png)


def _render_plane_velocity(h5: Any, png: Any) -> None:
    from worker.render import render_plane_velocity

    render_plane_velocity(h5, png)


def _render_plane_pressure(h5: Any, png: Any) -> None:
    from worker.render import render_plane_pressure

    render_plane_pressure(h5, png)


def _render_potential(h5: Any, png: Any) -> None:
    from worker.render import render_potential

    render_potential(h5, png)


#: Images rendered from a solved result's HDF5 file (artifact -> renderer(h5, png)); a level renders those
#: of its artifacts (``results_store.artifacts_for``): the 3D valve levels ``leaflet_wss``, the left-heart
#: levels (3d-coarse, 3d-medium) also the aorta's WSS, the symmetry plane's velocity and pressure and the
#: potential snapshots (``worker.render``).
RENDERERS = {"leaflet_wss": _render_leaflet_wss, "aorta_wss": _render_aorta_wss,
             "plane_velocity": _render_plane_velocity, "plane_pressure": _render_plane_pressure,
             "potential": _render_potential}


def render_images(
    settings: Settings,
    content_hash: str,
    fidelity: str,
    reraise: tuple[type[BaseException], ...] = (),
) -> dict[str, str]:
    """Render the level's missing images from the stored HDF5 file; {artifact: error} for failures.

    A failed render does not fail the job: the solved result (HDF5, plots, summary) stays, the
    reason goes to ``<image>.error`` (served by the artifact route as a 409 problem that says it),
    and the image is tried again when the same result is asked for again. Exceptions of type
    ``reraise`` (the soft time limit) propagate.
    """
    errors: dict[str, str] = {}
    h5 = results_store.artifact_path(settings.results_dir, content_hash, "hdf5")
    for art in results_store.artifacts_for(fidelity):
        if art not in RENDERERS:
            continue
        png = results_store.artifact_path(settings.results_dir, content_hash, art)
        if png.is_file():
            continue
        try:
            renderer = RENDERERS[art]
            results_store.write_atomically(png, lambda p: renderer(h5, p))  # noqa: B023 (called at once)
        except reraise:
            raise
        except Exception as exc:
            log.warning("rendering %s of result %s failed", art, content_hash, exc_info=True)
            name = results_store.ARTIFACTS[art]
            msg = f"The {name} image could not be rendered ({type(exc).__name__}: {exc})"
            errors[art] = msg
            results_store.record_error(settings.results_dir, content_hash, art, msg)
        else:
            results_store.error_path(settings.results_dir, content_hash, art).unlink(missing_ok=True)
    return errors


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run(settings: Settings, sim_id: str, soft_time_limit_error: type[BaseException] | None = None) -> str:
    """Execute one job; returns the final state (or "skipped" when the claim failed)."""
    from solver.case import Case
    from solver.errors import Cancelled, InputError, SolverDiverged

    me = worker_id()
    sim = claim(settings, sim_id, me)
    if sim is None:
        log.info("simulation %s not claimed (finished, canceled or running elsewhere)", sim_id)
        return "skipped"
    if sim.attempts > settings.max_attempts:
        return finish(
            settings,
            sim_id,
            me,
            "failed",
            error_kind="system",
            error_message=f"The job was started {sim.attempts - 1} times without finishing (the worker "
            f"was lost each time); it was not retried again.",
        )
    hb = Heartbeat(settings, sim_id, me)
    hb.start()
    try:
        h = sim.content_hash
        reraise = (soft_time_limit_error,) if soft_time_limit_error is not None else ()
        if results_store.complete(settings.results_dir, h):  # solved before: render what is missing
            from solver.output.hdf5 import read_result

            render_images(settings, h, sim.fidelity, reraise)
            summary = read_result(results_store.artifact_path(settings.results_dir, h, "hdf5"))["summary"]
            return finish(settings, sim_id, me, "succeeded", summary=jsonable(summary), result_hash=h)
        from solver.run import simulate

        case = Case.from_dict(sim.case)
        checkpoint = results_store.checkpoint_path(settings.results_dir, h)
        result = simulate(case, sim.fidelity, progress=hb.report, should_cancel=hb.cancel.is_set,
                          checkpoint_path=checkpoint)
        hb.report(0.99, "writing results")
        _write_results(settings, h, result, title=f"{case.label} · {sim.fidelity}")
        if len(results_store.artifacts_for(sim.fidelity)) > len(results_store.BASE_ARTIFACTS):
            hb.report(0.995, "rendering images")
            render_images(settings, h, sim.fidelity, reraise)
        summary = jsonable(result.summary())
        json.dumps(summary)
        checkpoint.unlink(missing_ok=True)
        return finish(settings, sim_id, me, "succeeded", summary=summary, result_hash=h)
    except Cancelled:
        return finish(settings, sim_id, me, "canceled")
    except InputError as exc:
        return finish(
            settings, sim_id, me, "failed", error_kind="input", error_message=str(exc), error_field=exc.field
        )
    except SolverDiverged as exc:
        where = []
        if exc.step is not None:
            where.append(f"step {exc.step}")
        if exc.time_s is not None:
            where.append(f"t = {exc.time_s:.4g} s")
        msg = str(exc)
        if where and not any(w in msg for w in where):
            msg = f"{msg} ({', '.join(where)})"
        return finish(
            settings,
            sim_id,
            me,
            "failed",
            error_kind="input" if exc.kind == "input" else "system",
            error_message=f"The solver diverged ({exc.cause}): {msg}",
        )
    except BaseException as exc:
        if soft_time_limit_error is not None and isinstance(exc, soft_time_limit_error):
            log.warning("simulation %s hit its soft time limit", sim_id, exc_info=True)
            soft, _ = settings.time_limits(sim.fidelity)
            return finish(
                settings,
                sim_id,
                me,
                "failed",
                error_kind="system",
                error_message=f"The run exceeded the time limit of {soft:g} s for fidelity {sim.fidelity}.",
            )
        if not isinstance(exc, Exception):
            raise  # SystemExit/KeyboardInterrupt: leave the job running; the reaper re-queues it
        log.exception("simulation %s failed unexpectedly", sim_id)
        return finish(
            settings,
            sim_id,
            me,
            "failed",
            error_kind="system",
            error_message=f"The worker failed with an unexpected {type(exc).__name__}; it has been logged.",
        )
    finally:
        hb.stop()
