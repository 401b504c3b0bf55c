"""The clinical snapshot of a coupled left-heart run (:mod:`solver.coupling.heart_run`): WSS and pressure on
the aorta and the leaflets and the flow on the symmetry plane at peak systole, and transmembrane potential
snapshots at fixed times after the His stimulus.

:class:`HeartSnapshot` is an :class:`~solver.coupling.heart_run.Observer`: ``attach(run)`` adds one post-step
hook to the fluid (after the run's own, so the step's aortic-valve flux ``q_av_m3_per_s`` is recorded),
``state()`` / ``restore()`` travel with the run's checkpoints (a resumed run keeps them bit for bit).

Peak systole. In the window ``t >= t_from_s`` (the kept beat), the step whose aortic-valve flux is the
largest so far: every step that beats the maximum replaces the snapshot, so at the end it is the step of
the window's largest flux. Replacements happen only while the flux rises (the systolic upstroke, and the
first steps of the window). At that step, on the faces of the aorta wall and of the five leaflets
(:class:`solver.ib.LoadEvaluator`, probes 1.5 and 3 cells off each face, extrapolated to the wall)::

    tau = 2 rho nu S,   WSS_s = || t_s - (t_s . n) n ||,   t_s = tau . (s n),   p_s = rho p(X + s d n)

- aorta (the rigid wall ``scene.aorta``): the lumen side only (the side whose normal points
  towards the nearest centreline sample); faces above the annulus (the aortic wall, not the LVOT collar)
  are the ``wall`` faces;
- leaflets (``scene.valves.bodies``, in ``HeartValves.names`` order): both sides, as
  :mod:`solver.output.fields3d` (per face the larger wet side), their nodes at the snapshot;
- symmetry plane: the plane through the LV axis (vertical, at ``lv_axis_x_mm``, ``lv_axis_y_mm``) and the
  aortic centre, which holds the mitral and aortic axes (the x-z plane of the default geometry); a
  regular grid of spacing ``plane_spacing_mm`` (default the fluid's) over the box's section, the three
  velocity components each trilinear from its staggered location and the pressure trilinear from the cell
  centres (Pa, the gauge of the open boundary); ``inside`` marks the points whose cell is in the LA, LV or
  aorta lumen.

Potential snapshots: at the first step at or after ``his + offset`` for each offset of
``potential_after_his_ms`` (``his`` the kept beat's His stimulus: the beat containing ``t_from_s`` starts
at a whole period, the His bundle fires ``av_delay_ms`` later), the LV nodes' transmembrane potential
(mV, :meth:`HeartEP.potentials_mV`), their positions (the moving myocardium, m) and the LA wall's
potential, with the EP's own time (it lags the fluid by less than one EP block).

Cost. A new maximum only copies the step's padded fields (u, v, w, p) and the leaflets' nodes into the
state; the loads and the plane are evaluated once from that copy, by :meth:`HeartSnapshot.fields`.
Measured (the scene of ``run_heart(Case(severity="normal"), beats=0.0008,
params=HeartSceneParameters(spacing_mm=h))``, then ``_peak`` 20 times and ``fields()`` 3 times, 2 shared
cores): at 2.5 mm (48 x 48 x 64 cells, 23506 aorta faces at half the cell, 890 leaflet faces) keeping a
step 0.5 ms and the evaluation 74 ms once, against 155 ms of a fluid step; at 3.5 mm 0.9 ms and 62 ms
against 290 ms. The state adds 5.3 MB to a 2.5 mm checkpoint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial import cKDTree

from solver.coupling.heart_scene import RHO_BLOOD
from solver.coupling.heart_sensors import trilinear
from solver.errors import InputError
from solver.fluid import FluidSolver
from solver.ib.loads import LoadEvaluator

if TYPE_CHECKING:
    from solver.coupling.heart_run import HeartRun

#: Default potential snapshots, ms after the kept beat's His stimulus.
POTENTIAL_AFTER_HIS_MS = (20.0, 60.0, 100.0, 200.0)


def face_geometry(nodes: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroids (F, 3), unit normals (F, 3, right-hand rule on the node order, as the IB markers) and
    areas (F,) of a triangle mesh."""
    a, b, c = nodes[faces[:, 0]], nodes[faces[:, 1]], nodes[faces[:, 2]]
    cr = np.cross(b - a, c - a)
    tw = np.linalg.norm(cr, axis=1)
    return (a + b + c) / 3.0, cr / np.maximum(tw, 1e-300)[:, None], 0.5 * tw


def symmetry_plane(heart: Any, box: Any, spacing_m: float) -> dict[str, Any]:
    """The symmetry plane's grid: ``origin_m`` (3,), in-plane unit axes ``e1`` (horizontal, from the LV axis
    towards the aortic centre) and ``e2`` (+z), ``normal`` (e1 x e2), ``spacing_m``, ``shape`` (n1, n2)
    and ``points_m`` (n1 * n2, 3) (point (i, j) at ``origin + (i + 1/2) ds e1 + (j + 1/2) ds e2``, C order),
    covering the box's section by the plane."""
    hp = heart.params
    axis = 1e-3 * np.array([hp.lv_axis_x_mm, hp.lv_axis_y_mm, 0.0])
    d = 1e-3 * np.asarray(hp.aortic_centre_mm, dtype=float) - axis
    d[2] = 0.0
    if not np.linalg.norm(d) > 0.0:
        raise InputError("The aortic centre lies on the LV axis: no symmetry plane.",
                         field="aortic_offset_mm")
    e1 = d / np.linalg.norm(d)
    e2 = np.array([0.0, 0.0, 1.0])
    lo = np.asarray(box.origin, dtype=float)
    hi = lo + np.asarray(box.lengths, dtype=float)
    s_lo, s_hi = -math.inf, math.inf
    for a in range(2):
        if abs(e1[a]) > 1e-12:
            t0, t1 = sorted(((lo[a] - axis[a]) / e1[a], (hi[a] - axis[a]) / e1[a]))
            s_lo, s_hi = max(s_lo, t0), min(s_hi, t1)
    ds = float(spacing_m)
    n1 = max(2, int(math.floor((s_hi - s_lo) / ds)))
    n2 = max(2, int(math.floor((hi[2] - lo[2]) / ds)))
    origin = axis + s_lo * e1 + np.array([0.0, 0.0, lo[2]])
    ii, jj = np.meshgrid((np.arange(n1) + 0.5) * ds, (np.arange(n2) + 0.5) * ds, indexing="ij")
    pts = origin + ii.reshape(-1, 1) * e1 + jj.reshape(-1, 1) * e2
    return {"origin_m": origin, "e1": e1, "e2": e2, "normal": np.cross(e1, e2), "spacing_m": ds,
            "shape": (n1, n2), "points_m": pts}


class HeartSnapshot:
    """Observer of a heart run keeping the peak-systole WSS / pressure / plane snapshot and the potential
    snapshots (see the module docstring).

    Parameters
    ----------
    t_from_s : start of the window (s), the kept beat's start (``(beats - 1) * period``).
    potential_after_his_ms : the potential snapshots, ms after the kept beat's His stimulus (each in
        ``[-av_delay, period - av_delay)``, so that it falls inside the kept beat).
    plane_spacing_mm : the symmetry-plane grid's spacing (default: the fluid's cell).
    probe_cells : LoadEvaluator's probe distance, cells.
    name : the checkpoint keys' prefix is ``obs_<name>_`` (two snapshots of one run need two names).
    """

    def __init__(self, t_from_s: float = 0.0,
                 potential_after_his_ms: Sequence[float] = POTENTIAL_AFTER_HIS_MS,
                 plane_spacing_mm: float | None = None, probe_cells: float = 1.5, name: str = "snap"):
        if not (isinstance(name, str) and name.isidentifier() and name.isascii() and len(name) <= 20):
            raise InputError("name must be a short identifier.", field="name")
        self.prefix = f"obs_{name}_"
        if not (math.isfinite(t_from_s) and t_from_s >= 0.0):
            raise InputError("t_from_s must be a finite time >= 0.", field="t_from_s")
        offs = [float(x) for x in potential_after_his_ms]
        if not all(math.isfinite(x) for x in offs):
            raise InputError("potential_after_his_ms must be finite.", field="potential_after_his_ms")
        if plane_spacing_mm is not None and not (math.isfinite(plane_spacing_mm)
                                                 and 0.2 <= plane_spacing_mm <= 10.0):
            raise InputError("plane_spacing_mm must be in [0.2, 10].", field="plane_spacing_mm")
        self.t_from_s = float(t_from_s)
        self.after_his_ms = np.asarray(offs, dtype=float)
        self.plane_spacing_mm = plane_spacing_mm
        self.probe_cells = float(probe_cells)
        self.names: tuple[str, ...] = ()
        #: wall-clock seconds spent in peak snapshots and how many there were (the cost, measured)
        self.snapshot_wall_s = 0.0
        self.n_snapshots = 0

    # ---- set-up -----------------------------------------------------------------------------------
    def attach(self, run: HeartRun) -> None:
        sc = run.scene
        self._run = run
        box = sc.box
        aorta = sc.aorta.mesh
        self.aorta_nodes = np.asarray(aorta.nodes, dtype=float).copy()
        self.aorta_faces = np.asarray(aorta.faces, dtype=np.int64)
        Xa, Na, Aa = face_geometry(self.aorta_nodes, self.aorta_faces)
        cl = sc.heart.aorta_centreline
        _, near = cKDTree(cl.points).query(Xa)
        to_axis = cl.points[near] - Xa
        #: LoadEvaluator column of the lumen side per aorta face (0: side +n, 1: side -n)
        self.aorta_lumen_col = np.where(np.einsum("ij,ij->i", Na, to_axis) > 0.0, 0, 1)
        s_annulus = float(cl.arc_length[0]) + 1e-3 * sc.heart.params.lvot_length_mm
        self.aorta_wall = cl.arc_length[near] >= s_annulus
        self.aorta_area = Aa
        vb = sc.valves
        self.names = tuple(vb.names)
        self.leaflet_faces = [np.asarray(m.faces, dtype=np.int64) for m in vb.meshes]
        self._leaflet_n_nodes = [int(m.n_nodes) for m in vb.meshes]
        nf = [len(f) for f in self.leaflet_faces]
        self._bounds = np.cumsum([len(Aa), *nf])
        n_all = int(self._bounds[-1])
        self._X = np.zeros((n_all, 3))
        self._N = np.zeros((n_all, 3))
        self._A = np.zeros(n_all)
        self._X[:len(Aa)], self._N[:len(Aa)], self._A[:len(Aa)] = Xa, Na, Aa
        self._ev = LoadEvaluator(box, n_all, self.probe_cells, (1, -1))
        n_leaflet_nodes = sum(m.n_nodes for m in vb.meshes)
        # ---- symmetry plane
        h = float(min(box.spacing)) if self.plane_spacing_mm is None else 1e-3 * self.plane_spacing_mm
        self.plane = symmetry_plane(sc.heart, box, h)
        pts = self.plane["points_m"]
        self._Mp = trilinear(box, "p", pts) * RHO_BLOOD
        self._Mu = [trilinear(box, f, pts) for f in "uvw"]
        m = sc.sensors["masks"]
        lumen = m["la"] | m["lv"] | m["aorta"]
        ijk = np.floor((pts - np.asarray(box.origin)) / np.asarray(box.spacing)).astype(np.int64)
        ijk = np.clip(ijk, 0, np.asarray(box.cells) - 1)
        self.plane_inside = lumen[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
        # ---- potential snapshots
        ep = sc.ep
        period_ms = float(ep.params.period_ms)
        av = float(ep.params.av_delay_ms)
        if not np.all((self.after_his_ms >= -av) & (self.after_his_ms < period_ms - av)):
            raise InputError(f"potential_after_his_ms must be in [{-av:g}, {period_ms - av:g}) ms.",
                             field="potential_after_his_ms")
        beat0 = math.floor(1e3 * self.t_from_s / period_ms + 1e-9) * period_ms
        self.his_ms = beat0 + av
        self.potential_target_ms = self.his_ms + self.after_his_ms
        self.lv_cells = np.asarray(ep.lv_mesh.cells, dtype=np.int64)
        self.la_nodes_m = 1e-3 * np.asarray(ep.la_mesh.points, dtype=float)
        self.la_faces = np.asarray(ep.la_mesh.cells, dtype=np.int64)
        n_v, n_lv, n_la = len(self.after_his_ms), sc.solid.x.shape[0], self.la_nodes_m.shape[0]
        # ---- the state (what checkpoints carry)
        self._nu = float(sc.fluid.nu)
        self._st: dict[str, np.ndarray] = {
            "q_best": np.array(-math.inf), "have": np.array(0), "time_s": np.array(math.nan),
            "step": np.array(-1), **{f"fluid_{c}": np.zeros_like(sc.fluid.padded[c]) for c in "uvwp"},
            "leaflet_nodes_m": np.zeros((n_leaflet_nodes, 3)),
            "vm_taken": np.zeros(n_v, dtype=np.uint8), "vm_time_ms": np.full(n_v, math.nan),
            "vm_step_time_s": np.full(n_v, math.nan), "vm_lv_mV": np.zeros((n_v, n_lv)),
            "vm_la_mV": np.zeros((n_v, n_la)), "vm_lv_nodes_m": np.zeros((n_v, n_lv, 3)),
        }
        self._evaluated: dict[str, np.ndarray] | None = None
        sc.fluid.add_post_step(self)

    # ---- the hook -----------------------------------------------------------------------------------
    def __call__(self, fl: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        st = self._st
        if time_s >= self.t_from_s - 1e-12:
            q = self._run.rec["q_av_m3_per_s"][-1]
            if q > float(st["q_best"]):
                self._peak(fl, step, time_s, q)
        t_ms = 1e3 * time_s
        taken = st["vm_taken"]
        for j in np.nonzero(taken == 0)[0]:
            if t_ms >= self.potential_target_ms[j] - 1e-9:
                self._potential(int(j), time_s)

    def _peak(self, fl: FluidSolver, step: int, time_s: float, q: float) -> None:
        """Keep the step: its padded fields and the leaflets' nodes (the loads and the plane are evaluated
        from them once, by :meth:`fields`)."""
        import time

        t0 = time.perf_counter()
        st = self._st
        for c in "uvwp":
            np.copyto(st[f"fluid_{c}"], fl.padded[c])
        np.concatenate(self._run.scene.valves.nodes(), out=st["leaflet_nodes_m"])
        st["q_best"], st["have"] = np.array(float(q)), np.array(1)
        st["time_s"], st["step"] = np.array(float(time_s)), np.array(int(step))
        self._evaluated = None
        self.snapshot_wall_s += time.perf_counter() - t0
        self.n_snapshots += 1

    def _evaluate(self) -> dict[str, np.ndarray]:
        """WSS and pressure per face (both sides) and the plane's velocity and pressure of the kept step."""
        if self._evaluated is not None:
            return self._evaluated
        st = self._st
        padded = {c: st[f"fluid_{c}"] for c in "uvwp"}
        b = self._bounds
        n0 = 0
        for k, f in enumerate(self.leaflet_faces):
            s, e = int(b[k]), int(b[k + 1])
            x = st["leaflet_nodes_m"][n0:n0 + self._leaflet_n_nodes[k]]
            n0 += self._leaflet_n_nodes[k]
            self._X[s:e], self._N[s:e], self._A[s:e] = face_geometry(x, f)
        ev = self._ev
        ev.evaluate(padded, self._X, self._N, self._A, RHO_BLOOD, self._nu)
        vel = np.stack([M @ padded[c].reshape(-1) for M, c in zip(self._Mu, "uvw", strict=True)], axis=1)
        self._evaluated = {"wss_Pa": ev.wss_Pa.copy(), "pressure_Pa": ev.pressure_Pa.copy(),
                           "plane_velocity_m_per_s": vel,
                           "plane_pressure_Pa": np.asarray(self._Mp @ padded["p"].reshape(-1))}
        return self._evaluated

    def _potential(self, k: int, time_s: float) -> None:
        sc, st = self._run.scene, self._st
        pot = sc.ep.potentials_mV()
        st["vm_lv_mV"][k] = pot["lv"]
        st["vm_la_mV"][k] = pot["la"]
        st["vm_lv_nodes_m"][k] = sc.solid.x
        st["vm_time_ms"][k] = sc.ep.time_ms
        st["vm_step_time_s"][k] = time_s
        st["vm_taken"][k] = 1

    # ---- checkpoints --------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        return {self.prefix + k: v.copy() for k, v in self._st.items()}

    def restore(self, st: dict[str, np.ndarray]) -> None:
        """Set the state of :meth:`state` back. A checkpoint written without this observer is accepted only
        if it was taken before anything would have been recorded (before the window and the first
        potential snapshot); later, the snapshot would silently miss steps: InputError."""
        if not any(k.startswith(self.prefix) for k in st):
            t_ms = 1e3 * self._run.scene.fluid.time_s
            first = min([1e3 * self.t_from_s, *self.potential_target_ms.tolist()])
            if t_ms < first - 1e-9:
                return
            raise InputError(f"The checkpoint (t = {t_ms:.1f} ms) has no peak-systole snapshot and was taken "
                             f"after its window began ({first:.1f} ms); run again from the start.",
                             field="checkpoint_path")
        for k, arr in self._st.items():
            key = self.prefix + k
            if key not in st:
                raise InputError(f"The checkpoint has no {key}.", field="checkpoint_path")
            val = np.asarray(st[key])
            if val.shape != arr.shape:
                raise InputError(f"The checkpoint's {key} has shape {val.shape}, expected {arr.shape}.",
                                 field="checkpoint_path")
            self._st[k] = val.astype(arr.dtype, copy=True)
        self._evaluated = None

    # ---- the result ---------------------------------------------------------------------------------
    @property
    def taken(self) -> bool:
        """True once a peak snapshot exists (the run reached the window)."""
        return bool(self._st["have"])

    def fields(self) -> dict[str, Any]:
        """The snapshot as plain arrays (NaN where a side had no fluid to sample; the writer
        :func:`solver.output.heart_fields.heart_fields_writer` turns those into wet masks)::

            peak: time_s, step, q_av_m3_per_s
            aorta: nodes_m, faces, area_m2, wall (faces above the annulus), wss_Pa, pressure_Pa (lumen side)
            leaflets: [{name, nodes_m, faces, area_m2, wss_Pa (F, 2), pressure_Pa (F, 2)}] (sides +n, -n)
            plane: origin_m, e1, e2, normal, spacing_m, shape, velocity_m_per_s (n1, n2, 3),
                   pressure_Pa (n1, n2), inside (n1, n2)
            potential: his_ms, after_his_ms, taken, time_ms, lv_cells, lv_nodes_m (S, N, 3), lv_mV (S, N),
                       la_nodes_m, la_faces, la_mV (S, M)
        """
        st = {**self._st, **self._evaluate()}
        b = self._bounds
        na = int(b[0])
        rows = np.arange(na)
        aorta = {"nodes_m": self.aorta_nodes, "faces": self.aorta_faces, "area_m2": self.aorta_area,
                 "wall": self.aorta_wall, "wss_Pa": st["wss_Pa"][rows, self.aorta_lumen_col],
                 "pressure_Pa": st["pressure_Pa"][rows, self.aorta_lumen_col]}
        leaflets = []
        n0 = 0
        for k, f in enumerate(self.leaflet_faces):
            s, e = int(b[k]), int(b[k + 1])
            nn = self._leaflet_n_nodes[k]
            x = st["leaflet_nodes_m"][n0:n0 + nn]
            n0 += nn
            leaflets.append({"name": self.names[k], "nodes_m": x, "faces": f,
                             "area_m2": face_geometry(x, f)[2], "wss_Pa": st["wss_Pa"][s:e],
                             "pressure_Pa": st["pressure_Pa"][s:e]})
        shape = self.plane["shape"]
        plane = {**{k: v for k, v in self.plane.items() if k != "points_m"},
                 "velocity_m_per_s": st["plane_velocity_m_per_s"].reshape(*shape, 3),
                 "pressure_Pa": st["plane_pressure_Pa"].reshape(shape),
                 "inside": self.plane_inside.reshape(shape)}
        pot = {"his_ms": self.his_ms, "after_his_ms": self.after_his_ms, "taken": st["vm_taken"].astype(bool),
               "time_ms": st["vm_time_ms"], "lv_cells": self.lv_cells, "lv_nodes_m": st["vm_lv_nodes_m"],
               "lv_mV": st["vm_lv_mV"], "la_nodes_m": self.la_nodes_m, "la_faces": self.la_faces,
               "la_mV": st["vm_la_mV"]}
        peak = {"time_s": float(st["time_s"]), "step": int(st["step"]), "q_av_m3_per_s": float(st["q_best"])}
        return {"peak": peak, "aorta": aorta, "leaflets": leaflets, "plane": plane, "potential": pot}


__all__ = ["POTENTIAL_AFTER_HIS_MS", "HeartSnapshot", "face_geometry", "symmetry_plane"]
