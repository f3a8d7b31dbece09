"""Coupled benchmark: the drop scene (demos/drop.py) against MigFlow's own drop
testcase with the same parameters, the same mesh and the same initial cloud.

Both run ``--steps`` steps of dt = 0.01 s on one core (MigFlow in
``.venv-migflow`` through benchmarks/migflow_drop.py, ``MKL_NUM_THREADS=1``),
in the same run. Measured: CPU seconds per step (median over the steps after
the first 5), and the cloud's mean vertical velocity against time for both
codes; their largest difference after the first 0.1 s, relative to MigFlow's
velocity at that time, is the error measure. Writes
``benchmarks/results/coupled.json``::

    {"cases": [{"dim": 2, "n_grains": ..., "vertices": ..., "steps": ...,
                "ours": {"seconds_per_step": ...}, "migflow": {"seconds_per_step": ...},
                "ratio": ours/migflow, "cloud_velocity_max_rel_diff": ...,
                "time": [...], "cloud_velocity": {"ours": [...], "migflow": [...]}}]}

Run: ``make bench`` or ``.venv/bin/python benchmarks/coupled.py [--steps 100]``.

What the difference is (measured, 2026-12): at t = 1 s ours gives 25.27 mm/s
with dt = 0.01 s and 25.35 with 0.005 s, MigFlow 28.23 and 28.23; between 1.5
and 0.75 mm cells both change by less than 1 %. So each code is converged in
time step and mesh and the ~10 % is a difference of formulation, and it lies
in the fluid: the grains (r = 25 um, settling velocity ~4 um/s by Eq. 19) move
with the fluid, so that dividing the drag coefficient by phi^-1.8 (1.5 here)
or switching grain contacts off leaves the cloud velocity unchanged to
0.01 mm/s. Variants of our fluid terms, cloud velocity at t = 0.25 / 0.5 /
0.75 / 1 s [mm/s] (MigFlow: 23.70 / 26.71 / 27.82 / 28.23):

=====================================  =================================
ours (Eq. 17: 2 eta phi d(v/phi))       23.11 / 25.10 / 25.42 / 25.27
2 eta d(v)                              25.09 / 27.06 / 27.00 / 26.47
eta grad v                              25.00 / 27.01 / 27.00 / 26.58
eta phi grad(v/phi)                     23.32 / 25.29 / 25.59 / 25.43
2 eta d(v/phi)                          22.76 / 24.80 / 25.15 / 25.06
no convection                           23.01 / 24.85 / 25.04 / 24.82
tau x 0.3 / x 3                         25.08 / 25.66 at 1 s
LSIC x 10                               25.07 at 1 s
=====================================  =================================

None follows MigFlow's curve, which still rises at 1 s where every variant of
ours has levelled off; our cloud also spreads more (grain position standard
deviation across / along the fall at 1 s: 1.80 / 1.72 mm, MigFlow 1.80 /
1.58 mm, 1.65 mm at the start). MigFlow's C source is not shipped, so which
of its terms differs is not known. Our earlier variant with the pressure
gradient explicit in the Patankar prediction gave 27.24 (dt 0.01) and 25.77
(dt 0.005): closer to MigFlow, but only through its time-step error (and it
was unstable in viscous fluids).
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

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "demos"))
WORK = HERE / "work" / "coupled"
RESULTS = HERE / "results" / "coupled.json"
MIGFLOW_PY = ROOT / ".venv-migflow" / "bin" / "python"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
DT = 1e-2


def ours(steps: int, seed: int):
    """Run the drop with our code; (times, cloud velocities, CPU s per step, N, vertices)."""
    import drop

    from gransuspension.simulation import Simulation

    WORK.mkdir(parents=True, exist_ok=True)
    mesh = WORK / "drop.msh"
    fluid, solver = drop.build(mesh, seed=seed)
    sim = Simulation(solver, fluid)
    cpu, t, v = [], [], []
    for k in range(steps):
        tic = time.process_time()
        sim.step(DT)
        cpu.append(time.process_time() - tic)
        t.append(sim.time)
        v.append(float(solver.grains.u[:, 1].mean()))
        if (k + 1) % 20 == 0:
            print(f"  ours: step {k + 1}/{steps}, {np.median(cpu):.4f} s/step", flush=True)
    x0 = drop.cloud(seed=seed)
    np.savez(WORK / "case.npz", x=x0, r=np.full(len(x0), drop.RADIUS), rho_p=drop.RHO_P, rho_f=drop.RHO_F,
             eta=drop.ETA, dt=DT, steps=steps)  # fmt: skip
    n_vertices = fluid.mesh.geometry.index_map().size_global
    return np.array(t), np.array(v), cpu, len(x0), n_vertices, mesh


def migflow(mesh: Path) -> dict | None:
    if not MIGFLOW_PY.exists():
        print("  no .venv-migflow: MigFlow not run (make bench builds it)")
        return None
    out = WORK / "migflow.json"
    cmd = [str(MIGFLOW_PY), str(HERE / "migflow_drop.py"), str(WORK / "case.npz"), str(mesh), str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=WORK, timeout=3600)
    if proc.returncode != 0:
        print(f"  MigFlow failed: {proc.stderr[-1500:]}")
        return None
    return json.loads(out.read_text())


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    t, v, cpu, n, nv, mesh = ours(args.steps, args.seed)
    ours_s = float(np.median(cpu[5:] if len(cpu) > 10 else cpu))
    print(f"ours: {n} grains, {nv} vertices, {ours_s:.4f} CPU s/step", flush=True)
    mig = migflow(mesh)
    case = {"dim": 2, "n_grains": n, "vertices": nv, "steps": args.steps, "dt": DT,
            "ours": {"seconds_per_step": ours_s}, "time": t.tolist(), "cloud_velocity": {"ours": v.tolist()}}  # fmt: skip
    if mig is not None:
        mcpu = mig["cpu_seconds_all"]
        mig_s = float(np.median(mcpu[5:] if len(mcpu) > 10 else mcpu))
        vm = np.array(mig["cloud_velocity"])
        late = t > 0.1 + 1e-9
        diff = float(np.max(np.abs(v[late] - vm[late]) / np.abs(vm[late]))) if late.any() else float("nan")
        case.update(
            migflow={"seconds_per_step": mig_s}, ratio=ours_s / mig_s, cloud_velocity_max_rel_diff=diff,
        )  # fmt: skip
        case["cloud_velocity"]["migflow"] = vm.tolist()
        print(f"MigFlow: {mig_s:.4f} CPU s/step; ratio {ours_s / mig_s:.3f}; "
              f"cloud velocity max rel. difference after 0.1 s: {diff:.4f}")  # fmt: skip
        for k in range(9, len(t), 10):
            print(f"  t = {t[k]:.2f} s: ours {-v[k] * 1e3:7.3f} mm/s, MigFlow {-vm[k] * 1e3:7.3f} mm/s")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"cases": [case]}, indent=1))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
