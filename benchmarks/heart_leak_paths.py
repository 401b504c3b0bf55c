"""Where the blood the aorta loses goes: fluxes between the left heart's regions after a short run.

Runs the left-heart scene as the heart levels build it (2.5 mm, the aortic side's hydraulic offset; the
mild valve unless ``--case``; from rest, while the Windkessel's 80 mmHg holds the closed aorta) to
``--until`` seconds, once per variant of :class:`solver.coupling.heart_scene.HeartSceneParameters`
(``label:key=value,...`` as in ``heart_force_velocity.py``; ``geometry.NAME=value`` sets the anatomy's
field ``NAME``). At the end it labels every cell (the
aorta's, LV's and LA's lumens, the held shell, the *channel*: outside the lumens within a cell of the
aorta's wall, and the rest of the bath) and sums the flux through the faces between the labels: what
leaves the aorta's lumen for each region, what leaves the channel for each, and the channel's outflow
to the bath binned along the aortic centreline. It also reports the aorta's leak as
``heart_force_velocity.aortic_volumes`` balances it (valve in, less outlet and compliance). Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/heart_leak_paths.py --variants "defaults:" \
        "arch off the LV:geometry.arch_radius_mm=22,geometry.arch_azimuth_deg=30"

One variant of 20 ms takes about a minute on this machine (``solver/coupling/heart_walls.py`` quotes it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from benchmarks.heart_force_velocity import aortic_volumes, parse_variant, scene_with
from solver.circulation.parameters import MMHG_PA

LABELS = ("aorta", "LV", "LA", "shell", "channel", "bath")
OUT = Path(__file__).parent / "data" / "heart_leak_paths.json"


def label_fluxes(faces: tuple[np.ndarray, np.ndarray, np.ndarray], labels: np.ndarray, area: float,
                 n_labels: int) -> np.ndarray:
    """``F[a, b]``: the flux (face velocity times ``area``) from cells labelled ``a`` into cells labelled
    ``b`` through the interior faces between them, net (``F = -F^T``). ``faces`` are the interior face
    velocities along x, y, z: shapes ``(nx - 1, ny, nz)``, ``(nx, ny - 1, nz)``, ``(nx, ny, nz - 1)``,
    positive from the lower cell to the upper; ``labels`` the cells' labels ``0 .. n_labels - 1``."""
    flux = np.zeros((n_labels, n_labels))
    for axis, q in enumerate(faces):
        a, b = _across(labels, axis)
        np.add.at(flux, (a.ravel(), b.ravel()), q.ravel() * area)
    return flux - flux.T


def _across(cells: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """A cell array's values on the lower and the upper side of each interior face along ``axis``."""
    lo = [slice(None)] * 3
    hi = [slice(None)] * 3
    lo[axis], hi[axis] = slice(0, -1), slice(1, None)
    return cells[tuple(lo)], cells[tuple(hi)]


def _interior_faces(fluid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = []
    for axis, c in enumerate("uvw"):
        sl = [slice(1, -1)] * 3
        sl[axis] = slice(1, fluid.box.cells[axis])  # faces between cells i - 1 and i
        out.append(fluid.padded[c][tuple(sl)])
    return out[0], out[1], out[2]


def leak_paths(label: str, overrides: dict[str, float], until_s: float, severity: str = "mild") -> dict:
    from scipy.spatial import cKDTree

    from solver.case import Case
    from solver.coupling.heart_run import run_heart
    from solver.coupling.heart_walls import shell_mask

    params = scene_with(overrides, 2.5)
    run = run_heart(Case(severity=severity), beats=until_s, params=params)
    sc, s = run.scene, run.series()
    box, h = sc.box, sc.box.spacing[0]
    m = sc.sensors["masks"]
    lumens = m["aorta"] | m["lv"] | m["la"]
    channel = shell_mask(box, [(sc.aorta.mesh.nodes, sc.aorta.mesh.faces)], lumens, np.empty((0, 3)),
                         inner=0.0, outer=1.0)
    lab = np.full(box.cells, LABELS.index("bath"))
    for name, mask in (("channel", channel), ("shell", m["shell"]), ("LA", m["la"]), ("LV", m["lv"]),
                       ("aorta", m["aorta"])):  # later labels win
        lab[mask] = LABELS.index(name)
    faces = _interior_faces(sc.fluid)
    F = 1e6 * label_fluxes(faces, lab, h * h, len(LABELS))
    # the channel's outflow to the bath along the centreline (nearest centreline point of the face)
    ch, bath = LABELS.index("channel"), LABELS.index("bath")
    cl = sc.heart.aorta_centreline
    tree = cKDTree(cl.points)
    centres = box.cell_centre_points()
    arc, q = [], []
    for axis, f in enumerate(faces):
        a, b = _across(lab, axis)
        below, above = _across(centres, axis)
        for sign, sel in ((1.0, (a == ch) & (b == bath)), (-1.0, (a == bath) & (b == ch))):
            pts = 0.5 * (below[sel] + above[sel])
            arc.append(cl.arc_length[tree.query(pts)[1]] - cl.arc_length[0])
            q.append(sign * f[sel] * h * h)
    arc_mm, q_ml = 1e3 * np.concatenate(arc), 1e6 * np.concatenate(q)
    edges = np.arange(0.0, arc_mm.max() + 25.0, 25.0)
    bins = [{"from_mm": float(a0), "to_mm": float(a1),
             "mL_per_s": float(q_ml[(arc_mm >= a0) & (arc_mm < a1)].sum())}
            for a0, a1 in zip(edges, edges[1:], strict=False)]
    leak_now = 1e6 * (s["q_av_m3_per_s"][-1] - s["q_out_m3_per_s"][-1] - s["q_wall_m3_per_s"][-1])
    return {"label": label, "case": severity, "overrides": overrides, "until_s": until_s,
            "aortic_pressure_mmHg": float(s["p_ao_Pa"][-1] / MMHG_PA),
            "aortic_leak_mL_per_s": float(leak_now),
            **aortic_volumes(s),
            "from_aorta_mL_per_s": {LABELS[j]: float(F[0, j]) for j in range(1, len(LABELS))},
            "from_channel_mL_per_s": {LABELS[j]: float(F[ch, j]) for j in range(len(LABELS)) if j != ch},
            "channel_to_bath_along_aorta": bins}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", nargs="+", default=["defaults:"])
    ap.add_argument("--until", type=float, default=0.02, help="seconds from rest")
    ap.add_argument("--case", default="mild", choices=("normal", "mild", "moderate", "severe"))
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    runs = [leak_paths(*parse_variant(v), a.until, a.case) for v in a.variants]
    for r in runs:
        print(f"{r['label']}: aortic pressure {r['aortic_pressure_mmHg']:.1f} mmHg, leak "
              f"{r['aortic_leak_mL_per_s']:.1f} mL/s")
        print("  out of the aorta's lumen (mL/s):",
              {k: round(v, 1) for k, v in r["from_aorta_mL_per_s"].items()})
        print("  out of the channel (mL/s):", {k: round(v, 1) for k, v in r["from_channel_mL_per_s"].items()})
        for b in r["channel_to_bath_along_aorta"]:
            print(f"    channel -> bath, {b['from_mm']:4.0f}-{b['to_mm']:4.0f} mm from the annulus: "
                  f"{b['mL_per_s']:6.2f} mL/s")
    a.out.write_text(json.dumps(runs, indent=1) + "\n")


if __name__ == "__main__":
    main()
