"""Left-heart FSEI cost model: seconds per simulated beat per level, by component, on this machine.

The coupled left-heart loop does not exist yet, so this is a *component* cost model: every piece the
loop will call is built on the level's real sizes and timed on its own, in one run, in one process,
with the machine's memory bandwidth measured beside it; the cost of a beat is the sum of each
component's time times how often a beat needs it ("component sum, coupling overheads not
included": no hooks, no 0D, no exterior forcing, no output, no checkpoints).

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
from dataclasses import dataclass  # noqa: E402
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
        "forcing, output, checkpoints) is not in it and is to be timed against it. \"s per beat\" is wall "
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


def write_doc(text: str) -> None:
    block = f"{BEGIN}\n{text}\n{END}"
    if DOC.exists():
        old = DOC.read_text()
        if BEGIN in old and END in old:
            new = old[:old.index(BEGIN)] + block + old[old.index(END) + len(END):]
        else:
            new = old.rstrip() + "\n\n" + block + "\n"
    else:
        new = ("# Left-heart FSEI: cost per beat by component\n\n"
               "Written by `benchmarks/bench_fsei.py --write-doc` between the markers below.\n\n"
               + block + "\n")
    DOC.write_text(new)


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", nargs="+", default=list(DEFAULT_LEVELS), choices=sorted(LEVELS))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, default=min(2, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    ap.add_argument("--ep-ms", type=float, default=2.0, help="simulated EP time per timed sample (ms)")
    ap.add_argument("--tiny", action="store_true", help="one tiny level (10 mm cells): the smoke test")
    ap.add_argument("--no-paper", action="store_true", help="leave out the paper-grid estimate")
    ap.add_argument("--write-doc", action="store_true", help=f"rewrite the marked section of {DOC.name}")
    ap.add_argument("--json", type=Path, help="also write the measurements as JSON here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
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
