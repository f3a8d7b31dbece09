"""Our code on a porous benchmark (benchmarks/porous_case.py), one process, one thread.

Usage: porous_ours.py CASE MESH.msh GRAINS.npy DT END_TIME [default | no_own_part]
       (CASE "Porous block" or "Porous block (random)"; GRAINS.npy: porous_case.positions)
       porous_ours.py "MMS porous 2D" H DT        (the manufactured solution, mesh size H;
                                                  "MMS porous 3D" likewise)
The block: the grains fixed (``Grains.add(..., fixed=True)``), coupled to the
fluid by :class:`gransuspension.simulation.Simulation` with its defaults (the
smooth kernel and the grain's own part; ``no_own_part``: without the own part,
``self_induced=False``); stopping as benchmarks/dfg_ours.py.
Prints one JSON line: CPU seconds of the steps (process time), steps, the
quantities.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
import porous_case as pc  # noqa: E402

import gransuspension.fluid as fluid  # noqa: E402  (loads dolfinx_solver's MPI first)
from gransuspension import Grains, GrainSolver  # noqa: E402
from gransuspension.simulation import Simulation  # noqa: E402

STEADY_TOL = 1e-10


def block(case: str, mesh_path: str, grains_path: str, dt: float, end: float, self_induced: bool | None = None) -> dict:
    """The porous block ``case`` on the mesh ``mesh_path``, the grains of ``grains_path``,
    steps of ``dt`` [s] up to ``end`` [s] (or steady); ``self_induced``: the Simulation's."""
    c = pc.CASES[case]
    dim = c["dim"]
    md = fluid.read_mesh(mesh_path, gdim=dim)
    inflow = lambda x, t: np.vstack([np.full(x.shape[1], pc.U)] + [np.zeros(x.shape[1])] * (dim - 1))  # noqa: E731
    bcs = {"left": fluid.VelocityInlet(inflow), "right": fluid.Outlet(), **{w: fluid.Slip() for w in pc.walls(case)}}
    s = fluid.FluidSolver(md, density=pc.RHO, viscosity=pc.ETA, varying_porosity=True, interaction=True, boundaries=bcs)
    grains = Grains(dim)
    x = np.load(grains_path)
    grains.add(x, c["radius"], pc.GRAIN_DENSITY, fixed=True)
    sim = Simulation(GrainSolver(grains, gravity=np.zeros(dim)), s, self_induced=self_induced)
    cpu, steps, change = 0.0, 0, np.inf
    v_old = s.v.x.array.copy()
    for _ in range(int(round(end / dt))):
        tic = time.process_time()
        sim.step(dt)
        cpu += time.process_time() - tic
        steps += 1
        v = s.v.x.array
        change = float(np.abs(v - v_old).max() / max(np.abs(v).max(), 1e-300))
        v_old = v.copy()
        if change < STEADY_TOL:
            break
    xq = s.Q.tabulate_dof_coordinates()
    values = pc.measure(xq, s.pressure_dynamic, sim.coupling.grain_forces())
    out = {"code": "ours", "case": case, "self_induced": sim.coupling.self_induced is not None, "vertices": int(s.mesh.geometry.index_map().size_global),
           "dt": dt, "steps": steps, "cpu_seconds": cpu, "last_change": change, "values": values}  # fmt: skip
    sim.close()
    return out


def mms(case: str, h: float, dt: float) -> dict:
    import fluid_mms  # tests/fluid_mms.py

    dim = pc.CASES[case]["dim"]
    r = fluid_mms.run_mms(dim, h, dt=dt)
    cpu = r["seconds"] * fluid_mms.STEPS  # the steps' assembly and solve (the median step's), no set-up
    return {"code": "ours", "case": case, "vertices": r["vertices"], "dt": dt, "steps": fluid_mms.STEPS,
            "cpu_seconds": cpu, "values": {"velocity L2": r["velocity_l2_error"] / r["velocity_l2_norm"],
                                           "pressure L2": r["pressure_l2_error"] / r["pressure_l2_norm"]}}  # fmt: skip


if __name__ == "__main__":
    a = sys.argv
    if a[1].startswith("MMS"):
        print(json.dumps(mms(a[1], float(a[2]), float(a[3]))))
    else:
        own = {"default": None, "no_own_part": False}[a[6] if len(a) > 6 else "default"]
        print(json.dumps(block(a[1], a[2], a[3], float(a[4]), float(a[5]), own)))
