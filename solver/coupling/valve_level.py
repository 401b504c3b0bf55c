"""The valve-in-root scene as fidelity levels: ``3d-valve-coarse``, ``3d-valve-medium``, ``3d-valve-fine``.

Wraps :func:`solver.coupling.valve_in_root.run_valve_in_root` (one systole of the aortic valve in its
root, cusps moved by the flow, LV elastance and Windkessel from the 0D model around it: ``SCENE_OPTIONS``)
and packages its dict as the same
:class:`solver.result.SimulationResult` the 0D level returns:

- ``metrics``: the scene's own scalars, under the 0D level's names where the quantity is the same
  (``jet_velocity_peak_m_per_s``, ``tpd_mean_mmHg``, ``tpd_peak_mmHg``) and ``ava_cm2`` = the scene's
  GEOMETRIC orifice area (``goa_cm2``, the projected open area of the cusps at the largest opening;
  the 0D level's ``ava_cm2`` is an effective area, so the two are not the same quantity); leaflet WSS
  (``leaflet_wss_max_Pa``, ``_p99_Pa``, ``_mean_Pa``) and the scene's diagnostics under their names
  (among them ``eoa_cm2``, the effective area by continuity, ``regurgitant_fraction``, and
  ``p_lv_peak_mmHg`` / ``p_ao_peak_mmHg`` of the lumped LV chamber and Windkessel coupled to the 3D
  drop). No 0D number is passed off as a 3D one: peak pressures, volumes and stroke volume are not
  offered as outputs of these levels (the mitral valve is closed and the diastole not simulated).
- ``timeseries``: the DRIVING 0D beat (``simulate(case, "0d")``: the initial state and the lumped
  parameters come from it), so the Wiggers diagram and PV loop of a 3D result are those of its 0D
  driver and say so in ``convergence["driver_0d"]``. The scene's own series (one sample per fluid
  step over the run, on their own time axis) are in ``fields["valve_timeseries"]`` and in the
  HDF5 file under ``/fields/valve/timeseries``.
- ``fields``: leaflet meshes and per-face WSS at peak flow, written to HDF5 by
  :func:`solver.output.fields3d.valve_fields_writer`.
- the level's measured error comes with :meth:`SimulationResult.accuracy` (``solver/data/fidelities.json``,
  written by ``benchmarks/validate_3d_levels.py``).

Aortic wall WSS (``wss_aorta``): the root wall above the annulus (sinuses, STJ, the first 12 mm of the
ascending aorta; no arch), lumen side, at peak flow (``aortic_wss_max_Pa`` / ``_p99_Pa`` / ``_mean_Pa``).

Cost: one systole (the ejection of one beat), not a whole beat; the diastole is not simulated.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from solver import __version__
from solver.case import Case
from solver.result import SimulationResult

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]

#: Grid spacing (mm) of each registered level.
RESOLUTIONS_MM = {"3d-valve-coarse": 2.5, "3d-valve-medium": 2.0, "3d-valve-fine": 1.25}

#: The scene's metric -> the name a 0D result uses for the same quantity.
SAME_AS_0D = {"goa_cm2": "ava_cm2"}

#: The scene configuration the 3D levels run (``docs/validation-valve.md``, row "fsi"): flow-driven cusps
#: (one opening coordinate each, hinge x the Case's stiffness), the LV elastance + LVOT inertance upstream
#: and the 0D Windkessel downstream (:mod:`solver.coupling.lumped`), third-order upwind-biased advection
#: with blood's viscosity; from 5 ms before the 0D opening to 80 ms after its closure (regurgitation).
SCENE_OPTIONS: dict[str, Any] = {"leaflets": "fsi", "inflow": "lumped", "lead_s": 0.005, "tail_s": 0.08,
                                 "advection": "upwind3", "viscosity_m2_per_s": 3.5e-6}

#: Fraction of the progress bar given to the 0D driver.
_DRIVER_SHARE = 0.05

MODEL_NAME = ("valve in root, 3D (incompressible flow, rigid immersed-boundary root, KINEMATIC cusps "
              "opened by the 0D aortic opening state, frozen calcified band; coarse-grid viscosity floor), "
              "driven by the 0D closed-loop left heart over one systole")


def _scaled(progress: ProgressFn | None, lo: float, hi: float, prefix: str) -> ProgressFn | None:
    if progress is None:
        return None

    def report(fraction: float, stage: str) -> None:
        progress(lo + (hi - lo) * min(max(float(fraction), 0.0), 1.0), f"{prefix}{stage}"[:64])

    return report


def run_valve_level(case: Case, fidelity: str, resolution_mm: float, progress: ProgressFn | None = None,
                    should_cancel: CancelFn | None = None, *, window_s: tuple[float, float] | None = None,
                    dt_s: float | None = None) -> SimulationResult:
    """Run the valve-in-root scene at ``resolution_mm`` and return it as fidelity ``fidelity``.

    ``window_s`` / ``dt_s`` are passed to the scene (tests: a short window around peak flow; a too
    large fixed step raises :class:`solver.errors.SolverDiverged`). ``InputError``, ``SolverDiverged``
    and ``Cancelled`` from the 0D driver or the scene propagate unchanged.
    """
    from solver.circulation.run import run_0d
    from solver.coupling.valve_in_root import run_valve_in_root
    from solver.metrics.grading import grade_all
    from solver.output.fields3d import valve_fields_writer
    from solver.output.provenance import provenance

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    driver = run_0d(case, progress=_scaled(progress, 0.0, _DRIVER_SHARE, "0d driver: "),
                    should_cancel=should_cancel)
    out = run_valve_in_root(case, resolution_mm=resolution_mm,
                            progress=_scaled(progress, _DRIVER_SHARE, 0.99, ""),
                            should_cancel=should_cancel, window_s=window_s, dt_s=dt_s, zeroD=driver,
                            **SCENE_OPTIONS)
    scene = out["metrics"]
    metrics = {SAME_AS_0D.get(k, k): float(v) for k, v in scene.items()}
    metrics["goa_cm2"] = float(scene["goa_cm2"])
    info = out["info"]
    cpu = time.process_time() - cpu0
    convergence: dict[str, Any] = {
        "kind": "one systole (the ejection of one beat), no periodic state",
        "window_s": [float(w) for w in info["window_s"]],
        "resolution_mm": float(info["resolution_mm"]),
        "cells": [int(c) for c in info["cells"]],
        "fluid_steps": int(info["steps"]),
        "markers": int(info["markers"]),
        "viscosity_m2_per_s": float(info["viscosity_m2_per_s"]),
        "leaflets": str(info["leaflets"]),
        "cpu_s": cpu,
        # the scene simulates one systole: its cost stands for one beat
        "cpu_s_per_beat": cpu,
        "driver_0d": {
            "fidelity": driver.fidelity,
            "role": "initial LV volume and Windkessel state, the lumped parameters; the result's timeseries "
                    "and events",
            "beats": driver.convergence.get("beats"),
            "metrics": {k: driver.metrics[k] for k in ("jet_velocity_peak_m_per_s", "tpd_mean_mmHg",
                                                         "ava_cm2") if k in driver.metrics},
        },
    }
    fields: dict[str, Any] = {
        "valve_timeseries": {k: np.asarray(v, float) for k, v in out["timeseries"].items()},
        "leaflet_wss_Pa": out["fields"]["leaflet_wss_Pa"],
        "leaflet_face_area_m2": out["fields"]["leaflet_face_area_m2"],
        "leaflet_nodes_peak_m": out["fields"]["leaflet_nodes_peak_m"],
        "leaflet_faces": out["fields"]["leaflet_faces"],
        "wss_time_s": float(out["fields"]["wss_time_s"]),
        **{k: out["fields"][k] for k in ("aorta_wss_Pa", "aorta_wss_wet", "aorta_nodes_m", "aorta_faces")},
    }
    fields["_writer"] = valve_fields_writer(fields)
    if progress is not None:
        progress(1.0, "done")
    return SimulationResult(
        case=case, fidelity=fidelity, model=MODEL_NAME, solver_version=__version__,
        timeseries=driver.timeseries, metrics=metrics, grades=grade_all(metrics), convergence=convergence,
        events=dict(driver.events), provenance=provenance(time.perf_counter() - t0), fields=fields,
    )


def model_defaults(fidelity: str) -> dict[str, Any]:
    """What shapes a valve level's result besides the Case
    (:attr:`solver.fidelity.FidelityLevel.model_defaults`): its resolution, the scene's configuration,
    the cusps' calibration and its 0D driver's defaults."""
    from solver.circulation.run import model_defaults as driver_defaults
    from solver.coupling import valve_in_root as v

    cusps = {"opening_pressure_mmHg": v.OPENING_PRESSURE_MMHG, **v.cusp_constants()}
    return {"resolution_mm": RESOLUTIONS_MM[fidelity], "scene": SCENE_OPTIONS, "cusps": cusps,
            "driver": driver_defaults("0d")}


def run_3d_valve_coarse(case: Case, progress: ProgressFn | None = None,
                        should_cancel: CancelFn | None = None) -> SimulationResult:
    """Fidelity ``3d-valve-coarse``: the valve-in-root scene at 2.5 mm over one systole."""
    name = "3d-valve-coarse"
    return run_valve_level(case, name, RESOLUTIONS_MM[name], progress, should_cancel)


def run_3d_valve_medium(case: Case, progress: ProgressFn | None = None,
                        should_cancel: CancelFn | None = None) -> SimulationResult:
    """Fidelity ``3d-valve-medium``: the valve-in-root scene at 2.0 mm over one systole."""
    name = "3d-valve-medium"
    return run_valve_level(case, name, RESOLUTIONS_MM[name], progress, should_cancel)


def run_3d_valve_fine(case: Case, progress: ProgressFn | None = None,
                      should_cancel: CancelFn | None = None) -> SimulationResult:
    """Fidelity ``3d-valve-fine``: the valve-in-root scene at 1.25 mm over one systole."""
    name = "3d-valve-fine"
    return run_valve_level(case, name, RESOLUTIONS_MM[name], progress, should_cancel)
