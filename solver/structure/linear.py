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
mode, a METIS nested-dissection ordering of the node graph (``pymetis``), no pivoting: ``J`` is symmetric
positive definite) and hands the factors to the Numba CG as the supernodes of ``L`` in ``J = L D L^T``
(runs of nodes whose columns share their rows below, each a dense float32 panel: :func:`apply_lu`), so
the whole Newton step stays in one kernel. A factorisation of a former step's ``J`` is the exact
inverse of a nearby matrix: the CG on the current system then needs one or two iterations, and the
factorisation is redone only when it needs more (``SpringNetwork(refactor_iterations=...)``).
"""

from __future__ import annotations

import numpy as np
import pymetis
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
NO_FACTORS = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int64),
              np.zeros(0, np.float32), np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros((0, 3)))


@njit(cache=True, fastmath=True)
def apply_lu(r, z, lu):
    """``z = J0^-1 r`` (r, z (N, 3)) with the factors of ``P J0 P^T = L D L^T``, ``P`` a node permutation
    (new node ``a`` is node ``order[a]``), ``L`` unit lower, ``d`` (N, 3) the diagonal of ``D``.

    ``L`` is stored by supernodes: runs of consecutive (new) nodes ``sn[s] .. sn[s + 1] - 1`` whose
    columns share the rows below the run (``rows[rp[s]:rp[s + 1]]``, node indices, sorted), each as
    dense float32 values from ``vals[vp[s]]`` on: with ``W = 3 (sn[s + 1] - sn[s])`` its scalar
    columns and ``M = 3 (rp[s + 1] - rp[s])`` its scalar rows below, first the strictly lower triangle
    of its diagonal part by rows (row ``i`` holds columns ``0 .. i - 1``, ``W (W - 1) / 2`` values),
    then the ``M x W`` panel by rows (node row ``q``'s three rows are ``3 q .. 3 q + 2``). The forward
    sweep solves each triangle and subtracts panel x its solution from the rows below; the backward
    sweep subtracts panel^T x those rows, then solves the transposed triangle: contiguous dot
    products and updates (float64 sums) that vectorise, instead of gathers by 3 x 3 block.
    ``tmp`` (N, 3) scratch. ``lu = (sn, rp, rows, vp, vals, d, order, tmp)``
    (:attr:`FactorisedPreconditioner.arrays`)."""
    sn, rp, rows, vp, vals, d, order, tmp = lu
    n = order.shape[0]
    x = tmp.reshape(3 * n)
    for a in range(n):
        o = order[a]
        for k in range(3):
            tmp[a, k] = r[o, k]
    for s in range(sn.shape[0] - 1):  # L y = P r, supernode by supernode
        c0 = 3 * sn[s]
        w = 3 * sn[s + 1] - c0
        r0 = rp[s]
        m = rp[s + 1] - r0
        xs = x[c0:c0 + w]
        base = vp[s]
        for i in range(1, w):
            row = vals[base + i * (i - 1) // 2:base + i * (i + 1) // 2]
            acc = 0.0
            for j in range(i):
                acc += row[j] * xs[j]
            xs[i] -= acc
        pb = base + w * (w - 1) // 2
        if w == 3:  # a single node (about half the supernodes): 3 x 3 blocks, no inner loop
            x0, x1, x2 = xs[0], xs[1], xs[2]
            pan = vals[pb:pb + 9 * m]
            for q in range(m):
                b = rows[r0 + q]
                tmp[b, 0] -= pan[9 * q] * x0 + pan[9 * q + 1] * x1 + pan[9 * q + 2] * x2
                tmp[b, 1] -= pan[9 * q + 3] * x0 + pan[9 * q + 4] * x1 + pan[9 * q + 5] * x2
                tmp[b, 2] -= pan[9 * q + 6] * x0 + pan[9 * q + 7] * x1 + pan[9 * q + 8] * x2
            continue
        for q in range(m):
            o = pb + 3 * q * w
            p0 = vals[o:o + w]
            p1 = vals[o + w:o + 2 * w]
            p2 = vals[o + 2 * w:o + 3 * w]
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            for j in range(w):
                xj = xs[j]
                a0 += p0[j] * xj
                a1 += p1[j] * xj
                a2 += p2[j] * xj
            b = rows[r0 + q]
            tmp[b, 0] -= a0
            tmp[b, 1] -= a1
            tmp[b, 2] -= a2
    for a in range(n):
        for k in range(3):
            tmp[a, k] /= d[a, k]
    for s in range(sn.shape[0] - 2, -1, -1):  # L^T w = D^-1 y: the rows below a supernode are final
        c0 = 3 * sn[s]
        w = 3 * sn[s + 1] - c0
        r0 = rp[s]
        m = rp[s + 1] - r0
        xs = x[c0:c0 + w]
        base = vp[s]
        pb = base + w * (w - 1) // 2
        for q in range(m):
            o = pb + 3 * q * w
            p0 = vals[o:o + w]
            p1 = vals[o + w:o + 2 * w]
            p2 = vals[o + 2 * w:o + 3 * w]
            b = rows[r0 + q]
            g0, g1, g2 = tmp[b, 0], tmp[b, 1], tmp[b, 2]
            for j in range(w):
                xs[j] -= g0 * p0[j] + g1 * p1[j] + g2 * p2[j]
        for i in range(w - 1, 0, -1):
            row = vals[base + i * (i - 1) // 2:base + i * (i + 1) // 2]
            g = xs[i]
            for j in range(i):
                xs[j] -= g * row[j]
    for a in range(n):
        o = order[a]
        for k in range(3):
            z[o, k] = tmp[a, k]


def nested_dissection(n_nodes: int, row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Fill-reducing node ordering of the graph with edges ``(row, col)`` (both directions; the
    diagonal may be in): METIS multilevel nested dissection (``order[a]`` is the node put at ``a``)."""
    off = row != col
    g = sp.csr_matrix((np.ones(int(off.sum()), np.int8), (row[off], col[off])), shape=(n_nodes, n_nodes))
    perm, _iperm = pymetis.nested_dissection(adjacency=pymetis.CSRAdjacency(
        adj_starts=g.indptr.astype(np.int64), adjacent=g.indices.astype(np.int64)))
    return np.asarray(perm, dtype=np.int64)


def elimination_tree(lp: np.ndarray, li: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``parent`` (N,) of each node column of ``L`` in the elimination tree (its first row below the
    diagonal; -1 at a root) and ``count`` (N,), the blocks of each column (the diagonal one included),
    from ``L``'s pattern by 3 x 3 node blocks (block-CSR ``lp, li``)."""
    n = len(lp) - 1
    brow = np.repeat(np.arange(n), np.diff(lp))
    bcol = li.astype(np.int64)
    below = brow > bcol
    parent = np.full(n, n, np.int64)
    np.minimum.at(parent, bcol[below], brow[below])
    parent[parent == n] = -1
    return parent, np.bincount(bcol, minlength=n)


def postorder(parent: np.ndarray) -> np.ndarray:
    """A postorder of the forest ``parent`` (children in increasing order before their parent): an
    ordering with the same factor, in which each subtree's nodes are consecutive."""
    n = len(parent)
    kids: list[list[int]] = [[] for _ in range(n)]
    roots: list[int] = []
    for j, pj in enumerate(parent.tolist()):
        (kids[pj] if pj >= 0 else roots).append(j)
    out: list[int] = []
    for r in roots:
        stack = [(r, 0)]
        while stack:
            v, i = stack.pop()
            if i < len(kids[v]):
                stack.append((v, i + 1))
                stack.append((kids[v][i], 0))
            else:
                out.append(v)
    return np.array(out, dtype=np.int64)


def supernodes(parent: np.ndarray, count: np.ndarray, relax: float = 0.1) -> np.ndarray:
    """Supernode boundaries ``sn`` (S + 1,) of :func:`apply_lu` from the elimination tree: the
    fundamental supernodes (node ``j + 1`` joins ``j``'s when it is ``j``'s parent and its column has
    ``j``'s rows less ``j + 1``), each merged into the run before it when the run's last node has it as
    parent and the merged panel stores at most ``1 + relax`` times the blocks of ``L`` it holds (the
    rest explicit zeros): fewer, wider supernodes for a few padded zeros."""
    n = len(parent)
    j = np.arange(n - 1)
    new = np.ones(n, bool)
    new[1:] = ~((parent[j] == j + 1) & (count[j] == count[j + 1] + 1))
    starts = np.flatnonzero(new).tolist()
    out, g0, held = [0], 0, 0
    for a, b in zip(starts, [*starts[1:], n], strict=True):
        blocks = (b - a) * int(count[a]) - (b - a) * (b - a - 1) // 2
        if a > 0 and parent[a - 1] == a:
            w = b - g0
            if w * (w + 1) // 2 + w * (int(count[b - 1]) - 1) <= (1.0 + relax) * (held + blocks):
                held += blocks
                continue
        if a > 0:
            out.append(a)
        g0, held = a, blocks
    out.append(n)
    return np.array(out, dtype=np.int64)


def supernodal_factors(lp: np.ndarray, li: np.ndarray, lx: np.ndarray,
                       sn: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(sn, rp, rows, vp, vals)`` of :func:`apply_lu` from ``L`` by 3 x 3 node blocks (block-CSR
    ``lp, li``, values ``lx``) and the supernode boundaries ``sn`` (consecutive runs of nodes): each
    supernode's panel has the union of its columns' rows below it, zeros where a column has none."""
    n = len(lp) - 1
    brow = np.repeat(np.arange(n), np.diff(lp))
    bcol = li.astype(np.int64)
    ns = len(sn) - 1
    s = np.repeat(np.arange(ns), np.diff(sn))[bcol]  # supernode of each block
    c0, c1 = sn[s], sn[s + 1]
    off = brow >= c1  # in the panel (else in the diagonal triangle)
    keys = np.unique(s[off] * n + brow[off])
    rows = (keys % n).astype(np.int32)
    rp = np.searchsorted(keys // n, np.arange(ns + 1)).astype(np.int64)
    w = 3 * np.diff(sn)
    m = 3 * np.diff(rp)
    vp = np.zeros(ns + 1, np.int64)
    vp[1:] = np.cumsum(w * (w - 1) // 2 + m * w)
    vals = np.zeros(int(vp[-1]), np.float32)
    so, tri = s[off], ~off
    st = s[tri]
    q = np.searchsorted(keys, so * n + brow[off]) - rp[so]
    for a in range(3):
        for b in range(3):
            i = 3 * (brow[tri] - c0[tri]) + a
            k = 3 * (bcol[tri] - c0[tri]) + b
            low = k < i  # the unit diagonal and the zeros above it are not stored
            vals[vp[st][low] + i[low] * (i[low] - 1) // 2 + k[low]] = lx[tri][low, a, b]
            vals[vp[so] + w[so] * (w[so] - 1) // 2 + (3 * q + a) * w[so] + 3 * (bcol[off] - c0[off]) + b] = (
                lx[off, a, b])
    return sn, rp, rows, vp, vals


class FactorisedPreconditioner:
    """Sparse LU factors of ``J = mcoef M + kcoef K`` (without the volume term) for the Numba CG.

    ``factorise(...)`` assembles ``J`` from the tangent coefficients and factorises it; ``arrays`` are
    the factors as the kernel takes them (``sn, rp, rows, vp, vals, d, order, tmp``: :func:`apply_lu`);
    ``nnz_factors`` the entries of ``L``'s 3 x 3 blocks;
    ``key`` the (mcoef, kcoef) it was built for; ``factorisations`` counts them."""

    def __init__(self, n_nodes: int, edges: np.ndarray, hinges: np.ndarray):
        self.pattern = TangentPattern(n_nodes, edges, hinges)
        self.order: np.ndarray | None = None  # node ordering, on the first factorisation
        self._postordered = False  # order postordered along the elimination tree (first factors)
        self.arrays: tuple[np.ndarray, ...] | None = None
        self.key = (np.nan, np.nan)
        self.factorisations = 0
        self.nnz_factors = 0

    def factorise(self, mcoef: float, kcoef: float, edges, ek, ed, hinges, hk, hg, mass, inv_mass) -> None:
        p = self.pattern
        assemble_blocks(p.data, p.diag, p.edge_ij, p.edge_ji, p.hinge, p.row, p.col, edges, ek, ed, hinges,
                        hk, hg, mass, inv_mass, mcoef, kcoef)
        n = p.n_nodes
        if self.order is None:  # nested dissection of the node graph (once per mesh): L keeps 3 x 3 blocks
            self.order = nested_dissection(n, p.row, p.col)
        q = (3 * self.order[:, None] + np.arange(3)).ravel()
        lu = splu(p.matrix()[q][:, q].tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                  options=dict(SymmetricMode=True))
        if not (np.array_equal(lu.perm_r, np.arange(3 * n)) and np.array_equal(lu.perm_c, np.arange(3 * n))):
            raise RuntimeError("the symmetric factorisation pivoted (J is not positive definite?)")
        low = sp.tril(lu.L, k=0, format="csr")  # U = D L^T: only L kept
        d = lu.U.diagonal()
        blocks = sp.bsr_matrix(low, blocksize=(3, 3))
        blocks.sort_indices()
        lp, li = blocks.indptr.astype(np.int64), blocks.indices.astype(np.int32)
        parent, count = elimination_tree(lp, li)
        if not self._postordered:  # postorder the elimination tree (same factor renumbered): subtrees
            self._postordered = True  # consecutive, so that relaxed supernodes merge them
            post = postorder(parent)
            qp = (3 * post[:, None] + np.arange(3)).ravel()
            lowp = low[qp][:, qp] if not np.array_equal(post, np.arange(n)) else None
            if lowp is not None and sp.triu(lowp, k=1).nnz == 0:
                self.order, low, d = self.order[post], lowp.tocsr(), d[qp]
                blocks = sp.bsr_matrix(low, blocksize=(3, 3))
                blocks.sort_indices()
                lp, li = blocks.indptr.astype(np.int64), blocks.indices.astype(np.int32)
                parent, count = elimination_tree(lp, li)
        if not np.array_equal(li[lp[1:] - 1], np.arange(n)):
            raise RuntimeError("a block row of L does not end with its diagonal block")
        # float32 values, int32 rows (sums in float64): the sweeps stream L from memory, and a
        # preconditioner needs no more than single precision
        self.arrays = (*supernodal_factors(lp, li, blocks.data.astype(np.float32), supernodes(parent, count)),
                       d.reshape(n, 3).astype(np.float64), self.order, np.zeros((n, 3)))
        self.nnz_factors = int(blocks.data.size)
        self.key = (float(mcoef), float(kcoef))
        self.factorisations += 1
