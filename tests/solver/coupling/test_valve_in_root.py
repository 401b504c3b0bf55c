"""Valve-in-root scene at a very coarse grid (2.5 mm): finite, ordered by severity, divergence reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.case import Case
from solver.coupling.valve_in_root import run_valve_in_root
from solver.errors import SolverDiverged
from solver.run import simulate

RES = 2.5
WINDOW = (0.13, 0.22)  # around peak flow (0D peak near 0.17 s)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for sev in ("normal", "moderate", "severe"):
        case = Case(severity=sev)
        out[sev] = run_valve_in_root(case, resolution_mm=RES, window_s=WINDOW, zeroD=simulate(case, "0d"))
    return out


def test_finite_and_complete(runs):
    for r in runs.values():
        m = r["metrics"]
        assert all(math.isfinite(v) for v in m.values())
        for series in r["timeseries"].values():
            assert np.isfinite(series).all()
        assert len(r["fields"]["leaflet_wss_Pa"]) == 3
        assert m["leaflet_wss_max_Pa"] > 0.0


def test_pressure_drop_increases_with_severity(runs):
    dp = [runs[s]["metrics"]["tpd_mean_mmHg"] for s in ("normal", "moderate", "severe")]
    assert dp[0] < dp[1] < dp[2], dp


def test_jet_velocity_increases_with_severity(runs):
    jet = [runs[s]["metrics"]["jet_velocity_peak_m_per_s"] for s in ("normal", "moderate", "severe")]
    assert jet[0] < jet[1] < jet[2], jet


def test_orifice_area_falls_with_blocked_fraction(runs):
    goa = [runs[s]["metrics"]["goa_over_annulus"] for s in ("normal", "moderate", "severe")]
    assert goa[0] > goa[1] > goa[2]
    for s, g in zip(("normal", "moderate", "severe"), goa, strict=True):
        bf = Case(severity=s).resolved_blocked_fraction
        assert abs(g - (1.0 - bf)) < 0.03


def test_absurd_step_raises_solver_diverged():
    case = Case(severity="normal")
    with pytest.raises(SolverDiverged) as err:
        run_valve_in_root(case, resolution_mm=RES, window_s=(0.15, 0.16), dt_s=5e-3)
    assert err.value.cause in ("cfl", "nan", "energy")
    assert err.value.step is not None and str(err.value)


def test_cancel_is_polled_before_the_first_chunk():
    from solver.errors import Cancelled

    seen = []
    with pytest.raises(Cancelled):
        run_valve_in_root(Case(severity="normal"), resolution_mm=RES, window_s=(0.15, 0.16),
                          progress=lambda f, s: seen.append(f), should_cancel=lambda: len(seen) >= 1)
    assert seen == [pytest.approx(0.05)]


def test_coaptation_gap_reaches_the_geometry():
    """``coaptation_gap_mm`` builds the cusps: a bad value is refused by LeafletParameters, and with the free
    edges meeting (gap 0) the closed cusps cover more of the annulus, so the band that blocks the moderate
    valve's 55 % is narrower than with the default 0.4 mm gap."""
    from solver.errors import InputError

    case = Case(severity="moderate")
    zd = simulate(case, "0d")
    with pytest.raises(InputError) as err:
        run_valve_in_root(case, resolution_mm=RES, window_s=(0.15, 0.152), zeroD=zd, coaptation_gap_mm=-1.0)
    assert err.value.field == "coaptation_gap_mm"
    band = {g: run_valve_in_root(case, resolution_mm=RES, window_s=(0.15, 0.152), zeroD=zd,
                                 coaptation_gap_mm=g)["info"]["band_t"] for g in (None, 0.0)}
    assert band[0.0] < band[None] - 0.005, band


# ---- reduced-order FSI cusps (solver.coupling.cusps) -------------------------------------------------

@pytest.fixture(scope="module")
def zd_normal():
    return simulate(Case(severity="normal"), "0d")


def test_fsi_cusps_open_under_forward_flow(zd_normal, tmp_path):
    """From closed (q = 0) at the 0D opening, the 3D loads of the ejection open all three cusps; the
    leaflet meshes and WSS go to HDF5 through solver.output.fields3d without NaN."""
    r = run_valve_in_root(Case(severity="normal"), resolution_mm=RES, window_s=(0.07, 0.115), zeroD=zd_normal,
                          leaflets="fsi")
    ts, m = r["timeseries"], r["metrics"]
    for k in range(3):
        q = ts[f"q_cusp{k}"]
        assert q[0] < 0.05 and q[-1] > 0.3, (k, q[0], q[-1])
        assert np.all((q >= 0.0) & (q <= 1.0))
    assert all(math.isfinite(v) for v in m.values())
    assert 0.4 < m["goa_over_annulus"] < 1.0  # the orifice the flow opened, not the kinematic full opening
    # the annulus-plane flux is the imposed inflow (incompressible, nothing leaks around the valve)
    qa, q_in = ts["Q_annulus_mL_per_s"], ts["Q_mL_per_s"]
    assert np.abs(qa - q_in).max() < 0.05 * q_in.max()
    import h5py

    from solver.output.fields3d import valve_fields_writer

    f = r["fields"]
    fields = {k: f[k] for k in ("leaflet_wss_Pa", "leaflet_face_area_m2", "leaflet_nodes_peak_m",
                                "leaflet_faces", "wss_time_s")}
    fields["valve_timeseries"] = ts
    with h5py.File(tmp_path / "valve.h5", "w") as h5:
        valve_fields_writer(fields)(h5.create_group("fields"))
    with h5py.File(tmp_path / "valve.h5", "r") as h5:
        for k in range(3):
            g = h5[f"fields/leaflets/{k}"]
            assert g["nodes_m"].shape[1] == 3 and np.isfinite(g["nodes_m"][()]).all()
            assert np.isfinite(g["wss_Pa"][()]).all() and g["wss_Pa"][()].max() > 0.0
        assert np.isfinite(h5["fields/valve/timeseries/q_cusp0"][()]).all()


def test_fsi_cusps_seal_under_reverse_pressure(zd_normal):
    """After the 0D closure the lumped loop puts the aortic pressure above the LV's: the closed FSI cusps
    stay shut and the backward flow through the annulus is a small leak."""
    r = run_valve_in_root(Case(severity="normal"), resolution_mm=RES, window_s=(0.425, 0.445),
                          zeroD=zd_normal, leaflets="fsi", inflow="lumped", tail_s=0.08)
    ts, m = r["timeseries"], r["metrics"]
    assert (ts["p_ao_0d_mmHg"] - ts["p_lv_0d_mmHg"]).min() > 10.0  # reverse pressure all along
    assert max(ts[f"q_cusp{k}"].max() for k in range(3)) < 0.02
    # a 20 ms leak below 0.5 mL (a normal stroke volume is about 70 mL: < 1 % of it)
    assert m["backward_volume_mL"] < 0.5, m["backward_volume_mL"]
    assert np.isfinite(ts["Q_mL_per_s"]).all()


EXTREMES = [Case(blocked_fraction=0.95), Case(severity="normal", stiffness_scale=100.0),
            pytest.param(Case(severity="normal", stiffness_scale=0.1), marks=pytest.mark.slow)]


def _finite_or_clean_failure(case, **kw):
    """Run the scene at RES: finite metrics and series (returned), or SolverDiverged with a cause (None)."""
    try:
        r = run_valve_in_root(case, resolution_mm=RES, **kw)
    except SolverDiverged as err:  # allowed, if it says why
        assert err.cause and err.step is not None
        return None
    assert all(math.isfinite(v) for v in r["metrics"].values())
    for series in r["timeseries"].values():
        assert np.isfinite(series).all()
    return r


@pytest.mark.parametrize("case", EXTREMES, ids=["blocked-0.95", "stiffness-x100", "stiffness-x0.1"])
def test_fsi_extremes_run_or_fail_clearly(case):
    """Blocked fraction 0.95 and stiffness x100 / x0.1 over the first 12 ms of the ejection: finite outputs
    (no NaN anywhere, WSS fields included) or SolverDiverged with a cause."""
    r = _finite_or_clean_failure(case, window_s=(0.07, 0.088), leaflets="fsi")
    if r is None:
        return
    for w, wet in zip(r["fields"]["leaflet_wss_face_Pa"], r["fields"]["leaflet_wss_wet"], strict=True):
        assert np.isfinite(w).all() and wet.mean() > 0.5


@pytest.mark.slow
def test_fsi_normal_valve_regurgitant_fraction_below_5_percent(zd_normal):
    """The issue's acceptance at the coarse level: FSI cusps, lumped loop, blood's viscosity (upwind3) from
    5 ms before the 0D opening to 80 ms after its closure: the cusps open, seal, and RF < 5 % (measured 4.1 %,
    docs/validation-valve.md)."""
    r = run_valve_in_root(Case(severity="normal"), resolution_mm=RES, zeroD=zd_normal, leaflets="fsi",
                          inflow="lumped", lead_s=0.005, tail_s=0.08, advection="upwind3",
                          viscosity_m2_per_s=3.5e-6)
    ts, m = r["timeseries"], r["metrics"]
    for k in range(3):
        assert ts[f"q_cusp{k}"].max() > 0.5 and ts[f"q_cusp{k}"][-1] == 0.0
    assert m["forward_volume_mL"] > 60.0
    assert m["regurgitant_fraction"] < 0.05, m["regurgitant_fraction"]


@pytest.mark.slow
def test_fsi_pressure_drop_increases_with_severity():
    """FSI cusps + lumped loop + blood's viscosity at 2.5 mm: the mean drop over the ejection rises normal <
    mild < moderate < severe (measured 13.0 / 17.9 / 46.6 / 124.8 mmHg). The jet does not (the severe
    orifice is unresolved at this grid, docs/validation-valve.md), so it is not asserted."""
    dp = []
    for sev in ("normal", "mild", "moderate", "severe"):
        r = run_valve_in_root(Case(severity=sev), resolution_mm=RES, leaflets="fsi", inflow="lumped",
                              lead_s=0.005, tail_s=0.08, advection="upwind3", viscosity_m2_per_s=3.5e-6)
        dp.append(r["metrics"]["tpd_mean_mmHg"])
    assert dp[0] < dp[1] < dp[2] < dp[3], dp


LEVEL_EXTREMES = {"AVA-0.3": Case(ava_cm2=0.3), "HR-40": Case(severity="moderate", heart_rate_bpm=40.0),
                  "HR-180": Case(severity="moderate", heart_rate_bpm=180.0)}


@pytest.mark.parametrize("label", list(LEVEL_EXTREMES))
def test_level_configuration_extremes_run_or_fail_clearly(label):
    """The 3D levels' own scene options (FSI cusps, LV + Windkessel loop, upwind3, blood viscosity) at AVA
    0.3 cm^2 and heart rates 40 / 180 bpm, over the first 15 ms after the 0D opening (the whole systoles
    and the largest stable step: benchmarks/validate_stability_3d.py, docs/stability-3d.md)."""
    from solver.coupling.valve_level import SCENE_OPTIONS

    case = LEVEL_EXTREMES[label]
    zd = simulate(case, "0d")
    t, q = np.asarray(zd.timeseries["t_s"]), np.asarray(zd.timeseries["Q_aortic_mL_per_s"])
    t_open = float(t[np.nonzero(q > 0.0)[0][0]])
    r = _finite_or_clean_failure(case, zeroD=zd, window_s=(t_open, t_open + 0.015), **SCENE_OPTIONS)
    if r is not None:
        assert r["metrics"]["forward_volume_mL"] > 0.0
