"""A 2D channel with a cylinder, a growing and moving porosity blob and gravity:
run a few fluid steps and report the mass balance per step and the velocity and
pressure at probe points. ``mpirun -n N python tests/mpi/fluid_parallel.py out.json
[solver] [closed]`` writes them as JSON (rank 0); tests/test_fluid.py also calls
:func:`run` in process and compares 1 and 2 ranks.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gransuspension.fluid as fluid
import numpy as np
from mpi4py import MPI

import dolfinx.geometry

RHO, ETA, U, DT, STEPS, H = 1000.0, 1e-3, 0.05, 1e-3, 4, 0.01
WIDTH = 0.2
PROBES = np.array([[x, y, 0.0] for x in (0.05, 0.15, 0.3, 0.5) for y in (0.03, 0.1, 0.17)])


def porosity(t, growth=20.0):
    """A Gaussian blob of grains moving at 1 m/s in x and growing in time at
    ``growth`` [1/s] (-); a closed box takes a blob of constant volume (0)."""

    def f(x):
        r2 = (x[0] - 0.1 - 1.0 * t) ** 2 + (x[1] - 0.05) ** 2
        return 1.0 - 0.3 * (1.0 + growth * t) * np.exp(-r2 / 0.02**2)

    return f


def probe(f, points):
    """Values of Function ``f`` at ``points`` (N, 3), the same on every rank."""
    mesh = f.function_space.mesh
    tree = dolfinx.geometry.bb_tree(mesh, mesh.topology.dim)
    cand = dolfinx.geometry.compute_collisions_points(tree, points)
    cells = dolfinx.geometry.compute_colliding_cells(mesh, cand, points)
    bs = f.function_space.dofmap.index_map_bs
    local = np.full((len(points), bs), np.nan)
    for i in range(len(points)):
        c = cells.links(i)
        if len(c):
            local[i] = f.eval(points[i], c[:1])
    every = mesh.comm.allgather(local)
    out = np.full_like(local, np.nan)
    for arr in every:
        pick = np.isnan(out[:, 0]) & ~np.isnan(arr[:, 0])
        out[pick] = arr[pick]
    return out


def run(comm=MPI.COMM_WORLD, solver="iterative", rtol=1e-10, closed=False):
    """The steps' mass balances and the probes' velocity and pressure; ``closed``:
    walls for the inlet and the outlet too (the pressure pinned at one vertex;
    the blob's volume constant), the flow driven by the moving blob alone."""
    import gmsh

    from gransuspension import meshes

    if comm.rank == 0:
        meshes.channel_cylinder_2d(H, width=WIDTH)
    md = fluid.read_mesh(gmsh, comm, gdim=2)
    if comm.rank == 0:
        gmsh.model.remove()
    inlet = lambda x, t: np.vstack([6 * U * x[1] * (WIDTH - x[1]) / WIDTH**2, 0 * x[0]])  # noqa: E731
    opts = {"ksp_rtol": rtol} if solver == "iterative" else {}
    s = fluid.FluidSolver(
        md, density=RHO, viscosity=ETA, gravity=(0.0, -9.81), varying_porosity=True,
        boundaries={"inlet": fluid.Wall() if closed else fluid.VelocityInlet(inlet),
                    "outlet": fluid.Wall() if closed else fluid.Outlet(), "wall": fluid.Wall(), "cylinder": fluid.Wall()},
        solver=solver, petsc_options=opts,
    )  # fmt: skip
    growth = 0.0 if closed else 20.0
    s.porosity.interpolate(porosity(-DT, growth))
    steps = []
    for n in range(STEPS):
        s.advance_porosity()
        s.porosity.interpolate(porosity(n * DT, growth))
        info = s.step(DT)
        src, flux = s.mass_balance()
        steps.append(dict(source=src, flux=flux, inflow=U * WIDTH, iterations=info.iterations))
    out = dict(
        ranks=comm.size,
        vertices=s.mesh.geometry.index_map().size_global,
        steps=steps,
        velocity=probe(s.v, PROBES).tolist(),
        pressure=probe(s.p, PROBES)[:, 0].tolist(),
    )
    s.destroy()
    return out


if __name__ == "__main__":
    res = run(solver=sys.argv[2] if len(sys.argv) > 2 else "iterative", closed="closed" in sys.argv[3:])
    if MPI.COMM_WORLD.rank == 0:
        Path(sys.argv[1]).write_text(json.dumps(res))
