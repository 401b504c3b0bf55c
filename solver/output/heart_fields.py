"""The ``/fields`` of a coupled left-heart result (:class:`solver.coupling.heart_snapshot.HeartSnapshot`):
WSS and pressure on the aorta and the leaflets and the flow on the symmetry plane at peak systole, the
transmembrane potential snapshots; and their export as VTK XML files for ParaView.

Layout (under ``/fields`` of :mod:`solver.output.schema`; the leaflet and aorta groups are those of
:mod:`solver.output.fields3d`, so :func:`~solver.output.fields3d.read_leaflet_wss` reads them too)::

    /fields/leaflets                   attrs: wss_time_s (the peak-systole step, s), n_leaflets
    /fields/leaflets/<k>               attrs: name (HeartValves.names: mitral_anterior, ..., aortic_2)
        nodes_m (N, 3), faces (F, 3) int32, area_m2 (F,)
        wss_Pa (F,)                    the larger of the face's wet sides
        wet (F,) uint8                 1 where at least one side had fluid to sample
        pressure_Pa (F, 2)             sides +n and -n (0 where that side is not wet)
        wet_sides (F, 2) uint8
    /fields/aorta                      attrs: wss_time_s
        nodes_m, faces, area_m2, wss_Pa (lumen side), pressure_Pa (lumen side)
        wet (F,) uint8                 1 on the aortic wall above the annulus where the lumen side was sampled
    /fields/heart/peak                 attrs: time_s, step, q_av_m3_per_s (the window's largest aortic flux)
    /fields/heart/plane                attrs: origin_m, e1, e2, normal, spacing_m, time_s
        velocity_m_per_s (n1, n2, 3)   point (i, j) at origin + (i + 1/2) ds e1 + (j + 1/2) ds e2
        pressure_Pa (n1, n2)           gauge of the open boundary
        inside (n1, n2) uint8          1 in the LA, LV or aorta lumen
    /fields/heart/potential            attrs: his_ms (the kept beat's His stimulus), n_snapshots
        lv_cells (T, 4) int32, la_nodes_m (M, 3), la_faces (G, 3) int32
        <k>/lv_nodes_m (N, 3), <k>/lv_mV (N,), <k>/la_mV (M,)   attrs: time_ms (EP time), after_his_ms

Wet masks instead of NaN: no NaN is ever written (a non-finite plane or potential value is refused with
ValueError: it would be a diverged run's). The leaflet and aorta groups and the plane exist only when the
run reached its window (``peak`` taken).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from solver.errors import InputError
from solver.output import schema as S
from solver.output.fields3d import face_wss

_NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")


def _finite(name: str, a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"refusing to write a non-finite {name}")
    return a


def heart_fields_writer(snap: dict[str, Any]) -> Callable[[Any], None]:
    """A writer of :meth:`HeartSnapshot.fields` ``snap`` (called with the open ``/fields`` group)."""

    def write(group: Any) -> None:
        peak = snap["peak"]
        hg = group.require_group("heart")
        if peak["step"] >= 0:
            t = float(peak["time_s"])
            pg = hg.create_group("peak")
            for key in ("time_s", "q_av_m3_per_s"):
                pg.attrs[key] = float(peak[key])
            pg.attrs["step"] = int(peak["step"])
            lg = group.create_group("leaflets")
            lg.attrs["wss_time_s"] = t
            lg.attrs["n_leaflets"] = len(snap["leaflets"])
            for k, lf in enumerate(snap["leaflets"]):
                g = lg.create_group(str(k))
                g.attrs["name"] = str(lf["name"])
                val, wet = face_wss(lf["wss_Pa"])
                p = np.asarray(lf["pressure_Pa"], dtype=np.float64)
                wet_sides = np.isfinite(np.asarray(lf["wss_Pa"], float)) & np.isfinite(p)
                g.create_dataset("nodes_m", data=_finite("leaflet node", lf["nodes_m"]))
                g.create_dataset("faces", data=np.asarray(lf["faces"], np.int32))
                g.create_dataset("area_m2", data=_finite("leaflet area", lf["area_m2"]))
                g.create_dataset("wss_Pa", data=val)
                g.create_dataset("wet", data=wet.astype(np.uint8))
                g.create_dataset("pressure_Pa", data=np.where(wet_sides, p, 0.0))
                g.create_dataset("wet_sides", data=wet_sides.astype(np.uint8))
            ao = snap["aorta"]
            ag = group.create_group("aorta")
            ag.attrs["wss_time_s"] = t
            w = np.asarray(ao["wss_Pa"], float)
            p = np.asarray(ao["pressure_Pa"], float)
            wet = np.asarray(ao["wall"], bool) & np.isfinite(w) & np.isfinite(p)
            ag.create_dataset("nodes_m", data=_finite("aorta node", ao["nodes_m"]))
            ag.create_dataset("faces", data=np.asarray(ao["faces"], np.int32))
            ag.create_dataset("area_m2", data=_finite("aorta area", ao["area_m2"]))
            ag.create_dataset("wss_Pa", data=np.where(wet, w, 0.0))
            ag.create_dataset("pressure_Pa", data=np.where(wet, p, 0.0))
            ag.create_dataset("wet", data=wet.astype(np.uint8))
            pl = snap["plane"]
            g = hg.create_group("plane")
            for key in ("origin_m", "e1", "e2", "normal"):
                g.attrs[key] = np.asarray(pl[key], np.float64)
            g.attrs["spacing_m"] = float(pl["spacing_m"])
            g.attrs["time_s"] = t
            g.create_dataset("velocity_m_per_s", data=_finite("plane velocity", pl["velocity_m_per_s"]),
                             compression="gzip")
            g.create_dataset("pressure_Pa", data=_finite("plane pressure", pl["pressure_Pa"]),
                             compression="gzip")
            g.create_dataset("inside", data=np.asarray(pl["inside"]).astype(np.uint8))
        pot = snap["potential"]
        g = hg.create_group("potential")
        g.attrs["his_ms"] = float(pot["his_ms"])
        g.create_dataset("lv_cells", data=np.asarray(pot["lv_cells"], np.int32))
        g.create_dataset("la_nodes_m", data=_finite("LA node", pot["la_nodes_m"]))
        g.create_dataset("la_faces", data=np.asarray(pot["la_faces"], np.int32))
        n = 0
        for j in np.nonzero(np.asarray(pot["taken"], bool))[0]:
            s = g.create_group(str(n))
            s.attrs["time_ms"] = float(pot["time_ms"][j])
            s.attrs["after_his_ms"] = float(pot["after_his_ms"][j])
            s.create_dataset("lv_nodes_m", data=_finite("LV node", pot["lv_nodes_m"][j]), compression="gzip")
            s.create_dataset("lv_mV", data=_finite("LV potential", pot["lv_mV"][j]), compression="gzip")
            s.create_dataset("la_mV", data=_finite("LA potential", pot["la_mV"][j]), compression="gzip")
            n += 1
        g.attrs["n_snapshots"] = n

    return write


def read_heart_fields(path: str | os.PathLike) -> dict[str, Any]:
    """The heart fields of a result file: ``{"peak", "aorta", "leaflets", "plane", "potential"}``; the first
    four are None when the run did not reach its window. ``leaflets``: list of dicts (``name`` and the
    datasets of the layout); ``potential``: ``{"his_ms", "lv_cells", "la_nodes_m", "la_faces",
    "snapshots": [{"time_ms", "after_his_ms", "lv_nodes_m", "lv_mV", "la_mV"}]}``."""
    import h5py

    with h5py.File(path, "r") as f:
        fg = f[S.GROUP_FIELDS]
        if "heart" not in fg or "potential" not in fg["heart"]:
            raise InputError("This result has no left-heart fields.", field="fields")
        hg = fg["heart"]
        out: dict[str, Any] = {"peak": None, "aorta": None, "leaflets": None, "plane": None}
        if "peak" in hg:
            out["peak"] = {k: hg["peak"].attrs[k].item() for k in ("time_s", "step", "q_av_m3_per_s")}
            out["aorta"] = {k: v[()] for k, v in fg["aorta"].items()}
            lg = fg["leaflets"]
            out["leaflets"] = [{"name": str(lg[str(i)].attrs["name"]),
                                **{k: v[()] for k, v in lg[str(i)].items()}}
                               for i in range(int(lg.attrs["n_leaflets"]))]
            pg = hg["plane"]
            out["plane"] = {**{k: np.asarray(pg.attrs[k]) for k in ("origin_m", "e1", "e2", "normal")},
                            "spacing_m": float(pg.attrs["spacing_m"]), "time_s": float(pg.attrs["time_s"]),
                            **{k: v[()] for k, v in pg.items()}}
        vg = hg["potential"]
        out["potential"] = {
            "his_ms": float(vg.attrs["his_ms"]), "lv_cells": vg["lv_cells"][()],
            "la_nodes_m": vg["la_nodes_m"][()], "la_faces": vg["la_faces"][()],
            "snapshots": [{"time_ms": float(vg[str(i)].attrs["time_ms"]),
                           "after_his_ms": float(vg[str(i)].attrs["after_his_ms"]),
                           **{k: v[()] for k, v in vg[str(i)].items()}}
                          for i in range(int(vg.attrs["n_snapshots"]))],
        }
    return out


def wss_summary_Pa(fields: dict[str, Any]) -> dict[str, float]:
    """``max_wss_aorta_Pa`` (the aortic wall's wet faces) and ``max_wss_leaflets_Pa`` (every leaflet's wet
    faces, the larger side) at peak systole, from :meth:`HeartSnapshot.fields`; NaN where none is wet."""
    ao = fields["aorta"]
    w = np.asarray(ao["wss_Pa"], float)
    ok = np.asarray(ao["wall"], bool) & np.isfinite(w)
    lf = [face_wss(x["wss_Pa"]) for x in fields["leaflets"]]
    wl = np.concatenate([v[m] for v, m in lf]) if lf else np.zeros(0)
    return {"max_wss_aorta_Pa": float(w[ok].max()) if ok.any() else float("nan"),
            "max_wss_leaflets_Pa": float(wl.max()) if wl.size else float("nan")}


# ---------------------------------------------------------------------------------------------------
# VTK export


def _poly(nodes: np.ndarray, faces: np.ndarray) -> Any:
    import pyvista as pv

    f = np.asarray(faces, np.int64)
    return pv.PolyData(np.asarray(nodes, float), np.hstack([np.full((len(f), 1), 3, np.int64), f]).ravel())


def export_vtk(result_h5: str | os.PathLike, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write the heart fields of ``result_h5`` as VTK XML files (metres, SI units) into ``out_dir``
    (created) and return ``{name: path}``:

    - ``aorta_wss.vtp``: the aorta wall, cell data ``wss_Pa``, ``pressure_Pa``, ``wet``;
    - ``leaflets.vtp``: the five leaflets in one surface, cell data ``wss_Pa``, ``wet``, ``pressure_pos_Pa``,
      ``pressure_neg_Pa`` (sides +n, -n) and ``leaflet`` (index into the field data ``leaflet_names``);
    - ``symmetry_plane.vts``: the plane grid (a structured grid: the plane need not be axis-aligned), point
      data ``velocity_m_per_s`` (vector), ``speed_m_per_s``, ``pressure_Pa``, ``inside``;
    - ``myocardium_potential_<k>.vtu`` (tets at their positions, point data ``potential_mV``) and
      ``la_potential_<k>.vtp`` for each potential snapshot ``k`` (field data ``time_ms``, ``after_his_ms``).

    File names are fixed or built from an index; nothing read from the file reaches a path. From the shell:
    ``python -m solver.output.heart_fields RESULT.h5 OUT_DIR``."""
    import pyvista as pv

    d = read_heart_fields(result_h5)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}

    def save(name: str, mesh: Any) -> None:
        if not _NAME.match(name):
            raise InputError(f"Bad VTK file name {name!r}.", field="name")
        ext = ("vtp" if isinstance(mesh, pv.PolyData) else "vtu" if isinstance(mesh, pv.UnstructuredGrid)
               else "vts")
        p = out / f"{name}.{ext}"
        mesh.save(p)
        paths[name] = p

    if d["peak"] is not None:
        ao = d["aorta"]
        m = _poly(ao["nodes_m"], ao["faces"])
        for k in ("wss_Pa", "pressure_Pa", "wet"):
            m.cell_data[k] = ao[k]
        m.field_data["time_s"] = [float(d["peak"]["time_s"])]
        save("aorta_wss", m)
        lfs = d["leaflets"]
        offs = np.cumsum([0, *[len(lf["nodes_m"]) for lf in lfs]])
        merged = _poly(np.concatenate([lf["nodes_m"] for lf in lfs]),
                       np.concatenate([lf["faces"].astype(np.int64) + o
                                       for lf, o in zip(lfs, offs, strict=False)]))
        merged.cell_data["wss_Pa"] = np.concatenate([lf["wss_Pa"] for lf in lfs])
        merged.cell_data["wet"] = np.concatenate([lf["wet"] for lf in lfs])
        merged.cell_data["pressure_pos_Pa"] = np.concatenate([lf["pressure_Pa"][:, 0] for lf in lfs])
        merged.cell_data["pressure_neg_Pa"] = np.concatenate([lf["pressure_Pa"][:, 1] for lf in lfs])
        merged.cell_data["leaflet"] = np.concatenate([np.full(len(lf["faces"]), i, np.int32)
                                                      for i, lf in enumerate(lfs)])
        merged.field_data["leaflet_names"] = [lf["name"] for lf in d["leaflets"]]
        merged.field_data["time_s"] = [float(d["peak"]["time_s"])]
        save("leaflets", merged)
        pl = d["plane"]
        vel = pl["velocity_m_per_s"]
        n1, n2 = pl["pressure_Pa"].shape
        ds = pl["spacing_m"]
        s1, s2 = (np.arange(n1) + 0.5) * ds, (np.arange(n2) + 0.5) * ds
        A, B = np.meshgrid(s1, s2, indexing="ij")
        pts = pl["origin_m"] + A[..., None] * pl["e1"] + B[..., None] * pl["e2"]
        grid = pv.StructuredGrid(pts[..., 0][..., None], pts[..., 1][..., None], pts[..., 2][..., None])
        # StructuredGrid points run in Fortran order over (i, j, k)
        grid.point_data["velocity_m_per_s"] = vel.reshape(-1, 3, order="F")
        grid.point_data["speed_m_per_s"] = np.linalg.norm(vel, axis=-1).ravel(order="F")
        grid.point_data["pressure_Pa"] = pl["pressure_Pa"].ravel(order="F")
        grid.point_data["inside"] = pl["inside"].ravel(order="F")
        grid.field_data["time_s"] = [pl["time_s"]]
        save("symmetry_plane", grid)
    pot = d["potential"]
    cells = np.asarray(pot["lv_cells"], np.int64)
    for i, s in enumerate(pot["snapshots"]):
        conn = np.hstack([np.full((len(cells), 1), 4, np.int64), cells]).ravel()
        ug = pv.UnstructuredGrid(conn, np.full(len(cells), pv.CellType.TETRA, np.uint8), s["lv_nodes_m"])
        ug.point_data["potential_mV"] = s["lv_mV"]
        ug.field_data["time_ms"] = [s["time_ms"]]
        ug.field_data["after_his_ms"] = [s["after_his_ms"]]
        save(f"myocardium_potential_{i}", ug)
        la = _poly(pot["la_nodes_m"], pot["la_faces"])
        la.point_data["potential_mV"] = s["la_mV"]
        la.field_data["time_ms"] = [s["time_ms"]]
        save(f"la_potential_{i}", la)
    return paths


def main(argv: list[str] | None = None) -> int:
    """``python -m solver.output.heart_fields RESULT.h5 OUT_DIR``: the VTK files of :func:`export_vtk`."""
    import argparse

    ap = argparse.ArgumentParser(description="Export a left-heart result's fields as VTK files for ParaView.")
    ap.add_argument("result_h5")
    ap.add_argument("out_dir")
    a = ap.parse_args(argv)
    for name, path in export_vtk(a.result_h5, a.out_dir).items():
        print(f"{name}: {path}")
    return 0


__all__ = ["export_vtk", "heart_fields_writer", "main", "read_heart_fields", "wss_summary_Pa"]

if __name__ == "__main__":
    raise SystemExit(main())
