"""Rigid sphere in uniform flow at Re 20, 50, 100: drag under grid refinement against two correlations.

Runs ``tests.solver.ib.flows.sphere_drag`` (MLS direct forcing, explicit viscous terms, dt = h/4,
impulsive start, C_D averaged over the last 20 % of t = 16 D/U) for

- ``refine``: D/h = 5, 8, 10 in a 12 x 8 x 8 D box (sphere 4 D behind the inflow), markers retracted
  0.5 cells (a retraction fixed in cells vanishes with h);
- ``refine0``: the same without retraction (the uncalibrated scheme);
- ``box``: D/h = 5, boxes 12 x 8 x 8, 16 x 12 x 12, 24 x 16 x 16 D (confinement).

Prints one line per run and the tables; ``--write-doc`` also writes them into
docs/validation-sphere.md between the ``validate_sphere`` markers (the doc's block came from
``--series refine refine0 box --levels 5 8 10 --write-doc``, about 55 min of one unloaded core).
Default (what ``make validate`` runs, printing only): all three series at D/h 5 and 8, about
25 min on one core; ``--quick``: ``refine`` at D/h 5 and 8 (about 6 min). ``--cache FILE`` keeps
finished runs in a JSON file and reuses them. The runs behind the doc are kept in
``benchmarks/data/validate_sphere_runs.json`` (the D/h 5-10 entries transcribed from the doc's
tables, C_D to 4 decimals, as their first cache was not kept; later runs written by the script), so
``--cache benchmarks/data/validate_sphere_runs.json --cached-only --write-doc`` regenerates the doc.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from tests.solver.ib.flows import clift_grace_weber, schiller_naumann, sphere_drag

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "validation-sphere.md"
BEGIN, END = "<!-- validate_sphere:begin -->", "<!-- validate_sphere:end -->"
REYNOLDS = (20.0, 50.0, 100.0)
BOX = (12.0, 8.0, 8.0)
CENTRE = 4.0
BOXES = (((12.0, 8.0, 8.0), 4.0), ((16.0, 12.0, 12.0), 6.0), ((24.0, 16.0, 16.0), 8.0))
T_END = 16.0
DT_CELLS = 0.25


def observed_order(h: list[float], c: list[float]) -> float | None:
    """Order p with (c0 - c1) / (c1 - c2) = (h0^p - h1^p) / (h1^p - h2^p) (monotone data), else None."""
    d1, d2 = c[0] - c[1], c[1] - c[2]
    if d1 == 0.0 or d2 == 0.0 or (d1 > 0) != (d2 > 0):
        return None
    target = d1 / d2

    def g(p: float) -> float:
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - target

    lo, hi = 0.05, 6.0
    if g(lo) * g(hi) > 0:
        return None
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if g(lo) * g(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def richardson(h: list[float], c: list[float], p: float) -> float:
    """Extrapolation of the two finest levels to h -> 0 with order p."""
    r = (h[-2] / h[-1]) ** p
    return c[-1] + (c[-1] - c[-2]) / (r - 1.0)


def key(re: float, n: float, box, centre: float, retraction: float) -> str:
    return f"re={re:g} n={n:g} box={'x'.join(f'{b:g}' for b in box)} c={centre:g} r={retraction:g}"


def run_one(re, n, box, centre, retraction, cache, path, cached_only=False):
    k = key(re, n, box, centre, retraction)
    if k in cache or cached_only:
        return cache.get(k)
    t0 = time.perf_counter()
    hist, cd, fluid, ib = sphere_drag(re, n, box, centre, T_END, threads=1, retraction_cells=retraction,
                                      dt_cells=DT_CELLS)
    wall = time.perf_counter() - t0
    tail = hist[hist[:, 0] > T_END * 0.8 - 1e-9, 1]
    r = dict(re=re, n=n, box=list(box), centre=centre, retraction=retraction, cd=cd,
             drift=float(tail.max() - tail.min()) / cd, steps=fluid.step_count, cells=list(fluid.box.cells),
             markers=ib.markers.n, wall_s=wall, load=os.getloadavg()[0])
    print(f"{k}: C_D {cd:.4f} (spread over the last 20 % {r['drift']:.1e}), {r['steps']} steps, "
          f"{wall:.0f} s, load {r['load']:.1f}", flush=True)
    cache[k] = r
    if path:  # merge with what other processes wrote meanwhile
        done = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        done.update(cache)
        Path(path).write_text(json.dumps(done, indent=1))
    return r


def refine_table(rows_by_re, title):
    lines = [f"**{title}**", "", "| Re | D/h | cells | steps | wall (s) | C_D | vs SN | vs CGW |",
             "|---|---|---|---|---|---|---|---|"]
    for re, rows in rows_by_re.items():
        sn, cgw = schiller_naumann(re), clift_grace_weber(re)
        for r in rows:
            lines.append(f"| {re:g} | {r['n']:g} | {'x'.join(map(str, r['cells']))} | {r['steps']} "
                         f"| {r['wall_s']:.0f} | {r['cd']:.4f} | {100 * (r['cd'] / sn - 1):+.1f} % "
                         f"| {100 * (r['cd'] / cgw - 1):+.1f} % |")
    lines += ["", "| Re | SN | CGW | observed order (three finest) | C_D extrapolated (observed p) "
              "| vs SN | vs CGW | C_D extrapolated (p = 1, two finest) | vs SN | vs CGW |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for re, rows in rows_by_re.items():
        if len(rows) < 2:
            continue
        sn, cgw = schiller_naumann(re), clift_grace_weber(re)
        h = [1.0 / r["n"] for r in rows]
        c = [r["cd"] for r in rows]
        p = observed_order(h[-3:], c[-3:]) if len(rows) >= 3 else None  # the three finest
        e1 = richardson(h, c, 1.0)
        if p is not None:
            ep = richardson(h, c, p)
            obs = f"{p:.2f} | {ep:.4f} | {100 * (ep / sn - 1):+.1f} % | {100 * (ep / cgw - 1):+.1f} %"
        elif len(rows) >= 3:
            d1, d2 = c[-3] - c[-2], c[-2] - c[-1]
            why = ("monotone, increments not shrinking" if d1 * d2 > 0 else "not monotone")
            obs = f"{why} | - | - | -"
        else:
            obs = "- | - | - | -"
        lines.append(f"| {re:g} | {sn:.4f} | {cgw:.4f} | {obs} | {e1:.4f} | {100 * (e1 / sn - 1):+.1f} % "
                     f"| {100 * (e1 / cgw - 1):+.1f} % |")
    return lines


def bracket_table(cal, uncal):
    """The two schemes side by side: the gap between them per level, and their p = 1 limits."""
    lines = ["**Both schemes (retraction 0.5 and 0 cells): gap per level and limits**", "",
             "| Re | D/h | C_D retraction 0.5 | C_D retraction 0 | gap / CGW |", "|---|---|---|---|---|"]
    limits = []
    for re in cal:
        cgw = clift_grace_weber(re)
        by_n = {r["n"]: r["cd"] for r in uncal.get(re, [])}
        both = [(r["n"], r["cd"], by_n[r["n"]]) for r in cal[re] if r["n"] in by_n]
        for n, c1, c0 in both:
            lines.append(f"| {re:g} | {n:g} | {c1:.4f} | {c0:.4f} | {100 * (c0 - c1) / cgw:.1f} % |")
        if len(both) >= 2:
            h = [1.0 / b[0] for b in both]
            e1, e0 = richardson(h, [b[1] for b in both], 1.0), richardson(h, [b[2] for b in both], 1.0)
            limits.append(f"| {re:g} | {e1:.4f} | {e0:.4f} | {100 * (e0 / e1 - 1):+.1f} % "
                          f"| {100 * (e1 / cgw - 1):+.1f} % / {100 * (e0 / cgw - 1):+.1f} % |")
    return lines + ["", "| Re | limit p = 1, retraction 0.5 | limit p = 1, retraction 0 | difference "
                        "| vs CGW (0.5 / 0) |", "|---|---|---|---|---|"] + limits


def box_table(rows_by_re):
    lines = ["**Confinement (D/h = 5, retraction 0.5 cells)**", "",
             "| Re | box (D), centre behind inflow | cells | wall (s) | C_D | C_D / C_D(largest box) |",
             "|---|---|---|---|---|---|"]
    for re, rows in rows_by_re.items():
        ref = rows[-1]["cd"]
        for r in rows:
            lines.append(f"| {re:g} | {'x'.join(f'{b:g}' for b in r['box'])}, {r['centre']:g} "
                         f"| {'x'.join(map(str, r['cells']))} | {r['wall_s']:.0f} | {r['cd']:.4f} "
                         f"| {r['cd'] / ref:.4f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="refine at D/h 5 and 8 only")
    ap.add_argument("--series", nargs="+", choices=("refine", "refine0", "box"), default=None)
    ap.add_argument("--levels", type=float, nargs="+", default=None)
    ap.add_argument("--re", type=float, nargs="+", default=list(REYNOLDS))
    ap.add_argument("--cache", default=None, help="JSON file of finished runs (read and extended)")
    ap.add_argument("--write-doc", action="store_true", help="write the tables into the doc")
    ap.add_argument("--no-doc", action="store_true", help="do not write the doc (the default)")
    ap.add_argument("--cached-only", action="store_true", help="tables of the runs in --cache only")
    args = ap.parse_args()
    series = args.series or (["refine"] if args.quick else ["refine", "refine0", "box"])
    levels = args.levels or [5.0, 8.0]
    cache = json.loads(Path(args.cache).read_text()) if args.cache and Path(args.cache).exists() else {}
    cmd = f"--series {' '.join(series)} --levels {' '.join(f'{n:g}' for n in levels)}"
    when = "runs from the cache" if args.cached_only else f"load average at the end {os.getloadavg()[0]:.1f}"
    out = [BEGIN, "", f"Generated by `.venv/bin/python -m benchmarks.validate_sphere {cmd}`"
           f" (levels {', '.join(f'{n:g}' for n in levels)}; t = {T_END:g}, dt = {DT_CELLS:g} h, one thread;"
           f" {when})."
           " SN = Schiller-Naumann, CGW ="
           " Clift-Grace-Weber (1978) Table 5.2.", ""]
    refined = {}
    for s in series:
        if s in ("refine", "refine0"):
            retraction = 0.5 if s == "refine" else 0.0
            rows = {re: [r for n in levels if (r := run_one(re, n, BOX, CENTRE, retraction, cache,
                                                            args.cache, args.cached_only))]
                    for re in args.re}
            refined[s] = rows
            out += refine_table(rows, f"Refinement, box {'x'.join(f'{b:g}' for b in BOX)} D, "
                                      f"retraction {retraction:g} cells") + [""]
            if len(refined) == 2:
                out += bracket_table(refined["refine"], refined["refine0"]) + [""]
        else:
            rows = {re: [r for b, c in BOXES
                         if (r := run_one(re, 5.0, b, c, 0.5, cache, args.cache, args.cached_only))]
                    for re in args.re}
            out += box_table(rows) + [""]
    out.append(END)
    text = "\n".join(out)
    print(text)
    if args.write_doc and DOC.exists():
        doc = DOC.read_text()
        if BEGIN in doc and END in doc:
            DOC.write_text(doc[:doc.index(BEGIN)] + text + doc[doc.index(END) + len(END):])
        else:
            print(f"!! {DOC} has no validate_sphere markers; not written")


if __name__ == "__main__":
    main()
