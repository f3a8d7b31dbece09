"""The fluid's LU on 2 ranks: reproducibility and cost, the default against MUMPS's parallel factorisation.

    python benchmarks/parallel_lu.py      # writes benchmarks/results/parallel_lu.json

The immersed box of tests/mpi/restart_parallel.py at cell sizes ``--h``, on
``mpirun -n 2``. For each size:

- ``distinct``: the assembled matrix and right-hand side of the sixth step,
  factorised and solved ``--repeat`` times afresh (a new KSP each time), the
  number of different solutions (bit for bit, over both ranks) and the largest
  difference to the first; ``factor_solve_s``: the median seconds of one
  factorisation and solve;
- ``run_s``: the seconds in the fluid's linear solves of the scene's 16 steps,
  solver ``"direct"`` and ``"lu"``, by each option set (alternated, ``--runs``
  times each, in the same processes), and ``ratio``: the median of
  default / MUMPS.

The option sets: ``default`` (the solver's defaults: on 2 ranks the matrix
gathered on each rank and factorised by the sequential MUMPS,
:func:`gransuspension.fluid.linear.redundant_lu_options`) and ``mumps``
(``pc_type lu``, ``pc_factor_mat_solver_type mumps``: the parallel
factorisation). One thread per process; the machine's other jobs make the
times indicative: compare ratios within one run.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flow import mpi_launch  # benchmarks/ (the script's folder): mpirun and the one-thread environment

ROOT = Path(__file__).resolve().parents[1]
MUMPS = {"pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def case(h, repeat, runs, folder):
    """One cell size, under mpirun: rank 0 prints its numbers as a JSON line."""
    import hashlib

    import numpy as np
    from mpi4py import MPI
    from petsc4py import PETSc

    sys.path.insert(0, str(ROOT / "tests" / "mpi"))
    import restart_parallel as rp

    from gransuspension.fluid.linear import direct_options

    comm = MPI.COMM_WORLD
    fluid_box = rp.fluid_box
    chosen = {}

    def box(lengths, _h, **kw):
        if chosen.get("options"):
            kw["petsc_options"] = chosen["options"]
        return fluid_box(lengths, h, **kw)

    rp.fluid_box = box

    def refactorised(A, b, options, prefix):
        opts = PETSc.Options()
        for k, v in options.items():
            opts[prefix + k] = v
        ref, hashes, seconds, diff = None, [], [], 0.0
        for _ in range(repeat):
            x = b.duplicate()
            ksp = PETSc.KSP().create(comm)
            ksp.setOptionsPrefix(prefix)
            ksp.setOperators(A)
            ksp.setFromOptions()
            comm.Barrier()
            tic = time.perf_counter()
            ksp.solve(b, x)
            seconds.append(comm.allreduce(time.perf_counter() - tic, op=MPI.MAX))
            hashes.append(hashlib.sha1(x.array.tobytes()).hexdigest())
            if ref is None:
                ref = x.copy()
            else:
                d = ref.copy()
                d.axpy(-1.0, x)
                diff = max(diff, d.norm(PETSc.NormType.INFINITY))
                d.destroy()
            ksp.destroy()
            x.destroy()
        for k in options:
            opts.delValue(prefix + k)
        every = comm.allgather(hashes)
        distinct = len({tuple(hs[r] for hs in every) for r in range(repeat)})
        return {"distinct": distinct, "max_difference": float(diff), "factor_solve_s": float(np.median(seconds))}

    # the same system factorised afresh: the sixth step's
    sim = rp.build(Path(folder) / "system", "direct")
    lin, seen, out = sim.fluid.linear, [0], {"h": h, "vertices": sim.fluid.mesh.geometry.index_map().size_global}
    solve = lin.solve

    def sixth(b, x, dt):
        seen[0] += 1
        if seen[0] == 6:
            out["distinct"] = {"default": refactorised(lin.A, b, direct_options(parallel=True), "bench_default_"),
                               "mumps": refactorised(lin.A, b, {"ksp_type": "preonly", **MUMPS}, "bench_mumps_")}  # fmt: skip
        return solve(b, x, dt)

    lin.solve = sixth
    sim.run(2 * rp.N * rp.DT, rp.DT)
    sim.close()
    # the scene's linear-solve seconds, the two option sets alternated
    out["run_s"] = {}
    for kind in ("direct", "lu"):
        spent = {"default": [], "mumps": []}
        for r in range(runs):
            for name, options in (("default", None), ("mumps", MUMPS)):
                chosen["options"] = options
                sim = rp.build(Path(folder) / f"{kind}-{name}-{r}", kind)
                lin, acc = sim.fluid.linear, [0.0]

                def timed(b, x, dt, solve=lin.solve, acc=acc):
                    comm.Barrier()
                    tic = time.perf_counter()
                    got = solve(b, x, dt)
                    comm.Barrier()
                    acc[0] += time.perf_counter() - tic
                    return got

                lin.solve = timed
                sim.run(2 * rp.N * rp.DT, rp.DT)
                sim.close()
                spent[name].append(acc[0])
        ratio = float(np.median(np.array(spent["default"]) / np.array(spent["mumps"])))
        out["run_s"][kind] = dict(spent, ratio=ratio)
    if comm.rank == 0:
        print(json.dumps(out), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", default="0.004,0.0009,0.00045", help="cell sizes [m], comma-separated")
    ap.add_argument("--repeat", type=int, default=20, help="fresh factorisations of the sixth step's system")
    ap.add_argument("--runs", type=int, default=3, help="runs of the scene per option set and solver")
    ap.add_argument("--output", default=str(ROOT / "benchmarks" / "results" / "parallel_lu.json"))
    ap.add_argument("--case", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.case:
        case(float(a.h), a.repeat, a.runs, a.case)
        return
    from gransuspension.provenance import stamp

    st = stamp()
    env, mpirun = mpi_launch()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for h in a.h.split(","):
            cmd = [str(mpirun), "-n", "2", sys.executable, __file__, "--case", f"{tmp}/h{h}", "--h", h,
                   "--repeat", str(a.repeat), "--runs", str(a.runs)]  # fmt: skip
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False, cwd=tmp)
            if out.returncode:
                raise SystemExit(f"h={h} failed:\n{out.stdout}\n{out.stderr}")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(r, flush=True)
            results.append(r)
    Path(a.output).write_text(json.dumps(dict(st, ranks=2, repeat=a.repeat, runs=a.runs, cases=results), indent=1))
    print("wrote", a.output)


if __name__ == "__main__":
    main()
