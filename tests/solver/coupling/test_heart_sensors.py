"""Sensors of the coupled left-heart run (``solver.coupling.heart_sensors``) against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.coupling.heart_sensors import DiscFlux, PointProbes, centred_speed_squared, region_mask
from solver.errors import InputError
from solver.fluid import FluidParameters, FluidSolver, TimeStepping
from solver.geometry.winding import close_loops, winding_number
from solver.grid import Box
from solver.structure.mesh import icosphere

RHO = 1060.0


def fluid(n: int = 16, length: float = 0.04) -> FluidSolver:
    box = Box((n, n, n), (length, length, length))
    return FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=1e-5, density_kg_per_m3=RHO),
                       TimeStepping(viscous="explicit"), planner_effort="FFTW_ESTIMATE", threads=1)


def set_linear(fl: FluidSolver, grad: np.ndarray, const: np.ndarray) -> None:
    """u_c(x) = const_c + grad[c] . x on every padded location of each component (and p = const[0] +
    grad[0] . x as the kinematic pressure)."""
    box = fl.box
    for c, name in enumerate("uvwp"):
        X = np.meshgrid(*(box.padded_coordinates(name, a) for a in range(3)), indexing="ij")
        k = c if c < 3 else 0
        val = const[k] + sum(grad[k, a] * X[a] for a in range(3))
        fl.padded[name][...] = val


def test_linear_fields_are_sampled_exactly():
    fl = fluid()
    grad = np.array([[3.0, -1.0, 2.0], [0.5, 4.0, -2.0], [1.0, 1.0, 1.0]])
    const = np.array([0.2, -0.1, 0.3])
    set_linear(fl, grad, const)
    pts = np.array([[0.011, 0.02, 0.017], [0.03, 0.0123, 0.025]])
    probes = PointProbes(fl.box, pts, RHO)
    expect = RHO * (const[0] + pts @ grad[0])
    assert np.allclose(probes.pressures(fl), expect, rtol=1e-12, atol=1e-12)
    # the flux of a linear field through a disc is U(centre) . n A exactly (the linear part integrates out)
    centre, normal, r = np.array([0.02, 0.019, 0.021]), np.array([1.0, 2.0, -0.5]), 0.007
    d = DiscFlux(fl.box, centre, normal, r)
    n = normal / np.linalg.norm(normal)
    u_c = const + grad @ centre
    assert abs(d.area_m2 - math.pi * r * r) < 1e-15
    assert d.flux(fl) == pytest.approx(float(u_c @ n) * math.pi * r * r, rel=1e-10)
    assert d.mean_velocity(fl) == pytest.approx(float(u_c @ n), rel=1e-10)


def test_disc_flux_of_a_poiseuille_profile_converges_at_second_order():
    errs = []
    for n in (12, 24):
        fl = fluid(n)
        box = fl.box
        R, c = 0.015, np.array([0.02, 0.02, 0.02])
        X = np.meshgrid(*(box.padded_coordinates("w", a) for a in range(3)), indexing="ij")
        rr = (X[0] - c[0]) ** 2 + (X[1] - c[1]) ** 2
        fl.padded["w"][...] = np.cos(math.pi * np.sqrt(rr) / (2 * R)) ** 2 * (rr < 4 * R * R)
        d = DiscFlux(box, c, np.array([0.0, 0.0, 1.0]), 0.8 * R)
        # exact: int_0^a cos^2(pi r / 2R) 2 pi r dr
        a = 0.8 * R
        rs = np.linspace(0.0, a, 20001)
        exact = np.trapezoid(np.cos(math.pi * rs / (2 * R)) ** 2 * 2 * math.pi * rs, rs)
        errs.append(abs(d.flux(fl) - exact) / exact)
    order = math.log2(errs[0] / errs[1])
    assert errs[1] < 5e-3 and order > 1.6, (errs, order)


def test_region_mask_of_a_sphere_and_an_open_tube():
    box = Box((32, 32, 32), (0.04, 0.04, 0.04))
    s = icosphere(4, radius=0.012, centre=(0.02, 0.02, 0.02))
    mask = region_mask(box, s.nodes, s.faces)
    vol = mask.sum() * box.cell_volume
    assert vol == pytest.approx(4.0 / 3.0 * math.pi * 0.012 ** 3, rel=0.05)
    # the same with the faces reversed (inward orientation) and with a cap cut off (closed by a fan)
    assert (region_mask(box, s.nodes, s.faces[:, ::-1]) == mask).all()
    keep = s.nodes[s.faces].mean(axis=1)[:, 2] < 0.029
    x, f = close_loops(s.nodes, s.faces[keep])
    assert len(f) > keep.sum()
    w = winding_number(np.array([[0.02, 0.02, 0.02], [0.02, 0.02, 0.035], [0.001, 0.001, 0.001]]), x, f)
    assert np.allclose(np.abs(w), [1.0, 0.0, 0.0], atol=1e-9)


def test_centred_speed_and_bad_inputs():
    fl = fluid(8)
    set_linear(fl, np.zeros((3, 3)), np.array([1.0, 2.0, 2.0]))
    out = np.empty(fl.box.cells)
    work = np.empty(fl.box.cells)
    assert np.allclose(centred_speed_squared(fl, out, work), 9.0)
    with pytest.raises(InputError, match="inside the box"):
        PointProbes(fl.box, np.array([[1.0, 0.0, 0.0]]), RHO)
    with pytest.raises(InputError, match="radius_m"):
        DiscFlux(fl.box, np.array([0.02, 0.02, 0.02]), np.array([0.0, 0.0, 1.0]), 0.0)
