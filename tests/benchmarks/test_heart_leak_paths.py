"""``benchmarks/heart_leak_paths.py``: the fluxes between labelled regions on a small grid."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.heart_leak_paths import label_fluxes


def test_flux_between_labels_is_net_and_counts_only_the_faces_between_them():
    labels = np.zeros((4, 2, 3), dtype=int)
    labels[2:] = 1          # x >= 2: region 1
    labels[:, :, 2] = 2     # the top layer: region 2
    u = np.ones((3, 2, 3))  # +x everywhere: 1 -> 2 m/s faces
    v = np.zeros((4, 1, 3))
    w = np.zeros((4, 2, 2))
    w[:2] = -0.5            # region 2 down into region 0 over x < 2
    F = label_fluxes((u, v, w), labels, 1e-4, 3)
    # 0 -> 1 through the 2 x 2 faces at x = 2 below the top layer; 2 -> 2 across x is no exchange
    assert F[0, 1] == pytest.approx(4 * 1e-4) and F[1, 0] == pytest.approx(-4 * 1e-4)
    # w < 0 on the faces between layer 1 (region 0) and layer 2 (region 2) over x < 2: 4 faces
    assert F[2, 0] == pytest.approx(4 * 0.5e-4)
    assert F[1, 2] == pytest.approx(0.0) and np.allclose(F, -F.T)


def test_variants_reach_the_anatomy():
    from benchmarks.heart_force_velocity import scene_with
    from solver.coupling.heart_level import scene_parameters
    from solver.errors import InputError

    p = scene_with({"geometry.arch_radius_mm": 22.0, "tissue_drag": 0.4}, 2.5)
    assert p.geometry.arch_radius_mm == 22.0 and p.tissue_drag == 0.4
    assert p.aortic_hydraulic_offset_cells == scene_parameters(2.5).aortic_hydraulic_offset_cells > 0
    with pytest.raises(InputError):
        scene_with({"geometry.arch_radius_mm": 30.0}, 2.5)  # the arch would leave the box
