"""Cost of the immersed boundary and the structure per fluid step, against the fluid step itself.

For a box of N^3 cells and deformable closed surfaces of about M markers (faces) in total, measured in
the same run (best of ``--repeats``):

- fluid: one fluid RK3 step without bodies (the baseline, = 1), measured again before and after each
  row's timings (the row's ratios use the smaller of the two);
- IB: the forcing of one fluid step as the fluid runs it (three substeps: markers, the MLS stencils
  of the moved markers once, interpolation, two direct-forcing sweeps, spreading, and the sparse
  ``apply_sparse`` that adds ``adt f`` at the stencil points and clears them);
- IB dense: the same with the fluid's dense path (``ib.sparse = False``: the force arrays zeroed,
  the forcing, ``add_scaled`` of the full arrays; the same velocity bit for bit);
- IB in fluid (``--end-to-end``): a fluid step with the IB attached (new stencils every step) minus
  the fluid step, for the sparse and the dense path, timed in turn (the end-to-end check of the two
  rows above; a difference of two ~0.5-1 s steps, so only meaningful on a quiet machine);
- IB unfused: the dense IB step through the former interpolate / direct_forcing / spread sequence on
  the (M, 27, 3) indices (``ImmersedBoundary._fused = False``; the same forces bit for bit);
- IB parts: the sparse apply (three substeps), the build of its distinct points (once per stencil
  update), the three marker updates (stencils once), and the rest (the sweeps' gathers and
  spreads); the dense path's zeroing and full add for comparison;
- IB before: the same unfused IB step with the former kernels (``tests/solver/ib/mls_reference.py``: generic
  Cholesky MLS weights, interpolation and spreading reading all 81 indices) swapped in;
- MLS: the stencils of one field for all markers, closed-form kernel against the former one;
- loads: face loads and WSS on both sides (once per step; the FSI loop needs them every step);
- structure: ``SpringNetwork.advance(dt, node loads)`` of all bodies over one fluid step with the
  face loads, a third to each node, as the coupling runs it
  (:func:`solver.coupling.fsi.advance_networks`: the bodies in parallel threads with > 1 thread):
  explicit Verlet sub-cycled at its stability limit, and the implicit (backward Euler) integrator in
  one step. The implicit step's cost changes from step to step (its CG count
  grows from about 25 to the cap of 500 per body over the first steps from the random velocities):
  the mean over ``--structure-steps`` (default ``--repeats``) consecutive steps after the first is what
  the target row uses, the best of them (what earlier versions reported) is printed beside it. Both
  preconditioners of its CG are timed, step by step in turn: ``linear_solver="cg"`` (3 x 3 node blocks)
  and ``"factorised"`` (sparse LDL^T factors of a former step's assembled system; its first step,
  with the first factorisation, is untimed like the CG's first step; the factorisations during the
  timed steps are counted in, and the cost of one factorisation is printed).

Target of issue #5: IB + structure under 30 % of the fluid step at 128^3 with 50k markers.

    .venv/bin/python benchmarks/bench_ib.py                 # N = 64, M = 10k and 50k
    .venv/bin/python benchmarks/bench_ib.py --n 128 --threads 2
    .venv/bin/python benchmarks/bench_ib.py --n 128 --structure-accuracy 200   # implicit vs Verlet
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numba
import numpy as np

from solver.coupling.fsi import advance_networks
from solver.fluid import FluidParameters, FluidSolver, Substep, TimeStepping
from solver.fluid import kernels as FK
from solver.grid import Box, Periodic
from solver.ib import DeformableBody, ImmersedBoundary, LoadEvaluator
from solver.ib import kernels as IK
from solver.ib.forcing import field_offset
from solver.structure import MembraneMaterial, SpringNetwork, icosphere
from tests.solver.ib import mls_reference

#: bodies per marker count: (icosphere subdivision, radius / L, centre / L)
BODIES = {
    10_000: [(4, 0.12, (0.3, 0.5, 0.5)), (4, 0.12, (0.7, 0.5, 0.5))],
    50_000: [(5, 0.15, (0.3, 0.3, 0.5)), (5, 0.15, (0.7, 0.7, 0.5)), (4, 0.12, (0.3, 0.7, 0.5)),
             (4, 0.12, (0.7, 0.3, 0.5))],
}


def best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_of_alternating(fns, repeats: int, setup=None) -> list[float]:
    """Best time of each function, calling them in turn ``repeats`` times (the shared machine's
    load drifts: alternating keeps the comparison fair); ``setup(i)`` runs untimed before ``fns[i]``."""
    best = [math.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            if setup is not None:
                setup(i)
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def structure_accuracy(dt: float, steps: int) -> None:
    """Implicit structure at the fluid step against Verlet (sub-cycled at its limit): one leaflet-like
    sphere (icosphere(4), R = 6 mm, 2562 nodes), random initial node velocities (1 mm/s), a smooth
    non-uniform pressure 200 sin(2 pi t / 5 ms) (1 + n_x / 2) Pa as dead load per step; max node
    distance to the Verlet trajectory over ``steps`` fluid steps, relative to the largest displacement."""
    from solver.structure.mesh import face_geometry

    def make(integ: str, **kw) -> SpringNetwork:
        net = SpringNetwork(icosphere(4, 6e-3), MembraneMaterial(damping_per_s=50.0), 1.5e-3,
                            integrator=integ, **kw)
        net.set_positions(net.x, 1e-3 * np.random.default_rng(1).standard_normal(net.x.shape))
        return net

    def run(net: SpringNetwork) -> tuple[list[np.ndarray], float, float]:
        load = np.zeros_like(net.x)
        traj, cg = [], 0
        t0 = time.perf_counter()
        for s in range(steps):
            _, nrm, area = face_geometry(net.x, net.mesh.faces)
            p = 200.0 * math.sin(2 * math.pi * s * dt / 5e-3) * (1 + 0.5 * nrm[:, 0])
            IK.faces_to_nodes(p[:, None] * nrm * area[:, None], net.mesh.faces, load)
            net.advance(dt, load)
            traj.append(net.x.copy())
            cg += net.last_linear_iterations
        return traj, cg / steps, (time.perf_counter() - t0) / steps

    ref = make("verlet")
    rt, _, t_ref = run(ref)
    disp = max(float(np.abs(x - ref.mesh.nodes).max()) for x in rt)
    print(f"\nstructure accuracy, {steps} fluid steps of {dt * 1e3:.3f} ms, 2562 nodes: Verlet "
          f"{ref.substeps_taken / steps:.0f} substeps/step, {t_ref * 1e3:.1f} ms/step, max displacement "
          f"{disp * 1e6:.1f} um")
    cg = dict(linear_solver="cg")  # block Jacobi
    configs = [("backward Euler, converged (Newton 10, CG 1e-6, block Jacobi)",
                dict(newton_iterations=10, newton_tolerance=1e-6, linear_tolerance=1e-6,
                     max_linear_iterations=5000, **cg)),
               ("backward Euler, Newton 1, CG 1e-3, block Jacobi", cg),
               ("backward Euler, defaults (Newton 1, CG 1e-3, factorised)", {}),
               ("backward Euler, Newton 1, CG 1e-2, block Jacobi", dict(linear_tolerance=1e-2, **cg)),
               ("backward Euler, Newton 1, CG capped at 50, block Jacobi",
                dict(linear_tolerance=1e-2, max_linear_iterations=50, **cg))]
    for name, kw in configs:
        try:
            traj, cg, t = run(make("implicit", **kw))
        except Exception as exc:  # noqa: BLE001 - report a diverged configuration and go on
            print(f"  {name}: failed ({exc})")
            continue
        err = max(float(np.abs(a - b).max()) for a, b in zip(traj, rt, strict=True)) / disp
        print(f"  {name}: {t * 1e3:.1f} ms/step, {cg:.0f} CG iterations/step, max |x - x_Verlet| / max "
              f"displacement {err:.4f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=64, help="cells per side")
    ap.add_argument("--markers", type=int, nargs="+", default=[10_000, 50_000], choices=sorted(BODIES))
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--end-to-end", action="store_true",
                    help="also time fluid steps with the IB attached (sparse, dense) in turn with the fluid "
                    "step (noisy on a loaded machine)")
    ap.add_argument("--explicit-repeats", type=int, default=1, help="repeats of the (slow) Verlet advance")
    ap.add_argument("--structure-steps", type=int, default=None,
                    help="consecutive implicit steps timed (default: --repeats)")
    ap.add_argument("--structure-accuracy", type=int, default=0, metavar="STEPS",
                    help="only compare the implicit structure with Verlet over STEPS fluid steps")
    args = ap.parse_args()
    if args.structure_accuracy:
        if args.threads:
            numba.set_num_threads(args.threads)
        structure_accuracy(0.5 * (0.04 / args.n) / 0.7, args.structure_accuracy)
        return
    if args.threads:
        numba.set_num_threads(args.threads)
    load0 = os.getloadavg()
    L = 0.04
    n = args.n
    box = Box((n, n, n), (L, L, L), default=Periodic())
    rho, nu = 1060.0, 4e-6

    def make_fluid() -> FluidSolver:
        fl = FluidSolver(box, FluidParameters(kinematic_viscosity_m2_per_s=nu, density_kg_per_m3=rho),
                         TimeStepping(), planner_effort="FFTW_ESTIMATE", threads=args.threads)
        fl.set_velocity(u=lambda x, y, z: 0.5 + 0.1 * np.sin(2 * np.pi * y / L),
                        v=lambda x, y, z: 0.1 * np.sin(2 * np.pi * z / L))
        return fl

    fluid = make_fluid()
    dt = 0.5 * (L / n) / 0.7
    fluid.advance(steps=1, dt=dt)  # compile
    t_fluid = best_of(lambda: fluid.advance(steps=1, dt=dt), args.repeats)
    threads = numba.get_num_threads()
    print(f"fluid step, {n}^3 cells, {threads} threads, dt = {dt * 1e3:.3f} ms: {t_fluid * 1e3:.1f} ms "
          f"(baseline = 1); load average {load0[0]:.2f}", flush=True)
    pad = fluid.padded
    rows = []
    for m in args.markers:
        nets = {}
        for integ in ("verlet", "implicit", "factorised"):
            nets[integ] = []
            for sub, radius, centre in BODIES[m]:
                kw = dict(integrator=integ)
                if integ != "verlet":
                    kw = dict(integrator="implicit",
                              linear_solver="factorised" if integ == "factorised" else "cg")
                net = SpringNetwork(icosphere(sub, radius * L, tuple(c * L for c in centre)),
                                    MembraneMaterial(damping_per_s=50.0), 1.5e-3, **kw)
                net.set_positions(net.x, 1e-3 * np.random.default_rng(1).standard_normal(net.x.shape))
                nets[integ].append(net)
        ib = ImmersedBoundary(box, [DeformableBody(net) for net in nets["implicit"]], iterations=2,
                              density_kg_per_m3=rho)
        f = [np.zeros(box.padded_shape) for _ in range(3)]
        work = {k: pad[k].copy() for k in "uvw"}

        def ib_step(ib=ib, f=f, work=work) -> None:
            ib.markers._X_last.fill(np.nan)  # the structure moved since the last step: new stencils once
            for k in range(3):  # what the fluid's forcing part does in each substep
                if not ib.sparse:
                    for a in f:
                        a.fill(0.0)
                adt = dt / 3
                stage = Substep(step=0, substep=k, time_s=0.0, dt_substep_s=adt, time_end_s=adt,
                                u=work["u"], v=work["v"], w=work["w"], fx=f[0], fy=f[1], fz=f[2], box=box,
                                forces_zero=True)  # f zero on entry, as the fluid says (both paths)
                ib(stage)
                if ib.sparse:
                    ib.apply_sparse(stage, work["u"], work["v"], work["w"], adt)
                else:
                    FK.add_scaled(work["u"], work["v"], work["w"], f[0], f[1], f[2], adt, n, n, n)

        mk = ib.markers
        ev = LoadEvaluator(box, mk.n, sides=(1, -1))
        # the baseline again, next to this row's timings (the shared machine's load drifts)
        t_fl = [best_of(lambda: fluid.advance(steps=1, dt=dt), args.repeats)]
        ib.sparse = False
        ib_step()  # compile the dense path
        ib.sparse = True
        for a in f:  # the dense path leaves f set; the sparse one needs it zero
            a.fill(0.0)
        ib_step()

        def sparse_or_dense(i, ib=ib, f=f) -> None:
            ib.sparse = i == 0
            for a in f:
                a.fill(0.0)

        # the IB step, sparse (as the fluid now runs it) and dense, in turn
        t_ib, t_ib_dense = best_of_alternating([ib_step, ib_step], args.repeats, sparse_or_dense)
        ib.sparse = True
        for a in f:
            a.fill(0.0)
        # parts of the IB step: the sparse apply (the fluid's part), the three marker updates
        # (stencils once); the rest is the sweeps (gathers and spreads)

        def apply3(ib=ib, f=f, work=work) -> None:
            stage = Substep(step=0, substep=0, time_s=0.0, dt_substep_s=dt / 3, time_end_s=dt / 3,
                            u=work["u"], v=work["v"], w=work["w"], fx=f[0], fy=f[1], fz=f[2], box=box)
            for _ in range(3):
                ib.apply_sparse(stage, work["u"], work["v"], work["w"], dt / 3)

        t_apply = best_of(apply3, args.repeats)

        def build_points(mk=ib.markers) -> None:  # once per stencil update, in the first apply
            mk._points_stale = True
            mk.points("u")

        t_points = best_of(build_points, args.repeats)
        t_zero = best_of(lambda f=f: [a.fill(0.0) for _ in range(3) for a in f], args.repeats)
        t_add = best_of(lambda f=f, w=work: [FK.add_scaled(w["u"], w["v"], w["w"], f[0], f[1], f[2], 0.0,
                                                           n, n, n) for _ in range(3)], args.repeats)
        t_in = {True: math.nan, False: math.nan}
        if args.end_to_end:
            # fluid steps with the IB attached (new stencils every step, as if the structure moved),
            # sparse and dense, in turn with the fluid step without bodies; an untimed sparse step
            # before the timed one (after a dense step the sparse path has to zero f once)
            fluid_ib = make_fluid()
            fluid_ib.add_forcing(ib)
            fluid_ib.add_post_step(lambda fl, step, t, dts, mk=ib.markers: mk._X_last.fill(np.nan))

            def e2e_setup(i, ib=ib, fl=fluid_ib) -> None:
                ib.sparse = i != 2
                if i == 1:
                    fl.advance(steps=1, dt=dt)

            for sparse in (False, True):
                ib.sparse = sparse
                fluid_ib.advance(steps=1, dt=dt)
            t_e2e = best_of_alternating([lambda: fluid.advance(steps=1, dt=dt),
                                         lambda fl=fluid_ib: fl.advance(steps=1, dt=dt),
                                         lambda fl=fluid_ib: fl.advance(steps=1, dt=dt)], args.repeats,
                                        e2e_setup)
            t_fl.append(t_e2e[0])
            t_in = {True: t_e2e[1] - t_e2e[0], False: t_e2e[2] - t_e2e[0]}  # minus the fluid step in turn
        ib.sparse = True

        def updates(mk=ib.markers) -> None:
            mk._X_last.fill(np.nan)
            for _ in range(3):
                mk.update(0.0)

        t_upd = best_of(updates, args.repeats)
        ib._fused = False  # the former interpolate / direct_forcing / spread sequence (same forces)
        ib.sparse = False
        ib_step()
        t_ib_unfused = best_of(ib_step, args.repeats)
        # MLS stencils of one field: closed form (now) against the former Cholesky kernel (before)
        mls_args = (ib.markers._origin, ib.markers._h, ib.markers._n, field_offset("u"), ib.markers._per,
                    mk.idx["u"], mk.phi["u"], mk.dphi["u"], False)
        mls_reference.mls_weights_reference(mk.X, *mls_args)
        t_mls_old = best_of(lambda mk=mk, a=mls_args: mls_reference.mls_weights_reference(mk.X, *a),
                            args.repeats)
        # the whole IB step with the former kernels (what forcing.py calls, swapped in for this timing)
        saved = (IK.mls_weights, IK.interpolate, IK.spread)
        IK.mls_weights, IK.interpolate, IK.spread = (mls_reference.mls_weights_reference,
                                                     mls_reference.interpolate_reference,
                                                     mls_reference.spread_reference)
        try:
            ib_step()
            t_ib_old = best_of(ib_step, args.repeats)
        finally:
            IK.mls_weights, IK.interpolate, IK.spread = saved
            ib._fused = True
            ib.sparse = True
            for a in f:
                a.fill(0.0)
        ib_step()
        t_mls = best_of(lambda mk=mk, a=mls_args: IK.mls_weights(mk.X, *a), args.repeats)
        ev.evaluate(pad, mk.X, mk.normal, mk.area, rho, nu)
        t_load = best_of(lambda ev=ev, mk=mk: ev.evaluate(pad, mk.X, mk.normal, mk.area, rho, nu),
                         args.repeats)
        loads = []
        for body, (s, e) in zip(mk.bodies, mk.ranges, strict=True):
            nl = np.zeros((body.network.mesh.n_nodes, 3))
            IK.faces_to_nodes(ev.force_N[s:e], body.faces, nl)
            loads.append(nl)
        res = {}
        steps = args.structure_steps or args.repeats
        implicit_groups = ("implicit", "factorised")
        for integ in (*implicit_groups, "verlet"):
            for net, nl in zip(nets[integ], loads, strict=True):
                net.advance(dt, nl)  # compile, first step from the random velocities (first factorisation)
        before = {integ: sum(net.substeps_taken for net in nets[integ]) for integ in nets}
        fact0 = sum(net.factorisations for net in nets["factorised"])
        cgs = {integ: [] for integ in nets}
        times = {integ: [] for integ in nets}

        def struct_step(integ, loads=loads, nets=nets, cgs=cgs, times=times) -> None:
            cgs[integ].append([])
            t0 = time.perf_counter()
            advance_networks(nets[integ], dt, loads)  # what the coupling does (bodies in parallel threads)
            times[integ].append(time.perf_counter() - t0)
            cgs[integ][-1].extend(net.last_linear_iterations for net in nets[integ])

        for _ in range(steps):  # the two preconditioners step by step in turn (the load drifts)
            for integ in implicit_groups:
                struct_step(integ)
        for _ in range(args.explicit_repeats):
            struct_step("verlet")
        for integ in nets:
            group, reps = nets[integ], len(times[integ])
            substeps = (sum(net.substeps_taken for net in group) - before[integ]) / reps / len(group)
            res[integ] = (float(np.mean(times[integ])), substeps, sum(map(sum, cgs[integ])) / reps,
                          min(times[integ]), cgs[integ])
        fact = sum(net.factorisations for net in nets["factorised"]) - fact0
        t_fact = []
        for net in nets["factorised"]:  # one factorisation per body, timed
            key, nt = net._factors.key, net._implicit_work
            t0 = time.perf_counter()
            net._factors.factorise(*key, net.mesh.edges, nt[3], nt[4], net.mesh.hinges, nt[6], nt[5],
                                   net.mass_kg, net._inv_mass)
            t_fact.append(time.perf_counter() - t0)
        res["factorisation"] = (sum(t_fact), fact, [net._factors.nnz_factors for net in nets["factorised"]])
        t_fl.append(best_of(lambda: fluid.advance(steps=1, dt=dt), args.repeats))
        nodes = sum(net.mesh.n_nodes for net in nets["implicit"])
        rows.append((mk.n, nodes, min(t_fl), t_ib, t_ib_old, t_mls_old, t_mls, t_load, res, t_ib_unfused,
                     t_zero, t_upd, t_apply, t_add, t_ib_dense, t_in, t_points))
    load1 = os.getloadavg()
    print(f"\n{'markers':>8} {'nodes':>7} {'fluid ms':>8} {'IB ms':>7} {'dense':>7} {'in fl':>7} "
          f"{'dense':>7} {'impl ms':>8} {'best':>7} {'CG it':>6} {'fact ms':>8} {'CG it':>6} | {'IB/fl':>6} "
          f"{'dense':>6} {'in fl':>6} {'dense':>6} {'impl/fl':>7} {'best':>6} {'fact/fl':>7} "
          f"{'IB+impl/fl':>10} {'best':>6} {'IB+fact/fl':>10}")
    for r in rows:
        mcount, nodes, t_fluid, t_ib = r[0], r[1], r[2], r[3]
        t_ibd, t_in = r[14], r[15]
        t_imp, _s, cg, t_imp_best, _cgs = r[8]["implicit"]
        t_fac, _s, cg_f, _b, _c = r[8]["factorised"]
        print(f"{mcount:>8} {nodes:>7} {t_fluid * 1e3:>8.1f} {t_ib * 1e3:>7.1f} {t_ibd * 1e3:>7.1f} "
              f"{t_in[True] * 1e3:>7.1f} {t_in[False] * 1e3:>7.1f} {t_imp * 1e3:>8.1f} "
              f"{t_imp_best * 1e3:>7.1f} {cg:>6.0f} {t_fac * 1e3:>8.1f} {cg_f:>6.1f} | "
              f"{t_ib / t_fluid:>6.3f} {t_ibd / t_fluid:>6.3f} {t_in[True] / t_fluid:>6.3f} "
              f"{t_in[False] / t_fluid:>6.3f} "
              f"{t_imp / t_fluid:>7.3f} {t_imp_best / t_fluid:>6.3f} {t_fac / t_fluid:>7.3f} "
              f"{(t_ib + t_imp) / t_fluid:>10.3f} {(t_ib + t_imp_best) / t_fluid:>6.3f} "
              f"{(t_ib + t_fac) / t_fluid:>10.3f}")
    print("(IB: sparse path, as the fluid now runs it; dense: the zeroing + forcing + full add; in fl: fluid "
          "step with the IB minus the fluid step, timed in turn (--end-to-end); impl: mean of the "
          "consecutive implicit steps with the block-Jacobi CG, best: the cheapest of them; fact: mean of "
          "the same steps with the factorised preconditioner, timed in turn with impl)")
    for r in rows:
        print(f"implicit CG iterations per step and body at {r[0]} markers: block Jacobi "
              f"{r[8]['implicit'][4]}; factorised {r[8]['factorised'][4]}")
        t_f, nfact, nnz = r[8]["factorisation"]
        print(f"  factorised: {nfact} factorisations in the timed steps (counted in its mean); one "
              f"factorisation of every body {t_f * 1e3:.0f} ms = {t_f / r[2]:.2f} fluid steps; entries of L "
              f"per body {nnz}")
    print(f"\n{'markers':>8} {'loads ms':>8} {'Verlet ms':>9} {'substeps':>8} | {'loads/fl':>8} "
          f"{'Verlet/fl':>9} | IB unfused ms, /fl | IB before ms, /fl | MLS field ms before/after")
    for mcount, _nodes, t_fluid, _t_ib, t_ib_old, t_mo, t_mn, t_load, res, t_ibu, *_rest in rows:
        t_ver, nsub, *_c = res["verlet"]
        print(f"{mcount:>8} {t_load * 1e3:>8.1f} {t_ver * 1e3:>9.1f} {nsub:>8.0f} | {t_load / t_fluid:>8.3f} "
              f"{t_ver / t_fluid:>9.3f} | {t_ibu * 1e3:.1f}, {t_ibu / t_fluid:.3f} | "
              f"{t_ib_old * 1e3:.1f}, {t_ib_old / t_fluid:.3f} | {t_mo * 1e3:.1f} / {t_mn * 1e3:.1f}")
    for r in rows:
        mcount, t_ib, t_zero, t_upd, t_apply, t_add, t_ibd = r[0], r[3], r[10], r[11], r[12], r[13], r[14]
        t_pts = r[16]
        print(f"IB step at {mcount} markers: {t_ib * 1e3:.1f} ms = sparse apply x3 {t_apply * 1e3:.1f} "
              f"+ its points once {t_pts * 1e3:.1f} + marker updates x3 (stencils once) {t_upd * 1e3:.1f} "
              f"+ sweeps {(t_ib - t_apply - t_pts - t_upd) * 1e3:.1f}; dense path {t_ibd * 1e3:.1f} ms, of "
              f"which zeroing "
              f"fx, fy, fz x3 {t_zero * 1e3:.1f} and the full add x3 {t_add * 1e3:.1f}")
    print(f"load average at start / end: {load0[0]:.2f} / {load1[0]:.2f} (1 min), {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
