"""Off-screen rendering (VTK/PyVista on OSMesa or EGL, chosen by FSEI_RENDER_BACKEND).

Rendering runs only in worker children; :func:`check_offscreen` probes the backend in a fresh
subprocess so that no GL context is ever created in a process that forks.
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any

from api.settings import Settings
from worker import runtime

_PROBE = """
import pyvista as pv
pl = pv.Plotter(off_screen=True, window_size=(64, 64))
pl.add_mesh(pv.Sphere())
img = pl.screenshot(return_img=True)
print(type(pl.ren_win).__name__, img.shape[0], img.shape[1])
pl.close()
"""


def check_offscreen(settings: Settings, timeout_s: float = 60.0) -> dict:
    """{"backend", "ok", "detail"}: can this machine render off-screen with the chosen backend?"""
    env = {**os.environ, **runtime.worker_env(settings)}
    try:
        out = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return {"backend": settings.render_backend, "ok": False, "detail": "render probe timed out"}
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["failed"])[-1][:200]
        return {"backend": settings.render_backend, "ok": False, "detail": last}
    return {"backend": settings.render_backend, "ok": True, "detail": out.stdout.strip()[:200]}


def render_leaflet_wss(result_h5: str | os.PathLike, png: str | os.PathLike,
                       window_size: tuple[int, int] = (640, 520)) -> str:
    """The leaflet WSS map of a 3D valve result (``/fields/leaflets`` of its HDF5 file) as a PNG.

    Off-screen (PyVista/VTK on the backend of FSEI_RENDER_BACKEND); seen from the aorta down the
    valve axis, one colour scale (0 to the largest face value) for the three cusps. Faces with no
    fluid on either side (``wet`` = 0) have no WSS and are drawn grey. Call it only in a worker child
    or a fresh process: never create a GL context in a process that forks afterwards.
    """
    import numpy as np
    import pyvista as pv

    from solver.output.fields3d import read_leaflet_wss

    data = read_leaflet_wss(result_h5)
    vmax = max(float(lf["wss_Pa"].max()) for lf in data["leaflets"]) or 1.0
    pl = pv.Plotter(off_screen=True, window_size=list(window_size))
    pl.set_background("white")  # type: ignore[arg-type]  # pyvista decorator typing
    for lf in data["leaflets"]:
        faces = lf["faces"].astype(np.int64)
        cells = np.hstack([np.full((faces.shape[0], 1), 3, np.int64), faces]).ravel()
        mesh = pv.PolyData(np.asarray(lf["nodes_m"]) * 1e3, cells)
        wss = np.where(lf["wet"].astype(bool), lf["wss_Pa"], np.nan)
        mesh.cell_data["WSS (Pa)"] = wss
        pl.add_mesh(mesh, scalars="WSS (Pa)", cmap="inferno", clim=(0.0, vmax), nan_color="lightgrey",
                    scalar_bar_args={"title": "WSS (Pa)", "color": "black", "fmt": "%.0f", "n_labels": 3})
    pl.add_text(f"leaflet WSS at t = {data['wss_time_s']:.3f} s", font_size=10, color="black")
    pl.view_xy()  # type: ignore[call-arg]  # pyvista decorator typing
    tmp = f"{os.fspath(png)}.tmp-{os.getpid()}.png"
    pl.screenshot(tmp)
    pl.close()
    os.replace(tmp, png)
    return os.fspath(png)


# ---------------------------------------------------------------------------------------------------
# The coupled left heart (3d-coarse, 3d-medium): /fields of solver.output.heart_fields


def _scale_format(vmax: float) -> str:
    """A colour-bar label format with about three significant digits at ``vmax``."""
    return "%.0f" if vmax >= 20 else "%.1f" if vmax >= 2 else "%.2f" if vmax >= 0.2 else "%.3g"


def _surface(nodes_m, faces):  # type: ignore[no-untyped-def]
    import numpy as np
    import pyvista as pv

    f = np.asarray(faces, np.int64)
    cells = np.hstack([np.full((len(f), 1), 3, np.int64), f]).ravel()
    return pv.PolyData(np.asarray(nodes_m, float) * 1e3, cells)


def _plotter(window_size: tuple[int, int], shape: tuple[int, int] = (1, 1)):  # type: ignore[no-untyped-def]
    import pyvista as pv

    pl = pv.Plotter(off_screen=True, window_size=list(window_size), shape=shape)
    pl.set_background("white")  # type: ignore[arg-type]  # pyvista decorator typing
    return pl


def _save(pl, png: str | os.PathLike) -> str:  # type: ignore[no-untyped-def]
    tmp = f"{os.fspath(png)}.tmp-{os.getpid()}.png"
    pl.screenshot(tmp)
    pl.close()
    os.replace(tmp, png)
    return os.fspath(png)


def _bar(title: str, vmax: float) -> dict:
    return {"title": title, "color": "black", "fmt": _scale_format(vmax), "n_labels": 3, "vertical": True,
            "position_x": 0.86, "position_y": 0.15, "height": 0.7, "width": 0.06}


def render_aorta_wss(result_h5: str | os.PathLike, png: str | os.PathLike,
                     window_size: tuple[int, int] = (640, 640)) -> str:
    """The aorta's WSS map at peak systole (``/fields/aorta``, the layout of :mod:`solver.output.fields3d`
    that the left heart's :mod:`solver.output.heart_fields` shares: a left-heart result's whole aorta, a 3D
    valve result's root) as a PNG.

    Fixed view: from the front (-y: the left heart's symmetry plane faces the camera, the aortic root right
    of the LV axis, z up), parallel projection, one colour scale 0 to the largest wet face value (Pa).
    Faces that are not wet (the LVOT collar below the annulus, lumen side not sampled) are grey."""
    import h5py
    import numpy as np

    from solver.output import schema as S

    with h5py.File(result_h5, "r") as f:
        fg = f[S.GROUP_FIELDS]
        if "aorta" not in fg:
            raise ValueError("this result has no aortic WSS (the run did not reach peak systole)")
        ao = {k: fg["aorta"][k][()] for k in ("nodes_m", "faces", "wss_Pa", "wet")}
        t = float(fg["leaflets"].attrs["wss_time_s"]) if "leaflets" in fg else float("nan")
    wet = ao["wet"].astype(bool)
    vmax = float(ao["wss_Pa"][wet].max()) if wet.any() else 1.0
    vmax = vmax if vmax > 0 else 1.0
    mesh = _surface(ao["nodes_m"], ao["faces"])
    mesh.cell_data["WSS (Pa)"] = np.where(wet, ao["wss_Pa"], np.nan)
    pl = _plotter(window_size)
    pl.add_mesh(mesh, scalars="WSS (Pa)", cmap="inferno", clim=(0.0, vmax), nan_color="lightgrey",
                scalar_bar_args=_bar("WSS (Pa)", vmax))
    pl.add_text(f"aortic WSS at peak systole, t = {t:.3f} s", font_size=10, color="black")
    pl.view_xz(negative=False)  # type: ignore[call-arg]  # pyvista decorator typing
    pl.enable_parallel_projection()  # type: ignore[call-arg]
    return _save(pl, png)


def render_heart_leaflet_wss(result_h5: str | os.PathLike, png: str | os.PathLike,
                             window_size: tuple[int, int] = (640, 520)) -> str:
    """The five leaflets' WSS map at peak systole (``/fields/leaflets`` of a left-heart result) as a PNG:
    seen from above (down -z: the mitral leaflets on the left, the aortic cusps on the right), one colour
    scale 0 to the largest face value (the larger wet side, Pa); dry faces grey."""
    import numpy as np

    from solver.output.heart_fields import read_heart_fields

    d = read_heart_fields(result_h5)
    if d["leaflets"] is None:
        raise ValueError("the run did not reach peak systole: no leaflet WSS")
    vmax = max(float(lf["wss_Pa"].max()) for lf in d["leaflets"])
    vmax = vmax if vmax > 0 else 1.0
    pl = _plotter(window_size)
    for k, lf in enumerate(d["leaflets"]):
        mesh = _surface(lf["nodes_m"], lf["faces"])
        mesh.cell_data["WSS (Pa)"] = np.where(lf["wet"].astype(bool), lf["wss_Pa"], np.nan)
        pl.add_mesh(mesh, scalars="WSS (Pa)", cmap="inferno", clim=(0.0, vmax), nan_color="lightgrey",
                    show_scalar_bar=k == 0, scalar_bar_args=_bar("WSS (Pa)", vmax))
    pl.add_text(f"leaflet WSS at peak systole, t = {d['peak']['time_s']:.3f} s  (mitral left, aortic right)",
                font_size=9, color="black")
    pl.view_xy()  # type: ignore[call-arg]  # pyvista decorator typing
    pl.enable_parallel_projection()  # type: ignore[call-arg]
    return _save(pl, png)


def _plane_grid(pl_data: dict):  # type: ignore[no-untyped-def]
    """The symmetry plane as a PyVista structured grid (mm) and the camera looking at it (e1 to the right,
    e2 up)."""
    import numpy as np
    import pyvista as pv

    n1, n2 = pl_data["pressure_Pa"].shape
    ds = pl_data["spacing_m"]
    A, B = np.meshgrid((np.arange(n1) + 0.5) * ds, (np.arange(n2) + 0.5) * ds, indexing="ij")
    pts = 1e3 * (pl_data["origin_m"] + A[..., None] * pl_data["e1"] + B[..., None] * pl_data["e2"])
    grid = pv.StructuredGrid(pts[..., 0][..., None], pts[..., 1][..., None], pts[..., 2][..., None])
    centre = pts.reshape(-1, 3).mean(axis=0)
    extent = 1e3 * ds * max(n1, n2)
    cam = [tuple(centre + 2.0 * extent * np.asarray(pl_data["normal"])), tuple(centre), tuple(pl_data["e2"])]
    return grid, cam, 0.5 * 1e3 * ds * n2 * 1.05


def render_plane_velocity(result_h5: str | os.PathLike, png: str | os.PathLike,
                          window_size: tuple[int, int] = (560, 700)) -> str:
    """Velocity magnitude (m/s) with in-plane velocity vectors on the symmetry plane at peak systole, inside
    the LA, LV and aorta lumen (outside grey, no arrows); fixed view normal to the plane (the aorta on the
    right, z up), parallel projection. Arrows every second grid point, scaled so the fastest is three
    grid cells long."""
    import numpy as np

    from solver.output.heart_fields import read_heart_fields

    d = read_heart_fields(result_h5)
    if d["plane"] is None:
        raise ValueError("the run did not reach peak systole: no symmetry-plane flow")
    p = d["plane"]
    grid, cam, scale = _plane_grid(p)
    vel = p["velocity_m_per_s"]
    inside = p["inside"].astype(bool)
    speed = np.linalg.norm(vel, axis=-1)
    vmax = float(speed[inside].max()) if inside.any() else float(speed.max())
    vmax = vmax if vmax > 0 else 1.0
    grid.point_data["speed (m/s)"] = np.where(inside, speed, np.nan).ravel(order="F")
    e1, e2 = np.asarray(p["e1"]), np.asarray(p["e2"])
    inplane = (vel @ e1)[..., None] * e1 + (vel @ e2)[..., None] * e2
    keep = np.zeros_like(inside)
    keep[::2, ::2] = True
    keep &= inside
    pl = _plotter(window_size)
    pl.add_mesh(grid, scalars="speed (m/s)", cmap="viridis", clim=(0.0, vmax), nan_color="lightgrey",
                scalar_bar_args=_bar("speed (m/s)", vmax))
    fast = float(np.linalg.norm(inplane, axis=-1)[keep].max()) if keep.any() else 0.0
    if fast > 0:
        import pyvista as pv

        pts = pv.PolyData(np.asarray(grid.points)[keep.ravel(order="F")])
        pts.point_data["u_plane"] = inplane[keep]
        arrows = pts.glyph(orient="u_plane", scale="u_plane", factor=3.0 * 1e3 * p["spacing_m"] / fast)
        pl.add_mesh(arrows, color="black", show_scalar_bar=False)
    return _finish_plane(pl, "velocity", p["time_s"], cam, scale, png)


def render_plane_pressure(result_h5: str | os.PathLike, png: str | os.PathLike,
                          window_size: tuple[int, int] = (560, 700)) -> str:
    """Pressure (mmHg, the gauge of the open boundary) on the symmetry plane at peak systole inside the LA,
    LV and aorta lumen (outside grey); the view of :func:`render_plane_velocity`, the colour scale from the
    lumen's lowest to its highest value."""
    import numpy as np

    from solver.circulation.parameters import MMHG_PA
    from solver.output.heart_fields import read_heart_fields

    d = read_heart_fields(result_h5)
    if d["plane"] is None:
        raise ValueError("the run did not reach peak systole: no symmetry-plane pressure")
    p = d["plane"]
    grid, cam, scale = _plane_grid(p)
    inside = p["inside"].astype(bool)
    mmhg = p["pressure_Pa"] / MMHG_PA
    vals = mmhg[inside] if inside.any() else mmhg.ravel()
    lo, hi = float(vals.min()), float(vals.max())
    hi = hi if hi > lo else lo + 1.0
    grid.point_data["p (mmHg)"] = np.where(inside, mmhg, np.nan).ravel(order="F")
    pl = _plotter(window_size)
    pl.add_mesh(grid, scalars="p (mmHg)", cmap="coolwarm", clim=(lo, hi), nan_color="lightgrey",
                scalar_bar_args=_bar("p (mmHg)", max(abs(lo), abs(hi))))
    return _finish_plane(pl, "pressure", p["time_s"], cam, scale, png)


def _finish_plane(pl: Any, what: str, time_s: float, cam: Any, scale: float, png: str | os.PathLike) -> str:
    """Title, the plane's fixed parallel view, and the PNG (the two symmetry-plane pictures)."""
    pl.add_text(f"{what} on the symmetry plane at peak systole, t = {time_s:.3f} s", font_size=9,
                color="black")
    pl.camera_position = cam
    pl.enable_parallel_projection()
    pl.camera.parallel_scale = scale
    return _save(pl, png)


#: The transmembrane potential's colour range, mV (resting about -85, plateau and peak up to about +40).
POTENTIAL_RANGE_MV = (-90.0, 40.0)


def render_potential(result_h5: str | os.PathLike, png: str | os.PathLike,
                     panel_size: tuple[int, int] = (300, 420)) -> str:
    """The transmembrane potential snapshots of the myocardium (``/fields/heart/potential``) side by side,
    each titled with its time after the His stimulus; the LV's outer surface at its deformed position and
    the LA wall, from the front (-y, z up), one fixed colour range (:data:`POTENTIAL_RANGE_MV`)."""
    import numpy as np
    import pyvista as pv

    from solver.output.heart_fields import read_heart_fields

    pot = read_heart_fields(result_h5)["potential"]
    snaps = pot["snapshots"]
    if not snaps:
        raise ValueError("no potential snapshot was taken (the run ended before the first)")
    n = len(snaps)
    pl = _plotter((panel_size[0] * n, panel_size[1]), shape=(1, n))
    cells = np.asarray(pot["lv_cells"], np.int64)
    conn = np.hstack([np.full((len(cells), 1), 4, np.int64), cells]).ravel()
    types = np.full(len(cells), pv.CellType.TETRA, np.uint8)
    lo, hi = POTENTIAL_RANGE_MV
    for k, s in enumerate(snaps):
        pl.subplot(0, k)
        vol = pv.UnstructuredGrid(conn, types, 1e3 * np.asarray(s["lv_nodes_m"]))
        lv = vol.extract_surface(algorithm="dataset_surface")
        lv.point_data["V (mV)"] = np.asarray(s["lv_mV"])[lv.point_data["vtkOriginalPointIds"]]
        la = _surface(pot["la_nodes_m"], pot["la_faces"])
        la.point_data["V (mV)"] = np.asarray(s["la_mV"])
        bar = {**_bar("V (mV)", 100.0), "position_x": 0.8} if k == n - 1 else None
        for m in (lv, la):
            pl.add_mesh(m, scalars="V (mV)", cmap="jet", clim=(lo, hi),
                        show_scalar_bar=bar is not None and m is la, scalar_bar_args=bar or {})
        pl.add_text(f"His {s['after_his_ms']:+.0f} ms", font_size=10, color="black")
        pl.view_xz(negative=False)  # type: ignore[call-arg]  # pyvista decorator typing
        pl.enable_parallel_projection()  # type: ignore[call-arg]
    return _save(pl, png)
