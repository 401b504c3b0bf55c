"""The lumen the blood sees through the aortic side's diffuse walls, at the normal case's peak ejection.

Runs the left-heart scene (normal valve, from rest) to ``--until`` seconds once per hydraulic offset
(:attr:`solver.coupling.heart_scene.HeartSceneParameters.aortic_hydraulic_offset_cells`) and samples
the axial velocity on planes across the aortic centreline. Per plane: the flux ``Q``, the core velocity
``w_c`` (the largest azimuthal mean), the radius of the plug that carries ``Q`` at ``w_c``
(``r_e = sqrt(Q / (pi w_c))``), the deficit ``R - r_e`` in cells (``R`` the built lumen's radius: the
displacement thickness of the wall's layer plus the real boundary layer's, 0.1 cells here), and
``Q / w_max`` (the area the jet velocity's peak implies, what the continuity AVA sees). Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/heart_lumen_profile.py --offsets 0 0.6 --until 0.29

Two offsets at 2.5 mm take about 8 minutes on this machine's two cores (one run per core).
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

#: plane positions (mm) along the centreline from the aortic annulus
PLANES_MM = (-6.0, 0.0, 9.0, 22.0)
OUT = Path(__file__).parent / "data" / "heart_lumen_profile.json"


def _profile(offset_cells: float, until_s: float, spacing_mm: float) -> dict:
    from solver.case import Case
    from solver.coupling.heart_run import run_heart
    from solver.coupling.heart_scene import HeartSceneParameters
    from solver.coupling.heart_sensors import trilinear

    params = HeartSceneParameters(spacing_mm=spacing_mm, aortic_hydraulic_offset_cells=offset_cells)
    run = run_heart(Case(severity="normal"), beats=until_s, params=params)  # 60 bpm: one beat is 1 s
    sc = run.scene
    fl, box, h = sc.fluid, sc.box, sc.box.spacing[0]
    cl, hp = sc.heart.aorta_centreline, sc.heart.params
    planes = []
    for dz in PLANES_MM:
        k = int(np.argmin(np.abs(cl.arc_length - (cl.arc_length[0] + 1e-3 * (hp.lvot_length_mm + dz)))))
        c, t, R = cl.points[k], cl.tangents[k], float(cl.radii[k])
        a = np.cross(t, [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(t, a)
        dr, n_phi = 0.1e-3, 72
        r = np.arange(0.5 * dr, 1.5 * R, dr)
        phi = np.linspace(0.0, 2.0 * np.pi, n_phi, endpoint=False)
        rr, pp = np.meshgrid(r, phi, indexing="ij")
        pts = c + (rr * np.cos(pp)).reshape(-1, 1) * a + (rr * np.sin(pp)).reshape(-1, 1) * b
        w = sum(np.asarray(trilinear(box, f, pts) @ fl.padded[f].reshape(-1)).ravel() * t[i]
                for i, f in enumerate("uvw")).reshape(rr.shape)
        area = rr * dr * (2.0 * np.pi / n_phi)
        q = float((np.maximum(w, 0.0) * area).sum())
        w_core = float(w.mean(axis=1).max())
        r_e = math.sqrt(q / (math.pi * w_core))
        planes.append({"z_mm": dz, "lumen_radius_mm": 1e3 * R, "flux_mL_per_s": 1e6 * q,
                       "w_core_m_per_s": w_core, "w_max_m_per_s": float(w.max()),
                       "plug_radius_mm": 1e3 * r_e, "deficit_cells": (R - r_e) / h,
                       "q_over_wmax_cm2": 1e4 * q / float(w.max())})
    s = run.series()
    return {"offset_cells": offset_cells, "spacing_mm": spacing_mm, "time_s": fl.time_s,
            "peak_q_av_mL_per_s": 1e6 * float(np.max(s["q_av_m3_per_s"])),
            "peak_jet_m_per_s": float(np.max(s["jet_m_per_s"])), "planes": planes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.6])
    ap.add_argument("--until", type=float, default=0.29, help="seconds from rest (peak ejection ~0.28 s)")
    ap.add_argument("--spacing-mm", type=float, default=2.5)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    with ProcessPoolExecutor(max_workers=min(2, len(a.offsets))) as pool:
        n = len(a.offsets)
        runs = list(pool.map(_profile, a.offsets, [a.until] * n, [a.spacing_mm] * n))
    for res in runs:
        print(f"offset {res['offset_cells']:.2f} cells at {res['time_s']:.3f} s: peak flow "
              f"{res['peak_q_av_mL_per_s']:.0f} mL/s, peak jet {res['peak_jet_m_per_s']:.2f} m/s")
        for p in res["planes"]:
            print(f"  z {p['z_mm']:+5.1f} mm  R {p['lumen_radius_mm']:5.2f} mm  "
                  f"Q {p['flux_mL_per_s']:6.1f} mL/s  w_core {p['w_core_m_per_s']:.2f}  "
                  f"r_e {p['plug_radius_mm']:5.2f} mm  "
                  f"deficit {p['deficit_cells']:.2f} cells  Q/w_max {p['q_over_wmax_cm2']:.2f} cm^2")
    a.out.write_text(json.dumps(runs, indent=1) + "\n")


if __name__ == "__main__":
    main()
