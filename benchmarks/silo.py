"""A flowing 3D scene in both codes: a silo discharging through an orifice.

The silo of :mod:`silo_scene` (3.6k glass beads, zeta = 1e-6 m, dt = 1 ms)
is filled and settled once by our code behind a gate over the orifice
(cached in ``benchmarks/work/silo_settled.npz``); the gate is then removed
and both codes run the discharge from the same positions and radii, on the
same gmsh walls, cold (no warm start), one core each:

- ours: :class:`gransuspension.GrainSolver` with each contact solver
  (``queue``: the paper's queue Gauss-Seidel without the overlap limit, as
  before; ``anderson+limit``: the default now), recursive splitting on;
- MigFlow 1.4 (``benchmarks/migflow_silo.py`` in ``.venv-migflow``,
  ``MKL_NUM_THREADS=1``): ``ParticleProblem.iterate(dt, forces, tol=zeta,
  force_motion=1)`` per step (its raw solver, as ``benchmarks/grains.py``).

Both check the same problem before the times are compared: the discharge
rate (grains through the orifice per second over the window) must agree
within its counting noise. Per code: CPU seconds per step (median over the
window after ``--warmup`` steps), us per grain and step, sweeps (solves per
contact), the converged fraction, the largest overlap (grain pairs and side
walls, the same function for both). The case goes into
``benchmarks/results/flow.json`` (``"scene": "silo"``), with the commit and date.

    python benchmarks/silo.py [--steps 300 --warmup 150]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import silo_scene as scene
from flow import CONFIGS, RESULTS, WORK, stamp
from gransuspension import Boundaries, GrainSolver, Grains

ROOT = Path(__file__).resolve().parent
MESH = WORK / "silo.msh"
SETTLED = WORK / "silo_settled.npz"
MIGFLOW_PY = ROOT.parent / ".venv-migflow" / "bin" / "python"


def walls(gate: bool) -> Boundaries:
    """The silo's gmsh walls (ours), with a gate plane closing the orifice when ``gate``."""
    p = scene.PARAMS
    b = Boundaries(3)
    b.add_gmsh("walls", source=MESH, friction=p["mu_w"])
    if gate:
        b.add_plane("gate", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), friction=p["mu_w"])
    return b


def grains_from(x, r, u=None, omega=None) -> Grains:
    p = scene.PARAMS
    g = Grains(3)
    g.add(x, r, p["density"], velocities=u, inertia_factor=p["inertia_factor"])
    if omega is not None:
        g.omega[:] = omega
    return g


def settle(seconds: float = 0.8) -> dict:
    """Fill and settle the silo behind its gate (cached)."""
    if SETTLED.exists():
        with np.load(SETTLED) as f:
            return {k: f[k] for k in f.files}
    WORK.mkdir(parents=True, exist_ok=True)
    p = scene.PARAMS
    if not MESH.exists():
        scene.write_mesh(MESH)
    x, r = scene.lattice()
    g = grains_from(x, r)
    s = GrainSolver(g, walls(gate=True), gravity=(0.0, -p["gravity"], 0.0), friction=p["mu_p"],
                    tolerance=p["tolerance"])  # fmt: skip
    tic = time.perf_counter()
    for _ in range(int(round(seconds / p["dt"]))):
        s.step(p["dt"])
    print(f"  settled {g.n} grains in {time.perf_counter() - tic:.0f} s, max speed "
          f"{np.abs(g.u).max():.2g} m/s", flush=True)  # fmt: skip
    out = dict(positions=g.x.copy(), radii=g.r.copy(), velocities=g.u.copy(), omega=g.omega.copy(),
               mesh=str(MESH), **{k: np.asarray(v) for k, v in p.items()})  # fmt: skip
    np.savez(SETTLED, **out)
    return out


def run_ours(case: dict, config: str, steps: int, warmup: int) -> dict:
    p = scene.PARAMS
    solver, limit = CONFIGS[config]
    g = grains_from(case["positions"], case["radii"], case["velocities"], case["omega"])
    s = GrainSolver(g, walls(gate=False), gravity=(0.0, -p["gravity"], 0.0), friction=p["mu_p"],
                    tolerance=p["tolerance"], solver=solver, overlap_limit=limit)  # fmt: skip
    rec = {k: [] for k in ("cpu", "sweeps", "converged", "overlap", "grains")}
    gone = 0
    gone_at_warmup = 0
    for i in range(warmup + steps):
        c0 = time.process_time()
        rep = s.step(p["dt"])
        c1 = time.process_time()
        out = g.x[:, 1] < -p["drop"]
        if out.any():
            gone += int(out.sum())
            g.remove(out)
        if i == warmup - 1:
            gone_at_warmup = gone
        if i >= warmup:
            rec["cpu"].append(c1 - c0)
            rec["sweeps"].append(rep.solves / max(rep.contacts, 1))
            rec["converged"].append(rep.converged)
            rec["overlap"].append(scene.overlap_now(g.x, g.r))
            rec["grains"].append(g.n)
    return scene.summarise(rec, gone - gone_at_warmup)


def run_migflow(steps: int, warmup: int, budget: float) -> dict | None:
    if not MIGFLOW_PY.exists():
        print("  no .venv-migflow (make migflow-venv): MigFlow not run", flush=True)
        return None
    out = WORK / "silo_migflow.json"
    env = dict(os.environ, MKL_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    cmd = [str(MIGFLOW_PY), str(ROOT / "migflow_silo.py"), str(SETTLED), str(out), "--steps", str(steps),
           "--warmup", str(warmup), "--time-budget", str(budget)]  # fmt: skip
    subprocess.run(cmd, check=True, env=env, cwd=ROOT)
    return json.loads(out.read_text())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="timed steps (dt = 1 ms)")
    ap.add_argument("--warmup", type=int, default=150, help="steps before the window (the discharge starts)")
    ap.add_argument("--configs", default="queue,anderson+limit", help="ours, from " + ", ".join(CONFIGS))
    ap.add_argument("--migflow-budget", type=float, default=1800.0, help="wall seconds MigFlow may take")
    ap.add_argument("--no-migflow", action="store_true")
    a = ap.parse_args()
    st = stamp()  # the code that runs: taken before, not after, the long runs
    case = settle()
    n = len(case["radii"])
    mig = None if a.no_migflow else run_migflow(a.steps, a.warmup, a.migflow_budget)
    if mig is not None:
        print(f"MigFlow: {mig['seconds_per_step']:.3f} s/step, {mig['sweeps']:.0f} sweeps, converged "
              f"{mig['converged_fraction']:.2f}, max overlap {mig['max_overlap']:.3g} m, "
              f"discharge {mig['discharge_rate']:.0f} grains/s", flush=True)  # fmt: skip
    cases = []
    for config in a.configs.split(","):
        o = run_ours(case, config, a.steps, a.warmup)
        print(f"ours {config}: {o['seconds_per_step']:.3f} s/step, {o['sweeps']:.0f} sweeps, converged "
              f"{o['converged_fraction']:.2f}, max overlap {o['max_overlap']:.3g} m, "
              f"discharge {o['discharge_rate']:.0f} grains/s", flush=True)  # fmt: skip
        c = {"scene": "silo", "size": "silo", "dim": 3, "n_grains": n, "tolerance": scene.PARAMS["tolerance"],
             "steps": a.steps, "warmup": a.warmup, "solver": CONFIGS[config][0], "config": config,
             "overlap_limit": CONFIGS[config][1], "ranks": 1, "ours": o, "migflow": mig,
             "ratio": o["seconds_per_step"] / mig["seconds_per_step"] if mig else None}  # fmt: skip
        if mig:
            # the same problem: discharge rates within their counting noise (Poisson, both windows)
            noise = np.sqrt(o["discharge_rate"] + mig["discharge_rate"]) / np.sqrt(a.steps * scene.PARAMS["dt"])
            c["discharge_difference"] = o["discharge_rate"] - mig["discharge_rate"]
            c["discharge_noise"] = float(2 * noise)
        cases.append(c)
    for c in cases:
        c.update(st)
    old = json.loads(RESULTS.read_text()).get("cases", []) if RESULTS.exists() else []
    out = dict(st, cases=[c for c in old if c.get("scene") != "silo"] + cases)
    RESULTS.write_text(json.dumps(out, indent=1))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    sys.exit(main())
