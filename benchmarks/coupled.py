"""Coupled benchmark: the drop scene (demos/drop.py) against MigFlow's own drop
testcase with the same parameters, the same mesh and the same initial cloud.

Both run ``--steps`` steps of dt = 0.01 s on one core (MigFlow in
``.venv-migflow`` through benchmarks/migflow_drop.py, ``MKL_NUM_THREADS=1``),
in the same run. Measured: CPU seconds per step (median over the steps after
the first 5; each code run ``--repeats`` times, alternated, and the median of
the runs kept; the ratio is the median of the runs' ratios, each of two runs
made one after the other: this machine's load changes over a minute), and
the cloud's mean vertical velocity against time for both codes; their largest difference after the first 0.1 s, relative to MigFlow's
velocity at that time, is the error measure. Writes
``benchmarks/results/coupled.json``::

    {"cases": [{"dim": 2, "n_grains": ..., "vertices": ..., "steps": ...,
                "ours": {"seconds_per_step": ..., "runs": [...]}, "migflow": {...},
                "ratio": median of ratio_runs, "ratio_runs": [ours/migflow per run],
                "ratio_of_medians": ..., "cloud_velocity_max_rel_diff": ...,
                "time": [...], "cloud_velocity": {"ours": [...], "migflow": [...]}}]}

Run: ``make bench`` or ``.venv/bin/python benchmarks/coupled.py [--steps 100]``.

The walls: MigFlow's ``set_wall_boundary`` without a velocity (its testcase's
only wall condition) is free slip (no normal flux, no tangential stress), so
the drop demo's box is ``Slip()`` on every side. With no-slip walls ours fell
10.5 % slower (25.27 against 28.23 mm/s at t = 1 s, and levelling off where
MigFlow's still rises): in 2D the walls' friction reaches the cloud through
the whole box (momentum diffuses over sqrt(nu t) ~ 24 mm in 1 s). With the
same walls the two codes agree within 1.5 % (measured, 2026-12: 27.81
against 28.23 mm/s at 1 s). Before the walls were found, ruled out on this
scene: the drag and the contacts (the grains, r = 25 um, settle at ~4 um/s
by Eq. 19 and move with the fluid), variants of the viscous term
(2 eta d(v), eta grad v, 2 eta d(v/phi) ...), convection, the
stabilisation's tau and LSIC, the mass source, the time step (0.01 and
0.005 s) and the mesh (1.5 and 0.75 mm cells; 15 and 5 mm far cells): none
closed the gap (the viscous variants moved the cloud by up to 5 %, the rest
by under 2 %).
"""

from __future__ import annotations

import argparse
import json
import os
import runpy
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
WORK = HERE / "work" / "coupled"
RESULTS = HERE / "results" / "coupled.json"
MIGFLOW_PY = ROOT / ".venv-migflow" / "bin" / "python"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
DT = 1e-2


def ours(steps: int, seed: int):
    """Run the drop with our code; (times, cloud velocities, CPU s per step, N, vertices)."""
    drop = SimpleNamespace(**runpy.run_path(str(ROOT / "demos" / "drop.py")))  # the demo script, by path

    from gransuspension.simulation import Simulation

    WORK.mkdir(parents=True, exist_ok=True)
    mesh = WORK / "drop.msh"
    fluid, solver = drop.build(mesh, seed=seed)
    sim = Simulation(solver, fluid, kernel_length=drop.KERNEL_LENGTH)
    cpu, t, v = [], [], []
    for k in range(steps):
        tic = time.process_time()
        sim.step(DT)
        cpu.append(time.process_time() - tic)
        t.append(sim.time)
        v.append(float(solver.grains.u[:, 1].mean()))
        if (k + 1) % 20 == 0:
            print(f"  ours: step {k + 1}/{steps}, {np.median(cpu):.4f} s/step", flush=True)
    x0 = write_case(WORK / "case.npz", steps, seed)
    n_vertices = fluid.mesh.geometry.index_map().size_global
    return np.array(t), np.array(v), cpu, len(x0), n_vertices, mesh


def write_case(path: Path, steps: int, seed: int) -> np.ndarray:
    """The drop's cloud (demos/drop.py, ``seed``) and parameters for
    benchmarks/migflow_drop.py, written to ``path`` (.npz); returns the centres (N, 2) [m]."""
    drop = SimpleNamespace(**runpy.run_path(str(ROOT / "demos" / "drop.py")))
    x0 = drop.cloud(seed=seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, x=x0, r=np.full(len(x0), drop.RADIUS), rho_p=drop.RHO_P, rho_f=drop.RHO_F,
             eta=drop.ETA, dt=DT, steps=steps)  # fmt: skip
    return x0


def migflow(mesh: Path, case: Path = WORK / "case.npz", out: Path = WORK / "migflow.json") -> dict | None:
    """MigFlow's drop (benchmarks/migflow_drop.py) on ``mesh`` with the cloud of ``case``; its
    JSON (written to ``out``), None without .venv-migflow or when it fails."""
    if not MIGFLOW_PY.exists():
        print("  no .venv-migflow: MigFlow not run (make bench builds it)")
        return None
    cmd = [str(MIGFLOW_PY), str(HERE / "migflow_drop.py"), str(case), str(mesh), str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=out.parent, timeout=3600)
    if proc.returncode != 0:
        print(f"  MigFlow failed: {proc.stderr[-1500:]}")
        return None
    return json.loads(out.read_text())


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=5,
                        help="runs of each code, alternated; times and ratio: medians over them (noise)")  # fmt: skip
    args = parser.parse_args()
    from gransuspension import provenance

    st = provenance.stamp(Path(__file__).resolve().parent)  # the code that runs: taken before the runs
    per_step = lambda cpu: float(np.median(cpu[5:] if len(cpu) > 10 else cpu))  # noqa: E731
    ours_runs, mig_runs, mig = [], [], None
    for k in range(max(args.repeats, 1)):
        t, v, cpu, n, nv, mesh = ours(args.steps, args.seed)  # the same cloud and answer every run
        ours_runs.append(per_step(cpu))
        print(f"ours (run {k + 1}): {n} grains, {nv} vertices, {ours_runs[-1]:.4f} CPU s/step", flush=True)
        run = migflow(mesh)
        if run is not None:
            mig = run
            mig_runs.append(per_step(run["cpu_seconds_all"]))
            print(f"MigFlow (run {k + 1}): {mig_runs[-1]:.4f} CPU s/step", flush=True)
    ours_s = float(np.median(ours_runs))
    case = {"dim": 2, "n_grains": n, "vertices": nv, "steps": args.steps, "dt": DT,
            "ours": {"seconds_per_step": ours_s, "runs": ours_runs}, "time": t.tolist(),
            "cloud_velocity": {"ours": v.tolist()}}  # fmt: skip
    if mig is not None:
        mig_s = float(np.median(mig_runs))
        vm = np.array(mig["cloud_velocity"])
        late = t > 0.1 + 1e-9
        diff = float(np.max(np.abs(v[late] - vm[late]) / np.abs(vm[late]))) if late.any() else float("nan")
        ratios = [a / b for a, b in zip(ours_runs, mig_runs)]
        case.update(
            migflow={"seconds_per_step": mig_s, "runs": mig_runs}, ratio=float(np.median(ratios)),
            ratio_runs=ratios, ratio_of_medians=ours_s / mig_s, cloud_velocity_max_rel_diff=diff,
        )  # fmt: skip
        case["cloud_velocity"]["migflow"] = vm.tolist()
        print(f"ours {ours_s:.4f}, MigFlow {mig_s:.4f} CPU s/step (medians); ratio {case['ratio']:.3f}, the median "
              f"of each run's {', '.join(f'{r:.3f}' for r in ratios)}; cloud velocity max rel. difference after "
              f"0.1 s: {diff:.4f}")  # fmt: skip
        for k in range(9, len(t), 10):
            print(f"  t = {t[k]:.2f} s: ours {-v[k] * 1e3:7.3f} mm/s, MigFlow {-vm[k] * 1e3:7.3f} mm/s")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({**st, "cases": [case]}, indent=1))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
