"""The left heart's parts for issue #8 so far: geometry numbers, one beat of EP, and two pictures.

Builds :func:`solver.geometry.left_heart` at ``--spacing`` mm, prints the cavity volumes, the marker
(face) and node counts of each immersed surface and the myocardium's tets; runs
:class:`solver.electrophysiology.HeartEP` over ``--ms`` of one beat (Bachmann bundle at 0, His bundle
after the AV delay) and prints the activation summary and the peak active tension; renders off-screen
(PyVista/VTK, ``PYVISTA_OFF_SCREEN``; OSMesa unless ``VTK_DEFAULT_OPENGL_WINDOW`` says otherwise)
``docs/img/left-heart-geometry.png`` (the wetted surfaces and valves) and
``docs/img/left-heart-activation.png`` (local activation time on the LV and LA walls).
``--write-doc`` puts the numbers into ``docs/left-heart.md`` between its markers.

    PYTHONPATH=. .venv/bin/python benchmarks/render_left_heart.py --write-doc
"""

from __future__ import annotations

import argparse
import os
import re
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "left-heart.md"
BEGIN, END = "<!-- render_left_heart:begin -->", "<!-- render_left_heart:end -->"


def _polydata(nodes_m: np.ndarray, faces: np.ndarray):
    import pyvista as pv

    cells = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
    return pv.PolyData(nodes_m * 1e3, cells)


def _surface_of_tets(points_mm: np.ndarray, tets: np.ndarray):
    import pyvista as pv

    cells = np.hstack([np.full((len(tets), 1), 4), tets]).ravel()
    grid = pv.UnstructuredGrid(cells, np.full(len(tets), 10, dtype=np.uint8), points_mm)
    return grid


def render(heart, lat: dict[str, np.ndarray], img_dir: Path) -> list[str]:
    import pyvista as pv

    img_dir.mkdir(parents=True, exist_ok=True)
    out = []
    view = [(330.0, -260.0, 150.0), (60.0, 60.0, 80.0), (0.0, 0.0, 1.0)]
    pl = pv.Plotter(off_screen=True, window_size=(900, 760))
    pl.add_mesh(_polydata(heart.lv_endocardium.nodes, heart.lv_endocardium.faces), color="#c8524a",
                opacity=0.55, label="LV + base")
    pl.add_mesh(_polydata(heart.la_endocardium.nodes, heart.la_endocardium.faces), color="#5a7fc0",
                opacity=0.45, label="LA")
    pl.add_mesh(_polydata(heart.aorta.nodes, heart.aorta.faces), color="#d9a441", opacity=0.45,
                label="aorta")
    for leaf in heart.mitral_leaflets:
        pl.add_mesh(_polydata(leaf.mesh.nodes, leaf.mesh.faces), color="#2e8b57", label=None)
    for cusp in heart.aortic_leaflets:
        pl.add_mesh(_polydata(cusp.mesh.nodes, cusp.mesh.faces), color="#6a3d9a", label=None)
    pl.add_legend(bcolor="white", size=(0.18, 0.12))
    pl.add_text("left heart (mitral leaflets green, aortic cusps purple)", font_size=10)
    pl.camera_position = view
    path = img_dir / "left-heart-geometry.png"
    pl.screenshot(str(path))
    pl.close()
    out.append(str(path.relative_to(ROOT)))

    pl = pv.Plotter(off_screen=True, window_size=(1200, 620), shape=(1, 2))
    myo = _surface_of_tets(heart.myocardium.points, heart.myocardium.cells)
    first_lv = float(np.nanmin(lat["lv"]))
    myo.point_data["LV activation after its first (ms)"] = lat["lv"] - first_lv
    # cut through the LV axis (the symmetry plane y = const) to show the wall's endo-to-epi order
    centre = heart.myocardium.points.mean(axis=0)
    half = myo.clip(normal=(0.0, 1.0, 0.0), origin=tuple(centre))
    la = pv.PolyData(heart.la_wall.points, np.hstack([np.full((len(heart.la_wall.cells), 1), 3),
                                                      heart.la_wall.cells]).ravel())
    la.point_data["LA activation (ms)"] = lat["la"]
    pl.subplot(0, 0)
    pl.add_mesh(la, scalars="LA activation (ms)", cmap="turbo",
                scalar_bar_args=dict(title="LA activation (ms)"))
    pl.add_text("LA: Bachmann bundle at 0 ms", font_size=10)
    la_c = heart.la_wall.points.mean(axis=0)
    pl.camera_position = [tuple(la_c + np.array([120.0, -120.0, 60.0])), tuple(la_c), (0.0, 0.0, 1.0)]
    pl.subplot(0, 1)
    pl.add_mesh(half.extract_surface(), scalars="LV activation after its first (ms)", cmap="turbo",
                scalar_bar_args=dict(title="LV activation after its first (ms)"))
    pl.add_text(f"LV, cut through its axis: His bundle at {first_lv:.0f} ms", font_size=10)
    # looking at the cut face (the clip keeps y < centre)
    pl.camera_position = [tuple(centre + np.array([0.0, 230.0, 0.0])), tuple(centre), (0.0, 0.0, 1.0)]
    path = img_dir / "left-heart-activation.png"
    pl.screenshot(str(path))
    pl.close()
    out.append(str(path.relative_to(ROOT)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spacing", type=float, default=3.0, help="Lagrangian mesh spacing (mm)")
    ap.add_argument("--ms", type=float, default=400.0, help="EP time simulated (ms)")
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--write-doc", action="store_true")
    args = ap.parse_args()

    from solver.electrophysiology import HeartEP
    from solver.geometry import left_heart

    t0 = time.perf_counter()
    heart = left_heart(spacing_mm=args.spacing)
    t_geo = time.perf_counter() - t0
    surfaces = [("LV endocardium + base", heart.lv_endocardium), ("LA", heart.la_endocardium),
                ("aorta", heart.aorta)]
    surfaces += [(f"mitral {name}", leaf.mesh) for name, leaf in zip(("anterior", "posterior"),
                                                                     heart.mitral_leaflets, strict=True)]
    surfaces += [(f"aortic cusp {k + 1}", c.mesh) for k, c in enumerate(heart.aortic_leaflets)]
    box = heart.box
    lines = [f"Geometry at {args.spacing:g} mm spacing (built in {t_geo:.2f} s): LV cavity "
             f"{heart.lv_cavity_volume_ml():.1f} mL, LA cavity {heart.la_cavity_volume_ml():.1f} mL; "
             f"myocardium {len(heart.myocardium.cells)} tets, {len(heart.myocardium.points)} nodes; box "
             f"{' x '.join(f'{1e3 * x:.1f}' for x in box.lengths_m)} mm, "
             f"{' x '.join(str(c) for c in box.nodes)} nodes.",
             "", "| immersed surface | faces (markers) | nodes |", "|---|---|---|"]
    total = 0
    for name, mesh in surfaces:
        lines.append(f"| {name} | {mesh.n_faces} | {mesh.n_nodes} |")
        total += mesh.n_faces
    lines.append(f"| **all** | **{total}** | |")

    ep = HeartEP(heart)
    t0 = time.perf_counter()
    peak = {"lv": 0.0, "la": 0.0}
    t_peak = {"lv": 0.0, "la": 0.0}
    step = 5.0
    t = 0.0
    while t < args.ms - 1e-9:
        t = min(args.ms, t + step)
        ep.advance_to(t)
        for k, ta in ep.tension_kPa().items():
            m = float(np.mean(ta))
            if m > peak[k]:
                peak[k], t_peak[k] = m, t
    t_ep = time.perf_counter() - t0
    s = ep.activation_summary()
    lat = ep.activation_times()
    lines += ["", f"One beat of EP over {args.ms:g} ms ({t_ep:.1f} s on this machine, "
              f"{1e3 * t_ep / args.ms:.1f} ms per simulated ms; steps {ep.params.lv_dt_ms:g} ms, "
              f"explicit limits LV {ep.stability_limits_ms['lv']:.3f} ms, "
              f"LA {ep.stability_limits_ms['la']:.3f} ms):",
              "", "| quantity | value |", "|---|---|",
              f"| LA first / last activation | {s['la_first_ms']:.1f} / {s['la_last_ms']:.1f} ms |",
              f"| His stimulus (AV delay) | {ep.params.av_delay_ms:.0f} ms |",
              f"| LV first / last activation | {s['lv_first_ms']:.1f} / {s['lv_last_ms']:.1f} ms |",
              f"| **LV total activation** | **{s['lv_total_activation_ms']:.1f} ms** |",
              f"| activated fraction LV / LA | {s['lv_activated_fraction']:.3f} / "
              f"{s['la_activated_fraction']:.3f} |",
              f"| peak mean active tension LV / LA | {peak['lv']:.1f} kPa at {t_peak['lv']:.0f} ms / "
              f"{peak['la']:.1f} kPa at {t_peak['la']:.0f} ms |"]
    if not args.no_render:
        imgs = render(heart, lat, ROOT / "docs" / "img")
        lines += [""] + [f"![{Path(p).stem}]({Path(p).relative_to('docs')})" for p in imgs]
    text = "\n".join(lines)
    print(text)
    if args.write_doc:
        doc = DOC.read_text()
        if BEGIN not in doc or END not in doc:
            raise SystemExit(f"{DOC} has no {BEGIN} ... {END} markers")
        body = f"{BEGIN}\n<!-- generated by: PYTHONPATH=. .venv/bin/python benchmarks/render_left_heart.py " \
               f"--spacing {args.spacing:g} --ms {args.ms:g} --write-doc -->\n{text}\n{END}"
        DOC.write_text(re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: body, doc, flags=re.S))
        print(f"wrote {DOC.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
