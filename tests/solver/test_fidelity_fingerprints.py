"""Each level's model fingerprint is part of its results' content address (solver.fidelity)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from solver import __version__, fidelity
from solver.case import Case

PRODUCTION = [name for name, level in fidelity.REGISTRY.items() if not level.runner.startswith("tests.")]


def test_the_stored_fingerprints_are_the_current_defaults():
    stored = json.loads(fidelity.FINGERPRINT_FILE.read_text())["fingerprints"]
    computed = {name: fidelity.compute_fingerprint(fidelity.get(name)) for name in PRODUCTION}
    assert stored == computed, (
        "a level's model defaults changed: run `python -m solver.fidelity --write-fingerprints` and commit "
        "solver/data/model_fingerprints.json (results computed under the old defaults get a new address)")


def test_every_level_has_its_own_fingerprint_and_the_defaults_are_the_ones_it_runs():
    prints = [fidelity.compute_fingerprint(fidelity.get(n)) for n in PRODUCTION]
    assert len(set(prints)) == len(prints)
    from solver.coupling.heart_level import HYDRAULIC_OFFSET_MM, model_defaults
    from solver.coupling.heart_scene import HeartSceneParameters

    doc = model_defaults("3d-coarse")
    assert doc["scene"]["lv_k_ta_kPa"] == HeartSceneParameters().lv_k_ta_kPa
    for name in ("3d-coarse", "3d-medium"):  # the same built anatomy at both levels
        scene = model_defaults(name)["scene"]
        assert math.isclose(scene["aortic_hydraulic_offset_cells"] * scene["spacing_mm"], HYDRAULIC_OFFSET_MM)
    assert doc["scene"]["spacing_mm"] == 2.5 and model_defaults("3d-medium")["scene"]["spacing_mm"] == 2.0
    assert doc["scene"]["geometry"]["aortic_diameter_mm"] == 20.0  # the anatomy is in it


def test_a_fingerprint_is_the_same_in_a_fresh_process():
    out = subprocess.run([sys.executable, "-c", "from solver import fidelity; "
                          "print(fidelity.compute_fingerprint(fidelity.get('3d-coarse')))"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == fidelity.compute_fingerprint(fidelity.get("3d-coarse"))


def test_the_address_includes_the_fingerprint():
    case = Case(severity="moderate")
    a = fidelity.address(case, "0d", __version__)
    assert a == case.content_hash("0d", __version__, fidelity.get("0d").model_fingerprint())
    assert a != case.content_hash("0d", __version__) != case.content_hash("0d", __version__, "0" * 16)
    assert fidelity.address(Case(blocked_fraction=0.55), "0d", __version__) == a  # canonical case


def test_model_defaults_must_be_plain_data():
    with pytest.raises(TypeError, match="plain data"):
        fidelity._jsonable(object())
    assert fidelity._jsonable(__import__("numpy").arange(3.0)) == [0.0, 1.0, 2.0]


def test_a_neutral_anatomy_parameter_leaves_the_address_and_any_other_value_changes_it():
    from dataclasses import replace

    from solver.coupling.heart_level import NEUTRAL_GEOMETRY, scene_defaults, scene_parameters

    p = scene_parameters(2.5)
    for name, neutral in NEUTRAL_GEOMETRY.items():
        assert getattr(p.geometry, name) == neutral  # the defaults build the earlier anatomy
        assert name not in scene_defaults(p)["geometry"]
        other = replace(p, geometry=replace(p.geometry, **{name: neutral + 1.0}))
        assert scene_defaults(other)["geometry"][name] == neutral + 1.0
