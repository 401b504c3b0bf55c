"""``benchmarks/heart_force_velocity.py``: its variants parse, and a bad one stops with a sentence."""

from __future__ import annotations

import pytest

from benchmarks.heart_force_velocity import VARIANTS, parse_variant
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
