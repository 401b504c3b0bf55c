import h5py
import numpy as np
import pytest

from solver.case import Case
from solver.output.hdf5 import read_result, write_result
from solver.output.plots import plot_flow_energy, plot_pv_loop, plot_wiggers
from solver.run import simulate


@pytest.fixture(scope="module")
def result():
    return simulate(Case(severity="mild"))


def test_roundtrip_keeps_summary_and_timeseries(result, tmp_path):
    path = write_result(result, tmp_path / "r.h5")
    back = read_result(path)
    assert back["summary"]["metrics"] == pytest.approx(result.metrics)
    assert back["summary"]["grades"] == result.grades
    np.testing.assert_array_equal(back["timeseries"]["P_LV_mmHg"], result.timeseries["P_LV_mmHg"])
    with h5py.File(path) as f:
        assert f["timeseries/P_LV_mmHg"].attrs["units"] == "mmHg"
        assert len(f.attrs["case_hash"]) == 64
    assert not list(tmp_path.glob(".tmp-*")), "no temporary file left behind"


def test_refuses_to_write_nan(result, tmp_path):
    import copy
    bad = copy.copy(result)
    bad.metrics = dict(result.metrics, tpd_mean_mmHg=float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        write_result(bad, tmp_path / "bad.h5")
    assert not (tmp_path / "bad.h5").exists()
    assert not list(tmp_path.glob(".tmp-*"))


def test_plots_are_png(result, tmp_path):
    for path in (plot_wiggers(result.timeseries, result.events, tmp_path / "w.png", "t"),
                 plot_pv_loop(result.timeseries, tmp_path / "pv.png")):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 10_000


def test_flow_energy_plot_marks_the_waves_it_has(tmp_path):
    t = np.linspace(0.0, 0.8, 401)
    ts = {"t_s": t, "K_mJ": 1 + 8 * np.exp(-((t - 0.25) / 0.04) ** 2) + 3 * np.exp(-((t - 0.56) / 0.03) ** 2),
          "Q_mitral_mL_per_s": 500 * np.exp(-((t - 0.55) / 0.035) ** 2),
          "Q_aortic_mL_per_s": np.where((t > 0.1) & (t < 0.4), 400 * np.sin(np.pi * (t - 0.1) / 0.3), 0.0)}
    m = {"kinetic_energy_systolic_peak_time_s": 0.25, "kinetic_energy_e_time_s": 0.56,
         "kinetic_energy_a_time_s": float("nan")}  # no A wave found: left unmarked
    path = plot_flow_energy(ts, m, tmp_path / "k.png", "t")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    with pytest.raises(KeyError):
        plot_flow_energy({"t_s": t}, m, tmp_path / "none.png")


def test_result_states_its_level_and_accuracy(result, tmp_path):
    acc = read_result(write_result(result, tmp_path / "a.h5"))["summary"]["accuracy"]
    assert acc["level"] == "0d"
    est = acc["time_step_error_estimate"]
    assert set(est) >= {"jet_velocity_peak_m_per_s", "tpd_mean_mmHg"}
    assert all(0 <= v < 0.05 for v in est.values()), est
