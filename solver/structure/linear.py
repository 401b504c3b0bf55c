"""Assembled tangent system of the implicit spring network and its sparse factorisation, used as the
(lagged) preconditioner of the implicit step's CG.

The system of one Newton iteration (:func:`solver.structure.kernels.implicit_step`) is
``J = mcoef M + kcoef K`` with ``K`` the projected tangent of :func:`~solver.structure.kernels.
tangent_stiffness`: 3 x 3 blocks ``k0 I + k1 d d^T`` per edge (on ``p_i - p_j``), ``coef g_m g_n^T`` per
hinge and node pair of its four nodes, and the dense volume term ``kV / V0 gV gV^T`` (left out of the
assembled matrix: the CG keeps it through the matrix-free product). Rows and columns of clamped
nodes are the identity (scaled by the node mass), which the CG never sees (it works on the free nodes).

The sparsity pattern is fixed by the mesh (node pairs of the edges and of the hinges' opposite nodes)
and built once (:class:`TangentPattern`); only the values change (:func:`assemble_blocks`).
:class:`FactorisedPreconditioner` factorises ``J`` with SuperLU (``scipy.sparse.linalg.splu``, symmetric
mode, a minimum-degree ordering of the node graph, no pivoting: ``J`` is symmetric positive definite) and
hands the factors to the Numba CG as 3 x 3 blocks of ``L`` in ``J = L D L^T`` (:func:`apply_lu`), so
the whole Newton step stays in one kernel. A factorisation of a former step's ``J`` is the exact
inverse of a nearby matrix: the CG on the current system then needs one or two iterations, and the
factorisation is redone only when it needs more (``SpringNetwork(refactor_iterations=...)``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.sparse.linalg import splu


class TangentPattern:
    """Block (3 x 3) sparsity pattern of ``J`` on a mesh: BSR ``indptr`` / ``indices`` (block rows and
    columns sorted), the block of each node's diagonal ``diag``, of each edge's (i, j) and (j, i) pairs
    ``edge_ij`` / ``edge_ji``, of each hinge's 16 node pairs ``hinge`` (H, 4, 4), and each block's row
    and column node ``row`` / ``col``."""

    def __init__(self, n_nodes: int, edges: np.ndarray, hinges: np.ndarray):
        n = int(n_nodes)
        self.n_nodes = n
        pairs = [np.stack([np.arange(n), np.arange(n)], axis=1), edges, edges[:, ::-1]]
        if len(hinges):
            for a in range(4):
                for b in range(4):
                    if a != b:
                        pairs.append(hinges[:, [a, b]])
        allp = np.concatenate(pairs).astype(np.int64)
        keys = np.unique(allp[:, 0] * n + allp[:, 1])
        self.row = (keys // n).astype(np.int64)
        self.col = (keys % n).astype(np.int64)
        self.indices = self.col.astype(np.int32)
        self.indptr = np.searchsorted(self.row, np.arange(n + 1)).astype(np.int32)
        self._keys = keys

        def block(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return np.searchsorted(keys, a.astype(np.int64) * n + b).astype(np.int64)

        self.diag = block(np.arange(n), np.arange(n))
        self.edge_ij = block(edges[:, 0], edges[:, 1])
        self.edge_ji = block(edges[:, 1], edges[:, 0])
        self.hinge = np.zeros((len(hinges), 4, 4), dtype=np.int64)
        for a in range(4):
            for b in range(4):
                self.hinge[:, a, b] = block(hinges[:, a], hinges[:, b])
        self.data = np.zeros((len(keys), 3, 3))

    @property
    def n_blocks(self) -> int:
        return len(self._keys)

    def matrix(self) -> sp.csc_matrix:
        """The current values as a CSC matrix (3N x 3N)."""
        n3 = 3 * self.n_nodes
        return sp.bsr_matrix((self.data, self.indices, self.indptr), shape=(n3, n3)).tocsc()


@njit(cache=True)
def assemble_blocks(data, diag, edge_ij, edge_ji, hinge, row, col, edges, ek, ed, hinges, hk, hg, mass,
                    inv_mass, mcoef, kcoef):
    """``data`` (B, 3, 3) = the blocks of ``mcoef M + kcoef K`` (volume term left out) from the
    coefficients of :func:`solver.structure.kernels.tangent_stiffness` (``ek, ed, hg, hk``); blocks in a
    clamped node's row or column are zero, its diagonal block ``m_i I``."""
    for b in range(data.shape[0]):
        for r in range(3):
            for s in range(3):
                data[b, r, s] = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        k0 = kcoef * ek[e, 0]
        k1 = kcoef * ek[e, 1]
        bi, bj, bij, bji = diag[i], diag[j], edge_ij[e], edge_ji[e]
        for r in range(3):
            for s in range(3):
                v = k1 * ed[e, r] * ed[e, s] + (k0 if r == s else 0.0)
                data[bi, r, s] += v
                data[bj, r, s] += v
                data[bij, r, s] -= v
                data[bji, r, s] -= v
    for h in range(hinges.shape[0]):
        coef = kcoef * hk[h]
        if coef == 0.0:
            continue
        for m in range(4):
            for q in range(4):
                b = hinge[h, m, q]
                for r in range(3):
                    for s in range(3):
                        data[b, r, s] += coef * hg[h, m, r] * hg[h, q, s]
    for b in range(data.shape[0]):
        i, j = row[b], col[b]
        if inv_mass[i] <= 0.0 or inv_mass[j] <= 0.0:
            for r in range(3):
                for s in range(3):
                    data[b, r, s] = 0.0
            if i == j:
                for r in range(3):
                    data[b, r, r] = mass[i] if mass[i] > 0.0 else 1.0
        elif i == j:
            for r in range(3):
                data[b, r, r] += mcoef * mass[i]


#: the factors' tuple when there are none (:func:`solver.structure.kernels._precondition` tests
#: ``lu[0]`` for emptiness): the same types as :attr:`FactorisedPreconditioner.arrays`
NO_FACTORS = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros((0, 3, 3), np.float32),
              np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros((0, 3)))


@njit(cache=True)
def apply_lu(r, z, lu):
    """``z = J0^-1 r`` (r, z (N, 3)) with the factors of ``P J0 P^T = L D L^T``, ``P`` a node permutation
    (new node ``a`` is node ``order[a]``) and ``L`` (unit lower) stored by 3 x 3 node blocks: block-CSR
    ``lp`` (N + 1), ``li`` (B,), ``lx`` (B, 3, 3), the diagonal block (unit lower) last in each block row;
    ``d`` (N, 3) the diagonal of ``D``. ``tmp`` (N, 3) scratch. ``lu = (lp, li, lx, d, order, tmp)``
    (:attr:`FactorisedPreconditioner.arrays`)."""
    lp, li, lx, d, order, tmp = lu
    n = lp.shape[0] - 1
    for a in range(n):
        o = order[a]
        for k in range(3):
            tmp[a, k] = r[o, k]
    for a in range(n):  # L y = P r
        y0, y1, y2 = tmp[a, 0], tmp[a, 1], tmp[a, 2]
        end = lp[a + 1] - 1
        for t in range(lp[a], end):
            b = li[t]
            t0, t1, t2 = tmp[b, 0], tmp[b, 1], tmp[b, 2]
            y0 -= lx[t, 0, 0] * t0 + lx[t, 0, 1] * t1 + lx[t, 0, 2] * t2
            y1 -= lx[t, 1, 0] * t0 + lx[t, 1, 1] * t1 + lx[t, 1, 2] * t2
            y2 -= lx[t, 2, 0] * t0 + lx[t, 2, 1] * t1 + lx[t, 2, 2] * t2
        y1 -= lx[end, 1, 0] * y0
        y2 -= lx[end, 2, 0] * y0 + lx[end, 2, 1] * y1
        tmp[a, 0] = y0
        tmp[a, 1] = y1
        tmp[a, 2] = y2
    for a in range(n):
        for k in range(3):
            tmp[a, k] /= d[a, k]
    for a in range(n - 1, -1, -1):  # L^T w = D^-1 y: w_a final once the later rows have scattered into it
        end = lp[a + 1] - 1
        w2 = tmp[a, 2]
        w1 = tmp[a, 1] - lx[end, 2, 1] * w2
        w0 = tmp[a, 0] - lx[end, 1, 0] * w1 - lx[end, 2, 0] * w2
        tmp[a, 0] = w0
        tmp[a, 1] = w1
        tmp[a, 2] = w2
        for t in range(lp[a], end):
            b = li[t]
            tmp[b, 0] -= lx[t, 0, 0] * w0 + lx[t, 1, 0] * w1 + lx[t, 2, 0] * w2
            tmp[b, 1] -= lx[t, 0, 1] * w0 + lx[t, 1, 1] * w1 + lx[t, 2, 1] * w2
            tmp[b, 2] -= lx[t, 0, 2] * w0 + lx[t, 1, 2] * w1 + lx[t, 2, 2] * w2
    for a in range(n):
        o = order[a]
        for k in range(3):
            z[o, k] = tmp[a, k]


class FactorisedPreconditioner:
    """Sparse LU factors of ``J = mcoef M + kcoef K`` (without the volume term) for the Numba CG.

    ``factorise(...)`` assembles ``J`` from the tangent coefficients and factorises it; ``arrays`` are
    the factors as the kernel takes them (``lp, li, lx, d, order, tmp``: :func:`apply_lu`);
    ``nnz_factors`` the entries of ``L``'s 3 x 3 blocks;
    ``key`` the (mcoef, kcoef) it was built for; ``factorisations`` counts them."""

    def __init__(self, n_nodes: int, edges: np.ndarray, hinges: np.ndarray):
        self.pattern = TangentPattern(n_nodes, edges, hinges)
        self.order: np.ndarray | None = None  # node ordering, on the first factorisation
        self.arrays: tuple[np.ndarray, ...] | None = None
        self.key = (np.nan, np.nan)
        self.factorisations = 0
        self.nnz_factors = 0

    def factorise(self, mcoef: float, kcoef: float, edges, ek, ed, hinges, hk, hg, mass, inv_mass) -> None:
        p = self.pattern
        assemble_blocks(p.data, p.diag, p.edge_ij, p.edge_ji, p.hinge, p.row, p.col, edges, ek, ed, hinges,
                        hk, hg, mass, inv_mass, mcoef, kcoef)
        n = p.n_nodes
        if self.order is None:  # minimum degree of the node graph (once per mesh): L keeps 3 x 3 blocks
            graph = sp.csc_matrix((np.where(p.row == p.col, 100.0, 1.0), (p.row, p.col)), shape=(n, n))
            self.order = np.argsort(splu(graph, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                         options=dict(SymmetricMode=True)).perm_c).astype(np.int64)
        q = (3 * self.order[:, None] + np.arange(3)).ravel()
        lu = splu(p.matrix()[q][:, q].tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                  options=dict(SymmetricMode=True))
        if not (np.array_equal(lu.perm_r, np.arange(3 * n)) and np.array_equal(lu.perm_c, np.arange(3 * n))):
            raise RuntimeError("the symmetric factorisation pivoted (J is not positive definite?)")
        low = sp.bsr_matrix(sp.tril(lu.L, k=0, format="csr"), blocksize=(3, 3))  # U = D L^T: only L kept
        low.sort_indices()
        lp, li = low.indptr.astype(np.int64), low.indices.astype(np.int32)
        if not np.array_equal(li[lp[1:] - 1], np.arange(n)):
            raise RuntimeError("a block row of L does not end with its diagonal block")
        # float32 blocks, int32 indices (sums in float64): the triangular sweeps are bound by memory
        # traffic, and a preconditioner needs no more than single precision
        self.arrays = (lp, li, low.data.astype(np.float32), lu.U.diagonal().reshape(n, 3).astype(np.float64),
                       self.order, np.zeros((n, 3)))
        self.nnz_factors = int(low.data.size)
        self.key = (float(mcoef), float(kcoef))
        self.factorisations += 1
