"""Valve in root: the paper's four cases under grid refinement beside the 0D model and the paper.

Writes the generated part of docs/validation-valve.md, between the ``validate_valve`` markers (the
hand-written "Reading" after them is kept). Run:
``PYTHONPATH=. nice -n 10 .venv/bin/python benchmarks/validate_valve.py --cache
benchmarks/data/validate_valve_runs.json`` (defaults ``--configs fsi kinematic-blood fsi-gap0
--resolutions 2.5 2.0 1.25 1.0 0.8 --jobs 1``; ``--configs kinematic`` adds the first scene; about 60 min
of one core from an empty cache on the shared machine, the 0.8 mm runs 33 of them). ``--cache FILE``
keeps every finished run (a failure as its message) in a JSON file, written after each run, and reuses
the runs already in it (``--rerun``: run them again);
``--cached-only`` writes the doc from the cache without running anything. The runs behind the doc are
kept in ``benchmarks/data/validate_valve_runs.json``, so
``PYTHONPATH=. .venv/bin/python benchmarks/validate_valve.py --cache benchmarks/data/validate_valve_runs.json
--cached-only`` regenerates it. Besides the full table the doc gets a summary per resolution (fsi): jet
and mean TPD of the four severities and whether each rises monotonically normal -> severe.

Configurations (keyword arguments of :func:`solver.coupling.valve_in_root.run_valve_in_root`):

- ``fsi`` (the 3D fidelity levels' ``SCENE_OPTIONS``, :mod:`solver.coupling.valve_level`): reduced-order
  FSI cusps (``leaflets="fsi"``), the lumped LV / Windkessel loop (``inflow="lumped"``)
  from 5 ms before the 0D opening to 80 ms after the 0D closure (capped 2 ms before the 0D mitral opening),
  upwind-biased advection (``advection="upwind3"``) with blood's viscosity 3.5e-6 m^2/s;
- ``kinematic-blood``: kinematic cusps, 0D flow imposed, ``advection="upwind3"``, blood's viscosity (the
  viscosity effect alone; 2.5 mm only);
- ``kinematic``: the first scene (kinematic cusps, 0D flow imposed, central advection, viscosity floor
  4 m/s x h / 20);
- ``fsi-gap0``: fsi with a coaptation gap of 0 (the closed cusps' free edges meet; default 0.4 mm), the
  normal valve at 2.5-1.0 mm only. For the normal valve in the fsi configurations the doc also splits the
  backward volume at the coaptation (:func:`closure`).

The four severities run in the fsi configuration at every resolution. The issue's extremes (blocked
fraction 0.95, stiffness x100 and x0.1 of the normal valve) run in the fsi configuration at the coarsest
resolution only (their paper columns: severe for blocked 0.95, normal for the
stiffness cases).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from solver.case import Case
from solver.coupling.valve_in_root import run_valve_in_root
from solver.coupling.valve_level import SCENE_OPTIONS
from solver.paper import case_values
from solver.run import simulate

CASES = ("normal", "mild", "moderate", "severe")
OUT = Path(__file__).resolve().parents[1] / "docs" / "validation-valve.md"
BEGIN, END = "<!-- validate_valve:begin -->", "<!-- validate_valve:end -->"
NU_BLOOD = 3.5e-6
CONFIGS: dict[str, dict[str, Any]] = {
    "fsi": dict(SCENE_OPTIONS),
    "kinematic-blood": {"advection": "upwind3", "viscosity_m2_per_s": NU_BLOOD},
    "kinematic": {},
    "fsi-gap0": {**SCENE_OPTIONS, "coaptation_gap_mm": 0.0},
}
#: Resolutions each configuration runs at (None: all requested).
ONLY_AT = {"kinematic-blood": (2.5,), "fsi-gap0": (2.5, 2.0, 1.25, 1.0)}
#: Cases each configuration runs (None: all four).
ONLY_CASES = {"fsi-gap0": ("normal",)}
#: The closure of the normal valve (backward volume before / after the cusps coapt) is kept for these runs.
CLOSURE_CASES = ("normal",)


#: The extremes of the issue (blocked fraction 0.95, stiffness x100 and x0.1), fsi at the coarse level only.
EXTREMES = {"blocked 0.95": {"blocked_fraction": 0.95}, "stiffness x100": {"severity": "normal",
            "stiffness_scale": 100.0}, "stiffness x0.1": {"severity": "normal", "stiffness_scale": 0.1}}


def _case(name: str) -> Case:
    return Case(**EXTREMES[name]) if name in EXTREMES else Case(severity=name)


def key(sev: str, res: float, cfg: str) -> str:
    """The cache key of one run."""
    return f"{sev} {cfg} h={res:g}"


def _one(job: tuple[str, float, str]) -> tuple[str, float, str, dict[str, Any] | str, float]:
    sev, res, cfg = job
    case = _case(sev)
    zd = simulate(case, "0d")
    t = time.perf_counter()
    try:
        r = run_valve_in_root(case, resolution_mm=res, zeroD=zd, **CONFIGS[cfg])
    except Exception as err:  # a row says what went wrong (SolverDiverged with its cause)
        return sev, res, cfg, f"{type(err).__name__}: {err}", time.perf_counter() - t
    keep = {"metrics": r["metrics"], "cells": list(r["info"]["cells"]), "steps": r["info"]["steps"],
            "nu": r["info"]["viscosity_m2_per_s"], "window": list(r["info"]["window_s"])}
    if _wants_closure(sev, cfg):
        keep["closure"] = closure(r["timeseries"])
    return sev, res, cfg, keep, time.perf_counter() - t


def _wants_closure(sev: str, cfg: str) -> bool:
    return sev in CLOSURE_CASES and CONFIGS[cfg].get("leaflets") == "fsi"


def closure(ts: dict[str, Any]) -> dict[str, float]:
    """Backward flow through the annulus before and after the FSI cusps coapt.

    After the largest mean opening: the first sample with the flow through the annulus reversed (its time
    and the mean opening q then) and the first sample with all three cusps at q = 0 (coapted); the
    backward volume before that sample (closing volume) and from it on (leak of the closed valve, also
    as a mean rate), mL; time-weighted with the steps as the scene's metrics."""
    t = np.asarray(ts["t_s"], float)
    dt = np.asarray(ts["dt_s"], float)
    qa = np.asarray(ts["Q_annulus_mL_per_s"], float)
    q = np.vstack([np.asarray(ts[f"q_cusp{k}"], float) for k in range(3)])
    after = np.arange(len(t)) > int(np.argmax(q.mean(axis=0)))
    back = np.maximum(-qa, 0.0) * dt
    rev = np.nonzero(after & (qa < 0.0))[0]
    shut = np.nonzero(after & (q.max(axis=0) <= 0.0))[0]
    ic = int(shut[0]) if shut.size else len(t)
    nan = float("nan")
    return {"t_reverse_s": float(t[rev[0]]) if rev.size else nan,
            "q_at_reverse": float(q[:, rev[0]].mean()) if rev.size else nan,
            "t_coapted_s": float(t[ic]) if shut.size else nan,
            "back_before_mL": float(back[:ic].sum()), "back_after_mL": float(back[ic:].sum()),
            "leak_after_mL_per_s": float(back[ic:].sum() / dt[ic:].sum()) if shut.size else nan}


def _save(path: str | None, entries: dict[str, Any]) -> None:
    """Merge ``entries`` into the JSON cache at ``path`` (what other processes wrote meanwhile is kept)."""
    if not path:
        return
    p = Path(path)
    done = json.loads(p.read_text()) if p.exists() else {}
    done.update(entries)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(done, indent=1, sort_keys=True) + "\n")


def _f(v: float, nd: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolutions", type=float, nargs="+", default=[2.5, 2.0, 1.25, 1.0, 0.8])
    ap.add_argument("--configs", nargs="+", default=["fsi", "kinematic-blood", "fsi-gap0"],
                    choices=list(CONFIGS))
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--no-extremes", action="store_true")
    ap.add_argument("--cache", default=None, help="JSON file of finished runs (read, reused and extended)")
    ap.add_argument("--cached-only", action="store_true", help="write the doc from the runs in --cache only")
    ap.add_argument("--rerun", action="store_true", help="run again the runs found in --cache")
    args = ap.parse_args()
    jobs = [(sev, res, cfg) for sev in CASES for cfg in args.configs for res in args.resolutions
            if res in ONLY_AT.get(cfg, (res,)) and sev in ONLY_CASES.get(cfg, CASES)]
    if "fsi" in args.configs and not args.no_extremes:
        jobs += [(name, max(args.resolutions), "fsi") for name in EXTREMES]
    cache = json.loads(Path(args.cache).read_text()) if args.cache and Path(args.cache).exists() else {}
    t0 = time.perf_counter()
    zd = {sev: simulate(_case(sev), "0d").metrics for sev in (*CASES, *EXTREMES)}
    done: dict[int, tuple[str, float, str, dict[str, Any] | str, float]] = {}
    for i, (sev, res, cfg) in enumerate(jobs):
        hit = cache.get(key(sev, res, cfg))
        if (hit is not None and _wants_closure(sev, cfg) and not isinstance(hit["result"], str)
                and "closure" not in hit["result"]):
            hit = None  # recorded before the closure was kept: run again
        if hit is not None and not args.rerun:
            done[i] = (sev, res, cfg, hit["result"], hit["wall_s"])
    todo = [i for i in range(len(jobs)) if i not in done]
    # the cheapest first (coarse before fine, then in case order), so that an interrupted run still has
    # whole rows and resolutions; the document and the cache are written after every finished run,
    # in case order, unfinished runs listed as such
    rank = {**{c: k for k, c in enumerate(CASES)}, **{e: 3.2 for e in EXTREMES}}
    order = sorted(todo, key=lambda i: (-jobs[i][1], rank[jobs[i][0]], i))
    if args.cached_only:
        order = []
    print(f"{len(done)} of {len(jobs)} runs from the cache; running {len(order)}", flush=True)
    ran = 0
    if order:
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            futures = {pool.submit(_one, jobs[i]): i for i in order}
            for fut in as_completed(futures):
                done[futures[fut]] = res = fut.result()
                ran += 1
                print(res[0], res[2], res[1], f"{res[4]:.0f} s", res[3] if isinstance(res[3], str) else
                      {k: round(v, 3) for k, v in res[3]["metrics"].items()}, flush=True)
                # a failure (its message) is kept too: its row says what went wrong; --rerun tries again
                now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
                entry = {"result": res[3], "wall_s": res[4], "load": os.getloadavg()[0],
                         "jobs": args.jobs, "finished": now}
                cache[key(res[0], res[1], res[2])] = entry
                _save(args.cache, {key(res[0], res[1], res[2]): entry})
                _write(jobs, done, zd, args, time.perf_counter() - t0, ran, cache)
    _write(jobs, done, zd, args, time.perf_counter() - t0, ran, cache)
    print("wrote", OUT)


def monotone(values: list[float]) -> bool:
    """Whether ``values`` rise strictly (all finite)."""
    finite = all(math.isfinite(v) for v in values)
    return finite and all(b > a for a, b in zip(values, values[1:], strict=False))


def summary(jobs: list[tuple[str, float, str]], done: dict[int, Any], zd: dict[str, dict[str, float]]
            ) -> list[str]:
    """Per resolution of the fsi configuration: jet and mean TPD of the four severities, monotone or not."""
    got = {(sev, res): out for i, (sev, res, cfg, out, _) in done.items() if cfg == "fsi" and sev in CASES}
    resolutions = sorted({res for sev, res, cfg in jobs if cfg == "fsi" and sev in CASES}, reverse=True)
    lines = ["| h (mm) | jet 3D normal / mild / moderate / severe (m/s) | jet monotone "
             "| Δp mean 3D normal / mild / moderate / severe (mmHg) | TPD monotone | both "
             "| axial jet 3D (m/s) | axial monotone | RF normal 3D |",
             "|---|---|---|---|---|---|---|---|---|"]
    n_both = 0
    for res in resolutions:
        outs = [got.get((sev, res)) for sev in CASES]
        if any(o is None or isinstance(o, str) for o in outs):
            failed = [f"{sev}: {o.split(':')[0]}" for sev, o in zip(CASES, outs, strict=True)
                      if isinstance(o, str)]
            lines.append(f"| {res:g} | not all four cases finished ({', '.join(failed) or 'not run yet'}) "
                         "| | | | | | | |")
            continue
        jet = [o["metrics"]["jet_velocity_peak_m_per_s"] for o in outs]
        tpd = [o["metrics"]["tpd_mean_mmHg"] for o in outs]
        mj, mt = monotone(jet), monotone(tpd)
        n_both += mj and mt
        rf = outs[0]["metrics"]["regurgitant_fraction"]
        axial = [o["metrics"]["jet_axial_velocity_peak_m_per_s"] for o in outs]
        lines.append(f"| {res:g} | {' / '.join(_f(v) for v in jet)} | {'yes' if mj else '**no**'} "
                     f"| {' / '.join(_f(v, 1) for v in tpd)} | {'yes' if mt else '**no**'} "
                     f"| {'yes' if mj and mt else '**no**'} | {' / '.join(_f(v) for v in axial)} "
                     f"| {'yes' if monotone(axial) else '**no**'} | {_f(100 * rf, 1)} % |")
    z = [zd[sev] for sev in CASES]
    p = [case_values(sev) for sev in CASES]
    for name, src, rf in (("0D", z, z[0]["aortic_regurgitant_fraction"]), ("paper", p, None)):
        jet = [v["jet_velocity_peak_m_per_s"] for v in src]
        tpd = [v["tpd_mean_mmHg"] for v in src]
        lines.append(f"| {name} | {' / '.join(_f(v) for v in jet)} | {'yes' if monotone(jet) else 'no'} "
                     f"| {' / '.join(_f(v, 1) for v in tpd)} | {'yes' if monotone(tpd) else 'no'} "
                     f"| {'yes' if monotone(jet) and monotone(tpd) else 'no'} | | "
                     f"| {'-' if rf is None else _f(100 * rf, 1) + ' %'} |")
    lines += ["", f"Resolutions with jet and mean TPD both monotone normal -> severe: {n_both} of "
              f"{len(resolutions)}. Jet: max |u| (the levels' `jet_velocity_peak_m_per_s`); axial jet:",
              "max u_z over the same samples and region."]
    return lines


def closure_table(done: dict[int, Any]) -> list[str]:
    """The normal valve's regurgitation split at the coaptation, per configuration and resolution."""
    rows = sorted(((cfg, res, out) for sev, res, cfg, out, _ in done.values()
                   if not isinstance(out, str) and "closure" in out), key=lambda r: (r[0], -r[1]))
    lines = ["| config | gap (mm) | h (mm) | RF 3D | forward (mL) | backward before coaptation (mL) "
             "| after (mL) | leak after (mL/s) | flow reverses (s) | mean q then | coapted (s) "
             "| opening peak |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for cfg, res, out in rows:
        m, c = out["metrics"], out["closure"]
        gap = CONFIGS[cfg].get("coaptation_gap_mm", 0.4)
        lines.append(f"| {cfg} | {gap:g} | {res:g} | {_f(100 * m['regurgitant_fraction'], 1)} % "
                     f"| {_f(m['forward_volume_mL'], 1)} | {_f(c['back_before_mL'])} "
                     f"| {_f(c['back_after_mL'])} | {_f(c['leak_after_mL_per_s'], 1)} "
                     f"| {_f(c['t_reverse_s'], 4)} | {_f(c['q_at_reverse'])} "
                     f"| {_f(c['t_coapted_s'], 4)} | {_f(m['opening_peak'])} |")
    return lines


def _write(jobs: list[tuple[str, float, str]], done: dict[int, Any], zd: dict[str, dict[str, float]],
           args: argparse.Namespace, total: float, n_ran: int, cache: dict[str, Any]) -> None:
    results = [done[i] for i in range(len(jobs)) if i in done]
    pending = [jobs[i] for i in range(len(jobs)) if i not in done]
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    if n_ran:
        when = (f"{n_ran} runs in this invocation, {args.jobs} processes, {total / 60:.1f} min, one thread "
                f"each, on the shared 2-core machine; at the end `{load}`, so wall times are inflated by "
                f"other work; {len(results) - n_ran} runs from the cache")
    else:
        when = "all from the cache"
    entries = [cache[k] for sev, res, cfg, *_ in results if (k := key(sev, res, cfg)) in cache]
    if entries:  # every run's own record: when it finished, the load then, the processes
        fin = sorted(e["finished"] for e in entries)
        loads = [e["load"] for e in entries]
        procs = "/".join(str(j) for j in sorted({e["jobs"] for e in entries}))
        wall = sum(e["wall_s"] for e in entries) / 60
        when += (f"; the records of the {len(entries)} runs: finished {fin[0]} to {fin[-1]} in {procs} "
                 f"process(es), one thread each, sum of the wall times {wall:.1f} min, 1-min load average "
                 f"at their ends {min(loads):.1f}-{max(loads):.1f} on the shared "
                 "2-core machine")
    lines = [
        BEGIN,
        "# Valve in root: validation under grid refinement",
        "",
        "Generated by `PYTHONPATH=. nice -n 10 .venv/bin/python benchmarks/validate_valve.py --cache "
        "benchmarks/data/validate_valve_runs.json`",
        f"(one command; {len(results)} of {len(jobs)} runs done: {when}; the runs are kept in",
        "`benchmarks/data/validate_valve_runs.json`, `--cached-only` rewrites this part from them).",
        "Scene and limits: `solver/coupling/valve_in_root.py`, `solver/coupling/cusps.py`,",
        "`docs/ib-structure.md` (\"Valve in root\"). Configurations (the script's docstring):",
        "",
        "- **fsi** (the 3D fidelity levels' `SCENE_OPTIONS`): reduced-order FSI cusps (one opening",
        "  coordinate per cusp driven by the 3D loads, hinge",
        "  stiffness from an opening pressure of 6 mmHg x the stiffness scale, added inertia and damping",
        "  implicit), lumped LV elastance + LVOT inertance upstream and Windkessel",
        "  downstream (`solver/coupling/lumped.py`), window from 5 ms before the 0D opening to 80 ms",
        "  after the 0D closure (capped before the 0D mitral opening), `advection=\"upwind3\"`, blood's",
        "  viscosity;",
        "- **kinematic-blood**: cusps opened by the 0D state, 0D flow imposed, `upwind3`, blood's viscosity;",
        "- **kinematic** (with `--configs kinematic`): the first scene (0D flow imposed, central advection,",
        "  viscosity floor `4 m/s x h / 20`, 114-143x blood; its numbers: `docs/ib-structure.md`);",
        "- **fsi-gap0**: fsi with the closed cusps' free edges meeting (coaptation gap 0 instead of 0.4 mm),",
        "  normal valve, 2.5-1.0 mm (what the gap does to the regurgitation).",
        "",
        "Extremes (blocked 0.95, stiffness x100 / x0.1 of the normal valve): fsi at the coarse level; paper",
        "columns of the severe / normal case.",
        "",
        "Severity ordering per resolution (fsi; \"monotone\": strictly rising normal -> mild -> moderate ->",
        "severe):",
        "",
        *summary(jobs, done, zd),
        "",
        "Closure of the normal valve (fsi configurations): the backward volume through the annulus before",
        "the three cusps coapt (q = 0, after the largest opening) and after (the leak of the closed valve);",
        "the two add up to the RF's backward volume.",
        "",
        *closure_table(done),
        "",
        "All runs:",
        "",
        "| case | config | h (mm) | cells | ν / ν_blood | steps | wall (s) | jet 3D (m/s) | jet 0D "
        "| jet paper | Δp mean 3D (mmHg) | TPD mean 0D | TPD paper | GOA 3D (cm²) | EOA 3D (cm²) "
        "| AVA 0D | AVA paper "
        "| RF 3D | RF 0D | opening peak | p_LV peak 3D (mmHg) | 0D | paper | leaflet WSS max / mean (Pa) |",
        "|" + "---|" * 24,
    ]
    rank = {c: k for k, c in enumerate((*CASES, *EXTREMES))}
    cfgs = list(CONFIGS)
    results.sort(key=lambda r: (rank[r[0]], cfgs.index(r[2]), -r[1]))
    for sev, res, cfg, out, wall in results:
        z, p = zd[sev], case_values(sev if sev in CASES else "normal" if "stiffness" in sev else "severe")
        if isinstance(out, str):
            lines.append(f"| {sev} | {cfg} | {res:g} | | | | {wall:.0f} | {out} |" + " |" * 16)
            continue
        m = out["metrics"]
        cells = "x".join(str(c) for c in out["cells"])
        lines.append(
            f"| {sev} | {cfg} | {res:g} | {cells} | {out['nu'] / NU_BLOOD:.0f} | {out['steps']} | {wall:.0f} "
            f"| {_f(m['jet_velocity_peak_m_per_s'])} | {_f(z['jet_velocity_peak_m_per_s'])} "
            f"| {_f(p['jet_velocity_peak_m_per_s'])} "
            f"| {_f(m['tpd_mean_mmHg'], 1)} | {_f(z['tpd_mean_mmHg'], 1)} | {_f(p['tpd_mean_mmHg'], 1)} "
            f"| {_f(m['goa_cm2'])} | {_f(m['eoa_cm2'])} | {_f(z['ava_cm2'])} | {_f(p['ava_cm2'])} "
            f"| {_f(100 * m['regurgitant_fraction'], 1)} % "
            f"| {_f(100 * z['aortic_regurgitant_fraction'], 1)} % "
            f"| {_f(m['opening_peak'])} "
            f"| {_f(m['p_lv_peak_mmHg'], 0)} | {_f(z['lv_pressure_peak_mmHg'], 0)} "
            f"| {_f(p['lv_pressure_peak_mmHg'], 0)} "
            f"| {_f(m['leaflet_wss_max_Pa'], 1)} / {_f(m['leaflet_wss_mean_Pa'], 1)} |")
    if pending:
        lines += ["", "Not in the table (not finished when this file was written, or not in the cache): "
                  + ", ".join(f"{sev} {cfg} {res:g} mm" for sev, res, cfg in pending) + "."]
    lines += [
        "",
        "Jet 3D: max |u| in the root between the annulus and the STJ while the opening (the 0D zeta, or the",
        "mean FSI coordinate q) is at least half its maximum. Δp: LV probe (axis, mid-LVOT) minus aortic",
        "probe (axis, STJ + a third of the ascending part), time-weighted mean over the samples with",
        "forward inflow (the ejection). GOA: geometric orifice area of the cusps at their widest opening.",
        "EOA 3D: continuity, forward volume through the annulus / velocity-time integral of the axial jet.",
        "RF: backward / forward volume through the annulus plane (kinematic runs cover the ejection only,",
        "so 0). p_LV peak 3D: the loop's LV pressure (fsi) or the 0D aortic pressure plus the 3D LV probe",
        "(kinematic).",
        "0D and paper columns: `simulate(case, \"0d\").metrics` and `solver.paper.case_values(severity)`.",
        END,
    ]
    text = "\n".join(lines)
    doc = OUT.read_text() if OUT.exists() else ""
    if not doc:
        OUT.write_text(text + "\n")
    elif BEGIN in doc and END in doc:
        OUT.write_text(doc[:doc.index(BEGIN)] + text + doc[doc.index(END) + len(END):])
    else:
        print(f"!! {OUT} has no validate_valve markers; not written (the generated part follows)")
        print(text)


if __name__ == "__main__":
    main()
