"""``benchmarks/heart_lumen_profile.py``: what a plane's velocity says of the lumen, on analytic fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.heart_lumen_profile import plane_profile
from solver.grid import Box

L, N = 0.04, 80  # a 40 mm box of 0.5 mm cells
R = 0.010        # the lumen's radius


def _fields(profile) -> tuple[Box, dict[str, np.ndarray]]:
    """Axial (z) velocity ``profile(r)`` about the box's vertical centre line, as padded staggered fields."""
    box = Box((N, N, N), (L, L, L))
    x = box.padded_coordinates("w", 0)
    y = box.padded_coordinates("w", 1)
    r = np.hypot(x[:, None] - 0.5 * L, y[None, :] - 0.5 * L)
    w = np.broadcast_to(profile(r)[:, :, None], box.padded_shape).copy()
    zero = np.zeros(box.padded_shape)
    return box, {"u": zero, "v": zero, "w": w}


def _profile(box, fields, centre=(0.5 * L, 0.5 * L, 0.5 * L)):
    return plane_profile(box, fields, np.array(centre), np.array([0.0, 0.0, 1.0]), R)


def test_a_plug_gives_its_radius_and_poiseuille_the_radius_over_root_two():
    box, plug = _fields(lambda r: np.where(r < 0.6 * R, 2.0, 0.0))
    p = _profile(box, plug)
    # the plug's edge is smeared over one cell by the interpolation, half a cell either side
    assert p["plug_radius_mm"] == pytest.approx(6.0, abs=0.15)
    assert p["w_core_m_per_s"] == pytest.approx(2.0, rel=1e-3)
    assert p["flux_mL_per_s"] == pytest.approx(1e6 * 2.0 * math.pi * (0.6 * R) ** 2, rel=0.03)
    assert p["deficit_cells"] == pytest.approx((10.0 - 6.0) / 0.5, abs=0.3)
    assert p["half_peak_area_cm2"] == pytest.approx(math.pi * 0.6 ** 2, rel=0.05)

    box, pois = _fields(lambda r: np.where(r < R, 1.0 - (r / R) ** 2, 0.0))
    q = _profile(box, pois)
    # Q = pi R^2 w_max / 2: the plug at the core velocity has R / sqrt 2, and Q / w_max is half the lumen
    assert q["plug_radius_mm"] == pytest.approx(10.0 / math.sqrt(2.0), rel=0.02)
    assert q["q_over_wmax_cm2"] == pytest.approx(0.5 * math.pi, rel=0.02)
    assert q["half_peak_area_cm2"] == pytest.approx(0.5 * math.pi, rel=0.03)  # r < R / sqrt 2


def test_an_off_axis_jet_keeps_its_half_peak_area_while_the_azimuthal_mean_misses_its_core():
    box, jet = _fields(lambda r: np.where(r < 0.3 * R, 3.0, 0.0))
    off = (0.5 * L + 0.5 * R, 0.5 * L, 0.5 * L)  # the plane centred 5 mm off the jet's axis
    p = _profile(box, jet, off)
    assert p["w_max_m_per_s"] == pytest.approx(3.0, rel=1e-3)
    assert p["half_peak_area_cm2"] == pytest.approx(math.pi * 0.3 ** 2, rel=0.08)
    assert p["w_core_m_per_s"] < 0.5 * 3.0  # no ring about the plane's centre runs at the jet's speed
