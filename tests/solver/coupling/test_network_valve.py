"""Valve in root with spring-network cusps (solver/coupling/network_valve.py): a short run at 2.5 mm.

The first 30 ms from 5 ms before the 0D opening, with the coaptation gap at one cell (at the paper's
0.4 mm = 0.16 cells the three free edges move with one interpolated velocity and stay together:
docs/validation-valve-network.md). 7 tests in 28 s with a warm Numba cache while a benchmark ran beside them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.case import Case
from solver.coupling.network_valve import run_network_valve
from solver.errors import InputError, SolverDiverged
from solver.run import simulate

H = 2.5
WINDOW = 0.03


@pytest.fixture(scope="module")
def normal():
    case = Case(severity="normal")
    z = simulate(case, "0d")
    t, q = np.asarray(z.timeseries["t_s"]), np.asarray(z.timeseries["Q_aortic_mL_per_s"])
    t0 = float(t[q > 0.0][0]) - 0.005
    return case, z, t0, run_network_valve(case, H, window_s=(t0, t0 + WINDOW), zeroD=z, coaptation_gap_mm=H)


def test_finite_outputs(normal):
    *_, r = normal
    for k, v in r["metrics"].items():
        assert math.isfinite(v), k
    for k, v in r["timeseries"].items():
        assert np.isfinite(v).all(), k
    assert np.isfinite(r["goa"]["goa_cm2"]).all()
    assert r["info"]["steps"] > 100


def test_clamped_nodes_stay_put_and_free_nodes_move(normal):
    *_, r = normal
    f = r["fields"]
    for x0, x1, c in zip(f["leaflet_nodes_initial_m"], f["leaflet_nodes_end_m"], f["clamped"], strict=True):
        assert c.any() and (~c).any()
        assert np.array_equal(x1[c], x0[c])
        assert np.abs(x1[~c] - x0[~c]).max() > 1e-4  # moved more than 0.1 mm
    assert r["metrics"]["clamped_node_motion_m"] == 0.0


def test_forward_flow_opens_the_cusps(normal):
    *_, r = normal
    ts, g = r["timeseries"], r["goa"]
    assert r["metrics"]["forward_volume_mL"] > 0.0
    assert ts["Q_annulus_mL_per_s"][-1] > 0.0
    # every cusp's free edge moved downstream (+z) and the geometric orifice area grew
    for k in range(3):
        assert ts[f"free_edge_dz_mm_{k}"][-1] > 0.15, k  # measured 0.29 mm (0.10 with the paper gap)
    assert g["goa_cm2"][-1] > 1.1 * g["goa_cm2"][0]  # measured 1.24x (0.97x with the paper gap)
    # the area grows (not a one-sample blip): over the last 10 ms it does not fall
    late = g["t_s"] >= g["t_s"][-1] - 0.01
    assert np.all(np.diff(g["goa_cm2"][late]) >= -1e-3)


def test_step_follows_the_membrane_limit(normal):
    *_, r = normal
    i = r["info"]
    assert i["dt_cap_s"] < 0.5 * H * 1e-3 / 1.0  # the membranes, not the fluid CFL, set the cap
    ts = r["timeseries"]  # each step is within the cap set after the previous one
    assert np.all(ts["dt_s"][1:] <= ts["dt_cap_s"][:-1] * (1 + 1e-9))


def test_too_large_a_fixed_step_fails_clearly(normal):
    case, z, t0, r = normal
    dt = 8.0 * r["info"]["dt_membrane_estimate_s"]
    with pytest.raises(SolverDiverged) as e:
        run_network_valve(case, H, window_s=(t0, t0 + WINDOW), zeroD=z, coaptation_gap_mm=H, dt_s=dt)
    assert e.value.cause in ("cfl", "nan", "energy", "stiffness")
    assert e.value.step is not None and e.value.step < 200


def test_paper_gap_cusps_move_as_one_dome(normal):
    """The measured limitation (docs/validation-valve-network.md): with the paper's 0.4 mm coaptation gap
    (0.16 cells) the free edges move together, so forward flow pushes the closed cusps downstream without
    opening them. If this fails, the coaptation is resolved: rerun the benchmark and update the doc."""
    case, z, t0, r1 = normal
    r = run_network_valve(case, H, window_s=(t0, t0 + WINDOW), zeroD=z)
    g, ts = r["goa"], r["timeseries"]
    for k in range(3):
        assert ts[f"free_edge_dz_mm_{k}"][-1] > 0.05, k  # pushed downstream (measured 0.10 mm) ...
    assert g["goa_cm2"][-1] < 1.02 * g["goa_cm2"][0]  # ... but not open (measured 0.97x; gap 1 cell 1.24x)
    assert g["goa_cm2"][-1] < 0.25 * r1["goa"]["goa_cm2"][-1]


def test_bad_input():
    with pytest.raises(InputError):
        run_network_valve(Case(severity="normal"), 0.1)
