"""The LV tension's force-velocity relation against the isometric tension: the normal case's first systole.

Runs the left-heart scene as the heart levels build it (2.5 mm, the aortic side's hydraulic offset,
the normal valve unless ``--case``, from rest) to ``--until`` seconds once per variant of
:class:`solver.coupling.heart_scene.HeartSceneParameters` and measures its first systole
(:func:`solver.metrics.beat3d.window_metrics`): the ejection's length, the volume it ejects, its peak
flow, the peak jet, the peak LV and aortic pressures, the mean TPD, the volume back through the aortic
valve over the run (its closure and what it lets through closed), and the volume the aorta lost to the
bath through its wall from rest to the end (``aortic_leak_mL``). A variant is ``label:key=value,...``
(``label:`` alone is the scene's defaults); ``--case`` picks the valve. Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/heart_force_velocity.py

Three variants at 2.5 mm take about 13 minutes on this machine's two cores (one run per core).
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from solver.coupling.heart_scene import HeartSceneParameters

OUT = Path(__file__).parent / "data" / "heart_force_velocity.json"
VARIANTS = ("isometric:tension_vmax_per_s=0,lv_k_ta_kPa=60", "v_max 5:tension_vmax_per_s=5,lv_k_ta_kPa=100",
            "defaults:")
#: what is reported of each first systole (window_metrics' names)
KEYS = ("ejection_time_s", "stroke_volume_systolic_mL", "jet_velocity_peak_m_per_s", "tpd_mean_mmHg",
        "lv_pressure_peak_mmHg", "aortic_pressure_systolic_mmHg", "ava_continuity_cm2", "ava_geometric_cm2",
        "aortic_regurgitant_volume_mL")


def parse_variant(text: str) -> tuple[str, dict[str, float]]:
    """``label:key=value,...`` -> (label, overrides); names a bad variant in the error."""
    label, sep, rest = text.partition(":")
    if not sep or not label:
        raise SystemExit(f"variant {text!r}: expected label:key=value,...")
    kw = {}
    for item in filter(None, rest.split(",")):
        k, _, v = item.partition("=")
        try:  # no "=": v is "", not a number either
            kw[k.strip()] = float(v)
        except ValueError:
            raise SystemExit(f"variant {text!r}: {item!r} is not key=number") from None
    return label, kw


def scene_with(overrides: dict[str, float], spacing_mm: float) -> HeartSceneParameters:
    """The heart levels' scene at ``spacing_mm`` (:func:`solver.coupling.heart_level.scene_parameters`)
    with ``overrides``; a key ``geometry.NAME`` sets the anatomy's
    :class:`solver.geometry.left_heart.LeftHeartParameters` field ``NAME``. A field whose default is a
    whole number (``ib_iterations``) takes the value as an int, and refuses a fraction."""
    from solver.coupling.heart_level import scene_parameters

    base = scene_parameters(spacing_mm)
    geo = _typed(base.geometry,
                 {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("geometry.")})
    rest = _typed(base, {k: v for k, v in overrides.items() if not k.startswith("geometry.")})
    return replace(base, geometry=replace(base.geometry, **geo), **rest)  # type: ignore[arg-type]


def _typed(base: object, overrides: dict[str, float]) -> dict[str, float | int]:
    """``overrides`` with the values of ``base``'s int fields made ints (a fraction is an InputError)."""
    from solver.errors import InputError

    out: dict[str, float | int] = dict(overrides)
    for k, v in overrides.items():
        if type(getattr(base, k, None)) is int:
            if not float(v).is_integer():
                raise InputError(f"{k} takes a whole number; got {v}.", field=k)
            out[k] = int(v)
    return out


def aortic_volumes(s: dict[str, np.ndarray]) -> dict[str, float]:
    """Over a run's record (mL): the net volume through the aortic valve, out by the outlet and into the
    aorta's compliance, and what the aorta lost to the bath through its wall (the first less the other
    two; trapezoidal in time)."""
    t = np.asarray(s["t_s"], dtype=float)

    def vol(key: str) -> float:
        return 1e6 * float(np.trapezoid(np.asarray(s[key], dtype=float), t))

    out = {"aortic_valve_net_mL": vol("q_av_m3_per_s"), "outlet_mL": vol("q_out_m3_per_s"),
           "aortic_wall_mL": vol("q_wall_m3_per_s")}
    out["aortic_leak_mL"] = out["aortic_valve_net_mL"] - out["outlet_mL"] - out["aortic_wall_mL"]
    return out


def first_systole(label: str, overrides: dict[str, float], until_s: float, spacing_mm: float,
                  severity: str = "normal") -> dict:
    from solver.case import Case
    from solver.coupling.heart_run import run_heart
    from solver.metrics.beat3d import window_metrics

    params = scene_with(overrides, spacing_mm)
    run = run_heart(Case(severity=severity), beats=until_s, params=params)  # 60 bpm: one beat is 1 s
    s = run.series()
    r_a = 0.5e-3 * run.scene.heart.params.aortic_diameter_mm  # the LVOT area as the heart level takes it
    m = window_metrics(s, float(s["t_s"][-1]), lvot_area_m2=math.pi * r_a * r_a)["metrics"]
    # the aortic cusps' mean opening coordinate (1: fully open) while the valve passes forward flow
    ejecting = s["q_av_m3_per_s"] > 0.05 * float(np.max(s["q_av_m3_per_s"]))
    return {"label": label, "case": severity, "overrides": overrides, "lv_k_ta_kPa": params.lv_k_ta_kPa,
            "tension_vmax_per_s": params.tension_vmax_per_s, "until_s": until_s, "spacing_mm": spacing_mm,
            "peak_q_av_mL_per_s": 1e6 * float(np.max(s["q_av_m3_per_s"])),
            "aortic_opening_mean": float(np.mean(s["q_aortic"][ejecting])),
            **{k: m.get(k, math.nan) for k in KEYS}, **aortic_volumes(s)}


def _first_systole_or_reason(label: str, overrides: dict[str, float], until_s: float, spacing_mm: float,
                             severity: str) -> dict:
    """:func:`first_systole`, or the variant's label, overrides and the reason it could not run (a scene
    whose parts collide, or one that diverges), so that one bad variant does not lose the others' runs."""
    from solver.errors import InputError, SolverDiverged

    try:
        return first_systole(label, overrides, until_s, spacing_mm, severity)
    except (InputError, SolverDiverged) as e:
        return {"label": label, "overrides": overrides, "error": str(e)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--until", type=float, default=0.5,
                    help="seconds from rest (the first systole ends about 0.47)")
    ap.add_argument("--spacing-mm", type=float, default=2.5)
    ap.add_argument("--case", default="normal", choices=("normal", "mild", "moderate", "severe"))
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    variants = [parse_variant(v) for v in a.variants]
    n = len(variants)
    with ProcessPoolExecutor(max_workers=min(2, n)) as pool:
        runs = list(pool.map(_first_systole_or_reason, [v[0] for v in variants], [v[1] for v in variants],
                             [a.until] * n, [a.spacing_mm] * n, [a.case] * n))
    failed = [r for r in runs if "error" in r]
    runs = [r for r in runs if "error" not in r]
    print(f"{'variant':12s} {'k_Ta':>5s} {'v_max':>5s} {'eject ms':>8s} {'SV mL':>6s} {'Q peak':>6s} "
          f"{'jet':>5s} {'TPD':>5s} {'LV':>5s} {'Ao':>5s} {'AVA':>5s} {'GOA':>5s} {'open':>5s} "
          f"{'leak mL':>7s} {'back mL':>7s}")
    for r in runs:
        print(f"{r['label']:12s} {r['lv_k_ta_kPa']:5.0f} {r['tension_vmax_per_s']:5.1f} "
              f"{1e3 * r['ejection_time_s']:8.0f} {r['stroke_volume_systolic_mL']:6.1f} "
              f"{r['peak_q_av_mL_per_s']:6.0f} {r['jet_velocity_peak_m_per_s']:5.2f} "
              f"{r['tpd_mean_mmHg']:5.1f} "
              f"{r['lv_pressure_peak_mmHg']:5.0f} {r['aortic_pressure_systolic_mmHg']:5.0f} "
              f"{r['ava_continuity_cm2']:5.2f} {r['ava_geometric_cm2']:5.2f} {r['aortic_opening_mean']:5.2f} "
              f"{r['aortic_leak_mL']:7.1f} {r['aortic_regurgitant_volume_mL']:7.1f}")
    for r in failed:
        print(f"{r['label']:12s} failed: {r['error']}")
    a.out.write_text(json.dumps(runs + failed, indent=1, allow_nan=True) + "\n")
    if failed:
        raise SystemExit(f"{len(failed)} of {n} variants failed (the others are kept in {a.out}).")


if __name__ == "__main__":
    main()
