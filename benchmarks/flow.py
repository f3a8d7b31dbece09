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
solver, the paper's algorithm, so that every solver starts from it).

MigFlow's flowing scene is not in this file yet (see the README): its
numbers are ``null``.
"""

from __future__ import annotations

import argparse
import json
import pickle
import time
from pathlib import Path

import numpy as np

from gransuspension import provenance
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
#: Anderson solver and the overlap limit; "anderson+limit" is the default now
CONFIGS = {"queue": ("queue", float("inf")), "anderson": ("anderson", float("inf")), "anderson+limit": ("anderson", None)}


def stamp() -> dict:
    """Where a result comes from: commit, date (UTC), machine (:func:`gransuspension.provenance.stamp`)."""
    return provenance.stamp(ROOT)


def settled(size: str, t_rest: float, tolerance: float):
    """The channel at the start of its flow (cached)."""
    path = WORK / f"flow_{size}_{t_rest:g}_{tolerance:g}.pkl"
    if path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    WORK.mkdir(parents=True, exist_ok=True)
    sc = channel_scene(3, t_rest=t_rest, t_flow=10.0, tolerance=tolerance, progress_every=0, **SIZES[size])
    sc.solver.solver = "queue"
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
    sc.run(t_end=t0 + (steps + 0.5) * dt, callback=after)
    w = slice(skip, None)  # the window: after the bed's ramp
    cpu = np.array(rec["cpu"][w])
    n = float(np.mean(rec["grains"][w]))
    return {
        "seconds_per_step": float(np.median(cpu)),
        "us_per_grain_step": float(np.median(cpu) / n * 1e6),
        "sweeps": float(np.median(rec["sweeps"][w])),
        "sweeps_mean": float(np.mean(rec["sweeps"][w])),
        "converged_fraction": float(np.mean(rec["converged"][w])),
        "splits": int(np.max(rec["splits"][w])),
        "max_overlap": float(np.max(rec["overlap"][w])),
        "drag_mean": float(np.mean(rec["drag"][w])),
        "drag_std": float(np.std(rec["drag"][w])),
        "window_steps": int(len(cpu)),
        "window": [float(t0 + skip * dt), float(t0 + steps * dt)],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="6.6k", help="comma-separated, from " + ", ".join(SIZES))
    ap.add_argument("--configs", default="queue,anderson+limit", help="comma-separated, from " + ", ".join(CONFIGS))
    ap.add_argument("--steps", type=int, default=250, help="flowing steps per case (dt = 1 ms)")
    ap.add_argument("--skip", type=int, default=100, help="steps left out of the window (the bed's 0.1 s ramp)")
    ap.add_argument("--t-rest", type=float, default=1.0, help="rest before the flow [s]")
    ap.add_argument("--tolerance", type=float, default=1e-6, help="zeta [m]")
    ap.add_argument("--output", default=str(RESULTS))
    a = ap.parse_args()
    st = stamp()  # the code that runs: taken before, not after, the long runs
    cases = []
    for size in a.sizes.split(","):
        if size not in SIZES:
            raise SystemExit(f"--sizes: {size!r} is not one of {list(SIZES)}")
        ours = {}
        for solver in a.configs.split(","):
            print(f"{size} {solver}", flush=True)
            ours[solver] = run_case(size, solver, a.steps, a.t_rest, a.tolerance, a.skip)
            o = ours[solver]
            print(f"  {o['seconds_per_step']:.3f} s/step, {o['us_per_grain_step']:.1f} us/grain/step, "
                  f"{o['sweeps']:.0f} sweeps, converged {o['converged_fraction']:.2f}, splits {o['splits']}, "
                  f"max overlap {o['max_overlap']:.3g} m, drag {o['drag_mean']:.3g} +- {o['drag_std']:.3g} N",
                  flush=True)  # fmt: skip
        sc = settled(size, a.t_rest, a.tolerance)
        for solver, o in ours.items():
            case = {"scene": "channel", "size": size, "dim": 3, "n_grains": int(sc.grains.n),
                    "tolerance": a.tolerance, "steps": a.steps, "solver": CONFIGS[solver][0], "config": solver,
                    "overlap_limit": CONFIGS[solver][1], "ranks": 1, "ours": o,
                    "migflow": None, "ratio": None}  # fmt: skip
            if "queue" in ours and solver != "queue":
                case["time_over_queue"] = o["seconds_per_step"] / ours["queue"]["seconds_per_step"]
                case["sweeps_over_queue"] = o["sweeps"] / ours["queue"]["sweeps"]
            cases.append(case)
    for case in cases:
        case.update(st)
    # sizes not rerun keep their cases (each stamped with its own commit and date)
    path = Path(a.output)
    kept = []
    if path.exists():
        sizes = {c["size"] for c in cases}
        kept = [c for c in json.loads(path.read_text()).get("cases", []) if c.get("size") not in sizes]
    out = dict(st, cases=kept + cases)
    Path(a.output).parent.mkdir(parents=True, exist_ok=True)
    Path(a.output).write_text(json.dumps(out, indent=1))
    print(f"wrote {a.output}")


if __name__ == "__main__":
    main()
