"""Our fluid on a DFG benchmark (benchmarks/dfg_case.py), one process, one thread.

Usage: dfg_ours.py CASE MESH.msh DT END_TIME [SOLVER [PETSC_OPTIONS_JSON [TIME_SCHEME]]]
The inlet velocity is the case's inflow at each step's new time (a
VelocityInlet callable, called once per step). Steady cases stop when the
largest nodal velocity change of a step is below 1e-10 of the largest velocity
(or at END_TIME); unsteady ones run to END_TIME.
Prints one JSON line: CPU seconds of the steps (process time), steps, the
benchmark's quantities (benchmarks/p1_forces.py from the nodal fields).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dfg_case  # noqa: E402
import p1_forces  # noqa: E402

import gransuspension.fluid as fluid  # noqa: E402  (loads dolfinx_solver's MPI first)

import dolfinx  # noqa: E402

STEADY_TOL = 1e-10
DEBUG = False


def run(
    case: str, mesh_path: str, dt: float, end: float, solver: str = "auto", options=None, time_scheme: str = "bdf2"
) -> dict:
    c = dfg_case.CASES[case]
    dim = c["dim"]
    md = fluid.read_mesh(mesh_path, gdim=dim)
    u_in = dfg_case.inflow(case)

    def velocity(x, t):
        out = np.zeros((dim, x.shape[1]))
        out[0] = u_in(x, t)  # at the step's new time (the solver's Dirichlet values)
        return out

    s = fluid.FluidSolver(
        md, density=dfg_case.RHO, viscosity=dfg_case.RHO * dfg_case.NU, solver=solver, petsc_options=options or {},
        time_scheme=time_scheme,
        boundaries={"inlet": fluid.VelocityInlet(velocity), "wall": fluid.Wall(), "cylinder": fluid.Wall(),
                    "outlet": fluid.Outlet()},
    )  # fmt: skip
    Q = s.Q
    mesh = p1_forces.P1Mesh(Q.tabulate_dof_coordinates()[:, :dim], Q.dofmap.list)
    tag = md.physical_groups["cylinder"][1]
    facets = md.facet_tags.find(tag)
    body = dolfinx.fem.locate_dofs_topological(Q, dim - 1, facets)
    force = p1_forces.BodyForce(mesh, body, dfg_case.RHO, dfg_case.RHO * dfg_case.NU)
    located = mesh.locate(np.array(c["points"]))
    series, cpu, steps, change = [], 0.0, 0, np.inf
    v_old = s.v.x.array.reshape(-1, dim).copy()
    n_steps = int(round(end / dt))
    for n in range(n_steps):
        tic = time.process_time()
        s.step(dt)
        cpu += time.process_time() - tic
        steps += 1
        v = s.v.x.array.reshape(-1, dim)
        change = float(np.abs(v - v_old).max() / max(np.abs(v).max(), 1e-300))
        p = s.p.x.array
        f = force(v, p, rate=None if c["steady"] else s.velocity_rate())
        cd, cl = dfg_case.coefficients(case, f)
        dp = mesh.evaluate(p, located)
        series.append((s.t, cd, cl, float(dp[0] - dp[1])))
        v_old = v.copy()
        if DEBUG:  # the convergence history, on stderr
            print(n, change, cd, cl, file=sys.stderr)
        if c["steady"] and change < STEADY_TOL:
            break
    out = {"code": "ours", "case": case, "vertices": int(s.mesh.geometry.index_map().size_global), "dt": dt,
           "time_scheme": time_scheme, "steps": steps, "cpu_seconds": cpu, "last_change": change, "solver": s.solver_kind,
           "values": dfg_case.summarise(case, series)}  # fmt: skip
    s.destroy()
    return out


if __name__ == "__main__":
    a = sys.argv
    opts = json.loads(a[6]) if len(a) > 6 else None
    scheme = a[7] if len(a) > 7 else "bdf2"
    print(json.dumps(run(a[1], a[2], float(a[3]), float(a[4]), a[5] if len(a) > 5 else "auto", opts, scheme)))
