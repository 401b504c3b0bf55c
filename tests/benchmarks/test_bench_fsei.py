"""Smoke tests of benchmarks/bench_fsei.py: the component model on one tiny level (10 mm cells, 6 mm
Lagrangian spacing), its report with every component at finite positive costs; the coupled loop at 3 mm,
timed by part, and its timers shown to leave the run bit for bit unchanged."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from benchmarks import bench_fsei
from solver.errors import InputError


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


def test_coupled_loop_is_timed_by_part(tmp_path, capsys):
    """The coupled scene at 3 mm (the coarsest the vein plugs allow), 3 steps per window: every part is
    called as often as the step's structure says, the parts lie inside the measured step, the cap binds."""
    out = tmp_path / "coupled.json"
    steps = 3
    (r,) = bench_fsei.main(["--coupled", "--coupled-mm", "3", "--coupled-threads", "1", "--coupled-steps",
                            str(steps), "--coupled-warm", "1", "--json", str(out)])
    text = capsys.readouterr().out
    assert [w["label"] for w in r["windows"]] == ["rest", "EP active"]
    # forcings: the myocardium (Peskin), 5 plugs (4 veins + aorta), the wall shell(s), the direct-forcing IB;
    # hooks: the myocardium's node update, the plugs' and the 0D ends', the run's valves, EP and sampler
    reg, hooks = r["registered"], r["hooks"]
    assert reg["myocardium"] == 1 and reg["0D ends"] == 5 and reg["wall shell"] >= 1 and reg["IB"] == 1, reg
    assert hooks == {"myocardium": 1, "0D ends": 10, "valves": 1, "EP": 1, "sampler": 1}, hooks
    for w in r["windows"]:
        assert w["steps"] == steps and not w["diverged"], w
        p = w["parts"]
        assert set(bench_fsei.COUPLED_PARTS) <= set(p)
        # calls per fluid step: 3 RK3 substeps for each forcing and the Poisson solve; post-step hooks once
        per = {k: 3 * reg.get(k, 0) + hooks.get(k, 0) for k in set(reg) | set(hooks)}
        per.update(Poisson=3, fluid=1)
        assert {k: p[k]["calls"] for k in per} == {k: n * steps for k, n in per.items()}
        for k in bench_fsei.COUPLED_PARTS:
            assert p[k]["wall"] > 0.0 and math.isfinite(p[k]["cpu"]), (k, p[k])
        # the wrapped parts are disjoint pieces of the step: what is left for the fluid's own kernels is a
        # real share (the tendency, predictor and correction alone are ~10-30 % of the step)
        assert 0.03 < p["fluid"]["share"] < 0.8, p["fluid"]
        assert math.isclose(sum(v["share"] for v in p.values()), 1.0, rel_tol=1e-9)
        assert w["step_wall_min_s"] <= w["step_wall_median_s"] <= w["step_wall_max_s"]
        assert w["step_wall_max_s"] <= w["wall_s"] < steps * w["step_wall_max_s"] * (1 + 1e-9)
        # from rest and a little after, the immersed myocardium's cap sets every step, not the CFL
        assert w["cap_bound_steps"] == steps and math.isclose(w["dt_mean_s"], r["dt_solid_s"])
        assert w["dt_cfl_min_s"] > r["dt_solid_s"]
        beat = bench_fsei.coupled_beat(r, w)
        assert math.isclose(beat["steps"], r["period_s"] / r["dt_solid_s"])
        assert math.isclose(beat["wall_min"] * 60.0, beat["steps"] * w["step_wall_s"])
        bw = bench_fsei.coupled_bandwidth(r, w)
        assert bw["bytes"] > 0 and bw["ratio"] > 0.3, bw  # the fluid cannot beat the bandwidth by 3x
    rest, active = r["windows"]
    assert rest["ta_lv_max_kPa"] == 0.0 and active["ta_lv_mean_kPa"] > 0.0
    assert active["ep_t0_ms"] >= bench_fsei.EP_ACTIVE_MS and rest["ep_blocks"] > 0 and active["ep_blocks"] > 0
    assert r["ep_alone"]["to_ms"] == bench_fsei.EP_ACTIVE_MS and r["ep_alone"]["wall_s"] > 0
    data = json.loads(out.read_text())
    assert data["coupled"][0]["windows"][1]["parts"]["EP"]["calls"] == steps
    assert data["meta"]["steps"] == steps and len(data["meta"]["load"]) == 2 and "git" in data["meta"]
    for part in ("| 3 mm, 1 thr. | 40x40x53 | rest |", "| 3 mm, 1 thr. | EP active |", "fluid / bound",
                 "against the 15 minutes"):
        assert part in text, part
    # the report re-rendered from the JSON alone is the same report
    bench_fsei.main(["--coupled", "--from-json", str(out)])
    assert capsys.readouterr().out.strip() == text[text.index("Regenerate with"):].strip()


def test_timers_change_nothing():
    """Two scenes of the same case, one with every forcing, hook and the Poisson solve wrapped in the
    benchmark's timers: after 2 steps the blood, the solid and the 0D state are bit for bit the same, and
    removing the timers gives the fluid back its own callables."""
    from solver.case import Case
    from solver.coupling.heart_run import HeartRun
    from solver.coupling.heart_scene import HeartSceneParameters, build_heart_scene

    runs = [HeartRun(build_heart_scene(Case(severity="normal"), HeartSceneParameters(spacing_mm=3.0,
                                                                                       threads=1)))
            for _ in range(2)]
    fl = runs[1].scene.fluid
    own = (list(fl._forcings), list(fl._post_steps))
    timer = bench_fsei.CoupledTimer(runs[1], bench_fsei.PartClock())
    assert all(isinstance(f, bench_fsei.TimedForcing) for f in fl._forcings)
    for run in runs:
        run.scene.fluid.advance(steps=2)
    timer.remove()
    assert fl._forcings == own[0] and fl._post_steps == own[1] and "solve" not in vars(fl.poisson)
    assert sum(timer.clock.calls.values()) > 0
    a, b = (run.state() for run in runs)
    assert set(a) == set(b)
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k  # activation times: NaN until activated


def test_variants_are_scene_parameters():
    assert bench_fsei.parse_variant("seal_points_per_edge=0, pressure_wall_mesh_ratio=1") == {
        "seal_points_per_edge": 0, "pressure_wall_mesh_ratio": 1}
    for bad in ("spacing_mm=2", "no_such_field=1", "seal_points_per_edge", "cfl=fast"):
        with pytest.raises(InputError):
            bench_fsei.parse_variant(bad)
