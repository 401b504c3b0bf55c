"""Numba kernels of the spring network: energy and forces, stability bound, sub-cycled integrator.

Every kernel is a pure function of arrays and scalars (serial: the edge and hinge loops scatter
into the nodes; on a 10k-node icosphere one force evaluation takes ~1.3 ms, forces and tangent in one
pass ~1.9 ms, on one core).

Energies (per edge e with rest length l0, per hinge h, and a global volume term)::

    eps_e = (l^2 - l0^2) / (2 l0^2)                      (Green strain along the edge)
    W_e   = c_e / 2 (exp(a_e eps_e^2) - 1)              (Fung; c_e in J, a_e >= 0 dimensionless)
    W_h   = kb_h (1 - cos(theta_h - theta0_h))           (Kantor & Nelson 1987 dihedral bending)
    W_V   = kV (V - V0)^2 / (2 V0)                       (Fedosov et al. 2010 global volume term)

``a_e = 0`` is the linear (Hookean in Green strain) limit ``W_e = c_e a_e eps^2 / 2`` handled as
``W_e = k_e l0^2 eps^2 / 2`` with ``c_e`` then read as ``k_e l0^2``: see :func:`edge_energy`.
Forces are the exact negative gradients (tested against central finite differences).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from solver.structure.linear import apply_lu


@njit(cache=True, inline="always")
def edge_energy(eps, c, a):
    """W(eps), dW/deps and d^2W/deps^2 for one edge: Fung if a > 0, else c eps^2 / 2 (c = k l0^2).

    ``exp(a eps^2) - 1`` by its series below ``a eps^2 = 1e-3`` (the terms left out are below 2e-18 of
    it) and ``expm1`` above: no cancellation in the energy of small strains, and cheaper than exp."""
    if a > 0.0:
        u = a * eps * eps
        if u < 1e-3:
            em1 = u * (1.0 + u * (0.5 + u * (1.0 / 6.0 + u * (1.0 / 24.0 + u * (1.0 / 120.0)))))
        else:
            em1 = math.expm1(u)
        ex = 1.0 + em1
        return 0.5 * c * em1, c * a * eps * ex, c * a * ex * (1.0 + 2.0 * u)
    return 0.5 * c * eps * eps, c * eps, c


@njit(cache=True, inline="always")
def surface_volume(x, faces):
    """Volume enclosed by the closed triangle surface (x, faces): the sum of the signed tetrahedra
    ``x_p . (x_q x x_r) / 6`` (positive for outward-oriented faces)."""
    vol = 0.0
    for t in range(faces.shape[0]):
        p, q, r = faces[t, 0], faces[t, 1], faces[t, 2]
        vol += (x[p, 0] * (x[q, 1] * x[r, 2] - x[q, 2] * x[r, 1])
                + x[p, 1] * (x[q, 2] * x[r, 0] - x[q, 0] * x[r, 2])
                + x[p, 2] * (x[q, 0] * x[r, 1] - x[q, 1] * x[r, 0])) / 6.0
    return vol


@njit(cache=True)
def network_forces(x, edges, l0, c, a, hinges, theta0, kb, faces, kv, v0, f):
    """Fill ``f`` (N, 3) with the internal forces -dE/dx at positions ``x``; return E (J).

    ``hinges`` (H, 4) in Bridson order (x1, x2 opposite nodes; x3 -> x4 the shared edge);
    ``theta`` is the signed dihedral angle, ``atan2((n1 x n2) . e, n1 . n2)``. ``faces`` is used
    only when ``kv > 0`` (closed surface, volume term). :func:`elastic_state` without the tangent.
    """
    e2, e1, e3 = np.empty((0, 2)), np.empty(0), np.empty((0, 4, 3))
    energy, _kvc = elastic_state(x, edges, l0, c, a, hinges, np.cos(theta0), np.sin(theta0), kb, faces, kv,
                                 v0, f, e2, e2, e3, e1, e2, e2)
    return energy


@njit(cache=True)
def elastic_state(x, edges, l0, c, a, hinges, cos0, sin0, kb, faces, kv, v0, f, ek, ed, hg, hk, gv, diag):
    """One pass over the edges, hinges (and faces): the forces ``f`` = -dE/dx at ``x`` and, unless
    ``diag`` is empty, the coefficients of the tangent stiffness (``ek, ed, hg, hk, gv, diag``, as
    :func:`tangent_stiffness`); with an empty ``diag`` (forces only) the coefficient arrays are not
    touched and may be empty too (the choice is by shape, not by a flag, so that one compiled version
    serves both). ``cos0``, ``sin0`` are cos and sin of the rest angles ``theta0`` (``cos(theta -
    theta0)`` and ``sin(theta - theta0)`` then follow from those of theta without an atan2). Returns
    ``(E, kV / V0)`` (the second 0 without the tangent or the volume term).
    """
    n = x.shape[0]
    tangent = diag.shape[0] > 0
    for i in range(n):
        f[i, 0] = 0.0
        f[i, 1] = 0.0
        f[i, 2] = 0.0
        if tangent:
            for k in range(6):
                diag[i, k] = 0.0
    energy = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        dz = x[i, 2] - x[j, 2]
        r2 = dx * dx + dy * dy + dz * dz
        r0 = l0[e] * l0[e]
        ir0 = 1.0 / r0
        eps = 0.5 * (r2 - r0) * ir0
        w, dw, d2w = edge_energy(eps, c[e], a[e])
        energy += w
        s = -dw * ir0
        f[i, 0] += s * dx
        f[i, 1] += s * dy
        f[i, 2] += s * dz
        f[j, 0] -= s * dx
        f[j, 1] -= s * dy
        f[j, 2] -= s * dz
        if tangent:
            k0 = max(-s, 0.0)  # max(W', 0) / l0^2
            k1 = d2w * ir0 * ir0
            ek[e, 0] = k0
            ek[e, 1] = k1
            ed[e, 0] = dx
            ed[e, 1] = dy
            ed[e, 2] = dz
            _add_block(diag, i, j, k0, k1, dx, dy, dz)
    g = hg if tangent else np.empty((1, 4, 3))
    for h in range(hinges.shape[0]):
        kh = kb[h]
        if kh == 0.0:
            if tangent:
                hk[h] = 0.0
            continue
        gh = h if tangent else 0
        sin_t, cos_t = _dihedral(x, hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3], g, gh)
        cos_d = cos_t * cos0[h] + sin_t * sin0[h]  # cos(theta - theta0)
        sin_d = sin_t * cos0[h] - cos_t * sin0[h]
        # 1 - cos d as sin^2 d / (1 + cos d) where that has no cancellation (d near 0: accurate to the
        # relative round-off of sin d, where 1 - cos d loses all digits below 1e-16)
        energy += kh * (sin_d * sin_d / (1.0 + cos_d) if cos_d > 0.0 else 1.0 - cos_d)
        s = -kh * sin_d
        coef = kh * max(cos_d, 0.0)
        if tangent:
            hk[h] = coef
        for m in range(4):
            node = hinges[h, m]
            g0, g1, g2 = g[gh, m, 0], g[gh, m, 1], g[gh, m, 2]
            f[node, 0] += s * g0
            f[node, 1] += s * g1
            f[node, 2] += s * g2
            if tangent:
                _add_block(diag, node, -1, 0.0, coef, g0, g1, g2)
    if kv <= 0.0:
        return energy, 0.0
    vol = surface_volume(x, faces)
    energy += 0.5 * kv * (vol - v0) ** 2 / v0
    s = -kv * (vol - v0) / v0 / 6.0
    if tangent:
        for i in range(n):
            for k in range(3):
                gv[i, k] = 0.0
    for t in range(faces.shape[0]):
        for m in range(3):
            p = faces[t, m]
            q = faces[t, (m + 1) % 3]
            r = faces[t, (m + 2) % 3]
            c0 = x[q, 1] * x[r, 2] - x[q, 2] * x[r, 1]
            c1 = x[q, 2] * x[r, 0] - x[q, 0] * x[r, 2]
            c2 = x[q, 0] * x[r, 1] - x[q, 1] * x[r, 0]
            f[p, 0] += s * c0
            f[p, 1] += s * c1
            f[p, 2] += s * c2
            if tangent:
                gv[p, 0] += c0 / 6.0
                gv[p, 1] += c1 / 6.0
                gv[p, 2] += c2 / 6.0
    if not tangent:
        return energy, 0.0
    kvc = kv / v0
    for i in range(n):
        _add_block(diag, i, -1, 0.0, kvc, gv[i, 0], gv[i, 1], gv[i, 2])
    return energy, kvc


@njit(cache=True, inline="always")
def _dihedral(x, i1, i2, i3, i4, g, h):
    """sin and cos of the signed dihedral angle of hinge (x1, x2, x3, x4), its gradient into ``g[h]``
    (see :func:`dihedral_gradient`)."""
    ex, ey, ez = x[i4, 0] - x[i3, 0], x[i4, 1] - x[i3, 1], x[i4, 2] - x[i3, 2]
    a1x, a1y, a1z = x[i1, 0] - x[i3, 0], x[i1, 1] - x[i3, 1], x[i1, 2] - x[i3, 2]
    b1x, b1y, b1z = x[i1, 0] - x[i4, 0], x[i1, 1] - x[i4, 1], x[i1, 2] - x[i4, 2]
    a2x, a2y, a2z = x[i2, 0] - x[i4, 0], x[i2, 1] - x[i4, 1], x[i2, 2] - x[i4, 2]
    b2x, b2y, b2z = x[i2, 0] - x[i3, 0], x[i2, 1] - x[i3, 1], x[i2, 2] - x[i3, 2]
    n1x, n1y, n1z = a1y * b1z - a1z * b1y, a1z * b1x - a1x * b1z, a1x * b1y - a1y * b1x
    n2x, n2y, n2z = a2y * b2z - a2z * b2y, a2z * b2x - a2x * b2z, a2x * b2y - a2y * b2x
    el2 = ex * ex + ey * ey + ez * ez
    el = math.sqrt(el2)
    q1 = n1x * n1x + n1y * n1y + n1z * n1z
    q2 = n2x * n2x + n2y * n2y + n2z * n2z
    q12 = q1 * q2
    m12 = math.sqrt(q12)
    inv = 1.0 / (q12 * el)  # the one division: 1/|e|, 1/|N1|^2, 1/|N2|^2, 1/(|N1| |N2|) from it
    crx, cry, crz = n1y * n2z - n1z * n2y, n1z * n2x - n1x * n2z, n1x * n2y - n1y * n2x
    sin_t = (crx * ex + cry * ey + crz * ez) * (m12 * inv)
    cos_t = (n1x * n2x + n1y * n2y + n1z * n2z) * (m12 * el * inv)
    iq1 = q2 * inv  # 1 / (|N1|^2 |e|)
    iq2 = q1 * inv
    w1 = el2 * iq1  # |e| / |N1|^2
    w2 = el2 * iq2
    d1 = (b1x * ex + b1y * ey + b1z * ez) * iq1
    d2 = (a2x * ex + a2y * ey + a2z * ez) * iq2
    d3 = (a1x * ex + a1y * ey + a1z * ez) * iq1
    d4 = (b2x * ex + b2y * ey + b2z * ez) * iq2
    g[h, 0, 0], g[h, 0, 1], g[h, 0, 2] = -w1 * n1x, -w1 * n1y, -w1 * n1z
    g[h, 1, 0], g[h, 1, 1], g[h, 1, 2] = -w2 * n2x, -w2 * n2y, -w2 * n2z
    g[h, 2, 0] = -(d1 * n1x + d2 * n2x)
    g[h, 2, 1] = -(d1 * n1y + d2 * n2y)
    g[h, 2, 2] = -(d1 * n1z + d2 * n2z)
    g[h, 3, 0] = d3 * n1x + d4 * n2x
    g[h, 3, 1] = d3 * n1y + d4 * n2y
    g[h, 3, 2] = d3 * n1z + d4 * n2z
    return sin_t, cos_t


@njit(cache=True)
def dihedral_gradient(x, i1, i2, i3, i4, g):
    """Signed dihedral angle of hinge (x1, x2, x3, x4) and its gradient into ``g`` (4, 3).

    Bridson et al. (2003): with e = x4 - x3, N1 = (x1 - x3) x (x1 - x4), N2 = (x2 - x4) x (x2 - x3),
    d theta/d x1 = -|e| N1/|N1|^2, d theta/d x2 = -|e| N2/|N2|^2 (sign for the atan2 angle) and the
    shared-edge nodes get the combinations that make the gradient translation and rotation invariant.
    """
    sin_t, cos_t = _dihedral(x, i1, i2, i3, i4, g.reshape((1, 4, 3)), 0)
    return math.atan2(sin_t, cos_t)


@njit(cache=True)
def stiffness_bound(x, edges, l0, c, a, hinges, kb, inv_mass, work):
    """Gershgorin bound on the largest eigenvalue of M^-1 K (1/s^2) at positions ``x``.

    Edge tangent stiffness ``|dF/dl| + |F|/l`` (axial plus geometric), hinge stiffness
    ``kb |g_i| sum_j |g_j|`` (the Gauss-Newton part of the Hessian); the row bound of node i is twice
    its summed stiffness times ``inv_mass[i]``. ``work`` is (N,) scratch.
    """
    for i in range(work.shape[0]):
        work[i] = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        r2 = 0.0
        for k in range(3):
            r2 += (x[i, k] - x[j, k]) ** 2
        r0 = l0[e] * l0[e]
        eps = 0.5 * (r2 - r0) / r0
        _w, dw, d2w = edge_energy(eps, c[e], a[e])
        ks = (d2w * r2 / r0 + abs(dw)) / r0 + abs(dw) / r0
        work[i] += ks
        work[j] += ks
    g = np.empty((1, 4, 3))
    gn = np.empty(4)
    for h in range(hinges.shape[0]):
        if kb[h] == 0.0:
            continue
        _dihedral(x, hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3], g, 0)
        tot = 0.0
        for m in range(4):
            gn[m] = math.sqrt(g[0, m, 0] ** 2 + g[0, m, 1] ** 2 + g[0, m, 2] ** 2)
            tot += gn[m]
        for m in range(4):
            work[hinges[h, m]] += kb[h] * gn[m] * tot
    lam = 0.0
    for i in range(work.shape[0]):
        lam = max(lam, 2.0 * work[i] * inv_mass[i])
    return lam


@njit(cache=True, inline="always")
def verlet_kick_drift(x, v, f, f_ext, inv_mass, damping, dt):
    """First half of a velocity-Verlet substep: half kick (damping trapezoidal) and drift; nodes with
    ``inv_mass == 0`` keep v = 0 and do not move."""
    h = 0.5 * dt
    for i in range(x.shape[0]):
        im = inv_mass[i]
        for k in range(3):
            vh = (v[i, k] * (1.0 - h * damping) + h * (f[i, k] + f_ext[i, k]) * im) if im > 0.0 else 0.0
            v[i, k] = vh
            x[i, k] += dt * vh


@njit(cache=True, inline="always")
def verlet_kick(v, f, f_ext, inv_mass, damping, dt):
    """Second half kick of a velocity-Verlet substep with the forces ``f`` at the new positions."""
    h = 0.5 * dt
    for i in range(v.shape[0]):
        im = inv_mass[i]
        for k in range(3):
            if im > 0.0:
                v[i, k] = (v[i, k] + h * (f[i, k] + f_ext[i, k]) * im) / (1.0 + h * damping)
            else:
                v[i, k] = 0.0


@njit(cache=True)
def verlet_substeps(x, v, f, f_ext, inv_mass, damping, dt, nsub, edges, l0, c, a, hinges, theta0, kb,
                    faces, kv, v0):
    """Advance ``nsub`` velocity-Verlet substeps of ``m x'' = F_int(x) + F_ext - damping m x'``.

    Damping is trapezoidal (``v`` in the damping term averaged over the half step), so it never
    destabilises; nodes with ``inv_mass == 0`` are clamped (their velocity is kept at 0).
    ``f`` on entry holds F_int(x) (call :func:`network_forces` once first) and on exit F_int of the
    final positions. External forces are held constant over the substeps. Returns the final energy.
    Stable for ``dt < 2 / sqrt(lambda_max(M^-1 K))``; see :func:`stiffness_bound`.
    """
    energy = 0.0
    cos0, sin0 = np.cos(theta0), np.sin(theta0)
    e2, e1, e3 = np.empty((0, 2)), np.empty(0), np.empty((0, 4, 3))
    for _ in range(nsub):
        verlet_kick_drift(x, v, f, f_ext, inv_mass, damping, dt)
        energy, _kvc = elastic_state(x, edges, l0, c, a, hinges, cos0, sin0, kb, faces, kv, v0, f, e2,
                                     e2, e3, e1, e2, e2)
        verlet_kick(v, f, f_ext, inv_mass, damping, dt)
    return energy


@njit(cache=True)
def tangent_stiffness(x, edges, l0, c, a, hinges, theta0, kb, faces, kv, v0, ek, ed, hg, hk, gv, diag):
    """Coefficients of the tangent stiffness ``K ~ d^2 E / dx^2`` at ``x``, projected to be positive
    semi-definite, and its diagonal blocks ``diag``; returns the volume coefficient ``kV / V0``.

    Edge e (d = x_i - x_j): ``K_e = max(W', 0) / l0^2 I + W'' / l0^4 d d^T`` on ``p_i - p_j``
    (``ek[e] = (max(W', 0) / l0^2, W'' / l0^4)``, ``ed[e] = d``; the compressive part of the geometric
    stiffness is dropped). Hinge h: the Gauss-Newton part ``kb max(cos(theta - theta0), 0) g g^T``
    (``hg[h]`` the (4, 3) gradient of theta, ``hk[h]`` the coefficient). Volume term: ``kV / V0 gV gV^T``
    (``gv`` (N, 3) the gradient of V). These are the terms :func:`stiffness_bound` bounds. ``diag``
    (N, 6) receives the 3 x 3 diagonal blocks (xx, yy, zz, xy, yz, zx) for the preconditioner.
    """
    _energy, kvc = elastic_state(x, edges, l0, c, a, hinges, np.cos(theta0), np.sin(theta0), kb, faces, kv,
                                 v0, np.empty_like(x), ek, ed, hg, hk, gv, diag)
    return kvc


@njit(cache=True, inline="always")
def _add_block(blk, i, j, k0, k1, d0, d1, d2):
    """blk[i] (and blk[j] if j >= 0) += k0 I + k1 d d^T, stored as (xx, yy, zz, xy, yz, zx)."""
    s0, s1, s2 = k1 * d0, k1 * d1, k1 * d2
    bxx, byy, bzz = k0 + s0 * d0, k0 + s1 * d1, k0 + s2 * d2
    bxy, byz, bzx = s0 * d1, s1 * d2, s2 * d0
    for node in (i, j):
        if node < 0:
            continue
        blk[node, 0] += bxx
        blk[node, 1] += byy
        blk[node, 2] += bzz
        blk[node, 3] += bxy
        blk[node, 4] += byz
        blk[node, 5] += bzx


@njit(cache=True, inline="always")
def _invert_block(blk, m, kcoef, pinv, i):
    """pinv[i] = (m I + kcoef blk[i])^-1 (symmetric 3 x 3, same storage)."""
    a = m + kcoef * blk[i, 0]
    b = m + kcoef * blk[i, 1]
    c = m + kcoef * blk[i, 2]
    d = kcoef * blk[i, 3]
    e = kcoef * blk[i, 4]
    f = kcoef * blk[i, 5]
    c00 = b * c - e * e
    c01 = f * e - d * c
    c20 = d * e - b * f
    idet = 1.0 / (a * c00 + d * c01 + f * c20)
    pinv[i, 0] = c00 * idet
    pinv[i, 1] = (a * c - f * f) * idet
    pinv[i, 2] = (a * b - d * d) * idet
    pinv[i, 3] = c01 * idet
    pinv[i, 4] = (d * f - a * e) * idet
    pinv[i, 5] = c20 * idet


@njit(cache=True, inline="always")
def _apply_block(pinv, r, z, i):
    z[i, 0] = pinv[i, 0] * r[i, 0] + pinv[i, 3] * r[i, 1] + pinv[i, 5] * r[i, 2]
    z[i, 1] = pinv[i, 3] * r[i, 0] + pinv[i, 1] * r[i, 1] + pinv[i, 4] * r[i, 2]
    z[i, 2] = pinv[i, 5] * r[i, 0] + pinv[i, 4] * r[i, 1] + pinv[i, 2] * r[i, 2]


@njit(cache=True)
def stiffness_product(p, out, edges, ek, ed, hinges, hg, hk, gv, kvc):
    """``out = K p`` with the coefficients of :func:`tangent_stiffness` (matrix-free)."""
    for i in range(out.shape[0]):
        for k in range(3):
            out[i, k] = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        q0 = p[i, 0] - p[j, 0]
        q1 = p[i, 1] - p[j, 1]
        q2 = p[i, 2] - p[j, 2]
        s = ek[e, 1] * (ed[e, 0] * q0 + ed[e, 1] * q1 + ed[e, 2] * q2)
        k0 = ek[e, 0]
        y0 = k0 * q0 + s * ed[e, 0]
        y1 = k0 * q1 + s * ed[e, 1]
        y2 = k0 * q2 + s * ed[e, 2]
        out[i, 0] += y0
        out[i, 1] += y1
        out[i, 2] += y2
        out[j, 0] -= y0
        out[j, 1] -= y1
        out[j, 2] -= y2
    for h in range(hinges.shape[0]):
        coef = hk[h]
        if coef == 0.0:
            continue
        s = 0.0
        for m in range(4):
            node = hinges[h, m]
            s += hg[h, m, 0] * p[node, 0] + hg[h, m, 1] * p[node, 1] + hg[h, m, 2] * p[node, 2]
        s *= coef
        for m in range(4):
            node = hinges[h, m]
            out[node, 0] += s * hg[h, m, 0]
            out[node, 1] += s * hg[h, m, 1]
            out[node, 2] += s * hg[h, m, 2]
    if kvc > 0.0:
        s = 0.0
        for i in range(p.shape[0]):
            s += gv[i, 0] * p[i, 0] + gv[i, 1] * p[i, 1] + gv[i, 2] * p[i, 2]
        s *= kvc
        for i in range(p.shape[0]):
            for k in range(3):
                out[i, k] += s * gv[i, k]


@njit(cache=True)
def _precondition(r, z, inv_mass, pinv, lu):
    """``z = P r``: the inverse 3 x 3 node blocks ``pinv`` if ``lu[0]`` is empty, else the sparse LU
    factors ``lu`` of an assembled ``J`` (:func:`solver.structure.linear.apply_lu`, whose tuple it is:
    ``lu[0]`` empty means none); 0 on clamped nodes."""
    if lu[0].shape[0] == 0:
        for i in range(r.shape[0]):
            _apply_block(pinv, r, z, i)
        return
    apply_lu(r, z, lu)
    for i in range(r.shape[0]):
        if inv_mass[i] <= 0.0:
            for k in range(3):
                z[i, k] = 0.0


@njit(cache=True, inline="always")
def _block_norm(pinv, r, i):
    """``r_i . D_i^-1 r_i`` with ``D_i^-1`` the inverse node block ``pinv[i]`` (a term of the
    block-Jacobi norm)."""
    r0, r1, r2 = r[i, 0], r[i, 1], r[i, 2]
    return (r0 * (pinv[i, 0] * r0 + pinv[i, 3] * r1 + pinv[i, 5] * r2)
            + r1 * (pinv[i, 3] * r0 + pinv[i, 1] * r1 + pinv[i, 4] * r2)
            + r2 * (pinv[i, 5] * r0 + pinv[i, 4] * r1 + pinv[i, 2] * r2))


@njit(cache=True)
def _pcg(b, bj, sol, mcoef, kcoef, mass, inv_mass, pinv, lu, r, z, p, q, tol, maxit, edges, ek, ed, hinges,
         hg, hk, gv, kvc):
    """CG for ``(mcoef M + kcoef K) sol = b`` on the free nodes (sol from 0), preconditioned by
    :func:`_precondition` (block Jacobi, or the LU factors ``lu`` of a lagged assembled system);
    stops when ``r . D^-1 r <= tol^2 b . D^-1 b`` in the block-Jacobi norm (``D^-1 = pinv``) whatever
    the preconditioner, so both stop on the same test (with the LU factors the test comes before the
    next preconditioner application, which a converged step then skips). ``bj`` is ``b . D^-1 b`` over
    the free nodes (the caller has it). Returns the iteration count."""
    n = b.shape[0]
    factors = lu[0].shape[0] > 0
    rz = 0.0
    for i in range(n):
        free = inv_mass[i] > 0.0
        for k in range(3):
            sol[i, k] = 0.0
            r[i, k] = b[i, k] if free else 0.0
    _precondition(r, z, inv_mass, pinv, lu)
    for i in range(n):
        for k in range(3):
            p[i, k] = z[i, k]
            rz += r[i, k] * z[i, k]
    rj = bj if factors else rz
    if not (rz > 0.0 and rj > 0.0):
        return 0
    stop = tol * tol * rj
    it = 0
    while it < maxit:
        it += 1
        stiffness_product(p, q, edges, ek, ed, hinges, hg, hk, gv, kvc)
        pq = 0.0
        for i in range(n):
            free = inv_mass[i] > 0.0
            for k in range(3):
                q[i, k] = (mcoef * mass[i] * p[i, k] + kcoef * q[i, k]) if free else 0.0
                pq += p[i, k] * q[i, k]
        alpha = rz / pq
        rj = 0.0
        for i in range(n):
            for k in range(3):
                sol[i, k] += alpha * p[i, k]
                r[i, k] -= alpha * q[i, k]
            if factors:
                rj += _block_norm(pinv, r, i)
        if factors and rj <= stop:
            break
        _precondition(r, z, inv_mass, pinv, lu)
        rz_new = 0.0
        for i in range(n):
            for k in range(3):
                rz_new += r[i, k] * z[i, k]
        if not factors and rz_new <= stop:
            break
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            for k in range(3):
                p[i, k] = z[i, k] + beta * p[i, k]
    return it


@njit(cache=True, nogil=True)  # (releases the GIL: bodies advance in parallel threads)
def implicit_step(x, v, acc1, f, f_ext, mass, inv_mass, damping, dt, b0, b1, g0, g1, newton_iterations,
                  newton_tol, cg_tol, cg_max, edges, l0, c, a, hinges, cos0, sin0, kb, faces, kv, v0, work,
                  blk, pinv, ek, ed, hg, hk, gv, stats, lu):
    """One implicit step of ``m x'' = F_int(x) + F_ext - damping m x'`` (F_ext constant over the step).

    ``x_1 = x_0 + dt v_0 + dt^2 (b0 a_0 + b1 a_1)``, ``v_1 = v_0 + dt (g0 a_0 + g1 a_1)``: backward Euler
    is (b0, b1, g0, g1) = (0, 1, 0, 1), the trapezoidal rule (Newmark average acceleration) (1/4, 1/4,
    1/2, 1/2). Unknown ``D = x_1 - x_0``, started from ``dt v_0 + dt^2 b1 acc1`` if b0 = 0 (constant
    acceleration: ``acc1`` (N, 3) is the previous step's ``a_1``, updated on exit, zeros from rest), else
    from ``dt v_0`` (``a_1 = -a_0``: the trapezoidal rule's unresolved stiff modes flip their acceleration
    every step, and extrapolating it would overshoot by ``(omega dt)^2``); residual
    ``R(D) = b1 dt^2 (M a_1 + damping M v_1 - F_int(x_0 + D) - F_ext)``, Newton with the projected
    tangent of :func:`tangent_stiffness`, ``J = (1 + damping g1 dt) M + b1 dt^2 K``, solved matrix-free
    by CG preconditioned with J's inverse 3 x 3 node blocks (block Jacobi), or with the sparse LU
    factors ``lu`` of an assembled J of a former step if ``lu[0]`` is not empty
    (:class:`solver.structure.linear.FactorisedPreconditioner`), to ``cg_tol`` (at most
    ``cg_max`` iterations). At most
    ``newton_iterations`` iterations; stops earlier once the preconditioned residual norm falls below
    ``newton_tol`` times the first one. ``f`` holds F_int(x_0) on entry and F_int(x_1) on exit.
    ``work`` (10, N, 3), ``blk`` and ``pinv`` (N, 6) are scratch; ``stats`` (2,) int receives the Newton
    and the total CG iterations.
    Clamped nodes (``inv_mass == 0``) keep x and v = 0. ``cos0``, ``sin0``: cos and sin of the rest
    dihedral angles (:func:`elastic_state`, which gives the forces and the tangent of each Newton
    iterate in one pass). Returns the elastic energy at x_1.
    """
    n = x.shape[0]
    xn, vn, an, dl, res, r, z, p, step, q = (work[0], work[1], work[2], work[3], work[4], work[5], work[6],
                                             work[7], work[8], work[9])
    bdt2 = b1 * dt * dt
    ibdt2 = 1.0 / bdt2
    mcoef = 1.0 + damping * g1 * dt
    for i in range(n):
        im = inv_mass[i]
        for k in range(3):
            xn[i, k] = x[i, k]
            vn[i, k] = v[i, k] if im > 0.0 else 0.0
            an[i, k] = (im * (f[i, k] + f_ext[i, k]) - damping * vn[i, k]) if im > 0.0 else 0.0
            pred = dt * vn[i, k] + (dt * dt * b1 * acc1[i, k] if b0 == 0.0 else 0.0)
            dl[i, k] = pred if im > 0.0 else 0.0
            x[i, k] = xn[i, k] + dl[i, k]
    total_cg = 0
    first = 0.0
    it = 0
    energy = 0.0
    current = False  # f and energy are those of x (= xn + dl throughout)
    done = False  # v and acc1 are those of dl
    while it < newton_iterations:
        energy, kvc = elastic_state(x, edges, l0, c, a, hinges, cos0, sin0, kb, faces, kv, v0, f, ek,
                                    ed, hg, hk, gv, blk)
        current = True
        norm = 0.0
        for i in range(n):
            m = mass[i]
            if inv_mass[i] <= 0.0:
                for k in range(6):
                    pinv[i, k] = 0.0
                for k in range(3):
                    res[i, k] = 0.0
                continue
            _invert_block(blk, mcoef * m, bdt2, pinv, i)
            for k in range(3):
                acc = (dl[i, k] - dt * vn[i, k] - dt * dt * b0 * an[i, k]) * ibdt2
                vel = vn[i, k] + dt * g0 * an[i, k] + dt * g1 * acc
                res[i, k] = -(bdt2 * (m * acc + damping * m * vel - f[i, k] - f_ext[i, k]))
            norm += _block_norm(pinv, res, i)
        it += 1
        if it == 1:
            first = norm
        elif norm <= newton_tol * newton_tol * first:
            it -= 1
            break
        total_cg += _pcg(res, norm, step, mcoef, bdt2, mass, inv_mass, pinv, lu, r, z, p, q, cg_tol, cg_max,
                         edges, ek, ed, hinges, hg, hk, gv, kvc)
        done = it == newton_iterations
        for i in range(n):
            free = inv_mass[i] > 0.0
            for k in range(3):
                dl[i, k] += step[i, k]
                x[i, k] = xn[i, k] + dl[i, k]
                if done:
                    acc = (dl[i, k] - dt * vn[i, k] - dt * dt * b0 * an[i, k]) * ibdt2 if free else 0.0
                    v[i, k] = vn[i, k] + dt * g0 * an[i, k] + dt * g1 * acc
                    acc1[i, k] = acc
        current = False
    if not done:  # an early Newton exit
        for i in range(n):
            free = inv_mass[i] > 0.0
            for k in range(3):
                acc = (dl[i, k] - dt * vn[i, k] - dt * dt * b0 * an[i, k]) * ibdt2 if free else 0.0
                v[i, k] = vn[i, k] + dt * g0 * an[i, k] + dt * g1 * acc
                acc1[i, k] = acc
    if not current:  # (an early Newton exit has them already)
        e2, e1, e3 = np.empty((0, 2)), np.empty(0), np.empty((0, 4, 3))
        energy, _kvc = elastic_state(x, edges, l0, c, a, hinges, cos0, sin0, kb, faces, kv, v0, f, e2,
                                     e2, e3, e1, e2, e2)
    stats[0] = it
    stats[1] = total_cg
    return energy
