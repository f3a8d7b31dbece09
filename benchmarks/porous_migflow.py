"""MigFlow's FluidProblem on the porous block (benchmarks/porous_case.py), run by
.venv-migflow/bin/python (GPL peer code, only run side by side), one thread.

Usage: porous_migflow.py CASE MESH.msh GRAINS.npy DT END_TIME  (as benchmarks/porous_ours.py)
The grains as MigFlow's fixed beds have them (its ``time_integration.iterate``
with ``fixed_grains``): ``set_particles`` before every fluid step, at rest,
their inverse mass 1e-12 1/kg (the fluid's Patankar factor 1 + dt gamma / m
then 1: a fixed grain; MigFlow takes an inverse mass of 0 for no grain). The
inlet as in its own examples (an open boundary with the inflow velocity and a
strong velocity condition), free-slip walls (``set_wall_boundary`` without a
velocity), open outlet p = 0. Stopping and output as benchmarks/porous_ours.py.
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
import porous_case as pc  # noqa: E402
from migflow import fluid  # noqa: E402

STEADY_TOL = 1e-10


def block(case: str, mesh_path: str, grains_path: str, dt: float, end: float) -> dict:
    dim = pc.CASES[case]["dim"]
    f = fluid.FluidProblem(dim, np.zeros(dim), [pc.ETA], [pc.RHO])
    with contextlib.redirect_stdout(io.StringIO()):
        f.load_msh(mesh_path)
    inflow = [pc.U] + [0.0] * (dim - 1)
    f.set_open_boundary("left", velocity=inflow)
    f.set_strong_boundary("left", velocity=inflow)
    for wall in pc.walls(case):
        f.set_wall_boundary(wall)
    f.set_open_boundary("right", pressure=0.0)
    x = np.load(grains_path)
    n = len(x)
    delassus = np.zeros((n, dim, dim))
    delassus[:, range(dim), range(dim)] = 1e-12
    volume = np.full((n, 1), pc.grain_volume(case))
    zero, omega = np.zeros((n, dim)), np.zeros((n, 1 if dim == 2 else 3))
    cpu, steps, change = 0.0, 0, np.inf
    v_old = f.velocity().copy()
    for _ in range(int(round(end / dt))):
        tic = time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            f.set_particles(delassus, volume, x, zero, omega, zero)
            f.implicit_euler(dt)
        cpu += time.process_time() - tic
        steps += 1
        v = f.velocity().copy()
        change = float(np.abs(v - v_old).max() / max(np.abs(v).max(), 1e-300))
        v_old = v
        if change < STEADY_TOL:
            break
    xn = f.coordinates()[:, :dim]
    values = pc.measure(xn, f.pressure().reshape(-1), np.asarray(f.compute_node_force()))
    return {"code": "migflow", "case": case, "vertices": int(f.n_nodes()), "dt": dt, "steps": steps,
            "cpu_seconds": cpu, "last_change": change, "values": values}  # fmt: skip


if __name__ == "__main__":
    a = sys.argv
    print(json.dumps(block(a[1], a[2], a[3], float(a[4]), float(a[5]))))
