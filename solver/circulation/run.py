"""Drive the 0D model to a periodic steady state and package the last beat as a result."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from solver import __version__
from solver.case import Case
from solver.circulation import model as m
from solver.circulation.parameters import (
    BLOOD_DENSITY_KG_M3,
    ChamberParams,
    ModelParams,
    stiffness_opening_limit,
)
from solver.errors import Cancelled, SolverDiverged
from solver.result import SimulationResult


@dataclass(frozen=True)
class Numerics:
    """Time discretisation and periodicity criterion of a 0D run."""

    #: Steps per beat at least this many, and more when needed to keep dt <= max_dt_s.
    steps_per_beat: int = 2000
    #: Largest time step, s (RK4 stability with closed-valve stiffness needs about 0.6 ms).
    max_dt_s: float = 4e-4
    record_points: int = 1000
    #: Periodic state reached when max_i |y_i(end) − y_i(start)| / scale_i < tol over one beat.
    periodic_tol: float = 1e-6
    max_beats: int = 400


MODEL_NAME = ("0D closed-loop left heart (elastance chambers, Mynard valves, Garcia net loss, "
              "3-element Windkessel)")

NUMERICS = {
    "0d": Numerics(),
    # Same model, 200x finer step and 100x tighter periodicity: the reference the 0d level's
    # discretisation error is measured against.
    "0d-reference": Numerics(steps_per_beat=400_000, max_dt_s=2e-6, record_points=1000, periodic_tol=1e-8,
                             max_beats=600),
}


def _norm_hill(tau1: float, tau2: float, m1: float, m2: float, period: float) -> float:
    t = np.linspace(1e-6, period, 20001)
    g1 = (t / tau1) ** m1
    g2 = (t / tau2) ** m2
    return float(np.max(g1 / (1 + g1) / (1 + g2)))


def pack_parameters(case: Case, params: ModelParams | None = None) -> np.ndarray:
    """Fill the kernel's parameter vector for ``case`` (layout in :mod:`solver.circulation.model`)."""
    mp = (params or ModelParams()).with_case(case)
    period = 60.0 / case.heart_rate_bpm
    sc = math.sqrt(period / mp.reference_period_s)
    p = np.zeros(m.NP)
    p[m.P_T] = period

    def chamber(c: ChamberParams, base: int, norm_idx: int) -> None:
        tau1, tau2 = c.tau1_s * sc, c.tau2_s * sc
        p[base:base + 7] = [c.e_min_mmHg_per_mL, c.e_max_mmHg_per_mL, c.v0_mL, tau1, tau2, c.m1, c.m2]
        p[norm_idx] = _norm_hill(tau1, tau2, c.m1, c.m2, period)

    chamber(mp.lv, m.P_LV_EMIN, m.P_LV_NORM)
    chamber(mp.la, m.P_LA_EMIN, m.P_LA_NORM)
    p[m.P_LA_ONSET] = period - mp.av_delay_s * sc
    cm2 = 1e-4
    p[m.P_MV_AMAX] = mp.mitral_area_cm2 * cm2
    p[m.P_MV_AMIN] = mp.closed_area_fraction * mp.mitral_area_cm2 * cm2
    p[m.P_MV_LEN] = mp.mitral_length_cm * 1e-2
    p[m.P_MV_KO] = mp.k_open_mitral_per_mmHg_s
    p[m.P_MV_KC] = mp.k_close_mitral_per_mmHg_s
    p[m.P_AV_AMAX] = case.max_effective_orifice_area_cm2 * cm2
    p[m.P_AV_AMIN] = mp.closed_area_fraction * mp.aortic_annulus_area_cm2 * cm2
    p[m.P_AV_AA] = mp.ascending_aorta_area_cm2 * cm2
    s = case.stiffness_scale
    p[m.P_AV_KO] = mp.k_open_aortic_per_mmHg_s / math.sqrt(s)
    p[m.P_AV_KC] = mp.k_close_aortic_per_mmHg_s / math.sqrt(max(s, 1.0))
    p[m.P_AV_ZMAX] = stiffness_opening_limit(s)
    p[m.P_DP_OPEN] = mp.dp_open_mmHg
    p[m.P_DP_CLOSE] = mp.dp_close_mmHg
    p[m.P_RHO] = BLOOD_DENSITY_KG_M3
    p[m.P_ZC] = mp.characteristic_impedance_mmHg_s_per_mL
    p[m.P_C_ART] = mp.arterial_compliance_mL_per_mmHg
    p[m.P_R_SYS] = mp.systemic_resistance_mmHg_s_per_mL
    p[m.P_C_VEN] = mp.venous_compliance_mL_per_mmHg
    p[m.P_R_PV] = mp.pulmonary_venous_resistance_mmHg_s_per_mL
    return p


def initial_state(p: np.ndarray, params: ModelParams | None = None) -> np.ndarray:
    """A late-diastolic guess: chambers filled, aorta at 80 mmHg, the rest in the venous reservoir."""
    mp = params or ModelParams()
    y = np.zeros(m.NY)
    y[m.V_LA] = 60.0
    y[m.V_LV] = 120.0
    y[m.V_ART] = 80.0 * p[m.P_C_ART]
    y[m.V_VEN] = mp.stressed_volume_mL - y[m.V_LA] - y[m.V_LV] - y[m.V_ART]
    if y[m.V_VEN] <= 0:
        raise SolverDiverged("the stressed blood volume is too small to fill the loop.", cause="setup",
                             kind="input")
    return y


#: Column names of a recorded row, with units.
COLUMNS = (
    ["t_s", "V_LA_mL", "V_LV_mL", "Q_mitral_mL_per_s", "Q_aortic_mL_per_s", "zeta_mitral", "zeta_aortic",
     "V_arterial_mL", "V_venous_mL"]
    + ["P_LA_mmHg", "P_LV_mmHg", "P_Ao_mmHg", "P_arterial_mmHg", "P_venous_mmHg", "EOA_aortic_m2",
       "EOA_mitral_m2", "Q_pulmonary_venous_mL_per_s", "Q_systemic_mL_per_s"]
)


def _state_scales(rec: np.ndarray) -> np.ndarray:
    """Per-state scale for the periodicity criterion: the state's range over the beat, floored."""
    states = rec[:, 1:1 + m.NY]
    span = states.max(axis=0) - states.min(axis=0)
    floor = np.array([1.0, 1.0, 1.0, 1.0, 1e-2, 1e-2, 1.0, 1.0])
    return np.maximum(span, floor)


def simulate_beats(case: Case, numerics: Numerics = Numerics(), params: ModelParams | None = None,
                   progress: Callable[[float, str], None] | None = None,
                   should_cancel: Callable[[], bool] | None = None) -> tuple[np.ndarray, dict]:
    """Run beats until periodic; return the last beat's record and the convergence report."""
    p = pack_parameters(case, params)
    y = initial_state(p, params)
    period = p[m.P_T]
    n = max(numerics.steps_per_beat, math.ceil(period / numerics.max_dt_s))
    dt = period / n
    rec_every = max(1, n // numerics.record_points)
    rec = np.zeros((n // rec_every + 1, 1 + m.NY + m.NAUX))
    work = m.new_work()
    etab = m.make_table(p, 0.0, dt, n)
    y_start = np.empty_like(y)
    change = math.inf
    history: list[float] = []
    for beat in range(1, numerics.max_beats + 1):
        if should_cancel is not None and should_cancel():
            raise Cancelled(f"cancelled at beat {beat}")
        y_start[:] = y
        code = m.integrate(y, p, etab, dt, n, rec, rec_every, work)
        if code:
            step = code - 1
            raise SolverDiverged(
                f"0D state became non-finite at beat {beat}, t = {step * dt:.4f} s into the beat.",
                step=(beat - 1) * n + step, time_s=(beat - 1) * period + step * dt, cause="nan")
        if np.min(rec[:, 1 + m.V_LV]) <= 0 or np.min(rec[:, 1 + m.V_LA]) <= 0:
            raise SolverDiverged(
                f"a chamber volume became negative at beat {beat}: the inputs drive the model outside "
                "its physiological range.", step=beat * n, time_s=beat * period, cause="unphysical",
                kind="input")
        change = float(np.max(np.abs(y - y_start) / _state_scales(rec)))
        history.append(change)
        if progress is not None:
            # Convergence is roughly geometric: report progress on a log scale towards tol.
            frac = min(0.99, max(beat / numerics.max_beats,
                                 math.log(max(history[0], 1e-300) / max(change, 1e-300))
                                 / max(math.log(max(history[0], 1e-300) / numerics.periodic_tol), 1e-9)))
            progress(frac, f"beat {beat}")
        if change < numerics.periodic_tol and beat >= 3:
            break
    else:
        raise SolverDiverged(
            f"no periodic state after {numerics.max_beats} beats (beat-to-beat change {change:.2e}, "
            f"tolerance {numerics.periodic_tol:.0e}).", step=numerics.max_beats * n,
            time_s=numerics.max_beats * period, cause="no-periodic-state")
    return rec, {
        "beats": beat,
        "periodic_tol": numerics.periodic_tol,
        "final_beat_change": change,
        "steps_per_beat": n,
        "dt_s": dt,
        "integrator": "rk4-fixed",
    }


def timeseries_from_record(rec: np.ndarray) -> dict[str, np.ndarray]:
    ts = {name: np.ascontiguousarray(rec[:, i]) for i, name in enumerate(COLUMNS)}
    ts["EOA_aortic_cm2"] = ts.pop("EOA_aortic_m2") * 1e4
    ts["EOA_mitral_cm2"] = ts.pop("EOA_mitral_m2") * 1e4
    return ts


#: Metrics that get a per-result Richardson error estimate.
ESTIMATED_METRICS = ("jet_velocity_peak_m_per_s", "tpd_mean_mmHg", "ava_cm2", "lv_pressure_peak_mmHg",
                     "aortic_pressure_peak_mmHg", "stroke_volume_mL")


def richardson_estimate(case: Case, rec: np.ndarray, numerics: Numerics, metrics: dict[str, float],
                        params: ModelParams, observed_order: float = 1.0) -> dict[str, float]:
    """Relative discretisation error of each metric from one extra beat at half the step.

    The beat is re-run from the periodic state's start with dt/2; for an observed order p the
    error of the dt result is |m(dt) − m(dt/2)| · 2^p / (2^p − 1) (p = 1 over a whole beat: the
    valve switches are discontinuities of the right-hand side).
    """
    from solver.metrics.hemodynamics import compute_metrics

    p = pack_parameters(case, params)
    period = p[m.P_T]
    n = 2 * max(numerics.steps_per_beat, math.ceil(period / numerics.max_dt_s))
    rec_every = max(1, n // numerics.record_points)
    fine = np.zeros((n // rec_every + 1, 1 + m.NY + m.NAUX))
    y = rec[0, 1:1 + m.NY].copy()
    if m.integrate(y, p, m.make_table(p, 0.0, period / n, n), period / n, n, fine, rec_every, m.new_work()):
        return {}
    fine_metrics, _ = compute_metrics(timeseries_from_record(fine), case, params)
    factor = 2.0**observed_order / (2.0**observed_order - 1.0)
    return {k: factor * abs(metrics[k] - fine_metrics[k]) / max(abs(metrics[k]), 1e-12)
            for k in ESTIMATED_METRICS}


def _run(case: Case, fidelity: str, progress=None, should_cancel=None) -> SimulationResult:
    from solver.metrics.grading import grade_all
    from solver.metrics.hemodynamics import compute_metrics
    from solver.output.provenance import provenance

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    params = ModelParams()
    rec, conv = simulate_beats(case, NUMERICS[fidelity], params, progress, should_cancel)
    ts = timeseries_from_record(rec)
    metrics, events = compute_metrics(ts, case, params)
    if fidelity == "0d":
        conv["time_step_error_estimate"] = richardson_estimate(case, rec, NUMERICS[fidelity], metrics, params)
    wall = time.perf_counter() - t0
    conv["cpu_s"] = time.process_time() - cpu0
    conv["cpu_s_per_beat"] = conv["cpu_s"] / conv["beats"]
    if progress is not None:
        progress(1.0, "done")
    return SimulationResult(
        case=case, fidelity=fidelity,
        model=MODEL_NAME,
        solver_version=__version__, timeseries=ts, metrics=metrics, grades=grade_all(metrics),
        convergence=conv, events=events, provenance=provenance(wall),
    )


def model_defaults(fidelity: str) -> dict[str, Any]:
    """What shapes a ``fidelity`` (0d, 0d-reference) result besides the Case: the lumped parameters'
    defaults and the level's numerics (:attr:`solver.fidelity.FidelityLevel.model_defaults`)."""
    return {"params": asdict(ModelParams()), "numerics": asdict(NUMERICS[fidelity])}


def run_0d(case: Case, progress=None, should_cancel=None) -> SimulationResult:
    """Fidelity ``0d``."""
    return _run(case, "0d", progress, should_cancel)


def run_0d_reference(case: Case, progress=None, should_cancel=None) -> SimulationResult:
    """Fidelity ``0d-reference``: the 0d model converged in time step and periodicity."""
    return _run(case, "0d-reference", progress, should_cancel)
