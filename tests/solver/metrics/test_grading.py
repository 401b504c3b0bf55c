import pytest

from solver.metrics.grading import GRADED_METRICS, GRADES, grade_all, grade_value, thresholds


@pytest.mark.parametrize(("metric", "value", "grade"), [
    ("jet_velocity_peak_m_per_s", 1.99, "normal"), ("jet_velocity_peak_m_per_s", 2.0, "mild"),
    ("jet_velocity_peak_m_per_s", 3.0, "moderate"), ("jet_velocity_peak_m_per_s", 4.0, "severe"),
    ("tpd_mean_mmHg", 4.9, "normal"), ("tpd_mean_mmHg", 19.9, "mild"), ("tpd_mean_mmHg", 20, "moderate"),
    ("tpd_mean_mmHg", 40, "severe"), ("ava_cm2", 2.1, "normal"), ("ava_cm2", 1.49, "moderate"),
    ("ava_cm2", 1.5, "mild"), ("ava_cm2", 1.6, "mild"), ("ava_cm2", 0.99, "severe"),
])
def test_guideline_thresholds(metric, value, grade):
    assert grade_value(metric, value) == grade


def test_disagreement_is_reported():
    g = grade_all({"jet_velocity_peak_m_per_s": 3.5, "tpd_mean_mmHg": 25.0, "ava_cm2": 0.8})
    assert g["overall"] == "moderate"
    assert not g["concordant"]
    assert g["disagreeing"] == ["ava_cm2"]
    assert "ava_cm2 says severe" in g["note"]


def test_ties_go_to_the_more_severe_grade():
    g = grade_all({"jet_velocity_peak_m_per_s": 3.5, "ava_cm2": 0.8})
    assert g["overall"] == "severe"
    # two or three metrics, each its own grade: the note must not claim a majority
    assert "no two agree" in g["note"] and "most metrics give" not in g["note"]
    g = grade_all({"jet_velocity_peak_m_per_s": 4.2, "tpd_mean_mmHg": 24.0, "ava_cm2": 1.6})
    assert g["overall"] == "severe" and g["disagreeing"] == ["ava_cm2", "tpd_mean_mmHg"]
    assert "no two agree" in g["note"] and "most metrics give" not in g["note"]


def test_thresholds_are_the_cut_offs_grade_value_applies():
    table = thresholds()
    assert set(table) == set(GRADED_METRICS)
    assert table["jet_velocity_peak_m_per_s"] == {
        "direction": "rising", "mild": 2.0, "moderate": 3.0, "severe": 4.0,
    }
    assert table["ava_cm2"]["direction"] == "falling"
    for metric, t in table.items():
        for g in GRADES[1:]:
            # A rising metric reaches grade g at its cut-off; a falling one just below it.
            at = t[g] if t["direction"] == "rising" else t[g] - 1e-9
            assert GRADES.index(grade_value(metric, at)) >= GRADES.index(g), (metric, g)
            before = t[g] - 1e-9 if t["direction"] == "rising" else t[g] + 1e-9
            assert GRADES.index(grade_value(metric, before)) < GRADES.index(g), (metric, g)
    table["ava_cm2"]["mild"] = 99  # a copy: callers cannot change the grading
    assert thresholds()["ava_cm2"]["mild"] == 2.0
