"""Our fluid step on a gmsh .msh, for benchmarks/fluid.py (``mpirun -n N`` allowed).

Usage: fluid_case.py MESH.msh DIM STEPS DT RHO ETA U_IN [SOLVER [PETSC_OPTIONS_JSON]]
The problem of benchmarks/migflow_fluid.py: velocity inlet U_IN (x) on "inlet",
no slip on "wall" and "cylinder", natural outlet on "outlet", porosity 1.
Prints one JSON line (rank 0): median wall seconds per step (after a warm-up
step), median assembly and solve seconds, Krylov iterations.
"""

import json
import sys
import time

import gransuspension.fluid as fluid
import numpy as np
from mpi4py import MPI

path, dim, steps, dt, rho, eta, u_in = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), *map(float, sys.argv[4:8])
solver = sys.argv[8] if len(sys.argv) > 8 else "auto"
options = json.loads(sys.argv[9]) if len(sys.argv) > 9 else {}  # PETSc options, e.g. {"ksp_rtol": 1e-7}
comm = MPI.COMM_WORLD
md = fluid.read_mesh(path, comm, gdim=dim)
inlet = np.zeros(dim)
inlet[0] = u_in
s = fluid.FluidSolver(
    md, density=rho, viscosity=eta, solver=solver, petsc_options=options,
    boundaries={"inlet": fluid.VelocityInlet(inlet), "wall": fluid.Wall(),
                "cylinder": fluid.Wall(), "outlet": fluid.Outlet()},
)  # fmt: skip
wall, infos = [], []
for n in range(steps + 1):
    comm.barrier()
    tic = time.perf_counter()
    info = s.step(dt)
    comm.barrier()
    if n:  # the first step sets up the preconditioner / factorisation: warm-up
        wall.append(time.perf_counter() - tic)
        infos.append(info)
vmax = comm.allreduce(float(np.abs(s.v.x.array).max()), op=MPI.MAX)
if comm.rank == 0:
    print(
        json.dumps(
            {
                "seconds_per_step": float(np.median(wall)),
                "assemble_seconds": float(np.median([i.assemble_seconds for i in infos])),
                "solve_seconds": float(np.median([i.solve_seconds for i in infos])),
                "iterations": int(np.median([i.iterations for i in infos])),
                "solver": s.solver_kind,
                "vertices": int(s.mesh.geometry.index_map().size_global),
                "max_velocity": vmax,
            }
        )
    )
