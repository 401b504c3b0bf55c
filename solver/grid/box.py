"""Uniform Cartesian staggered (MAC) grid over a box, with one boundary condition per face.

Storage convention (see ``solver/operators/README.md`` for the drawing): every field is stored in
an array of shape ``(nx + 2, ny + 2, nz + 2)`` with one ghost layer on each side. Cell ``(i, j, k)``,
``1 <= i <= nx``, has its centre at ``((i - 1/2) hx, (j - 1/2) hy, (k - 1/2) hz)`` (relative to the
origin); ``p[i, j, k]`` sits there. ``u[i, j, k]`` sits on the *right* x-face of that cell,
``x = i hx``, so ``u[0]`` and ``u[nx]`` are the two boundary faces; likewise ``v`` on y-faces and
``w`` on z-faces.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from solver.errors import InputError
from solver.grid.boundary import OPEN, PERIODIC, Boundary, Open, Periodic, Wall

FACES = ("x-", "x+", "y-", "y+", "z-", "z+")
AXES = "xyz"
COMPONENTS = ("u", "v", "w")


def _resolve(boundaries: Mapping[str, Boundary], default: Boundary) -> tuple[Boundary, ...]:
    out: dict[str, Boundary] = {f: default for f in FACES}
    for key, bc in boundaries.items():
        if key in AXES:
            out[key + "-"] = bc
            out[key + "+"] = bc
        elif key in FACES:
            out[key] = bc
        else:
            raise InputError(f"Unknown face {key!r}; use one of {FACES} or an axis letter.", field=key)
    for a in AXES:
        lo, hi = isinstance(out[a + "-"], Periodic), isinstance(out[a + "+"], Periodic)
        if lo != hi:
            raise InputError(f"Periodic must be set on both {a} faces.", field=a)
    return tuple(out[f] for f in FACES)


@dataclass(frozen=True)
class Box:
    """A box of ``cells`` uniform cells over ``lengths`` with a boundary condition per face.

    Parameters
    ----------
    cells : (nx, ny, nz)
    lengths : (Lx, Ly, Lz) in metres (or non-dimensional units, consistently with the viscosity).
    boundaries : mapping from a face (``"x-"``, ``"y+"``, ...) or an axis letter (both faces) to a
        boundary condition; faces not named get ``default``.
    default : boundary of the faces not named (a resting no-slip wall).
    origin : coordinates of the box corner.

    Examples
    --------
    Lid-driven cavity, lid moving in +x at the top::

        Box((32, 32, 32), (1.0, 1.0, 1.0), {"y+": Wall(velocity=(1.0, 0.0, 0.0))})
    """

    cells: tuple[int, int, int]
    lengths: tuple[float, float, float]
    boundaries: Mapping[str, Boundary] = field(default_factory=dict)
    default: Boundary = Wall()
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    faces: tuple[Boundary, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if len(self.cells) != 3 or any(int(n) != n or n < 1 for n in self.cells):
            raise InputError("cells must be three positive integers.", field="cells")
        if len(self.lengths) != 3 or any(not (float(L) > 0.0 and np.isfinite(L)) for L in self.lengths):
            raise InputError("lengths must be three positive finite numbers.", field="lengths")
        object.__setattr__(self, "cells", tuple(int(n) for n in self.cells))
        object.__setattr__(self, "lengths", tuple(float(L) for L in self.lengths))
        object.__setattr__(self, "faces", _resolve(self.boundaries, self.default))
        for a in range(3):
            lo, hi = self.face(a, 0), self.face(a, 1)
            if not isinstance(lo, Periodic) and self.cells[a] < 2:
                raise InputError(f"A bounded axis needs at least 2 cells ({AXES[a]}).", field="cells")
            if isinstance(lo, Open) and isinstance(hi, Open) and self.cells[a] < 2:
                raise InputError("Two open faces need at least 2 cells.", field="cells")

    def __hash__(self) -> int:
        return hash((self.cells, self.lengths, self.faces, self.origin))

    # ---- geometry ---------------------------------------------------------------------------
    @property
    def spacing(self) -> tuple[float, float, float]:
        """Cell sizes (hx, hy, hz)."""
        return (self.lengths[0] / self.cells[0], self.lengths[1] / self.cells[1],
                self.lengths[2] / self.cells[2])

    @property
    def padded_shape(self) -> tuple[int, int, int]:
        return (self.cells[0] + 2, self.cells[1] + 2, self.cells[2] + 2)

    @property
    def cell_volume(self) -> float:
        hx, hy, hz = self.spacing
        return hx * hy * hz

    def centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along ``axis`` (length n)."""
        n, h = self.cells[axis], self.spacing[axis]
        return self.origin[axis] + (np.arange(n) + 0.5) * h

    def cell_centre_points(self) -> np.ndarray:
        """Every cell centre, ``(n_x, n_y, n_z, 3)`` (m)."""
        return np.stack(np.meshgrid(*(self.centres(a) for a in range(3)), indexing="ij"), axis=-1)

    def face_coordinates(self, axis: int) -> np.ndarray:
        """Face coordinates along ``axis`` (length n + 1, both boundary faces included)."""
        n, h = self.cells[axis], self.spacing[axis]
        return self.origin[axis] + np.arange(n + 1) * h

    def coordinates(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """1D coordinates of where ``name`` in {"u", "v", "w", "p"} lives, matching ``FluidSolver.<name>``."""
        if name == "p":
            return self.centres(0), self.centres(1), self.centres(2)
        if name not in COMPONENTS:
            raise InputError(f"Unknown field {name!r}.", field="name")
        a = COMPONENTS.index(name)
        xs = [self.face_coordinates(b) if b == a else self.centres(b) for b in range(3)]
        return xs[0], xs[1], xs[2]

    def padded_coordinates(self, name: str, axis: int) -> np.ndarray:
        """Coordinates of every padded index (0 .. n+1) of field ``name`` along ``axis``."""
        n, h = self.cells[axis], self.spacing[axis]
        idx = np.arange(n + 2, dtype=float)
        if name != "p" and COMPONENTS.index(name) == axis:
            return self.origin[axis] + idx * h
        return self.origin[axis] + (idx - 0.5) * h

    # ---- boundary conditions ----------------------------------------------------------------
    def face(self, axis: int, side: int) -> Boundary:
        """Boundary condition of face ``side`` (0 = low, 1 = high) of ``axis``."""
        return self.faces[2 * axis + side]

    def is_periodic(self, axis: int) -> bool:
        return isinstance(self.face(axis, 0), Periodic)

    def pressure_kind(self, axis: int) -> str:
        """Pressure boundary pair along ``axis``: 'P' periodic, else two letters, N (Neumann) or D (p = 0)."""
        lo, hi = self.face(axis, 0), self.face(axis, 1)
        if lo.kind == PERIODIC:
            return "P"
        return ("D" if lo.kind == OPEN else "N") + ("D" if hi.kind == OPEN else "N")

    @property
    def has_open_face(self) -> bool:
        return any(f.kind == OPEN for f in self.faces)
