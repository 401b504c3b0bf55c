"""Numba kernels of the tetrahedral myocardium (:mod:`solver.structure.solid`): forces, bound, stepping.

Linear tetrahedra, one deformation gradient per element ``F = sum_a x_a (x) grad_X phi_a``; per
element (reference volume ``V0``, unit reference fibre ``f``, ``E = (F^T F - I) / 2``)::

    Q     = b_f E_ff^2 + b_t |E_T|^2 + 2 b_fs |P_T E f|^2        (Guccione et al. 1991/1995)
    W     = C / 2 (exp(Q) - 1) + kappa / 2 (J - 1)^2             (J = det F; or per node, below)
    S     = C exp(Q) D0 E,   D0 E = b_f E_ff f f^T + b_t E_T + b_fs (a f^T + f a^T),  a = P_T E f
    P     = F S + p_e cof F                                      (first Piola-Kirchhoff)
    P_act = J T_a / lam^2 (F f) (x) f,   lam = |F f|     (Cauchy sigma = T_a f_c f_c^T, f_c = F f / lam)
    f_a   = -V0 (P + P_act) grad_X phi_a                         (nodal force; sums to zero per element)

with ``P_T = I - f f^T`` and ``E_T = P_T E P_T``. Parameters ``p = (C [Pa], b_f, b_t, b_fs, kappa [Pa])``.
Volumetric term: per element (``nodal = 0``: ``p_e = kappa (J_e - 1)``) or per node (``nodal = 1``,
the averaged nodal pressure tetrahedron of Bonet & Burton 1998, Commun Numer Meth Eng 14:437, DOI
10.1002/(SICI)1099-0887(199805)14:5<437::AID-CNM162>3.0.CO;2-W, which relieves the volumetric
locking of linear tets): ``U = sum_n V0_n kappa / 2 (J_n - 1)^2`` with the nodal volume ratio
``J_n = sum_{e ni n} V0_e J_e / 4 / V0_n``, ``p_n = kappa (J_n - 1)``, ``p_e`` = mean of its 4 ``p_n``
(exactly ``-dU/dx``).

Stability bound (``solid_forces(..., want_bound=1)``, in the same pass as the forces): for each
element an upper bound ``lam_e`` of the largest eigenvalue of ``M_e^-1 K_e`` (``M_e = rho V0 / 4``
per node, so ``M = sum M_e``; then ``lam_max(M^-1 K) <= max_e lam_e``)::

    lam_e = 4 / rho * [ A_e gamma_e + kappa sum_a |cof(F) g_a|^2 ]
    A_e   = max(lam_max(S), 0) + s^2 C exp(Q) (max(b_f, b_t, b_fs) + 2 |D0 E|^2)
            + 2 |p_e| s + T_a (|cof F| / lam + 3 J / lam^2)

(``s^2 >= lam_max(F^T F)`` and ``lam_max(S)`` bounded by Gershgorin's rows, ``gamma_e =
lam_max(sum_a g_a g_a^T)``): the geometric stiffness, the material tangent of the Fung part, the
curvature of ``J`` (``|d^2 J| <= 2 s``) times the pressure and the derivative of the active stress,
each bounded in the Frobenius norm of ``dF``; with per-element pressures the dilatational term
``kappa (cof F : dF)^2`` exactly by Cauchy-Schwarz over the nodes (``kappa sum_a |cof(F) g_a|^2``).

With nodal pressures the dilatational stiffness ``K_J = kappa sum_n V0_n b_n b_n^T`` (``b_n = dJ_n/dx``,
``b_nk = sum_{e ni n,k} V0_e / (4 V0_n) cof(F_e) g_ek``) couples the elements through the nodes, and its
own bound replaces the element term (``lam_max(M^-1 (K_J + K_rest)) <= lam_max(M^-1 K_J) + max_e
lam_e``, both operators symmetric in the M inner product; :func:`nodal_volume_bound`, called after the
forces pass with its ``cofs``): ``lam_max(M^-1 K_J)`` is that of the n x n node operator
``G_nm = kappa sqrt(V0_n V0_m) sum_k b_nk . b_mk / (rho V0_k)``, and ``|G| <= G^ = kappa sqrt(V0_n V0_m)
sum_k |b_nk| |b_mk| / (rho V0_k)`` entrywise, so by Perron-Frobenius and Collatz-Wielandt
``lam_max(G) <= rho(G^) <= max_n (G^ u)_n / u_n`` for ANY positive u: a guaranteed bound at every
step, which a few power steps ``u <- G^ u`` (warm started from the last call) tighten towards
``rho(G^)``. Measured true limit / bound of the step (``2 / sqrt(lam)``): 1 mm Kuhn slab at rest
1.37 (1.87 with the element term), at T_a = 40 kPa 1.49 (1.96); LV wall of ``left_heart(spacing_mm=
2.5)`` (47k tets, base clamped) at rest 1.62 (3.76), at T_a = 20 kPa 1.91 (3.88).

Serial loops (element forces scatter into nodes); no allocation inside the loops. Cost on one core
of the shared 2-core machine (min of 5): ~0.1-0.15 us per tet and force evaluation (9.6k-tet slab
1.1 ms, 12.3k-tet LV shell 1.8 ms); the forces + bound pass ~2x that, plus ~1x for the nodal
volume bound (4 Collatz-Wielandt steps; 47k tets: ~5 ms next to ~5 ms per force evaluation).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from solver.structure.kernels import verlet_kick, verlet_kick_drift


@njit(cache=True, inline="always")
def _scatter(f, tets, grads, e, scale, A):
    """``f[n] -= scale A grad(phi_a)`` for the four nodes ``n`` of element ``e`` (a stress ``A`` times
    the reference volume ``scale`` into nodal forces)."""
    for a in range(4):
        n = tets[e, a]
        g0, g1, g2 = grads[e, a, 0], grads[e, a, 1], grads[e, a, 2]
        for i in range(3):
            f[n, i] -= scale * (A[i, 0] * g0 + A[i, 1] * g1 + A[i, 2] * g2)


@njit(cache=True, inline="always")
def _sym3_max_eig(a00, a11, a22, a01, a02, a12):
    """Upper bound of the largest eigenvalue of a symmetric 3 x 3 matrix (Gershgorin rows; exact for a
    diagonal matrix, and a quarter of the cost of the trigonometric closed form)."""
    b01, b02, b12 = abs(a01), abs(a02), abs(a12)
    return max(a00 + b01 + b02, max(a11 + b01 + b12, a22 + b02 + b12))


@njit(cache=True, inline="always")
def _element(x, tets, grads, e, F, cof):
    """F (3, 3) and cof F (3, 3) of element e; returns J = det F."""
    for i in range(3):
        for j in range(3):
            s = 0.0
            for a in range(4):
                s += x[tets[e, a], i] * grads[e, a, j]
            F[i, j] = s
    cof[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
    cof[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
    cof[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
    cof[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
    cof[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
    cof[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
    cof[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
    cof[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
    cof[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    return F[0, 0] * cof[0, 0] + F[0, 1] * cof[0, 1] + F[0, 2] * cof[0, 2]


@njit(cache=True, inline="always")
def _fung(F, fb, p, E, D):
    """Green strain E and D = D0 E (3, 3) of the Fung part; returns Q."""
    bf, bt, bfs = p[1], p[2], p[3]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += F[k, i] * F[k, j]
            E[i, j] = 0.5 * (s - (1.0 if i == j else 0.0))
    ef0 = E[0, 0] * fb[0] + E[0, 1] * fb[1] + E[0, 2] * fb[2]
    ef1 = E[1, 0] * fb[0] + E[1, 1] * fb[1] + E[1, 2] * fb[2]
    ef2 = E[2, 0] * fb[0] + E[2, 1] * fb[1] + E[2, 2] * fb[2]
    eff = fb[0] * ef0 + fb[1] * ef1 + fb[2] * ef2
    a0, a1, a2 = ef0 - eff * fb[0], ef1 - eff * fb[1], ef2 - eff * fb[2]
    ee = 0.0
    for i in range(3):
        for j in range(3):
            ee += E[i, j] * E[i, j]
    ef2n = ef0 * ef0 + ef1 * ef1 + ef2 * ef2
    aa = a0 * a0 + a1 * a1 + a2 * a2
    et2 = ee - 2.0 * ef2n + eff * eff  # |P_T E P_T|^2
    q = bf * eff * eff + bt * et2 + 2.0 * bfs * aa
    ef = (ef0, ef1, ef2)
    av = (a0, a1, a2)
    for i in range(3):
        for j in range(3):
            ff = fb[i] * fb[j]
            et = E[i, j] - fb[i] * ef[j] - ef[i] * fb[j] + eff * ff
            D[i, j] = bf * eff * ff + bt * et + bfs * (av[i] * fb[j] + fb[i] * av[j])
    return q


@njit(cache=True)
def solid_forces(x, tets, grads, vol0, gamma, fib, p, density, passive, Ta, nodal, vn0, pn, cofs, bw,
                 want_bound, f, stats):
    """Nodal forces into ``f`` (n, 3), N: the passive ``-dE/dx`` if ``passive`` (an int, != 0) plus the
    active fibre stress of ``Ta`` (Pa per element; length 0: none). The volumetric term per element
    (``nodal == 0``) or per node (``nodal != 0``; ``vn0`` the nodal reference volumes). Work arrays:
    ``pn`` (n,), ``cofs`` (m, 3, 3), ``bw`` (m, 3). Returns the passive energy (J); ``stats[0]`` = the
    smallest J = det F over the elements and, if ``want_bound`` (and ``passive``), ``stats[2]`` = the
    upper bound of ``lam_max(M^-1 K)`` (1/s^2) of the module docstring (``gamma`` per element,
    ``density`` kg/m^3)."""
    f[:] = 0.0
    F = np.empty((3, 3))
    E = np.empty((3, 3))
    D = np.empty((3, 3))
    P = np.empty((3, 3))
    C, kappa = p[0], p[4]
    dmax = max(p[1], max(p[2], p[3]))
    active = Ta.shape[0] > 0
    bound = passive != 0 and want_bound != 0
    do_nodal = passive != 0 and nodal != 0
    energy = 0.0
    jmin = np.inf
    if do_nodal:
        pn[:] = 0.0
    for e in range(tets.shape[0]):
        cof = cofs[e]
        J = _element(x, tets, grads, e, F, cof)
        jmin = min(jmin, J)
        fb = fib[e]
        v = vol0[e]
        P[:] = 0.0
        if passive != 0:
            q = _fung(F, fb, p, E, D)
            eq = math.exp(q)
            energy += v * 0.5 * C * (eq - 1.0)
            pv = 0.0
            if do_nodal:
                w = 0.25 * v * J
                for a in range(4):
                    pn[tets[e, a]] += w
            else:
                energy += v * 0.5 * kappa * (J - 1.0) ** 2
                pv = kappa * (J - 1.0)
            ce = C * eq
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for k in range(3):
                        s += F[i, k] * D[k, j]
                    P[i, j] = ce * s + pv * cof[i, j]
            if bound:
                dd = 0.0
                for i in range(3):
                    for j in range(3):
                        dd += D[i, j] * D[i, j]
                smax = max(ce * _sym3_max_eig(D[0, 0], D[1, 1], D[2, 2], D[0, 1], D[0, 2], D[1, 2]), 0.0)
                c00 = F[0, 0] ** 2 + F[1, 0] ** 2 + F[2, 0] ** 2
                c11 = F[0, 1] ** 2 + F[1, 1] ** 2 + F[2, 1] ** 2
                c22 = F[0, 2] ** 2 + F[1, 2] ** 2 + F[2, 2] ** 2
                c01 = F[0, 0] * F[0, 1] + F[1, 0] * F[1, 1] + F[2, 0] * F[2, 1]
                c02 = F[0, 0] * F[0, 2] + F[1, 0] * F[1, 2] + F[2, 0] * F[2, 2]
                c12 = F[0, 1] * F[0, 2] + F[1, 1] * F[1, 2] + F[2, 1] * F[2, 2]
                s2 = max(_sym3_max_eig(c00, c11, c22, c01, c02, c12), 0.0)
                bw[e, 1] = math.sqrt(s2)
                bw[e, 0] = smax + s2 * ce * (dmax + 2.0 * dd) + 2.0 * abs(pv) * bw[e, 1]  # pv = 0: nodal
                vt = 0.0
                if not do_nodal:  # nodal: the dilatational term is bounded by nodal_volume_bound
                    for a in range(4):
                        g0, g1, g2 = grads[e, a, 0], grads[e, a, 1], grads[e, a, 2]
                        for i in range(3):
                            t = cof[i, 0] * g0 + cof[i, 1] * g1 + cof[i, 2] * g2
                            vt += t * t
                bw[e, 2] = vt
        if active and Ta[e] != 0.0:
            w0 = F[0, 0] * fb[0] + F[0, 1] * fb[1] + F[0, 2] * fb[2]
            w1 = F[1, 0] * fb[0] + F[1, 1] * fb[1] + F[1, 2] * fb[2]
            w2 = F[2, 0] * fb[0] + F[2, 1] * fb[1] + F[2, 2] * fb[2]
            l2 = w0 * w0 + w1 * w1 + w2 * w2
            c = J * Ta[e] / l2
            for j in range(3):
                P[0, j] += c * w0 * fb[j]
                P[1, j] += c * w1 * fb[j]
                P[2, j] += c * w2 * fb[j]
            if bound:
                cn = 0.0
                for i in range(3):
                    for j in range(3):
                        cn += cof[i, j] * cof[i, j]
                bw[e, 0] += abs(Ta[e]) * (math.sqrt(cn / l2) + 3.0 * abs(J) / l2)
        _scatter(f, tets, grads, e, v, P)
    if do_nodal:
        for i in range(pn.shape[0]):
            d = pn[i] / vn0[i] - 1.0
            energy += 0.5 * kappa * vn0[i] * d * d
            pn[i] = kappa * d
    lam = 0.0
    if do_nodal or bound:
        for e in range(tets.shape[0]):
            pv = 0.0
            if do_nodal:
                pv = 0.25 * (pn[tets[e, 0]] + pn[tets[e, 1]] + pn[tets[e, 2]] + pn[tets[e, 3]])
                cof = cofs[e]
                vp = vol0[e] * pv
                _scatter(f, tets, grads, e, vp, cof)
            if bound:
                lam = max(lam, 4.0 / density * ((bw[e, 0] + 2.0 * abs(pv) * bw[e, 1]) * gamma[e]
                                                + kappa * bw[e, 2]))
    stats[0] = jmin
    stats[2] = lam
    return energy


@njit(cache=True)
def verlet_substeps(x, v, f, f_ext, inv_mass, damping, dt, nsub, tets, grads, vol0, gamma, fib, p, density,
                    Ta, nodal, vn0, pn, cofs, bw, stats):
    """``nsub`` velocity-Verlet substeps of ``m x'' = F_int(x) + F_act(x) + F_ext - damping m x'``.

    As :func:`solver.structure.kernels.verlet_substeps`: damping trapezoidal (never destabilising),
    nodes with ``inv_mass == 0`` clamped, ``f`` holding ``F_int + F_act`` at ``x`` on entry and at the
    final positions on exit, ``f_ext`` and ``Ta`` constant. Stops early when the energy is not finite
    or an element is inverted (``J <= 0``). Returns the number of substeps done; ``stats[0]`` = min J,
    ``stats[1]`` = the final passive energy.
    """
    for s in range(nsub):
        verlet_kick_drift(x, v, f, f_ext, inv_mass, damping, dt)
        energy = solid_forces(x, tets, grads, vol0, gamma, fib, p, density, 1, Ta, nodal, vn0, pn, cofs,
                              bw, 0, f, stats)
        stats[1] = energy
        verlet_kick(v, f, f_ext, inv_mass, damping, dt)
        if not (math.isfinite(energy) and stats[0] > 0.0):
            return s + 1
    return nsub


@njit(cache=True)
def nodal_volume_bound(tets, grads, vol0, vn0, cofs, pidx, pown, pk, kappa, density, iters, b, nb, u, t, gu):
    """Upper bound (1/s^2) of ``lam_max(M^-1 K_J)``, ``K_J = kappa sum_n V0_n b_n b_n^T`` the
    dilatational stiffness of the nodal volume penalty (``b_n = dJ_n/dx``, from ``cofs`` of the last
    forces pass), by Collatz-Wielandt on the node-by-node operator (module docstring).

    Pairs ``p`` = (node ``pown[p]``, node ``pk[p]`` of its patch), ``pidx[e, a, c]`` the pair of element
    e's local nodes (a, c). ``u`` (n,) positive, the warm start (updated, normalised to max 1); ``iters``
    >= 1 Collatz-Wielandt steps, the smallest of their bounds returned. Work arrays ``b`` (P, 3),
    ``nb`` (P,), ``t``, ``gu`` (n,)."""
    b[:] = 0.0
    for e in range(tets.shape[0]):
        cof = cofs[e]
        for c in range(4):
            g0, g1, g2 = grads[e, c, 0], grads[e, c, 1], grads[e, c, 2]
            t0 = cof[0, 0] * g0 + cof[0, 1] * g1 + cof[0, 2] * g2
            t1 = cof[1, 0] * g0 + cof[1, 1] * g1 + cof[1, 2] * g2
            t2 = cof[2, 0] * g0 + cof[2, 1] * g1 + cof[2, 2] * g2
            for a in range(4):
                w = 0.25 * vol0[e] / vn0[tets[e, a]]
                q = pidx[e, a, c]
                b[q, 0] += w * t0
                b[q, 1] += w * t1
                b[q, 2] += w * t2
    for q in range(b.shape[0]):
        nb[q] = math.sqrt(b[q, 0] * b[q, 0] + b[q, 1] * b[q, 1] + b[q, 2] * b[q, 2])
    n = u.shape[0]
    c0 = kappa / density
    best = np.inf
    for _ in range(iters):
        t[:] = 0.0
        for q in range(nb.shape[0]):
            i = pown[q]
            t[pk[q]] += nb[q] * math.sqrt(vn0[i]) * u[i]
        gu[:] = 0.0
        for q in range(nb.shape[0]):
            k = pk[q]
            gu[pown[q]] += nb[q] * t[k] / vn0[k]
        r = 0.0
        gmax = 0.0
        for i in range(n):
            g = c0 * math.sqrt(vn0[i]) * gu[i]
            r = max(r, g / u[i])
            gu[i] = g
            gmax = max(gmax, g)
        if not math.isfinite(gmax):
            return np.nan
        best = min(best, r)
        if gmax <= 0.0:
            break
        for i in range(n):
            u[i] = max(gu[i] / gmax, 1e-6)
    return best
