"""One grain settling on meshes from 4 d to d/4, per coupling kernel (issue 14).

A grain (d = 1 mm, 2500 kg/m^3) settles from rest in fluid at rest (1000
kg/m^3, the viscosity that gives the grain Reynolds number Re = 0.1, 10, 100
by Eq. 18-19), in a closed box graded around its path: cells of size
``cell_over_diameter`` d within the kernel's reach of the path, growing away
from it to 8 d (so that the finest 3D meshes stay small). Per case:

- ``terminal_velocity_rel_error``: the grain's velocity after 40 steps of tau/4
  (10 relaxation times, the protocol of ``tests/test_coupling.py``) against the
  terminal velocity of the force balance of Eq. 18-19 (phi = 1, fluid at rest);
- ``oscillation``: then 32 steps of dt2 = max(tau/4, h/(8 u_t)); over the last
  24 (the grain crosses ~3 cells) the spread (max - min) of its velocity's
  residual from a cubic fit in time, over u_t: the jitter of the cell
  crossings (the first 8 steps, where the fluid catches up with the longer
  step, are left out; the cubic takes the slow drift of the self-induced
  velocity);
- ``long_time_rel_error``: the velocity at the end of those steps against the
  balance: the fluid the grain drags along has developed further (its
  self-induced velocity, which the balance of an isolated grain leaves out);
- ``clamped_nodes`` (largest over the steps), ``min_porosity``, ``seconds_per_step``
  (the whole coupled step, median) and ``coupling_seconds_per_step`` (prepare +
  grain forces, median), the mesh's cells.

    python benchmarks/coupling_mesh.py                   # all: 2D and 3D
    python benchmarks/coupling_mesh.py --dims 2 --quick  # a smoke run
    python benchmarks/coupling_mesh.py --drop            # the drop scene instead
    python benchmarks/coupling_mesh.py --bed             # the flushed bed instead

``--bed``: fluid (1000 kg/m^3, 0.01 Pa s) entering a 2D box (W = 20 mm, slip
side walls) at 1 mm/s through a 30 mm slab of 321 fixed disks of d = 1 mm,
placed at random to a solid fraction of 0.42, on cells of 2 d, d and d/2, 60
steps of 0.01 s (steady within round-off): ``pressure_drop`` (inlet minus
outlet) against Eq. 19 at the bed's porosity (``pressure_drop_eq19``: in plug
flow Eq. 21 gives phi dp/dy = -n gamma(U, phi) U with U = v/phi), and the
pressure gradient of the bed's core (its middle half, a kernel length and
more from its ends) against the same balance at the core's own porosity
(``pressure_gradient_rel_error``). The ends of the bed are smoothed over a
kernel length, where the drag law (convex in phi) gives less: the whole drop
falls below the balance by what the ends take, the core's gradient does not.

``--drop``: the drop scene of ``benchmarks/coupled.py`` (demos/drop.py, 3485
grains of 50 um, cells along the path ``fine`` = 3, 1.5 and 0.75 mm, 100 steps
of 0.01 s): the cloud's mean vertical velocity at 1 s (``cloud_velocity``) and
the coupling's CPU seconds per step, for the cell kernel, the smooth kernel
(default length: 2.5 cell diameters here, the 2D default) and the smooth kernel at a fixed
length of 3 mm; and MigFlow's (``kernel`` "migflow", benchmarks/migflow_drop.py
on the same mesh and cloud, its CPU seconds per step of the whole step).

Timings on a machine shared with other jobs: compare kernels within one run.
Written to ``benchmarks/results/coupling_mesh.json`` with commit and date.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from gransuspension import Grains, GrainSolver
from gransuspension.coupling import drag_coefficient
from gransuspension.scenes import fluid_box, flushed_bed
from gransuspension.guards import SimulationError
from gransuspension.kernels import CELL_FACTOR, GRAIN_FACTOR
from gransuspension.simulation import Simulation

from flow import stamp  # noqa: E402  (benchmarks/ is the script's directory)

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / "results" / "coupling_mesh.json"
G, D, RHO_P, RHO_F = 9.81, 1e-3, 2500.0, 1000.0
CELLS = (4.0, 2.0, 1.0, 0.5, 0.25)
KERNELS = {2: ("cell", "exact", "smooth"), 3: ("cell", "smooth")}


def volume(dim):
    return np.pi * D**3 / 6 if dim == 3 else np.pi * D**2 / 4


def balance_velocity(eta, dim):
    """Terminal velocity of Eq. 18-19: gamma(U) U = (rho_p - rho_f) V g, phi = 1."""
    weight = (RHO_P - RHO_F) * volume(dim) * G
    f = lambda u: drag_coefficient(np.array([D]), np.array([u]), np.ones(1), RHO_F, eta, dim)[0] * u - weight  # noqa: E731
    return brentq(f, 1e-14, 1e3, xtol=1e-16, rtol=1e-14)


def viscosity_for(re, dim):
    return brentq(lambda eta: RHO_F * balance_velocity(eta, dim) * D / eta - re, 1e-8, 1e3)


def graded_fluid(dim, lengths, x_path, y_lo, y_hi, h, reach, eta):
    """A closed box of fluid with cells h within ``reach`` of the segment
    x = x_path, y in [y_lo, y_hi], growing (slope 0.5) to 8 d away from it;
    the fluid's "auto" solver (the iterative one above its vertex count). The
    3D rows before 2026-12-25 used the direct solver: the iterative one had
    diverged on the finest graded meshes, while a closed box's pressure shift
    set its stopping scale (``FluidSolver._update_views``); since, on 3D Re 100
    on cells of d/2, it gives -0.042 % against the direct solver's -0.043 %,
    the same jitter (0.041 %), at 2.0 against 9.7 s a step."""
    h_far = max(8 * D, h)

    def size(x, y, z):
        dy = max(y_lo - y, 0.0, y - y_hi)
        dx = [x - x_path[0]] + ([z - x_path[1]] if dim == 3 else [])
        dist = float(np.sqrt(dy**2 + sum(v * v for v in dx)))
        return min(h_far, h + 0.5 * max(dist - reach, 0.0))

    gv = [0.0] * dim
    gv[1] = -G
    return fluid_box(lengths, h_far, density=RHO_F, viscosity=eta, gravity=gv, size=size, solver="auto")


def time_coupling(cp) -> dict:
    """Wrap the coupling's prepare and grain_forces to record their CPU seconds
    (lists, one entry per call, in the returned dict)."""
    out = {"prepare": [], "grain_forces": []}
    for name, times in out.items():
        fn = getattr(cp, name)

        def wrapper(*a, _fn=fn, _times=times, **k):
            tic = time.process_time()
            r = _fn(*a, **k)
            _times.append(time.process_time() - tic)
            return r

        setattr(cp, name, wrapper)
    return out


def run_case(dim, re, cell_over_d, kernel, self_induced=None):
    eta = viscosity_for(re, dim)
    ut = balance_velocity(eta, dim)
    gamma = drag_coefficient(np.array([D]), np.array([ut]), np.ones(1), RHO_F, eta, dim)[0]
    tau = RHO_P * volume(dim) / gamma
    h = cell_over_d * D
    dt2 = max(tau / 4, h / (8 * ut))
    travel = ut * (10 * tau + 32 * dt2)
    # the smooth kernel's default support (cell diameter <= 1.8 h), and a cell
    reach = max(GRAIN_FACTOR[dim] * D, CELL_FACTOR[dim] * 1.8 * h) + h
    width = (120 if dim == 2 else 40) * D
    lengths = [width, travel + width] + ([width] if dim == 3 else [])
    x0 = np.full(dim, 0.5 * width + 0.123 * h)
    x0[1] = lengths[1] - 0.5 * width
    fluid = graded_fluid(dim, lengths, np.delete(x0, 1), x0[1] - travel - reach, x0[1] + reach, h, reach, eta)
    grains = Grains(dim)
    grains.add(x0[None], np.array([D / 2]), density=RHO_P)
    gv = np.zeros(dim)
    gv[1] = -G
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = Simulation(
            GrainSolver(grains, gravity=gv), fluid, kernel=kernel, validate=False, self_induced=self_induced
        )
        t_coupling = time_coupling(sim.coupling)
        steps, clamped, phi_min = [], 0, 1.0
        u1 = []
        for i in range(72):
            tic = time.perf_counter()
            info = sim.step(tau / 4 if i < 40 else dt2)
            steps.append(time.perf_counter() - tic)
            clamped = max(clamped, info.coupling.clamped)
            phi_min = min(phi_min, info.coupling.min_porosity)
            if i == 39:
                u_10tau = -grains.u[0, 1]
            if i >= 48:
                u1.append(-grains.u[0, 1])
    u1 = np.array(u1)
    t = np.arange(u1.size, dtype=float)
    resid = u1 - np.polyval(np.polyfit(t, u1, 3), t)
    n_cells = fluid.mesh.topology.index_map(dim).size_global
    return {
        "case": "terminal", "kernel": kernel, "dim": dim, "reynolds": re, "cell_over_diameter": cell_over_d,
        "self_induced": sim.coupling.self_induced is not None, "terminal_velocity": ut, "velocity_10tau": float(u_10tau),
        "terminal_velocity_rel_error": float(u_10tau / ut - 1.0),
        "oscillation": float((resid.max() - resid.min()) / ut),
        "long_time_rel_error": float(u1[-1] / ut - 1.0),
        "cells_crossed": float(ut * 24 * dt2 / h),
        "clamped_nodes": int(clamped), "min_porosity": float(phi_min),
        "seconds_per_step": float(np.median(steps)),
        "coupling_seconds_per_step": float(np.median(np.add(t_coupling["prepare"], t_coupling["grain_forces"]))),
        "cells": int(n_cells),
    }  # fmt: skip


def drop_case(kernel, fine, kernel_length=None, steps=100):
    """The drop scene (benchmarks/coupled.py) with one kernel on the mesh ``fine`` [m]."""
    import runpy
    from types import SimpleNamespace

    drop = SimpleNamespace(**runpy.run_path(str(ROOT.parent / "demos" / "drop.py")))
    work = ROOT / "work" / "coupling_mesh"
    work.mkdir(parents=True, exist_ok=True)
    fluid, solver = drop.build(work / f"drop_{fine:g}.msh", seed=0, fine=fine)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = Simulation(solver, fluid, kernel=kernel, kernel_length=kernel_length)
    cp = sim.coupling
    t_coupling = time_coupling(cp)
    step_cpu = []
    for _ in range(steps):
        tic = time.process_time()
        sim.step(0.01)
        step_cpu.append(time.process_time() - tic)
    return {
        "case": "drop", "kernel": kernel if kernel_length is None else f"{kernel} R={kernel_length:g} m", "dim": 2,
        "reynolds": None, "cell_over_diameter": fine / (2 * drop.RADIUS), "fine_cell_size": fine,
        "kernel_length": kernel_length, "cloud_velocity": float(-solver.grains.u[:, 1].mean()), "time": sim.time,
        "clamped_nodes": int(cp.last_info.clamped), "min_porosity": float(cp.last_info.min_porosity),
        "seconds_per_step": float(np.median(step_cpu[5:])),
        "coupling_seconds_per_step": float(np.median(np.add(t_coupling["prepare"], t_coupling["grain_forces"])[5:])),
        "vertices": int(fluid.mesh.geometry.index_map().size_global),
    }  # fmt: skip


#: the drop's meshes: cells along the cloud's path [m] (demos/drop.py's ``fine``; 60, 30 and 15 d)
DROP_MESHES = (0.003, 0.0015, 0.00075)


def drop_migflow(fine, steps=100):
    """MigFlow's drop (benchmarks/coupled.py's runner) on the mesh :func:`drop_case` wrote for
    ``fine`` [m], the same cloud; None without .venv-migflow."""
    import coupled  # benchmarks/coupled.py

    work = ROOT / "work" / "coupling_mesh"
    case = work / "drop_case.npz"
    coupled.write_case(case, steps, seed=0)
    radius = float(np.load(case)["r"][0])
    m = coupled.migflow(work / f"drop_{fine:g}.msh", case, work / f"drop_migflow_{fine:g}.json")
    if m is None:
        return None
    return {
        "case": "drop", "kernel": "migflow", "dim": 2, "reynolds": None, "cell_over_diameter": fine / (2 * radius),
        "fine_cell_size": fine, "kernel_length": None, "cloud_velocity": float(-m["cloud_velocity"][-1]),
        "time": float(m["time"][-1]), "seconds_per_step": float(np.median(m["cpu_seconds_all"][5:])),
        "vertices": int(m["vertices"]),
    }  # fmt: skip


def bed_case(kernel, h, self_induced=None):
    """The flushed bed of :func:`gransuspension.scenes.flushed_bed` (its defaults) on cells ``h`` [m]."""
    tic = time.process_time()
    run = flushed_bed(h, kernel=kernel, self_induced=self_induced)
    si = kernel == "smooth" if self_induced is None else bool(self_induced)
    return {
        "case": "bed", "kernel": kernel, "dim": 2, "reynolds": run.reynolds, "cell_over_diameter": h / D,
        "self_induced": si, "n_grains": run.n_grains, "bed_porosity": run.porosity,
        "core_porosity": run.core_porosity, "pressure_drop": run.pressure_drop,
        "pressure_drop_eq19": run.pressure_drop_eq19, "pressure_drop_rel_error": run.pressure_drop / run.pressure_drop_eq19 - 1,
        "pressure_gradient": run.gradient, "pressure_gradient_eq19": run.gradient_eq19,
        "pressure_gradient_rel_error": run.gradient / run.gradient_eq19 - 1,
        "steady_change": abs(run.history[-1] - run.history[-11]) / abs(run.history[-1]),
        "clamped_nodes": run.clamped, "min_porosity": run.min_porosity,
        "seconds_per_step": (time.process_time() - tic) / len(run.history), "vertices": run.vertices,
    }  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--reynolds", default="0.1,10,100")
    ap.add_argument("--cells", default=",".join(str(c) for c in CELLS), help="cell sizes over d")
    ap.add_argument("--kernels", default=None, help="comma list (default: all for the dimension)")
    ap.add_argument("--quick", action="store_true", help="Re 10, cells 2 d and d/2 only")
    ap.add_argument("--drop", action="store_true", help="the drop scene on two meshes (module docstring)")
    ap.add_argument("--bed", action="store_true", help="the flushed bed of fixed grains on three meshes")
    ap.add_argument(
        "--self-induced",
        choices=("default", "on", "off"),
        default="default",
        help="the coupling's self-induced correction (default: on with the smooth kernel)",
    )
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    st = stamp()
    res = [float(r) for r in args.reynolds.split(",")]
    cells = [float(c) for c in args.cells.split(",")]
    if args.quick:
        res, cells = [10.0], [2.0, 0.5]
    out = Path(args.out)

    def key(r):
        return (
            r["case"],
            r["kernel"],
            r["dim"],
            -1.0 if r["reynolds"] is None else round(r["reynolds"], 9),  # None: the drop rows and a stopped bed row
            # (rounded: the same case recomputed differs in the last digit and must replace its row)
            r["cell_over_diameter"],
            bool(r.get("self_induced", False)),
        )

    def write(rows):  # after every case: a long run stopped keeps what it measured
        old = json.loads(out.read_text()) if out.exists() else {"cases": []}
        merged = {key(r): r for r in old.get("cases", [])}
        merged.update({key(r): dict(r, **st) for r in rows})
        doc = {"default_kernel": "smooth", **st,
               "note": "machine shared with other jobs (2 cores, 4 agents): timings are medians, compare kernels "
                       "within a run; coupling_seconds_per_step is CPU time (process_time) except in the 2D "
                       "terminal rows (commit b0f8aa9), measured as wall time",
               "cases": sorted(merged.values(), key=key)}  # fmt: skip
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")

    if args.bed:
        for h in (2 * D, D, D / 2):
            for kernel, si in (("smooth", None), ("smooth", False), ("cell", None)):
                try:
                    row = bed_case(kernel, h, si)
                except SimulationError as e:  # the cell kernel on cells finer than its grains: the guards stop it
                    write([{"case": "bed", "kernel": kernel, "dim": 2, "reynolds": None, "cell_over_diameter": h / D,
                            "self_induced": False, "stopped": str(e)}])  # fmt: skip
                    print(f"bed h/d {h / D:g} {kernel:6s} stopped: {e}", flush=True)
                    continue
                write([row])
                print(f"bed h/d {h / D:g} {kernel:6s} si {row['self_induced']:d} drop {row['pressure_drop']:.3f} Pa "
                      f"({row['pressure_drop_rel_error']:+.4f} of Eq. 19) core gradient "
                      f"{row['pressure_gradient_rel_error']:+.4f} clamped {row['clamped_nodes']}", flush=True)  # fmt: skip
        return
    if args.drop:
        for fine in DROP_MESHES:
            for kernel, length in (("cell", None), ("smooth", None), ("smooth", 0.003)):
                row = drop_case(kernel, fine, length)
                write([row])
                print(f"drop fine {fine:g} {row['kernel']:16s} v {row['cloud_velocity'] * 1e3:.3f} mm/s "
                      f"s/step {row['seconds_per_step']:.3f} coupling {row['coupling_seconds_per_step']:.4f}",
                      flush=True)  # fmt: skip
            row = drop_migflow(fine)
            if row is not None:
                write([row])
                print(f"drop fine {fine:g} MigFlow          v {row['cloud_velocity'] * 1e3:.3f} mm/s "
                      f"s/step {row['seconds_per_step']:.3f}", flush=True)  # fmt: skip
        return
    for dim in (int(v) for v in args.dims.split(",")):
        kernels = KERNELS[dim] if args.kernels is None else [k for k in args.kernels.split(",") if k in KERNELS[dim]]
        for re in res:
            for c in cells:
                for kernel in kernels:
                    tic = time.perf_counter()
                    row = run_case(dim, re, c, kernel, {"default": None, "on": True, "off": False}[args.self_induced])
                    row["wall_seconds"] = round(time.perf_counter() - tic, 1)
                    write([row])
                    print(f"{dim}D Re {re:5g} h/d {c:5g} {kernel:6s} si {row['self_induced']:d} err {row['terminal_velocity_rel_error']:+.4f} "
                          f"osc {row['oscillation']:.4f} long {row['long_time_rel_error']:+.4f} "
                          f"clamped {row['clamped_nodes']} s/step {row['seconds_per_step']:.3f} "
                          f"coupling {row['coupling_seconds_per_step']:.4f} cells {row['cells']} "
                          f"({row['wall_seconds']} s)", flush=True)  # fmt: skip
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
