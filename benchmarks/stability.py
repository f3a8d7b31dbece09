"""Stability stress test (issue 6; a benchmark, not a test).

A sweep that pushes the numerics of the coupled scene: the time step from 1 to
16 times the base 1 ms, the density ratio rho_p / rho_f from 1.05 to 2500, the
viscosity from 1e-5 to 10 Pa s, loose and dense packings, dry and immersed, and
the same on 2 MPI ranks with grains crossing the rank boundary (the fluid box
is cut between the ranks, the grains fill its width). Each case runs ``--steps`` (200) steps
of a small 2D scene (seconds) through :class:`~gransuspension.simulation.Simulation`
with its validation and guards on, and ends as

- ``"stable"``: the run finished; its grains and fluid fields are finite (the
  script checks this itself: a non-finite value that no guard caught would be
  reported as ``"silent-nan"``, the bug this sweep hunts for);
- ``"stopped"``: a guard (or the validation) stopped it with a message.

Writes ``benchmarks/results/stability.json``::

    {"cases": [{"name", "parameters", "outcome", "guard", "message", "metrics", "warnings"}, ...]}

Run: ``.venv/bin/python benchmarks/stability.py`` (about a minute; it calls
``mpirun -n 2`` on itself for the parallel cases).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from gransuspension import Boundaries, Grains, GrainSolver
from gransuspension.guards import SimulationError
from gransuspension.simulation import Simulation
from gransuspension.validation import ValidationError

from flow import stamp  # benchmarks/ (the script's folder): the one stamp of commit, date and machine

ROOT = Path(__file__).resolve().parents[1]

BASE_DT = 1e-3
STEPS = 200  # per case, the default of --steps
G = (0.0, -9.81)
WIDTH, HEIGHT, CELL, RADIUS = 0.02, 0.03, 0.003, 5e-4


def case(name, **p):
    base = {"dt_factor": 1, "rho_p": 2500.0, "ratio": 2.5, "viscosity": 1e-3, "packing": "loose",
            "fluid": True, "ranks": 1}  # fmt: skip
    base.update(p)
    return {"name": name, "parameters": base}


def all_cases():
    cases = []
    for f in (1, 2, 4, 8, 16):
        cases.append(case(f"immersed dt x{f}", dt_factor=f))
    for ratio in (1.05, 2.5, 10.0, 100.0, 2500.0):
        cases.append(case(f"density ratio {ratio:g}", ratio=ratio))
    for eta in (1e-5, 1e-3, 1e-1, 10.0):
        cases.append(case(f"viscosity {eta:g} Pa s", viscosity=eta))
    cases += [
        case("dense packing", packing="dense"),
        case("dense packing dt x16", packing="dense", dt_factor=16),
        case("light grains, viscous, dt x16", ratio=1.05, viscosity=10.0, dt_factor=16),
        case("heavy grains, gas, dt x16", ratio=2500.0, viscosity=1e-5, dt_factor=16),
        case("light grains, inviscid, dt x16", ratio=1.05, viscosity=1e-5, dt_factor=16),
        case("dense, heavy, viscous, dt x8", packing="dense", ratio=100.0, viscosity=10.0, dt_factor=8),
    ]
    for f in (1, 4, 16):
        cases.append(case(f"dry dt x{f}", fluid=False, dt_factor=f))
    cases.append(case("dry dense dt x16", fluid=False, packing="dense", dt_factor=16))
    for c in (case("2 ranks dt x1", ranks=2), case("2 ranks dt x16", ranks=2, dt_factor=16),
              case("2 ranks light viscous dt x16", ranks=2, ratio=1.05, viscosity=10.0, dt_factor=16),
              case("2 ranks dense", ranks=2, packing="dense"),
              case("2 ranks heavy gas dt x8", ranks=2, ratio=2500.0, viscosity=1e-5, dt_factor=8)):  # fmt: skip
        cases.append(c)
    return cases


def build(p, comm):
    rng = np.random.default_rng(1)
    if p["packing"] == "dense":  # touching rows (gap 1 % of r) filling the lower 40 %
        spacing = 2.02 * RADIUS
        per_row = int((WIDTH - 2 * RADIUS) / spacing)
        rows = int(0.4 * HEIGHT / (np.sqrt(3) / 2 * spacing))
        i, j = np.divmod(np.arange(per_row * rows), per_row)
        x = np.column_stack(
            [RADIUS * 1.01 + spacing * j + 0.5 * spacing * (i % 2), RADIUS * 1.01 + np.sqrt(3) / 2 * spacing * i]
        )
        x = x[x[:, 0] < WIDTH - 1.01 * RADIUS]
    else:  # a loose cloud in the upper half, 3 radii apart
        spacing = 3.0 * RADIUS
        per_row = int((WIDTH - 2 * spacing) / spacing)
        i, j = np.divmod(np.arange(6 * per_row), per_row)
        x = np.column_stack([spacing * (1 + j), HEIGHT - spacing * (1 + i)])
        x += rng.uniform(-0.2, 0.2, x.shape) * RADIUS
    grains = Grains(2)
    grains.add(x, np.full(len(x), RADIUS), density=p["rho_p"])
    walls = Boundaries(2)
    walls.add_box((0.0, 0.0), (WIDTH, HEIGHT), friction=0.3)
    gs = GrainSolver(grains, walls, gravity=G, friction=0.3, tolerance=1e-3 * RADIUS)
    fluid = None
    if p["fluid"]:
        from gransuspension.scenes import fluid_box

        fluid = fluid_box([WIDTH, HEIGHT], CELL, density=p["rho_p"] / p["ratio"], viscosity=p["viscosity"],
                          gravity=G, comm=comm, solver="direct")  # fmt: skip
    return gs, fluid


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def run_case(c, comm=MPI.COMM_WORLD, steps=STEPS):
    p = c["parameters"]
    dt = BASE_DT * p["dt_factor"]
    handler = _Collect()
    log = logging.getLogger("gransuspension")
    log.addHandler(handler)
    out = {**c, "outcome": "stable", "guard": None, "message": None}
    metrics = {"steps": 0, "unconverged": 0, "max_substeps": 0, "max_overlap_r": 0.0, "min_porosity": None,
               "max_patankar": 0.0, "fluid_iterations": 0}  # fmt: skip
    tic = time.perf_counter()
    sim = None
    try:
        gs, fluid = build(p, comm)
        metrics["grains"] = int(gs.grains.n)
        sim = Simulation(gs, fluid)

        def watch(sim, info):
            r = info.grains
            metrics["steps"] = info.step
            metrics["unconverged"] += int(not r.converged)
            metrics["max_substeps"] = max(metrics["max_substeps"], r.substeps)
            metrics["max_overlap_r"] = max(metrics["max_overlap_r"], r.max_overlap / RADIUS)
            if info.coupling is not None:
                phi = info.coupling.min_porosity
                metrics["min_porosity"] = phi if metrics["min_porosity"] is None else min(metrics["min_porosity"], phi)
                metrics["max_patankar"] = max(metrics["max_patankar"], info.coupling.max_patankar)
                metrics["fluid_iterations"] += info.fluid.iterations

        sim.run((steps + 0.5) * dt, dt, callback=watch)
        g = gs.grains
        finite = bool(np.all(np.isfinite(g.x)) and np.all(np.isfinite(g.u)) and np.all(np.isfinite(g.omega)))
        if fluid is not None:
            local = all(np.all(np.isfinite(f.x.array)) for f in (fluid.w, fluid.porosity, fluid.force_density))
            finite = finite and comm.allreduce(int(local), op=MPI.MIN) == 1
        if not finite:
            out.update(outcome="silent-nan", message="non-finite values that no guard caught")
        metrics["max_speed"] = float(np.linalg.norm(g.u, axis=1).max())
        metrics["mean_height"] = float(g.x[:, 1].mean())
    except SimulationError as e:
        out.update(outcome="stopped", guard=e.guard, message=str(e))
    except ValidationError as e:
        out.update(outcome="stopped", guard="validation", message=str(e))
    except Exception as e:  # noqa: BLE001 - an unclear stop is what the sweep must show
        out.update(outcome="error", guard=type(e).__name__, message=str(e))
    finally:
        log.removeHandler(handler)
    metrics["seconds"] = round(time.perf_counter() - tic, 3)
    if metrics["min_porosity"] is not None:
        metrics["min_porosity"] = round(metrics["min_porosity"], 4)
    out["metrics"] = metrics
    out["warnings"] = handler.messages[:3] + (
        [f"... {len(handler.messages) - 3} more"] if len(handler.messages) > 3 else []
    )
    return out


def worker(names, path, steps):
    comm = MPI.COMM_WORLD
    results = [run_case(c, comm, steps) for c in all_cases() if c["name"] in names]
    if comm.rank == 0:
        Path(path).write_text(json.dumps(results))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "stability.json"))
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    ap.add_argument("--worker-out", help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=STEPS, help="steps per case (default %(default)s)")
    args = ap.parse_args()
    if args.worker:
        worker(args.worker, args.worker_out, args.steps)
        return
    logging.getLogger("gransuspension").setLevel(logging.WARNING)
    logging.getLogger("gransuspension").propagate = False  # collected per case, not printed
    cases = all_cases()
    results = []
    serial = [c for c in cases if c["parameters"]["ranks"] == 1]
    parallel = [c for c in cases if c["parameters"]["ranks"] == 2]
    for c in serial:
        results.append(run_case(c, steps=args.steps))
        print(_row(results[-1]), flush=True)
    if parallel:
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d) / "mpi.json"
            mpirun = Path(sys.executable).parent / "mpirun"
            cmd = [str(mpirun), "-n", "2", sys.executable, __file__, "--steps", str(args.steps), "--worker-out", str(tmp),
                   "--worker", *[c["name"] for c in parallel]]  # fmt: skip
            env = {**os.environ, "OMP_NUM_THREADS": "1"}
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1200)
            if proc.returncode != 0 or not tmp.exists():
                for c in parallel:
                    results.append(
                        {**c, "outcome": "error", "guard": "mpirun", "message": (proc.stdout + proc.stderr)[-2000:]}
                    )
            else:
                for r in json.loads(tmp.read_text()):
                    results.append(r)
                    print(_row(r), flush=True)
    summary = {k: sum(r["outcome"] == k for r in results) for k in ("stable", "stopped", "silent-nan", "error")}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({
        **stamp(),
        "description": f"benchmarks/stability.py: {args.steps} steps per case of a 2D box (0.02 x 0.03 m, cells 3 mm, "
                       f"grains r = {RADIUS} m, rho_p = 2500 kg/m^3 unless said), base dt = {BASE_DT} s",
        "summary": summary,
        "cases": results,
    }, indent=1))  # fmt: skip
    print(f"{summary} -> {args.out}")


def _row(r):
    m = r.get("metrics", {})
    msg = "" if r["message"] is None else " | " + r["message"][:110]
    return (
        f"{r['name']:34s} {r['outcome']:8s} {str(r['guard']):10s} steps {m.get('steps', 0):3d} "
        f"substeps<={m.get('max_substeps', 0):3d} phi_min {m.get('min_porosity')} {m.get('seconds', 0):6.2f} s{msg}"
    )


if __name__ == "__main__":
    main()
