"""Left-heart EP (HeartEP): Bachmann then His stimuli, LV activation in about 100 ms (paper),
from the endocardium out, Nash–Panfilov tension that rises and relaxes, exact checkpoint resume.

One beat on the 4 mm left heart (3276 LV nodes, 330 LA nodes) is shared by the tests. Measured
with the defaults (docs in solver/electrophysiology/heart.py): LA activated 0.7–86 ms, LV first at
160.7 ms, LV total activation 88 ms at 4 mm (95 at 3 mm, 98 at 2 mm), mean LAT after His 33 ms on
the endocardium and 55 ms on the epicardium, peak T_a about 41 kPa.
"""

from __future__ import annotations

import numpy as np
import pytest

from solver.electrophysiology import HeartEP, HeartEPParameters
from solver.errors import InputError
from solver.geometry.left_heart import left_heart
from solver.structure.solid import TetSolid

SPACING_MM = 4.0
T_END_MS = 900.0  # LV repolarised at ~550 ms; tension relaxes by ~900 ms (next beat at 1000 ms)


@pytest.fixture(scope="module")
def heart():
    return left_heart(spacing_mm=SPACING_MM)


@pytest.fixture(scope="module")
def beat(heart):
    """One beat in 10 ms chunks, recording tensions and finiteness."""
    ep = HeartEP(heart)
    times, ta_lv, ta_la, finite = [], [], [], True
    t = 0.0
    while t < T_END_MS:
        t += 10.0
        ep.advance_to(t)
        Ta = ep.tension_kPa()
        times.append(ep.time_ms)
        ta_lv.append(Ta["lv"].copy())
        ta_la.append(Ta["la"].copy())
        V = ep.potentials_mV()
        finite &= bool(np.isfinite(V["lv"]).all() and np.isfinite(V["la"]).all()
                       and np.isfinite(Ta["lv"]).all() and np.isfinite(Ta["la"]).all())
    return ep, np.array(times), np.array(ta_lv), np.array(ta_la), finite


def test_atrium_activates_first_then_ventricle_after_the_av_delay(beat):
    ep, *_ = beat
    s = ep.activation_summary()
    av = ep.params.av_delay_ms
    assert s["la_activated_fraction"] == 1.0 and s["lv_activated_fraction"] == 1.0
    assert s["la_first_ms"] < 2.0, "the Bachmann-bundle stimulus starts the beat"
    assert av <= s["lv_first_ms"] < av + 3.0, "the LV starts at the His stimulus, after the AV delay"
    assert s["la_last_ms"] < av, "the atrium is fully activated before the ventricle starts"
    lat = ep.activation_times()
    # His-bundle nodes are the first LV nodes to activate
    assert np.nanmin(lat["lv"][ep.his_nodes]) == pytest.approx(s["lv_first_ms"])


def test_lv_total_activation_about_100_ms(beat):
    ep, *_ = beat
    total = ep.activation_summary()["lv_total_activation_ms"]
    # measured 88.2 ms at 4 mm (95.4 at 3 mm, 97.6 at 2 mm); the paper: "after about 100 ms"
    assert 70.0 < total < 130.0, f"LV total activation {total:.1f} ms"


def test_activation_spreads_from_endocardium_to_epicardium(beat, heart):
    ep, *_ = beat
    lat = ep.activation_times()["lv"]
    t = heart.myocardium.node_fields["transmural"]
    endo, epi = float(np.mean(lat[t == 0.0])), float(np.mean(lat[t == 1.0]))
    assert endo + 10.0 < epi, f"mean LAT endo {endo:.1f} ms, epi {epi:.1f} ms"
    assert t[int(np.nanargmax(lat))] == 1.0, "the last node to activate is epicardial"
    assert ep.purkinje_cells.any() and not ep.purkinje_cells.all()


def test_tension_rises_after_activation_and_relaxes(beat, heart):
    ep, times, ta_lv, ta_la, finite = beat
    assert finite, "NaN or Inf in the potentials or tensions"
    assert ta_lv.shape[1] == heart.myocardium.cells.shape[0]
    assert ta_la.shape[1] == heart.la_wall.cells.shape[0]
    assert TetSolid.from_mesh(heart.myocardium).n_tets == ta_lv.shape[1], "T_a per TetSolid tet"
    av = ep.params.av_delay_ms
    before = times <= av
    assert np.abs(ta_lv[before]).max() < 1e-9, "no LV tension before the His stimulus"
    assert ta_la[times == 10.0].max() > 0.0, "the atrium contracts first"
    for name, ta, start in (("lv", ta_lv, av), ("la", ta_la, 0.0)):
        mean = ta.mean(axis=1)
        k = int(np.argmax(mean))
        assert 20.0 < mean[k] < 47.9, f"{name}: peak mean T_a {mean[k]:.1f} kPa"
        assert start + 50.0 < times[k] < start + 450.0, f"{name}: peak at {times[k]} ms"
        assert ta.max() < ep.params.lv_tension.k_Ta_kPa
        assert mean[-1] < 0.1 * mean[k], f"{name}: T_a relaxes ({mean[-1]:.2f} of {mean[k]:.1f} kPa)"
        assert np.all(np.diff(mean[k + 30:]) <= 1e-12), f"{name}: monotone relaxation after the peak"
    # each LV element at 200 ms: below 1 kPa until its nodes activate (measured 0.63 kPa, the
    # electrotonic foot ahead of the front), above it 10 ms after (measured >= 2.8 kPa)
    lat = ep.activation_times()["lv"][heart.myocardium.cells].min(axis=1)
    i = int(np.searchsorted(times, 200.0))
    assert (lat > times[i]).sum() > 1000 and (lat < times[i] - 10.0).sum() > 1000
    assert np.all(ta_lv[i][lat > times[i]] < 1.0), "tension only where activated"
    assert np.all(ta_lv[i][lat < times[i] - 10.0] > 1.0)


def test_checkpoint_restore_continues_exactly(heart, tmp_path):
    """Stop at 150.3 ms, save to .npz, restore into a fresh HeartEP and continue (the His stimulus at
    160 ms falls after the cut) in other chunks: equal, bit for bit, to one uninterrupted run."""
    ref = HeartEP(heart)
    ref.advance_to(200.0)
    first = HeartEP(heart)
    first.advance_to(150.3)
    np.savez(tmp_path / "ep.npz", **{k.replace("/", "."): v for k, v in first.state.items()})
    loaded = dict(np.load(tmp_path / "ep.npz"))
    resumed = HeartEP(heart)
    resumed.restore({k.replace(".", "/"): v for k, v in loaded.items()})
    assert resumed.time_ms == pytest.approx(150.25)
    for _ in range(7):
        resumed.step(0.13)              # smaller than a block: the state advances block by block
    resumed.advance_to(200.0)
    a, b = ref.state, resumed.state
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert np.isfinite(b["lv/lat"]).any(), "the check spans the LV activation"


@pytest.mark.parametrize("kwargs, name", [
    ({"av_delay_ms": -1.0}, "av_delay_ms"),
    ({"heart_rate_bpm": 400.0}, "av_delay_ms"),
    ({"lv_ionic_model": "nope"}, "lv_ionic_model"),
    ({"la_d_longitudinal_mm2_per_ms": 0.0}, "la_d_longitudinal_mm2_per_ms"),
    ({"purkinje_depth": 1.5}, "purkinje_depth"),
    ({"purkinje_factor": 0.5}, "purkinje_factor"),
    ({"his_s": 1.2}, "his_s"),
    ({"update_interval_ms": 0.07}, "update_interval_ms"),
    ({"lv_dt_ms": float("nan")}, "lv_dt_ms"),
    ({"lv_tension": 3.0}, "lv_tension"),
])
def test_bad_parameters_name_the_field(kwargs, name):
    with pytest.raises(InputError) as e:
        HeartEPParameters(**kwargs)
    assert e.value.field == name


def test_bad_heart_state_and_steps_name_the_field(heart):
    with pytest.raises(InputError) as e:
        HeartEP(object())  # type: ignore[arg-type]
    assert e.value.field == "heart"
    ep = HeartEP(heart)
    with pytest.raises(InputError) as e:
        ep.step(-1.0)
    assert e.value.field == "dt_ms"
    state = ep.state
    state["lv/V"] = state["lv/V"][:-1]
    with pytest.raises(InputError) as e:
        ep.restore(state)
    assert e.value.field == "lv/V"
    state = ep.state
    del state["la/Ta"]
    with pytest.raises(InputError) as e:
        ep.restore(state)
    assert e.value.field == "la/Ta"


def test_reset_tracking_gives_per_beat_maps(heart):
    ep = HeartEP(heart, HeartEPParameters(heart_rate_bpm=150.0, av_delay_ms=120.0))
    ep.advance_to(399.0)   # beat 1 from 0 ms, the atrium at rest again before beat 2 (400 ms)
    assert np.isfinite(ep.activation_times()["la"]).all()
    ep.reset_tracking()
    assert np.isnan(ep.activation_times()["la"]).all()
    ep.advance_to(430.0)
    la = ep.activation_times()["la"]
    assert 400.0 <= np.nanmin(la) < 402.0, "the second beat's Bachmann stimulus at 400 ms"
