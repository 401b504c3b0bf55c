"""Valve in root with spring-network cusps (solver/coupling/network_valve.py) beside the reduced-order cusps.

Writes docs/validation-valve-network.md (the generated part between the markers; a hand-written reading
after them is kept). Run::

    PYTHONPATH=. nice -n 10 .venv/bin/python benchmarks/validate_valve_network.py \
        --cache benchmarks/data/validate_valve_network_runs.json

``--cache FILE`` keeps every finished run (JSON, written after each) and reuses it; ``--cached-only``
writes the doc from the cache. What runs (all at ``--h`` mm, default 2.5, one thread):

1. stable step: the normal valve (paper geometry and material) with a FIXED fluid step of ``f`` times
   ``sqrt(rho h^3 / k_max)`` (k_max the largest small-strain stiffness of an edge with a free node;
   ``info["dt_membrane_estimate_s"]``) for ``f`` in ``--factors`` over
   the first ``--stability-window`` s of the run (from 5 ms before the 0D opening): runs or SolverDiverged;
2. full runs (5 ms before the 0D opening to 80 ms after the 0D closure, the 3D levels' window) of the
   network valve, step capped at ``DT_SAFETY`` times the estimate at the current Fung tangent stiffness,
   for the configurations in ``RUNS`` (label, severity, coaptation gap: None = the paper geometry's
   0.4 mm, "h" = one cell, "h/2"; material scale of ``MembraneMaterial``; dt_safety), and the
   ``--fine-runs`` at ``--fine-h`` (default: the normal valve at 1.25 mm, with DT_SAFETY and with 1);
3. the reduced-order scene (``run_valve_in_root(case, h, **SCENE_OPTIONS)``) for the same cases in the
   same process, as the cost baseline and for the metrics side by side.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import subprocess
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from solver.case import Case
from solver.coupling.network_valve import DT_SAFETY, run_network_valve
from solver.coupling.valve_in_root import run_valve_in_root
from solver.coupling.valve_level import SCENE_OPTIONS
from solver.errors import SolverDiverged
from solver.run import simulate
from solver.structure.material import MembraneMaterial

OUT = Path(__file__).resolve().parents[1] / "docs" / "validation-valve-network.md"
BEGIN, END = "<!-- validate_valve_network:begin -->", "<!-- validate_valve_network:end -->"
#: (label, severity, coaptation gap (None: the paper geometry's 0.4 mm; "h", "h/2": one, half a cell),
#: material scale, dt_safety (None: DT_SAFETY))
RUNS = (("normal", "normal", None, 1.0, None), ("normal, gap 1 cell", "normal", "h", 1.0, None),
        ("severe", "severe", None, 1.0, None), ("severe, gap 0.5 cell", "severe", "h/2", 1.0, None),
        ("normal, E x 0.1", "normal", None, 0.1, None),
        ("normal, E x 0.1, gap 1 cell", "normal", "h", 0.1, None),
        ("normal, E x 0.1, gap 0.5 cell", "normal", "h/2", 0.1, None),
        ("severe, E x 0.1, gap 0.5 cell", "severe", "h/2", 0.1, None),
        ("normal, dt_safety 1", "normal", None, 1.0, 1.0))
SNAP_EVERY_S = 0.02


def _gap(spec: Any, h_mm: float) -> float | None:
    if spec is None:
        return None
    return {"h": h_mm, "h/2": 0.5 * h_mm}[spec] if isinstance(spec, str) else float(spec)


def _summary(r: dict[str, Any]) -> dict[str, Any]:
    ts, g = r["timeseries"], r["goa"]
    t, q = ts["t_s"], ts["Q_annulus_mL_per_s"]
    i_pk = int(np.argmax(q))
    rev = np.nonzero((q < 0.0) & (np.arange(len(q)) > i_pk))[0]
    t_rev = float(t[rev[0]]) if rev.size else math.nan
    dp = ts["p_lv_mmHg"] - ts["p_ao_mmHg"]
    last = t >= t[-1] - 0.02
    snaps = _snapshots(ts, g)
    return {"metrics": r["metrics"], "info": {k: v for k, v in r["info"].items() if k != "leaflets"},
            "t_reverse_s": t_rev, "goa_at_reverse_cm2": (float(np.interp(t_rev, g["t_s"], g["goa_cm2"]))
                                                         if rev.size else math.nan),
            "q_last20ms_mL_per_s": float(q[last].mean()), "dp_last20ms_mmHg": float(dp[last].mean()),
            "snapshots": snaps}


def _snapshots(ts: dict[str, np.ndarray], g: dict[str, np.ndarray]) -> list[list[float]]:
    t, q = ts["t_s"], ts["Q_annulus_mL_per_s"]
    dp = ts["p_lv_mmHg"] - ts["p_ao_mmHg"]
    snaps = []
    for tt in np.arange(g["t_s"][0], g["t_s"][-1] + 1e-9, SNAP_EVERY_S):
        j = int(np.argmin(np.abs(g["t_s"] - tt)))
        k = int(np.argmin(np.abs(t - g["t_s"][j])))
        snaps.append([float(g["t_s"][j]), float(g["goa_cm2"][j]), float(q[k]), float(dp[k])])
    return snaps


def _partial(e: SolverDiverged) -> dict[str, Any]:
    """What a failed run recorded until the failure (network_valve's ``e.partial``)."""
    p = getattr(e, "partial", None)
    if not p or len(p["timeseries"]["t_s"]) < 2 or len(p["goa"]["t_s"]) < 1:
        return {}
    ts, g = p["timeseries"], p["goa"]
    q = ts["Q_annulus_mL_per_s"]
    return {"snapshots": _snapshots(ts, g), "goa_max_cm2": float(g["goa_cm2"].max()),
            "forward_mL": float(np.sum(np.maximum(q, 0.0) * ts["dt_s"])),
            "strain_last": float(ts["edge_strain_max"][-1]), "dt_cap_last_s": float(ts["dt_cap_s"][-1])}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--h", type=float, default=2.5)
    ap.add_argument("--factors", type=float, nargs="*", default=[1.0, 2.0, 3.0, 4.0, 6.0, 8.0])
    ap.add_argument("--stability-window", type=float, default=0.04)
    ap.add_argument("--runs", nargs="*", default=None,
                    help="labels of RUNS to do at --h (default: all without their own dt_safety)")
    ap.add_argument("--fine-h", type=float, default=1.25, help="a second grid (0: none) for --fine-runs")
    ap.add_argument("--fine-runs", nargs="*", default=["normal", "normal, dt_safety 1"])
    ap.add_argument("--window", type=float, default=None, help="only the first WINDOW s of each full run")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--cached-only", action="store_true")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    cache: dict[str, Any] = {}
    if a.cache is not None and a.cache.exists():
        cache = json.loads(a.cache.read_text())

    def save() -> None:
        if a.cache is not None:
            a.cache.parent.mkdir(parents=True, exist_ok=True)
            a.cache.write_text(json.dumps(_jsonable(cache), indent=1))

    zero: dict[str, Any] = {}

    def zeroD(sev: str) -> Any:
        if sev not in zero:
            zero[sev] = simulate(Case(severity=sev), "0d")
        return zero[sev]

    def opening(sev: str) -> float:
        ts = zeroD(sev).timeseries
        t, q = np.asarray(ts["t_s"]), np.asarray(ts["Q_aortic_mL_per_s"])
        return float(t[q > 0.0][0])

    t0 = time.time()
    labels = [r[0] for r in RUNS if r[4] is None] if a.runs is None else a.runs
    grids = [(a.h, labels)] + ([(a.fine_h, a.fine_runs)] if a.fine_h else [])
    if not a.cached_only:
        # 1. stable step
        est = None
        for f in a.factors:
            key = f"stability h={a.h} f={f} w={a.stability_window}"
            if key in cache:
                continue
            if est is None:  # the estimate of the run's networks (1 ms run)
                r0 = run_network_valve(Case(severity="normal"), a.h, zeroD=zeroD("normal"),
                                       window_s=(0.0, opening("normal") - 0.004))
                est = r0["info"]["dt_membrane_estimate_s"]
            w0 = opening("normal") - 0.005
            t1 = time.perf_counter()
            try:
                r = run_network_valve(Case(severity="normal"), a.h, window_s=(w0, w0 + a.stability_window),
                                      dt_s=f * est, zeroD=zeroD("normal"), chunks=1)
                out = {"ok": True, "steps": r["info"]["steps"], "strain": r["metrics"]["edge_strain_max"]}
            except SolverDiverged as e:
                out = {"ok": False, "cause": e.cause, "step": e.step, "time_s": e.time_s,
                       "message": str(e)[:160]}
            out.update(factor=f, dt_s=f * est, estimate_s=est, wall_s=time.perf_counter() - t1)
            cache[key] = out
            print(key, out, flush=True)
            save()
        # 2. + 3. full runs and the reduced-order baseline (at --h, and --fine-runs at --fine-h)
        for h, lab, label, sev, gap, scale, dts in [(hh, ll, *r) for hh, ll in grids for r in RUNS]:
            if label not in lab:
                continue
            key = f"network h={h} {label} w={a.window}"
            if key not in cache:
                case = Case(severity=sev)
                w = None if a.window is None else (0.0, opening(sev) - 0.005 + a.window)
                t1 = time.perf_counter()
                try:
                    r = run_network_valve(case, h, window_s=w, zeroD=zeroD(sev),
                                          coaptation_gap_mm=_gap(gap, h),
                                          material=MembraneMaterial().scaled(scale),
                                          dt_safety=DT_SAFETY if dts is None else dts)
                    cache[key] = {"ok": True, **_summary(r)}
                except SolverDiverged as e:
                    cache[key] = {"ok": False, "cause": e.cause, "step": e.step, "time_s": e.time_s,
                                  "message": str(e)[:400], **_partial(e)}
                except Exception:  # noqa: BLE001 - recorded in the doc, not hidden
                    cache[key] = {"ok": False, "cause": "error", "message": traceback.format_exc()[-300:]}
                cache[key]["wall_total_s"] = time.perf_counter() - t1
                print(key, {k: v for k, v in cache[key].items() if k != "snapshots"}, flush=True)
                save()
            rkey = f"reduced h={h} {sev} w={a.window}"
            if rkey not in cache:
                case = Case(severity=sev)
                opts = dict(SCENE_OPTIONS)
                w = None if a.window is None else (0.0, opening(sev) - 0.005 + a.window)
                t1 = time.perf_counter()
                r = run_valve_in_root(case, h, window_s=w, zeroD=zeroD(sev), **opts)
                wall = time.perf_counter() - t1
                sim_ms = 1e3 * (r["info"]["window_s"][1] - r["info"]["window_s"][0])
                cache[rkey] = {"ok": True, "metrics": r["metrics"], "steps": r["info"]["steps"],
                               "wall_s": wall, "simulated_ms": sim_ms}
                print(rkey, cache[rkey], flush=True)
                save()
    write_doc(cache, a, grids, time.time() - t0)


def _f(x: Any, fmt: str = ".2f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, fmt)


def write_doc(cache: dict[str, Any], a: Any, grids: list[tuple[float, list[str]]], elapsed: float) -> None:
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True).stdout.strip()
    window = ("full: 5 ms before the 0D opening to 80 ms after the 0D closure" if a.window is None
              else f"first {a.window} s")
    now = datetime.datetime.now(datetime.UTC)
    L = [BEGIN, "",
         f"Generated by `benchmarks/validate_valve_network.py` (h = {a.h} mm, and {a.fine_h} mm for "
         f"{', '.join(a.fine_runs) or 'nothing'}; window {window}; at {rev}, "
         f"{now:%Y-%m-%d %H:%M} UTC, this invocation {elapsed:.0f} s (cached runs not re-run); `{load}`; one "
         "thread, the shared 2-core machine, other engineers' jobs running).",
         "", "### Stable step (normal valve, paper geometry and material, fixed fluid step)", "",
         "| dt / sqrt(rho h^3 / k_max) | dt (us) | outcome | wall (s) |", "|---|---|---|---|"]
    stab = [v for k, v in cache.items() if k.startswith(f"stability h={a.h} ")]
    for v in sorted(stab, key=lambda v: v["factor"]):
        outcome = (f"runs {v['steps']} steps ({v.get('strain', 0):.3f} max edge strain)" if v["ok"] else
                   f"SolverDiverged ({v['cause']}) at step {v['step']}, t = {_f(v['time_s'], '.4f')} s")
        L.append(f"| {v['factor']:g} | {1e6 * v['dt_s']:.1f} | {outcome} | {v['wall_s']:.1f} |")
    cols = ("run", "ok", "steps", "wall (s)", "wall / simulated ms (s)", "dt cap at start / min (us)",
            "GOA max (cm^2)", "GOA / annulus", "GOA at flow reversal", "GOA end", "jet (m/s)",
            "TPD mean (mmHg)", "TPD peak", "forward (mL)", "backward (mL)", "RF", "Q last 20 ms (mL/s)",
            "dp last 20 ms (mmHg)", "p_LV peak", "max edge strain", "free edge dz max (mm)",
            "clamped motion (m)")
    L += ["", f"The full runs cap the step at {DT_SAFETY} x sqrt(rho h^3 / k_t), k_t the Fung tangent "
          "stiffness at the current strain (`DT_SAFETY`).", "",
          "### Full runs beside the reduced-order cusps (same process or cache, same cases)", "",
          "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    failed: list[str] = []
    for h, labels in grids:
        tag = "" if h == a.h else f" (h = {h} mm)"
        for label, *_ in RUNS:
            if label not in labels:
                continue
            v = cache.get(f"network h={h} {label} w={a.window}")
            if v is None:
                continue
            if not v["ok"]:
                part = (f" Until then: GOA max {v['goa_max_cm2']:.2f} cm^2, forward volume "
                        f"{v['forward_mL']:.1f} mL, "
                        f"max edge strain at the last step {v['strain_last']:.3f}, step cap "
                        f"{1e6 * v['dt_cap_last_s']:.1f} us." if "goa_max_cm2" in v else "")
                failed.append(f"- {label}{tag}: {v.get('message')}{part}")
                L.append(f"| {label}{tag} | **no**: {v['cause']} at step {v.get('step')}, t = "
                         f"{_f(v.get('time_s'), '.4f')} s | | {_f(v.get('wall_total_s'), '.0f')} |"
                         + " |" * (len(cols) - 4))
                continue
            m, i = v["metrics"], v["info"]
            row = [f"{label}{tag}", "yes", i["steps"], f"{i['wall_s']:.0f}",
                   f"{i['wall_s_per_simulated_ms']:.3f}",
                   f"{1e6 * i['dt_cap_s']:.0f} / {1e6 * i['dt_cap_min_s']:.0f}", f"{m['goa_cm2']:.2f}",
                   f"{m['goa_over_annulus']:.2f}", _f(v["goa_at_reverse_cm2"]), f"{m['goa_end_cm2']:.2f}",
                   f"{m['jet_velocity_peak_m_per_s']:.2f}", f"{m['tpd_mean_mmHg']:.1f}",
                   f"{m['tpd_peak_mmHg']:.1f}", f"{m['forward_volume_mL']:.1f}",
                   f"{m['backward_volume_mL']:.2f}", f"{100 * m['regurgitant_fraction']:.1f} %",
                   f"{v['q_last20ms_mL_per_s']:.1f}", f"{v['dp_last20ms_mmHg']:.1f}",
                   f"{m['p_lv_peak_mmHg']:.0f}", f"{m['edge_strain_max']:.3f}",
                   f"{m['free_edge_dz_max_mm']:.2f}", f"{m['clamped_node_motion_m']:.0e}"]
            L.append("| " + " | ".join(str(c) for c in row) + " |")
        for sev in dict.fromkeys(r[1] for r in RUNS if r[0] in labels):
            v = cache.get(f"reduced h={h} {sev} w={a.window}")
            if v is None:
                continue
            m = v["metrics"]
            row = [f"{sev}, REDUCED-ORDER cusps (SCENE_OPTIONS){tag}", "yes", v["steps"],
                   f"{v['wall_s']:.0f}",
                   f"{v['wall_s'] / v['simulated_ms']:.3f}", "-", f"{m['goa_cm2']:.2f}",
                   f"{m['goa_over_annulus']:.2f}", "-", "-", f"{m['jet_velocity_peak_m_per_s']:.2f}",
                   f"{m['tpd_mean_mmHg']:.1f}", f"{m['tpd_peak_mmHg']:.1f}", f"{m['forward_volume_mL']:.1f}",
                   f"{m['backward_volume_mL']:.2f}", f"{100 * m['regurgitant_fraction']:.1f} %", "-", "-",
                   f"{m['p_lv_peak_mmHg']:.0f}", "-", "-", "-"]
            L.append("| " + " | ".join(str(c) for c in row) + " |")
    if failed:
        L += ["", "Failed runs (the SolverDiverged message):", ""] + failed
    L += ["", "Cost ratio (wall per simulated ms, network / reduced-order of the same severity and grid):",
          ""]
    for h, labels in grids:
        tag = "" if h == a.h else f" (h = {h} mm)"
        for label, sev, *_ in RUNS:
            v = cache.get(f"network h={h} {label} w={a.window}")
            b = cache.get(f"reduced h={h} {sev} w={a.window}")
            if label in labels and v and b and v["ok"]:
                ratio = v["info"]["wall_s_per_simulated_ms"] / (b["wall_s"] / b["simulated_ms"])
                L.append(f"- {label}{tag}: {ratio:.0f}x ({v['info']['steps']} vs {b['steps']} steps)")
    L += ["", f"### GOA (cm^2), annulus flow (mL/s) and drop (mmHg) every {1e3 * SNAP_EVERY_S:.0f} ms", ""]
    for (h, labels), (label, *_) in [(g, r) for g in grids for r in RUNS]:
        v = cache.get(f"network h={h} {label} w={a.window}")
        tag = "" if h == a.h else f" (h = {h} mm)"
        if label in labels and v and v.get("snapshots"):
            until = "" if v["ok"] else " (until the failure)"
            L.append(f"- {label}{tag}{until}: " + "; ".join(f"{1e3 * t:.0f} ms {g:.2f} / {q:.0f} / {d:.0f}"
                                                         for t, g, q, d in v["snapshots"]))
    L += ["", END]
    text = "\n".join(L) + "\n"
    head = ("# Valve in root with spring-network cusps (issue #5 scope gap, groundwork for issue #8)\n\n"
            "Module: `solver/coupling/network_valve.py` (its docstring has the set-up). Reduced-order cusps: "
            "`docs/validation-valve.md`.\n\n")
    if a.out.exists():
        old = a.out.read_text()
        if BEGIN in old and END in old:
            text = old.split(BEGIN)[0] + text + old.split(END, 1)[1].lstrip("\n")
        else:
            text = head + text
    else:
        text = head + text
    a.out.write_text(text)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
