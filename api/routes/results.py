"""Results of a succeeded simulation: metrics, time series, images, the HDF5 file.

Files are found by the simulation's content hash only (``worker.results_store``); no request
value reaches a filesystem path: each route names its artifact (a key of ``results_store.ARTIFACTS``).
3D images (the leaflet WSS map; the left heart's aortic WSS, symmetry-plane velocity and pressure and
potential snapshots, :data:`HEART_IMAGES`) exist only for levels that have them
(``results_store.artifacts_for``).
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Query
from fastapi.responses import FileResponse

from api.deps import OwnerDep, SessionDep, SettingsDep
from api.models import Simulation
from api.problems import ProblemError
from api.routes.simulations import SimId, get_owned
from api.schemas import Metrics, Timeseries
from solver.metrics import grading
from worker import results_store

router = APIRouter(prefix="/v1/simulations", tags=["results"])

_NOT_READY: dict[int | str, dict[str, Any]] = {
    409: {"description": "The simulation has not succeeded (yet)."}
}


def _succeeded(session, owner: str, sim_id: str) -> Simulation:
    sim = get_owned(session, owner, sim_id)
    if sim.state != "succeeded" or not sim.result_hash:
        raise ProblemError(
            409,
            "Result not available",
            f"Simulation {sim_id} is {sim.state}; results exist once it has succeeded.",
            state=sim.state,
        )
    return sim


def _file(settings, sim: Simulation, artifact: str, media_type: str, filename: str) -> FileResponse:
    path = results_store.artifact_path(settings.results_dir, sim.result_hash or "", artifact)
    if not path.is_file():
        why = results_store.recorded_error(settings.results_dir, sim.result_hash or "", artifact)
        if why is not None:
            raise ProblemError(
                409, "Result not available", f"{why}. The rest of simulation {sim.id}'s result is available.",
                state=sim.state,
            )
        raise ProblemError(
            409,
            "Result not available",
            f"The {filename} of simulation {sim.id} is missing from the results store.",
            state=sim.state,
        )
    return FileResponse(
        path,
        media_type=media_type,
        filename=filename,
        headers={
            "Cache-Control": "private, max-age=31536000, immutable",
            "ETag": f'"{sim.result_hash}-{artifact}"',
        },
    )


@router.get("/{sim_id}/metrics", response_model=Metrics, responses=_NOT_READY)
def get_metrics(sim_id: SimId, owner: OwnerDep, session: SessionDep) -> Metrics:
    """Scalar metrics (units in names) with their guideline grades and the guideline thresholds
    behind them, inputs, model and version."""
    sim = _succeeded(session, owner, sim_id)
    return Metrics(simulation_id=sim.id, **{**(sim.summary or {}), "thresholds": grading.thresholds()})


def _downsample(t: np.ndarray, series: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    if len(t) <= n:
        return series
    tt = np.linspace(float(t[0]), float(t[-1]), n)
    return {k: (tt if k == "t_s" else np.interp(tt, t, v)) for k, v in series.items()}


@router.get("/{sim_id}/timeseries", response_model=Timeseries, responses=_NOT_READY)
def get_timeseries(
    sim_id: SimId,
    owner: OwnerDep,
    session: SessionDep,
    settings: SettingsDep,
    max_points: Annotated[
        int | None, Query(ge=10, le=20000, description="Resample to this many points.")
    ] = None,
    names: Annotated[
        str | None, Query(max_length=2000, description="Comma-separated series to return.")
    ] = None,
) -> Timeseries:
    """The last beat's time series (``t_s`` plus pressures, volumes, flows), optionally resampled."""
    from solver.output.hdf5 import read_result

    sim = _succeeded(session, owner, sim_id)
    path = results_store.artifact_path(settings.results_dir, sim.result_hash or "", "hdf5")
    if not path.is_file():
        raise ProblemError(
            409, "Result not available", f"The result file of {sim.id} is missing.", state=sim.state
        )
    ts = {k: np.asarray(v, dtype=float).ravel() for k, v in read_result(path)["timeseries"].items()}
    if names:
        wanted = [n.strip() for n in names.split(",") if n.strip()]
        unknown = sorted(set(wanted) - set(ts))
        if unknown:
            raise ProblemError(
                422,
                "Invalid request",
                f"unknown series {', '.join(unknown)}; available: {', '.join(sorted(ts))}.",
                errors=[{"field": "names", "message": "unknown series", "allowed": sorted(ts)}],
            )
        ts = {k: ts[k] for k in ["t_s", *wanted] if k in ts}
    original = len(ts["t_s"]) if "t_s" in ts else 0
    if max_points and "t_s" in ts:
        ts = _downsample(ts["t_s"], ts, max_points)
    out = {k: [float(x) if np.isfinite(x) else 0.0 for x in v] for k, v in ts.items()}
    return Timeseries(
        simulation_id=sim.id, points=len(out.get("t_s", [])), original_points=original, series=out
    )


_PNG: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}},
    **_NOT_READY,
}


@router.get("/{sim_id}/wiggers.png", response_class=FileResponse, responses=_PNG)
def get_wiggers(sim_id: SimId, owner: OwnerDep, session: SessionDep, settings: SettingsDep) -> FileResponse:
    """Wiggers diagram (LV, aortic and atrial pressures and LV volume over one beat)."""
    return _file(settings, _succeeded(session, owner, sim_id), "wiggers", "image/png", "wiggers.png")


@router.get("/{sim_id}/pv-loop.png", response_class=FileResponse, responses=_PNG)
def get_pv_loop(sim_id: SimId, owner: OwnerDep, session: SessionDep, settings: SettingsDep) -> FileResponse:
    """LV pressure–volume loop."""
    return _file(settings, _succeeded(session, owner, sim_id), "pv_loop", "image/png", "pv-loop.png")


_IMAGE_RESPONSES: dict[int | str, dict[str, Any]] = {
    **_PNG, 404: {"description": "No such simulation for this key, or its level has no such image."}
}


def _level_image(settings, sim: Simulation, artifact: str, filename: str, what: str) -> FileResponse:
    """A 3D image of ``sim``: 404 when its level has none (``results_store.artifacts_for``)."""
    if artifact not in results_store.artifacts_for(sim.fidelity):
        raise ProblemError(404, "Not found", f"Simulation {sim.id} ran {sim.fidelity}, which has no {what}.")
    return _file(settings, sim, artifact, "image/png", filename)


@router.get("/{sim_id}/leaflet_wss.png", response_class=FileResponse, responses=_IMAGE_RESPONSES)
def get_leaflet_wss(
    sim_id: SimId, owner: OwnerDep, session: SessionDep, settings: SettingsDep
) -> FileResponse:
    """Leaflet wall shear stress map at peak systole (3D valve levels: the three cusps; left-heart levels:
    the five leaflets; 404 for other levels)."""
    sim = _succeeded(session, owner, sim_id)
    return _level_image(settings, sim, "leaflet_wss", "leaflet_wss.png", "leaflet WSS map")


#: The left-heart levels' pictures (worker.render, rendered from the result's /fields/heart):
#: artifact (``results_store.ARTIFACTS``) -> (route file name, what it shows).
HEART_IMAGES = {
    "aorta_wss": ("aorta_wss.png", "aortic wall shear stress map at peak systole"),
    "plane_velocity": ("plane_velocity.png",
                       "speed and velocity vectors on the symmetry plane at peak systole"),
    "plane_pressure": ("plane_pressure.png", "pressure map on the symmetry plane at peak systole"),
    "potential": ("potential.png", "transmembrane potential snapshots after the His stimulus"),
}


def _heart_image_route(artifact: str, filename: str, what: str) -> None:
    def get_image(sim_id: SimId, owner: OwnerDep, session: SessionDep, settings: SettingsDep) -> FileResponse:
        return _level_image(settings, _succeeded(session, owner, sim_id), artifact, filename, what)

    get_image.__name__ = f"get_{artifact}"
    router.add_api_route(
        f"/{{sim_id}}/{filename}", get_image, methods=["GET"], response_class=FileResponse,
        responses=_IMAGE_RESPONSES, name=f"get_{artifact}", summary=f"{what[0].upper()}{what[1:]}",
        description=f"The {what} (left-heart levels 3d-coarse and 3d-medium only; 404 for other levels).",
    )


for _artifact, (_filename, _what) in HEART_IMAGES.items():
    _heart_image_route(_artifact, _filename, _what)


@router.get(
    "/{sim_id}/result.h5",
    response_class=FileResponse,
    responses={
        200: {"content": {"application/x-hdf5": {"schema": {"type": "string", "format": "binary"}}}},
        **_NOT_READY,
    },
)
def get_hdf5(sim_id: SimId, owner: OwnerDep, session: SessionDep, settings: SettingsDep) -> FileResponse:
    """The full result in the project's HDF5 schema (solver.output.hdf5)."""
    return _file(settings, _succeeded(session, owner, sim_id), "hdf5", "application/x-hdf5", "result.h5")
