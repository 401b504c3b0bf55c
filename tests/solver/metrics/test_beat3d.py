"""beat_metrics on analytic records whose answers are known in closed form.

The synthetic beat (T = 0.8 s, phase τ in the beat, uneven steps 0.4-1.6 ms):
- q_AV = Q sin(π(τ-0.1)/0.3) on the ejection [0.1, 0.4], with backward half sines of 40 ms
  before opening and after closure whose slope at the zero crossings is the ejection's (so the
  valve events are clean crossings); zero otherwise.
- jet = V_j |q_AV| / Q plus a 5 m/s diastolic bump (must not count as the systolic jet).
- P_Ao = 95 + 25 cos(2π(τ-0.25)/T) mmHg; P_LV - P_Ao = D sin(π(τ-0.1)/0.3) in systole and
  -50 sin(π((τ-0.4) mod T)/0.5) in diastole (smooth at both valve events), so the LV peak is
  120 + D at τ = 0.25 and its minimum 70 - 50 = 20 at τ = 0.65.
- P_LA = 10 + 3 sin(2πτ/T) + 2 sin(4πτ/T) (mean 10); V_LV = 85 + 35 cos(2π(τ-0.1)/T) mL.
- q_MV: E and A Gaussians (500 mL/s at 0.55, 300 mL/s at 0.74) on the circle; K: systolic, E
  and A Gaussians on a 0.2 mJ floor.
The first beat differs (flow x1.5, pressures + 20 sin²(πτ/T) mmHg, E wave x2; smooth at the
beat boundary) and must be discarded.
"""

import math

import numpy as np
import pytest

from solver.errors import InputError
from solver.metrics.beat3d import SERIES, beat_metrics
from solver.metrics.hemodynamics import MMHG_PA, RHO

T = 0.8
Q = 400e-6  # m³/s
VJ = 3.2  # m/s
D = 30.0  # mmHg
A_LVOT = math.pi * 0.01**2  # m², 20 mm LVOT
G = 1.6e-4  # m², geometric orifice area peak
QB = Q * 0.04 / 0.3  # back-flow half sines of 40 ms, the ejection's slope at both zero crossings


def _gauss(tau, centre, sigma):
    d = np.mod(tau - centre + T / 2, T) - T / 2
    return np.exp(-0.5 * (d / sigma) ** 2)


def _record(beats=4, seed=0, shift_s=0.0, a_wave=True, first_beat_differs=True, uniform=False,
            e_mL_per_s=500.0, a_mL_per_s=300.0, hammer_mmHg=0.0):
    rng = np.random.default_rng(seed)
    n = int(beats * T / 4e-4)
    dt = np.full(n, 1e-3) if uniform else rng.uniform(4e-4, 1.6e-3, n)
    t = np.concatenate(([0.0], np.cumsum(dt)))
    t = np.concatenate((t[t < beats * T - 1e-5], [beats * T]))
    ts = t + shift_s
    tau = np.mod(ts, T)
    first = (np.floor(ts / T) == 0) & first_beat_differs
    f = np.where(first, 1.5, 1.0)
    sys_ = (tau > 0.1) & (tau < 0.4)
    reg = (tau >= 0.4) & (tau < 0.44)
    pre = (tau >= 0.06) & (tau <= 0.1)
    s = np.sin(np.pi * (tau - 0.1) / 0.3)
    q_back = -QB * (np.where(reg, np.sin(np.pi * (tau - 0.4) / 0.04), 0.0)
                    + np.where(pre, np.sin(np.pi * (tau - 0.06) / 0.04), 0.0))
    q_av = f * np.where(sys_, Q * s, q_back)
    bump = np.where((tau > 0.5) & (tau < 0.7), 5.0 * np.sin(np.pi * (tau - 0.5) / 0.2) ** 2, 0.0)
    jet = VJ * np.abs(q_av) / Q + bump
    extra = 20 * first * np.sin(np.pi * tau / T) ** 2
    p_ao = 95 + 25 * np.cos(2 * np.pi * (tau - 0.25) / T) + extra
    u = np.mod(tau - 0.4, T)
    net = np.where(sys_, D * s, -50 * np.sin(np.pi * u / 0.5))
    p_lv = p_ao + net
    p_ao = p_ao + hammer_mmHg * _gauss(tau, 0.41, 0.003)  # the closing cusps stop the back-flow
    p_la = 10 + 3 * np.sin(2 * np.pi * tau / T) + 2 * np.sin(4 * np.pi * tau / T) + extra
    e_amp = np.where(first, 2.0, 1.0) * e_mL_per_s * 1e-6
    q_mv = e_amp * _gauss(tau, 0.55, 0.035) + (a_mL_per_s * 1e-6 * _gauss(tau, 0.74, 0.03) if a_wave else 0.0)
    q_mv = q_mv - np.where(sys_, 10e-6 * s, 0.0)
    ke = 1e-3 * (0.2 + 8 * _gauss(tau, 0.25, 0.04) + 3 * _gauss(tau, 0.56, 0.03)
                 + (1.5 * _gauss(tau, 0.75, 0.025) if a_wave else 0.0))
    v_lv = (85 + 35 * np.cos(2 * np.pi * (tau - 0.1) / T)) * 1e-6
    goa = G * np.where(sys_, np.sin(np.pi * (tau - 0.1) / 0.3) ** 2, 0.0)
    return {
        "t_s": ts, "p_la_Pa": p_la * MMHG_PA, "p_lv_Pa": p_lv * MMHG_PA, "p_ao_Pa": p_ao * MMHG_PA,
        "q_mv_m3_per_s": q_mv, "q_av_m3_per_s": q_av, "v_lv_m3": v_lv, "v_la_m3": 40e-6 + 0 * t,
        "ke_J": ke, "jet_m_per_s": jet, "goa_m2": goa, "lvot_velocity_m_per_s": q_av / A_LVOT,
        "q_out_m3_per_s": q_av, "q_in_m3_per_s": q_mv,
    }


@pytest.fixture(scope="module")
def result():
    return beat_metrics(_record(), T, discard_beats=1, lvot_area_m2=A_LVOT)


def test_volumes_and_output_match_the_closed_forms(result):
    m = result["metrics"]
    sv_fwd = 2 * Q * 0.3 / math.pi * 1e6  # mL
    # trapezoid error of the half sine at Δt ~ 1 ms: (π Δt / 0.3 s)² / 12 ~ 1e-5
    assert m["stroke_volume_forward_mL"] == pytest.approx(sv_fwd, rel=1e-4)
    assert m["stroke_volume_systolic_mL"] == pytest.approx(sv_fwd, rel=1e-4)
    back = 2 * 2 * QB * 0.04 / math.pi * 1e6
    # the back-flow half sines end in kinks (0.06, 0.44 s): trapezoid error O(Δt) there, ~3e-4
    assert m["aortic_regurgitant_volume_mL"] == pytest.approx(back, rel=1e-3)
    assert m["aortic_regurgitant_fraction"] == pytest.approx(back / sv_fwd, rel=1e-3)
    assert m["end_diastolic_volume_mL"] == pytest.approx(120.0, abs=0.01)
    assert m["end_systolic_volume_mL"] == pytest.approx(50.0, abs=0.01)
    assert m["stroke_volume_mL"] == pytest.approx(70.0, abs=0.02)
    assert m["ejection_fraction"] == pytest.approx(70 / 120, abs=2e-4)
    assert m["cardiac_output_L_per_min"] == pytest.approx(70.0 * 75 / 1000, rel=5e-4)
    assert m["cardiac_output_outlet_L_per_min"] == pytest.approx((sv_fwd - back) * 75 / 1000, rel=1e-4)
    assert m["heart_rate_bpm"] == pytest.approx(75.0)
    assert m["ejection_time_s"] == pytest.approx(0.3, abs=1e-5)
    assert m["ejection_start_s"] == pytest.approx(0.1, abs=1e-5)
    assert result["beats_used"] == 3 and result["beats_recorded"] == 4


def test_pressures_and_gradients_match_the_closed_forms(result):
    m = result["metrics"]
    assert m["lv_pressure_peak_mmHg"] == pytest.approx(120 + D, abs=0.01)
    assert m["lv_pressure_min_mmHg"] == pytest.approx(20.0, abs=0.01)
    assert m["aortic_pressure_systolic_mmHg"] == pytest.approx(120.0, abs=0.01)
    assert m["aortic_pressure_diastolic_mmHg"] == pytest.approx(70.0, abs=0.01)
    assert m["aortic_pressure_mean_mmHg"] == pytest.approx(95.0, abs=1e-3)
    assert m["la_pressure_mean_mmHg"] == pytest.approx(10.0, abs=1e-3)
    assert m["lv_end_diastolic_pressure_mmHg"] == pytest.approx(95 + 25 * math.cos(0.375 * math.pi), abs=1.0)
    # probe drop: time-weighted mean of D sin over the ejection is 2D/π, the peak D
    assert m["tpd_net_mean_mmHg"] == pytest.approx(2 * D / math.pi, rel=1e-4)
    assert m["tpd_net_peak_mmHg"] == pytest.approx(D, rel=1e-4)
    # Bernoulli: ρ/2 v² with v = V_j sin; mean of sin² is 1/2
    assert m["tpd_mean_mmHg"] == pytest.approx(RHO * VJ**2 / 4 / MMHG_PA, rel=1e-4)
    assert m["tpd_peak_mmHg"] == pytest.approx(RHO * VJ**2 / 2 / MMHG_PA, rel=1e-4)
    v_lvot = Q / A_LVOT
    assert m["tpd_expanded_mean_mmHg"] == pytest.approx(RHO * (VJ**2 - v_lvot**2) / 4 / MMHG_PA, rel=1e-4)
    # the 5 m/s diastolic bump is not a jet
    assert m["jet_velocity_peak_m_per_s"] == pytest.approx(VJ, rel=1e-4)


def test_a_water_hammer_at_closure_is_the_peak_not_the_systolic_pressure():
    """The systolic aortic pressure is the highest over the ejection: a spike after the flow has
    reversed (the cusps closing on the back-flow, in a rigid aorta) shows in the beat's peak only."""
    m = beat_metrics(_record(hammer_mmHg=100.0), T, discard_beats=1, lvot_area_m2=A_LVOT)["metrics"]
    assert m["aortic_pressure_systolic_mmHg"] == pytest.approx(120.0, abs=0.01)
    peak_at = 95 + 25 * math.cos(2 * math.pi * 0.16 / T) + 100  # the spike's top at 0.41 s
    assert m["aortic_pressure_peak_mmHg"] == pytest.approx(peak_at, abs=0.5)


def test_orifice_areas_and_grades(result):
    m = result["metrics"]
    assert m["ava_geometric_cm2"] == pytest.approx(G * 1e4, rel=1e-3)
    assert m["ava_continuity_cm2"] == pytest.approx(Q / VJ * 1e4, rel=1e-4)
    assert m["ava_continuity_lvot_cm2"] == pytest.approx(Q / VJ * 1e4, rel=1e-4)
    assert m["ava_cm2"] == m["ava_continuity_cm2"]
    g = result["grades"]
    assert g["per_metric"] == {"jet_velocity_peak_m_per_s": "moderate", "tpd_mean_mmHg": "moderate",
                               "ava_cm2": "moderate"}
    assert g["overall"] == "moderate" and g["concordant"]


def test_e_and_a_waves_of_mitral_flow_and_kinetic_energy(result):
    w, m, f = result["waves"], result["metrics"], result["flags"]
    assert f["e_wave_found"] and f["a_wave_found"]
    assert f["kinetic_energy_e_found"] and f["kinetic_energy_a_found"]
    assert w["mitral_e_peak_mL_per_s"] == pytest.approx(500.0, rel=1e-3)
    assert w["mitral_a_peak_mL_per_s"] == pytest.approx(300.0, rel=1e-3)
    assert w["mitral_ea_ratio"] == pytest.approx(5 / 3, rel=2e-3)
    assert w["mitral_e_time_s"] == pytest.approx(0.55, abs=2e-3)
    assert w["mitral_a_time_s"] == pytest.approx(0.74, abs=2e-3)
    assert w["kinetic_energy_e_peak_mJ"] == pytest.approx(3.2, rel=1e-3)
    assert w["kinetic_energy_a_peak_mJ"] == pytest.approx(1.7, rel=1e-3)
    assert w["kinetic_energy_ea_ratio"] == pytest.approx(3.2 / 1.7, rel=2e-3)
    assert w["kinetic_energy_e_time_s"] == pytest.approx(0.56, abs=2e-3)
    assert w["kinetic_energy_a_time_s"] == pytest.approx(0.75, abs=2e-3)
    assert m["kinetic_energy_systolic_peak_mJ"] == pytest.approx(8.2, rel=1e-3)
    assert m["kinetic_energy_systolic_peak_time_s"] == pytest.approx(0.25, abs=2e-3)
    assert m["mitral_ea_ratio"] == w["mitral_ea_ratio"]
    assert all(math.isfinite(v) for v in m.values())


def test_wiggers_arrays_are_phase_averaged_on_a_uniform_grid(result):
    wg = result["wiggers"]
    phase = wg["phase"]
    assert phase.size == 200 and np.allclose(np.diff(wg["t_s"]), T / 200)
    tau = phase * T
    p_ao = 95 + 25 * np.cos(2 * np.pi * (tau - 0.25) / T)
    assert np.max(np.abs(wg["P_Ao_mmHg"] - p_ao)) < 1e-3
    # the kept beats are identical; only the interpolation from their own samples differs
    assert np.max(result["wiggers_std"]["P_Ao_mmHg"]) < 1e-3
    sv = np.trapezoid(np.maximum(wg["Q_aortic_mL_per_s"], 0), wg["t_s"])
    assert sv == pytest.approx(2 * Q * 0.3 / math.pi * 1e6, rel=2e-3)


def test_the_first_beat_is_discarded_and_counts_when_kept():
    rec = _record()
    kept = beat_metrics(rec, T, discard_beats=0)
    m = kept["metrics"]
    sv_fwd = 2 * Q * 0.3 / math.pi * 1e6
    assert m["stroke_volume_forward_mL"] == pytest.approx((1.5 + 3) / 4 * sv_fwd, rel=1e-4)
    assert m["la_pressure_mean_mmHg"] == pytest.approx(10 + 10 / 4, abs=1e-3)
    assert kept["metrics_beat_std"]["la_pressure_mean_mmHg"] == pytest.approx(10 * math.sqrt(3) / 4, rel=1e-3)
    assert kept["waves"]["mitral_e_peak_mL_per_s"] == pytest.approx((2 + 3) / 4 * 500, rel=1e-3)
    assert kept["beats_used"] == 4
    clean = beat_metrics(_record(first_beat_differs=False), T, discard_beats=0)["metrics"]
    assert clean["stroke_volume_forward_mL"] == pytest.approx(sv_fwd, rel=1e-4)


def test_reference_level_shifts_pressures_but_not_gradients(result):
    shifted = beat_metrics(_record(), T, discard_beats=1, reference_mmHg=7.5, lvot_area_m2=A_LVOT)
    a, b = result["metrics"], shifted["metrics"]
    for k in ("lv_pressure_peak_mmHg", "lv_pressure_min_mmHg", "aortic_pressure_systolic_mmHg",
              "aortic_pressure_diastolic_mmHg", "la_pressure_mean_mmHg", "aortic_pressure_mean_mmHg"):
        assert b[k] - a[k] == pytest.approx(7.5, abs=1e-9), k
    for k in ("tpd_net_mean_mmHg", "tpd_net_peak_mmHg", "tpd_mean_mmHg", "lv_stroke_work_J"):
        assert b[k] == pytest.approx(a[k], rel=1e-9), k
    assert np.allclose(shifted["wiggers"]["P_LV_mmHg"] - result["wiggers"]["P_LV_mmHg"], 7.5)


def test_uneven_and_uniform_steps_agree():
    a = beat_metrics(_record(seed=3), T)["metrics"]
    b = beat_metrics(_record(uniform=True), T)["metrics"]
    for k in ("stroke_volume_forward_mL", "tpd_mean_mmHg", "tpd_net_mean_mmHg", "ava_continuity_cm2",
              "la_pressure_mean_mmHg", "aortic_pressure_mean_mmHg"):
        assert a[k] == pytest.approx(b[k], rel=1e-4), k


def test_missing_a_wave_is_nan_with_a_flag():
    r = beat_metrics(_record(a_wave=False), T)
    assert r["flags"]["e_wave_found"] and not r["flags"]["a_wave_found"]
    assert math.isnan(r["waves"]["mitral_a_peak_mL_per_s"]) and math.isnan(r["waves"]["mitral_ea_ratio"])
    assert "mitral_a_peak_mL_per_s" not in r["metrics"] and "mitral_ea_ratio" not in r["metrics"]
    assert r["metrics"]["mitral_e_peak_mL_per_s"] == pytest.approx(500.0, rel=1e-3)
    assert any("fused" in n for n in r["notes"])


def test_rise_back_from_mitral_regurgitation_is_not_an_a_wave():
    """No atrial kick, but the mitral valve leaks back at its late closure (100 mL/s) and the flow then
    creeps back to zero: the rise out of that dip is no forward hump, so A is not found."""
    rec = _record(a_wave=False)
    tau = np.mod(rec["t_s"], T)
    rec["q_mv_m3_per_s"] = rec["q_mv_m3_per_s"] - 100e-6 * _gauss(tau, 0.68, 0.015)
    r = beat_metrics(rec, T)
    assert r["flags"]["e_wave_found"] and not r["flags"]["a_wave_found"]
    assert r["metrics"]["mitral_e_peak_mL_per_s"] == pytest.approx(500.0, rel=1e-3)


def test_a_wave_taller_than_e_is_still_the_later_one():
    """Impaired relaxation (E/A < 1, common with AS): the earlier hump is E even when lower."""
    w = beat_metrics(_record(e_mL_per_s=250.0, a_mL_per_s=450.0), T)["waves"]
    assert w["mitral_e_peak_mL_per_s"] == pytest.approx(250.0, rel=1e-3)
    assert w["mitral_a_peak_mL_per_s"] == pytest.approx(450.0, rel=1e-3)
    assert w["mitral_ea_ratio"] == pytest.approx(250 / 450, rel=2e-3)
    assert w["mitral_e_time_s"] == pytest.approx(0.55, abs=2e-3)


def test_step_noise_and_leakage_blips_do_not_move_systole_or_the_waves():
    """Per-step noise (1 % of the E peak on q_MV and K) and ±1 mL/s leakage through the closed
    aortic valve in diastole: systole is still the ejection, E and A are still found."""
    rec = _record()
    rng = np.random.default_rng(7)
    tau = np.mod(rec["t_s"], T)
    closed = (tau > 0.45) & (tau < 1.0)
    rec["q_av_m3_per_s"] = rec["q_av_m3_per_s"] + np.where(closed, 1e-6 * np.sin(2 * np.pi * tau / 0.01), 0.0)
    rec["q_mv_m3_per_s"] = rec["q_mv_m3_per_s"] + 5e-6 * rng.standard_normal(tau.size)
    rec["ke_J"] = rec["ke_J"] + 3e-5 * rng.standard_normal(tau.size)
    r = beat_metrics(rec, T)
    m, w = r["metrics"], r["waves"]
    assert m["tpd_net_mean_mmHg"] == pytest.approx(2 * D / math.pi, rel=1e-4)
    assert m["ejection_time_s"] == pytest.approx(0.3, abs=1e-5)
    assert r["flags"]["a_wave_found"] and r["flags"]["kinetic_energy_a_found"]
    assert w["mitral_e_peak_mL_per_s"] == pytest.approx(500.0, rel=0.02)
    assert w["mitral_a_peak_mL_per_s"] == pytest.approx(300.0, rel=0.03)
    assert w["mitral_a_time_s"] == pytest.approx(0.74, abs=5e-3)
    assert w["kinetic_energy_a_peak_mJ"] == pytest.approx(1.7, rel=0.03)


def test_without_an_lvot_area_the_echo_continuity_is_left_out():
    r = beat_metrics(_record(beats=2), T)
    assert "ava_continuity_lvot_cm2" not in r["metrics"] and not r["flags"]["lvot_continuity"]


def test_volume_balance_reports_a_leak():
    rec = _record(first_beat_differs=False)
    t = rec["t_s"]
    leak = 1e-6  # 1 mL/s lost through the immersed boundary
    rate = rec["q_mv_m3_per_s"] - rec["q_av_m3_per_s"] - leak
    rec["v_lv_m3"] = 100e-6 + np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))))
    m = beat_metrics(rec, T)["metrics"]
    assert m["lv_volume_balance_error_mL"] == pytest.approx(-leak * 1e6 * T, rel=1e-3)
    assert abs(m["la_volume_balance_error_mL"]) < 1e-9  # V_LA constant, q_in = q_mv


def test_systole_across_a_beat_boundary_is_flagged():
    r = beat_metrics(_record(shift_s=0.25, first_beat_differs=False), T)
    assert r["flags"]["systole_cut_by_beat_boundary"]
    assert any("beat boundary" in n for n in r["notes"])
    assert not beat_metrics(_record(), T)["flags"]["systole_cut_by_beat_boundary"]


@pytest.mark.parametrize("key", ["q_av_m3_per_s", "t_s", "ke_J"])
def test_missing_series_is_named(key):
    rec = _record(beats=2)
    del rec[key]
    with pytest.raises(InputError, match=key) as e:
        beat_metrics(rec, T)
    assert e.value.field == key


def test_bad_records_are_refused_by_name():
    rec = _record(beats=2)
    short = dict(rec, p_lv_Pa=rec["p_lv_Pa"][:-1])
    with pytest.raises(InputError, match="p_lv_Pa") as e:
        beat_metrics(short, T)
    assert e.value.field == "p_lv_Pa"
    nan = dict(rec, jet_m_per_s=rec["jet_m_per_s"].copy())
    nan["jet_m_per_s"][17] = np.nan
    with pytest.raises(InputError, match="jet_m_per_s.*sample 17"):
        beat_metrics(nan, T)
    back = dict(rec, t_s=rec["t_s"].copy())
    back["t_s"][5] = back["t_s"][4]
    with pytest.raises(InputError, match="increasing") as e:
        beat_metrics(back, T)
    assert e.value.field == "t_s"
    assert set(SERIES) == set(rec)


@pytest.mark.parametrize(("beats", "discard", "needed"), [(1, 1, 2), (2, 2, 3), (2, 3, 4)])
def test_too_few_beats_says_how_many_to_run(beats, discard, needed):
    with pytest.raises(InputError, match=f"run at least {needed} beats"):
        beat_metrics(_record(beats=beats), T, discard_beats=discard)


def test_beat_without_ejection_and_bad_scalars_are_refused():
    rec = _record(beats=2)
    rec["q_av_m3_per_s"] = -np.abs(rec["q_av_m3_per_s"])
    with pytest.raises(InputError, match="no forward aortic flow"):
        beat_metrics(rec, T)
    ok = _record(beats=2)
    for kwargs, field in (({"period_s": 0.0}, "period_s"),
                          ({"period_s": T, "discard_beats": -1}, "discard_beats"),
                          ({"period_s": T, "lvot_area_m2": 0.0}, "lvot_area_m2"),
                          ({"period_s": T, "reference_mmHg": float("nan")}, "reference_mmHg")):
        with pytest.raises(InputError) as e:
            beat_metrics(ok, **kwargs)
        assert e.value.field == field


def test_window_metrics_of_a_record_cut_before_its_first_beat_ends():
    """A run that stopped at 0.6 of its first beat, after the ejection (0.1-0.4 T): the systolic numbers
    are those of the whole beat, with the same closed forms."""
    from solver.metrics.beat3d import window_metrics

    rec = _record(beats=1, first_beat_differs=False)
    keep = rec["t_s"] <= 0.6 * T
    cut = {k: v[keep] for k, v in rec.items()}
    out = window_metrics(cut, float(cut["t_s"][-1]), lvot_area_m2=A_LVOT)
    m = out["metrics"]
    whole = beat_metrics(_record(beats=2, first_beat_differs=False), T, discard_beats=1,
                         lvot_area_m2=A_LVOT)["metrics"]
    for key in ("stroke_volume_forward_mL", "jet_velocity_peak_m_per_s", "tpd_mean_mmHg", "ava_cm2",
                "lv_pressure_peak_mmHg", "ejection_time_s"):
        assert m[key] == pytest.approx(whole[key], rel=2e-3), key
    assert out["grades"] and out["window_s"][1] == pytest.approx(0.6 * T, abs=2e-3)
    with pytest.raises(InputError, match="end_s"):
        window_metrics(cut, 2.0 * T)


def test_a_record_of_step_ends_from_rest_spans_its_beats():
    """A run from rest records the end of each step (t = dt .. N T, no sample at 0): N whole beats, the
    last one ending at the last sample, with the same metrics as the record that has the sample at 0."""
    full = _record(beats=2, uniform=True)
    steps = {k: np.asarray(v)[1:] for k, v in full.items()}
    a = beat_metrics(full, T, discard_beats=1, lvot_area_m2=A_LVOT)
    b = beat_metrics(steps, T, discard_beats=1, lvot_area_m2=A_LVOT)
    assert a["beats_recorded"] == b["beats_recorded"] == 2 and b["beats_used"] == 1
    for k in ("stroke_volume_mL", "end_diastolic_volume_mL", "jet_velocity_peak_m_per_s"):
        assert b["metrics"][k] == pytest.approx(a["metrics"][k], rel=5e-3), k
