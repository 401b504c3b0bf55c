"""The measured ladder: the data file GET /v1/fidelities serves, docs/fidelity.md, and how scripts merge."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from benchmarks import fidelity_report
from solver import fidelity

ROOT = Path(__file__).resolve().parents[2]


def test_update_measured_merges_scripts_and_refuses_nan(tmp_path, monkeypatch):
    monkeypatch.setattr(fidelity, "DATA_FILE", tmp_path / "f.json")
    fidelity.update_measured({"0d": {"cpu_s_per_beat": 1e-3, "relative_error": {"tpd": 0.5}}}, "script-0d",
                             "2026-01-01T00:00:00+00:00", {"python": "3.11"})
    fidelity.update_measured({"3d-x": {"cpu_s_per_beat": 9.0},
                              "0d": {"relative_error_finest_3d": {"tpd": 0.7}}}, "script-3d",
                             "2026-01-02T00:00:00+00:00", {"python": "3.11", "git_commit": "abc"})
    data = json.loads((tmp_path / "f.json").read_text())
    assert data["levels"]["0d"] == {"cpu_s_per_beat": 1e-3, "relative_error": {"tpd": 0.5},
                                    "relative_error_finest_3d": {"tpd": 0.7}}
    assert data["levels"]["3d-x"] == {"cpu_s_per_beat": 9.0}
    assert set(data["runs"]) == {"script-0d", "script-3d"} and data["generated_at"].startswith("2026-01-02")
    # a re-run of the first script replaces its keys only
    fidelity.update_measured({"0d": {"cpu_s_per_beat": 2e-3}}, "script-0d", "2026-01-03T00:00:00+00:00", {})
    data = json.loads((tmp_path / "f.json").read_text())
    assert data["levels"]["0d"]["cpu_s_per_beat"] == 2e-3 and data["levels"]["0d"]["relative_error_finest_3d"]
    before = (tmp_path / "f.json").read_text()
    with pytest.raises(ValueError):
        fidelity.update_measured({"0d": {"cpu_s_per_beat": math.nan}}, "script-0d", "2026-01-04", {})
    assert (tmp_path / "f.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]


def test_docs_page_is_the_data_file_rendered():
    page = (ROOT / "docs" / "fidelity.md").read_text()
    stale = "docs/fidelity.md is stale: run python -m benchmarks.fidelity_report"
    assert page == fidelity_report.render(), stale


def test_every_registered_level_is_measured_and_0d_against_3d_too():
    levels = fidelity.measured()["levels"]
    # every level offered to jobs is measured (a level registered with available=False is not offered and
    # need not be)
    real = [n for n, lv in fidelity.REGISTRY.items() if not n.startswith("test-") and lv.available]
    assert set(levels) == set(real)
    for name in real:
        lv = levels[name]
        assert lv["cpu_s_per_beat"] > 0 and lv["peak_memory_MB"] > 0, name
        errs = lv["relative_error"]
        assert errs and all(math.isfinite(v) and v >= 0 for v in errs.values()), name
        # only outputs the level produces carry an error
        assert set(lv["relative_error"]) <= fidelity.REGISTRY[name].outputs, name
    # the 0d level's error against the finest 3D valve level (the scene it drives) is measured, not assumed
    finest = max((n for n in real if n.startswith("3d-valve-")), key=lambda n: fidelity.REGISTRY[n].cost_rank)
    zero = levels["0d"]
    assert finest in zero["relative_error_finest_3d_reference"]
    assert {"jet_velocity", "tpd"} <= set(zero["relative_error_finest_3d"])
    # a 3D systole costs more than a 0D beat: the ladder is ordered by measured cost as by rank
    by_rank = sorted(real, key=lambda n: fidelity.REGISTRY[n].cost_rank)
    three = [n for n in by_rank if n.startswith("3d-")]
    assert [levels[n]["cpu_s_per_beat"] for n in three] == sorted(levels[n]["cpu_s_per_beat"] for n in three)
    assert min(levels[n]["cpu_s_per_beat"] for n in three) > levels["0d"]["cpu_s_per_beat"]
