"""Write docs/fidelity.md (tables + cost-versus-error plot) from solver/data/fidelities.json.

Called at the end of `python -m benchmarks.validate_0d` and `python -m benchmarks.validate_3d_levels`
(make validate runs both), so the page and the data `GET /v1/fidelities` serves always come from the
same file. Every number on the page is read from that file; the prose only says how they were made.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from solver.fidelity import REGISTRY, measured

ROOT = Path(__file__).resolve().parents[1]
#: Per-case columns of the 3D table: metric, header, format.
CASE_COLUMNS = (("jet_velocity_peak_m_per_s", "jet (m/s)", "{:.2f}"),
                ("tpd_mean_mmHg", "TPD mean (mmHg)", "{:.1f}"),
                ("ava_cm2", "AVA (cm²)", "{:.2f}"),
                ("leaflet_wss_max_Pa", "leaflet WSS max (Pa)", "{:.0f}"))


def _pct(errs: dict[str, float], o: str) -> str:
    return f"{errs[o]:.1%}" if o in errs else "—"


def _cost(lv: dict[str, Any]) -> str:
    c = lv.get("cpu_s_per_beat")
    return "—" if c is None else f"{c:.3g}"


def _case_table(levels: dict[str, Any]) -> list[str]:
    from solver.paper import case_values, table

    three_d = [n for n, lv in levels.items() if "cases" in lv]
    if not three_d:
        return []
    zero = levels.get("0d", {}).get("cases_finest_3d", {})
    labels = list(dict.fromkeys(lbl for n in three_d for lbl in levels[n]["cases"]))
    lines = ["", "## 3D levels case by case", "",
             "`3d-valve-*`: one systole per run, one thread, its AVA the geometric orifice area. "
             "`3d-coarse`, `3d-medium` (the coupled heart): two beats from rest per run (CPU s of the whole "
             "run), its AVA by continuity. 0d: `simulate(case, \"0d\")` (effective AVA); paper: "
             "`solver/data/paper_table.json` (leaflet WSS: the normal case only).", "",
             "| case | level | cells | fluid steps | CPU s | "
             + " | ".join(c[1] for c in CASE_COLUMNS) + " |",
             "|---" * (5 + len(CASE_COLUMNS)) + "|"]
    for lbl in labels:
        for n in three_d:
            c = levels[n]["cases"].get(lbl)
            if c is None:
                why = levels[n].get("failed_cases", {}).get(lbl)
                if why:
                    lines.append(f"| {lbl} | `{n}` | — | — | — | failed: {why} |"
                                 + " |" * (len(CASE_COLUMNS) - 1))
                continue
            cells = "x".join(str(x) for x in c["cells"])
            lines.append(f"| {lbl} | `{n}` | {cells} | {c['steps']} | {c['cpu_s']:.1f} | "
                         + " | ".join(fmt.format(c["metrics"][k]) for k, _, fmt in CASE_COLUMNS) + " |")
        if lbl in zero:
            lines.append(f"| {lbl} | `0d` | — | — | — | "
                         + " | ".join(fmt.format(zero[lbl][k]) if k in zero[lbl] else "—"
                                      for k, _, fmt in CASE_COLUMNS) + " |")
        if lbl in ("normal", "mild", "moderate", "severe"):
            pv = dict(case_values(lbl))
            if lbl == "normal":
                pv["leaflet_wss_max_Pa"] = float(table()["leaflet_wss_normal_max_Pa"])
            lines.append(f"| {lbl} | paper | — | — | — | "
                         + " | ".join(fmt.format(pv[k]) if k in pv else "—" for k, _, fmt in CASE_COLUMNS)
                         + " |")
    return lines


def write() -> str:
    """Write docs/fidelity.md and its plot from the data file; returns the page."""
    text = render(plot_to=ROOT / "docs" / "img" / "fidelity-cost-error.png")
    (ROOT / "docs" / "fidelity.md").write_text(text)
    return text


def render(plot_to: Path | None = None, data: dict[str, Any] | None = None) -> str:
    """The page for ``data`` (default: the data file); the plot is saved to ``plot_to`` when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = measured() if data is None else data
    levels = data.get("levels", {})
    outs = sorted({o for lv in levels.values() for o in lv.get("relative_error", {})})
    machine = data.get("machine", {})
    runs = data.get("runs", {})
    lines = ["# Fidelity ladder: measured cost and error", "",
             f"Generated from `solver/data/fidelities.json` (written by `{data.get('generated_by')}`, "
             f"last on {data.get('generated_at')}); `GET /v1/fidelities` serves the same file. "
             "Do not edit by hand.", ""]
    for script, run in sorted(runs.items()):
        m = run.get("machine", {})
        keys = ("git_commit", "load_average_1min_at_start", "load_average_1min_at_end", "cpus", "wall_s")
        extra = ", ".join(f"{k} {m[k]}" for k in keys if k in m)
        lines.append(f"- `{script}`: {run.get('generated_at')}" + (f" ({extra})" if extra else ""))
    if runs:
        lines.append("")
    elif machine:
        lines += [f"Machine: {machine}.", ""]
    lines += ["## Error against the paper's table (what the planner uses)", "",
              "| level | outputs | CPU s per beat | peak memory (MB) | " + " | ".join(
                  f"rel. error {o}" for o in outs) + " | error measured against |",
              "|---" * (5 + len(outs)) + "|"]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    markers = {"jet_velocity": "o", "tpd": "s", "ava": "^", "geometric_ava": "v", "wss_leaflets": "D",
               "pressures": "P", "wiggers": "x"}
    colours: dict[str, str] = {}
    for name, lv in levels.items():
        errs = lv.get("relative_error", {})
        if not errs and lv.get("cpu_s_per_beat") is None:
            continue
        produced = ", ".join(sorted(REGISTRY[name].outputs)) if name in REGISTRY else "?"
        mem = lv.get("peak_memory_MB")
        lines.append(f"| `{name}` | {produced} | {_cost(lv)} | {'—' if mem is None else f'{mem:.0f}'} | "
                     + " | ".join(_pct(errs, o) for o in outs)
                     + f" | {lv.get('relative_error_reference', '')} |")
        colours.setdefault(name, f"C{len(colours)}")
        if lv.get("cpu_s_per_beat") is None:
            continue
        for o, e in errs.items():
            ax.scatter(lv["cpu_s_per_beat"], e, color=colours[name], marker=markers.get(o, "o"),
                       label=f"{name}: {o}")
    three = {n: lv for n, lv in levels.items() if "relative_error_finest_3d" in lv}
    if three:
        fouts = sorted({o for lv in three.values() for o in lv["relative_error_finest_3d"]})
        ref = next((lv.get("relative_error_finest_3d_reference") or lv.get("discretisation_error_reference")
                    for lv in three.values()), "")
        lines += ["", "## Error against the finest 3D level", "",
                  f"Reference: {ref}.", "",
                  "| level | CPU s per beat | " + " | ".join(f"rel. error {o}" for o in fouts) + " |",
                  "|---" * (2 + len(fouts)) + "|"]
        for name, lv in three.items():
            fe = lv["relative_error_finest_3d"]
            lines.append(f"| `{name}` | {_cost(lv)} | " + " | ".join(_pct(fe, o) for o in fouts) + " |")
            colours.setdefault(name, f"C{len(colours)}")
            if lv.get("cpu_s_per_beat") is None:
                continue
            for o, e in fe.items():
                ax2.scatter(lv["cpu_s_per_beat"], e, color=colours[name], marker=markers.get(o, "o"),
                            label=f"{name}: {o}")
    for a, title in ((ax, "against the paper's table"), (ax2, "against the finest 3D level")):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("CPU seconds per simulated beat (3D valve: one systole)")
        a.set_ylabel("relative error (worst case)")
        a.set_title(title, fontsize=10)
        a.grid(alpha=0.3, which="both")
        if a.collections:
            a.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    if plot_to is not None:
        plot_to.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot_to, dpi=110)
    plt.close(fig)
    lines.append("")
    for name, lv in levels.items():
        if "discretisation_error" in lv:
            d = lv["discretisation_error"]
            lines.append(f"- `{name}` discretisation error ({lv['discretisation_error_reference']}): "
                         + ", ".join(f"{k} {v:.1e}" for k, v in d.items()) + ".")
        if lv.get("failed_cases"):
            lines.append(f"- `{name}` failed cases: "
                         + "; ".join(f"{k} ({v})" for k, v in lv["failed_cases"].items()) + ".")
    lines += ["", "![cost versus error](img/fidelity-cost-error.png)"]
    lines += _case_table(levels)
    labels3d = list(dict.fromkeys(lbl for lv in levels.values() for lbl in lv.get("cases", {})))
    lines += ["", "## How these were measured", "",
              "- 0D levels: `python -m benchmarks.validate_0d` (the four paper cases and held-back blocked "
              "fractions, CPU time per beat of the periodic state).",
              "- 3D levels (`3d-valve-*`, `solver/coupling/valve_level.py`): "
              "`python -m benchmarks.validate_3d_levels`. "
              "Each run is ONE SYSTOLE of the valve-in-root scene (5 ms before the 0D opening to 80 ms after "
              "the closure), so the 3D "
              "\"CPU s per beat\" is the CPU time of one systole (diastole is not simulated) including its "
              "0d driver; peak memory is that of the level's own child process (Python and Numba included). "
              f"Cases: {', '.join(labels3d) or 'none yet'} (the 0D held-back 0.90 is left out: beyond the "
              "severe case the 2.5 mm orifice is under a cell wide). The 3D TPD is the pressure drop "
              "between two axis probes (mid-LVOT, STJ + a third of the ascending aorta), mean over the "
              "ejection; the 0d TPD is the Doppler mean gradient.",
              "- The coupled left heart (`3d-coarse` 2.5 mm, `3d-medium` 2.0 mm, "
              "`solver/coupling/heart_level.py`): `benchmarks/validate_3d_heart.py --publish` from the "
              "four cases' summaries that `benchmarks/validate_3d_heart.py` keeps in "
              "`benchmarks/data/heart3d` (each two beats from rest, the first discarded, one thread with two "
              "runs at a time on the two cores; refused unless all are current under the level's model "
              "fingerprint). Its CPU s per beat is per simulated beat; its peak memory that of a child "
              "process building the scene and running its first 10 ms. Its errors are against the paper's "
              "table (`pressures`: the peak LV pressure) and, as discretisation errors, between the two "
              "grids (a Richardson estimate, order 1 assumed, for `3d-medium`). What the numbers mean: "
              "`docs/validation-3d.md` and `docs/left-heart.md`.",
              "- The planner (`solver/scene.py`) reads `relative_error` (against the paper). The 3D levels' "
              "cusps have one opening coordinate each (flow-driven, hinge calibrated on the normal valve's "
              "regurgitation), the LV and the Windkessel around the scene are lumped, and the stenotic "
              "orifice is 1-2 cells wide at 2-2.5 mm: their errors against the paper are the scene's limits, "
              "not a calibration (`docs/validation-valve.md`, `docs/ib-structure.md`).",
              "- The 0d level's error against the finest 3D level compares two models, neither of them "
              "converged to the paper: it measures their disagreement, not the 0d model's truth error. The "
              "0d AVA is an effective area and the 3D one geometric, so that column compares different "
              "quantities.",
              "- `wss_aorta` is the root wall above the annulus (sinuses, STJ, the first 12 mm of the "
              "ascending aorta) at peak flow; the paper's maximum covers the whole aorta with its arch.",
              ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(write())
