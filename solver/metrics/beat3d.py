"""Clinical metrics of a coupled 3D left-heart run from its per-step probe records.

The coupled run records one sample per fluid step (unequal Δt): pressure probes in LA, LV and
aorta, the mitral and aortic flow rates, LV and LA volumes, the kinetic energy K(t) of LV+LA+
aorta, the peak speed in the aortic root (the vena-contracta jet), the geometric aortic orifice
area, the mean axial LVOT velocity and the inlet/outlet flows. :func:`beat_metrics` turns them
into the numbers :func:`solver.metrics.hemodynamics.compute_metrics` gives for the 0D level,
under the same key names where the quantity is the same, plus the 3D-only ones.

Definitions (all integrals trapezoidal on the recorded samples, so unequal Δt is weighted by
time; beat and valve-event boundaries are inserted by linear interpolation, so a window average
is exact for a piecewise-linear record):

- Beats are the windows [t0 + kT, t0 + (k+1)T); the first ``discard_beats`` are dropped, every
  whole beat after them is kept, and each scalar is the mean over the kept beats (its
  beat-to-beat standard deviation is returned beside it). The run should start in diastole
  (at the atrial stimulus) so that no ejection straddles a beat boundary; one that does is
  flagged (``systole_cut_by_beat_boundary``).
- Systole is the forward-aortic-flow interval around the beat's peak aortic flow, from the
  zero crossing of q_AV before the peak to the first one after it (leakage blips of a closed
  valve elsewhere in the beat are not systole).
- ``aortic_pressure_systolic_mmHg`` is the highest aortic pressure over systole (the ejection),
  ``aortic_pressure_peak_mmHg`` over the whole beat: the two differ by the spike at cusp closure when
  the closing cusps stop the back-flow in a rigid aorta (a water-hammer, 234 mmHg at 2.5 mm).
- Pressures are probe values in mmHg plus ``reference_mmHg`` (the 3D pressure is defined up to
  a constant; the 0D level supplies it). Differences (TPD) do not carry the reference.
- ``tpd_net_mean_mmHg`` / ``tpd_net_peak_mmHg``: the probe drop P_LV − P_Ao, time-weighted mean
  and maximum over systole (what a catheter pull-back measures; how much pressure recovery it
  includes depends on where the aortic probe sits).
- ``tpd_mean_mmHg`` / ``tpd_peak_mmHg``: simplified Bernoulli ρ/2 v_jet² from the 3D jet speed,
  time-weighted mean and maximum over systole — the Doppler gradient the guidelines grade and
  the quantity the 0D level stores under these keys; ``tpd_expanded_mean_mmHg`` subtracts the
  LVOT velocity, ρ/2 (v_jet² − v_LVOT²). (The 0D level averages over its Doppler envelope,
  flow ≥ 10 % of peak; here the whole forward-flow interval is averaged, time-weighted.)
- ``jet_velocity_peak_m_per_s``: maximum jet speed over systole.
- ``ava_geometric_cm2``: maximum geometric orifice area in the beat. ``ava_continuity_cm2`` =
  ``ava_cm2`` (the graded AVA): forward systolic volume / VTI of the jet (∫Q dt / ∫v dt, the
  0D level's continuity definition). ``ava_continuity_lvot_cm2``: echo continuity
  A_LVOT · VTI_LVOT / VTI_jet (:func:`solver.metrics.flow3d.continuity_eoa`) when
  ``lvot_area_m2`` is given.
- Volumes: ``stroke_volume_mL`` = EDV − ESV (max/min V_LV), ``stroke_volume_forward_mL`` =
  ∫ max(q_AV, 0) dt, regurgitant volume ∫ max(−q_AV, 0) dt and its fraction of the forward
  volume, EF = SV / EDV, cardiac output SV · HR (and from the aortic outlet flow). The volume
  balances V_LV(end) − V_LV(start) − ∫(q_MV − q_AV) dt and the same for the LA with q_in are
  returned as a conservation check of the immersed-boundary run.
- K(t): systolic peak (maximum over systole) and its time; the E and A waves are found on the
  phase-averaged record, in the diastolic window between the end of one ejection and the start
  of the next (wrapping around the beat): E is the highest point of q_MV and A the highest
  point of a second hump separated from it by a dip of at least ``EA_PROMINENCE`` of the peak
  and itself at least that far above zero (the earlier of the two is E). K's E and A peaks are
  the highest points of K rising out of a dip of the same relative depth in [mitral opening,
  diastasis] and [diastasis, mitral closure] (mitral open: q_MV above ``MITRAL_OPEN_FRACTION`` of
  its peak). Peaks are refined by a parabola through the three grid points. A wave not found is
  NaN in ``waves`` with its ``*_found`` flag False (E/A fused, no atrial kick) and is left out of
  ``metrics``, which holds finite numbers only.
- Wiggers arrays: every record phase-averaged over the kept beats on a uniform phase grid
  (:func:`solver.metrics.flow3d.phase_average`), in the units of ``SimulationResult.timeseries``.

Not the paper's: the paper reports TPD and K(t) from its probes and volume integrals without
stating the averaging windows; the windows above are this module's choice. Systole is found
from the sign of q_AV alone: a record whose aortic flow dips below zero inside the ejection
(valve flutter) gets the shorter interval around the peak.

Measured on the analytic test records (tests/solver/metrics/test_beat3d.py, uneven steps of
0.4-1.6 ms): stroke volumes within 1.2e-5 relative of the closed forms (the trapezoid's own
error), TPD means, continuity AVA and mean pressures within 1e-4, ejection time within 1e-5 s,
E/A peaks of q_MV and K within 1e-3 and their times within 2 ms; with 1 % per-step noise on q_MV
and K, E and A still found, peaks within 1.3 %. 2.5·10^5 samples (5 beats of 5·10^4 steps) take
0.07 s (load 2.3 on 2 cores).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from solver.errors import InputError
from solver.metrics.flow3d import continuity_eoa, phase_average
from solver.metrics.grading import grade_all
from solver.metrics.hemodynamics import DEFAULT_BSA_M2, MMHG_PA, RHO

#: The records a coupled run hands over, SI units, one sample per fluid step.
SERIES = (
    "t_s", "p_la_Pa", "p_lv_Pa", "p_ao_Pa", "q_mv_m3_per_s", "q_av_m3_per_s", "v_lv_m3", "v_la_m3",
    "ke_J", "jet_m_per_s", "goa_m2", "lvot_velocity_m_per_s", "q_out_m3_per_s", "q_in_m3_per_s",
)
#: Second hump of q_MV (or K) must rise out of a dip at least this fraction of the peak.
EA_PROMINENCE = 0.1
#: The mitral valve counts as open while q_MV exceeds this fraction of its diastolic peak.
MITRAL_OPEN_FRACTION = 0.05
#: Phase-grid points per beat for the E/A detection.
N_PHASE_DETECT = 2000

# Row of each record in the stacked, unit-converted matrix, and its Wiggers name and scale.
_ROWS: tuple[tuple[str, str, float], ...] = (
    ("p_la_Pa", "P_LA_mmHg", 1.0 / MMHG_PA),
    ("p_lv_Pa", "P_LV_mmHg", 1.0 / MMHG_PA),
    ("p_ao_Pa", "P_Ao_mmHg", 1.0 / MMHG_PA),
    ("q_mv_m3_per_s", "Q_mitral_mL_per_s", 1e6),
    ("q_av_m3_per_s", "Q_aortic_mL_per_s", 1e6),
    ("v_lv_m3", "V_LV_mL", 1e6),
    ("v_la_m3", "V_LA_mL", 1e6),
    ("ke_J", "K_mJ", 1e3),
    ("jet_m_per_s", "jet_velocity_m_per_s", 1.0),
    ("goa_m2", "GOA_aortic_cm2", 1e4),
    ("lvot_velocity_m_per_s", "V_LVOT_m_per_s", 1.0),
    ("q_out_m3_per_s", "Q_outlet_mL_per_s", 1e6),
    ("q_in_m3_per_s", "Q_inlet_mL_per_s", 1e6),
)
(PLA, PLV, PAO, QMV, QAV, VLV, VLA, KE, JET, GOA, LVOT, QOUT, QIN) = range(len(_ROWS))
_PRESSURES = (PLA, PLV, PAO)


def _validated(series: dict[str, np.ndarray], period_s: float, discard_beats: int,
               reference_mmHg: float, lvot_area_m2: float | None) -> tuple[np.ndarray, np.ndarray, int]:
    """Time axis, the records stacked in clinical units (rows ``_ROWS``), whole beats recorded."""
    missing = [k for k in SERIES if k not in series]
    if missing:
        raise InputError(f"series {', '.join(repr(k) for k in missing)} missing from the 3D record",
                         field=missing[0])
    arrays = {}
    for k in SERIES:
        a = np.asarray(series[k], dtype=float)
        if a.ndim != 1:
            raise InputError(f"series {k!r} must be one-dimensional, got shape {a.shape}", field=k)
        arrays[k] = a
    n = arrays["t_s"].size
    for k in SERIES:
        if arrays[k].size != n:
            raise InputError(f"series {k!r} has {arrays[k].size} samples, t_s has {n}", field=k)
        if not np.all(np.isfinite(arrays[k])):
            i = int(np.flatnonzero(~np.isfinite(arrays[k]))[0])
            raise InputError(f"series {k!r} has a NaN or infinite value at sample {i}", field=k)
    if not (math.isfinite(period_s) and period_s > 0):
        raise InputError(f"period_s must be positive, got {period_s}", field="period_s")
    if int(discard_beats) != discard_beats or discard_beats < 0:
        raise InputError(f"discard_beats must be a whole number >= 0, got {discard_beats}",
                         field="discard_beats")
    if not math.isfinite(reference_mmHg):
        raise InputError(f"reference_mmHg must be finite, got {reference_mmHg}", field="reference_mmHg")
    if lvot_area_m2 is not None and not (math.isfinite(lvot_area_m2) and lvot_area_m2 > 0):
        raise InputError(f"lvot_area_m2 must be positive, got {lvot_area_m2}", field="lvot_area_m2")
    t = arrays["t_s"]
    if n < 2 or not np.all(np.diff(t) > 0):
        bad = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1 if n >= 2 else 0
        raise InputError(f"t_s must be strictly increasing (fails at sample {bad})", field="t_s")
    # each sample may close a step (a run from rest records t = dt .. N T): a beat short of the record
    # by at most its first sample spacing counts as whole (it ends at the last sample)
    beats = int(math.floor((t[-1] - t[0] + (t[1] - t[0])) / period_s + 1e-9))
    if beats - discard_beats < 1:
        raise InputError(
            f"the record spans {beats} whole beat(s) of {period_s:g} s and the first {discard_beats} "
            f"are discarded: run at least {discard_beats + 1} beats", field="t_s")
    scale = np.array([s for _, _, s in _ROWS])
    x = np.vstack([arrays[k] for k, _, _ in _ROWS]) * scale[:, None]
    x[list(_PRESSURES)] += reference_mmHg
    return t, x, beats


def _at(t: np.ndarray, x: np.ndarray, tq: float) -> np.ndarray:
    """All rows of ``x`` linearly interpolated at time ``tq`` (inside [t0, t-1])."""
    i = int(np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2))
    w = (tq - t[i]) / (t[i + 1] - t[i])
    return x[:, i] * (1.0 - w) + x[:, i + 1] * w


def _window(t: np.ndarray, x: np.ndarray, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples strictly inside (a, b) with the interpolated end points a and b added."""
    i0 = int(np.searchsorted(t, a, side="right"))
    i1 = int(np.searchsorted(t, b, side="left"))
    tw = np.concatenate(([a], t[i0:i1], [b]))
    xw = np.column_stack((_at(t, x, a), x[:, i0:i1], _at(t, x, b)))
    return tw, xw


def _zero_up(t: np.ndarray, q: np.ndarray, i: int) -> float:
    """Time where q crosses zero between samples i (q <= 0) and i + 1 (q > 0), or back."""
    return float(t[i] + (0.0 - q[i]) / (q[i + 1] - q[i]) * (t[i + 1] - t[i]))


def _one_beat(t: np.ndarray, x: np.ndarray, a: float, b: float, k: int, rho: float,
              lvot_area_cm2: float | None) -> tuple[dict[str, float], bool]:
    """Scalars of the beat [a, b] and whether its ejection touches the beat boundary."""
    tw, w = _window(t, x, a, b)
    q = w[QAV]
    ipk = int(np.argmax(q))
    if q[ipk] <= 0:
        raise InputError(f"beat {k} (t = {a:.4g} to {b:.4g} s) has no forward aortic flow",
                         field="q_av_m3_per_s")
    closed = q <= 0
    before = np.flatnonzero(closed[:ipk])
    after = np.flatnonzero(closed[ipk:])
    cut = before.size == 0 or after.size == 0
    t_open = _zero_up(tw, q, int(before[-1])) if before.size else float(tw[0])
    t_close = _zero_up(tw, q, ipk + int(after[0]) - 1) if after.size else float(tw[-1])
    ts, s = _window(tw, w, t_open, t_close)
    sep = t_close - t_open
    period = b - a

    def beat_mean(row: int) -> float:
        return float(np.trapezoid(w[row], tw)) / period

    def sys_mean(y: np.ndarray) -> float:
        return float(np.trapezoid(y, ts)) / sep

    bern = 0.5 * rho * s[JET] ** 2 / MMHG_PA
    bern_expanded = 0.5 * rho * (s[JET] ** 2 - s[LVOT] ** 2) / MMHG_PA
    net = s[PLV] - s[PAO]
    vol_sys = float(np.trapezoid(s[QAV], ts))
    vti = float(np.trapezoid(s[JET], ts))
    if vti <= 0:
        raise InputError(f"beat {k}: the jet speed is zero through the whole ejection", field="jet_m_per_s")
    fwd = float(np.trapezoid(np.maximum(q, 0.0), tw))
    back = float(np.trapezoid(np.maximum(-q, 0.0), tw))
    edv, esv = float(w[VLV].max()), float(w[VLV].min())
    hr = 60.0 / period
    ik = int(np.argmax(s[KE]))
    m: dict[str, float] = {
        "jet_velocity_peak_m_per_s": float(s[JET].max()),
        "tpd_mean_mmHg": sys_mean(bern),
        "tpd_peak_mmHg": float(bern.max()),
        "tpd_expanded_mean_mmHg": sys_mean(bern_expanded),
        "tpd_net_mean_mmHg": sys_mean(net),
        "tpd_net_peak_mmHg": float(net.max()),
        "ava_geometric_cm2": float(w[GOA].max()),
        "ava_continuity_cm2": vol_sys / (100.0 * vti),  # mL / (m·100 cm/m) = cm²
        "stroke_volume_mL": edv - esv,
        "stroke_volume_forward_mL": fwd,
        "stroke_volume_systolic_mL": vol_sys,
        "aortic_regurgitant_volume_mL": back,
        "aortic_regurgitant_fraction": back / fwd,
        "stroke_volume_index_mL_per_m2": (edv - esv) / DEFAULT_BSA_M2,
        "end_diastolic_volume_mL": edv,
        "end_systolic_volume_mL": esv,
        "ejection_fraction": (edv - esv) / edv,
        "cardiac_output_L_per_min": (edv - esv) * hr / 1000.0,
        "cardiac_output_outlet_L_per_min": float(np.trapezoid(w[QOUT], tw)) * hr / 1000.0,
        "lv_pressure_peak_mmHg": float(w[PLV].max()),
        "lv_pressure_min_mmHg": float(w[PLV].min()),
        "lv_end_diastolic_pressure_mmHg": float(w[PLV][int(np.argmax(w[VLV]))]),
        "aortic_pressure_peak_mmHg": float(w[PAO].max()),
        "aortic_pressure_systolic_mmHg": float(s[PAO].max()),  # over the ejection
        "aortic_pressure_diastolic_mmHg": float(w[PAO].min()),
        "aortic_pressure_mean_mmHg": beat_mean(PAO),
        "la_pressure_mean_mmHg": beat_mean(PLA),
        "la_pressure_peak_mmHg": float(w[PLA].max()),
        "lv_stroke_work_J": -float(np.trapezoid(w[PLV], w[VLV])) * MMHG_PA * 1e-6,
        "ejection_time_s": sep,
        "ejection_start_s": t_open - a,
        "kinetic_energy_systolic_peak_mJ": float(s[KE][ik]),
        "kinetic_energy_systolic_peak_time_s": float(ts[ik] - a),
        "kinetic_energy_mean_mJ": beat_mean(KE),
        "lv_volume_balance_error_mL": float(w[VLV, -1] - w[VLV, 0]
                                            - np.trapezoid(w[QMV] - w[QAV], tw)),
        "la_volume_balance_error_mL": float(w[VLA, -1] - w[VLA, 0]
                                            - np.trapezoid(w[QIN] - w[QMV], tw)),
        "heart_rate_bpm": hr,
        "period_s": period,
    }
    if lvot_area_cm2 is not None:
        try:
            m["ava_continuity_lvot_cm2"] = continuity_eoa(lvot_area_cm2, s[LVOT], s[JET], ts)
        except ValueError as exc:
            raise InputError(f"beat {k}: {exc}", field="lvot_velocity_m_per_s") from exc
    mg_net = m["tpd_net_mean_mmHg"]
    if mg_net > 0:
        m["ava_gorlin_cm2"] = (m["cardiac_output_L_per_min"] * 1000.0
                               / (hr * sep * 44.3 * math.sqrt(mg_net)))
    m["ava_cm2"] = m["ava_continuity_cm2"]
    m["zva_mmHg_per_mL_per_m2"] = ((m["aortic_pressure_systolic_mmHg"] + m["tpd_mean_mmHg"])
                                   / m["stroke_volume_index_mL_per_m2"])
    return m, cut


def _refine(y: np.ndarray, i: int) -> tuple[float, float]:
    """Parabola through y[i-1], y[i], y[i+1]: (offset of the vertex in samples, its value)."""
    if i <= 0 or i >= y.size - 1:
        return 0.0, float(y[i])
    lo, mid, hi = y[i - 1], y[i], y[i + 1]
    curv = lo - 2.0 * mid + hi
    if curv >= 0:
        return 0.0, float(mid)
    d = float(np.clip(0.5 * (lo - hi) / curv, -0.5, 0.5))
    return d, float(mid - 0.25 * (lo - hi) * d)


def _hump_after(y: np.ndarray, i: int, depth: float) -> int | None:
    """Highest point after index i that rises at least ``depth`` out of the lowest point between."""
    r = y[i:]
    rise = r - np.minimum.accumulate(r)
    cand = np.flatnonzero(rise >= depth)
    if cand.size == 0:
        return None
    j = i + int(cand[np.argmax(r[cand])])
    return j if j < y.size - 1 else None  # still rising at the window's end: not a peak


def _risen_peak(y: np.ndarray, lo: int, hi: int) -> int | None:
    """Interior maximum of y[lo:hi+1] rising out of a dip of EA_PROMINENCE of its range, or None."""
    seg = y[lo:hi + 1]
    if seg.size < 3:
        return None
    depth = EA_PROMINENCE * float(seg.max() - seg.min())
    if depth <= 0:
        return None
    j = _hump_after(seg, 0, depth)
    if j is None or j == 0:
        return None
    return lo + j


def _waves(t: np.ndarray, q_mv_x: np.ndarray, q_av_x: np.ndarray, ke_x: np.ndarray,
           period: float, discard: int) -> tuple[dict[str, Any], list[str]]:
    """E and A waves of q_MV and K on the phase-averaged beat (NaN and flags where not found)."""
    n = N_PHASE_DETECT
    _, qmv, _ = phase_average(t, q_mv_x, period, n, discard)
    _, qav, _ = phase_average(t, q_av_x, period, n, discard)
    _, ke, _ = phase_average(t, ke_x, period, n, discard)
    nan = float("nan")
    out: dict[str, Any] = {k: nan for k in (
        "mitral_e_peak_mL_per_s", "mitral_e_time_s", "mitral_a_peak_mL_per_s", "mitral_a_time_s",
        "mitral_ea_ratio", "kinetic_energy_e_peak_mJ", "kinetic_energy_e_time_s",
        "kinetic_energy_a_peak_mJ", "kinetic_energy_a_time_s", "kinetic_energy_ea_ratio")}
    out.update(e_wave_found=False, a_wave_found=False, kinetic_energy_e_found=False,
               kinetic_energy_a_found=False)
    notes: list[str] = []
    ipk = int(np.argmax(qav))
    rolled = np.roll(qav, -ipk)
    closed = np.flatnonzero(rolled <= 0)
    if closed.size == 0:
        notes.append("the phase-averaged aortic flow never reverses: no diastole to find E and A in")
        return out, notes
    off = (ipk + int(closed[0])) % n  # first phase point after the ejection
    length = int(closed[-1]) - int(closed[0]) + 1
    y = np.roll(qmv, -off)[:length]
    k = np.roll(ke, -off)[:length]
    dt = period / n

    def when(i: int, d: float) -> float:
        return float(((off + i + d) % n) * dt)

    i1 = int(np.argmax(y))
    ymax = float(y[i1])
    if ymax <= 0:
        notes.append("no forward mitral flow in diastole: no E or A wave")
        return out, notes
    depth = EA_PROMINENCE * ymax
    right = _hump_after(y, i1, depth)
    left_r = _hump_after(y[::-1], length - 1 - i1, depth)
    left = None if left_r is None else length - 1 - left_r
    # a second hump is forward flow of at least the prominence: the rise back from the mitral
    # regurgitation at its closure to a slow leak (a hump below zero) is not an A wave
    others = [j for j in (left, right) if j is not None and 0 < j and y[j] >= depth]
    if not others:
        d, v = _refine(y, i1)
        out.update(mitral_e_peak_mL_per_s=v, mitral_e_time_s=when(i1, d), e_wave_found=True)
        notes.append("one diastolic maximum of the mitral flow: E and A fused or no atrial kick; "
                     "it is reported as E, A is NaN")
        return out, notes
    i2 = max(others, key=lambda j: y[j])
    ie, ia = min(i1, i2), max(i1, i2)
    valley = ie + int(np.argmin(y[ie:ia + 1]))
    de, ve = _refine(y, ie)
    da, va = _refine(y, ia)
    out.update(mitral_e_peak_mL_per_s=ve, mitral_e_time_s=when(ie, de), mitral_a_peak_mL_per_s=va,
               mitral_a_time_s=when(ia, da), mitral_ea_ratio=ve / va, e_wave_found=True,
               a_wave_found=True)
    open_ = np.flatnonzero(y > MITRAL_OPEN_FRACTION * ymax)
    ke_e = _risen_peak(k, int(open_[0]), valley)
    ke_a = _risen_peak(k, valley, int(open_[-1]))
    if ke_e is not None:
        d, v = _refine(k, ke_e)
        out.update(kinetic_energy_e_peak_mJ=v, kinetic_energy_e_time_s=when(ke_e, d),
                   kinetic_energy_e_found=True)
    else:
        notes.append("K(t) has no E-wave peak between mitral opening and diastasis")
    if ke_a is not None:
        d, v = _refine(k, ke_a)
        out.update(kinetic_energy_a_peak_mJ=v, kinetic_energy_a_time_s=when(ke_a, d),
                   kinetic_energy_a_found=True)
    else:
        notes.append("K(t) has no A-wave peak between diastasis and mitral closure")
    if ke_e is not None and ke_a is not None:
        out["kinetic_energy_ea_ratio"] = out["kinetic_energy_e_peak_mJ"] / out["kinetic_energy_a_peak_mJ"]
    return out, notes


def beat_metrics(series: dict[str, np.ndarray], period_s: float, discard_beats: int = 1,
                 reference_mmHg: float = 0.0, lvot_area_m2: float | None = None, *,
                 density_kg_per_m3: float = RHO, n_phase: int = 200) -> dict[str, Any]:
    """Clinical metrics of a coupled 3D run's probe records (see the module docstring).

    Parameters
    ----------
    series : dict of name -> 1-D array
        The records named in ``SERIES``, SI units, one sample per fluid step, ``t_s`` strictly
        increasing (unequal steps are fine).
    period_s : float
        Beat period, s.
    discard_beats : int
        Leading whole beats dropped (the transient from the initial state).
    reference_mmHg : float
        Pressure level added to every probe pressure (the 0D reference level).
    lvot_area_m2 : float, optional
        LVOT disk area; when given, ``ava_continuity_lvot_cm2`` is the echo continuity AVA.
    density_kg_per_m3 : float
        Blood density for the Bernoulli drops.
    n_phase : int
        Points of the uniform phase grid of the Wiggers arrays.

    Returns
    -------
    dict with
        ``metrics`` (name -> float, finite only, compute_metrics' names where the quantity is the
        same), ``metrics_beat_std`` (beat-to-beat standard deviation of each), ``waves`` (E/A of
        q_MV and K with NaN where not found and ``*_found`` flags), ``flags``, ``notes``,
        ``wiggers`` and ``wiggers_std`` (phase-averaged arrays on ``t_s`` = phase · T),
        ``grades`` (:func:`solver.metrics.grading.grade_all` of ``metrics``), ``beats_used``,
        ``beats_recorded``.

    Raises
    ------
    InputError
        A record missing, of another length, with NaN, a non-increasing time axis, fewer whole
        beats than ``discard_beats + 1``, or a kept beat without forward aortic flow.
    """
    t, x, beats = _validated(series, period_s, discard_beats, reference_mmHg, lvot_area_m2)
    if not (math.isfinite(density_kg_per_m3) and density_kg_per_m3 > 0):
        raise InputError(f"density must be positive, got {density_kg_per_m3}", field="density_kg_per_m3")
    if int(n_phase) != n_phase or n_phase < 8:
        raise InputError(f"n_phase must be a whole number >= 8, got {n_phase}", field="n_phase")
    discard = int(discard_beats)
    lvot_cm2 = None if lvot_area_m2 is None else lvot_area_m2 * 1e4
    t0 = float(t[0])
    per_beat = []
    cut_any = False
    for k in range(discard, beats):
        m, cut = _one_beat(t, x, t0 + k * period_s, min(t0 + (k + 1) * period_s, float(t[-1])), k,
                           density_kg_per_m3, lvot_cm2)
        per_beat.append(m)
        cut_any |= cut
    keys = [k for k in per_beat[0] if all(k in m for m in per_beat)]
    table = np.array([[m[k] for k in keys] for m in per_beat])
    mean, std = table.mean(axis=0), table.std(axis=0)
    metrics = {k: float(v) for k, v in zip(keys, mean, strict=True)}
    metrics_std = {k: float(v) for k, v in zip(keys, std, strict=True)}

    waves, notes = _waves(t, x[QMV], x[QAV], x[KE], period_s, discard)
    for name, flag in (("mitral_e", "e_wave_found"), ("mitral_a", "a_wave_found"),
                       ("kinetic_energy_e", "kinetic_energy_e_found"),
                       ("kinetic_energy_a", "kinetic_energy_a_found")):
        if waves[flag]:
            unit = "mJ" if name.startswith("kinetic") else "mL_per_s"
            metrics[f"{name}_peak_{unit}"] = waves[f"{name}_peak_{unit}"]
            metrics[f"{name}_time_s"] = waves[f"{name}_time_s"]
    for ratio in ("mitral_ea_ratio", "kinetic_energy_ea_ratio"):
        if math.isfinite(waves[ratio]):
            metrics[ratio] = waves[ratio]
    if cut_any:
        notes.append("an ejection touches a beat boundary: start the record in diastole "
                     "(at the atrial stimulus) so every systole lies inside one beat")
    bad = [k for k, v in metrics.items() if not math.isfinite(v)]
    if bad:  # defensive: every entry above is a finite combination of finite records
        raise InputError(f"non-finite metrics from the 3D record: {', '.join(bad)}", field=bad[0])

    wiggers: dict[str, np.ndarray] = {}
    wiggers_std: dict[str, np.ndarray] = {}
    phase = np.arange(n_phase) / n_phase
    for row, (_, name, _) in enumerate(_ROWS):
        phase, avg, sd = phase_average(t, x[row], period_s, int(n_phase), discard)
        wiggers[name] = avg
        wiggers_std[name] = sd
    wiggers = {"phase": phase, "t_s": phase * period_s, **wiggers}

    flags = {
        "systole_cut_by_beat_boundary": cut_any,
        "e_wave_found": bool(waves["e_wave_found"]),
        "a_wave_found": bool(waves["a_wave_found"]),
        "kinetic_energy_e_found": bool(waves["kinetic_energy_e_found"]),
        "kinetic_energy_a_found": bool(waves["kinetic_energy_a_found"]),
        "lvot_continuity": lvot_area_m2 is not None,
        "gorlin": "ava_gorlin_cm2" in metrics,
    }
    return {
        "metrics": metrics,
        "metrics_beat_std": metrics_std,
        "waves": waves,
        "flags": flags,
        "notes": notes,
        "wiggers": wiggers,
        "wiggers_std": wiggers_std,
        "grades": grade_all(metrics),
        "beats_used": beats - discard,
        "beats_recorded": beats,
    }


def window_metrics(series: dict[str, np.ndarray], end_s: float, lvot_area_m2: float | None = None, *,
                   density_kg_per_m3: float = RHO) -> dict[str, Any]:
    """The per-beat scalars of :func:`beat_metrics` over one window of the record, from its first sample
    to ``end_s``: for a run that stopped before finishing its first beat but after its first ejection.
    The systolic numbers (jet, TPD, AVA, peak pressures, ejected volume) are whole; those that need the
    whole cycle (EDV, EF, cardiac output, beat means) cover the window only. No phase averaging, no
    E/A waves. Returns ``{"metrics", "grades", "window_s"}``."""
    t = np.asarray(series.get("t_s", []), dtype=float)
    if t.size < 2:
        raise InputError("the record has fewer than two samples", field="t_s")
    start = float(t[0])
    if not (math.isfinite(end_s) and start < end_s <= float(t[-1]) + 1e-12):
        raise InputError(f"end_s must lie within the record ({start:.4g} to {t[-1]:.4g} s)", field="end_s")
    t, x, _ = _validated(series, end_s - start, 0, 0.0, lvot_area_m2)
    m, _cut = _one_beat(t, x, start, float(end_s), 0, density_kg_per_m3,
                        None if lvot_area_m2 is None else lvot_area_m2 * 1e4)
    metrics = {k: float(v) for k, v in m.items() if math.isfinite(v)}
    return {"metrics": metrics, "grades": grade_all(metrics), "window_s": [start, float(end_s)]}
