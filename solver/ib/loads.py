"""Hydrodynamic loads and wall shear stress on each face, from the fluid fields (the paper's eqs.).

The rate of strain ``S = (grad u + grad u^T)/2`` is differenced on the staggered grid where each
component is centred (second order, :func:`solver.ib.kernels.strain_rate`). For a face with
centroid X, unit normal n and area A, pressure and S are MLS-interpolated at probe points
``X + s d n`` on each wet side ``s`` (``d`` = ``probe_cells`` cell sizes)::

    tau   = 2 rho nu S
    t_n   = tau . (s n)                                (viscous traction on side s)
    F     = sum_s [-p_s (s n) + t_n,s] A              (the paper's F = (-p n + tau . n) A)
    WSS_s = || t_n,s - (t_n,s . n) n ||               (the paper's WSS)

With ``extrapolate`` (default) traction and pressure are sampled at ``d`` and ``2 d`` and extrapolated
linearly to the wall, ``q_w = 2 q(d) - q(2d)``: exact for the linear stress of a Poiseuille
profile, it removes the O(d) error of a single probe. ``sides=(+1,)`` is a closed body wetted
outside (n outward); ``(+1, -1)`` a thin membrane wetted on both faces. Pressure is the solver's
kinematic pressure times the density plus ``p_ref_Pa``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from solver.errors import InputError
from solver.grid.box import Box
from solver.ib import kernels as K

#: Index offsets of the strain components' locations (0 on faces, 1/2 at centres, per axis).
_S_OFFSETS = {"c": (0.5, 0.5, 0.5), "xy": (0.0, 0.0, 0.5), "yz": (0.5, 0.0, 0.0), "zx": (0.0, 0.5, 0.0)}
_KEYS = ("c", "xy", "yz", "zx")


@njit(cache=True, parallel=True)
def probe_stencils(P, origin, h, n, periodic, st_c, phi_c, st_xy, phi_xy, st_yz, phi_yz, st_zx, phi_zx):
    """The compact MLS stencils (:func:`solver.ib.kernels.mls_stencil9`) of the points ``P`` for the
    four locations of ``_S_OFFSETS`` at once: each axis has two offsets (0, 1/2), so 6 axis fits
    instead of 12; the same stencils and weights bit for bit."""
    for m in prange(P.shape[0]):
        tx = (P[m, 0] - origin[0]) / h[0]
        ty = (P[m, 1] - origin[1]) / h[1]
        tz = (P[m, 2] - origin[2]) / h[2]
        xf = K._axis(tx + 0.0, n[0], periodic[0])
        xc = K._axis(tx + 0.5, n[0], periodic[0])
        yf = K._axis(ty + 0.0, n[1], periodic[1])
        yc = K._axis(ty + 0.5, n[1], periodic[1])
        zf = K._axis(tz + 0.0, n[2], periodic[2])
        zc = K._axis(tz + 0.5, n[2], periodic[2])
        K._fill9(m, st_c, phi_c, xc, yc, zc)
        K._fill9(m, st_xy, phi_xy, xf, yf, zc)
        K._fill9(m, st_yz, phi_yz, xc, yf, zf)
        K._fill9(m, st_zx, phi_zx, xf, yc, zf)


class LoadEvaluator:
    """Preallocated evaluator of face loads and WSS for ``n_faces`` faces."""

    def __init__(self, box: Box, n_faces: int, probe_cells: float = 1.5, sides: tuple[int, ...] = (1,),
                 extrapolate: bool = True):
        if not sides or not all(s in (1, -1) for s in sides):
            raise InputError("sides must be (+1,), (-1,) or (+1, -1).", field="sides")
        if not 0.0 <= probe_cells <= 4.0:
            raise InputError("probe_cells must be in [0, 4].", field="probe_cells")
        self.box = box
        self.extrapolate = bool(extrapolate)
        self.sides = tuple(sides)
        self.n = int(n_faces)
        self.probe = probe_cells * float(min(box.spacing))
        m = self.n
        self._origin = np.asarray(box.origin, dtype=float)
        self._h = np.asarray(box.spacing, dtype=float)
        self._rd = tuple(1.0 / x for x in box.spacing)
        self._cells = np.asarray(box.cells, dtype=np.int64)
        self._per = np.array([1 if box.is_periodic(a) else 0 for a in range(3)], dtype=np.int64)
        shape = box.padded_shape
        self._S = [np.zeros(shape) for _ in range(6)]  # xx, yy, zz, xy, yz, zx
        self._P = np.zeros((m, 3))
        # compact stencils (M, 9) and weights (M, 27) of the probe points, per strain location
        self._st = {k: np.zeros((m, 9), dtype=np.int32) for k in _KEYS}
        self._phi = {k: np.zeros((m, 27)) for k in _KEYS}
        self._val = np.zeros(m)
        self._Sm = np.zeros((m, 3, 3))
        self._pw = np.zeros(m)
        self._tn = np.zeros((m, 3))
        self.force_N = np.zeros((m, 3))
        self.wss_Pa = np.zeros((m, len(self.sides)))
        self.pressure_Pa = np.zeros((m, len(self.sides)))

    def _stencils(self) -> None:
        st, phi = self._st, self._phi
        probe_stencils(self._P, self._origin, self._h, self._cells, self._per, st["c"], phi["c"], st["xy"],
                       phi["xy"], st["yz"], phi["yz"], st["zx"], phi["zx"])

    def _sample(self, field: np.ndarray, key: str, weight: float, out: np.ndarray) -> None:
        K.interpolate9(field, self._st[key], self._phi[key], self._val)
        out += weight * self._val

    def evaluate(self, fields: dict[str, np.ndarray], X: np.ndarray, normal: np.ndarray, area: np.ndarray,
                 density_kg_per_m3: float, viscosity_m2_per_s: float, p_ref_Pa: float = 0.0) -> None:
        """Fill ``force_N`` (F, 3), ``wss_Pa`` (F, sides) and ``pressure_Pa`` (F, sides) from the
        padded fluid fields ``{"u", "v", "w", "p"}`` (``FluidSolver.padded``)."""
        rho, nu = float(density_kg_per_m3), float(viscosity_m2_per_s)
        S = self._S
        K.strain_rate(fields["u"], fields["v"], fields["w"], *self._rd, *S)
        self.force_N.fill(0.0)
        Sm = self._Sm
        for j, s in enumerate(self.sides):
            sn = s * normal
            Sm.fill(0.0)
            self._pw.fill(0.0)
            probes = ((1.0, 2.0), (2.0, -1.0)) if self.extrapolate else ((1.0, 1.0),)
            for dist, weight in probes:
                np.multiply(sn, dist * self.probe, out=self._P)
                self._P += X
                self._stencils()
                self._sample(fields["p"], "c", weight, self._pw)
                for a in range(3):
                    self._sample(S[a], "c", weight, Sm[:, a, a])
                for key, (a, b), comp in (("xy", (0, 1), 3), ("yz", (1, 2), 4), ("zx", (2, 0), 5)):
                    self._sample(S[comp], key, weight, Sm[:, a, b])
            Sm[:, 1, 0] = Sm[:, 0, 1]
            Sm[:, 2, 1] = Sm[:, 1, 2]
            Sm[:, 0, 2] = Sm[:, 2, 0]
            np.einsum("mcd,md->mc", Sm, sn, out=self._tn)
            self._tn *= 2.0 * rho * nu
            tn = self._tn
            p = self.pressure_Pa[:, j]
            np.multiply(self._pw, rho, out=p)
            p += p_ref_Pa
            self.force_N += (-p[:, None] * sn + tn) * area[:, None]
            tnn = np.einsum("mc,mc->m", tn, normal)
            self.wss_Pa[:, j] = np.linalg.norm(tn - tnn[:, None] * normal, axis=1)
