"""The coupled left heart (``solver.coupling.heart_scene`` / ``heart_run``) over a few milliseconds at
3 mm: every part wired, the records finite and physical from rest, a checkpointed run resuming bit for
bit, a too large step failing with its cause. A whole beat is ``make validate``'s (20 min at 2.5 mm)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.case import Case
from solver.coupling.heart_run import SERIES, run_heart
from solver.coupling.heart_scene import MMHG, HeartSceneParameters, built_blocked_fraction, built_geometry
from solver.errors import InputError, SolverDiverged

PARAMS = HeartSceneParameters(spacing_mm=3.0)  # the defaults: the force-velocity state is checkpointed too
BEATS = 0.005  # 5 ms at 60 bpm, about 40 fluid steps


@pytest.fixture(scope="module")
def straight():
    return run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025)


def test_records_are_finite_and_fill_from_rest(straight):
    s = straight.series()
    assert set(s) == set(SERIES)
    n = len(s["t_s"])
    assert n >= 30 and all(len(v) == n for v in s.values())
    assert all(np.isfinite(v).all() for v in s.values())
    assert s["t_s"][-1] == pytest.approx(BEATS * 1.0, rel=1e-9)
    # the LV starts at its stress-free cavity (125 mL) and barely moves in 5 ms of diastole
    assert 115e-6 < s["v_lv_m3"][0] < 130e-6
    assert abs(s["v_lv_m3"][-1] - s["v_lv_m3"][0]) < 0.01 * s["v_lv_m3"][0]
    # the venous reservoir (8 mmHg) fills the atrium: pulmonary inflow, LA pressure rising towards it
    assert (s["q_in_m3_per_s"][5:] > 0).all()
    assert 0.0 < s["p_la_Pa"][-1] < 1.5 * 8.0 * MMHG  # (a start-up overshoot above the 8 mmHg)
    # the aorta's compliant wall starts charged to the Windkessel's 80 mmHg and holds the lumen near it
    # from the first step (rigid, the pressure rose from 0 as the plug pushed it in); the wall feeds the
    # lumen's leaks to the bath and through the closed valve
    assert 60 * MMHG < s["p_ao_Pa"][-1] < 110 * MMHG
    assert (s["q_wall_m3_per_s"][5:] < 0.0).all()
    assert s["p_wk_Pa"][0] == pytest.approx(80 * MMHG, rel=0.01)
    # valves start closed and stay (nearly) closed: no EP yet in the ventricle
    assert s["q_aortic"].max() < 0.05
    assert s["ta_lv_kPa"].max() == 0.0
    assert 0.0 < s["goa_m2"].max() < 0.15e-4  # closed: the coaptation gap only (< 0.15 cm^2, open ~3)


def test_checkpoint_resume_is_bit_identical(straight, tmp_path):
    ck = tmp_path / "ck.npz"
    first = run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, checkpoint_path=ck,
                      stop_after_s=0.0)  # stops after the first chunk, as a killed worker would
    assert ck.exists() and first.scene.fluid.time_s < 0.5 * BEATS * 1.0 + 1e-9
    with np.load(ck) as z:
        assert {"myo_lam", "myo_rate", "myo_t"} <= set(z.files) and math.isfinite(float(z["myo_t"][0]))
    resumed = run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025,
                        checkpoint_path=ck)
    assert straight.resumed_from_s == 0.0
    assert resumed.resumed_from_s == pytest.approx(first.scene.fluid.time_s, rel=1e-12)
    a, b = straight.series(), resumed.series()
    for k in SERIES:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(straight.scene.solid.x, resumed.scene.solid.x)


def test_bad_inputs_and_divergence():
    with pytest.raises(InputError, match="beats"):
        run_heart(Case(severity="normal"), beats=0.0, params=PARAMS)
    with pytest.raises(InputError, match="spacing_mm"):
        HeartSceneParameters(spacing_mm=0.5)
    for bad in ({"seal_points_per_edge": -1}, {"pressure_wall_mesh_ratio": 0.1}, {"aorta_mesh_ratio": 2.0},
                {"channel_damping": 1.5}, {"pericardium_kPa_per_mm": -1.0}, {"pericardium_reach": 0.0},
                {"apex_tether_mm": 100.0}, {"apex_tether_N_per_m": -5.0}, {"lv_k_ta_kPa": 0.0},
                {"vein_resistance_scale": 0.0}, {"tissue_drag": 1.0}, {"tension_length_beta": 30.0},
                {"tension_vmax_per_s": 0.05}, {"tension_hill_curvature": 0.0},
                {"aortic_open_clearance_cells": -0.5}, {"aorta_compliance_mL_per_mmHg": 1.5},
                {"aorta_compliance_mL_per_mmHg": -0.1}, {"aorta_wall_resistance_mmHg_s_per_mL": -1.0},
                {"aortic_hydraulic_offset_cells": -0.1}, {"aortic_hydraulic_offset_cells": 2.5},
                {"aortic_opening_pressure_mmHg": 0.0}):
        with pytest.raises(InputError) as err:
            HeartSceneParameters(**bad)  # type: ignore[arg-type]
        assert err.value.field == next(iter(bad)), bad
    # a step far above the immersed myocardium's limit: the run fails with a cause instead of NaNs
    # (without the tissue drag: with it at 0.5 this run from rest still stood at 0.02 s)
    with pytest.raises(SolverDiverged) as exc:
        big = HeartSceneParameters(spacing_mm=3.0, dt_scale=20.0, tissue_drag=0.0)
        run_heart(Case(severity="normal"), beats=0.02, params=big, chunk_s=0.005)
    assert exc.value.cause in ("nan", "cfl", "energy", "inverted")
    assert math.isfinite(exc.value.time_s)


def test_a_run_whose_blood_outruns_any_jet_fails_with_its_cause():
    """A slow blow-up passes the fluid's energy check (its reference restarts every chunk) and its CFL
    (the step follows it down); the heart's scene fails it once any blood is faster than any jet."""
    from solver.coupling.heart_scene import MAX_BLOOD_SPEED_M_PER_S

    run = run_heart(Case(severity="normal"), beats=0.0005, params=PARAMS)
    fl = run.scene.fluid
    assert fl.stepping.speed_abort_m_per_s == MAX_BLOOD_SPEED_M_PER_S
    _, j, k = (int(c[0]) for c in np.nonzero(run.scene.sensors["masks"]["lv"]))
    fl.padded["u"][:, 1 + j, 1 + k] = 10.0 * MAX_BLOOD_SPEED_M_PER_S  # a row through the LV: divergence-free
    with pytest.raises(SolverDiverged, match="above the bound 15 m/s") as exc:
        fl.advance(steps=1)
    assert exc.value.cause == "speed" and exc.value.step == fl.step_count


def test_aortic_compliance_is_a_share_of_the_cases_arterial_compliance():
    """The aorta's 0.5 mL/mmHg is its share of the 0D model's 1.55; a Case with its own (stiffer) total
    keeps the share and the Windkessel the rest, so the total is the Case's."""
    from solver.coupling.heart_scene import build_heart_scene

    ml_per_mmhg = 1e-6 / MMHG
    sc = build_heart_scene(Case(severity="normal", systemic_compliance_mL_per_mmHg=0.31), PARAMS)
    assert sc.aortic_wall is not None
    c_wall, c_wk = sc.aortic_wall.C / ml_per_mmhg, sc.windkessel.C / ml_per_mmhg
    assert c_wall + c_wk == pytest.approx(0.31, rel=1e-12)
    assert c_wall == pytest.approx(0.31 * 0.5 / 1.55, rel=1e-12)
    assert sc.aortic_wall.wall_pressure_Pa == pytest.approx(80.0 * MMHG, rel=1e-12)
    rigid = build_heart_scene(Case(severity="normal"), HeartSceneParameters(spacing_mm=3.0,
                                                                            aorta_compliance_mL_per_mmHg=0.0))
    assert rigid.aortic_wall is None and rigid.windkessel.C / ml_per_mmhg == pytest.approx(1.55, rel=1e-12)


def test_the_hydraulic_offset_widens_the_aortic_side_and_its_free_orifice():
    from solver.geometry.left_heart import BASE_RIM_MM, left_heart

    p = HeartSceneParameters(spacing_mm=2.5, aortic_hydraulic_offset_cells=0.6)
    g0, g = p.geometry, built_geometry(p)
    assert built_geometry(HeartSceneParameters(spacing_mm=2.5)) == g0
    for name in ("aortic_diameter_mm", "stj_diameter_mm", "descending_diameter_mm"):
        assert getattr(g, name) == pytest.approx(getattr(g0, name) + 3.0), name
    # the root moved in only as far as the base's rim needs, and the wider heart is built
    rim = g0.lv_base_radius_mm - BASE_RIM_MM
    assert g.aortic_offset_mm + 0.5 * g.aortic_diameter_mm == pytest.approx(rim)
    assert g.aortic_offset_mm < g0.aortic_offset_mm
    left_heart(g, spacing_mm=2.5)
    # the band's free orifice is the asked one's, its radius as much wider as the annulus
    r0, r = 0.5 * g0.aortic_diameter_mm, 0.5 * g.aortic_diameter_mm
    assert built_blocked_fraction(p, 0.0) == 0.0
    prev = 0.0
    for b in (0.3, 0.55, 0.8):
        bb = built_blocked_fraction(p, b)
        assert math.sqrt(1.0 - bb) * r == pytest.approx(math.sqrt(1.0 - b) * r0 + 1.5)
        assert prev < bb < b
        prev = bb
