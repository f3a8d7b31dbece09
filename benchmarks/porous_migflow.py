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
    f = fluid.FluidProblem(2, np.zeros(2), [pc.ETA], [pc.RHO])
    with contextlib.redirect_stdout(io.StringIO()):
        f.load_msh(mesh_path)
    inflow = [pc.U, 0.0]
    f.set_open_boundary("left", velocity=inflow)
    f.set_strong_boundary("left", velocity=inflow)
    f.set_wall_boundary("bottom")
    f.set_wall_boundary("top")
    f.set_open_boundary("right", pressure=0.0)
    x = np.load(grains_path)
    n = len(x)
    delassus = np.zeros((n, 2, 2))
    delassus[:, 0, 0] = delassus[:, 1, 1] = 1e-12
    volume = np.full((n, 1), np.pi * pc.RADIUS**2)
    zero = np.zeros((n, 2))
    cpu, steps, change = 0.0, 0, np.inf
    v_old = f.velocity().copy()
    for _ in range(int(round(end / dt))):
        tic = time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            f.set_particles(delassus, volume, x, zero, np.zeros((n, 1)), zero)
            f.implicit_euler(dt)
        cpu += time.process_time() - tic
        steps += 1
        v = f.velocity().copy()
        change = float(np.abs(v - v_old).max() / max(np.abs(v).max(), 1e-300))
        v_old = v
        if change < STEADY_TOL:
            break
    xn = f.coordinates()[:, :2]
    values = pc.measure(xn, f.pressure().reshape(-1), np.asarray(f.compute_node_force()))
    return {"code": "migflow", "case": case, "vertices": int(f.n_nodes()), "dt": dt, "steps": steps,
            "cpu_seconds": cpu, "last_change": change, "values": values}  # fmt: skip


if __name__ == "__main__":
    a = sys.argv
    print(json.dumps(block(a[1], a[2], a[3], float(a[4]), float(a[5]))))
