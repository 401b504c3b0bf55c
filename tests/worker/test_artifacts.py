"""Which files a result has per level, and a failed 3D image render that keeps the solved result."""

from __future__ import annotations

import hashlib

import h5py
import pytest
from PIL import Image

from api.settings import Settings
from solver.case import Case
from solver.circulation.run import run_0d
from solver.output.hdf5 import read_result
from worker import execute, results_store


def test_artifacts_per_level():
    # 0D levels keep exactly the three files they always had
    for name in ("0d", "0d-reference", None, "no-such-level"):
        assert set(results_store.artifacts_for(name)) == {"hdf5", "wiggers", "pv_loop"}
    # 3D valve levels (wss_leaflets, wss_aorta outputs) add the leaflet and aortic WSS maps
    for name in ("3d-valve-coarse", "3d-valve-medium"):
        assert set(results_store.artifacts_for(name)) == {"hdf5", "wiggers", "pv_loop", "leaflet_wss",
                                                          "aorta_wss"}
    # the left heart also its symmetry plane (velocity_field) and potential (transmembrane_potential)
    for name in ("3d-coarse", "3d-medium"):
        assert set(results_store.artifacts_for(name)) == {"hdf5", "wiggers", "pv_loop", "leaflet_wss",
                                                          "aorta_wss", "plane_velocity", "plane_pressure",
                                                          "potential"}
    assert results_store.ARTIFACTS["leaflet_wss"] == "leaflet_wss.png"


def test_only_allow_listed_names_and_hex_hashes_reach_a_path(tmp_path):
    with pytest.raises(KeyError):
        results_store.artifact_path(tmp_path, "a" * 64, "../../etc/passwd")
    for bad in ("../" + "a" * 61, "A" * 64, "a" * 63, ""):
        with pytest.raises(ValueError):
            results_store.result_dir(tmp_path, bad)


def test_failed_render_keeps_the_solved_result_and_says_why(tmp_path):
    """A 3D level's image rendered from an HDF5 file without leaflet fields fails: the HDF5 file, the
    plots and the summary stay, the reason is recorded on the image, and a later render retries."""
    settings = Settings(results_dir=tmp_path / "results")
    h = hashlib.sha256(b"render-fails").hexdigest()
    result = run_0d(Case(severity="moderate"))
    execute._write_results(settings, h, result, title="moderate · 0d")
    assert results_store.complete(settings.results_dir, h)  # the solved result
    assert not results_store.complete(settings.results_dir, h, "3d-valve-coarse")

    errors = execute.render_images(settings, h, "3d-valve-coarse")
    assert set(errors) == {"leaflet_wss", "aorta_wss"}
    why = results_store.recorded_error(settings.results_dir, h, "leaflet_wss")
    assert why == errors["leaflet_wss"] and "leaflet_wss.png image could not be rendered" in why
    assert not results_store.artifact_path(settings.results_dir, h, "leaflet_wss").exists()
    # nothing half-written is left in the result folder
    folder = results_store.result_dir(settings.results_dir, h)
    assert sorted(p.name for p in folder.iterdir()) == [
        "aorta_wss.png.error", "leaflet_wss.png.error", "pv-loop.png", "result.h5", "wiggers.png"]
    # the solved result is whole: the summary reads back with the model's metrics
    summary = read_result(results_store.artifact_path(settings.results_dir, h, "hdf5"))["summary"]
    assert summary["metrics"]["jet_velocity_peak_m_per_s"] == pytest.approx(
        result.metrics["jet_velocity_peak_m_per_s"])
    with h5py.File(results_store.artifact_path(settings.results_dir, h, "hdf5"), "r") as f:
        assert "fields" not in f or "leaflets" not in f["fields"]
    w = Image.open(results_store.artifact_path(settings.results_dir, h, "wiggers"))
    assert w.size[0] > 100
    # a 0D level renders nothing and records nothing
    assert execute.render_images(settings, h, "0d") == {}
