"""``benchmarks/heart_force_velocity.py``: its variants parse (a bad one stops with a sentence) and its
leak sums."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.heart_force_velocity import VARIANTS, aortic_volumes, parse_variant
from solver.coupling.heart_scene import HeartSceneParameters


def test_variants_parse_into_scene_parameters():
    for text in VARIANTS:
        label, kw = parse_variant(text)
        assert label and HeartSceneParameters(**kw)  # type: ignore[arg-type]
    assert parse_variant("hill:tension_vmax_per_s=5,lv_k_ta_kPa=100") == (
        "hill", {"tension_vmax_per_s": 5.0, "lv_k_ta_kPa": 100.0})
    assert parse_variant("defaults:") == ("defaults", {})
    for bad in ("no-colon", ":lv_k_ta_kPa=1", "x:lv_k_ta_kPa", "x:lv_k_ta_kPa=fast"):
        with pytest.raises(SystemExit, match="variant"):
            parse_variant(bad)


def test_a_whole_number_field_takes_an_int_and_refuses_a_fraction():
    from benchmarks.heart_force_velocity import scene_with
    from solver.errors import InputError

    p = scene_with({"ib_iterations": 2.0, "channel_damping": 0.25}, 2.5)
    assert p.ib_iterations == 2 and type(p.ib_iterations) is int and p.channel_damping == 0.25
    with pytest.raises(InputError, match="ib_iterations takes a whole number"):
        scene_with({"ib_iterations": 2.5}, 2.5)


def test_the_aortic_leak_is_what_the_valve_let_in_less_the_outlet_and_the_compliance():
    t = np.linspace(0.0, 0.5, 11)
    ramp = t / 0.5  # trapezoids are exact on linear records
    s = {"t_s": t, "q_av_m3_per_s": 200e-6 * ramp, "q_out_m3_per_s": np.full(11, 60e-6),
         "q_wall_m3_per_s": -20e-6 * ramp}
    v = aortic_volumes(s)
    assert v["aortic_valve_net_mL"] == pytest.approx(50.0) and v["outlet_mL"] == pytest.approx(30.0)
    assert v["aortic_wall_mL"] == pytest.approx(-5.0)  # the compliance gave volume back
    assert v["aortic_leak_mL"] == pytest.approx(25.0)


def test_a_variant_whose_parts_collide_reports_why_instead_of_losing_the_others():
    from benchmarks.heart_force_velocity import _first_systole_or_reason

    r = _first_systole_or_reason("too tall", {"geometry.stj_diameter_mm": 28.0}, 0.01, 2.5, "normal")
    assert r["label"] == "too tall" and "box" in r["error"], r


def test_a_variant_that_diverges_reports_its_reason():
    from benchmarks.heart_force_velocity import _first_systole_or_reason

    r = _first_systole_or_reason("big step", {"dt_scale": 20.0, "tissue_drag": 0.0}, 0.02, 3.0, "normal")
    assert r["label"] == "big step" and r["error"], r
