"""Guideline grading of aortic stenosis (ASE/EACVI 2009, 2017; AHA/ACC 2020; REFERENCE.md).

Each graded metric gets a grade from ``GRADES``; the overall grade is the one most metrics
agree on (ties go to the more severe), and the report says which metrics disagree.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

GRADES = ("normal", "mild", "moderate", "severe")

#: Lower bounds of mild, moderate, severe for metrics that grow with severity.
_RISING = {
    "jet_velocity_peak_m_per_s": (2.0, 3.0, 4.0),
    "tpd_mean_mmHg": (5.0, 20.0, 40.0),
}
#: Upper bounds of mild, moderate, severe for metrics that shrink with severity (AVA, cm²).
_FALLING = {
    "ava_cm2": (2.0, 1.5, 1.0),
}


def grade_value(metric: str, value: float) -> str:
    """Grade one metric. Raises KeyError for an ungraded metric."""
    if metric in _RISING:
        mild, moderate, severe = _RISING[metric]
        if value >= severe:
            return "severe"
        if value >= moderate:
            return "moderate"
        if value >= mild:
            return "mild"
        return "normal"
    mild, moderate, severe = _FALLING[metric]
    if value < severe:
        return "severe"
    if value < moderate:
        return "moderate"
    if value <= mild:
        return "mild"
    return "normal"


GRADED_METRICS = tuple(_RISING) + tuple(_FALLING)


def thresholds() -> dict[str, dict[str, Any]]:
    """The guideline cut-offs of every graded metric, as :func:`grade_value` applies them.

    ``{"tpd_mean_mmHg": {"direction": "rising", "mild": 5.0, "moderate": 20.0, "severe": 40.0}, ...}``.
    ``rising``: a value at or above a cut-off has that grade (or worse). ``falling`` (AVA): below
    the ``severe`` or ``moderate`` cut-off is that grade, at or below ``mild`` is mild.
    """
    out: dict[str, dict[str, Any]] = {}
    for direction, table in (("rising", _RISING), ("falling", _FALLING)):
        for metric, (mild, moderate, severe) in table.items():
            out[metric] = {"direction": direction, "mild": mild, "moderate": moderate, "severe": severe}
    return out


def grade_all(metrics: dict[str, float]) -> dict[str, Any]:
    """Grade every graded metric present; overall grade and disagreements."""
    per = {k: grade_value(k, metrics[k]) for k in GRADED_METRICS if k in metrics}
    if not per:
        return {"per_metric": {}, "overall": None, "concordant": True, "disagreeing": []}
    counts = Counter(per.values())
    top = max(counts.values())
    overall = max((g for g, c in counts.items() if c == top), key=GRADES.index)
    disagreeing = sorted(k for k, g in per.items() if g != overall)
    out: dict[str, Any] = {
        "per_metric": per,
        "overall": overall,
        "concordant": not disagreeing,
        "disagreeing": disagreeing,
    }
    if "very_severe" not in out and (metrics.get("jet_velocity_peak_m_per_s", 0) >= 5.0
                                      or metrics.get("tpd_mean_mmHg", 0) >= 60.0):
        out["very_severe"] = True
    svi = metrics.get("stroke_volume_index_mL_per_m2")
    if svi is not None:
        out["low_flow"] = bool(svi < 35.0)
    if disagreeing:
        why = "the most severe of theirs (no two agree)" if top == 1 else "the one most metrics give"
        out["note"] = (f"grades disagree: {', '.join(f'{k} says {per[k]}' for k in disagreeing)}; "
                       f"the overall grade {overall} is {why}.")
    return out
