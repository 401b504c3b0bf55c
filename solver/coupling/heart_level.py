"""The coupled left heart as fidelity levels: ``3d-coarse`` (2.5 mm) and ``3d-medium`` (2.0 mm).

Wraps :func:`solver.coupling.heart_run.run_heart` (EP -> active tension -> immersed myocardium <->
blood <-> rigid atrium, aorta and base, reduced-order mitral and aortic leaflets, 0D venous
reservoir and Windkessel; :mod:`solver.coupling.heart_scene`) over ``BEATS`` beats from rest and
packages the records as the :class:`solver.result.SimulationResult` every level returns:

- ``timeseries``: the kept beats phase-averaged (:func:`solver.metrics.beat3d.beat_metrics`), under
  the 0D level's names (``P_LV_mmHg``, ``P_Ao_mmHg``, ``P_LA_mmHg``, ``V_LV_mL``, ``Q_aortic_mL_per_s``,
  ...), so the Wiggers diagram and the PV loop are the 3D run's own;
- ``metrics``: ``beat_metrics``' scalars (the 0D level's names where the quantity is the same);
- ``fields["heart_timeseries"]``: every fluid step's sample; ``fields["heart_snapshot"]``: the kept beat's
  peak-systole WSS on the aorta and the leaflets, the symmetry plane's velocity and pressure, the
  transmembrane potential snapshots (:class:`solver.coupling.heart_snapshot.HeartSnapshot`, written by
  :mod:`solver.output.heart_fields`), and from them the metrics ``max_wss_aorta_Pa`` and
  ``max_wss_leaflets_Pa``;
- ``convergence``: beats run and kept, steps, cells, the beat-to-beat spread of each metric.

Checkpoints: the worker passes ``checkpoint_path`` (``<results>/checkpoints/<content hash>.npz``); a
re-queued job resumes from it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from solver import __version__
from solver.case import Case
from solver.result import SimulationResult

if TYPE_CHECKING:
    from solver.coupling.heart_scene import HeartSceneParameters

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]

#: Grid spacing (mm) of each registered level.
RESOLUTIONS_MM = {"3d-coarse": 2.5, "3d-medium": 2.0}
#: Beats run from rest; the first is discarded by the metrics.
BEATS = 2
#: The aortic side built this many millimetres wider in radius than the anatomy asks, at every grid
#: (:attr:`solver.coupling.heart_scene.HeartSceneParameters.aortic_hydraulic_offset_cells` is this over
#: the spacing), so that both levels see the same built anatomy and their difference is the grid's alone.
#: ``benchmarks/heart_lumen_profile.py`` (normal case from rest to its peak ejection at 0.29 s, 2.5 mm):
#: 6 mm below the annulus the plug that carries the flux at the core velocity had a radius 0.83 cells
#: short of the wall markers' (7.9 of 10 mm; the real boundary layer there is about 0.1 cells), so the
#: lumen the blood saw was 0.8 of the radius built; built 0.6 cells wider the plug's radius was 9.3 mm
#: (0.93 of the asked 10; the deficit 0.88 cells) and the peak flow rose from 459 to 689 mL/s, the
#: vena contracta's flux over the peak velocity from 0.98 to 1.59 cm^2. 0.6 is the most the default
#: anatomy takes at 2.5 mm before the root meets the atrium. In millimetres that is 1.5 mm: 0.6 cells at
#: 2.5 mm, 0.75 at 2.0 mm (where 0.8 meets the atrium). At 2.0 mm, against 0.6 cells there, it moved the
#: mild case's jet from 3.06 to 2.83 m/s (docs/left-heart.md, "The second resolution, two beats").
HYDRAULIC_OFFSET_MM = 1.5

MODEL_NAME = ("left heart, 3D FSEI (monodomain EP, Nash-Panfilov tension, Guccione myocardium immersed "
              "in the blood (Peskin type), rigid LA / base, a rigid aorta with its compliance as a sink "
              "over the lumen, reduced-order mitral and aortic leaflets with the frozen calcified band, "
              "pulmonary venous reservoir and Windkessel ends)")


def scene_parameters(spacing_mm: float) -> HeartSceneParameters:
    """The scene the heart levels run at ``spacing_mm``."""
    from solver.coupling.heart_scene import HeartSceneParameters

    return HeartSceneParameters(spacing_mm=spacing_mm,
                                aortic_hydraulic_offset_cells=HYDRAULIC_OFFSET_MM / spacing_mm)


#: Anatomy parameters added after results were computed, each at the value that builds the earlier
#: anatomy exactly (the same code path, bit for bit): left out of :func:`model_defaults` at that
#: value, so that adding one does not re-address the results it leaves as they were.
NEUTRAL_GEOMETRY: dict[str, float] = {"lvot_flare_mm": 0.0}


def scene_defaults(params: HeartSceneParameters) -> dict[str, Any]:
    """``params`` as the plain data hashed into the fingerprint, less the neutral anatomy parameters
    (:data:`NEUTRAL_GEOMETRY`)."""
    from dataclasses import asdict

    doc = asdict(params)
    geo = doc["geometry"]
    for name, neutral in NEUTRAL_GEOMETRY.items():
        if geo.get(name) == neutral:
            del geo[name]
    return doc


def model_defaults(fidelity: str) -> dict[str, Any]:
    """What shapes a heart level's result besides the Case
    (:attr:`solver.fidelity.FidelityLevel.model_defaults`): the scene's parameters (anatomy included),
    the EP set-up with its ionic models' parameters, the valves' calibration, the lumped ends' defaults
    and the beats run."""
    from dataclasses import asdict

    from solver.circulation.parameters import ModelParams
    from solver.coupling import heart_valves as hv
    from solver.coupling.valve_in_root import cusp_constants
    from solver.electrophysiology.heart import HeartEPParameters
    from solver.electrophysiology.ionic import get_ionic_model

    ep = HeartEPParameters()
    ionic = {m: get_ionic_model(m).params for m in (ep.lv_ionic_model, ep.la_ionic_model)}
    valves = {"mitral_opening_pressure_mmHg": hv.MITRAL_OPENING_PRESSURE_MMHG, **cusp_constants()}
    scene = scene_defaults(scene_parameters(RESOLUTIONS_MM[fidelity]))
    return {"scene": scene, "ep": asdict(ep), "ionic": ionic, "valves": valves, "ends": asdict(ModelParams()),
            "beats": BEATS}


def run_heart_level(case: Case, fidelity: str, spacing_mm: float, progress: ProgressFn | None = None,
                    should_cancel: CancelFn | None = None, checkpoint_path: str | Path | None = None,
                    beats: int = BEATS) -> SimulationResult:
    """Run the coupled scene at ``spacing_mm`` over ``beats`` beats and return it as ``fidelity``."""
    from solver.coupling.heart_run import run_heart
    from solver.coupling.heart_scene import MMHG
    from solver.coupling.heart_snapshot import HeartSnapshot
    from solver.metrics.beat3d import SERIES as METRIC_SERIES
    from solver.metrics.beat3d import beat_metrics
    from solver.output.heart_fields import heart_fields_writer, wss_summary_Pa
    from solver.output.provenance import provenance

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    if checkpoint_path is not None:
        Path(checkpoint_path).parent.mkdir(parents=True, exist_ok=True)
    period_s = 60.0 / case.heart_rate_bpm
    snapshot = HeartSnapshot(t_from_s=(beats - 1) * period_s)  # the kept (last) beat
    params = scene_parameters(spacing_mm)
    run = run_heart(case, beats=float(beats), params=params,
                    progress=progress, should_cancel=should_cancel, checkpoint_path=checkpoint_path,
                    observers=[snapshot])
    series = run.series()
    sc = run.scene
    period = float(sc.sensors["period_s"])
    r_a = 0.5e-3 * sc.heart.params.aortic_diameter_mm
    out = beat_metrics({k: series[k] for k in METRIC_SERIES}, period, discard_beats=1,
                       lvot_area_m2=float(np.pi * r_a * r_a))
    cpu = time.process_time() - cpu0
    resumed_s = run.resumed_from_s  # a re-queued job's CPU time covers only what it ran after its checkpoint
    convergence: dict[str, Any] = {
        "kind": f"{beats} beats from rest, the first discarded, the rest phase-averaged",
        "beats_run": beats,
        "beats_used": out["beats_used"],
        "resolution_mm": spacing_mm,
        "cells": list(sc.box.cells),
        "fluid_steps": int(len(series["t_s"])),
        "cpu_s": cpu,
        "cpu_s_per_beat": cpu * period / max(beats * period - resumed_s, 1e-9),
        "resumed_from_s": resumed_s,
        "metrics_beat_std": out.get("metrics_beat_std", {}),
        "flags": out.get("flags", {}),
        "windkessel_end_mmHg": float(series["p_wk_Pa"][-1] / MMHG),
    }
    ts = {k: np.asarray(v, dtype=float) for k, v in out["wiggers"].items() if k != "phase"}
    metrics = {k: float(v) for k, v in out["metrics"].items()}
    snap = snapshot.fields()
    if snapshot.taken:
        metrics.update({k: v for k, v in wss_summary_Pa(snap).items() if np.isfinite(v)})
    convergence["peak_snapshot"] = {"time_s": snap["peak"]["time_s"] if snapshot.taken else None,
                                    "updates": snapshot.n_snapshots,
                                    "wall_s": snapshot.snapshot_wall_s}
    fields: dict[str, Any] = {"heart_timeseries": series, "heart_snapshot": snap,
                              "_writer": _fields_writer(series, heart_fields_writer(snap))}
    if progress is not None:
        progress(1.0, "done")
    return SimulationResult(
        case=case, fidelity=fidelity, model=MODEL_NAME, solver_version=__version__, timeseries=ts,
        metrics=metrics, grades=out["grades"], convergence=convergence, events={},
        provenance=provenance(time.perf_counter() - t0), fields=fields,
    )


def _fields_writer(series: dict[str, np.ndarray], snapshot_writer: Callable[[Any], None] | None = None
                   ) -> Callable[[Any], None]:
    """Writes every step's sample under ``/fields/heart/timeseries`` of the result's HDF5 file, then the
    snapshot's fields (``snapshot_writer``, :func:`solver.output.heart_fields.heart_fields_writer`)."""

    def write(group: Any) -> None:
        ts = group.require_group("heart").create_group("timeseries")
        for k, v in series.items():
            ts.create_dataset(k, data=np.asarray(v, dtype=float), compression="gzip")
        if snapshot_writer is not None:
            snapshot_writer(group)

    return write


def run_3d_coarse(case: Case, progress: ProgressFn | None = None, should_cancel: CancelFn | None = None,
                  checkpoint_path: str | Path | None = None) -> SimulationResult:
    """Fidelity ``3d-coarse``: the coupled left heart at 2.5 mm over two beats."""
    return run_heart_level(case, "3d-coarse", RESOLUTIONS_MM["3d-coarse"], progress, should_cancel,
                           checkpoint_path)


def run_3d_medium(case: Case, progress: ProgressFn | None = None, should_cancel: CancelFn | None = None,
                  checkpoint_path: str | Path | None = None) -> SimulationResult:
    """Fidelity ``3d-medium``: the coupled left heart at 2.0 mm over two beats."""
    return run_heart_level(case, "3d-medium", RESOLUTIONS_MM["3d-medium"], progress, should_cancel,
                           checkpoint_path)
