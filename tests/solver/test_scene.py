import pytest

from solver.errors import InputError
from solver.scene import plan


def test_tpd_and_jet_velocity_are_planned_at_0d():
    p = plan(["tpd", "jet_velocity"])
    assert p.fidelity == "0d"
    assert "cheapest" in p.reason


def test_unknown_output_is_refused_with_the_known_ones():
    with pytest.raises(InputError, match="unknown output"):
        plan(["tpd", "colour"])


def test_output_no_available_level_produces_is_refused():
    with pytest.raises(InputError) as e:
        plan(["activation_map"])
    assert e.value.field == "outputs"


def test_accuracy_target_without_measurement_is_refused():
    with pytest.raises(InputError) as e:
        plan(["jet_velocity"], {"jet_velocity": 1e-9})
    assert e.value.field == "accuracy"


# --- 3D levels (solver/coupling/valve_level.py) -------------------------------------------------
def _errors(level: str) -> dict[str, float]:
    from solver.fidelity import measured

    return measured().get("levels", {}).get(level, {}).get("relative_error", {})


def _levels_producing(output: str) -> list[str]:
    from solver.fidelity import REGISTRY

    return [lv.name for lv in sorted(REGISTRY.values(), key=lambda lv: lv.cost_rank)
            if lv.available and output in lv.outputs]


def test_leaflet_wss_is_planned_at_the_cheapest_3d_level():
    p = plan(["wss_leaflets"])
    assert p.fidelity.startswith("3d-") and p.fidelity == _levels_producing("wss_leaflets")[0]
    assert "cheapest" in p.reason
    # a mixed request needs the level that produces all of it
    assert plan(["tpd", "jet_velocity", "wss_leaflets"]).fidelity == p.fidelity


def test_the_0d_level_produces_no_wss_and_aortic_wss_plans_at_3d():
    assert "0d" not in _levels_producing("wss_leaflets")
    assert "0d" not in _levels_producing("wss_aorta")
    assert plan(["wss_aorta"]).fidelity.startswith("3d-")


def test_unreachable_accuracy_names_the_best_measured_level():
    capable = [n for n in _levels_producing("jet_velocity") if "jet_velocity" in _errors(n)]
    if not capable:
        pytest.skip("no measured jet velocity error (run make validate)")
    best_level = min(capable, key=lambda n: _errors(n)["jet_velocity"])
    best = _errors(best_level)["jet_velocity"]
    with pytest.raises(InputError) as e:
        plan(["jet_velocity"], {"jet_velocity": best / 2})
    assert e.value.field == "accuracy"
    assert f"{best:.3g}" in str(e.value) and best_level in str(e.value)
    # at the best measured error itself the target is met, by the cheapest level that meets it
    ok = plan(["jet_velocity"], {"jet_velocity": best})
    assert _errors(ok.fidelity)["jet_velocity"] <= best
    assert ok.expected_relative_error["jet_velocity"] == _errors(ok.fidelity)["jet_velocity"]


def test_a_target_between_the_3d_levels_picks_the_one_that_meets_it():
    levels = [n for n in _levels_producing("wss_leaflets") if _errors(n)]
    if len(levels) < 2:
        pytest.skip("fewer than two measured 3D levels")
    for out in ("jet_velocity", "tpd", "wss_leaflets"):
        errs = {n: _errors(n)[out] for n in levels if out in _errors(n)}
        if len(set(errs.values())) < 2:
            continue
        lo, hi = sorted(set(errs.values()))[:2]
        target = 0.5 * (lo + hi)
        if target >= 10:  # beyond what a request may ask (a relative error in (0, 10))
            continue
        outputs = sorted({"wss_leaflets", out})
        p = plan(outputs, {out: target})
        meeting = [n for n in levels if errs.get(n, float("inf")) <= target]
        assert p.fidelity == meeting[0], (out, errs, p)


def test_what_only_the_coupled_heart_gives_is_planned_at_its_cheaper_grid():
    # the transmembrane potential and the velocity on the symmetry plane come from the heart levels only
    for out in ("transmembrane_potential", "velocity_field"):
        assert _levels_producing(out)[0] == "3d-coarse"
        assert plan([out]).fidelity == "3d-coarse"
    # with the Wiggers diagram as well, still the heart; the Wiggers diagram alone stays at 0d
    assert plan(["wiggers", "transmembrane_potential"]).fidelity == "3d-coarse"
    assert plan(["wiggers"]).fidelity == "0d"
