"""The generalised winding number of points about a closed triangulated surface (the sum of the
signed solid angles of its faces, van Oosterom and Strackee 1983): 1 inside an outward-oriented
surface, -1 inside an inward-oriented one, 0 outside; and :func:`close_loops`, which closes the
boundary loops of an open surface (tubes, cavities with orifices) by fans so that it applies."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


def close_loops(nodes: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface with every boundary loop closed by a fan from the loop's centroid (oriented like
    the mesh), so that the result is closed for the winding number."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.minimum(e[:, 0], e[:, 1]) * len(nodes) + np.maximum(e[:, 0], e[:, 1])
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    bnd = e[cnt[inv] == 1]  # directed boundary edges a -> b
    nxt = dict(zip(bnd[:, 0].tolist(), bnd[:, 1].tolist(), strict=True))
    x = [np.asarray(nodes, dtype=float)]
    new_faces = [f]
    n_total = len(nodes)
    while nxt:
        start = next(iter(nxt))
        loop = [start]
        while True:
            b = nxt.pop(loop[-1])
            if b == start:
                break
            loop.append(b)
        ring = np.asarray(loop)
        x.append(nodes[ring].mean(axis=0)[None, :])
        c = n_total
        n_total += 1
        new_faces.append(np.stack([np.roll(ring, -1), ring, np.full(len(ring), c)], axis=1))
    return np.concatenate(x), np.concatenate(new_faces)


@njit(parallel=True, cache=True)
def _winding(points, x, faces, out):
    for i in prange(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        total = 0.0
        for f in range(faces.shape[0]):
            a0 = x[faces[f, 0], 0] - px
            a1 = x[faces[f, 0], 1] - py
            a2 = x[faces[f, 0], 2] - pz
            b0 = x[faces[f, 1], 0] - px
            b1 = x[faces[f, 1], 1] - py
            b2 = x[faces[f, 1], 2] - pz
            c0 = x[faces[f, 2], 0] - px
            c1 = x[faces[f, 2], 1] - py
            c2 = x[faces[f, 2], 2] - pz
            la = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            lb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
            lc = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            det = a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)
            den = (la * lb * lc + (a0 * b0 + a1 * b1 + a2 * b2) * lc + (b0 * c0 + b1 * c1 + b2 * c2) * la
                   + (c0 * a0 + c1 * a1 + c2 * a2) * lb)
            total += 2.0 * math.atan2(det, den)
        out[i] = total / (4.0 * math.pi)


def winding_number(points: np.ndarray, nodes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point (1 inside an outward-oriented closed surface, -1
    inside an inward-oriented one, 0 outside)."""
    out = np.empty(len(points))
    _winding(np.ascontiguousarray(points, dtype=float), np.ascontiguousarray(nodes, dtype=float),
             np.ascontiguousarray(faces, dtype=np.int64), out)
    return out
