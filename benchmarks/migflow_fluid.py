"""MigFlow's FluidProblem on a gmsh .msh, for benchmarks/fluid.py (run by
.venv-migflow/bin/python; the peer code is GPL and only run side by side).

Usage: migflow_fluid.py MESH.msh DIM STEPS DT RHO ETA U_IN
The same problem as ours: velocity inlet U_IN on "inlet" (x component; open
boundary with that velocity and strong condition, as in MigFlow's examples),
strong no-slip on "wall" and "cylinder", open outlet p = 0 on "outlet", no grains
(porosity 1). Prints one JSON line: wall seconds per implicit_euler step (after
one warm-up step) and MigFlow's own assemble/solve timings.
"""

import contextlib
import io
import json
import sys
import time

import numpy as np
from migflow import fluid

path, dim, steps, dt, rho, eta, u_in = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), *map(float, sys.argv[4:8])
f = fluid.FluidProblem(dim, np.zeros(dim), [eta], [rho])
f.load_msh(path)
zero = [0.0] * dim
# the inlet as MigFlow's own examples set it: an open boundary with the inflow
# velocity (with only the strong condition no fluid enters: mean velocity ~1e-7 m/s)
f.set_open_boundary("inlet", velocity=[u_in] + [0.0] * (dim - 1))
f.set_strong_boundary("inlet", velocity=[u_in] + [0.0] * (dim - 1))
f.set_strong_boundary("wall", velocity=zero)
f.set_strong_boundary("cylinder", velocity=zero)
f.set_open_boundary("outlet", pressure=0.0)
# no grains: zero particles (porosity 1)
f.set_particles(
    np.zeros((0, dim, dim)),
    np.zeros((0, 1)),
    np.zeros((0, dim)),
    np.zeros((0, dim)),
    np.zeros((0, 1 if dim == 2 else 3)),
)
wall, own = [], []
for n in range(steps + 1):
    buf = io.StringIO()
    tic = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        timings = f.implicit_euler(dt)
    if n:  # the first step builds the linear system: warm-up
        wall.append(time.perf_counter() - tic)
        own.append(timings)
vel = f.velocity()
print("porosity", f.porosity().min(), f.porosity().max(), "vmax", np.abs(vel).max(axis=0), file=sys.stderr)
print(
    json.dumps(
        {
            "seconds_per_step": float(np.median(wall)),
            "assemble_seconds": float(np.median([t["assemble"] for t in own])),
            "solve_seconds": float(np.median([t["solve"] for t in own])),
            "nodes": int(f.n_nodes()),
            "max_velocity": float(np.abs(vel).max()),
        }
    )
)
