"""Run the coupled left heart (:mod:`solver.coupling.heart_scene`) over beats: multirate stepping,
recording, checkpoints, divergence checks.

One fluid step of size dt (CFL-limited, capped by the immersed myocardium's explicit-force limit)::

    forcing   myocardium (Peskin spreading at the midpoint), 0D plugs, direct forcing of the rigid
              walls and the leaflets (in that order, every RK3 substep)
    after it  myocardium nodes moved (X^{n+1}); the 0D ends take the step's fluxes and set their next
              pressure jumps; the leaflets take their loads (the direct forcing's reaction) and set
              their next opening velocity; EP advances to t^{n+1} in its own steps (0.05 ms) and its LV
              tension per tet becomes the myocardium's for the next step; one sample is recorded

Checkpoints (``checkpoint_path``): every ``checkpoint_every_s`` of wall time the whole state (fluid
fields, solid, leaflets, EP, 0D, the records so far) is written to one ``.npz`` (atomically, through a
temporary file and ``os.replace``); a run given an existing checkpoint resumes from it and continues
bit for bit as if it had not been interrupted (tested). Divergence: the fluid's NaN, CFL and energy
checks, the solid's NaN / inverted-tet check, the 0D ends' NaN check, each a
:class:`~solver.errors.SolverDiverged` with its cause, step and time.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from solver.case import Case
from solver.coupling.ends import InletEnd, OutletEnd
from solver.coupling.heart_scene import MMHG, RHO_BLOOD, HeartScene, HeartSceneParameters, build_heart_scene
from solver.coupling.heart_sensors import centred_speed_squared
from solver.errors import Cancelled, InputError, SolverDiverged
from solver.fluid import FluidSolver

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]

SERIES = ("t_s", "dt_s", "p_la_Pa", "p_lv_Pa", "p_ao_Pa", "q_mv_m3_per_s", "q_av_m3_per_s", "v_lv_m3",
          "v_la_m3", "ke_J", "jet_m_per_s", "goa_m2", "lvot_velocity_m_per_s", "q_out_m3_per_s",
          "q_in_m3_per_s", "p_wk_Pa", "ta_lv_kPa", "q_mitral", "q_aortic", "q_wall_m3_per_s")


class Observer(Protocol):
    """Something that watches a run (a snapshot at peak systole, say) and survives its checkpoints:
    ``attach(run)`` once, before the first step (it may add post-step hooks to ``run.scene.fluid``);
    ``state()`` its arrays under its own keys, written with the run's checkpoint; ``restore(state)``
    given the checkpoint's arrays whose keys start with ``prefix``."""

    prefix: str

    def attach(self, run: HeartRun) -> None: ...

    def state(self) -> dict[str, np.ndarray]: ...

    def restore(self, st: dict[str, np.ndarray]) -> None: ...


class HeartRun:
    """A coupled run in progress: the scene, its hooks and its records (see the module docstring)."""

    def __init__(self, scene: HeartScene, observers: Sequence[Observer] = ()):
        self.scene = scene
        self.observers = list(observers)
        for ob in self.observers:
            if not ob.prefix.startswith("obs_"):
                raise InputError("An observer's prefix must start with 'obs_'.", field="observers")
        self.rec: dict[str, list[float]] = {k: [] for k in SERIES}
        #: the simulated time this run was restored at (0: from rest); a resumed job's CPU time covers
        #: only what it ran after it
        self.resumed_from_s = 0.0
        fl = scene.fluid
        self._sq = np.zeros(scene.box.cells)
        self._work = np.zeros(scene.box.cells)
        m = scene.sensors["masks"]
        self._heart_mask = m["la"] | m["aorta"] | m["lv"]
        self._jet_mask = m["jet"]
        self._lv_x, self._lv_faces, self._lv_map = _lv_surface(scene)
        fl.add_post_step(self._valves)
        fl.add_post_step(self._ep)
        fl.add_post_step(self._sample)
        self._ep(fl, fl.step_count - 1, fl.time_s, 0.0)
        for ob in self.observers:
            ob.attach(self)

    # ---- hooks ----------------------------------------------------------------------------------
    def _valves(self, fl: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        self.scene.valves.update_from_ib(self.scene.ib, time_s)

    def _ep(self, fl: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        ep = self.scene.ep
        ep.advance_to(1e3 * time_s)
        self.scene.myocardium.set_tension(ep.tension_kPa()["lv"])

    def lv_volume(self) -> float:
        x = self._lv_x
        x[self._lv_map[:, 0]] = self.scene.solid.x[self._lv_map[:, 1]]
        a, b, c = x[self._lv_faces[:, 0]], x[self._lv_faces[:, 1]], x[self._lv_faces[:, 2]]
        return abs(float(np.einsum("ij,ij->", a, np.cross(b, c)))) / 6.0

    def _sample(self, fl: FluidSolver, step: int, time_s: float, dt_s: float) -> None:
        sc, r = self.scene, self.rec
        s = sc.sensors
        pr = s["probes"].pressures(fl)
        sq = centred_speed_squared(fl, self._sq, self._work)
        ke = 0.5 * RHO_BLOOD * sc.box.cell_volume * float(sq[self._heart_mask].sum())
        if not math.isfinite(ke):
            raise SolverDiverged(f"Kinetic energy is not finite at step {step}.", step=step, time_s=time_s,
                                 cause="nan")
        q = sc.valves.opening
        goa = sc.valves.geometric_orifice_areas(valves=("aortic",))["aortic"]
        q_in = sum(e.plug.flux(fl) for e in sc.inlets)
        vals = (time_s, dt_s, pr[0], pr[1], pr[2], s["mitral"].flux(fl), s["aortic"].flux(fl),
                self.lv_volume(), s["v_la_m3"], ke, math.sqrt(float(sq[self._jet_mask].max())), goa,
                s["lvot"].mean_velocity(fl), sc.outlet.plug.flux(fl), q_in, sc.windkessel.p_C,
                float(np.mean(sc.ep.tension_kPa()["lv"])), float(np.mean(q["mitral"])),
                float(np.mean(q["aortic"])), sc.aortic_wall.flow_m3_per_s if sc.aortic_wall else 0.0)
        for k, v in zip(SERIES, vals, strict=True):
            r[k].append(float(v))

    # ---- state ----------------------------------------------------------------------------------
    def _ends(self) -> list[OutletEnd | InletEnd]:
        return [self.scene.outlet, *self.scene.inlets]

    def state(self) -> dict[str, np.ndarray]:
        sc = self.scene
        fl = sc.fluid
        st: dict[str, np.ndarray] = {f"fluid_{n}": fl.padded[n].copy() for n in "uvwp"}
        st["fluid_clock"] = np.array([fl.time_s, float(fl.step_count), fl.dt_s])
        st["solid_x"], st["solid_v"] = sc.solid.x.copy(), sc.solid.v.copy()
        st.update({f"myo_{k}": v for k, v in sc.myocardium.rate_state().items()})
        st.update({f"ep_{k}": v for k, v in sc.ep.state.items()})
        st.update({f"valves_{k}": v for k, v in sc.valves.state().items()})
        for k, end in enumerate(self._ends()):
            st.update({f"end{k}_{key}": np.asarray(v, dtype=float) for key, v in end.state().items()})
        st.update({f"rec_{k}": np.asarray(v) for k, v in self.rec.items()})
        if sc.aortic_wall is not None:
            st.update({f"wall_{k}": np.asarray(v) for k, v in sc.aortic_wall.state().items()})
        for ob in self.observers:
            st.update({k: np.asarray(v) for k, v in ob.state().items() if k.startswith(ob.prefix)})
        return st

    def restore(self, st: dict[str, np.ndarray]) -> None:
        sc = self.scene
        fl = sc.fluid
        for n in "uvwp":
            np.copyto(fl.padded[n], st[f"fluid_{n}"])
        t, n_steps, dt = (float(v) for v in st["fluid_clock"])
        fl.time_s, fl.step_count, fl.dt_s = t, int(n_steps), dt
        self.resumed_from_s = t
        sc.solid.set_positions(st["solid_x"], st["solid_v"])
        sc.solid.time_s = t
        sc.ep.restore({k[3:]: v for k, v in st.items() if k.startswith("ep_")})
        sc.valves.restore({k[7:]: v for k, v in st.items() if k.startswith("valves_")})
        for k, end in enumerate(self._ends()):
            pre = f"end{k}_"
            end.restore({key[len(pre):]: float(v) for key, v in st.items() if key.startswith(pre)})
        if sc.aortic_wall is not None:
            sc.aortic_wall.restore({k[5:]: float(v) for k, v in st.items() if k.startswith("wall_")})
        self.rec = {k: list(map(float, st[f"rec_{k}"])) for k in SERIES}
        sc.myocardium.sync()
        sc.myocardium.restore_rate_state({k[4:]: v for k, v in st.items() if k.startswith("myo_")})
        sc.myocardium.set_tension(sc.ep.tension_kPa()["lv"])
        for ob in self.observers:
            ob.restore({k: v for k, v in st.items() if k.startswith(ob.prefix)})

    def series(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.rec.items()}


def _lv_surface(scene: HeartScene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The LV cavity's closed surface (``lv_endocardium`` with its two orifices capped: nodes, faces)
    and the map of its wall nodes to the solid's nodes ((K, 2): surface node, solid node); the base and
    the caps do not move."""
    from solver.geometry.left_heart import cap_holes
    h = scene.heart
    capped = cap_holes(h.lv_endocardium, [h.coupling.mitral_ring_lv, h.coupling.aortic_ring_lv])
    nm = h.lv_endocardium_myo
    idx = np.nonzero(nm >= 0)[0]
    return capped.nodes.copy(), capped.faces, np.stack([idx, nm[idx]], axis=1)


def _save(path: Path, st: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    with open(tmp, "wb") as f:
        np.savez(f, **st)  # type: ignore[arg-type]
    os.replace(tmp, path)


def run_heart(case: Case, beats: float = 2.0, params: HeartSceneParameters | None = None,
              progress: ProgressFn | None = None, should_cancel: CancelFn | None = None,
              checkpoint_path: str | Path | None = None, checkpoint_every_s: float = 60.0,
              chunk_s: float = 0.01, stop_after_s: float | None = None,
              observers: Sequence[Observer] = ()) -> HeartRun:
    """Run ``beats`` heart beats of ``case`` from rest and return the run (records in ``.series()``).

    ``checkpoint_path``: resume from it if it exists, and write it every ``checkpoint_every_s`` of wall
    time and at the end. ``stop_after_s`` (wall seconds, tests) stops early after a chunk, as a
    killed worker would, leaving the checkpoint. ``observers`` (:class:`Observer`) are attached
    before the first step and saved and restored with the checkpoints.
    Raises InputError, SolverDiverged, Cancelled."""
    if not (math.isfinite(beats) and 0.0 < beats <= 20.0):
        raise InputError("beats must be in (0, 20].", field="beats")
    if not (math.isfinite(chunk_s) and 0.0 < chunk_s <= 0.1):
        raise InputError("chunk_s must be in (0, 0.1] s.", field="chunk_s")
    scene = build_heart_scene(case, params)
    run = HeartRun(scene, observers)
    path = Path(checkpoint_path) if checkpoint_path is not None else None
    if path is not None and path.exists():
        with np.load(path) as z:
            run.restore({k: z[k] for k in z.files})
    fl = scene.fluid
    t_end = beats * scene.sensors["period_s"]
    e_ref = 0.5 * 1.0 ** 2 * float(np.prod(scene.box.lengths))  # kinematic, a 1 m/s scale
    wall0 = last = time.perf_counter()
    while fl.time_s < t_end * (1.0 - 1e-12):
        if should_cancel is not None and should_cancel():
            raise Cancelled("left-heart run cancelled")
        fl.advance(duration=min(chunk_s, t_end - fl.time_s), energy_reference=e_ref)
        now = time.perf_counter()
        if progress is not None:
            progress(min(1.0, fl.time_s / t_end), f"beat {int(fl.time_s / scene.sensors['period_s']) + 1}")
        if path is not None and now - last >= checkpoint_every_s:
            _save(path, run.state())
            last = now
        if stop_after_s is not None and now - wall0 >= stop_after_s:
            break
    if path is not None:
        _save(path, run.state())
    return run


__all__ = ["SERIES", "HeartRun", "Observer", "run_heart", "MMHG"]
