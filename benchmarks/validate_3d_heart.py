"""Validate the coupled left heart (``3d-coarse``, ``3d-medium``) against the paper's table and the 0D level.

Runs each case at each level through :func:`solver.run.simulate` (two beats from rest, the first
discarded; checkpointed under the level's model fingerprint, so an interrupted validation resumes,
and never from a run made under other defaults), keeps each result's summary as JSON in
``--results`` (default ``benchmarks/data/heart3d``) with its result file (``.h5``, not kept in git:
``--pictures`` renders from it), and writes ``docs/validation-3d.md`` from every
summary found there beside the paper's table (``solver/data/paper_table.json``) and the 0D level run
now. Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/validate_3d_heart.py --cases normal severe --levels 3d-coarse
    PYTHONPATH=. .venv/bin/python benchmarks/validate_3d_heart.py --render-only     # the page from the JSONs
    PYTHONPATH=. .venv/bin/python benchmarks/validate_3d_heart.py --pictures        # and the pictures
    PYTHONPATH=. .venv/bin/python benchmarks/validate_3d_heart.py --publish         # into fidelities.json

``--publish`` measures each level from its four current summaries (cost per beat, error against the
paper's table, discretisation error from the two grids) and its peak memory (a child process that builds
the scene and runs its first 10 ms), merges them into ``solver/data/fidelities.json`` (what the planner
and ``GET /v1/fidelities`` serve) and rewrites ``docs/fidelity.md``; it refuses while a case is missing
or was made under other model defaults.

A whole case costs about 45 minutes at 2.5 mm on this machine's two cores (``docs/left-heart.md``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import time
from pathlib import Path
from typing import Any

from benchmarks.validate_3d_levels import (  # as the valve levels do
    ASSUMED_ORDER,
    _paper_value,
    _rel,
    machine_record,
)
from solver import fidelity

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "data" / "heart3d"
DOC = ROOT / "docs" / "validation-3d.md"
CASES = ("normal", "mild", "moderate", "severe")
LEVELS = ("3d-coarse", "3d-medium")
#: said of a kept result not known to be made under the level's current model defaults
#: (:meth:`solver.fidelity.FidelityLevel.model_fingerprint`)
STALE = "Not known to be made under the level's current model defaults"

#: (label, our metric key, paper table key or None, unit format)
ROWS = (
    ("peak jet velocity (m/s)", "jet_velocity_peak_m_per_s", "jet_velocity_peak_m_per_s", "{:.2f}"),
    ("mean TPD, Bernoulli from the jet (mmHg)", "tpd_mean_mmHg", "tpd_mean_mmHg", "{:.1f}"),
    ("mean TPD, probes LV - aorta (mmHg)", "tpd_net_mean_mmHg", None, "{:.1f}"),
    ("AVA by continuity (cm^2)", "ava_cm2", "aortic_valve_area_cm2", "{:.2f}"),
    ("geometric AVA (cm^2)", "ava_geometric_cm2", None, "{:.2f}"),
    ("peak LV pressure (mmHg)", "lv_pressure_peak_mmHg", "lv_pressure_peak_mmHg", "{:.0f}"),
    ("peak aortic pressure over the ejection (mmHg)", "aortic_pressure_systolic_mmHg",
     "aortic_pressure_peak_mmHg", "{:.0f}"),
    ("diastolic aortic pressure (mmHg)", "aortic_pressure_diastolic_mmHg", None, "{:.0f}"),
    ("peak aortic pressure over the beat, closure spike included (mmHg)", "aortic_pressure_peak_mmHg", None,
     "{:.0f}"),
    ("stroke volume (mL)", "stroke_volume_mL", None, "{:.0f}"),
    ("ejection fraction", "ejection_fraction", None, "{:.2f}"),
    ("aortic regurgitant fraction", "aortic_regurgitant_fraction", None, "{:.2f}"),
    ("aortic inflow not leaving by the outlet (mL per beat)", "aortic_inflow_not_out_mL", None, "{:.1f}"),
    ("peak kinetic energy (mJ)", "kinetic_energy_systolic_peak_mJ", None, "{:.1f}"),
)


def _path(results: Path, level: str, case: str, suffix: str) -> Path:
    return results / f"{level}-{case}{suffix}"


def run_one(level: str, case_label: str, results: Path) -> dict[str, Any]:
    """Simulate one case at one level (resuming from its checkpoint) and keep its summary."""
    from solver.case import Case
    from solver.output.hdf5 import write_result
    from solver.output.provenance import provenance
    from solver.run import simulate

    results.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    last = [t0]

    def progress(fraction: float, stage: str) -> None:
        now = time.perf_counter()
        if now - last[0] > 60:
            last[0] = now
            print(f"  {level} {case_label}: {100 * fraction:5.1f} % ({stage}), {now - t0:.0f} s", flush=True)

    fingerprint = fidelity.get(level).model_fingerprint()
    # named by the fingerprint: never resumed under other defaults
    checkpoint = _path(results, level, case_label, f".{fingerprint}.ckpt.npz")
    res = simulate(Case(severity=case_label), level, progress=progress, checkpoint_path=checkpoint)
    write_result(res, _path(results, level, case_label, ".h5"))  # its fields, for --pictures
    summary = res.summary()
    summary["generated_at"] = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    summary["machine"] = provenance(time.perf_counter() - t0)
    summary["model_fingerprint"] = fingerprint
    out = _path(results, level, case_label, ".json")
    out.write_text(json.dumps(summary, indent=1, default=float, allow_nan=True) + "\n")
    checkpoint.unlink(missing_ok=True)
    return summary


def summary_from_checkpoint(path: Path, level: str, case_label: str, discard_beats: int) -> dict[str, Any]:
    """A summary from the records kept in a run's checkpoint (a run that stopped or diverged): over the
    whole beats recorded after the first ``discard_beats`` (:func:`solver.metrics.beat3d.beat_metrics`),
    or, when the record is shorter than that, over the record itself, from rest to where it stops
    (:func:`solver.metrics.beat3d.window_metrics`: its first systole). The convergence block says which."""
    import numpy as np

    from solver.case import Case
    from solver.coupling.heart_level import RESOLUTIONS_MM, scene_parameters
    from solver.coupling.heart_scene import built_geometry
    from solver.metrics.beat3d import SERIES, beat_metrics, window_metrics

    case = Case(severity=case_label)
    with np.load(path) as z:
        series = {k: np.asarray(z[f"rec_{k}"], dtype=float) for k in SERIES}
        dt_s = np.asarray(z["rec_dt_s"], dtype=float)
    period = 60.0 / case.heart_rate_bpm
    r_a = 0.5e-3 * built_geometry(scene_parameters(RESOLUTIONS_MM[level])).aortic_diameter_mm
    area = float(np.pi * r_a * r_a)  # the built annulus, as the level's own run takes it
    t_end = float(series["t_s"][-1])
    if t_end >= (discard_beats + 1) * period:
        out = beat_metrics(series, period, discard_beats=discard_beats, lvot_area_m2=area)
        kind = (f"from the records of a checkpoint ({t_end:.3f} s simulated; {out['beats_used']} whole "
                f"beat(s) kept after discarding {discard_beats})")
    else:
        out = window_metrics(series, t_end, lvot_area_m2=area)
        kind = (f"FIRST SYSTOLE ONLY: the record of a run from rest that stopped at {t_end:.3f} s, before "
                "its first beat ended (no periodic state; diastolic and whole-beat numbers cover the record)")
    parts = path.name.split(".")  # run_one's checkpoints: <level>-<case>.<model fingerprint>.ckpt.npz
    made = {"model_fingerprint": parts[1]} if len(parts) == 4 and parts[2:] == ["ckpt", "npz"] else {}
    return {**made, "metrics": out["metrics"], "grades": out["grades"],
            "convergence": {"kind": kind, "fluid_steps": int(len(series["t_s"])),
                            "resolution_mm": RESOLUTIONS_MM[level], "dt_mean_us": float(1e6 * dt_s.mean()),
                            "simulated_s": t_end},
            "generated_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds")}


#: the pictures ``--pictures`` renders from each kept result's HDF5 file (the job service's renderers)
PICTURES = ("wiggers", "flow_energy", "aorta_wss", "leaflet_wss", "plane_velocity", "plane_pressure",
            "potential")


def _picture(case: str, art: str) -> Path:
    return ROOT / "docs" / "img" / f"heart3d-{case}-{art}.png"


def render_pictures(results: Path, level: str = "3d-coarse") -> list[Path]:
    """Render the Wiggers diagram and the 3D pictures of every case whose ``level`` result file is in
    ``results`` into ``docs/img/heart3d-<case>-<picture>.png``, with the renderers the job service uses."""
    import os

    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    from solver.output.hdf5 import read_result
    from solver.output.plots import plot_flow_energy, plot_wiggers
    from worker.execute import RENDERERS

    out = []
    for case in CASES:
        h5 = _path(results, level, case, ".h5")
        if not h5.exists():
            continue
        res = read_result(h5)
        events = res["summary"].get("events", {})
        out.append(plot_wiggers(res["timeseries"], events, _picture(case, "wiggers"),
                                title=f"{level}, {case}: the kept beat (phase-averaged)"))
        metrics = res["summary"]["metrics"]
        out.append(plot_flow_energy(res["timeseries"], metrics, _picture(case, "flow_energy"),
                                    title=f"{level}, {case}: K(t) in LV + LA + aorta, valve flows"))
        for art in PICTURES[2:]:
            RENDERERS[art](h5, _picture(case, art))
            out.append(_picture(case, art))
    return out


def with_derived(metrics: dict[str, Any]) -> dict[str, Any]:
    """``metrics`` with ``aortic_inflow_not_out_mL``: the forward volume through the aortic valve less the
    regurgitant one and the outlet's (its cardiac output over the beat), i.e. what the aorta lost to the
    bath through its wall plus what its compliance kept over the beat (NaN where a number is missing)."""
    need = ("stroke_volume_forward_mL", "aortic_regurgitant_volume_mL", "cardiac_output_outlet_L_per_min",
            "heart_rate_bpm")
    fwd, back, co, hr = (float(metrics.get(k, math.nan)) for k in need)
    return {**metrics, "aortic_inflow_not_out_mL": fwd - back - 1000.0 * co / hr}


def _fmt(fmt: str, v: Any) -> str:
    return fmt.format(v) if isinstance(v, (int, float)) and math.isfinite(v) else "—"


def render(results: Path) -> str:
    from solver.case import Case
    from solver.run import simulate

    paper = json.loads((ROOT / "solver" / "data" / "paper_table.json").read_text())
    found: dict[tuple[str, str], dict[str, Any]] = {}
    for level in LEVELS:
        for case in CASES:
            p = _path(results, level, case, ".json")
            if p.exists():
                found[(level, case)] = json.loads(p.read_text())
                found[(level, case)]["metrics"] = with_derived(found[(level, case)].get("metrics", {}))
                made = found[(level, case)].get("model_fingerprint")  # run_one's (absent: not known)
                found[(level, case)]["_current"] = made == fidelity.get(level).model_fingerprint()
    zero = {c: simulate(Case(severity=c), "0d").metrics for c in CASES}
    cmd = "PYTHONPATH=. .venv/bin/python benchmarks/validate_3d_heart.py --render-only"
    lines = ["# Validation of the coupled left heart (issue #8)", "", f"<!-- generated by: {cmd} -->", "",
             "Each column is one case at one level, beside the paper's table and the 0D level run when this "
             "page was made; the line under each table says which record it comes from (two beats from "
             "rest with the second kept, or, for a run that stopped, the record up to where it stopped). "
             "A dash: no such number. The levels are offered to jobs with these runs as their measured cost "
             "and error (`--publish`, `docs/fidelity.md`); issue #8 stays open until every case is in its "
             "clinical grade at the finer resolution (`docs/left-heart.md`).", ""]
    if not found:
        lines += ["**No coupled run has finished yet.**", ""]
    for case in CASES:
        cols = [(lv, found[(lv, case)]) for lv in LEVELS if (lv, case) in found]
        if not cols:
            continue
        i = paper["cases"].index(case)
        lines += [f"## {case}", "", "| quantity | " + " | ".join(lv for lv, _ in cols) + " | paper | 0D |",
                  "|---|" + "---|" * (len(cols) + 2)]
        for label, key, pkey, fmt in ROWS:
            vals = [_fmt(fmt, s["metrics"].get(key)) for _, s in cols]
            pv = _fmt(fmt, paper[pkey][i]) if pkey else "—"
            zv = _fmt(fmt, zero[case].get(key))
            lines.append(f"| {label} | " + " | ".join(vals) + f" | {pv} | {zv} |")
        for lv, s in cols:
            g = s.get("grades", {})
            conv = s.get("convergence", {})
            grades = ", ".join(f"{k}: {v}" for k, v in g.items() if isinstance(v, str))
            cost = (f", {conv['cpu_s_per_beat']:.0f} CPU-s per beat" if "cpu_s_per_beat" in conv else "")
            stale = "" if s["_current"] else f" **{STALE}.**"
            lines += ["", f"- `{lv}`: {conv.get('kind', '')}. Grades: {grades.rstrip('.') or '—'}. "
                          f"{conv.get('fluid_steps', '?')} fluid steps{cost}; "
                          f"kept {s.get('generated_at', '?')}.{stale}"]
        lines.append("")
        pics = [p for p in (_picture(case, a) for a in PICTURES) if p.exists()]
        if pics:
            lines += [f"Pictures of the `3d-coarse` result ({', '.join(PICTURES)}; made by `--pictures` "
                      "from the result file with the job service's renderers):", ""]
            lines += [f"![{p.stem}](img/{p.name})" for p in pics] + [""]
    for level in LEVELS:
        have = [c for c in CASES if (level, c) in found]
        if len(have) < 2:
            continue
        heads = [c if found[(level, c)]["_current"] else f"{c} (other defaults)" for c in have]
        lines += [f"## With severity ({level})", "", "| quantity | " + " | ".join(heads) + " | rises? |",
                  "|---|" + "---|" * (len(have) + 1)]
        for label, key, _p, fmt in ROWS[:7]:
            vals = [found[(level, c)]["metrics"].get(key, math.nan) for c in have]
            ok = all(b > a for a, b in zip(vals, vals[1:], strict=False))
            if "AVA" in label:
                ok = all(b < a for a, b in zip(vals, vals[1:], strict=False))
            cells = " | ".join(_fmt(fmt, v) for v in vals)
            lines.append(f"| {label} | {cells} | {'yes' if ok else 'no'} |")
        lines.append("")
    lines += grade_table(found)
    return "\n".join(lines)


#: The metrics issue #8 asks each case to be in its clinical grade on (at the finer resolution), and AVA.
GRADED = (("jet", "jet_velocity_peak_m_per_s"), ("mean TPD", "tpd_mean_mmHg"), ("AVA", "ava_cm2"))


def grade_table(found: dict[tuple[str, str], dict[str, Any]]) -> list[str]:
    """Each result's clinical grade per metric (:func:`solver.metrics.grading.grade_all`) against its
    case's, and whether it is in its grade on both the jet and the mean TPD."""
    if not found:
        return []
    lines = ["## Grades", "", "Each metric's clinical grade (REFERENCE.md's thresholds) against the case's "
             "own; **bold**: in its grade.", "",
             "| level | case | " + " | ".join(n for n, _ in GRADED) + " | jet and mean TPD in grade |",
             "|---|---|" + "---|" * (len(GRADED) + 1)]
    for level in LEVELS:
        for case in CASES:
            if (level, case) not in found:
                continue
            per = found[(level, case)].get("grades", {}).get("per_metric", {})
            cells = [f"**{per[k]}**" if per.get(k) == case else per.get(k, "—") for _, k in GRADED]
            both = all(per.get(k) == case for _, k in GRADED[:2])
            label = case if found[(level, case)]["_current"] else f"{case} (other defaults)"
            lines.append(f"| {level} | {label} | " + " | ".join(cells) + f" | {'yes' if both else 'no'} |")
    return lines + [""]


#: Planner output -> (the heart summary's metric, the paper table's metric, cases compared); the worst
#: relative error over those cases is the level's ``relative_error``
PUBLISHED = {
    "jet_velocity": ("jet_velocity_peak_m_per_s", "jet_velocity_peak_m_per_s", CASES),
    "tpd": ("tpd_mean_mmHg", "tpd_mean_mmHg", CASES),
    "ava": ("ava_cm2", "ava_cm2", CASES),
    "pressures": ("lv_pressure_peak_mmHg", "lv_pressure_peak_mmHg", CASES),
    "wss_aorta": ("max_wss_aorta_Pa", "aortic_wss_max_Pa", CASES),
    "wss_leaflets": ("max_wss_leaflets_Pa", "leaflet_wss_max_Pa", ("normal",)),
}
#: The fidelity report's per-case columns, from a heart summary's metrics
CASE_METRICS = {"jet_velocity_peak_m_per_s": "jet_velocity_peak_m_per_s", "tpd_mean_mmHg": "tpd_mean_mmHg",
                "tpd_peak_mmHg": "tpd_peak_mmHg", "ava_cm2": "ava_cm2",
                "leaflet_wss_max_Pa": "max_wss_leaflets_Pa", "aortic_wss_max_Pa": "max_wss_aorta_Pa",
                "lv_pressure_peak_mmHg": "lv_pressure_peak_mmHg"}


def peak_memory_MB(level: str) -> float:
    """Peak resident memory (MB) of a child process that builds ``level``'s scene for the normal case and
    runs its first 10 ms (the arrays a run holds are all made by then)."""
    import subprocess
    import sys

    code = ("import resource; from solver.case import Case; "
            "from solver.coupling.heart_level import RESOLUTIONS_MM, scene_parameters; "
            "from solver.coupling.heart_run import run_heart; "
            f"run_heart(Case(severity='normal'), beats=0.01, "
            f"params=scene_parameters(RESOLUTIONS_MM[{level!r}])); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return float(out.stdout.strip().splitlines()[-1])


def published_levels(results: Path, memory: dict[str, float]) -> dict[str, dict[str, Any]]:
    """Each level's ``fidelities.json`` entry from its four current summaries in ``results`` (raises
    SystemExit naming a missing or stale one) and its measured peak memory."""
    found: dict[str, dict[str, dict[str, Any]]] = {}
    for level in LEVELS:
        current = fidelity.get(level).model_fingerprint()
        for case in CASES:
            p = _path(results, level, case, ".json")
            if not p.exists():
                raise SystemExit(f"--publish: {p.name} is missing (run the case first).")
            s = json.loads(p.read_text())
            if s.get("model_fingerprint") != current:
                raise SystemExit(f"--publish: {p.name} was not made under {level}'s current model defaults "
                                 f"(fingerprint {current}); run it again.")
            found.setdefault(level, {})[case] = s
    out: dict[str, dict[str, Any]] = {}
    for level, cases in found.items():
        per_beat = [c["convergence"]["cpu_s_per_beat"] for c in cases.values()]
        errs = {o: max(_rel(cases[c]["metrics"][m], pv) for c in which
                       if (pv := _paper_value(c, pm)) is not None)
                for o, (m, pm, which) in PUBLISHED.items()}
        out[level] = {
            "cpu_s_per_beat": sum(per_beat) / len(per_beat),
            "cpu_s_per_beat_max": max(per_beat),
            "cpu_s_per_beat_note": ("CPU s per simulated beat of two beats from rest (the first discarded), "
                                    "one thread, two runs at a time on the two cores"),
            "peak_memory_MB": memory[level],
            "cases": {c: {"cells": s["convergence"]["cells"], "steps": s["convergence"]["fluid_steps"],
                          "cpu_s": s["convergence"]["cpu_s"],
                          "metrics": {k: s["metrics"][m] for k, m in CASE_METRICS.items()}}
                      for c, s in cases.items()},
            "relative_error": errs,
            "relative_error_reference": ("paper table (3D FSEI), worst of the four cases (wss_leaflets: "
                                         "the normal case's leaflet maximum only; pressures: the peak LV "
                                         "pressure)"),
        }
    coarse, fine = LEVELS
    from solver.coupling.heart_level import RESOLUTIONS_MM

    pair = {o: max(_rel(found[coarse][c]["metrics"][m], found[fine][c]["metrics"][m]) for c in which)
            for o, (m, _, which) in PUBLISHED.items()}
    out[coarse]["discretisation_error"] = pair
    out[coarse]["discretisation_error_reference"] = f"{fine}, worst over the four cases"
    fac = 1.0 / ((RESOLUTIONS_MM[coarse] / RESOLUTIONS_MM[fine]) ** ASSUMED_ORDER - 1.0)
    out[fine]["discretisation_error"] = {o: fac * e for o, e in pair.items()}
    out[fine]["discretisation_error_reference"] = (
        f"Richardson estimate from {RESOLUTIONS_MM[coarse]:g} and {RESOLUTIONS_MM[fine]:g} mm, order "
        f"{ASSUMED_ORDER:g} assumed (diffuse immersed boundary), worst over the four cases")
    return out


def publish(results: Path) -> None:
    import os

    from benchmarks.fidelity_report import write as write_fidelity_report
    from solver.fidelity import update_measured

    published_levels(results, {lv: 1.0 for lv in LEVELS})  # refuses before the children run
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    levels = published_levels(results, {lv: peak_memory_MB(lv) for lv in LEVELS})
    json.dumps(levels, allow_nan=False)  # a non-finite measurement raises here: nothing written
    machine = machine_record(t0, load)
    now = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    update_measured(levels, "python benchmarks/validate_3d_heart.py --publish", now, machine)
    write_fidelity_report()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    ap.add_argument("--levels", nargs="*", default=["3d-coarse"], choices=LEVELS)
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--render-only", action="store_true", help="write the page from the JSONs found")
    ap.add_argument("--from-checkpoint", type=Path, help="keep a summary from this checkpoint's records "
                    "(one --cases and one --levels entry) and render")
    ap.add_argument("--discard-beats", type=int, default=1, help="with --from-checkpoint")
    ap.add_argument("--publish", action="store_true", help="measure both levels from their current summaries "
                    "into solver/data/fidelities.json and docs/fidelity.md")
    ap.add_argument("--pictures", action="store_true", help="render the pictures of the 3d-coarse result "
                    "files found into docs/img and write the page")
    args = ap.parse_args()
    if args.publish:
        publish(args.results)
        print("wrote solver/data/fidelities.json and docs/fidelity.md")
        return
    if args.from_checkpoint is not None:
        if len(args.cases) != 1 or len(args.levels) != 1:
            ap.error("--from-checkpoint needs exactly one case and one level")
        summary = summary_from_checkpoint(args.from_checkpoint, args.levels[0], args.cases[0],
                                          args.discard_beats)
        args.results.mkdir(parents=True, exist_ok=True)
        _path(args.results, args.levels[0], args.cases[0], ".json").write_text(
            json.dumps(summary, indent=1, default=float) + "\n")
    elif args.pictures:
        for p in render_pictures(args.results):
            print(f"wrote {p.relative_to(ROOT)}")
    elif not args.render_only:
        for level in args.levels:
            for case in args.cases:
                print(f"{level} {case} ...", flush=True)
                run_one(level, case, args.results)
    DOC.write_text(render(args.results) + "\n")
    print(f"wrote {DOC.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
