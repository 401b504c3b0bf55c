"""Box geometry, staggered coordinates and boundary validation."""

from __future__ import annotations

import numpy as np
import pytest

from solver.errors import InputError
from solver.grid import Box, Inflow, Open, Periodic, Wall


def test_staggered_coordinates_follow_the_storage_convention():
    box = Box((4, 2, 5), (2.0, 1.0, 5.0), origin=(1.0, 0.0, -1.0))
    x, y, z = box.coordinates("u")
    assert np.allclose(x, 1.0 + 0.5 * np.arange(5)) and np.allclose(y, [0.25, 0.75])
    assert np.allclose(z, -0.5 + np.arange(5))
    assert box.coordinates("v")[1].size == 3 and box.coordinates("w")[2].size == 6
    assert np.allclose(box.padded_coordinates("p", 0), 1.0 + 0.5 * (np.arange(6) - 0.5))
    assert np.allclose(box.padded_coordinates("u", 0), 1.0 + 0.5 * np.arange(6))
    pts = box.cell_centre_points()
    assert pts.shape == (4, 2, 5, 3)
    assert np.allclose(pts[3, 1, 0], [1.0 + 0.5 * 3.5, 0.75, -0.5])


def test_pressure_kinds():
    box = Box((4, 4, 4), (1, 1, 1), {"x": Periodic(), "y+": Open(), "z-": Inflow(normal_velocity=1.0),
                                      "z+": Open()})
    assert [box.pressure_kind(a) for a in range(3)] == ["P", "ND", "ND"]
    assert Box((4, 4, 4), (1, 1, 1), {"x-": Open()}).pressure_kind(0) == "DN"
    assert box.has_open_face


@pytest.mark.parametrize("kwargs", [
    dict(cells=(4, 4), lengths=(1, 1, 1)),
    dict(cells=(4, 0, 4), lengths=(1, 1, 1)),
    dict(cells=(4, 4, 4), lengths=(1, -1, 1)),
    dict(cells=(4, 4, 4), lengths=(1, 1, 1), boundaries={"x-": Periodic()}),
    dict(cells=(4, 4, 4), lengths=(1, 1, 1), boundaries={"q+": Wall()}),
    dict(cells=(1, 4, 4), lengths=(1, 1, 1)),
])
def test_invalid_boxes_are_input_errors(kwargs):
    with pytest.raises(InputError):
        Box(**kwargs)


def test_wall_needs_three_finite_components():
    with pytest.raises(InputError):
        Wall(velocity=(1.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(InputError):
        Wall(velocity=(float("nan"), 0.0, 0.0))
    assert Inflow(normal_velocity=2.0, tangential=(3.0, 4.0)).components(1) == (3.0, 2.0, 4.0)
