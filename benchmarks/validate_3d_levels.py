"""Measure the 3D valve levels: cost, error against the paper and against the finest 3D level.

    .venv/bin/python -m benchmarks.validate_3d_levels          (also run by `make validate`, after
                                                              validate_0d)

For each 3D level (``3d-valve-coarse`` 2.5 mm, ``3d-valve-medium`` 2.0 mm, ``3d-valve-fine`` 1.25 mm,
``solver/fidelity.py``) runs
the paper's four cases and held-back intermediate blocked fractions through ``simulate(case, level)``,
one level per child process (so that its peak memory is its own), one thread, one after the other.
Each run simulates ONE SYSTOLE (the ejection of one 0D beat), so "CPU s per beat" is the CPU time of
one such run (0D driver included). It then measures

- each 3D level's error on each output against the paper's table (worst of the four cases; leaflet WSS
  only for the normal case, the one the paper gives) -> ``relative_error`` (what the planner uses);
- the coarser levels' error against the finest 3D level (``3d-valve-fine``), worst over all cases
  -> ``relative_error_finest_3d`` and ``discretisation_error``;
- a Richardson estimate of the finest level's own discretisation error from the two finest grids (first
  order assumed: the diffuse immersed boundary; the three grids give no consistent observed order) ->
  ``discretisation_error`` of ``3d-valve-fine``;
- the 0d level's error against the finest 3D level (same cases) -> ``relative_error_finest_3d`` of ``0d``;

merges them into ``solver/data/fidelities.json`` (served by ``GET /v1/fidelities``) and rewrites
``docs/fidelity.md`` through :mod:`benchmarks.fidelity_report`. Nothing is typed by hand.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEVELS = ("3d-valve-coarse", "3d-valve-medium", "3d-valve-fine")
FINEST = "3d-valve-fine"
PAPER_CASES = ("normal", "mild", "moderate", "severe")
#: Intermediate blocked fractions not used anywhere in the set-up (0.90 is left out: beyond the severe
#: case the 2.5 mm orifice is under one cell wide).
HELD_BACK_BF = (0.15, 0.42, 0.68)
#: Planner output -> the metric of a 3D (and 0D) result that measures it.
OUTPUT_METRICS = {
    "jet_velocity": "jet_velocity_peak_m_per_s",
    "tpd": "tpd_mean_mmHg",
    "ava": "ava_cm2",
    "geometric_ava": "ava_cm2",
    "wss_leaflets": "leaflet_wss_max_Pa",
    "wss_aorta": "aortic_wss_max_Pa",
}
#: Metrics kept per case in the data file (docs/fidelity.md's per-case table).
KEPT = ("jet_velocity_peak_m_per_s", "tpd_mean_mmHg", "tpd_peak_mmHg", "ava_cm2", "leaflet_wss_max_Pa",
        "leaflet_wss_mean_Pa", "aortic_wss_max_Pa")
#: Order assumed for the Richardson estimate of the finest level (no consistent observed order).
ASSUMED_ORDER = 1.0


def _case(label: str):
    from solver.case import Case

    if label in PAPER_CASES:
        return Case(severity=label)
    return Case(blocked_fraction=float(label.split("=")[1]))


def _labels(held_back: bool) -> list[str]:
    return list(PAPER_CASES) + ([f"bf={bf}" for bf in HELD_BACK_BF] if held_back else [])


def run_level(level: str, labels: list[str]) -> dict:
    """In this process: every case at ``level``; CPU s, wall s, metrics per case, this process's peak RSS."""
    from solver.case import Case
    from solver.coupling.valve_level import RESOLUTIONS_MM, run_valve_level
    from solver.errors import SolverDiverged
    from solver.run import simulate

    # compile (or load from the Numba cache) outside the timings: a few steps of the same scene
    run_valve_level(Case(), level, RESOLUTIONS_MM[level], window_s=(0.165, 0.17))
    out: dict = {"cases": {}, "failed": {}}
    for label in labels:
        t0, w0 = time.process_time(), time.perf_counter()
        try:
            r = simulate(_case(label), level)
        except SolverDiverged as exc:
            out["failed"][label] = f"{exc.cause}: {exc}"
            continue
        out["cases"][label] = {"cpu_s": time.process_time() - t0, "wall_s": time.perf_counter() - w0,
                               "steps": r.convergence["fluid_steps"], "cells": r.convergence["cells"],
                               "metrics": {k: r.metrics[k] for k in KEPT}}
        print(f"  {level} {label}: {out['cases'][label]['cpu_s']:.1f} CPU s", file=sys.stderr, flush=True)
    out["peak_memory_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def _child(level: str, labels: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "benchmarks.validate_3d_levels", "--child", level, "--cases", *labels]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    sys.stderr.write(proc.stderr[-4000:])
    if proc.returncode != 0:
        raise RuntimeError(f"{level} child failed ({proc.returncode})")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-12)


def _paper_value(label: str, metric: str) -> float | None:
    from solver.paper import case_values, table

    if label not in PAPER_CASES:
        return None
    if metric == "leaflet_wss_max_Pa":
        return float(table()["leaflet_wss_normal_max_Pa"]) if label == "normal" else None
    return case_values(label).get(metric)


def measure(labels: list[str]) -> tuple[dict, dict]:
    from solver.run import simulate

    # compile the kernels (or check the Numba cache) in a process of its own first, so that no level's
    # peak memory includes the compiler's
    _child(LEVELS[0], [])
    runs = {}
    for level in LEVELS:
        print(f"== {level}: {len(labels)} cases", file=sys.stderr, flush=True)
        runs[level] = _child(level, labels)
    zero = {lbl: simulate(_case(lbl), "0d").metrics for lbl in labels}
    finest = runs[FINEST]["cases"]
    levels: dict = {}
    for level in LEVELS:
        cases = runs[level]["cases"]
        cpu = [c["cpu_s"] for c in cases.values()]
        entry: dict = {
            "cpu_s_per_beat": sum(cpu) / len(cpu) if cpu else None,
            "cpu_s_per_beat_max": max(cpu) if cpu else None,
            "cpu_s_per_beat_note": ("one systole (the ejection of one beat) per run, 0d driver included, "
                                    "one thread"),
            "peak_memory_MB": runs[level]["peak_memory_MB"],
            "cases": cases,
            "failed_cases": runs[level]["failed"],
        }
        paper_err: dict[str, float] = {}
        for out, metric in OUTPUT_METRICS.items():
            errs = [_rel(c["metrics"][metric], pv) for lbl, c in cases.items()
                    if (pv := _paper_value(lbl, metric)) is not None]
            if errs:
                paper_err[out] = max(errs)
        entry["relative_error"] = paper_err
        entry["relative_error_reference"] = ("paper table (3D FSEI), worst of the four cases "
                                             "(wss_leaflets: the normal case's leaflet maximum only)")
        both = [lbl for lbl in cases if lbl in finest]
        if level != FINEST:
            fe = {out: max(_rel(cases[lbl]["metrics"][m], finest[lbl]["metrics"][m]) for lbl in both)
                  for out, m in OUTPUT_METRICS.items()} if both else {}
            entry["relative_error_finest_3d"] = fe
            entry["discretisation_error"] = fe
            entry["discretisation_error_reference"] = f"{FINEST}, worst over {len(both)} cases"
        else:
            from solver.coupling.valve_level import RESOLUTIONS_MM

            second = LEVELS[-2]  # the next coarser grid
            coarse = runs[second]["cases"]
            r = RESOLUTIONS_MM[second] / RESOLUTIONS_MM[FINEST]
            fac = 1.0 / (r ** ASSUMED_ORDER - 1.0)
            pair = [lbl for lbl in cases if lbl in coarse]
            entry["discretisation_error"] = {
                # |e(fine)| ~ |m_fine - m_coarse| / (r^p - 1), relative to m_fine
                out: max(fac * _rel(coarse[lbl]["metrics"][m], cases[lbl]["metrics"][m]) for lbl in pair)
                for out, m in OUTPUT_METRICS.items()} if pair else {}
            entry["discretisation_error_reference"] = (
                f"Richardson estimate from {RESOLUTIONS_MM[second]:g} and {RESOLUTIONS_MM[FINEST]:g} mm, "
                f"order {ASSUMED_ORDER:g} assumed (diffuse immersed "
                f"boundary), worst over {len(pair)} cases")
        levels[level] = entry
    both = [lbl for lbl in labels if lbl in finest]
    z_err = {out: max(_rel(zero[lbl][m], finest[lbl]["metrics"][m]) for lbl in both)
             for out, m in OUTPUT_METRICS.items() if out in ("jet_velocity", "tpd", "ava")} if both else {}
    levels["0d"] = {
        "relative_error_finest_3d": z_err,
        "relative_error_finest_3d_reference": (
            f"{FINEST}, worst over {len(both)} cases (ava: the 0d effective area against the 3D "
            "geometric one)"),
        "cases_finest_3d": {lbl: {m: zero[lbl][m] for m in ("jet_velocity_peak_m_per_s", "tpd_mean_mmHg",
                                                           "ava_cm2")} for lbl in both},
    }
    return levels, runs


def _git_commit() -> str:
    """FSEI_GIT_COMMIT when set (a run in an exported copy of a commit), else HEAD (+dirty)."""
    if os.environ.get("FSEI_GIT_COMMIT"):
        return os.environ["FSEI_GIT_COMMIT"]
    from solver.output.provenance import git_commit

    cmd = ["git", "-C", str(ROOT), "status", "--porcelain", "--", "solver"]
    dirty = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout.strip()
    return git_commit() + ("+uncommitted changes in solver/" if dirty else "")


def machine_record(t0: float, load_start: float) -> dict:
    """The ``machine`` record of a validation run that started at ``perf_counter() == t0`` with the
    1-minute load average ``load_start``."""
    return {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
            "load_average_1min_at_start": round(load_start, 2),
            "load_average_1min_at_end": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
            "git_commit": _git_commit(), "wall_s": round(time.perf_counter() - t0, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--cases", nargs="*", help="case labels (normal ... severe, bf=0.42)")
    ap.add_argument("--no-held-back", action="store_true", help="the four paper cases only")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args()
    if args.child:
        print(json.dumps(run_level(args.child, args.cases)))
        return
    labels = args.cases if args.cases else _labels(not args.no_held_back)
    t0 = time.perf_counter()
    load_start = os.getloadavg()[0]
    levels, _ = measure(labels)
    now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    machine = machine_record(t0, load_start)
    print(json.dumps(levels, indent=1, default=float))
    if not args.no_write:
        from benchmarks.fidelity_report import write as write_fidelity_report
        from solver.fidelity import update_measured

        json.dumps(levels, allow_nan=False)  # a non-finite measurement raises here: nothing written
        update_measured(levels, "python -m benchmarks.validate_3d_levels", now, machine)
        write_fidelity_report()


if __name__ == "__main__":
    main()
