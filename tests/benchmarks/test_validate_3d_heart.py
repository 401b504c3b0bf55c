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
