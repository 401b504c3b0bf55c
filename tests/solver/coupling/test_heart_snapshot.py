"""The peak-systole snapshot observer (``solver.coupling.heart_snapshot``) on a 5 ms coupled run at 3.5 mm
from rest: the snapshot is the window's step of largest aortic flux, its WSS finite and >= 0 on the wetted
faces, exact on a linear shear flow (the lumen side, the face geometry, the plane's points and axes), the
potential snapshots at their times, and a stopped-and-resumed run keeps all of it bit for bit. (At rest
there is no systole: the window starts at 2 ms so that its maximum is not the run's first step. The WSS
accuracy of LoadEvaluator itself, Couette exact and Poiseuille converging, is tests/solver/ib/test_loads.py.)
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.case import Case
from solver.coupling.heart_run import run_heart
from solver.coupling.heart_scene import RHO_BLOOD, HeartSceneParameters
from solver.coupling.heart_snapshot import HeartSnapshot
from solver.errors import InputError

PARAMS = HeartSceneParameters(spacing_mm=3.5)
BEATS = 0.005  # 5 ms at 60 bpm
T_FROM = 0.002
T_LATE = 0.0047
#: 2 ms and 3.5 ms into the beat (the His bundle fires at 160 ms): the LA is being excited from the
#: Bachmann bundle (t = 0), the LV is still at rest
AFTER_HIS = (-158.0, -156.5)


def _observer() -> HeartSnapshot:
    return HeartSnapshot(t_from_s=T_FROM, potential_after_his_ms=AFTER_HIS)


@pytest.fixture(scope="module")
def straight():
    ob = _observer()
    # a second window over the last steps, where the flux (negative from rest) rises again
    late = HeartSnapshot(t_from_s=T_LATE, potential_after_his_ms=(), name="late")
    run = run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, observers=[ob, late])
    return run, ob, late


def test_snapshot_is_the_window_step_of_largest_aortic_flux(straight):
    run, ob, _ = straight
    s = run.series()
    win = s["t_s"] >= T_FROM
    i = int(np.nonzero(win)[0][np.argmax(s["q_av_m3_per_s"][win])])
    f = ob.fields()
    assert ob.taken and f["peak"]["time_s"] == s["t_s"][i]
    assert f["peak"]["q_av_m3_per_s"] == s["q_av_m3_per_s"][i]
    # a maximum inside the window, not the run's (from rest the flux is largest at the first step)
    assert i > 0 and s["q_av_m3_per_s"][i] < s["q_av_m3_per_s"].max()
    ao = f["aorta"]
    w = ao["wss_Pa"][ao["wall"]]
    assert ao["wall"].mean() > 0.9 and np.isfinite(w).all() and (w >= 0).all() and w.max() > 0
    assert w.max() < 5.0, "at rest, a few ms from rest: WSS far below the ~1-10 Pa of systole"
    for lf in f["leaflets"]:
        ok = np.isfinite(lf["wss_Pa"]).any(axis=1)
        assert ok.mean() > 0.9 and (lf["wss_Pa"][np.isfinite(lf["wss_Pa"])] >= 0).all()
    # the aortic pressure at the snapshot: the aorta's compliant wall, charged to the Windkessel's 80 mmHg,
    # overshoots it in the start from rest (the probe 98-104 mmHg in the first steps); the plane's and the
    # aorta wall's pressures stay below 120 mmHg, with no ventricular contraction yet
    assert np.isfinite(f["plane"]["pressure_Pa"]).all()
    assert f["plane"]["pressure_Pa"].max() < 16e3 and ao["pressure_Pa"][ao["wall"]].max() < 16e3


def test_a_new_maximum_replaces_the_snapshot(straight):
    run, _, late = straight
    s = run.series()
    win = np.nonzero(s["t_s"] >= T_LATE)[0]
    q = s["q_av_m3_per_s"][win]
    rises = 1 + int(np.sum(q[1:] > np.maximum.accumulate(q)[:-1]))
    assert rises >= 2 and late.n_snapshots == rises
    assert late.fields()["peak"]["time_s"] == s["t_s"][win[np.argmax(q)]]
    assert late.state()["obs_late_have"] == 1 and "obs_snap_have" not in late.state()


def test_potential_snapshots_at_their_times(straight):
    run, ob, _ = straight
    pot = ob.fields()["potential"]
    assert pot["his_ms"] == pytest.approx(160.0)
    assert pot["taken"].all()
    dT = run.scene.ep.params.update_interval_ms
    target = pot["his_ms"] + np.asarray(AFTER_HIS)
    assert np.all(pot["time_ms"] <= target + 1e-9) and np.all(pot["time_ms"] > target - dT - 1e-9)
    # the LV is at rest before the His stimulus; the LA is excited at the Bachmann bundle (t = 0), and
    # (1 m/s, 1.5 ms: less than a node spacing) not yet much beyond it
    assert np.ptp(pot["lv_mV"]) < 1e-6
    bachmann = run.scene.ep.bachmann_nodes
    assert (pot["la_mV"][:, bachmann] > -40.0).all()
    excited = (pot["la_mV"] > -40.0).sum(axis=1)
    assert len(bachmann) <= excited[0] <= excited[1] < 0.1 * pot["la_mV"].shape[1]
    # the nodes stored are the moving myocardium's, at the snapshot
    assert np.abs(pot["lv_nodes_m"][1] - run.scene.solid.nodes0_m).max() < 1e-3


def test_linear_shear_flow_gives_the_exact_wss_and_plane(straight):
    """u = (0, 0, G x), p = a . x set on the grid: S has the single pair S_xz = G/2, so on a face of unit
    normal n the traction is t = rho nu G (n_z e_x + n_x e_z) and WSS = |t - (t.n) n|, the same on both
    sides; the plane's pressure is rho a . X and its velocity (0, 0, G x) at its points, all exact for
    MLS and trilinear interpolation of linear fields (away from the box's walls)."""
    run, ob, _ = straight
    fl = run.scene.fluid
    box = run.scene.box
    saved = {k: fl.padded[k].copy() for k in "uvwp"}
    kept = ob.state()
    G, a = 40.0, np.array([3.0, -2.0, 5.0])
    try:
        X = {k: np.meshgrid(*(box.padded_coordinates(k, ax) for ax in range(3)), indexing="ij")
             for k in "uvwp"}
        fl.padded["u"][:] = 0.0
        fl.padded["v"][:] = 0.0
        fl.padded["w"][:] = G * X["w"][0]
        fl.padded["p"][:] = sum(a[i] * X["p"][i] for i in range(3))
        ob._peak(fl, -1, fl.time_s, 1.0)
        f = ob.fields()
    finally:
        for k in "uvwp":
            np.copyto(fl.padded[k], saved[k])
        ob.restore(kept)
    ao = f["aorta"]
    nodes, faces = ao["nodes_m"], ao["faces"]
    e1, e2 = nodes[faces[:, 1]] - nodes[faces[:, 0]], nodes[faces[:, 2]] - nodes[faces[:, 0]]
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n, axis=1)[:, None]
    t = RHO_BLOOD * fl.nu * G * np.stack([n[:, 2], np.zeros(len(n)), n[:, 0]], axis=1)
    exact = np.linalg.norm(t - np.einsum("ij,ij->i", t, n)[:, None] * n, axis=1)
    lo, hi = np.asarray(box.origin), np.asarray(box.origin) + np.asarray(box.lengths)
    X0 = nodes[faces].mean(axis=1)
    away = ((X0 - lo).min(axis=1) > 6 * box.spacing[0]) & ((hi - X0).min(axis=1) > 6 * box.spacing[0])
    assert away.mean() > 0.6  # the descending aorta runs down to the open bottom of the box
    np.testing.assert_allclose(ao["wss_Pa"][away], exact[away], rtol=1e-9, atol=1e-12)
    # the lumen side is -n (the geometry's normals point out of the blood), 3 probes cells into the lumen:
    # its pressure is that of the point 1.5 cells inside, extrapolated to the wall (exact)
    np.testing.assert_allclose(ao["pressure_Pa"][away], RHO_BLOOD * (X0[away] @ a), rtol=1e-9, atol=1e-6)
    pl = f["plane"]
    n1, n2 = pl["shape"]
    ii, jj = np.meshgrid((np.arange(n1) + 0.5), (np.arange(n2) + 0.5), indexing="ij")
    P = pl["origin_m"] + pl["spacing_m"] * (ii[..., None] * pl["e1"] + jj[..., None] * pl["e2"])
    hp = run.scene.heart.params
    assert np.allclose(P[..., 1], 1e-3 * hp.lv_axis_y_mm) and np.allclose(pl["e1"], [1.0, 0.0, 0.0])
    inner = (P[..., 2] > lo[2] + box.spacing[2]) & (P[..., 2] < hi[2] - box.spacing[2])
    inner &= (P[..., 0] > lo[0] + box.spacing[0]) & (P[..., 0] < hi[0] - box.spacing[0])
    np.testing.assert_allclose(pl["pressure_Pa"][inner], RHO_BLOOD * (P[inner] @ a), rtol=1e-9)
    np.testing.assert_allclose(pl["velocity_m_per_s"][inner][:, 2], G * P[inner][:, 0], rtol=1e-9)
    assert np.abs(pl["velocity_m_per_s"][inner][:, :2]).max() < 1e-12
    # the plane cuts the LV, LA and aorta: about a third of it is lumen
    assert 0.15 < pl["inside"].mean() < 0.6


def test_checkpoint_resume_keeps_the_snapshot_bit_identical(straight, tmp_path):
    run, ob, _ = straight
    ck = tmp_path / "ck.npz"
    first = _observer()
    run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, checkpoint_path=ck,
              stop_after_s=0.0, observers=[first])  # stops after the first chunk, with one potential taken
    assert first.taken and int(first.state()["obs_snap_vm_taken"].sum()) == 1
    again = _observer()
    run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, checkpoint_path=ck,
              observers=[again])
    a, b = ob.state(), again.state()
    assert set(a) == set(b)
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_bad_inputs():
    with pytest.raises(InputError, match="t_from_s"):
        HeartSnapshot(t_from_s=-1.0)
    with pytest.raises(InputError, match="plane_spacing_mm"):
        HeartSnapshot(plane_spacing_mm=0.01)


def test_a_checkpoint_without_the_snapshot_resumes_only_before_its_window(tmp_path):
    ck = tmp_path / "ck.npz"
    run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, checkpoint_path=ck,
              stop_after_s=0.0)  # 2.5 ms, written with no observer
    late = HeartSnapshot(t_from_s=T_FROM, potential_after_his_ms=(-157.0,))
    with pytest.raises(InputError, match="run again from the start"):
        run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, checkpoint_path=ck,
                  observers=[late])
    fresh = HeartSnapshot(t_from_s=0.003, potential_after_his_ms=(-157.0,))  # both after 2.5 ms
    run = run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025, checkpoint_path=ck,
                    observers=[fresh])
    assert fresh.taken and fresh.fields()["peak"]["time_s"] >= 0.003
    assert fresh.fields()["potential"]["taken"].all() and run.scene.fluid.time_s == pytest.approx(BEATS)


def test_the_observer_only_reads(straight):
    """The same run without the observer is the same bit for bit (records and myocardium)."""
    run, ob, late = straight
    bare = run_heart(Case(severity="normal"), beats=BEATS, params=PARAMS, chunk_s=0.0025)
    a, b = run.series(), bare.series()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(run.scene.solid.x, bare.scene.solid.x)
