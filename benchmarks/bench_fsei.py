"""Left-heart FSEI cost model: seconds per simulated beat per level, by component, on this machine.

Two modes, each in its own section of ``docs/performance-fsei.md``.

``--coupled``: the coupled left-heart loop itself (``solver.coupling.heart_scene.build_heart_scene`` +
``heart_run.HeartRun``, normal valve) at ``--coupled-mm`` (2.5: 3d-coarse; 2.0: 3d-medium) on
``--coupled-threads``, advanced by ``fluid.advance`` at its step cap, every forcing and post-step hook
of the fluid and the Poisson solve wrapped by :class:`CoupledTimer` (``perf_counter`` and
``process_time`` per part; nothing in ``solver/`` changed; the timers leave the run bit for bit as it
was, tested): fluid (the rest of the step), Poisson, myocardium (ImmersedSolid: spreading and node
update), IB (direct forcing of the rigid walls and leaflets), wall shell, 0D ends (plugs and their
hooks), valves, EP, sampler. Two windows of ``--coupled-steps`` steps: from rest, and with EP advanced
alone to ``EP_ACTIVE_MS`` and handed the fluid's time plus that offset (the LV's tension driving the
myocardium); ``--checkpoint`` adds a window from a ``HeartRun`` checkpoint. Per beat: steps = beat /
mean step (the cap ``sensors['dt_solid_s']``; the CFL limit is recorded beside it), times the seconds
per step, against the 15-minute target; the fluid's share against the STREAM triad bandwidth measured
in the same run. Measured 2026-12-12 on the shared 2-core machine (another run on one core), see the
document; ``--write-doc`` rewrites its coupled section::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --coupled --coupled-mm 2.5 2 \\
        --coupled-threads 1 2 --coupled-steps 30 --write-doc --json benchmarks/data/bench_fsei_coupled.json

Default: a *component* cost model, written before the coupled loop existed: every piece the loop was
to call is built on the level's real sizes and timed on its own, in one run, in one process, with the
machine's memory bandwidth measured beside it; the cost of a beat is the sum of each component's time
times how often a beat needs it ("component sum, coupling overheads not included": no hooks, no 0D,
no exterior forcing, no output, no checkpoints).

Levels (``LEVELS``): the paper's box (``LeftHeartParameters``: 120 x 120 x 160.3 mm) on uniform
cells of ``h`` (``3d-coarse`` 2.5 mm, ``3d-medium`` 2.0 mm, ``3d-fine`` 1.25 mm: the cell sizes of
the ``3d-valve-*`` levels of ``solver/fidelity.py``), the Lagrangian meshes of
``left_heart(spacing_mm=h)``. The paper's own grid (257 x 257 x 343 nodes, h = 0.469 mm) is a
reference row, never run: each component's per-step cost is scaled linearly in its size (cells,
markers, nodes, tets) from the finest measured level, and it is labelled estimated.

Per level, measured (best and mean of ``--repeats`` interleaved rounds, each timing every component
once in turn; wall time and the process's CPU time; Numba and FFTW on ``--threads`` threads):

- fluid: one ``FluidSolver.advance(steps=1, dt)`` (RK3, explicit viscous terms, ``upwind3``
  advection, ``FFTW_ESTIMATE`` plans: the valve scenes' settings), box walls at x, y and z+, open at
  z- (the descending aorta ends 22.5 mm above it); its Poisson share: three ``poisson.solve()``;
- IB: the forcing of one fluid step with the MLS stencils rebuilt once (the structure moved), as
  ``benchmarks/bench_ib.py`` times it (the sparse path; the valve scenes run the dense one), markers
  on every wetted surface (lv_endocardium, la_endocardium, aorta, mitral and aortic leaflets),
  ``IB_ITERATIONS`` of the valve scenes;
- loads: ``LoadEvaluator.evaluate`` on all markers, both wet sides (once per fluid step);
- membranes: ``advance_networks`` of the LA wall, the aorta and the five leaflets as implicit
  ``SpringNetwork`` (backward Euler, factorised preconditioner; the first step, with the first
  factorisation, untimed and printed), a 1 kPa pressure load and 1 mm/s random initial velocities;
- myocardium: ``TetSolid.advance(dt)`` of the LV wall tets (base plane clamped), explicit Verlet
  sub-cycled at its stability limit: substeps per fluid step from ``stable_time_step`` under
  T_a = 20 kPa in the reference configuration, the cost per substep timed stress-free at rest with
  T_a = 0 given as values (the active-stress path runs; a state that does not drift between repeats);
- EP: ``Monodomain`` TNNP (endo) on the LV myocardium and the LA wall at ``EP_DT_MS``, explicit
  diffusion (its substeps from the mesh's stable step), plus ``ActiveTension.step`` once per fluid
  step; timed per ms of simulated time.

Step budget: fluid dt = min(CFL ``TimeStepping().cfl`` x h / ``PEAK_JET_M_S`` (an axis-aligned
jet; the solver's CFL rate is sum |u_i| / h_i), explicit viscous limit); steps per beat =
``BEAT_S`` / dt. The explicit membrane limit (Verlet ``stable_time_step`` of the leaflets) is
printed too: a fluid step tied to it is what an explicit structure stepped with the fluid would
force, to compare with the paper's 5e5 steps per beat. ``make bench`` (``benchmarks/run.sh``) runs
this module with the defaults.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py                  # the three levels, ~1-2 min
    PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --levels 3d-coarse 3d-medium
    PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --write-doc   # rewrite docs/performance-fsei.md
    PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --tiny        # 10 mm cells, seconds (smoke test)
    PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --coupled     # the coupled loop at 2.5 mm, ~40 s
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # FFTW and Numba threads share the cores

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.bench_fluid import step_bytes, transform_time, triad_bandwidth  # noqa: E402
from solver.coupling.fsi import advance_networks  # noqa: E402
from solver.coupling.valve_in_root import IB_ITERATIONS, NU_BLOOD, RHO_BLOOD  # noqa: E402
from solver.electrophysiology.operators import explicit_stability_limit  # noqa: E402
from solver.electrophysiology.stimulus import StimulusProtocol, StimulusSite  # noqa: E402
from solver.electrophysiology.tension import ActiveTension  # noqa: E402
from solver.electrophysiology.tissue import Conductivity, Monodomain  # noqa: E402
from solver.errors import InputError, SolverDiverged  # noqa: E402
from solver.fluid import FluidParameters, FluidSolver, Substep, TimeStepping  # noqa: E402
from solver.geometry.left_heart import LeftHeartParameters, left_heart  # noqa: E402
from solver.grid import Box, Open, Wall  # noqa: E402
from solver.ib import Body, DeformableBody, ImmersedBoundary, LoadEvaluator  # noqa: E402
from solver.ib import kernels as IK  # noqa: E402
from solver.structure import MembraneMaterial, SpringNetwork, TetSolid  # noqa: E402
from solver.structure.mesh import face_geometry  # noqa: E402

DOC = ROOT / "docs" / "performance-fsei.md"
BEGIN, END = "<!-- bench_fsei:begin -->", "<!-- bench_fsei:end -->"

#: level name -> cell size (mm); the Lagrangian meshes use the same spacing
LEVELS = {"3d-coarse": 2.5, "3d-medium": 2.0, "3d-fine": 1.25}
DEFAULT_LEVELS = ("3d-coarse", "3d-medium", "3d-fine")
TINY = ("tiny", 10.0, 6.0)          # smoke test: 10 mm cells, 6 mm Lagrangian spacing
PAPER_STEPS_PER_BEAT = 5e5           # the paper's fluid steps per beat
PEAK_JET_M_S = 5.0                   # severe aortic stenosis peak jet (the CFL limit)
BEAT_S = 0.8
TARGET_S = 15 * 60.0                 # issue #8: 3d-coarse one beat in under 15 min on 2 cores
EP_MODEL = "tnnp2006_endo"
EP_DT_MS = 0.02                      # TNNP Rush-Larsen step (docs/electrophysiology.md: cells at 0.02 ms)
TA_KPA = 20.0                        # active tension while the myocardium is timed (mid-systole)
PRESSURE_PA = 1000.0                 # membrane load while timed
COMPONENTS = ("fluid", "IB", "loads", "membranes", "myocardium", "EP")


@dataclass
class Sample:
    """Best and mean wall seconds and the CPU seconds (process time, all threads) of the best sample."""

    best: float
    mean: float
    cpu: float


class Rounds:
    """Timings taken in interleaved rounds: every round times each registered function once, in turn,
    so that the shared machine's load drifts over all of them alike (best of, mean of the rounds)."""

    def __init__(self) -> None:
        self.fns: dict[str, Callable[[], object]] = {}

    def add(self, key: str, fn: Callable[[], object], warm: int = 1) -> None:
        for _ in range(warm):  # compile / load the cache, untimed
            fn()
        self.fns[key] = fn

    def run(self, repeats: int) -> dict[str, Sample]:
        wall: dict[str, list[float]] = {k: [] for k in self.fns}
        cpu: dict[str, list[float]] = {k: [] for k in self.fns}
        for _ in range(repeats):
            for k, fn in self.fns.items():
                c0, t0 = time.process_time(), time.perf_counter()
                fn()
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
        out = {}
        for k in self.fns:
            i = int(np.argmin(wall[k]))
            out[k] = Sample(float(wall[k][i]), float(np.mean(wall[k])), float(cpu[k][i]))
        return out


def grid_cells(params: LeftHeartParameters, h_mm: float) -> tuple[int, int, int]:
    lx, ly, lz = params.box_lengths_mm
    return (max(4, round(lx / h_mm)), max(4, round(ly / h_mm)), max(4, round(lz / h_mm)))


def step_budget(h_m: float, nu: float, stepping: TimeStepping) -> dict:
    """Fluid dt from the CFL at the peak jet and the explicit viscous limit; steps per beat."""
    dt_cfl = stepping.cfl * h_m / PEAK_JET_M_S
    dt_visc = stepping.viscous_number / (nu * 3.0 / h_m ** 2)
    dt = min(dt_cfl, dt_visc)
    return dict(dt_cfl=dt_cfl, dt_visc=dt_visc, dt=dt, steps=math.ceil(BEAT_S / dt - 1e-9),
                limit="CFL" if dt_cfl <= dt_visc else "viscous")


def membranes(heart) -> list[tuple[str, SpringNetwork, SpringNetwork]]:
    """(name, implicit network, Verlet twin) of every membrane of the heart."""
    mat = MembraneMaterial()
    c = heart.coupling
    out = []

    def add(name, mesh, thickness, clamped, fibre=None):
        kw = dict(fibre_direction=fibre, clamped=clamped)
        imp = SpringNetwork(mesh, mat, thickness, integrator="implicit", **kw)
        exp = SpringNetwork(mesh, mat, thickness, integrator="verlet", **kw)
        out.append((name, imp, exp))

    la_clamp = np.zeros(heart.la_endocardium.n_nodes, dtype=bool)
    la_clamp[c.mitral_ring_la] = True
    for ring in heart.pulmonary_inlets.rings:
        la_clamp[ring] = True
    add("la_endocardium", heart.la_endocardium, heart.la_wall_thickness_m, la_clamp)
    ao_clamp = np.zeros(heart.aorta.n_nodes, dtype=bool)
    ao_clamp[c.aortic_ring_aorta] = True
    add("aorta", heart.aorta, 2e-3, ao_clamp)
    for lf in heart.mitral_leaflets:
        add(f"mitral_{lf.name}", lf.mesh, lf.thickness_m, lf.clamped, lf.fibre)
    for k, lf in enumerate(heart.aortic_leaflets):
        add(f"aortic_cusp_{k}", lf.mesh, lf.thickness_m, lf.clamped, lf.fibre)
    return out


def marker_bodies(heart, nets: list[SpringNetwork]) -> list[Body]:
    """Markers on every wetted surface: the membranes' networks and the LV endocardium (whose nodes
    the myocardium will carry; a Verlet network here only as the marker carrier)."""
    lv = SpringNetwork(heart.lv_endocardium, MembraneMaterial(), 1e-3)
    return [DeformableBody(lv), *(DeformableBody(n) for n in nets)]


def measure_level(name: str, h_mm: float, lag_mm: float, repeats: int, threads: int, ep_ms: float,
                  log=print) -> dict:
    numba.set_num_threads(threads)
    params = LeftHeartParameters()
    t0 = time.perf_counter()
    heart = left_heart(params, spacing_mm=lag_mm)
    t_geo = time.perf_counter() - t0
    cells = grid_cells(params, h_mm)
    lengths = (1e-3 * h_mm * cells[0], 1e-3 * h_mm * cells[1], 1e-3 * h_mm * cells[2])
    box = Box(cells, lengths, {"x": Wall(), "y": Wall(), "z-": Open(), "z+": Wall()})
    h = 1e-3 * h_mm
    stepping = TimeStepping(viscous="explicit", cfl=0.5, advection="upwind3")
    budget = step_budget(h, NU_BLOOD, stepping)
    dt = budget["dt"]
    res: dict = dict(level=name, h_mm=h_mm, lagrangian_mm=lag_mm, cells=cells, n_cells=int(np.prod(cells)),
                     threads=threads, geometry_s=t_geo, **budget)
    log(f"[{name}] h = {h_mm} mm, {cells} cells, dt = {dt * 1e6:.1f} us ({budget['limit']}), "
        f"{budget['steps']} steps/beat; geometry {t_geo:.1f} s", flush=True)

    # ---- bandwidth and fluid -------------------------------------------------------------------
    rounds = Rounds()
    bandwidth: list[float] = []
    rounds.add("triad", lambda: bandwidth.append(triad_bandwidth(threads, repeats=2)))
    blood = FluidParameters(kinematic_viscosity_m2_per_s=NU_BLOOD, density_kg_per_m3=RHO_BLOOD)
    fluid = FluidSolver(box, blood, stepping, threads=threads, planner_effort="FFTW_ESTIMATE")
    Lx, Ly, Lz = lengths
    fluid.set_velocity(u=lambda x, y, z: np.sin(np.pi * x / Lx) * np.cos(2 * np.pi * z / Lz),
                       v=lambda x, y, z: 0.5 * np.sin(np.pi * y / Ly),
                       w=lambda x, y, z: 1.0 + 0.2 * np.cos(np.pi * x / Lx))
    rounds.add("fluid", lambda: fluid.advance(steps=1, dt=dt))
    rhs = np.random.default_rng(0).standard_normal(cells)
    pz = fluid.poisson

    def poisson3() -> None:
        for _ in range(3):
            pz.rhs[...] = rhs
            pz.solve()

    rounds.add("poisson", poisson3)
    fft: list[float] = []
    rounds.add("fft", lambda: fft.append(transform_time(fluid, 1)))
    res["bytes_per_step"] = step_bytes(fluid)

    # ---- IB and loads ----------------------------------------------------------------------------
    nets = membranes(heart)
    imp = [n for _, n, _ in nets]
    bodies = marker_bodies(heart, imp)
    ib = ImmersedBoundary(box, bodies, iterations=IB_ITERATIONS, density_kg_per_m3=RHO_BLOOD)
    pad = fluid.padded
    work = {k: pad[k].copy() for k in "uvw"}
    f = [np.zeros(box.padded_shape) for _ in range(3)]
    nx, ny, nz = cells

    def ib_step() -> None:
        ib.markers._X_last.fill(np.nan)  # the structure moved since the last step: new stencils once
        for k in range(3):  # what the fluid's forcing part does in each substep (sparse path)
            adt = dt / 3
            stage = Substep(step=0, substep=k, time_s=0.0, dt_substep_s=adt, time_end_s=adt, u=work["u"],
                            v=work["v"], w=work["w"], fx=f[0], fy=f[1], fz=f[2], box=box, forces_zero=True)
            ib(stage)
            ib.apply_sparse(stage, work["u"], work["v"], work["w"], adt)

    rounds.add("IB", ib_step)
    mk = ib.markers
    ev = LoadEvaluator(box, mk.n, 1.5, (1, -1))
    rounds.add("loads", lambda: ev.evaluate(pad, mk.X, mk.normal, mk.area, RHO_BLOOD, NU_BLOOD))
    res["markers"] = int(mk.n)

    # ---- membranes (implicit) and their explicit limit ---------------------------------------------
    rng = np.random.default_rng(1)
    loads = []
    for _, net, _ in nets:
        _, nrm, area = face_geometry(net.x, net.mesh.faces)
        nl = np.zeros_like(net.x)
        IK.faces_to_nodes(PRESSURE_PA * nrm * area[:, None], net.mesh.faces, nl)
        loads.append(nl)
        net.set_positions(net.x, 1e-3 * rng.standard_normal(net.x.shape))
    c0, t0 = time.process_time(), time.perf_counter()
    advance_networks(imp, dt, loads)  # compile + first factorisation
    res["membrane_first_step_s"] = time.perf_counter() - t0
    res["membrane_first_step_cpu_s"] = time.process_time() - c0
    fact0 = sum(n.factorisations for n in imp)
    rounds.add("membranes", lambda: advance_networks(imp, dt, loads), warm=0)
    res["membrane_nodes"] = int(sum(n.mesh.n_nodes for n in imp))
    verlet = {nm: ex.stable_time_step() for nm, _, ex in nets}
    leaf = [v for nm, v in verlet.items() if nm.startswith(("mitral", "aortic"))]
    res["verlet_leaflet_dt"] = float(min(leaf))
    res["verlet_wall_dt"] = float(min(verlet["la_endocardium"], verlet["aorta"]))

    # ---- myocardium (explicit tets) ---------------------------------------------------------------
    myo = heart.myocardium
    clamp = myo.points[:, 2] >= params.base_z_mm - 1e-6
    solid = TetSolid.from_mesh(myo, clamped=clamp)
    # substeps per fluid step: the stability bound under T_a in the reference configuration; the
    # timing at T_a = 0 (passed as values, so the active-stress path runs), stress-free and at rest,
    # so that repeats see the same state (a sudden T_a of 20 kPa without blood inverts tets within
    # ~0.5 ms at 2 mm) and the cost per substep is that of any state
    res["solid_dt"] = solid.stable_time_step(Ta_kPa=TA_KPA)
    res["solid_dt_passive"] = solid.stable_time_step(Ta_kPa=0.0)
    nsub = math.ceil(dt / res["solid_dt"])
    subs: list[int] = []
    rounds.add("myocardium", lambda: subs.append(solid.advance(dt, None, 0.0)))
    res["solid_substeps"] = float(nsub)
    res["tets"] = int(solid.n_tets)
    res["myo_nodes"] = int(solid.n_nodes)

    # ---- EP (monodomain TNNP on the LV wall and the LA wall) + active tension ------------------------
    apex = np.nonzero(myo.points[:, 2] <= params.lv_apex_z_mm + 2.0 * lag_mm)[0]
    prot = StimulusProtocol((StimulusSite("apex", apex, amplitude_uA_per_uF=52.0, duration_ms=1.0),), 0.0)
    cond = Conductivity.for_model(EP_MODEL)
    eps = [Monodomain(myo, EP_MODEL, cond, EP_DT_MS, prot)]
    la_site = StimulusSite("la", np.arange(min(8, heart.la_wall.n_nodes)), 52.0, 1.0)
    la_stim = StimulusProtocol((la_site,), 0.0)
    eps.append(Monodomain(heart.la_wall, EP_MODEL, cond, EP_DT_MS, la_stim))
    n_ep = int(round(ep_ms / EP_DT_MS))

    def ep_run() -> None:
        for ep in eps:
            ep.advance(n_ep * EP_DT_MS)

    rounds.add("EP", ep_run)
    tension = ActiveTension(myo.cells)
    rounds.add("tension", lambda: tension.step(eps[0].V, dt * 1e3))
    res["ep_nodes"] = int(sum(e.mesh.n_nodes for e in eps))
    res["ep_diffusion_substeps"] = int(max(e.n_sub for e in eps))
    res["ep_diffusion_limit_ms"] = float(min(explicit_stability_limit(e.K, e.mass) for e in eps))
    res["ep_ms_timed"] = n_ep * EP_DT_MS

    # ---- the timings, in interleaved rounds ------------------------------------------------------
    t = rounds.run(repeats)
    res["triad_GBs"] = max(bandwidth) / 1e9
    res["fft_ms"] = 1e3 * min(fft)
    res["membrane_refactorisations"] = sum(n.factorisations for n in imp) - fact0
    s_fl, s_po, s_ib, s_ld, s_mb, s_ep, s_ta = (t[k] for k in ("fluid", "poisson", "IB", "loads", "membranes",
                                                             "EP", "tension"))
    per_sub = nsub / float(np.mean(subs[1:]))  # substeps the timed calls took (stress-free bound)
    my = t["myocardium"]
    s_so = Sample(my.best * per_sub, my.mean * per_sub, my.cpu * per_sub)
    per_ms = 1.0 / (n_ep * EP_DT_MS)
    dt_ms = dt * 1e3
    ep = Sample((s_ep.best * per_ms) * dt_ms + s_ta.best, (s_ep.mean * per_ms) * dt_ms + s_ta.mean,
                (s_ep.cpu * per_ms) * dt_ms + s_ta.cpu)
    res["ep_ms_per_ms"] = 1e3 * s_ep.best * per_ms
    log(f"[{name}] fluid {s_fl.best * 1e3:.1f} ms (Poisson x3 {s_po.best * 1e3:.1f} ms), triad "
        f"{res['triad_GBs']:.1f} GB/s", flush=True)
    log(f"[{name}] IB {s_ib.best * 1e3:.1f} ms, loads {s_ld.best * 1e3:.1f} ms ({mk.n} markers)", flush=True)
    log(f"[{name}] membranes {s_mb.best * 1e3:.1f} ms ({res['membrane_nodes']} nodes; first step "
        f"{res['membrane_first_step_s']:.2f} s), Verlet limit leaflets "
        f"{res['verlet_leaflet_dt'] * 1e6:.2f} us", flush=True)
    log(f"[{name}] myocardium {s_so.best * 1e3:.1f} ms, {res['solid_substeps']:.1f} substeps "
        f"({solid.n_tets} tets, stable {res['solid_dt'] * 1e6:.1f} us)", flush=True)
    log(f"[{name}] EP {res['ep_ms_per_ms']:.1f} ms per simulated ms ({res['ep_nodes']} nodes, "
        f"{res['ep_diffusion_substeps']} diffusion substeps), tension {s_ta.best * 1e3:.2f} ms", flush=True)

    res["per_step"] = {"fluid": vars(s_fl), "IB": vars(s_ib), "loads": vars(s_ld), "membranes": vars(s_mb),
                       "myocardium": vars(s_so), "EP": vars(ep)}
    res["poisson"] = vars(s_po)
    res["count_per_step"] = {"fluid": "1 RK3", "IB": "3 substeps", "loads": "1", "membranes": "1 implicit",
                             "myocardium": f"{res['solid_substeps']:.0f} Verlet",
                             "EP": f"{dt_ms / EP_DT_MS:.1f} x {res['ep_diffusion_substeps']} diff."}
    return res


def leaflet_limit_exponent(measured: list[dict]) -> float:
    """Exponent q of the leaflets' Verlet limit ~ h^q, least squares over the measured levels (1 with
    fewer than two)."""
    if len(measured) < 2:
        return 1.0
    lh = np.log([r["lagrangian_mm"] for r in measured])
    ldt = np.log([r["verlet_leaflet_dt"] for r in measured])
    return float(np.polyfit(lh, ldt, 1)[0])


def estimate_paper(measured: list[dict]) -> dict:
    """The paper's grid, each component scaled linearly in its size from the finest measured level;
    the leaflets' explicit limit extrapolated with the exponent fitted over all measured levels."""
    ref = min(measured, key=lambda r: r["lagrangian_mm"])
    p = LeftHeartParameters()
    cells = (p.box_nodes_xy - 1, p.box_nodes_xy - 1, p.box_nodes_z - 1)
    h_mm = p.box_spacing_mm
    stepping = TimeStepping(viscous="explicit", cfl=0.5, advection="upwind3")
    budget = step_budget(1e-3 * h_mm, NU_BLOOD, stepping)
    r2 = (ref["lagrangian_mm"] / h_mm) ** 2  # surfaces
    r3 = (ref["lagrangian_mm"] / h_mm) ** 3  # volumes
    rc = float(np.prod(cells)) / ref["n_cells"]
    dt_ratio = budget["dt"] / ref["dt"]
    # solid: substeps ~ dt_fluid / dt_solid with dt_solid ~ h; EP: per-ms cost ~ nodes, the explicit
    # diffusion limit ~ h^2 (Monodomain: n_sub = ceil(dt / (0.9 limit))), the cost taken proportional
    # to the substeps (an upper bound: the ionic update is once per EP step)
    solid_sub = max(1.0, ref["solid_substeps"] * dt_ratio * (ref["lagrangian_mm"] / h_mm))
    limit = ref["ep_diffusion_limit_ms"] * (h_mm / ref["lagrangian_mm"]) ** 2
    ep_sub = max(1, math.ceil(EP_DT_MS / (0.9 * limit)))
    scale = {"fluid": rc, "IB": r2, "loads": r2, "membranes": r2,
             "myocardium": r3 * solid_sub / ref["solid_substeps"],
             "EP": r3 * dt_ratio * ep_sub / ref["ep_diffusion_substeps"]}
    per_step = {k: {q: v * scale[k] for q, v in ref["per_step"][k].items()} for k in COMPONENTS}
    q = leaflet_limit_exponent(measured)
    return dict(level="paper (estimated)", h_mm=h_mm, verlet_exponent=q,
                verlet_leaflet_dt=ref["verlet_leaflet_dt"] * (h_mm / ref["lagrangian_mm"]) ** q,
                lagrangian_mm=h_mm, cells=cells,
                n_cells=int(np.prod(cells)), threads=ref["threads"], estimated_from=ref["level"], **budget,
                markers=int(ref["markers"] * r2), membrane_nodes=int(ref["membrane_nodes"] * r2),
                tets=int(ref["tets"] * r3), ep_nodes=int(ref["ep_nodes"] * r3), solid_substeps=solid_sub,
                per_step=per_step, poisson={q: v * rc for q, v in ref["poisson"].items()},
                count_per_step={"fluid": "1 RK3", "IB": "3 substeps", "loads": "1",
                                "membranes": "1 implicit", "myocardium": f"{solid_sub:.0f} Verlet",
                                "EP": f"{budget['dt'] * 1e3 / EP_DT_MS:.1f} x {ep_sub:.0f} diff."})


def per_beat(r: dict) -> dict:
    n = r["steps"]
    out = {k: {"wall": n * r["per_step"][k]["best"], "mean": n * r["per_step"][k]["mean"],
               "cpu": n * r["per_step"][k]["cpu"]} for k in COMPONENTS}
    out["total"] = {q: sum(out[k][q] for k in COMPONENTS) for q in ("wall", "mean", "cpu")}
    out["poisson"] = {"wall": n * r["poisson"]["best"], "cpu": n * r["poisson"]["cpu"]}
    return out


def level_table(r: dict) -> str:
    b = per_beat(r)
    tot = b["total"]["wall"]
    est = "estimated" in r["level"]
    head = (f"**{r['level']}**: h = {r['h_mm']:.3g} mm, {'x'.join(map(str, r['cells']))} = "
            f"{r['n_cells'] / 1e6:.2f} M cells; {r['markers']} markers, {r['membrane_nodes']} membrane "
            f"nodes, {r['tets']} tets, {r['ep_nodes']} EP nodes; dt = {r['dt'] * 1e6:.1f} us "
            f"({r['limit']}-limited; CFL {r['dt_cfl'] * 1e6:.1f} us, viscous {r['dt_visc'] * 1e3:.1f} ms), "
            f"**{r['steps']} steps per beat**"
            + (f"; scaled from {r['estimated_from']}, not run" if est else "") + ".")
    rows = [head, "",
            "| component | per fluid step | ms per fluid step (best / mean) | CPU ms | s per beat "
            "| CPU-s per beat | share |", "|---|---|---|---|---|---|---|"]
    for k in COMPONENTS:
        s, pb = r["per_step"][k], b[k]
        rows.append(f"| {k} | {r['count_per_step'][k]} | {s['best'] * 1e3:.2f} / {s['mean'] * 1e3:.2f} | "
                    f"{s['cpu'] * 1e3:.2f} | {pb['wall']:.0f} | {pb['cpu']:.0f} | {pb['wall'] / tot:.0%} |")
        if k == "fluid":
            po = r["poisson"]
            rows.append(f"| &nbsp;&nbsp;of which Poisson | 3 solves | {po['best'] * 1e3:.2f} / "
                        f"{po['mean'] * 1e3:.2f} | {po['cpu'] * 1e3:.2f} | {b['poisson']['wall']:.0f} | "
                        f"{b['poisson']['cpu']:.0f} | {b['poisson']['wall'] / tot:.0%} |")
    t = b["total"]
    ms = sum(r["per_step"][k]["best"] for k in COMPONENTS) * 1e3
    rows.append(f"| **total** (component sum, coupling overheads not included) | | {ms:.1f} | "
                f"| **{t['wall']:.0f}** | {t['cpu']:.0f} | {t['wall'] / TARGET_S:.2f} x 15 min |")
    return "\n".join(rows)


def summary_table(results: list[dict]) -> str:
    rows = ["| level | h mm | cells | steps/beat | " + " | ".join(f"{k} s" for k in COMPONENTS)
            + " | total s/beat (mean) | CPU-s/beat | / 15 min | steps/beat for 15 min |",
            "|---|---|---|---|" + "---|" * (len(COMPONENTS) + 4)]
    for r in results:
        b = per_beat(r)
        t = b["total"]
        per = t["wall"] / r["steps"]
        rows.append(f"| {r['level']} | {r['h_mm']:.3g} | {r['n_cells'] / 1e6:.2f} M | {r['steps']} | "
                    + " | ".join(f"{b[k]['wall']:.0f}" for k in COMPONENTS)
                    + f" | {t['wall']:.0f} ({t['mean']:.0f}) | {t['cpu']:.0f} | {t['wall'] / TARGET_S:.2f} | "
                    f"{TARGET_S / per:.0f} |")
    return "\n".join(rows)


def bandwidth_table(results: list[dict]) -> str:
    rows = ["| level | triad GB/s | fluid MB moved per step | bytes per cell | bound ms (bytes/BW + FFT) "
            "| fluid step ms | step / bound |", "|---|---|---|---|---|---|---|"]
    for r in results:
        if "bytes_per_step" not in r:
            continue
        bound = 1e3 * r["bytes_per_step"] / (r["triad_GBs"] * 1e9) + r["fft_ms"]
        step = r["per_step"]["fluid"]["best"] * 1e3
        rows.append(f"| {r['level']} | {r['triad_GBs']:.1f} | {r['bytes_per_step'] / 1e6:.0f} | "
                    f"{r['bytes_per_step'] / r['n_cells']:.0f} | {bound:.1f} | {step:.1f} | "
                    f"{step / bound:.2f} |")
    return "\n".join(rows)


def multirate_text(results: list[dict], repeats: int) -> str:
    lines = []
    for r in results:
        vl = r["verlet_leaflet_dt"]
        if "verlet_exponent" in r:
            lines.append(
                f"- {r['level']}: fluid dt {r['dt'] * 1e6:.0f} us -> {r['steps']} steps per beat "
                f"({PAPER_STEPS_PER_BEAT / r['steps']:.0f}x fewer than the paper's 5e5); leaflet Verlet "
                f"limit extrapolated as h^{r['verlet_exponent']:.2f} from the measured levels: "
                f"{vl * 1e6:.2f} us, {BEAT_S / vl:.2g} steps per beat if the fluid step were tied to it.")
            continue
        lines.append(
            f"- {r['level']}: fluid dt {r['dt'] * 1e6:.0f} us -> {r['steps']} steps per beat "
            f"({PAPER_STEPS_PER_BEAT / r['steps']:.0f}x fewer than the paper's 5e5); myocardium Verlet limit "
            f"{r['solid_dt'] * 1e6:.1f} us under T_a (stress-free {r['solid_dt_passive'] * 1e6:.1f} us; "
            f"{r['solid_substeps']:.0f} substeps per fluid step); leaflet "
            f"membrane Verlet limit {vl * 1e6:.2f} us (LA/aorta wall {r['verlet_wall_dt'] * 1e6:.2f} us): "
            f"a fluid step tied to it would need {BEAT_S / vl:.2g} steps per beat; EP "
            f"{r['dt'] * 1e3 / EP_DT_MS:.1f} steps of {EP_DT_MS} ms per fluid step, "
            f"{r['ep_diffusion_substeps']} diffusion substep(s) each; "
            f"implicit membranes: first step (factorisations) {r['membrane_first_step_s']:.2f} s, "
            f"{r['membrane_refactorisations']} refactorisation(s) in the {repeats} timed steps.")
    return "\n".join(lines)


def report(results: list[dict], meta: dict) -> str:
    measured = [r for r in results if "estimated" not in r["level"]]
    subs = "/".join(f"{r['solid_substeps']:.0f}" for r in measured)
    paper_steps = next((str(r["steps"]) for r in results if "estimated" in r["level"]), "(not estimated)")
    parts = [
        f"Regenerate with `PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --write-doc` "
        f"(levels {', '.join(meta['levels'])}; {meta['runtime_s']:.0f} s this time). Machine: "
        f"{meta['machine']}, {meta['cpus']} CPUs, {meta['threads']} Numba/FFTW threads, load average "
        f"{meta['load'][0]:.2f} at the start and {meta['load'][1]:.2f} at the end; numba "
        f"{numba.__version__}, numpy {np.__version__}. All measured numbers come from this one run.",
        "",
        "**Component sum, coupling overheads not included**: each component is timed alone on the level's "
        "sizes and multiplied by how often a beat needs it; the coupled left-heart loop (hooks, 0D, exterior "
        "forcing, output, checkpoints) is not in it: `--coupled` times that loop itself (the section "
        "below). \"s per beat\" is wall "
        f"time on {meta['threads']} threads from the best sample (the shared machine only adds time; the "
        "mean is beside it); \"CPU-s\" is process time (all threads). Target (issue #8): 3d-coarse one beat "
        "in under 15 min on 2 cores.",
        "",
        f"Assumptions: beat {BEAT_S} s; fluid dt = min(CFL 0.5 (`TimeStepping().cfl`) x h / {PEAK_JET_M_S} "
        "m/s (peak jet of severe AS, axis-aligned), explicit viscous limit 0.5 h^2 / (3 nu)) with blood "
        f"nu = {NU_BLOOD} m^2/s; RK3, explicit viscous terms, upwind3, walls at x, y, z+, open z-; IB "
        f"{IB_ITERATIONS} direct-forcing iterations, stencils rebuilt every step; membranes implicit "
        f"(backward Euler, factorised CG) under {PRESSURE_PA / 1e3:g} kPa, default MembraneMaterial for "
        f"leaflets, LA and aorta; LV myocardium TetSolid (Guccione, kappa 1 MPa), "
        f"Verlet at 0.8 x its bound under T_a = {TA_KPA:g} kPa in the reference configuration (the bound "
        f"tightens as the wall deforms), cost per substep timed at rest; EP monodomain {EP_MODEL} at "
        f"{EP_DT_MS} ms on the LV tets and the LA wall triangles, plus the Nash-Panfilov tension once per "
        "fluid step.",
        "",
        "### Cost per beat by level", "", summary_table(results), "",
    ]
    for r in results:
        parts += [level_table(r), ""]
    parts += ["### Fluid step against the measured bandwidth", "",
              "Bytes as `benchmarks/bench_fluid.py` counts them (`step_bytes`: the kernels' minimum "
              "traffic with perfect cache reuse; the upwind3 tendency reads the same fields), triad = "
              "STREAM triad (Numba) measured in this run at each level.", "", bandwidth_table(results), "",
              "### Multirate: steps per beat and why not 5e5", "",
              multirate_text(results, meta["repeats"]), "",
              "Why so many fewer than the paper's 5e5 (dt = 1.6 us): a count of that order is what an "
              "explicit structure stepped together with the fluid sets (the leaflet networks' Verlet limit "
              "above, in steps per beat), not the flow. Here the membranes are implicit (one backward Euler "
              "step per fluid step whatever dt), the myocardium is sub-cycled at its own Verlet limit and "
              "EP at its own step, so the fluid steps at its CFL limit at the peak jet; dt ~ h then gives "
              f"the rest (coarser grids). On the paper's grid this would be {paper_steps} steps per beat. "
              "The price moves to the sub-cycled myocardium: its limit (kappa = 1 MPa, wave speed "
              f"~sqrt(kappa / rho) = 31 m/s against the {PEAK_JET_M_S:g} m/s jet) is {subs} x below the "
              "fluid step (both ~h); its share of the beat is in the tables above."]
    return "\n".join(parts)


def write_doc(text: str, begin: str = BEGIN, end: str = END, heading: str = "") -> None:
    """Replace the block between ``begin`` and ``end`` of the document (append it, after ``heading``,
    where it is not there yet)."""
    block = f"{begin}\n{text}\n{end}"
    if DOC.exists():
        old = DOC.read_text()
        if begin in old and end in old:
            new = old[:old.index(begin)] + block + old[old.index(end) + len(end):]
        else:
            new = old.rstrip() + "\n\n" + (heading + "\n\n" if heading else "") + block + "\n"
    else:
        new = ("# Left-heart FSEI: cost per beat by component\n\n"
               "Written by `benchmarks/bench_fsei.py --write-doc` between the markers below.\n\n"
               + (heading + "\n\n" if heading else "") + block + "\n")
    DOC.write_text(new)


# ---- the coupled left-heart loop (the real one, timed by component) ---------------------------------
#: the coupled loop's components, in the order of the tables; "fluid" is what the fluid step spends
#: outside the others (tendency, predictor, divergence and correction, boundary fills, the dense
#: forcing arrays' zeroing and adding, statistics and checks)
COUPLED_PARTS = ("fluid", "Poisson", "myocardium", "IB", "wall shell", "0D ends", "valves", "EP", "sampler")
COUPLED_MM = (2.5,)                  # 3d-coarse
COUPLED_STEPS = 30
COUPLED_WARM = 3
#: EP advanced alone to this time for the EP-active window: the His stimulus is at 160 ms; at 200 ms (2.5 mm)
#: 42 % of the LV is depolarised, its tension 4.8 kPa on average and 28 kPa at most (at 250 ms, 29 and 39 kPa:
#: put at once on the resting blood, that inverted tets within 10 steps)
EP_ACTIVE_MS = 200.0
C_BEGIN, C_END = "<!-- bench_fsei:coupled:begin -->", "<!-- bench_fsei:coupled:end -->"


class PartClock:
    """Wall (``perf_counter``) and CPU (``process_time``) seconds and calls, accumulated per part."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def reset(self) -> None:
        self.wall.clear()
        self.cpu.clear()
        self.calls.clear()

    def timed(self, part: str, fn: Callable) -> Callable:
        def run(*args, **kwargs):
            c0, t0 = time.process_time(), time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.wall[part] = self.wall.get(part, 0.0) + time.perf_counter() - t0
                self.cpu[part] = self.cpu.get(part, 0.0) + time.process_time() - c0
                self.calls[part] = self.calls.get(part, 0) + 1
        return run


class TimedForcing:
    """A fluid forcing timed under ``part``; it offers the fluid the sparse path exactly when the wrapped
    forcing does (``sparse``, ``apply_sparse``, timed under the same part), so the step is unchanged."""

    def __init__(self, clock: PartClock, part: str, inner) -> None:
        self.inner = inner
        self._call = clock.timed(part, inner)
        self._sparse = clock.timed(part, inner.apply_sparse) if hasattr(inner, "apply_sparse") else None

    @property
    def sparse(self) -> bool:
        return bool(getattr(self.inner, "sparse", False))

    def __call__(self, stage: Substep) -> None:
        self._call(stage)

    def apply_sparse(self, stage: Substep, tu: np.ndarray, tv: np.ndarray, tw: np.ndarray,
                     scale: float) -> None:
        assert self._sparse is not None
        self._sparse(stage, tu, tv, tw, scale)


def _part_of(obj) -> str:
    """The coupled part a registered forcing or post-step hook belongs to (by its type)."""
    from solver.coupling.ends import InletEnd, OutletEnd, PressurePlug
    from solver.coupling.heart_run import HeartRun
    from solver.coupling.heart_walls import WallShell
    from solver.coupling.immersed_solid import ImmersedSolid

    owner = getattr(obj, "__self__", obj)
    if isinstance(owner, ImmersedSolid):
        return "myocardium"
    if isinstance(owner, (PressurePlug, InletEnd, OutletEnd)):
        return "0D ends"
    if isinstance(owner, WallShell):
        return "wall shell"
    if isinstance(owner, ImmersedBoundary):
        return "IB"
    if isinstance(owner, HeartRun):
        hooks = {"_valves": "valves", "_ep": "EP", "_sample": "sampler"}
        return hooks.get(obj.__name__, f"run.{obj.__name__}")
    return type(owner).__name__  # an unforeseen component is reported under its own name


class CoupledTimer:
    """Wrap every forcing and post-step hook of ``run``'s fluid and its Poisson solve (on the instance)
    in :class:`PartClock` timers; :meth:`remove` puts the originals back. ``ep_offset_ms`` is added to the
    time the EP hook is given (the EP-active window: EP advanced alone ahead of the fluid's clock)."""

    def __init__(self, run, clock: PartClock) -> None:
        fl = run.scene.fluid
        self.fluid, self.clock = fl, clock
        self.ep_offset_ms = 0.0
        self._forcings = list(fl._forcings)
        self._after = list(fl._forcings_after)
        self._posts = list(fl._post_steps)
        self.registered: dict[str, int] = {}  # forcings per part
        self.hooks: dict[str, int] = {}  # post-step hooks per part
        fl._forcings[:] = [self._forcing(f) for f in self._forcings]
        fl._forcings_after[:] = [self._forcing(f) for f in self._after]
        fl._post_steps[:] = [self._post(h) for h in self._posts]
        pz = fl.poisson
        pz.solve = clock.timed("Poisson", pz.solve)  # type: ignore[method-assign]

    def _forcing(self, f) -> TimedForcing:
        part = _part_of(f)
        self.registered[part] = self.registered.get(part, 0) + 1
        return TimedForcing(self.clock, part, f)

    def _post(self, hook: Callable) -> Callable:
        part = _part_of(hook)
        self.hooks[part] = self.hooks.get(part, 0) + 1
        if part != "EP":
            return self.clock.timed(part, hook)

        def shifted(fl, step: int, time_s: float, dt_s: float) -> None:
            hook(fl, step, time_s + 1e-3 * self.ep_offset_ms, dt_s)
        return self.clock.timed(part, shifted)

    def remove(self) -> None:
        fl = self.fluid
        fl._forcings[:] = self._forcings
        fl._forcings_after[:] = self._after
        fl._post_steps[:] = self._posts
        del fl.poisson.solve  # the class's method again


def coupled_bytes(fluid: FluidSolver) -> dict[str, float]:
    """Bytes one fluid step of the coupled scene moves at least (perfect cache reuse): the explicit RK3
    step as ``bench_fluid.step_bytes`` counts it, plus the dense forcing path of each substep (the three
    force arrays zeroed, 3A written, then added to the velocity, 3A read and 3A read and written:
    12A per substep, A = one padded field); the forcings' own traffic (sparse, at their points) and
    the FFTs' are not counted (the FFTs are timed on their own, ``transform_time``)."""
    A = fluid.padded["u"].nbytes
    return {"rk3": step_bytes(fluid), "forcing_arrays": 3 * 12 * A, "A": A}


def _window(run, timer: CoupledTimer, steps: int, label: str, log=print) -> dict:
    """Time ``steps`` fluid steps of the coupled run, every part apart."""
    sc = run.scene
    fl = sc.fluid
    clock = timer.clock
    dt_cap = float(fl.stepping.dt_max_s)
    per_step: list[float] = []
    dts: list[float] = []
    dt_cfl: list[float] = []
    marks = [0.0, 0.0]  # wall and CPU clock at the end of the last whole step
    last: list[dict] = [{}, {}, {}]  # the parts' clocks then

    def stamp(f, step: int, time_s: float, dt_s: float) -> None:
        now = time.perf_counter()
        per_step.append(now - marks[0])
        marks[0], marks[1] = now, time.process_time()
        last[:] = [dict(clock.wall), dict(clock.cpu), dict(clock.calls)]
        dts.append(dt_s)
        rate = float(f._cfl_rate)
        dt_cfl.append(f.stepping.cfl / rate if rate > 0.0 else math.inf)

    e_ref = 0.5 * float(np.prod(sc.box.lengths))  # as run_heart: kinematic, a 1 m/s scale
    blocks0, t0_s = sc.ep._block, fl.time_s
    fl.add_post_step(stamp)
    clock.reset()
    diverged = ""
    c0 = time.process_time()
    marks[0] = w0 = time.perf_counter()
    try:
        fl.advance(steps=steps, energy_reference=e_ref)
    except SolverDiverged as err:  # reported over the steps done: the clocks as the last whole step ended
        diverged = str(err)
        log(f"[coupled {label}] diverged after {len(per_step)} steps: {err}", flush=True)
    finally:
        fl._post_steps.remove(stamp)
    wall, cpu = marks[0] - w0, marks[1] - c0
    steps = len(per_step)
    if steps == 0:
        return dict(label=label, steps=0, diverged=diverged)
    clock.wall, clock.cpu, clock.calls = last
    parts = {p: {"wall": clock.wall.get(p, 0.0), "cpu": clock.cpu.get(p, 0.0), "calls": clock.calls.get(p, 0)}
             for p in COUPLED_PARTS if p != "fluid"}
    for p in clock.wall:  # anything unforeseen
        if p not in parts:
            parts[p] = {"wall": clock.wall[p], "cpu": clock.cpu[p], "calls": clock.calls[p]}
    parts["fluid"] = {"wall": wall - sum(v["wall"] for v in parts.values()),
                      "cpu": cpu - sum(v["cpu"] for v in parts.values()), "calls": steps}
    for v in parts.values():
        v["share"] = v["wall"] / wall
        v["cpu_share"] = v["cpu"] / cpu if cpu > 0 else math.nan
    ta = sc.ep.tension_kPa()["lv"]
    out = dict(label=label, steps=steps, t0_s=t0_s, t1_s=fl.time_s, ep_t0_ms=1e3 * t0_s + timer.ep_offset_ms,
               ep_blocks=int(sc.ep._block - blocks0), ta_lv_mean_kPa=float(np.mean(ta)),
               ta_lv_max_kPa=float(np.max(ta)), wall_s=wall, cpu_s=cpu, step_wall_s=wall / steps,
               step_cpu_s=cpu / steps, step_wall_min_s=float(min(per_step)),
               step_wall_median_s=float(np.median(per_step)), step_wall_max_s=float(max(per_step)),
               dt_mean_s=float(np.mean(dts)), dt_min_s=float(min(dts)), dt_cap_s=dt_cap,
               cap_bound_steps=int(sum(abs(d - dt_cap) <= 1e-9 * dt_cap for d in dts)),
               dt_cfl_min_s=float(min(dt_cfl)), parts=parts, diverged=diverged)
    log(f"[coupled {label}] {steps} steps in {wall:.2f} s wall ({cpu:.2f} s CPU): "
        f"{1e3 * wall / steps:.0f} ms per step; " + ", ".join(
            f"{p} {100 * parts[p]['share']:.0f}%" for p in COUPLED_PARTS if p in parts), flush=True)
    return out


def parse_variant(text: str) -> dict:
    """``"key=value,key=value"`` -> overrides of ``HeartSceneParameters`` (values as Python literals)."""
    import ast
    from dataclasses import fields

    from solver.coupling.heart_scene import HeartSceneParameters

    names = {f.name for f in fields(HeartSceneParameters)} - {"spacing_mm", "threads", "geometry"}
    out: dict = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        key, sep, val = item.partition("=")
        if not sep or key.strip() not in names:
            raise InputError("A variant is key=value pairs of HeartSceneParameters "
                             f"({', '.join(sorted(names))}); got {item!r}.", field="variants")
        try:
            out[key.strip()] = ast.literal_eval(val.strip())
        except (ValueError, SyntaxError) as err:
            raise InputError(f"Variant value {val!r} is not a number or literal.", field="variants") from err
    return out


def measure_coupled(h_mm: float, steps: int, warm: int, threads: int, severity: str = "normal",
                    ep_active_ms: float = EP_ACTIVE_MS, checkpoint: Path | None = None,
                    variant: dict | None = None, log=print) -> dict:
    """The heart levels' scene at ``h_mm`` (``heart_level.scene_parameters``, its hydraulic offset included;
    ``variant`` overrides it) with ``HeartRun``'s hooks, timed by part
    over ``steps`` fluid steps in two windows (a third from ``checkpoint`` if given):

    - ``rest``: from rest after ``warm`` untimed steps (Numba compiled or loaded from its cache);
      the LV not yet activated (EP runs its blocks all the same: its cost does not depend on the state);
    - ``EP active``: EP then advanced alone to ``ep_active_ms`` (timed: EP ms per simulated ms) and
      the EP hook given the fluid's time plus the offset, so that the LV's tension (rising after the
      His stimulus at 160 ms) drives the myocardium; the fluid, valves and 0D stay where the rest
      window left them (a state no run passes through, its costs those of a systolic step);
    - ``checkpoint``: a ``HeartRun`` checkpoint of the same case and spacing restored, ``warm`` untimed
      steps, then the window (a real state of a run).

    The bandwidth (STREAM triad) and the Poisson transforms are measured in the same process."""
    from solver.case import Case
    from solver.coupling.heart_level import scene_parameters
    from solver.coupling.heart_run import HeartRun
    from solver.coupling.heart_scene import build_heart_scene

    numba.set_num_threads(threads)
    t0 = time.perf_counter()
    variant = dict(variant or {})
    params = replace(scene_parameters(h_mm), threads=threads, **variant)
    scene = build_heart_scene(Case(severity=severity), params)
    run = HeartRun(scene)
    build = time.perf_counter() - t0
    fl = scene.fluid
    cells = scene.box.cells
    period = float(scene.sensors["period_s"])
    dt_cap = float(scene.sensors["dt_solid_s"])
    res: dict = dict(level=f"coupled {h_mm:g} mm", h_mm=h_mm, severity=severity, cells=cells, variant=variant,
                     n_cells=int(np.prod(cells)), threads=threads, build_s=build, period_s=period,
                     dt_solid_s=dt_cap, markers=int(scene.ib.markers.n), tets=int(scene.solid.n_tets),
                     myo_nodes=int(scene.solid.n_nodes),
                     ep_nodes=int(scene.ep.lv.mesh.n_nodes + scene.ep.la.mesh.n_nodes),
                     cfl=float(fl.stepping.cfl), load_start=os.getloadavg()[0])
    log(f"[coupled {h_mm:g} mm] {cells} cells, {res['markers']} direct-forcing markers, {res['tets']} tets, "
        f"dt cap {dt_cap * 1e6:.1f} us; scene built in {build:.1f} s", flush=True)
    bandwidth = [triad_bandwidth(threads, repeats=4)]
    clock = PartClock()
    timer = CoupledTimer(run, clock)
    res["registered"], res["hooks"] = timer.registered, timer.hooks
    windows = []

    def warm_then_time(label: str) -> None:
        w0 = time.perf_counter()
        try:
            fl.advance(steps=warm)
        except SolverDiverged as err:
            log(f"[coupled {label}] diverged in the warm-up: {err}", flush=True)
            windows.append(dict(label=label, steps=0, diverged=f"in the warm-up: {err}"))
            return
        warm_s = time.perf_counter() - w0  # the first window's: with Numba's compilation or cache loading
        windows.append({**_window(run, timer, steps, label, log), "warm_s": warm_s})

    try:
        warm_then_time("rest")
        if ep_active_ms > 0.0:
            t_ep = 1e3 * fl.time_s
            c0, w0 = time.process_time(), time.perf_counter()
            scene.ep.advance_to(ep_active_ms)
            ep_wall, ep_cpu = time.perf_counter() - w0, time.process_time() - c0
            res["ep_alone"] = dict(from_ms=t_ep, to_ms=ep_active_ms, wall_s=ep_wall, cpu_s=ep_cpu,
                                   wall_ms_per_ms=1e3 * ep_wall / (ep_active_ms - t_ep))
            timer.ep_offset_ms = ep_active_ms - t_ep
            scene.myocardium.set_tension(scene.ep.tension_kPa()["lv"])
            warm_then_time("EP active")
            timer.ep_offset_ms = 0.0
        if checkpoint is not None:
            with np.load(checkpoint) as z:
                run.restore({k: z[k] for k in z.files})
            warm_then_time(f"checkpoint t = {fl.time_s + warm * dt_cap:.3f} s")
    finally:
        timer.remove()
    bandwidth.append(triad_bandwidth(threads, repeats=4))
    res["triad_GBs"] = max(bandwidth) / 1e9
    res["fft_ms"] = 1e3 * transform_time(fl, 5)
    res["bytes"] = coupled_bytes(fl)
    res["windows"] = windows
    res["load_end"] = os.getloadavg()[0]
    return res


def coupled_beat(r: dict, w: dict) -> dict:
    """Steps, wall minutes and CPU seconds per simulated beat of window ``w``: the beat's length over the
    window's mean step (the cap, where the CFL did not bind), times the window's seconds per step."""
    n = r["period_s"] / w["dt_mean_s"]
    return dict(steps=n, wall_min=n * w["step_wall_s"] / 60.0, cpu_s=n * w["step_cpu_s"],
                target_ratio=n * w["step_wall_s"] / TARGET_S)


def coupled_bandwidth(r: dict, w: dict) -> dict:
    """The fluid's share of the step (fluid + Poisson) against bytes / triad + the FFTs' time, in wall
    time and in CPU time per thread (what the fluid ran, without the waits of a shared machine)."""
    by = r["bytes"]["rk3"] + r["bytes"]["forcing_arrays"]
    bound = by / (r["triad_GBs"] * 1e9) + 1e-3 * r["fft_ms"]
    fluid = (w["parts"]["fluid"]["wall"] + w["parts"]["Poisson"]["wall"]) / w["steps"]
    cpu = (w["parts"]["fluid"]["cpu"] + w["parts"]["Poisson"]["cpu"]) / (w["steps"] * r["threads"])
    return dict(bytes=by, bound_s=bound, fluid_s=fluid, ratio=fluid / bound, fluid_cpu_s=cpu,
                cpu_ratio=cpu / bound)


def _scene(r: dict) -> str:
    var = ", ".join(f"{k} {v}" for k, v in r.get("variant", {}).items())
    return f"{r['h_mm']:g} mm, {r['threads']} thr." + (f" ({var})" if var else "")


def coupled_report(results: list[dict], meta: dict) -> str:
    """The coupled runs' tables (markdown): per window the step, the beat and the target ratio; the
    shares by part; the fluid against the bandwidth; the notes (step cap, EP alone, divergences)."""
    timed = [(r, w) for r in results for w in r["windows"] if w["steps"]]
    lines = [
        f"Regenerate with `{meta['command']}` ({meta['runtime_s']:.0f} s this time). Machine: "
        f"{meta['machine']}, {meta['cpus']} CPUs, run under `nice -n {meta['nice']}`, load average "
        f"{meta['load'][0]:.2f} at the start and {meta['load'][1]:.2f} at the end"
        + (" (other processes shared the cores: a 2-thread step waits for its slower thread, and the wall "
           "time exceeds the CPU time where the process waited)" if max(meta["load"]) > 0.5 else "")
        + f"; code at {meta['git']}. All numbers come from this one run.",
        "",
        "**Per beat** (the slower window of each scene; wall time, then CPU time, each against the "
        "15 minutes): "]
    summary = []
    for r in results:
        ws = [w for w in r["windows"] if w["steps"]]
        if ws:
            wall = max(coupled_beat(r, w)["wall_min"] for w in ws)
            cpu = max(coupled_beat(r, w)["cpu_s"] for w in ws)
            summary.append(f"{_scene(r)}: {wall:.1f} min wall ({wall * 60 / TARGET_S:.2f} x), "
                           f"**{cpu / 60:.1f} CPU-min ({cpu / TARGET_S:.2f} x)**")
    lines[-1] += "; ".join(summary) + (
        ". On a shared machine the wall time counts the waits for a core; with 1 thread the CPU time is "
        "about what the step takes on a core of its own (memory traffic still shared); with 2 threads "
        "the CPU time is the sum over both.")
    lines += [
        "",
        "**The coupled loop itself**: `build_heart_scene` + `HeartRun` (the myocardium as an immersed "
        "solid, 0D plugs, wall shell, direct-forcing IB of the rigid walls and the reduced-order "
        "leaflets, the valves', EP's and the sampler's post-step hooks), advanced by `fluid.advance` "
        "at its step cap. Every forcing and post-step hook of the fluid, and the Poisson solve, is "
        "wrapped in a timer by the benchmark (nothing in `solver/` changed); \"fluid\" is the rest of "
        "the step (tendency, predictor, divergence and correction, boundary fills, the dense force "
        "arrays, statistics and checks). Windows of "
        f"{meta['steps']} steps after {meta['warm']} untimed ones: *rest* (from rest; the LV not yet "
        f"activated); *EP active* (EP advanced alone to {meta['ep_active_ms']:g} ms, after the His stimulus "
        "at 160 ms, then given the fluid's time plus that offset: the LV's tension drives the "
        "myocardium while the fluid, valves and 0D are where the rest window left them, a state no run "
        "passes through). Per beat: steps = beat / the window's mean step; wall and CPU = steps x "
        "the window's mean seconds per step; target (issue #8) 15 min per beat.",
        "",
        "| scene | cells | window | ms per step (mean / median / min) | CPU ms per step | dt us (cap) "
        "| capped steps | min CFL dt us | steps per beat | wall min per beat | CPU-s per beat | / 15 min |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r, w in timed:
        b = coupled_beat(r, w)
        lines.append(
            f"| {_scene(r)} | {'x'.join(map(str, r['cells']))} | {w['label']} | "
            f"{1e3 * w['step_wall_s']:.0f} / {1e3 * w['step_wall_median_s']:.0f} / "
            f"{1e3 * w['step_wall_min_s']:.0f} | {1e3 * w['step_cpu_s']:.0f} | "
            f"{1e6 * w['dt_mean_s']:.1f} ({1e6 * w['dt_cap_s']:.1f}) | {w['cap_bound_steps']}/{w['steps']} | "
            f"{1e6 * w['dt_cfl_min_s']:.0f} | {b['steps']:.0f} | {b['wall_min']:.1f} | {b['cpu_s']:.0f} | "
            f"**{b['target_ratio']:.2f}** |")
    lines += ["", "Where the time goes: share of the window's wall time (CPU share), calls in the window.",
              "",
              "| scene | window | " + " | ".join(COUPLED_PARTS) + " |",
              "|---|---|" + "---|" * len(COUPLED_PARTS)]
    for r, w in timed:
        cells = []
        for p in COUPLED_PARTS:
            v = w["parts"].get(p)
            cells.append("-" if v is None else
                         f"{100 * v['share']:.0f}% ({100 * v['cpu_share']:.0f}%), {v['calls']}")
        lines.append(f"| {_scene(r)} | {w['label']} | " + " | ".join(cells) + " |")
    lines += ["", "The fluid (fluid + Poisson above) against the memory bandwidth measured in this run "
              "(STREAM triad before and after the windows, the best): bytes = the explicit RK3 step as "
              "`bench_fluid.step_bytes` counts them (the kernels' minimum traffic with perfect cache "
              "reuse) + the dense forcing path, 12 padded fields per substep (the force arrays zeroed, "
              "then added to the velocity); bound = bytes / triad + the Poisson FFTs' time (timed alone). "
              "CPU / threads: the fluid's CPU time averaged over its threads (an idle thread counts "
              "nothing, so with 2 threads on busy cores it undercounts).",
              "",
              "| scene | window | triad GB/s | MB per step | bytes per cell | bound ms | fluid ms per step "
              "(wall; CPU / threads) | fluid / bound (wall; CPU) |", "|---|---|---|---|---|---|---|---|"]
    for r, w in timed:
        bw = coupled_bandwidth(r, w)
        lines.append(f"| {_scene(r)} | {w['label']} | {r['triad_GBs']:.1f} | {bw['bytes'] / 1e6:.0f} | "
                     f"{bw['bytes'] / r['n_cells']:.0f} | {1e3 * bw['bound_s']:.1f} | "
                     f"{1e3 * bw['fluid_s']:.1f}; {1e3 * bw['fluid_cpu_s']:.1f} | {bw['ratio']:.2f}; "
                     f"{bw['cpu_ratio']:.2f} |")
    lines.append("")
    r0 = results[0]
    lines.append(f"Every scene: forcings {r0['registered']}, post-step hooks {r0['hooks']} (per part). "
                 "The step is the cap `sensors['dt_solid_s']` (the immersed myocardium's explicit-force "
                 "limit) on the \"capped steps\"; the CFL limit (cfl / max sum |u_i| / h, the \"min CFL "
                 "dt\" column) binds only above sum |u_i| = cfl h / cap (below, per scene).")
    lines.append("")
    for r in results:
        s = (f"- {_scene(r)}: {r['markers']} direct-forcing markers, {r['tets']} tets, {r['ep_nodes']} EP "
             f"nodes; scene built in {r['build_s']:.0f} s; cap {r['dt_solid_s'] * 1e6:.1f} us, the CFL "
             f"binding above {r['cfl'] * 1e-3 * r['h_mm'] / r['dt_solid_s']:.1f} m/s.")
        if (r["registered"], r["hooks"]) != (r0["registered"], r0["hooks"]):
            s += f" Forcings {r['registered']}, hooks {r['hooks']}."
        ea = r.get("ep_alone")
        if ea:
            s += (f" EP alone {ea['from_ms']:.1f} -> {ea['to_ms']:g} ms: {ea['wall_s']:.1f} s "
                  f"({ea['wall_ms_per_ms']:.1f} ms per simulated ms).")
        for w in r["windows"]:
            if w.get("diverged"):
                s += f" The {w['label']} window diverged after {w['steps']} timed steps: {w['diverged']}"
            elif "ta_lv_mean_kPa" in w:
                s += (f" {w['label']}: {w['ep_blocks']} EP blocks, LV tension {w['ta_lv_mean_kPa']:.1f} kPa "
                      f"mean, {w['ta_lv_max_kPa']:.1f} max.")
        lines.append(s)
    return "\n".join(lines)


def _git_state() -> str:
    """HEAD and the files of ``solver/`` changed in the working tree (other sessions edit it)."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "solver"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return "(git not available)"
    changed = [ln[3:] for ln in dirty if ln.strip()]
    return f"{head}" + (f" with uncommitted changes to {', '.join(changed)}" if changed else "")


def coupled_output(results: list[dict], meta: dict, args: argparse.Namespace,
                   write_json: bool = True) -> list[dict]:
    """Print the coupled report; write its JSON (``--json``) and its section of the document
    (``--write-doc``)."""
    text = coupled_report(results, meta)
    print()
    print(text)
    if args.json and write_json:
        args.json.write_text(json.dumps(dict(meta=meta, coupled=results), indent=1, default=float))
    if args.write_doc:
        if min(r["h_mm"] for r in results) > 2.5:
            raise SystemExit("--write-doc needs the 3d-coarse scene (--coupled-mm 2.5)")
        write_doc(text, C_BEGIN, C_END, "## The coupled loop, timed by part")
        print(f"\nwrote {DOC.relative_to(ROOT)}")
    return results


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", nargs="+", default=list(DEFAULT_LEVELS), choices=sorted(LEVELS))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, default=min(2, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    ap.add_argument("--ep-ms", type=float, default=2.0, help="simulated EP time per timed sample (ms)")
    ap.add_argument("--tiny", action="store_true", help="one tiny level (10 mm cells): the smoke test")
    ap.add_argument("--no-paper", action="store_true", help="leave out the paper-grid estimate")
    ap.add_argument("--coupled", action="store_true",
                    help="time the coupled loop (build_heart_scene + HeartRun) by part, not the components")
    ap.add_argument("--coupled-mm", type=float, nargs="+", default=list(COUPLED_MM),
                    help="grid spacings (mm) of the coupled scenes (2.5: 3d-coarse, 2.0: 3d-medium)")
    ap.add_argument("--coupled-threads", type=int, nargs="+", default=[2],
                    help="Numba/FFTW threads of the coupled scenes (each count a scene of its own)")
    ap.add_argument("--coupled-steps", type=int, default=COUPLED_STEPS, help="timed fluid steps per window")
    ap.add_argument("--coupled-warm", type=int, default=COUPLED_WARM, help="untimed steps before each window")
    ap.add_argument("--ep-active-ms", type=float, default=EP_ACTIVE_MS,
                    help="EP advanced alone to this time (ms) for the EP-active window (0: no such window)")
    ap.add_argument("--checkpoint", type=Path, help="also time a window from this HeartRun checkpoint "
                    "(same case and spacing; with one --coupled-mm)")
    ap.add_argument("--severity", default="normal", help="the Case of the coupled scene")
    ap.add_argument("--variants", nargs="+", default=[],
                    help="besides the default scene, scenes with these HeartSceneParameters overrides, "
                    "each 'key=value,key=value' (e.g. 'seal_points_per_edge=0,pressure_wall_mesh_ratio=1')")
    ap.add_argument("--write-doc", action="store_true", help=f"rewrite the marked section of {DOC.name}")
    ap.add_argument("--from-json", type=Path, help="with --coupled: no timing, the report of a JSON that "
                    "--coupled --json wrote (its measurements, its command)")
    ap.add_argument("--json", type=Path, help="also write the measurements as JSON here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    if args.coupled:
        if args.coupled_steps < 1 or args.coupled_warm < 1 or min(args.coupled_threads) < 1:
            raise InputError("--coupled-steps, --coupled-warm and --coupled-threads must be at least 1.",
                             field="coupled_steps")
        if args.checkpoint is not None and len(args.coupled_mm) != 1:
            raise InputError("--checkpoint needs exactly one --coupled-mm.", field="checkpoint")
        if args.from_json is not None:
            data = json.loads(args.from_json.read_text())
            return coupled_output(data["coupled"], data["meta"], args, write_json=False)
        variants = [{}, *(parse_variant(v) for v in args.variants)]
        results = [measure_coupled(h, args.coupled_steps, args.coupled_warm, th, args.severity,
                                   args.ep_active_ms, args.checkpoint, var)
                   for h in args.coupled_mm for th in args.coupled_threads for var in variants]
        cmd = ("PYTHONPATH=. .venv/bin/python benchmarks/bench_fsei.py --coupled --coupled-mm "
               + " ".join(f"{h:g}" for h in args.coupled_mm) + " --coupled-threads "
               + " ".join(map(str, args.coupled_threads))
               + f" --coupled-steps {args.coupled_steps}"
               + "".join(f" --variants {v!r}" if k == 0 else f" {v!r}" for k, v in enumerate(args.variants))
               + " --write-doc"
               + (f" --json {args.json}" if args.json else ""))
        meta = dict(command=cmd, runtime_s=time.perf_counter() - t0,
                    machine=f"{platform.machine()} {platform.processor() or ''}".strip(), cpus=os.cpu_count(),
                    load=(load0, os.getloadavg()[0]), nice=os.nice(0), steps=args.coupled_steps,
                    warm=args.coupled_warm, ep_active_ms=args.ep_active_ms, git=_git_state())
        return coupled_output(results, meta, args)
    if args.tiny:
        specs = [TINY]
    else:
        specs = [(name, LEVELS[name], LEVELS[name]) for name in sorted(args.levels, key=lambda n: -LEVELS[n])]
    results = [measure_level(name, h, lag, args.repeats, args.threads, args.ep_ms) for name, h, lag in specs]
    if not args.no_paper:
        results.append(estimate_paper(results))
    meta = dict(levels=[s[0] for s in specs], runtime_s=time.perf_counter() - t0,
                machine=f"{platform.machine()} {platform.processor() or ''}".strip(), cpus=os.cpu_count(),
                threads=args.threads, load=(load0, os.getloadavg()[0]), repeats=args.repeats)
    text = report(results, meta)
    print()
    print(text)
    if args.json:
        args.json.write_text(json.dumps(dict(meta=meta, results=results), indent=1, default=float))
    if args.write_doc:
        if args.tiny:
            raise SystemExit("--write-doc with --tiny would overwrite the document with the smoke-test grid")
        write_doc(text)
        print(f"\nwrote {DOC.relative_to(ROOT)}")
    return results

if __name__ == "__main__":
    main()
