"""Grains settling in a closed 2D box of fluid, the fluid distributed over the
ranks: ``mpirun -n N python tests/mpi/coupled_parallel.py out.json`` writes the
final grain positions and displacements (rank 0). tests/test_coupling.py runs it
on 1 and 2 ranks and compares the trajectories.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from gransuspension import Grains, GrainSolver
from gransuspension.scenes import fluid_box
from gransuspension.simulation import Simulation


def run(steps: int = 15):
    rng = np.random.default_rng(3)
    lengths = [0.05, 0.05]
    fluid = fluid_box(lengths, 0.004, density=1000.0, viscosity=2e-3, gravity=[0, -9.81],
                      solver="direct")  # fmt: skip
    n = 120
    x = np.column_stack([rng.uniform(0.005, 0.045, n), rng.uniform(0.02, 0.045, n)])
    grains = Grains(2)
    # a column of well separated grains: spread them on a lattice first
    i, j = np.divmod(np.arange(n), 12)
    x = np.column_stack([0.004 + 0.0038 * j, 0.012 + 0.0035 * i]) + rng.uniform(-4e-4, 4e-4, (n, 2))
    grains.add(x, np.full(n, 5e-4), density=2500.0)
    gs = GrainSolver(grains, gravity=[0, -9.81], tolerance=1e-8)
    x0 = grains.x.copy()
    sim = Simulation(gs, fluid)
    for _ in range(steps):
        sim.step(2e-3)
    return grains.x, grains.x - x0


if __name__ == "__main__":
    x, disp = run()
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps({"x": x.tolist(), "displacement": disp.tolist()}))
