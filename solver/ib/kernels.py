"""Numba kernels of the moving-least-squares (MLS) immersed boundary (Vanella & Balaras 2009).

For a Lagrangian point ``X`` and one staggered field (offset ``s_a`` = 0 on the faces of axis a, 1/2
at cell centres, in the padded index convention of :mod:`solver.grid.box`), the support is the
3 x 3 x 3 block of grid points around the nearest one. With relative coordinates
``r_i = (x_i - X) / h`` and the linear basis ``p(r) = [1, r_x, r_y, r_z]``::

    W_i  = w(|r_x| / 1.5) w(|r_y| / 1.5) w(|r_z| / 1.5)     (cubic B-spline w, compact support)
    A    = sum_i W_i p(r_i) p(r_i)^T,     c_i = A^-1 W_i p(r_i)
    phi_i = c_i[0]                       (u(X) = sum_i phi_i u_i reproduces linear fields exactly)
    dphi_i = c_i[1:4] / h                (the MLS fit's gradient, exact for linear fields)

The 1.5-cell support makes the outermost stencil points' weights vanish exactly where the nearest
grid point changes, so the shape functions are continuous as markers move. Spreading uses the
same ``phi_i`` (the transpose of interpolation) times ``dV_marker / dV_cell``, so the total force and
its first moments (torque) carried to the grid equal those of the markers.

Periodic axes: indices are wrapped into 1..n (positions are not). Bounded axes: the stencil centre
is clamped so that the stencil stays inside the padded array (0..n+1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _spline(q):
    if q <= 0.5:
        return 2.0 / 3.0 - 4.0 * q * q + 4.0 * q * q * q
    if q <= 1.0:
        return 4.0 / 3.0 - 4.0 * q + 4.0 * q * q - 4.0 / 3.0 * q * q * q
    return 0.0


@njit(cache=True, inline="always")
def _axis(g, n, periodic):
    """One axis of the tensor stencil at grid coordinate ``g``: the three wrapped indices around the
    (clamped) nearest point, the normalised weights ``a_k = w_k / sum w``, ``b_k = (r_k - mean) / var``
    of the offsets ``r_k``, the mean, and a status: 0 regular, 1 a single weighted point (singular
    fit), 2 no weighted point (both only for points a cell or more outside a bounded box)."""
    c0 = int(math.floor(g + 0.5))
    if periodic == 0:
        c0 = min(max(c0, 1), n)
    r0 = c0 - 1 - g
    r1 = r0 + 1.0
    r2 = r0 + 2.0
    w0 = _spline(abs(r0) / 1.5)
    w1 = _spline(abs(r1) / 1.5)
    w2 = _spline(abs(r2) / 1.5)
    s = w0 + w1 + w2
    i0, i1, i2 = c0 - 1, c0, c0 + 1
    if periodic != 0:  # one integer modulo per axis
        i1 = (c0 - 1) % n + 1
        i0 = i1 - 1 if i1 > 1 else n
        i2 = i1 + 1 if i1 < n else 1
    if not s > 0.0:
        return i0, i1, i2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2
    a0, a1, a2 = w0 / s, w1 / s, w2 / s
    mean = a0 * r0 + a1 * r1 + a2 * r2
    d0, d1, d2 = r0 - mean, r1 - mean, r2 - mean
    var = a0 * d0 * d0 + a1 * d1 * d1 + a2 * d2 * d2
    if not var > 1e-14:
        return i0, i1, i2, a0, a1, a2, 0.0, 0.0, 0.0, mean, 1
    return i0, i1, i2, a0, a1, a2, d0 / var, d1 / var, d2 / var, mean, 0


@njit(cache=True, parallel=True)
def mls_weights(X, origin, h, n, offset, periodic, idx, phi, dphi, gradient=True):
    """Fill the stencil indices ``idx`` (M, 27, 3), shape functions ``phi`` (M, 27) and their
    gradients ``dphi`` (M, 27, 3) of the points ``X`` (M, 3) for the field with ``offset`` (3,).
    ``gradient=False`` leaves ``dphi`` untouched (the forcing and the loads need only ``phi``).

    Closed form of the linear-basis fit with tensor weights: the weights factor per axis, so the
    weighted offsets of different axes are uncorrelated and the moment matrix is
    ``A = S [[1, m^T], [m, D + m m^T]]`` (``S = sum W``, ``m`` the weighted mean offset,
    ``D = diag(var)``), whose inverse is ``[[1 + m^T D^-1 m, -m^T D^-1], [-D^-1 m, D^-1]] / S``.
    Hence ``phi_i = W_i / S (1 - sum_a m_a (r_ia - m_a) / var_a)`` and
    ``dphi_ia = W_i / S (r_ia - m_a) / (var_a h_a)``: the same shape functions as
    ``[A^-1 W_i p_i]`` to round-off, at 9 spline evaluations per point and no 4x4 solve.
    Degenerate points (a cell or more outside a bounded box): an axis without a weighted point gives
    phi = dphi = 0, an axis with a single one (singular A) NaN. Parallel over points."""
    for m in prange(X.shape[0]):
        gx = (X[m, 0] - origin[0]) / h[0] + offset[0]
        gy = (X[m, 1] - origin[1]) / h[1] + offset[1]
        gz = (X[m, 2] - origin[2]) / h[2] + offset[2]
        ix0, ix1, ix2, ax0, ax1, ax2, bx0, bx1, bx2, mx, sx = _axis(gx, n[0], periodic[0])
        iy0, iy1, iy2, ay0, ay1, ay2, by0, by1, by2, my, sy = _axis(gy, n[1], periodic[1])
        iz0, iz1, iz2, az0, az1, az2, bz0, bz1, bz2, mz, sz = _axis(gz, n[2], periodic[2])
        status = max(sx, max(sy, sz))
        # no weighted point on an axis: all weights 0 (phi = 0, as A = 0 gave); a single one: NaN
        scale = 0.0 if status == 2 else (math.nan if status == 1 else 1.0)
        q = 0
        for di in range(3):
            ii = ix0 if di == 0 else (ix1 if di == 1 else ix2)
            ax = ax0 if di == 0 else (ax1 if di == 1 else ax2)
            bx = bx0 if di == 0 else (bx1 if di == 1 else bx2)
            for dj in range(3):
                jj = iy0 if dj == 0 else (iy1 if dj == 1 else iy2)
                ay = ay0 if dj == 0 else (ay1 if dj == 1 else ay2)
                by = by0 if dj == 0 else (by1 if dj == 1 else by2)
                axy = ax * ay
                cxy = 1.0 - mx * bx - my * by
                for dk in range(3):
                    kk = iz0 if dk == 0 else (iz1 if dk == 1 else iz2)
                    az = az0 if dk == 0 else (az1 if dk == 1 else az2)
                    bz = bz0 if dk == 0 else (bz1 if dk == 1 else bz2)
                    wq = axy * az * scale
                    idx[m, q, 0] = ii
                    idx[m, q, 1] = jj
                    idx[m, q, 2] = kk
                    phi[m, q] = wq * (cxy - mz * bz)
                    if gradient:
                        dphi[m, q, 0] = wq * bx / h[0]
                        dphi[m, q, 1] = wq * by / h[1]
                        dphi[m, q, 2] = wq * bz / h[2]
                    q += 1


@njit(cache=True, parallel=True)
def interpolate(field, idx, phi, out):
    """out[m] = sum_q phi[m, q] field[idx[m, q]] (gather; parallel over markers). ``idx`` is a tensor
    stencil as :func:`mls_weights` fills it (point q = 9 a + 3 b + c has x index ``idx[m, 9 a, 0]``,
    y index ``idx[m, 3 b, 1]``, z index ``idx[m, c, 2]``), so only those 9 indices are read."""
    for m in prange(idx.shape[0]):
        k0, k1, k2 = idx[m, 0, 2], idx[m, 1, 2], idx[m, 2, 2]
        s = 0.0
        q = 0
        for a in range(3):
            ii = idx[m, 9 * a, 0]
            for b in range(3):
                jj = idx[m, 3 * b, 1]
                s += phi[m, q] * field[ii, jj, k0] + phi[m, q + 1] * field[ii, jj, k1] \
                    + phi[m, q + 2] * field[ii, jj, k2]
                q += 3
        out[m] = s


@njit(cache=True, parallel=True)
def interpolate_gradient(field, idx, dphi, out):
    """out[m, d] = sum_q dphi[m, q, d] field[idx[m, q]] (the MLS gradient at the points)."""
    for m in prange(idx.shape[0]):
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for q in range(27):
            v = field[idx[m, q, 0], idx[m, q, 1], idx[m, q, 2]]
            g0 += dphi[m, q, 0] * v
            g1 += dphi[m, q, 1] * v
            g2 += dphi[m, q, 2] * v
        out[m, 0] = g0
        out[m, 1] = g1
        out[m, 2] = g2


@njit(cache=True, inline="always")
def _spread_one(m, values, coef, idx, phi, field):
    s = coef[m] * values[m]
    k0, k1, k2 = idx[m, 0, 2], idx[m, 1, 2], idx[m, 2, 2]
    q = 0
    for a in range(3):
        ii = idx[m, 9 * a, 0]
        for b in range(3):
            jj = idx[m, 3 * b, 1]
            field[ii, jj, k0] += phi[m, q] * s
            field[ii, jj, k1] += phi[m, q + 1] * s
            field[ii, jj, k2] += phi[m, q + 2] * s
            q += 3


@njit(cache=True)
def spread(values, coef, idx, phi, field):
    """field[idx[m, q]] += coef[m] phi[m, q] values[m] (scatter, serial: markers share grid points);
    ``idx`` a tensor stencil as in :func:`interpolate`."""
    for m in range(idx.shape[0]):
        _spread_one(m, values, coef, idx, phi, field)


@njit(cache=True, parallel=True)
def direct_forcing(target, interp_u, interp_f, adt, out):
    """Marker forcing ``(U_target - (U* + adt F_existing)) / adt`` (acceleration)."""
    for m in prange(target.shape[0]):
        out[m] = (target[m] - interp_u[m] - adt * interp_f[m]) / adt


# --- compact tensor stencils: the 9 indices (x0 x1 x2 y0 y1 y2 z0 z1 z2) per point, int32 -----------
# The same sums as interpolate / spread / direct_forcing in the same order (identical results), with
# 36 bytes of indices per marker instead of reading 9 entries scattered over the 648-byte row of
# ``idx`` (M, 27, 3) int64; the forcing's gather of u* and f of the first sweep in one pass.


@njit(cache=True, parallel=True)
def compact_stencil(idx, out):
    """``out[m] = (x indices, y indices, z indices)`` (M, 9) of the tensor stencil ``idx`` (M, 27, 3)
    as :func:`mls_weights` fills it (point q = 9 a + 3 b + c)."""
    for m in prange(idx.shape[0]):
        for a in range(3):
            out[m, a] = idx[m, 9 * a, 0]
            out[m, 3 + a] = idx[m, 3 * a, 1]
            out[m, 6 + a] = idx[m, a, 2]


@njit(cache=True, inline="always")
def _fill9(m, st, phi, xa, ya, za):
    """Row m of :func:`mls_stencil9` from the three axes' :func:`_axis` results."""
    ix0, ix1, ix2, ax0, ax1, ax2, bx0, bx1, bx2, mx, sx = xa
    iy0, iy1, iy2, ay0, ay1, ay2, by0, by1, by2, my, sy = ya
    iz0, iz1, iz2, az0, az1, az2, bz0, bz1, bz2, mz, sz = za
    status = max(sx, max(sy, sz))
    scale = 0.0 if status == 2 else (math.nan if status == 1 else 1.0)
    st[m, 0], st[m, 1], st[m, 2] = ix0, ix1, ix2
    st[m, 3], st[m, 4], st[m, 5] = iy0, iy1, iy2
    st[m, 6], st[m, 7], st[m, 8] = iz0, iz1, iz2
    q = 0
    for di in range(3):
        ax = ax0 if di == 0 else (ax1 if di == 1 else ax2)
        bx = bx0 if di == 0 else (bx1 if di == 1 else bx2)
        for dj in range(3):
            ay = ay0 if dj == 0 else (ay1 if dj == 1 else ay2)
            by = by0 if dj == 0 else (by1 if dj == 1 else by2)
            axy = ax * ay
            cxy = 1.0 - mx * bx - my * by
            for dk in range(3):
                az = az0 if dk == 0 else (az1 if dk == 1 else az2)
                bz = bz0 if dk == 0 else (bz1 if dk == 1 else bz2)
                wq = axy * az * scale
                phi[m, q] = wq * (cxy - mz * bz)
                q += 1


@njit(cache=True, parallel=True)
def mls_stencil9(X, origin, h, n, offset, periodic, st, phi):
    """:func:`mls_weights` (``gradient=False``) writing the compact stencil ``st`` (M, 9) of
    :func:`compact_stencil` instead of ``idx`` (M, 27, 3): the same arithmetic, so the same ``phi``
    bit for bit, without the 648 bytes of indices per point."""
    for m in prange(X.shape[0]):
        gx = (X[m, 0] - origin[0]) / h[0] + offset[0]
        gy = (X[m, 1] - origin[1]) / h[1] + offset[1]
        gz = (X[m, 2] - origin[2]) / h[2] + offset[2]
        _fill9(m, st, phi, _axis(gx, n[0], periodic[0]), _axis(gy, n[1], periodic[1]),
               _axis(gz, n[2], periodic[2]))


@njit(cache=True, parallel=True)
def mls_stencil9_uvw(X, origin, h, n, periodic, st_u, phi_u, st_v, phi_v, st_w, phi_w):
    """:func:`mls_stencil9` of the three velocity components at once (offsets 0 on the component's
    own axis, 1/2 on the others, as :func:`solver.ib.forcing.field_offset`): each axis has only two
    distinct offsets over u, v, w, so 6 axis fits instead of 9; the same results bit for bit."""
    for m in prange(X.shape[0]):
        tx = (X[m, 0] - origin[0]) / h[0]
        ty = (X[m, 1] - origin[1]) / h[1]
        tz = (X[m, 2] - origin[2]) / h[2]
        xf = _axis(tx + 0.0, n[0], periodic[0])
        xc = _axis(tx + 0.5, n[0], periodic[0])
        yf = _axis(ty + 0.0, n[1], periodic[1])
        yc = _axis(ty + 0.5, n[1], periodic[1])
        zf = _axis(tz + 0.0, n[2], periodic[2])
        zc = _axis(tz + 0.5, n[2], periodic[2])
        _fill9(m, st_u, phi_u, xf, yc, zc)
        _fill9(m, st_v, phi_v, xc, yf, zc)
        _fill9(m, st_w, phi_w, xc, yc, zf)


@njit(cache=True, inline="always")
def _gather9(field, m, st, phi):
    k0, k1, k2 = st[m, 6], st[m, 7], st[m, 8]
    s = 0.0
    q = 0
    for a in range(3):
        ii = st[m, a]
        for b in range(3):
            jj = st[m, 3 + b]
            s += phi[m, q] * field[ii, jj, k0] + phi[m, q + 1] * field[ii, jj, k1] \
                + phi[m, q + 2] * field[ii, jj, k2]
            q += 3
    return s


@njit(cache=True, parallel=True)
def interpolate9(field, st, phi, out):
    """:func:`interpolate` with a compact stencil ``st`` (M, 9) from :func:`compact_stencil`."""
    for m in prange(st.shape[0]):
        out[m] = _gather9(field, m, st, phi)


@njit(cache=True, parallel=True)
def first_sweep9(u, f, st, phi, target, c, adt, interp_u, out, with_f=True):
    """First direct-forcing sweep in one gather: ``interp_u = I[u]`` and
    ``out = (target[:, c] - I[u] - adt I[f]) / adt`` (= :func:`interpolate` of u and f, then
    :func:`direct_forcing`, the same sums in the same order). ``with_f=False``: ``f`` is known to be
    zero and is not read (``I[f] = 0``: the same ``out`` bit for bit)."""
    for m in prange(st.shape[0]):
        k0, k1, k2 = st[m, 6], st[m, 7], st[m, 8]
        su = 0.0
        sf = 0.0
        q = 0
        for a in range(3):
            ii = st[m, a]
            for b in range(3):
                jj = st[m, 3 + b]
                p0, p1, p2 = phi[m, q], phi[m, q + 1], phi[m, q + 2]
                su += p0 * u[ii, jj, k0] + p1 * u[ii, jj, k1] + p2 * u[ii, jj, k2]
                if with_f:
                    sf += p0 * f[ii, jj, k0] + p1 * f[ii, jj, k1] + p2 * f[ii, jj, k2]
                q += 3
        interp_u[m] = su
        out[m] = (target[m, c] - su - adt * sf) / adt


@njit(cache=True, parallel=True)
def next_sweep9(f, st, phi, target, c, interp_u, adt, out):
    """A further sweep's marker forcing ``(target[:, c] - interp_u - adt I[f]) / adt``."""
    for m in prange(st.shape[0]):
        out[m] = (target[m, c] - interp_u[m] - adt * _gather9(f, m, st, phi)) / adt


@njit(cache=True)
def slab_order(X, origin, h, n, periodic, order, start):
    """Markers into slabs of x for a deterministic parallel :func:`spread9`: marker m with the x
    stencil centre c (cells 1..n, wrapped or clamped) of a cell-centred field (x offset 1/2, as
    :func:`_axis` computes it) goes to slab ``(c - 1) S // n`` of S = max(n // 3, 1) (one fewer if
    the axis is periodic and S is odd and > 1) slabs of >= 3 cells. ``order`` (M,) receives the
    markers slab by slab, ascending inside a slab (the order of the stencils' rows), ``start``
    (>= S + 1) the slab bounds in ``order``; returns S.

    Slabs s and s + 2 never share a grid point, for every field: a stencil spans the x indices
    c' - 1..c' + 1 of its own centre c', which is c (x offset 1/2) or c - 1 (offset 0: the same
    floor of a position half a cell lower), so slab s reaches at most one index past its last c and
    slab s + 2 at most two before its first, and the slab between them is >= 3 cells wide. With a
    periodic axis the slabs form a ring, hence an even S (the last slab and slab 0 then differ in
    colour). S depends only on n and the axis, not on the thread count."""
    ns = max(n // 3, 1)
    if periodic != 0 and ns > 1 and ns % 2 == 1:
        ns -= 1
    cursor = np.zeros(ns + 1, dtype=np.int64)  # (once per stencil update)
    key = np.empty(X.shape[0], dtype=np.int64)
    for m in range(X.shape[0]):
        tx = (X[m, 0] - origin) / h
        c = _axis(tx + 0.5, n, periodic)[1]  # the centre as the stencils of offset 1/2 have it
        key[m] = min(max(c - 1, 0), n - 1) * ns // n
        cursor[key[m] + 1] += 1
    for s in range(ns):
        cursor[s + 1] += cursor[s]
    for s in range(ns + 1):
        start[s] = cursor[s]
    for m in range(X.shape[0]):
        order[cursor[key[m]]] = m
        cursor[key[m]] += 1
    return ns


@njit(cache=True, parallel=True)
def spread9(values, coef, st, phi, field, total, c, start, nslab, nthreads):
    """:func:`spread` with a compact stencil, and ``total[m, c] += values[m]`` when ``c >= 0`` (the
    marker force accumulated over the sweeps), in parallel over the slabs of :func:`slab_order`
    (the rows of ``st``, ``phi``, ``values``, ... in its ``order``; slab s the rows
    ``start[s]..start[s + 1]``): the even slabs first, then the odd ones, rows ascending inside a
    slab. Slabs of one colour write disjoint grid points, so each point receives its contributions
    in an order fixed by the partition: the same result for any thread count (the slabs of a colour
    are split into ``nthreads`` contiguous runs of about equal row counts: give numba's thread
    count). One slab (``nslab = 1``, ``start = (0, M)``): the serial order of :func:`spread`, bit
    for bit."""
    ncol = 1 if nslab <= 1 else 2
    for colour in range(ncol):
        nc = (nslab - colour + 1) // 2  # slabs colour, colour + 2, ...
        ntask = max(min(nthreads, nc), 1)
        tot = 0
        for j in range(nc):
            s = colour + 2 * j
            tot += start[s + 1] - start[s]
        bounds = np.empty(ntask + 1, dtype=np.int64)  # (ntask + 1 entries: not in the marker loop)
        bounds[0] = 0
        t = 1
        cum = 0
        for j in range(nc):
            s = colour + 2 * j
            cum += start[s + 1] - start[s]
            while t < ntask and cum * ntask >= t * tot:
                bounds[t] = j + 1
                t += 1
        while t <= ntask:
            bounds[t] = nc
            t += 1
        for task in prange(ntask):
            for j in range(bounds[task], bounds[task + 1]):
                s = colour + 2 * j
                for m in range(start[s], start[s + 1]):
                    v = values[m]
                    sv = coef[m] * v
                    k0, k1, k2 = st[m, 6], st[m, 7], st[m, 8]
                    q = 0
                    for a in range(3):
                        ii = st[m, a]
                        for b in range(3):
                            jj = st[m, 3 + b]
                            field[ii, jj, k0] += phi[m, q] * sv
                            field[ii, jj, k1] += phi[m, q + 1] * sv
                            field[ii, jj, k2] += phi[m, q + 2] * sv
                            q += 3
                    if c >= 0:
                        total[m, c] += v


@njit(cache=True)
def touched_points(st, mask, out, nx, ny, nz):
    """The distinct grid points of the compact stencils ``st`` (M, 9), as flat indices into the
    padded array, into ``out``: first those on cells 1..n (``nx, ny, nz``, in order of first
    appearance), then the ghost points; returns (count, interior count). ``mask`` (the padded
    shape, uint8) must be zero on entry and is zero on exit; ``out`` needs room for the count."""
    n1, n2 = mask.shape[1], mask.shape[2]
    cnt = 0
    ghosts = out.shape[0]  # ghost points fill ``out`` from the back, then move behind the interior
    for m in range(st.shape[0]):
        for a in range(3):
            ii = st[m, a]
            inside_i = 1 <= ii <= nx
            for b in range(3):
                jj = st[m, 3 + b]
                inside_ij = inside_i and 1 <= jj <= ny
                for c in range(3):
                    kk = st[m, 6 + c]
                    if mask[ii, jj, kk] == 0:
                        mask[ii, jj, kk] = 1
                        p = (ii * n1 + jj) * n2 + kk
                        if inside_ij and 1 <= kk <= nz:
                            out[cnt] = p
                            cnt += 1
                        else:
                            ghosts -= 1
                            out[ghosts] = p
    inner = cnt
    for q in range(ghosts, out.shape[0]):  # (forwards: the destination starts before the source)
        out[cnt] = out[q]
        cnt += 1
    for q in range(cnt):
        p = out[q]
        ii = p // (n1 * n2)
        r = p - ii * (n1 * n2)
        jj = r // n2
        mask[ii, jj, r - jj * n2] = 0
    return cnt, inner


@njit(cache=True)
def apply_points(f, points, inner, count, target, scale):
    """Sparse end of a forcing group: at the distinct points ``points[:count]`` of
    :func:`touched_points` (flat indices; the first ``inner`` on cells 1..n), ``target += scale f`` on
    the cells 1..n (what the fluid's dense ``add_scaled`` does there) and ``f = 0`` at all of them
    (ghost points too): where ``f`` is zero elsewhere, the same ``target`` bit for bit as the dense
    pass, and ``f`` zero everywhere after. ``f`` and ``target`` C-contiguous, of the same shape."""
    ff = f.reshape(f.size)
    tt = target.reshape(target.size)
    for q in range(inner):
        p = points[q]
        val = ff[p]
        if val != 0.0:  # (a zero f adds nothing: u + 0 = u)
            tt[p] += scale * val
            ff[p] = 0.0
    for q in range(inner, count):
        ff[points[q]] = 0.0


@njit(cache=True)
def face_markers(nodes, vel, faces, start, X, U, normal, area):
    """Markers of one body into rows ``start..start+F`` of X, U (face-mean velocity), unit normal
    (right-hand rule on the face's node order) and area."""
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        m = start + f
        for k in range(3):
            X[m, k] = (nodes[a, k] + nodes[b, k] + nodes[c, k]) / 3.0
            U[m, k] = (vel[a, k] + vel[b, k] + vel[c, k]) / 3.0
        # edges b - a, c - a as scalars (no per-face allocation)
        e10, e11, e12 = nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1], nodes[b, 2] - nodes[a, 2]
        e20, e21, e22 = nodes[c, 0] - nodes[a, 0], nodes[c, 1] - nodes[a, 1], nodes[c, 2] - nodes[a, 2]
        nx = e11 * e22 - e12 * e21
        ny = e12 * e20 - e10 * e22
        nz = e10 * e21 - e11 * e20
        tw = math.sqrt(nx * nx + ny * ny + nz * nz)
        area[m] = 0.5 * tw
        inv = 1.0 / max(tw, 1e-300)
        normal[m, 0] = nx * inv
        normal[m, 1] = ny * inv
        normal[m, 2] = nz * inv


@njit(cache=True)
def faces_to_nodes(face_values, faces, out):
    """Distribute per-face vectors (F, 3) to the nodes, a third to each (``out`` zeroed first)."""
    for i in range(out.shape[0]):
        out[i, 0] = 0.0
        out[i, 1] = 0.0
        out[i, 2] = 0.0
    for f in range(faces.shape[0]):
        for j in range(3):
            n = faces[f, j]
            for k in range(3):
                out[n, k] += face_values[f, k] / 3.0


@njit(cache=True, parallel=True)
def strain_rate(u, v, w, rdx, rdy, rdz, sxx, syy, szz, sxy, syz, szx):
    """Rate of strain S = (grad u + grad u^T) / 2 on the staggered grid, second order, each component
    where its differences are centred: diagonal at cell centres, ``sxy`` on the (x-face, y-face)
    edges, ``syz`` on (y, z) edges, ``szx`` on (z, x) edges (padded indices; every index whose
    neighbours exist is filled)."""
    n0, n1, n2 = u.shape
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                if i >= 1:
                    sxx[i, j, k] = (u[i, j, k] - u[i - 1, j, k]) * rdx
                if j >= 1:
                    syy[i, j, k] = (v[i, j, k] - v[i, j - 1, k]) * rdy
                if k >= 1:
                    szz[i, j, k] = (w[i, j, k] - w[i, j, k - 1]) * rdz
                if i + 1 < n0 and j + 1 < n1:
                    sxy[i, j, k] = 0.5 * ((u[i, j + 1, k] - u[i, j, k]) * rdy
                                          + (v[i + 1, j, k] - v[i, j, k]) * rdx)
                if j + 1 < n1 and k + 1 < n2:
                    syz[i, j, k] = 0.5 * ((v[i, j, k + 1] - v[i, j, k]) * rdz
                                          + (w[i, j + 1, k] - w[i, j, k]) * rdy)
                if k + 1 < n2 and i + 1 < n0:
                    szx[i, j, k] = 0.5 * ((w[i + 1, j, k] - w[i, j, k]) * rdx
                                          + (u[i, j, k + 1] - u[i, j, k]) * rdz)
