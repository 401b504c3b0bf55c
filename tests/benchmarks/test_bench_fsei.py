"""Smoke test of benchmarks/bench_fsei.py: one tiny level (10 mm cells, 6 mm Lagrangian spacing) runs,
and its report has every component with finite positive costs."""

from __future__ import annotations

import json
import math
import re

from benchmarks import bench_fsei


def test_tiny_level_reports_every_component(tmp_path, capsys):
    out = tmp_path / "fsei.json"
    results = bench_fsei.main(["--tiny", "--repeats", "1", "--ep-ms", "0.1", "--json", str(out)])
    text = capsys.readouterr().out
    tiny, paper = results
    assert tiny["level"] == "tiny" and "estimated" in paper["level"]
    assert paper["n_cells"] == 256 * 256 * 342 and paper["steps"] > tiny["steps"]
    for r in results:
        assert set(r["per_step"]) == set(bench_fsei.COMPONENTS)
        for comp in bench_fsei.COMPONENTS:
            for q in ("best", "mean", "cpu"):
                v = r["per_step"][comp][q]
                assert math.isfinite(v) and v > 0.0, (r["level"], comp, q, v)
        beat = bench_fsei.per_beat(r)
        assert math.isclose(beat["total"]["wall"], sum(beat[c]["wall"] for c in bench_fsei.COMPONENTS))
    # the step budget: CFL-limited at 5 m/s, 0.5 h / U
    assert math.isclose(tiny["dt"], 0.5 * 10e-3 / 5.0) and tiny["steps"] == 800
    assert tiny["solid_substeps"] >= 1 and tiny["markers"] > 0 and tiny["verlet_leaflet_dt"] > 0
    # the printed table: a row per component (and the Poisson share), positive numbers in it
    for comp in (*bench_fsei.COMPONENTS, "of which Poisson", "**total**"):
        rows = [ln for ln in text.splitlines() if ln.startswith("|") and comp in ln.split("|")[1]]
        assert len(rows) >= 2, comp  # the tiny level and the paper estimate
        for ln in rows:
            nums = [float(x) for x in re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?![\w.])", ln.split("|", 3)[3])]
            assert nums and all(math.isfinite(x) for x in nums) and max(nums) > 0, ln
    assert "coupling overheads not included" in text and "triad" in text
    assert json.loads(out.read_text())["results"][0]["level"] == "tiny"
