"""Grains in dense flow: the paper's 3D channel at zeta = 1e-6 m, flowing.

What users run is a flowing column, not a pile at rest: this benchmark times
the flowing window of the channel (Sect. 3: glass beads r = 3 mm on a bed of
fixed grains moving down at V = 64 mm/s past a cylinder D = 38.1 mm) with
each contact solver of :class:`gransuspension.GrainSolver`, from one cached
state at the start of the flow (the same positions, velocities and warm
start for every solver), one core.

    python benchmarks/flow.py                 # 6.6k spheres (width 0.1, depth 0.05, fill 0.25 m)
    python benchmarks/flow.py --sizes 6.6k,25k --steps 300

Per case: CPU seconds per step (median over the window, after the bed's
0.1 s ramp), us per grain and step, sweeps (solves per contact) per step,
the converged fraction, splits, the largest overlap, and the mean drag on the
cylinder over the window (Eq. 24). Written to ``benchmarks/results/flow.json``
with the commit, date and machine.

The settled state is cached in ``benchmarks/work/flow_<size>.pkl`` (the
scene pickled when its bed starts moving; the rest is run with the queue
solver, the paper's algorithm, so that every solver starts from it; the
100k rest with the default solver, :data:`SETTLE_SOLVER`).

MigFlow's flowing scene is not in this file yet (see the README): its
numbers are ``null``.

``--ranks 1,2`` adds the grains distributed over MPI ranks
(:class:`gransuspension.grains.DistributedGrainSolver`, run as
``mpirun -n k python benchmarks/flow.py --worker k ...``) from the same
cached state: per case the wall seconds per step (the slowest rank's, median),
``ours.grain_bytes_per_rank`` (the largest rank's grain arrays: its grains,
ghosts, grain and contact rows, warm start) and the mean drag. The loop does
the scene's bookkeeping (the bed's velocity, freezing grains entering the bed,
removing those leaving it) but does not reload grains at the top (none is
reloaded within the window on the 6.6k channel... the level drops by a few
millimetres).
"""

from __future__ import annotations

import argparse
import json
import pickle
import subprocess
import time
from pathlib import Path

import numpy as np

from gransuspension import provenance
from gransuspension.grains.anderson import REGION_BELOW
from gransuspension.scenes import channel_scene

ROOT = Path(__file__).resolve().parent
WORK = ROOT / "work"
RESULTS = ROOT / "results" / "flow.json"

#: the scene sizes: fill height and depth grown from the issue's 6.6k-sphere channel [m]
SIZES = {
    "6.6k": dict(width=0.1, depth=0.05, fill_height=0.25, cylinder_height=0.08),
    "25k": dict(width=0.1, depth=0.1, fill_height=0.5, cylinder_height=0.08),
    "100k": dict(width=0.2, depth=0.1, fill_height=1.0, cylinder_height=0.08),
}


#: name: (solver, overlap_limit [m]; None: the default 5 zeta). "queue" is the behaviour before the
#: Anderson solver and the overlap limit; "anderson+limit" is the default now; "anderson-region+limit" is
#: the Anderson solver with its region option (not the default: it changes a settling column's stress);
#: "anderson-every+limit" sweeps every contact (no working set: the default before it)
CONFIGS = {
    "queue": ("queue", float("inf")),
    "anderson": ("anderson", float("inf")),
    "anderson+limit": ("anderson", None),
    "anderson-region+limit": ("anderson", None),
    "anderson-every+limit": ("anderson", None),
}
#: keyword arguments a config passes to the contact solver on top of GrainSolver's
SOLVER_OPTIONS = {"anderson-region+limit": {"region_below": REGION_BELOW},
                  "anderson-every+limit": {"margin": float("inf")}}  # fmt: skip


def solver_options(config: str):
    """Make the grain solver's Anderson kernel take ``SOLVER_OPTIONS[config]``
    (the benchmark's own variants of the default solver); returns the undo."""
    import gransuspension.grains.solver as gsolver

    original = gsolver.solve_contacts_anderson
    extra = SOLVER_OPTIONS.get(config, {})
    if extra:
        gsolver.solve_contacts_anderson = lambda *args, **kw: original(*args, **{**kw, **extra})

    def undo():
        gsolver.solve_contacts_anderson = original

    return undo


def mpi_launch() -> tuple[dict, Path]:
    """(environment, mpirun): the environment of a timed subprocess (BLAS and OpenMP on one thread) and the
    venv's ``mpirun``, for the benchmarks that run their cases under ``mpirun -n k``."""
    import os
    import sys

    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return env, Path(sys.executable).parent / "mpirun"


def stamp() -> dict:
    """Where a result comes from: commit, date (UTC), machine (:func:`gransuspension.provenance.stamp`)."""
    return provenance.stamp(ROOT)


#: the contact solver of each size's rest (every config then starts from it): the queue, the paper's
#: algorithm, but for 100k, whose pour took 4 s a step with it over the first 100 steps here (494 sweeps);
#: the default solver took 0.8 s (24 sweeps) there, then 5-17 s a step from 0.15 s on, the poured grains
#: landing at up to 1.9 m/s (3 sub-steps, 136 sweeps each over 640k contacts): the settle was stopped at
#: 0.19 s, a projected 2-3 h on this machine
SETTLE_SOLVER = {"6.6k": "queue", "25k": "queue", "100k": "anderson"}


def settled(size: str, t_rest: float, tolerance: float):
    """The channel at the start of its flow (cached), its rest run with :data:`SETTLE_SOLVER`."""
    solver = SETTLE_SOLVER[size]
    tag = "" if solver == "queue" else f"_{solver}"
    path = WORK / f"flow_{size}_{t_rest:g}_{tolerance:g}{tag}.pkl"
    if path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    WORK.mkdir(parents=True, exist_ok=True)
    sc = channel_scene(3, t_rest=t_rest, t_flow=10.0, tolerance=tolerance, progress_every=100, **SIZES[size])
    sc.solver.solver = solver
    sc.solver.set_overlap_limit(float("inf"))  # the rest as before the limit: every config starts from it
    tic = time.perf_counter()
    sc.run(t_end=t_rest + 0.5 * sc.params["dt"])
    print(f"  settled {size} ({sc.grains.n} grains) in {time.perf_counter() - tic:.0f} s", flush=True)
    with open(path, "wb") as f:
        pickle.dump(sc, f)
    return sc


def run_case(size: str, config: str, steps: int, t_rest: float, tolerance: float, skip: int) -> dict:
    sc = settled(size, t_rest, tolerance)
    sc.solver.solver, limit = CONFIGS[config]
    sc.solver.set_overlap_limit(limit)
    dt = sc.params["dt"]
    rec = {"cpu": [], "sweeps": [], "converged": [], "splits": [], "overlap": [], "drag": [], "grains": []}
    last = [time.process_time()]

    def after(scene, info):
        now = time.process_time()
        rep = info.grains
        rec["cpu"].append(now - last[0])
        rec["sweeps"].append(rep.solves / max(rep.contacts, 1))
        rec["converged"].append(rep.converged)
        rec["splits"].append(rep.splits)
        rec["overlap"].append(rep.max_overlap)
        rec["drag"].append(float(np.linalg.norm(scene.boundaries.force(scene.cylinder))))
        rec["grains"].append(scene.grains.n)
        last[0] = time.process_time()

    t0 = sc.simulation.time
    undo = solver_options(config)
    try:
        sc.run(t_end=t0 + (steps + 0.5) * dt, callback=after)
    finally:
        undo()
    return window_summary(rec, rec["cpu"], skip, t0, steps, dt)


def window_summary(rec: dict, seconds: list, skip: int, t0: float, steps: int, dt: float) -> dict:
    """The numbers of a case over its window (after ``skip`` steps): ``seconds``
    per step (median), per grain, sweeps, convergence, overlap and drag."""
    w = slice(skip, None)
    sec = float(np.median(seconds[w]))
    n = float(np.mean(rec["grains"][w]))
    return {
        "seconds_per_step": sec,
        "us_per_grain_step": sec / n * 1e6,
        "sweeps": float(np.median(rec["sweeps"][w])),
        "sweeps_mean": float(np.mean(rec["sweeps"][w])),
        "converged_fraction": float(np.mean(rec["converged"][w])),
        "splits": int(np.max(rec["splits"][w])),
        "max_overlap": float(np.max(rec["overlap"][w])),
        "drag_mean": float(np.mean(rec["drag"][w])),
        "drag_std": float(np.std(rec["drag"][w])),
        "window_steps": int(len(seconds[w])),
        "window": [float(t0 + skip * dt), float(t0 + steps * dt)],
    }


def run_distributed(size: str, steps: int, t_rest: float, tolerance: float, skip: int) -> dict | None:
    """The flowing window with the grains distributed over MPI.COMM_WORLD (run
    under mpirun); the case's numbers on rank 0, None on the others."""
    from mpi4py import MPI

    from gransuspension.grains import DistributedGrainSolver

    comm = MPI.COMM_WORLD
    sc = settled(size, t_rest, tolerance)
    g, old = sc.grains, sc.solver
    if not hasattr(g, "ids"):  # a state cached before grains had ids
        g.ids, g.next_id = np.arange(g.n, dtype=np.int64), g.n
    old.solver = "queue"  # as run_case (a state cached before these were attributes has neither)
    old.set_overlap_limit(float("inf"))
    state = old.state_dict()
    gs = DistributedGrainSolver(g, sc.boundaries, comm=comm, gravity=old.gravity, friction=old.friction,
                                tolerance=old.tolerance, max_sweeps=old.max_sweeps, max_splits=old.max_splits,
                                max_displacement=old.max_displacement)  # fmt: skip
    gs.load_state_dict(state)
    gs.solver = "anderson"  # the default (the state is the queue's rest): sweeps combined across the ranks
    gs.set_overlap_limit(None)  # the default, as "anderson+limit"
    p, geo = sc.params, sc.geometry
    dt = p["dt"]

    def bed_speed(t):
        ramp = 0.0 if t <= p["t_rest"] + 1e-12 else min(1.0, (t - p["t_rest"]) / p["ramp"]) if p["ramp"] > 0 else 1.0
        return -p["V"] * ramp

    rec = {"wall": [], "cpu": [], "sweeps": [], "converged": [], "splits": [], "overlap": [], "drag": [],
           "grains": [], "bytes": [], "ghosts": [], "exchange_bytes": []}  # fmt: skip
    t0 = gs.time
    for _ in range(steps):
        g.u[g.fixed] = 0.0
        g.u[g.fixed, 1] = bed_speed(gs.time + dt)
        comm.Barrier()
        tic, cpu = time.perf_counter(), time.process_time()
        rep = gs.step(dt)
        wall, cpu = time.perf_counter() - tic, time.process_time() - cpu
        newly = (~g.fixed) & (g.x[:, 1] < geo["y_freeze"])
        g.fixed[newly] = True
        g.omega[newly] = 0.0
        g.remove(g.fixed & (g.x[:, 1] < geo["remove_below"]))
        rec["wall"].append(comm.allreduce(wall, op=MPI.MAX))
        rec["cpu"].append(comm.allreduce(cpu, op=MPI.MAX))
        rec["sweeps"].append(rep.sweeps)
        rec["converged"].append(rep.converged)
        rec["splits"].append(rep.splits)
        rec["overlap"].append(rep.max_overlap)
        rec["drag"].append(float(np.linalg.norm(sc.boundaries.force(sc.cylinder))))
        rec["grains"].append(gs.total_grains())
        rec["bytes"].append(comm.allreduce(gs.grain_bytes(), op=MPI.MAX))
        rec["ghosts"].append(comm.allreduce(gs.exchange["ghosts"], op=MPI.MAX))
        rec["exchange_bytes"].append(comm.allreduce(gs.exchange["bytes_per_sweep"], op=MPI.MAX))
    if comm.rank != 0:
        return None
    out = window_summary(rec, rec["wall"], skip, t0, steps, dt)
    w = slice(skip, None)
    out.update({
        "cpu_seconds_per_step": float(np.median(rec["cpu"][w])),
        "grain_bytes_per_rank": int(np.max(rec["bytes"][w])),
        "ghosts_per_rank": int(np.max(rec["ghosts"][w])),
        "exchange_bytes_per_sweep": int(np.max(rec["exchange_bytes"][w])),
    })  # fmt: skip
    return out


def distributed_case(size: str, ranks: int, a) -> dict:
    """Run :func:`run_distributed` under ``mpirun -n ranks``; its numbers."""
    import sys
    import tempfile

    settled(size, a.t_rest, a.tolerance)  # cached before the ranks read it
    mpirun = Path(sys.executable).parent / "mpirun"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "case.json"
        cmd = [str(mpirun), "-n", str(ranks), sys.executable, __file__, "--worker", str(out), "--sizes", size,
               "--steps", str(a.steps), "--skip", str(a.skip), "--t-rest", str(a.t_rest),
               "--tolerance", str(a.tolerance)]  # fmt: skip
        subprocess.run(cmd, check=True)
        return json.loads(out.read_text())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="6.6k", help="comma-separated, from " + ", ".join(SIZES))
    ap.add_argument("--configs", default="queue,anderson+limit", help="comma-separated, from " + ", ".join(CONFIGS))
    ap.add_argument("--steps", type=int, default=250, help="flowing steps per case (dt = 1 ms)")
    ap.add_argument("--skip", type=int, default=100, help="steps left out of the window (the bed's 0.1 s ramp)")
    ap.add_argument("--t-rest", type=float, default=1.0, help="rest before the flow [s]")
    ap.add_argument("--tolerance", type=float, default=1e-6, help="zeta [m]")
    ap.add_argument("--output", default=str(RESULTS))
    ap.add_argument("--ranks", default="", help="comma-separated MPI rank counts of distributed-grain cases (e.g. 1,2)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)  # one distributed case, under mpirun
    a = ap.parse_args()
    if a.worker is not None:
        o = run_distributed(a.sizes, a.steps, a.t_rest, a.tolerance, a.skip)
        if o is not None:
            Path(a.worker).write_text(json.dumps(o))
        return
    st = stamp()  # the code that runs: taken before, not after, the long runs
    cases = []
    for size in a.sizes.split(","):
        if size not in SIZES:
            raise SystemExit(f"--sizes: {size!r} is not one of {list(SIZES)}")
        ours = {}
        for solver in filter(None, a.configs.split(",")):
            print(f"{size} {solver}", flush=True)
            ours[solver] = run_case(size, solver, a.steps, a.t_rest, a.tolerance, a.skip)
            o = ours[solver]
            print(f"  {o['seconds_per_step']:.3f} s/step, {o['us_per_grain_step']:.1f} us/grain/step, "
                  f"{o['sweeps']:.0f} sweeps, converged {o['converged_fraction']:.2f}, splits {o['splits']}, "
                  f"max overlap {o['max_overlap']:.3g} m, drag {o['drag_mean']:.3g} +- {o['drag_std']:.3g} N",
                  flush=True)  # fmt: skip
        sc = settled(size, a.t_rest, a.tolerance)
        for k in [int(r) for r in filter(None, a.ranks.split(","))]:
            print(f"{size} distributed on {k} ranks", flush=True)
            o = distributed_case(size, k, a)
            print(f"  {o['seconds_per_step']:.3f} s/step (wall, slowest rank), {o['sweeps']:.0f} sweeps, converged "
                  f"{o['converged_fraction']:.2f}, {o['grain_bytes_per_rank'] / 1e6:.2f} MB per rank, drag "
                  f"{o['drag_mean']:.3g} +- {o['drag_std']:.3g} N", flush=True)  # fmt: skip
            case = {"scene": "channel", "size": size, "dim": 3, "n_grains": int(sc.grains.n), "tolerance": a.tolerance,
                    "steps": a.steps, "solver": "distributed anderson", "config": "distributed", "overlap_limit": None,
                    "ranks": k, "ours": o, "migflow": None, "ratio": None,
                    "machine_note": "2 cores shared with other jobs: wall times include waiting for the other "
                                    "rank"}  # fmt: skip
            cases.append(case)
        one = next((c for c in cases if c["size"] == size and c.get("config") == "distributed" and c["ranks"] == 1),
                   None)  # fmt: skip
        for c in cases:
            if one is not None and c["size"] == size and c.get("config") == "distributed" and c["ranks"] > 1:
                c["time_over_one_rank"] = c["ours"]["seconds_per_step"] / one["ours"]["seconds_per_step"]
                c["bytes_over_one_rank"] = c["ours"]["grain_bytes_per_rank"] / one["ours"]["grain_bytes_per_rank"]
        for solver, o in ours.items():
            case = {"scene": "channel", "size": size, "dim": 3, "n_grains": int(sc.grains.n),
                    "tolerance": a.tolerance, "steps": a.steps, "solver": CONFIGS[solver][0], "config": solver,
                    "overlap_limit": CONFIGS[solver][1], "ranks": 1, "ours": o,
                    "migflow": None, "ratio": None}  # fmt: skip
            if "queue" in ours and solver != "queue":
                case["time_over_queue"] = o["seconds_per_step"] / ours["queue"]["seconds_per_step"]
                case["sweeps_over_queue"] = o["sweeps"] / ours["queue"]["sweeps"]
            base = ours.get("anderson+limit")
            if base is not None and solver in ("anderson-region+limit", "anderson-every+limit"):  # in the same run
                case["time_over_default"] = o["seconds_per_step"] / base["seconds_per_step"]
                case["sweeps_over_default"] = o["sweeps"] / base["sweeps"]
            cases.append(case)
    for case in cases:
        case.update(st)
    # cases not rerun keep theirs (each stamped with its own commit and date)
    path = Path(a.output)
    kept = []
    if path.exists():
        done = {(c["size"], c["config"], c["ranks"]) for c in cases}
        kept = [c for c in json.loads(path.read_text()).get("cases", [])
                if (c.get("size"), c.get("config"), c.get("ranks")) not in done]  # fmt: skip
    out = dict(st, cases=kept + cases)
    Path(a.output).parent.mkdir(parents=True, exist_ok=True)
    Path(a.output).write_text(json.dumps(out, indent=1))
    print(f"wrote {a.output}")


if __name__ == "__main__":
    main()
