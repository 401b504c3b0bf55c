"""The lumen the blood sees through the aortic side's diffuse walls, at the normal case's peak ejection.

Runs the left-heart scene as the heart levels build it (normal valve, from rest) to ``--until`` seconds
once per variant (``label:key=value,...`` as in ``benchmarks/heart_force_velocity.py``; by default
without and with the hydraulic offset,
:attr:`solver.coupling.heart_scene.HeartSceneParameters.aortic_hydraulic_offset_cells`) and samples
the axial velocity on planes across the aortic centreline. Per plane: the flux ``Q``, the core velocity
``w_c`` (the largest azimuthal mean), the radius of the plug that carries ``Q`` at ``w_c``
(``r_e = sqrt(Q / (pi w_c))``), the deficit ``R - r_e`` in cells (``R`` the built lumen's radius: the
displacement thickness of the wall's layer plus the real boundary layer's, 0.1 cells here),
``Q / w_max`` (the area the jet velocity's peak implies, what the continuity AVA sees), and the area
where ``w`` is at least half its peak (the jet's section, wherever it is). With the run: the aortic
cusps' openings and geometric orifice area at ``--until``. ``--planes`` puts the planes through the
valve and past it, where the jet's vena contracta is. Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/heart_lumen_profile.py --until 0.29

and through the valve (``benchmarks/data/heart_jet_profile_*.json``, both at once on the two cores)::

    P="-6 0 6 12 16 20 25 30 40"; D=benchmarks/data
    PYTHONPATH=. .venv/bin/python benchmarks/heart_lumen_profile.py --until 0.29 --planes $P \
        --variants defaults: open:aortic_open_clearance_cells=0 --out $D/heart_jet_profile_2.5mm.json
    PYTHONPATH=. .venv/bin/python benchmarks/heart_lumen_profile.py --until 0.29 --planes $P \
        --spacing-mm 2.0 --variants defaults: --out $D/heart_jet_profile_2.0mm.json

Two offsets at 2.5 mm take about 8 minutes on this machine's two cores (one run per core).
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from benchmarks.heart_force_velocity import parse_variant, scene_with

#: plane positions (mm) along the centreline from the aortic annulus
PLANES_MM = (-6.0, 0.0, 9.0, 22.0)
#: the scene variants run by default (heart_force_velocity's syntax): no offset, and the levels' scene
VARIANTS = ("offset 0:aortic_hydraulic_offset_cells=0", "defaults:")
OUT = Path(__file__).parent / "data" / "heart_lumen_profile.json"


def plane_profile(box, padded: dict[str, np.ndarray], centre: np.ndarray, tangent: np.ndarray,
                  radius_m: float, dr_m: float = 0.1e-3, n_phi: int = 72) -> dict[str, float]:
    """The axial velocity ``w`` on the disc of 1.5 ``radius_m`` across ``tangent`` at ``centre`` (polar
    samples, trilinear in the staggered ``padded`` fields "u", "v", "w") and what it says of the lumen:
    the forward flux ``Q``, the core velocity ``w_c`` (the largest azimuthal mean), the plug radius
    ``r_e = sqrt(Q / (pi w_c))``, its deficit ``(R - r_e) / h``, ``Q / w_max`` and the area where ``w`` is
    at least half of ``w_max`` (the jet's cross-section, whichever way it is off the axis)."""
    from solver.coupling.heart_sensors import trilinear

    t = np.asarray(tangent, float) / np.linalg.norm(tangent)
    a = np.cross(t, [1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.cross(t, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(t, a)
    r = np.arange(0.5 * dr_m, 1.5 * radius_m, dr_m)
    phi = np.linspace(0.0, 2.0 * np.pi, n_phi, endpoint=False)
    rr, pp = np.meshgrid(r, phi, indexing="ij")
    pts = centre + (rr * np.cos(pp)).reshape(-1, 1) * a + (rr * np.sin(pp)).reshape(-1, 1) * b
    w = sum(np.asarray(trilinear(box, f, pts) @ padded[f].reshape(-1)).ravel() * t[i]
            for i, f in enumerate("uvw")).reshape(rr.shape)
    area = rr * dr_m * (2.0 * np.pi / n_phi)
    q = float((np.maximum(w, 0.0) * area).sum())
    w_core, w_max = float(w.mean(axis=1).max()), float(w.max())
    r_e = math.sqrt(q / (math.pi * w_core)) if w_core > 0.0 else math.nan
    return {"lumen_radius_mm": 1e3 * radius_m, "flux_mL_per_s": 1e6 * q, "w_core_m_per_s": w_core,
            "w_max_m_per_s": w_max, "plug_radius_mm": 1e3 * r_e,
            "deficit_cells": (radius_m - r_e) / box.spacing[0],
            "q_over_wmax_cm2": 1e4 * q / w_max if w_max > 0.0 else math.nan,
            "half_peak_area_cm2": 1e4 * float(area[w >= 0.5 * w_max].sum()) if w_max > 0.0 else math.nan}


def _profile(label: str, overrides: dict[str, float], until_s: float, spacing_mm: float,
             planes_mm: tuple[float, ...] = PLANES_MM) -> dict:
    from solver.case import Case
    from solver.coupling.heart_run import run_heart

    params = scene_with(overrides, spacing_mm)
    run = run_heart(Case(severity="normal"), beats=until_s, params=params)  # 60 bpm: one beat is 1 s
    sc = run.scene
    fl = sc.fluid
    cl, hp = sc.heart.aorta_centreline, sc.heart.params
    planes = []
    for dz in planes_mm:
        k = int(np.argmin(np.abs(cl.arc_length - (cl.arc_length[0] + 1e-3 * (hp.lvot_length_mm + dz)))))
        planes.append({"z_mm": dz, **plane_profile(sc.box, fl.padded, cl.points[k], cl.tangents[k],
                                                   float(cl.radii[k]))})
    s = run.series()
    goa = sc.valves.geometric_orifice_areas(valves=("aortic",))["aortic"]
    return {"label": label, "overrides": overrides, "offset_cells": params.aortic_hydraulic_offset_cells,
            "open_scale": sc.valves.aortic_open_scale, "spacing_mm": spacing_mm, "time_s": fl.time_s,
            "peak_q_av_mL_per_s": 1e6 * float(np.max(s["q_av_m3_per_s"])),
            "peak_jet_m_per_s": float(np.max(s["jet_m_per_s"])),
            "aortic_goa_cm2": 1e4 * goa, "aortic_opening": [float(q) for q in sc.valves.opening["aortic"]],
            "planes": planes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS),
                    help="label:key=value,... over the heart levels' scene (label: alone is it)")
    ap.add_argument("--until", type=float, default=0.29, help="seconds from rest (peak ejection ~0.28 s)")
    ap.add_argument("--spacing-mm", type=float, default=2.5)
    ap.add_argument("--planes", type=float, nargs="+", default=list(PLANES_MM),
                    help="plane positions (mm) along the centreline from the annulus")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    variants = [parse_variant(v) for v in a.variants]
    n = len(variants)
    with ProcessPoolExecutor(max_workers=min(2, n)) as pool:
        runs = list(pool.map(_profile, [v[0] for v in variants], [v[1] for v in variants], [a.until] * n,
                             [a.spacing_mm] * n, [tuple(a.planes)] * n))
    for res in runs:
        print(f"{res['label']}: offset {res['offset_cells']:.2f} cells, open scale {res['open_scale']:.2f}, "
              f"at {res['time_s']:.3f} s ({res['spacing_mm']} mm): "
              f"peak flow {res['peak_q_av_mL_per_s']:.0f} mL/s, peak jet {res['peak_jet_m_per_s']:.2f} m/s, "
              f"aortic GOA {res['aortic_goa_cm2']:.2f} cm^2, openings "
              + " ".join(f"{q:.2f}" for q in res["aortic_opening"]))
        for p in res["planes"]:
            print(f"  z {p['z_mm']:+5.1f} mm  R {p['lumen_radius_mm']:5.2f} mm  "
                  f"Q {p['flux_mL_per_s']:6.1f} mL/s  w_core {p['w_core_m_per_s']:.2f}  "
                  f"r_e {p['plug_radius_mm']:5.2f} mm  "
                  f"deficit {p['deficit_cells']:.2f} cells  Q/w_max {p['q_over_wmax_cm2']:.2f} cm^2  "
                  f"half-peak {p['half_peak_area_cm2']:.2f} cm^2")
    a.out.write_text(json.dumps(runs, indent=1) + "\n")


if __name__ == "__main__":
    main()
