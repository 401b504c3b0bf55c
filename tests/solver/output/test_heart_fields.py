"""The left-heart ``/fields`` (``solver.output.heart_fields``): what a 3 ms coupled run's snapshot writes is
read back unchanged, no NaN is ever written (wet masks instead, a non-finite plane refused), the leaflet
groups are fields3d's, and the VTK export reads back in PyVista with the same values."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from solver.case import Case
from solver.coupling.heart_run import run_heart
from solver.coupling.heart_scene import HeartSceneParameters
from solver.coupling.heart_snapshot import HeartSnapshot
from solver.output.fields3d import read_leaflet_wss
from solver.output.heart_fields import export_vtk, heart_fields_writer, read_heart_fields, wss_summary_Pa


@pytest.fixture(scope="module")
def snap():
    ob = HeartSnapshot(t_from_s=0.0, potential_after_his_ms=(-159.0, -158.0))
    run_heart(Case(severity="moderate"), beats=0.003, params=HeartSceneParameters(spacing_mm=3.5),
              chunk_s=0.0015, observers=[ob])
    f = ob.fields()
    # one dry side on the first leaflet's first face, one dry face (both sides) on the second
    f["leaflets"][0]["wss_Pa"][0, 1] = np.nan
    f["leaflets"][1]["wss_Pa"][0, :] = np.nan
    f["leaflets"][1]["pressure_Pa"][0, :] = np.nan
    return f


@pytest.fixture(scope="module")
def h5(snap, tmp_path_factory):
    path = tmp_path_factory.mktemp("hf") / "r.h5"
    with h5py.File(path, "w") as f:
        heart_fields_writer(snap)(f.create_group("fields"))
    return path


def test_written_fields_read_back_without_nan(snap, h5):
    d = read_heart_fields(h5)
    with h5py.File(h5, "r") as f:
        def no_nan(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind == "f":
                assert np.isfinite(obj[()]).all(), name
        f.visititems(no_nan)
    assert d["peak"]["time_s"] == snap["peak"]["time_s"] and d["peak"]["step"] == snap["peak"]["step"]
    ao, sa = d["aorta"], snap["aorta"]
    wet = ao["wet"].astype(bool)
    assert np.array_equal(wet, sa["wall"] & np.isfinite(sa["wss_Pa"]))
    assert np.array_equal(ao["wss_Pa"][wet], sa["wss_Pa"][wet]) and (ao["wss_Pa"][~wet] == 0).all()
    l0, l1 = d["leaflets"][0], d["leaflets"][1]
    assert [lf["name"] for lf in d["leaflets"]] == [lf["name"] for lf in snap["leaflets"]]
    assert l0["wet"][0] == 1 and l0["wss_Pa"][0] == snap["leaflets"][0]["wss_Pa"][0, 0]
    assert tuple(l0["wet_sides"][0]) == (1, 0) and l0["pressure_Pa"][0, 1] == 0.0
    assert l1["wet"][0] == 0 and l1["wss_Pa"][0] == 0.0 and tuple(l1["pressure_Pa"][0]) == (0.0, 0.0)
    # the valve level's reader reads the same groups
    lw = read_leaflet_wss(h5)
    assert lw["wss_time_s"] == d["peak"]["time_s"] and len(lw["leaflets"]) == 5
    pl = d["plane"]
    assert np.array_equal(pl["velocity_m_per_s"], snap["plane"]["velocity_m_per_s"])
    assert np.array_equal(pl["inside"].astype(bool), snap["plane"]["inside"])
    pot = d["potential"]
    assert len(pot["snapshots"]) == 2 and pot["snapshots"][1]["after_his_ms"] == -158.0
    assert np.array_equal(pot["snapshots"][1]["lv_mV"], snap["potential"]["lv_mV"][1])
    m = wss_summary_Pa(snap)
    assert m["max_wss_aorta_Pa"] == ao["wss_Pa"].max() >= 0.0
    assert m["max_wss_leaflets_Pa"] == max(lf["wss_Pa"].max() for lf in d["leaflets"])


def test_non_finite_plane_is_refused(snap, tmp_path):
    bad = {**snap, "plane": {**snap["plane"], "velocity_m_per_s": snap["plane"]["velocity_m_per_s"].copy()}}
    bad["plane"]["velocity_m_per_s"][0, 0, 0] = np.nan
    with h5py.File(tmp_path / "bad.h5", "w") as f:
        with pytest.raises(ValueError, match="non-finite plane velocity"):
            heart_fields_writer(bad)(f.create_group("fields"))


def test_vtk_export_reads_back_in_pyvista(h5, tmp_path):
    pv = pytest.importorskip("pyvista")
    d = read_heart_fields(h5)
    paths = export_vtk(h5, tmp_path / "vtk")
    assert {p.name for p in paths.values()} == {
        "aorta_wss.vtp", "leaflets.vtp", "symmetry_plane.vts", "myocardium_potential_0.vtu",
        "myocardium_potential_1.vtu", "la_potential_0.vtp", "la_potential_1.vtp"}
    ao = pv.read(paths["aorta_wss"])
    assert ao.n_cells == len(d["aorta"]["faces"])
    assert np.array_equal(ao.cell_data["wss_Pa"], d["aorta"]["wss_Pa"])
    lf = pv.read(paths["leaflets"])
    assert lf.n_cells == sum(len(x["faces"]) for x in d["leaflets"])
    assert np.array_equal(lf.cell_data["wss_Pa"], np.concatenate([x["wss_Pa"] for x in d["leaflets"]]))
    pl = pv.read(paths["symmetry_plane"])
    n1, n2 = d["plane"]["pressure_Pa"].shape
    assert pl.dimensions == (n1, n2, 1)
    # point (i, j) of the grid carries the value of (i, j) and sits where the layout says
    i, j = n1 // 3, n2 // 2
    k = i + n1 * j
    ds = d["plane"]["spacing_m"]
    X = d["plane"]["origin_m"] + ds * ((i + 0.5) * d["plane"]["e1"] + (j + 0.5) * d["plane"]["e2"])
    assert np.allclose(pl.points[k], X)
    assert pl.point_data["pressure_Pa"][k] == d["plane"]["pressure_Pa"][i, j]
    assert np.array_equal(pl.point_data["velocity_m_per_s"][k], d["plane"]["velocity_m_per_s"][i, j])
    my = pv.read(paths["myocardium_potential_1"])
    assert my.n_cells == len(d["potential"]["lv_cells"])
    assert np.array_equal(my.point_data["potential_mV"], d["potential"]["snapshots"][1]["lv_mV"])
    assert not list((tmp_path / "vtk").glob("*tmp*"))
