"""Valve in root: the paper's four cases under grid refinement beside the 0D model and the paper.

Writes the generated part of docs/validation-valve.md, between the ``validate_valve`` markers (the
hand-written "Reading" after them is kept). Run:
``PYTHONPATH=. nice -n 10 .venv/bin/python benchmarks/validate_valve.py --cache
benchmarks/data/validate_valve_runs.json`` (defaults ``--configs fsi kinematic-blood --resolutions 2.5 2.0
1.25 1.0 0.8 --jobs 1``; ``--configs kinematic`` adds the first scene). ``--cache FILE`` keeps every
finished run in a JSON file (written after each run) and reuses the runs already in it;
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
  4 m/s x h / 20).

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
}
#: Resolutions each configuration runs at (None: all requested).
ONLY_AT = {"kinematic-blood": (2.5,)}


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
    return sev, res, cfg, keep, time.perf_counter() - t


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
    ap.add_argument("--configs", nargs="+", default=["fsi", "kinematic-blood"], choices=list(CONFIGS))
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--no-extremes", action="store_true")
    ap.add_argument("--cache", default=None, help="JSON file of finished runs (read, reused and extended)")
    ap.add_argument("--cached-only", action="store_true", help="write the doc from the runs in --cache only")
    ap.add_argument("--rerun", action="store_true", help="run again the runs found in --cache")
    args = ap.parse_args()
    jobs = [(sev, res, cfg) for sev in CASES for cfg in args.configs for res in args.resolutions
            if res in ONLY_AT.get(cfg, (res,))]
    if "fsi" in args.configs and not args.no_extremes:
        jobs += [(name, max(args.resolutions), "fsi") for name in EXTREMES]
    cache = json.loads(Path(args.cache).read_text()) if args.cache and Path(args.cache).exists() else {}
    t0 = time.perf_counter()
    zd = {sev: simulate(_case(sev), "0d").metrics for sev in (*CASES, *EXTREMES)}
    done: dict[int, tuple[str, float, str, dict[str, Any] | str, float]] = {}
    for i, (sev, res, cfg) in enumerate(jobs):
        hit = cache.get(key(sev, res, cfg))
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
                if not isinstance(res[3], str):  # failures are not cached: they run again next time
                    _save(args.cache, {key(res[0], res[1], res[2]): {
                        "result": res[3], "wall_s": res[4], "load": os.getloadavg()[0], "jobs": args.jobs,
                        "finished": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")}})
                _write(jobs, done, zd, args, time.perf_counter() - t0, ran)
    _write(jobs, done, zd, args, time.perf_counter() - t0, ran)
    print("wrote", OUT)


def monotone(values: list[float]) -> bool:
    """Whether ``values`` rise strictly (all finite)."""
    finite = all(math.isfinite(v) for v in values)
    return finite and all(b > a for a, b in zip(values, values[1:], strict=False))


def summary(jobs: list[tuple[str, float, str]], done: dict[int, Any], zd: dict[str, dict[str, float]]
            ) -> list[str]:
    """Per resolution of the fsi configuration: jet and mean TPD of the four severities, monotone or not."""
    got = {(sev, res): out for i, (sev, res, cfg, out, _) in done.items() if cfg == "fsi" and sev in CASES
           and not isinstance(out, str)}
    resolutions = sorted({res for sev, res, cfg in jobs if cfg == "fsi" and sev in CASES}, reverse=True)
    lines = ["| h (mm) | jet 3D normal / mild / moderate / severe (m/s) | jet monotone "
             "| Δp mean 3D normal / mild / moderate / severe (mmHg) | TPD monotone | both | RF normal 3D |",
             "|---|---|---|---|---|---|---|"]
    n_both = 0
    for res in resolutions:
        outs = [got.get((sev, res)) for sev in CASES]
        if any(o is None for o in outs):
            lines.append(f"| {res:g} | not all four cases finished | | | | | |")
            continue
        jet = [o["metrics"]["jet_velocity_peak_m_per_s"] for o in outs]
        tpd = [o["metrics"]["tpd_mean_mmHg"] for o in outs]
        mj, mt = monotone(jet), monotone(tpd)
        n_both += mj and mt
        rf = outs[0]["metrics"]["regurgitant_fraction"]
        lines.append(f"| {res:g} | {' / '.join(_f(v) for v in jet)} | {'yes' if mj else '**no**'} "
                     f"| {' / '.join(_f(v, 1) for v in tpd)} | {'yes' if mt else '**no**'} "
                     f"| {'yes' if mj and mt else '**no**'} | {_f(100 * rf, 1)} % |")
    z = [zd[sev] for sev in CASES]
    p = [case_values(sev) for sev in CASES]
    for name, src, rf in (("0D", z, z[0]["aortic_regurgitant_fraction"]), ("paper", p, None)):
        jet = [v["jet_velocity_peak_m_per_s"] for v in src]
        tpd = [v["tpd_mean_mmHg"] for v in src]
        lines.append(f"| {name} | {' / '.join(_f(v) for v in jet)} | {'yes' if monotone(jet) else 'no'} "
                     f"| {' / '.join(_f(v, 1) for v in tpd)} | {'yes' if monotone(tpd) else 'no'} "
                     f"| {'yes' if monotone(jet) and monotone(tpd) else 'no'} "
                     f"| {'-' if rf is None else _f(100 * rf, 1) + ' %'} |")
    lines += ["", f"Resolutions with jet and mean TPD both monotone normal -> severe: {n_both} of "
              f"{len(resolutions)}."]
    return lines


def _write(jobs: list[tuple[str, float, str]], done: dict[int, Any], zd: dict[str, dict[str, float]],
           args: argparse.Namespace, total: float, n_ran: int) -> None:
    results = [done[i] for i in range(len(jobs)) if i in done]
    pending = [jobs[i] for i in range(len(jobs)) if i not in done]
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    if n_ran:
        when = (f"{n_ran} runs in this invocation, {args.jobs} processes, {total / 60:.1f} min, one thread "
                f"each, on the shared 2-core machine; at the end `{load}`, so wall times are inflated by "
                f"other work; {len(results) - n_ran} runs from the cache")
    else:
        when = "all runs from the cache (each run's load average and finish time are in it)"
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
        "  viscosity floor `4 m/s x h / 20`, 114-143x blood; its numbers: `docs/ib-structure.md`).",
        "",
        "Extremes (blocked 0.95, stiffness x100 / x0.1 of the normal valve): fsi at the coarse level; paper",
        "columns of the severe / normal case.",
        "",
        "Severity ordering per resolution (fsi; \"monotone\": strictly rising normal -> mild -> moderate ->",
        "severe):",
        "",
        *summary(jobs, done, zd),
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
