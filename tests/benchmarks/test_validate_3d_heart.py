"""docs/validation-3d.md's renderer (benchmarks/validate_3d_heart.py) on summaries shaped like the level's."""

from __future__ import annotations

import json

from benchmarks import validate_3d_heart as V


def _summary(jet: float, tpd: float, ava: float) -> dict:
    return {"metrics": {"jet_velocity_peak_m_per_s": jet, "tpd_mean_mmHg": tpd, "ava_cm2": ava,
                        "lv_pressure_peak_mmHg": 120.0 + tpd},
            "grades": {"jet_velocity": "normal", "overall": "normal"},
            "convergence": {"fluid_steps": 17800, "cpu_s_per_beat": 1300.0, "cells": [48, 48, 64]},
            "generated_at": "2026-12-12T21:00:00+00:00"}


def test_page_sets_runs_beside_the_paper_and_the_0d_level(tmp_path):
    empty = V.render(tmp_path)
    assert "No coupled run has finished yet" in empty
    (tmp_path / "3d-coarse-normal.json").write_text(json.dumps(_summary(1.4, 2.0, 2.9)))
    (tmp_path / "3d-coarse-severe.json").write_text(json.dumps(_summary(4.1, 40.0, 0.6)))
    page = V.render(tmp_path)
    assert "## normal" in page and "## severe" in page and "## mild" not in page
    row = next(ln for ln in page.splitlines() if ln.startswith("| peak jet velocity") and "1.40" in ln)
    assert "| 1.50 |" in row  # the paper's normal jet
    assert "| 4.90 |" in page  # the paper's severe jet
    trend = page.split("## With severity (3d-coarse)")[1]
    assert "| peak jet velocity (m/s) | 1.40 | 4.10 | yes |" in trend
    assert "| AVA by continuity (cm^2) | 2.90 | 0.60 | yes |" in trend
    assert "| geometric AVA (cm^2) | — | — | no |" in trend  # missing numbers are dashes, never a rise


def test_grades_table_marks_each_case_in_or_out_of_its_grade_per_level(tmp_path):
    def graded(level: str, jet: float, tpd: float, ava: float) -> dict:
        from solver import fidelity
        from solver.metrics.grading import grade_all

        s = _summary(jet, tpd, ava)
        s["grades"] = grade_all(s["metrics"])
        s["model_fingerprint"] = fidelity.get(level).model_fingerprint()
        return s

    (tmp_path / "3d-coarse-mild.json").write_text(json.dumps(graded("3d-coarse", 3.4, 17.0, 1.24)))
    (tmp_path / "3d-medium-mild.json").write_text(json.dumps(graded("3d-medium", 2.8, 15.0, 1.6)))
    (tmp_path / "3d-medium-moderate.json").write_text(json.dumps(graded("3d-medium", 3.5, 25.0, 1.2)))
    page = V.render(tmp_path)
    grades = page.split("## Grades")[1]
    assert "| 3d-coarse | mild | moderate | **mild** | moderate | no |" in grades
    assert "| 3d-medium | mild | **mild** | **mild** | **mild** | yes |" in grades
    assert "| 3d-medium | moderate | **moderate** | **moderate** | **moderate** | yes |" in grades
    assert "## With severity (3d-medium)" in page and "## With severity (3d-coarse)" not in page  # one case


def test_results_not_made_under_the_current_defaults_are_marked(tmp_path):
    from solver import fidelity

    current = _summary(2.8, 15.0, 1.6)
    current["model_fingerprint"] = fidelity.get("3d-coarse").model_fingerprint()
    old = _summary(3.4, 17.0, 1.24)
    old["model_fingerprint"] = "0" * 16
    (tmp_path / "3d-coarse-mild.json").write_text(json.dumps(current))
    (tmp_path / "3d-coarse-moderate.json").write_text(json.dumps(old))
    (tmp_path / "3d-coarse-severe.json").write_text(json.dumps(_summary(4.5, 45.0, 0.6)))  # none recorded
    page = V.render(tmp_path)
    mild, moderate = page.split("## mild")[1].split("## moderate")
    assert V.STALE not in mild and V.STALE in moderate and V.STALE in page.split("## severe")[1]
    assert "| quantity | mild | moderate (other defaults) | severe (other defaults) | rises? |" in page



def test_the_aortic_inflow_not_leaving_by_the_outlet_is_shown_per_beat(tmp_path):
    s = _summary(2.9, 16.0, 1.25)
    # 57.7 mL forward, 7.6 back, 2.4 L/min out at 60 bpm (40 mL per beat): 10.1 mL stayed or leaked
    s["metrics"].update({"stroke_volume_forward_mL": 57.7, "aortic_regurgitant_volume_mL": 7.6,
                         "cardiac_output_outlet_L_per_min": 2.4, "heart_rate_bpm": 60.0})
    (tmp_path / "3d-coarse-mild.json").write_text(json.dumps(s))
    (tmp_path / "3d-coarse-moderate.json").write_text(json.dumps(_summary(3.8, 29.0, 0.88)))
    page = V.render(tmp_path)
    mild = page.split("## mild")[1].split("## moderate")[0]
    assert "| aortic inflow not leaving by the outlet (mL per beat) | 10.1 |" in mild
    moderate = page.split("## moderate")[1]
    assert "| aortic inflow not leaving by the outlet (mL per beat) | — |" in moderate  # numbers missing


def _paper_summary(level: str, case: str, scale: float) -> dict:
    """A summary whose published metrics are the paper's times ``scale``, made under ``level``'s defaults."""
    from solver import fidelity
    from solver.paper import case_values, table

    pv = case_values(case)
    m = {"jet_velocity_peak_m_per_s": pv["jet_velocity_peak_m_per_s"], "tpd_mean_mmHg": pv["tpd_mean_mmHg"],
         "tpd_peak_mmHg": 2.0 * pv["tpd_mean_mmHg"], "ava_cm2": pv["ava_cm2"],
         "lv_pressure_peak_mmHg": pv["lv_pressure_peak_mmHg"], "max_wss_aorta_Pa": pv["aortic_wss_max_Pa"],
         "max_wss_leaflets_Pa": float(table()["leaflet_wss_normal_max_Pa"])}
    s = _summary(0.0, 0.0, 0.0)
    s["metrics"] = {k: v * scale for k, v in m.items()}
    s["convergence"].update({"cpu_s": 2600.0, "cpu_s_per_beat": 1300.0 if level == "3d-coarse" else 2600.0})
    s["model_fingerprint"] = fidelity.get(level).model_fingerprint()
    return s


def test_publish_measures_the_errors_and_refuses_missing_or_stale_runs(tmp_path):
    import pytest

    with pytest.raises(SystemExit, match="missing"):
        V.published_levels(tmp_path, {lv: 1.0 for lv in V.LEVELS})
    for case in V.CASES:  # 3d-medium on the paper, 3d-coarse 10 % above it everywhere
        (tmp_path / f"3d-medium-{case}.json").write_text(json.dumps(_paper_summary("3d-medium", case, 1.0)))
        (tmp_path / f"3d-coarse-{case}.json").write_text(json.dumps(_paper_summary("3d-coarse", case, 1.1)))
    out = V.published_levels(tmp_path, {"3d-coarse": 400.0, "3d-medium": 600.0})
    coarse, medium = out["3d-coarse"], out["3d-medium"]
    assert set(coarse["relative_error"]) == set(V.PUBLISHED)
    assert all(abs(e - 0.1) < 1e-9 for e in coarse["relative_error"].values())
    assert all(e < 1e-12 for e in medium["relative_error"].values())
    # between the grids: 10 % of the finer for the coarse one; order 1 from 2.5 to 2.0 mm puts the finer
    # one's own at 1 / (1.25 - 1) = 4 times that
    assert all(abs(e - 0.1) < 1e-9 for e in coarse["discretisation_error"].values())
    assert all(abs(e - 4.0 * 0.1) < 1e-9 for e in medium["discretisation_error"].values())
    assert coarse["cpu_s_per_beat"] == 1300.0 and medium["peak_memory_MB"] == 600.0
    assert coarse["cases"]["severe"]["metrics"]["leaflet_wss_max_Pa"] > 0
    stale = _paper_summary("3d-coarse", "mild", 1.0)
    stale["model_fingerprint"] = "0" * 16
    (tmp_path / "3d-coarse-mild.json").write_text(json.dumps(stale))
    with pytest.raises(SystemExit, match="current model defaults"):
        V.published_levels(tmp_path, {lv: 1.0 for lv in V.LEVELS})
