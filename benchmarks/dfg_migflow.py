"""MigFlow's FluidProblem on a DFG benchmark (benchmarks/dfg_case.py), run by
.venv-migflow/bin/python (GPL peer code, only run side by side), one thread.

Usage: dfg_migflow.py CASE MESH.msh DT END_TIME
The inlet as MigFlow's own examples set it: an open boundary with the inflow
velocity (the fluid enters through it) and a strong velocity condition, both
callbacks of x alone that MigFlow evaluates at every implicit_euler step (when
it applies the boundary conditions and assembles): a time-dependent inflow
reads the step's new time from a variable the loop sets before the step; no slip
on "wall" and "cylinder" (strong), open outlet p = 0. Stopping and output as
benchmarks/dfg_ours.py, forces by the same benchmarks/p1_forces.py.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dfg_case  # noqa: E402
import p1_forces  # noqa: E402
from migflow import fluid  # noqa: E402

STEADY_TOL = 1e-10


def run(case: str, mesh_path: str, dt: float, end: float) -> dict:
    c = dfg_case.CASES[case]
    dim = c["dim"]
    eta = dfg_case.RHO * dfg_case.NU
    f = fluid.FluidProblem(dim, np.zeros(dim), [eta], [dfg_case.RHO])
    with contextlib.redirect_stdout(io.StringIO()):
        f.load_msh(mesh_path)
    u_in = dfg_case.inflow(case)
    clock = {"t": 0.0}  # the step's new time [s]: MigFlow calls the callbacks with x only, once per step
    inflow = [lambda x: u_in(x.T, clock["t"])] + [0.0] * (dim - 1)
    f.set_open_boundary("inlet", velocity=inflow)
    f.set_strong_boundary("inlet", velocity=inflow)
    zero = [0.0] * dim
    f.set_strong_boundary("wall", velocity=zero)
    f.set_strong_boundary("cylinder", velocity=zero)
    f.set_open_boundary("outlet", pressure=0.0)
    f.set_particles(np.zeros((0, dim, dim)), np.zeros((0, 1)), np.zeros((0, dim)), np.zeros((0, dim)),
                    np.zeros((0, 1 if dim == 2 else 3)))  # fmt: skip
    x = f.coordinates()[:, :dim]
    mesh = p1_forces.P1Mesh(x, f.elements())
    body = np.unique(f.mesh_boundaries()[b"cylinder"].ravel())
    force = p1_forces.BodyForce(mesh, body, dfg_case.RHO, eta)
    located = mesh.locate(np.array(c["points"]))
    series, cpu, steps, change = [], 0.0, 0, np.inf
    v_old = f.velocity().copy()
    for n in range(int(round(end / dt))):
        clock["t"] = (n + 1) * dt
        tic = time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            f.implicit_euler(dt)
        cpu += time.process_time() - tic
        steps += 1
        v = f.velocity().copy()
        p = f.pressure().reshape(-1).copy()
        change = float(np.abs(v - v_old).max() / max(np.abs(v).max(), 1e-300))
        fc = force(v, p, None if c["steady"] else v_old, dt)
        cd, cl = dfg_case.coefficients(case, fc)
        dp = mesh.evaluate(p, located)
        series.append(((n + 1) * dt, cd, cl, float(dp[0] - dp[1])))
        v_old = v
        if c["steady"] and change < STEADY_TOL:
            break
    return {"code": "migflow", "case": case, "vertices": int(f.n_nodes()), "dt": dt, "steps": steps,
            "cpu_seconds": cpu, "last_change": change,
            "values": dfg_case.summarise(case, series)}  # fmt: skip


if __name__ == "__main__":
    a = sys.argv
    print(json.dumps(run(a[1], a[2], float(a[3]), float(a[4]))))
